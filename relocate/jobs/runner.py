"""The job runner: a bounded number of worker threads taking jobs from the store.

Each worker claims the oldest queued job (an atomic update of the database), runs the
task in the job's folder and records the outcome. The task reports progress through a
callback (written to the store, so every API process and client sees it) and polls a
cancellation predicate between iterations.

Durability
    The queue is the database. On start the runner gives jobs that a dead server left
    ``running`` back to the queue; the task resumes them from ``checkpoint.json`` in
    their folder. A graceful stop asks running tasks to stop at their next iteration and
    requeues them the same way. A lock file beside the database keeps a second server off
    the same store (the kernel releases it when a process dies, even by SIGKILL).

Threads, not processes
    The task's heavy lifting is numpy and joblib (which has its own worker processes);
    threads die with the server, so a killed server leaves no orphan writing into a job
    folder that its successor resumes.
"""

from __future__ import annotations

import logging
import os
import threading
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .models import JobInfo, JobStatus
from .store import DEFAULT_MAX_CRASHES, JobStore

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

__all__ = ["Runner", "TaskFunction", "StoreLocked"]

log = logging.getLogger("relocate.jobs")

#: ``task(request, workdir, progress=None, should_cancel=None) -> result dict``
TaskFunction = Callable[..., dict[str, Any]]


class StoreLocked(RuntimeError):
    """Another runner (another server process) uses this job store."""


def _default_task(request, workdir, progress=None, should_cancel=None):
    from ..tasks import run_task  # imported late: the computation is heavy to import

    return run_task(request, workdir, progress=progress, should_cancel=should_cancel)


