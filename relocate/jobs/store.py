"""The durable job store: one SQLite file in WAL mode, with a versioned schema.

The database is the queue: a submitted job is a committed row before the client gets its
id, so nothing a client submitted is lost when the server dies. Every state change is
one transaction, so a SIGKILL at any moment leaves either the old or the new state.
Each job has its own folder ``<root>/<id>`` beside the database (``root`` is the
database's folder) where the task writes its checkpoint, result and figures.

Schema versions live in the table ``schema_version``; :data:`MIGRATIONS` lists the
SQL that brings a database from version ``k - 1`` to ``k``. Opening a database applies
the missing ones in order, so a newer relocate opens an older store.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import threading
import uuid
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ..report import to_jsonable
from .models import FINISHED, JobInfo, JobProgress, JobStatus

__all__ = ["JobStore", "JobNotFound", "JobStateError", "MIGRATIONS", "SCHEMA_VERSION",
           "DEFAULT_MAX_CRASHES", "canonical_json"]

#: (version, SQL script): migrations from version - 1 to version, applied in order
MIGRATIONS: list[tuple[int, str]] = [
    (1, """
        CREATE TABLE jobs (
            seq INTEGER PRIMARY KEY AUTOINCREMENT,
            id TEXT NOT NULL UNIQUE,
            kind TEXT NOT NULL,
            status TEXT NOT NULL,
            request TEXT NOT NULL,
            progress TEXT,
            result TEXT,
            error TEXT,
            cancel_requested INTEGER NOT NULL DEFAULT 0,
            attempts INTEGER NOT NULL DEFAULT 0,
            created_at TEXT NOT NULL,
            started_at TEXT,
            finished_at TEXT
        );
        CREATE INDEX jobs_status ON jobs (status, seq);
    """),
    # 2: crashes (attempts the server died in: poison jobs end after max_crashes) and
    # completions (times the job was recorded finished: 1 for every finished job)
    (2, """
        ALTER TABLE jobs ADD COLUMN crashes INTEGER NOT NULL DEFAULT 0;
        ALTER TABLE jobs ADD COLUMN completions INTEGER NOT NULL DEFAULT 0;
    """),
]

#: attempts a job may crash the server in before recover() fails it (Settings.max_crashes)
DEFAULT_MAX_CRASHES = 3
SCHEMA_VERSION = MIGRATIONS[-1][0]


class JobNotFound(KeyError):
    """No job with this id."""

    def __str__(self) -> str:
        return f"no job with id {self.args[0]!r}"


class JobStateError(RuntimeError):
    """The job is not in a state that allows the operation (answered with 409)."""


def canonical_json(data: Any) -> str:
    """The canonical JSON text of JSON data: compact separators, keys in their given
    order, floats as Python's shortest round-trip repr (so ``json.loads`` gives back the
    same floats bit for bit). ValueError for NaN, +/-Inf or anything that is not JSON
    data (a numpy array, a set...): nothing is converted silently."""
    try:
        return json.dumps(data, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    except TypeError as exc:
        raise ValueError(f"not JSON data: {exc}") from exc
    except ValueError as exc:  # NaN / Infinity
        raise ValueError(f"not JSON data: {exc}") from exc


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


class JobStore:
    """Jobs in a SQLite database at ``path`` (created with its folder when missing).

    Parameters
    ----------
    path : the database file; the job folders are created beside it
    timeout : seconds to wait for a lock held by another connection

    Notes
    -----
    One connection serves all threads of the process, guarded by a lock (SQLite
    serializes writers anyway); WAL mode lets other processes read while a job writes
    its progress. ``synchronous=FULL`` makes every commit durable.
    """

    def __init__(self, path: str | Path, timeout: float = 30.0):
        self.path = Path(path).expanduser().resolve()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.root = self.path.parent
        self._lock = threading.RLock()
        self._db = sqlite3.connect(self.path, timeout=timeout, isolation_level=None,
                                   check_same_thread=False)
        self._db.row_factory = sqlite3.Row
        mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        if mode.lower() != "wal":
            raise RuntimeError(f"{self.path}: SQLite refused WAL mode (got {mode!r})")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._migrate()

    # ----------------------------------------------------------------- schema
    def _migrate(self) -> None:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                self._db.execute(
                    "CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL, "
                    "applied_at TEXT NOT NULL)")
                row = self._db.execute("SELECT MAX(version) FROM schema_version").fetchone()
                current = row[0] or 0
                if current > SCHEMA_VERSION:
                    raise RuntimeError(
                        f"{self.path}: schema version {current} is newer than this "
                        f"relocate's {SCHEMA_VERSION}")
                for version, script in MIGRATIONS:
                    if version > current:
                        for statement in script.split(";"):
                            if statement.strip():
                                self._db.execute(statement)
                        self._db.execute("INSERT INTO schema_version VALUES (?, ?)",
                                         (version, _now()))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    @property
    def schema_version(self) -> int:
        """The version of the database's schema."""
        with self._lock:
            return self._db.execute("SELECT MAX(version) FROM schema_version").fetchone()[0]

    def close(self) -> None:
        """Close the connection (checkpointing the WAL into the database file)."""
        with self._lock:
            self._db.close()

    # ----------------------------------------------------------------- helpers
    def _row(self, job_id: str) -> sqlite3.Row:
        row = self._db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        if row is None:
            raise JobNotFound(job_id)
        return row

    @staticmethod
    def _info(row: sqlite3.Row) -> JobInfo:
        progress = json.loads(row["progress"]) if row["progress"] else {}
        return JobInfo(
            id=row["id"], kind=row["kind"], status=JobStatus(row["status"]),
            progress=JobProgress.model_validate(progress),
            created_at=row["created_at"], started_at=row["started_at"],
            finished_at=row["finished_at"], error=row["error"],
            cancel_requested=bool(row["cancel_requested"]), attempts=row["attempts"],
            crashes=row["crashes"] if "crashes" in row.keys() else 0,  # schema 1: none
            request=json.loads(row["request"]))

    def folder(self, job_id: str) -> Path:
        """The folder of a job (``<root>/<id>``); it may not exist yet."""
        return self.root / job_id

    # ----------------------------------------------------------------- API
    def submit(self, request: dict[str, Any], kind: str | None = None) -> JobInfo:
        """Store a new queued job for ``request`` and return it.

        ``request`` must be JSON data already (what ``JobRequest.model_dump(mode="json")``
        gives): it is stored as its canonical JSON text (:func:`canonical_json`) and
        never rewritten, so the task runs exactly the request that was validated. A
        value JSON cannot carry (NaN, +/-Inf, an object that is not JSON data) raises
        ValueError instead of being converted."""
        text = canonical_json(request)
        job_id = uuid.uuid4().hex
        kind = kind or str(request.get("kind", "optimize"))
        with self._lock:
            self._db.execute(
                "INSERT INTO jobs (id, kind, status, request, created_at) "
                "VALUES (?, ?, ?, ?, ?)",
                (job_id, kind, JobStatus.queued.value, text, _now()))
            return self._info(self._row(job_id))

    def request_text(self, job_id: str) -> str:
        """The stored request of a job, as the JSON text kept in the database."""
        with self._lock:
            return self._row(job_id)["request"]

    def get(self, job_id: str) -> JobInfo:
        """The job ``job_id``; raises JobNotFound."""
        with self._lock:
            return self._info(self._row(job_id))

    def list(self, status: JobStatus | Iterable[JobStatus] | None = None, limit: int = 50,
             offset: int = 0) -> tuple[list[JobInfo], int]:
        """A page of jobs, newest first, and the number of jobs matching ``status``."""
        where, args = "", []
        if status is not None:
            states = [status] if isinstance(status, str) else list(status)
            where = f"WHERE status IN ({', '.join('?' * len(states))})"
            args = [JobStatus(s).value for s in states]
        with self._lock:
            total = self._db.execute(f"SELECT COUNT(*) FROM jobs {where}", args).fetchone()[0]
            rows = self._db.execute(
                f"SELECT * FROM jobs {where} ORDER BY seq DESC LIMIT ? OFFSET ?",
                [*args, int(limit), int(offset)]).fetchall()
        return [self._info(r) for r in rows], int(total)

    def claim_next(self) -> JobInfo | None:
        """Atomically move the oldest queued job to ``running`` and return it."""
        with self._lock:
            row = self._db.execute(
                "UPDATE jobs SET status = ?, started_at = COALESCE(started_at, ?), "
                "attempts = attempts + 1 WHERE seq = (SELECT seq FROM jobs WHERE status = ? "
                "ORDER BY seq LIMIT 1) RETURNING *",
                (JobStatus.running.value, _now(), JobStatus.queued.value)).fetchone()
            return None if row is None else self._info(row)

    def set_progress(self, job_id: str, progress: dict[str, Any]) -> None:
        """Record the progress of a running job."""
        data = JobProgress.model_validate(to_jsonable(progress)).model_dump()
        with self._lock:
            self._db.execute("UPDATE jobs SET progress = ? WHERE id = ?",
                             (json.dumps(to_jsonable(data)), job_id))

    def finish(self, job_id: str, status: JobStatus, result: dict[str, Any] | None = None,
               error: str | None = None) -> JobInfo:
        """Move a job to a finished state, with its result or its error message."""
        if status not in FINISHED:
            raise ValueError(f"{status} is not a finished state")
        text = None if result is None else json.dumps(to_jsonable(result), allow_nan=False)
        with self._lock:
            self._db.execute(
                "UPDATE jobs SET status = ?, result = ?, error = ?, finished_at = ?, "
                "completions = completions + 1 WHERE id = ?",
                (JobStatus(status).value, text, error, _now(), job_id))
            return self._info(self._row(job_id))

    def requeue(self, job_id: str) -> None:
        """Put a running job back in the queue (it resumes from its checkpoint)."""
        with self._lock:
            self._db.execute("UPDATE jobs SET status = ? WHERE id = ? AND status = ?",
                             (JobStatus.queued.value, job_id, JobStatus.running.value))

    def recover(self, max_crashes: int = DEFAULT_MAX_CRASHES) -> list[str]:
        """After a restart: jobs left ``running`` by a dead server crashed in their
        attempt. Each gets one more ``crashes``; one whose cancellation was asked is
        cancelled, one that has crashed ``max_crashes`` times is failed with the reason
        (a poison job: it would kill every server that runs it), the others go back to
        the queue. Returns the requeued ids."""
        if max_crashes < 1:
            raise ValueError(f"max_crashes must be >= 1, not {max_crashes}")
        now = _now()
        running = JobStatus.running.value
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                self._db.execute("UPDATE jobs SET crashes = crashes + 1 WHERE status = ?",
                                 (running,))
                self._db.execute(
                    "UPDATE jobs SET status = ?, finished_at = ?, error = ?, "
                    "completions = completions + 1 WHERE status = ? AND cancel_requested = 1",
                    (JobStatus.cancelled.value, now, "cancelled by the client", running))
                self._db.execute(
                    "UPDATE jobs SET status = ?, finished_at = ?, completions = completions "
                    "+ 1, error = 'the server died while running this job in ' || crashes "
                    "|| ' attempts (the limit is ' || ? || ' crashes): it is not run "
                    "again; the server log has its last messages' "
                    "WHERE status = ? AND crashes >= ?",
                    (JobStatus.failed.value, now, max_crashes, running, max_crashes))
                rows = self._db.execute(
                    "UPDATE jobs SET status = ? WHERE status = ? RETURNING id",
                    (JobStatus.queued.value, running)).fetchall()
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return [r["id"] for r in rows]

    def request_cancel(self, job_id: str) -> JobInfo:
        """Cancel a job: a queued one at once, a running one at its next iteration.

        Raises JobStateError for a finished job."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                info = self._info(self._row(job_id))
                if info.status in FINISHED:
                    raise JobStateError(f"job {job_id} is already {info.status.value}")
                if info.status == JobStatus.queued:
                    self._db.execute(
                        "UPDATE jobs SET status = ?, cancel_requested = 1, finished_at = ?, "
                        "error = ?, completions = completions + 1 WHERE id = ?",
                        (JobStatus.cancelled.value, _now(), "cancelled by the client",
                         job_id))
                else:
                    self._db.execute("UPDATE jobs SET cancel_requested = 1 WHERE id = ?",
                                     (job_id,))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            return self._info(self._row(job_id))

    def cancel_requested(self, job_id: str) -> bool:
        """Whether the client asked to cancel the job."""
        with self._lock:
            row = self._db.execute("SELECT cancel_requested FROM jobs WHERE id = ?",
                                   (job_id,)).fetchone()
        return bool(row and row[0])

    def result(self, job_id: str) -> dict[str, Any]:
        """The result of a succeeded job; JobStateError for any other state."""
        with self._lock:
            row = self._row(job_id)
        status = JobStatus(row["status"])
        if status != JobStatus.succeeded:
            why = f": {row['error']}" if row["error"] else ""
            raise JobStateError(f"job {job_id} is {status.value}, it has no result{why}")
        return json.loads(row["result"])

    def delete(self, job_id: str) -> None:
        """Delete a finished job and its folder; JobStateError for an unfinished one."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                status = JobStatus(self._row(job_id)["status"])
                if status not in FINISHED:
                    raise JobStateError(
                        f"job {job_id} is {status.value}: cancel it first, only finished "
                        "jobs can be deleted")
                self._db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        shutil.rmtree(self.folder(job_id), ignore_errors=True)
