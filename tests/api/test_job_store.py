"""The SQLite job store: WAL mode, versioned schema, the queue's state changes, and a
database that survives a SIGKILL of the process writing it."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import pytest

from relocate.jobs import SCHEMA_VERSION, JobNotFound, JobStateError, JobStatus, JobStore
from relocate.jobs import store as store_module

REQUEST = {"kind": "optimize", "system": "serial", "options": {"particles": 3}}


def test_wal_mode_and_schema_version(store, tmp_path):
    assert store.schema_version == SCHEMA_VERSION
    db = sqlite3.connect(tmp_path / "jobs.db")
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    versions = [r[0] for r in db.execute("SELECT version FROM schema_version")]
    assert versions == list(range(1, SCHEMA_VERSION + 1))
    db.close()


def test_migrations_apply_to_an_older_database(tmp_path, monkeypatch):
    JobStore(tmp_path / "jobs.db").close()  # at the current version
    extra = (SCHEMA_VERSION + 1, "ALTER TABLE jobs ADD COLUMN note TEXT")
    monkeypatch.setattr(store_module, "MIGRATIONS", [*store_module.MIGRATIONS, extra])
    monkeypatch.setattr(store_module, "SCHEMA_VERSION", SCHEMA_VERSION + 1)
    s = JobStore(tmp_path / "jobs.db")
    assert s.schema_version == SCHEMA_VERSION + 1
    cols = [r[1] for r in s._db.execute("PRAGMA table_info(jobs)")]
    assert "note" in cols
    s.close()


def test_newer_schema_is_refused(tmp_path):
    JobStore(tmp_path / "jobs.db").close()
    db = sqlite3.connect(tmp_path / "jobs.db")
    db.execute("INSERT INTO schema_version VALUES (?, 'later')", (SCHEMA_VERSION + 5,))
    db.commit()
    db.close()
    with pytest.raises(RuntimeError, match="newer"):
        JobStore(tmp_path / "jobs.db")


def test_queue_order_and_claim(store):
    a = store.submit(REQUEST)
    b = store.submit(REQUEST)
    assert a.status == b.status == JobStatus.queued
    first = store.claim_next()
    assert first.id == a.id and first.status == JobStatus.running and first.attempts == 1
    assert first.started_at is not None
    assert store.claim_next().id == b.id
    assert store.claim_next() is None


def test_list_filter_and_paging(store):
    ids = [store.submit(REQUEST).id for _ in range(5)]
    store.claim_next()
    items, total = store.list(limit=2, offset=1)
    assert total == 5 and [j.id for j in items] == ids[::-1][1:3]  # newest first
    queued, n = store.list(JobStatus.queued)
    assert n == 4 and ids[0] not in [j.id for j in queued]
    _, n_running = store.list(JobStatus.running, limit=0)
    assert n_running == 1


def test_progress_finish_result(store):
    job = store.submit(REQUEST)
    store.claim_next()
    store.set_progress(job.id, {"iteration": 2, "iterations": 5, "best_cost": float("inf"),
                                "feasible_fraction": 0.5})
    info = store.get(job.id)
    assert info.progress.iteration == 2 and info.progress.best_cost is None  # inf: no JSON
    with pytest.raises(JobStateError, match="running"):
        store.result(job.id)
    store.finish(job.id, JobStatus.succeeded, result={"best_cost": 0.25, "nan": float("nan")})
    assert store.result(job.id) == {"best_cost": 0.25, "nan": None}
    assert store.get(job.id).finished_at is not None


def test_cancel_queued_running_finished(store):
    q = store.submit(REQUEST)
    r = store.submit(REQUEST)
    store.claim_next()  # q runs
    info = store.request_cancel(q.id)
    assert info.status == JobStatus.running and info.cancel_requested
    assert store.cancel_requested(q.id)
    assert store.request_cancel(r.id).status == JobStatus.cancelled
    with pytest.raises(JobStateError, match="already cancelled"):
        store.request_cancel(r.id)


def test_delete_only_finished_and_removes_folder(store):
    job = store.submit(REQUEST)
    folder = store.folder(job.id)
    folder.mkdir()
    (folder / "history.csv").write_text("k,f\n")
    with pytest.raises(JobStateError, match="only finished"):
        store.delete(job.id)
    store.request_cancel(job.id)
    store.delete(job.id)
    assert not folder.exists()
    with pytest.raises(JobNotFound):
        store.get(job.id)


def test_recover_requeues_running_and_cancels_requested(store):
    a = store.submit(REQUEST)
    b = store.submit(REQUEST)
    store.claim_next()
    store.claim_next()
    store.request_cancel(b.id)
    assert store.recover() == [a.id]
    assert store.get(a.id).status == JobStatus.queued
    assert store.get(b.id).status == JobStatus.cancelled
    again = store.claim_next()
    assert again.id == a.id and again.attempts == 2


def test_submitted_jobs_survive_reopening(tmp_path):
    s = JobStore(tmp_path / "jobs.db")
    ids = [s.submit(REQUEST).id for _ in range(3)]
    s.close()
    s = JobStore(tmp_path / "jobs.db")
    assert sorted(j.id for j in s.list()[0]) == sorted(ids)
    assert s.get(ids[0]).request == REQUEST
    s.close()


def test_sigkill_while_writing_leaves_a_sound_database(tmp_path):
    """A process hammering the store with progress updates is killed with SIGKILL: the
    database passes SQLite's integrity check and every committed job is there."""
    db = tmp_path / "jobs.db"
    script = textwrap.dedent(f"""
        from relocate.jobs import JobStore
        s = JobStore({str(db)!r})
        ids = [s.submit({{"k": i}}).id for i in range(20)]
        print("ready", flush=True)
        k = 0
        while True:
            k += 1
            for i in ids:
                s.set_progress(i, {{"iteration": k, "iterations": 10**9}})
            s.submit({{"k": k}})
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()
    s = JobStore(db)
    jobs, total = s.list(limit=1000)
    assert total >= 20
    assert all(j.status == JobStatus.queued for j in jobs)
    assert max(j.progress.iteration for j in jobs) >= 1
    s.close()


def test_a_version_1_store_is_migrated_with_its_jobs(tmp_path, monkeypatch):
    """A store written before crashes were counted (schema 1) opens at the current
    version; its jobs keep their requests and start with no crash and no completion."""
    monkeypatch.setattr(store_module, "MIGRATIONS", store_module.MIGRATIONS[:1])
    monkeypatch.setattr(store_module, "SCHEMA_VERSION", 1)
    old = JobStore(tmp_path / "jobs.db")
    job = old.submit(REQUEST)
    old.close()
    monkeypatch.undo()
    s = JobStore(tmp_path / "jobs.db")
    assert s.schema_version == SCHEMA_VERSION >= 2
    info = s.get(job.id)
    assert info.request == REQUEST and info.crashes == 0
    row = s._db.execute("SELECT crashes, completions FROM jobs").fetchone()
    assert tuple(row) == (0, 0)
    s.close()


def test_a_job_that_crashed_max_crashes_times_ends_failed(store):
    """recover() counts a crash for every job a dead server left running; at the limit
    the job fails with the reason instead of going back to the queue."""
    poison = store.submit(REQUEST)
    store.claim_next()
    assert store.recover(max_crashes=2) == [poison.id]
    info = store.get(poison.id)
    assert (info.status, info.crashes, info.attempts) == (JobStatus.queued, 1, 1)
    healthy = store.submit(REQUEST)
    assert store.claim_next().id == poison.id
    assert store.recover(max_crashes=2) == []
    info = store.get(poison.id)
    assert (info.status, info.crashes, info.attempts) == (JobStatus.failed, 2, 2)
    assert info.error == ("the server died while running this job in 2 attempts (the limit "
                          "is 2 crashes): it is not run again; the server log has its last "
                          "messages")
    assert store.get(healthy.id).status == JobStatus.queued  # never ran: no crash
    assert store.get(healthy.id).crashes == 0
    with pytest.raises(ValueError, match="max_crashes"):
        store.recover(max_crashes=0)


def test_completions_are_counted(store):
    a, b = store.submit(REQUEST), store.submit(REQUEST)
    store.claim_next()
    store.finish(a.id, JobStatus.succeeded, result={"best_cost": 1.0})
    store.request_cancel(b.id)
    counts = dict(store._db.execute("SELECT id, completions FROM jobs"))
    assert counts == {a.id: 1, b.id: 1}