class Runner:
    """Runs the jobs of ``store`` in ``concurrency`` worker threads.

    Parameters
    ----------
    store : the job store (the queue)
    concurrency : jobs running at once; 0 accepts and keeps jobs without running them
    task : the computation, ``task(request, workdir, progress, should_cancel) -> dict``;
        default :func:`relocate.tasks.run_task`
    poll : seconds between looks at the queue when nobody notifies (another process may
        have added jobs)
    max_crashes : a job the server died in this many times is failed on the next start
        instead of run again (JobStore.recover)

    Notes
    -----
    A job whose task raises ``ValueError`` failed on its input; any other exception
    also fails the job, with the exception's message (the traceback goes to the log).
    An exception while a cancellation is pending counts as the cancellation.
    """

    def __init__(self, store: JobStore, concurrency: int = 1, task: TaskFunction | None = None,
                 poll: float = 1.0, max_crashes: int = DEFAULT_MAX_CRASHES):
        if concurrency < 0:
            raise ValueError(f"concurrency must be >= 0, not {concurrency}")
        if max_crashes < 1:
            raise ValueError(f"max_crashes must be >= 1, not {max_crashes}")
        self.max_crashes = int(max_crashes)
        self.store = store
        self.concurrency = int(concurrency)
        self.task = task or _default_task
        self.poll = float(poll)
        self._wake = threading.Condition()
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self._running: dict[str, threading.Event] = {}
        self._running_lock = threading.Lock()
        self._lock_file = None

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> list[str]:
        """Lock the store, requeue jobs a dead server left running (failing those it died
        in ``max_crashes`` times), start the workers.

        Returns the ids of the requeued jobs."""
        self._acquire_lock()
        resumed = self.store.recover(self.max_crashes)
        for jid in resumed:
            log.info("job %s was running when the server stopped: it resumes", jid)
        self._stopping.clear()
        for k in range(self.concurrency):
            t = threading.Thread(target=self._work, name=f"relocate-job-{k}", daemon=True)
            t.start()
            self._threads.append(t)
        return resumed

    def stop(self, timeout: float | None = 30.0) -> None:
        """Ask running jobs to stop at their next iteration (they go back to the queue
        and resume on the next start) and wait for the workers."""
        self._stopping.set()
        with self._wake:
            self._wake.notify_all()
        for t in self._threads:
            t.join(timeout)
        self._threads.clear()
        self._release_lock()

    def notify(self) -> None:
        """Tell idle workers that a job was queued."""
        with self._wake:
            self._wake.notify()

    @property
    def running(self) -> list[str]:
        """Ids of the jobs running in this runner."""
        with self._running_lock:
            return list(self._running)

    def cancel(self, job_id: str) -> None:
        """Signal a running job of this runner to stop (the store records the request)."""
        with self._running_lock:
            event = self._running.get(job_id)
        if event is not None:
            event.set()

    def _acquire_lock(self) -> None:
        if fcntl is None or self._lock_file is not None:
            return
        path = self.store.path.with_name(self.store.path.name + ".lock")
        fh = open(path, "a+")  # noqa: SIM115 - held for the runner's lifetime
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise StoreLocked(f"{self.store.path} is used by another relocate server "
                              f"(lock {path})") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._lock_file = fh

    def _release_lock(self) -> None:
        if self._lock_file is not None:
            fcntl.flock(self._lock_file, fcntl.LOCK_UN)
            self._lock_file.close()
            self._lock_file = None

    # ----------------------------------------------------------------- work
    def _work(self) -> None:
        while not self._stopping.is_set():
            try:
                job = self.store.claim_next()
            except Exception:  # a locked or broken db: log, wait, try again
                log.exception("could not take a job from the queue")
                job = None
            if job is None:
                with self._wake:
                    self._wake.wait(self.poll)
                continue
            self.run_one(job)

    def run_one(self, job: JobInfo) -> JobStatus:
        """Run a claimed (``running``) job to its end and record the outcome."""
        cancel = threading.Event()
        if job.cancel_requested:
            cancel.set()
        with self._running_lock:
            self._running[job.id] = cancel
        workdir = self.store.folder(job.id)
        workdir.mkdir(parents=True, exist_ok=True)

        def progress(data: dict[str, Any]) -> None:
            try:
                self.store.set_progress(job.id, data)
            except Exception:  # progress is informative: never kill the job for it
                log.exception("job %s: could not record progress %r", job.id, data)

        def should_cancel() -> bool:
            if cancel.is_set() or self._stopping.is_set():
                return True
            if self.store.cancel_requested(job.id):
                cancel.set()
                return True
            return False

        try:
            log.info("job %s: started (attempt %d)", job.id, job.attempts)
            result = self.task(job.request, Path(workdir), progress=progress,
                               should_cancel=should_cancel)
        except BaseException as exc:  # noqa: BLE001 - every outcome is recorded
            status = self._failed(job, exc, cancel)
            if not isinstance(exc, Exception):
                raise
            return status
        finally:
            with self._running_lock:
                self._running.pop(job.id, None)
        if not isinstance(result, dict):
            self.store.finish(job.id, JobStatus.failed,
                              error=f"the task returned {type(result).__name__}, not a dict")
            return JobStatus.failed
        try:
            self.store.finish(job.id, JobStatus.succeeded, result=result)
        except (TypeError, ValueError) as exc:
            self.store.finish(job.id, JobStatus.failed,
                              error=f"the result is not JSON data: {exc}")
            return JobStatus.failed
        log.info("job %s: succeeded", job.id)
        return JobStatus.succeeded

    def _failed(self, job: JobInfo, exc: BaseException, cancel: threading.Event) -> JobStatus:
        if cancel.is_set() or self.store.cancel_requested(job.id):
            self.store.finish(job.id, JobStatus.cancelled, error="cancelled by the client")
            log.info("job %s: cancelled", job.id)
            return JobStatus.cancelled
        if self._stopping.is_set():
            self.store.requeue(job.id)  # resumes from its checkpoint on the next start
            log.info("job %s: interrupted by the shutdown, back in the queue", job.id)
            return JobStatus.queued
        if isinstance(exc, ValueError):
            message = str(exc) or type(exc).__name__
        else:
            message = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            log.error("job %s failed:\n%s", job.id,
                      "".join(traceback.format_exception(exc)))
        self.store.finish(job.id, JobStatus.failed, error=message)
        return JobStatus.failed
