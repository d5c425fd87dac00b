# relocate optimization service: the REST API with its job store and runner.
#   docker build -t relocate .
#   docker run -p 8000:8000 -v relocate-data:/data -e RELOCATE_TOKEN=secret relocate
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/home/relocate/.cache/numba \
    RELOCATE_DB=/data/jobs.db

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin relocate \
    && mkdir -p /data \
    && chown relocate:relocate /data

WORKDIR /src
COPY pyproject.toml README.md ./
COPY relocate ./relocate
COPY api ./api
RUN pip install . && rm -rf /src/build

USER relocate
WORKDIR /home/relocate
# compile the numba kernels once into the user's NUMBA_CACHE_DIR (`relocate compile`: the
# models' dynamics, the serial criterion's loop, the servo engine), so that the first job
# does not pay for it (numba recompiles by itself on a host with another CPU)
RUN relocate compile
VOLUME ["/data"]
EXPOSE 8000

# slim has no curl: ask /health with the standard library
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; r = urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4); sys.exit(0 if r.status == 200 else 1)"]

CMD ["relocate", "serve", "--host", "0.0.0.0"]
