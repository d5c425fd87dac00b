"""The Dockerfile, checked without a Docker engine (none runs here): its instructions are
parsed for the required properties, the packages it installs are the ones the checkout
provides, and its HEALTHCHECK command is run against a real server."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from setuptools import find_packages

ROOT = Path(__file__).resolve().parents[2]


def instructions(path: Path) -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of a Dockerfile, continuation lines joined."""
    text = re.sub(r"\\\n", " ", path.read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


@pytest.fixture(scope="module")
def docker():
    return instructions(ROOT / "Dockerfile")


def args_of(docker, word):
    return [rest for w, rest in docker if w == word]


def exec_form(text: str) -> list[str]:
    text = text.strip()
    return json.loads(text) if text.startswith("[") else shlex.split(text)


def test_slim_python_base(docker):
    assert docker[0][0] == "FROM"
    assert re.fullmatch(r"python:3\.1[1-9]-slim(-\w+)?", docker[0][1].split()[0])


def test_installs_the_checkout_and_runs_as_non_root(docker):
    runs = " ".join(args_of(docker, "RUN"))
    assert re.search(r"pip install (\S+ )*\.(\s|$)", runs)
    copied = {exec_form(c)[0] for c in args_of(docker, "COPY")}
    assert {"pyproject.toml", "relocate", "api"} <= copied
    assert "useradd" in runs
    users = args_of(docker, "USER")
    assert users and users[-1] not in ("root", "0")
    # the USER switch comes after the last RUN that installs or adds users (root's work);
    # what runs after it (the kernels' compilation into the user's cache) runs as the user
    installs = [i for i, (w, rest) in enumerate(docker)
                if w == "RUN" and re.search(r"pip install|useradd|apt-get", rest)]
    first_user = next(i for i, (w, _) in enumerate(docker) if w == "USER")
    assert installs and max(installs) < first_user
    # ... into a cache the user owns
    assert any(w == "RUN" and "relocate compile" in rest for w, rest in docker[first_user:])
    env = " ".join(args_of(docker, "ENV"))
    assert re.search(r"NUMBA_CACHE_DIR=/home/relocate/", env)


def test_expose_healthcheck_and_cmd(docker):
    assert "8000" in args_of(docker, "EXPOSE")[0].split()
    health = args_of(docker, "HEALTHCHECK")[0]
    assert "CMD" in health and "/health" in health
    assert "curl" not in health and "wget" not in health  # not in the slim image
    cmd = exec_form(args_of(docker, "CMD")[-1])
    assert cmd[:2] == ["relocate", "serve"] and cmd[cmd.index("--host") + 1] == "0.0.0.0"


def test_pip_install_from_the_checkout_gets_every_package():
    """``pip install .`` installs what setuptools finds with pyproject's include list:
    every package of relocate and of the API (each folder needs its __init__.py)."""
    found = set(find_packages(str(ROOT), include=["relocate*", "api*"]))
    for folder in [*ROOT.glob("relocate/**/"), *ROOT.glob("api/**/")]:
        if any(folder.glob("*.py")) and "__pycache__" not in folder.parts:
            name = ".".join(folder.relative_to(ROOT).parts)
            assert name in found, f"{name} has no __init__.py: pip install . would drop it"


def test_healthcheck_command_works_against_a_server(docker, server_factory):
    health = args_of(docker, "HEALTHCHECK")[0]
    argv = exec_form(health[health.index("CMD") + 3:])
    assert argv[:2] == ["python", "-c"]
    server = server_factory(workers=0)
    port = server.url.rsplit(":", 1)[1]
    code = argv[2].replace("127.0.0.1:8000", f"127.0.0.1:{port}")
    assert subprocess.run([sys.executable, "-c", code], timeout=30).returncode == 0
    server.kill()
    assert subprocess.run([sys.executable, "-c", code], timeout=30,
                          capture_output=True).returncode != 0
