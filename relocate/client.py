"""Python client of the relocate REST service.

Example
-------
>>> from relocate.client import Client                      # doctest: +SKIP
>>> api = Client("http://127.0.0.1:8000", token=None)       # doctest: +SKIP
>>> job = api.submit(system="serial", options={"particles": 12, "iterations": 4})
>>> api.wait(job)                  # a progress bar until the job ends  # doctest: +SKIP
>>> api.result(job)["best_cost"]                             # doctest: +SKIP
>>> api.artifact(job, "convergence.png", "convergence.png")  # doctest: +SKIP

Every error answer of the server raises :class:`ApiError` with its status code and the
server's message.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx2

__all__ = ["Client", "ApiError", "FINISHED"]

#: the states a job never leaves
FINISHED = frozenset({"succeeded", "failed", "cancelled"})


class ApiError(RuntimeError):
    """An error answer of the service: ``status`` (HTTP code, 0 when the server could not
    be reached), ``message`` (the server's ``detail``) and ``errors`` (field details)."""

    def __init__(self, status: int, message: str, errors: list[dict] | None = None):
        self.status = int(status)
        self.message = message
        self.errors = errors or []
        super().__init__(f"{status}: {message}" if status else message)


class Client:
    """A client of the relocate service at ``base_url``.

    Parameters
    ----------
    base_url : e.g. ``http://127.0.0.1:8000``
    token : the bearer token of a server started with RELOCATE_TOKEN (default: the
        ``RELOCATE_TOKEN`` environment variable, if set)
    timeout : seconds for one HTTP request
    """

    def __init__(self, base_url: str, token: str | None = None, timeout: float = 30.0):
        self.base_url = base_url.rstrip("/")
        token = token if token is not None else os.environ.get("RELOCATE_TOKEN") or None
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx2.Client(base_url=self.base_url, headers=headers, timeout=timeout)

    def close(self) -> None:
        """Close the HTTP connections."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------------- transport
    def _request(self, method: str, path: str, **kwargs) -> httpx2.Response:
        try:
            response = self._http.request(method, path, **kwargs)
        except httpx2.HTTPError as exc:
            raise ApiError(0, f"cannot reach {self.base_url}: {exc}") from exc
        if response.status_code >= 400:
            raise _error_of(response)
        return response

    def _json(self, method: str, path: str, **kwargs) -> Any:
        return self._request(method, path, **kwargs).json()

    # ----------------------------------------------------------------- API
    def health(self) -> dict[str, Any]:
        """The server's ``GET /health`` answer."""
        return self._json("GET", "/health")

    def systems(self) -> list[dict[str, Any]]:
        """The built-in presets with their specs and derived data."""
        return self._json("GET", "/systems")

    def validate_system(self, spec: dict[str, Any]) -> dict[str, Any]:
        """Validate a manipulator spec on the server; ApiError 422 lists the problems."""
        return self._json("POST", "/systems/validate", json=spec)

    def submit(self, request: dict[str, Any] | None = None, **fields: Any) -> str:
        """Submit a job and return its id.

        Parameters
        ----------
        request : the whole request as a dict (see the JobRequest schema at /docs)
        **fields : request fields, e.g. ``kind="optimize", system="serial",
            options={"particles": 12, "iterations": 4, "seed": 3}``; they override the
            entries of ``request``

        Returns
        -------
        str
            The job id.
        """
        body = {**(request or {}), **fields}
        return self._json("POST", "/jobs", json=body)["id"]

    def feedforward(self, system: Any = "serial", output: Any = "geometric",
                    trajectory: dict[str, Any] | None = None, rate: float = 1000.0,
                    timeout: float | None = 60.0, poll: float = 0.05,
                    **fields: Any) -> dict[str, Any]:
        """The feedforward of ``output`` (a name, ``{"gamma": [[...]]}`` or
        ``{"weights": [...]}``) along ``trajectory`` (any kind; default the system's
        own) at ``rate`` (Hz): a ``feedforward`` job, waited for, and its result (the
        summary with ``units``, ``series`` and ``artifacts``; download
        ``feedforward.csv`` or ``feedforward.json`` with :meth:`artifact`). ApiError
        422 for a motion outside the workspace (with its time and point); RuntimeError
        when the job failed."""
        body = {"kind": "feedforward", "system": system, "output": output, "rate": rate,
                **({"trajectory": trajectory} if trajectory is not None else {}), **fields}
        job_id = self.submit(body)
        job = self.wait(job_id, progress=False, timeout=timeout, poll=poll)
        if job["status"] != "succeeded":
            raise RuntimeError(f"feedforward job {job_id} {job['status']}: {job.get('error')}")
        return {"job": job_id, **self.result(job_id)}

    def get(self, job_id: str) -> dict[str, Any]:
        """The job's state: status, progress, timestamps, error."""
        return self._json("GET", f"/jobs/{job_id}")

    def list(self, status: str | None = None, limit: int = 50,
             offset: int = 0) -> list[dict[str, Any]]:
        """A page of jobs, newest first, optionally only those with ``status``."""
        params: dict[str, Any] = {"limit": limit, "offset": offset}
        if status is not None:
            params["status"] = status
        return self._json("GET", "/jobs", params=params)["items"]

    def result(self, job_id: str) -> dict[str, Any]:
        """The result of a succeeded job (ApiError 409 for any other state)."""
        return self._json("GET", f"/jobs/{job_id}/result")

    def cancel(self, job_id: str) -> dict[str, Any]:
        """Cancel a queued or running job (ApiError 409 for a finished one)."""
        return self._json("POST", f"/jobs/{job_id}/cancel")

    def delete(self, job_id: str) -> None:
        """Delete a finished job and its files (ApiError 409 for an unfinished one)."""
        self._request("DELETE", f"/jobs/{job_id}")

    def artifacts(self, job_id: str) -> list[dict[str, Any]]:
        """The downloadable files of a job: name, size, media type."""
        return self._json("GET", f"/jobs/{job_id}/artifacts")

    def artifact(self, job_id: str, name: str, path: str | Path) -> Path:
        """Download the artifact ``name`` of a job to ``path`` (a file, or an existing
        folder to put ``name`` in) and return the file's path."""
        path = Path(path)
        if path.is_dir():
            path = path / name
        response = self._request("GET", f"/jobs/{job_id}/artifacts/{name}")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(response.content)
        return path

    def events(self, job_id: str, interval: float = 0.25) -> Iterator[tuple[str, dict]]:
        """The job's server-sent events as ``(event, job)`` pairs, until it ends.

        The last pair is ``("end", job)`` (or ``("deleted", ...)``). A stream the server
        closes after its time limit (a ``timeout`` event) is reopened transparently."""
        while True:
            for event, data in self._event_stream(job_id, interval):
                if event == "timeout":
                    break  # the server's time limit: reconnect
                yield event, data
                if event in ("end", "deleted"):
                    return
            else:
                raise ApiError(0, f"the event stream of job {job_id} closed before the "
                                  "job ended")

    def _event_stream(self, job_id: str, interval: float) -> Iterator[tuple[str, dict]]:
        try:
            with self._http.stream("GET", f"/jobs/{job_id}/events",
                                   params={"interval": interval},
                                   timeout=httpx2.Timeout(self._http.timeout.connect,
                                                          read=None)) as response:
                if response.status_code >= 400:
                    response.read()
                    raise _error_of(response)
                event, data = "message", []
                for line in response.iter_lines():
                    if not line:
                        if data:
                            yield event, json.loads("\n".join(data))
                        event, data = "message", []
                    elif line.startswith(":"):
                        continue
                    elif line.startswith("event:"):
                        event = line[6:].strip()
                    elif line.startswith("data:"):
                        data.append(line[5:].lstrip())
        except httpx2.HTTPError as exc:
            raise ApiError(0, f"lost the event stream of job {job_id}: {exc}") from exc

    def wait(self, job_id: str, progress: bool = True, timeout: float | None = None,
             poll: float = 0.5) -> dict[str, Any]:
        """Wait until the job has finished and return its final state.

        Parameters
        ----------
        job_id : the job
        progress : show a tqdm progress bar (iterations, best f so far)
        timeout : seconds to wait at most (TimeoutError then); None waits forever
        poll : seconds between looks at the job

        Returns
        -------
        dict
            The job (``status`` is ``succeeded``, ``failed`` or ``cancelled``). A server
            that is restarting meanwhile is waited for, within ``timeout``.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        bar = None
        try:
            while True:
                try:
                    job = self.get(job_id)
                except ApiError as exc:
                    if exc.status != 0:  # a real answer (404...), not a restart
                        raise
                    job = None
                if job is not None:
                    if progress:
                        bar = _show(bar, job)
                    if job["status"] in FINISHED:
                        return job
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"job {job_id} has not finished after {timeout} s")
                time.sleep(poll)
        finally:
            if bar is not None:
                bar.close()


def _error_of(response: httpx2.Response) -> ApiError:
    try:
        body = response.json()
    except ValueError:
        body = None
    if isinstance(body, dict) and "detail" in body:
        detail = body["detail"]
        message = detail if isinstance(detail, str) else json.dumps(detail)
        errors = body.get("errors") if isinstance(body.get("errors"), list) else None
    else:
        message, errors = response.text.strip() or response.reason_phrase, None
    return ApiError(response.status_code, message, errors)


def _show(bar, job: dict[str, Any]):
    """Create or advance the tqdm bar of a job from its progress."""
    from tqdm.auto import tqdm

    p = job.get("progress") or {}
    total = p.get("iterations")
    if bar is None:
        bar = tqdm(total=total, desc=f"job {job['id'][:8]}", unit="it")
    if total and bar.total != total:
        bar.total = total
    done = int(p.get("iteration") or 0)
    if done > bar.n:
        bar.update(done - bar.n)
    post = {"status": job["status"]}
    if p.get("best_cost") is not None:
        post["best f"] = f"{p['best_cost']:.4g}"
    bar.set_postfix(post, refresh=True)
    return bar
