"""The runner's queue logic in-process, with the small real task of conftest.py:
bounded concurrency, cancellation, failures, graceful stop and resume, the store lock."""

from __future__ import annotations

import json
import threading
import time

import pytest

from relocate.jobs import JobStatus, JobStore, Runner, StoreLocked


def request(**options):
    return {"kind": "optimize", "system": "serial",
            "options": {"particles": 4, "iterations": 5, "seed": 1, **options}}


def wait_for(predicate, timeout=10.0, step=0.01):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    raise AssertionError("condition not reached in time")


def finished(store, job_id):
    return lambda: store.get(job_id).status in (JobStatus.succeeded, JobStatus.failed,
                                                JobStatus.cancelled)


def test_runs_a_job_with_progress_and_result(store, small_task):
    runner = Runner(store, concurrency=1, task=small_task, poll=0.05)
    runner.start()
    try:
        job = store.submit(request())
        runner.notify()
        wait_for(finished(store, job.id))
    finally:
        runner.stop()
    info = store.get(job.id)
    assert info.status == JobStatus.succeeded
    assert info.progress.iteration == info.progress.iterations == 5
    assert store.result(job.id)["best_cost"] == pytest.approx(info.progress.best_cost)
    assert (store.folder(job.id) / "history.csv").is_file()


def test_concurrency_one_second_job_waits_queued(store, small_task):
    seen = []
    lock = threading.Lock()
    active = [0]

    def task(req, workdir, progress=None, should_cancel=None):
        with lock:
            active[0] += 1
            seen.append(active[0])
        try:
            return small_task(req, workdir, progress, should_cancel)
        finally:
            with lock:
                active[0] -= 1

    runner = Runner(store, concurrency=1, task=task, poll=0.05)
    runner.start()
    try:
        a = store.submit(request(delay=0.05))
        b = store.submit(request(delay=0.05))
        runner.notify()
        wait_for(lambda: store.get(a.id).status == JobStatus.running)
        assert store.get(b.id).status == JobStatus.queued
        wait_for(finished(store, b.id))
    finally:
        runner.stop()
    assert max(seen) == 1
    assert store.get(a.id).finished_at <= store.get(b.id).started_at


def test_two_workers_run_two_jobs_at_once(store, small_task):
    runner = Runner(store, concurrency=2, task=small_task, poll=0.05)
    runner.start()
    try:
        a = store.submit(request(delay=0.1))
        b = store.submit(request(delay=0.1))
        runner.notify()
        runner.notify()
        wait_for(lambda: len(runner.running) == 2)
        wait_for(finished(store, a.id))
        wait_for(finished(store, b.id))
    finally:
        runner.stop()


def test_cancel_a_running_job(store, small_task):
    runner = Runner(store, concurrency=1, task=small_task, poll=0.05)
    runner.start()
    try:
        job = store.submit(request(iterations=200, delay=0.02))
        runner.notify()
        wait_for(lambda: store.get(job.id).progress.iteration >= 2)
        store.request_cancel(job.id)
        wait_for(finished(store, job.id))
    finally:
        runner.stop()
    info = store.get(job.id)
    assert info.status == JobStatus.cancelled and info.progress.iteration < 200


def test_failures_are_recorded_with_their_message(store, small_task):
    runner = Runner(store, concurrency=1, task=small_task, poll=0.05)
    runner.start()
    try:
        bad = store.submit(request(fail="value"))
        broken = store.submit(request(fail="runtime"))
        runner.notify()
        wait_for(finished(store, broken.id))
    finally:
        runner.stop()
    assert store.get(bad.id).status == JobStatus.failed
    assert store.get(bad.id).error == "planted failure"
    assert store.get(broken.id).error == "RuntimeError: planted failure"


def test_graceful_stop_requeues_and_the_next_runner_resumes(tmp_path, small_task):
    """A stop in the middle of a job puts it back in the queue; a new runner on the same
    database resumes it from its checkpoint: it computes only the iterations after the
    checkpoint (each of the 12 is computed exactly once over both runners, which a
    restart from scratch would not do) and ends with the result of an uninterrupted run
    with the same seed."""
    store = JobStore(tmp_path / "a" / "jobs.db")
    runner = Runner(store, concurrency=1, task=small_task, poll=0.05)
    runner.start()
    job = store.submit(request(iterations=12, delay=0.03))
    runner.notify()
    wait_for(lambda: store.get(job.id).progress.iteration >= 4)
    runner.stop()
    info = store.get(job.id)
    assert info.status == JobStatus.queued and 4 <= info.progress.iteration < 12
    computed = store.folder(job.id) / "computed.txt"
    stopped_at = len(computed.read_text().split())
    assert stopped_at == info.progress.iteration
    store.close()

    store = JobStore(tmp_path / "a" / "jobs.db")
    runner = Runner(store, concurrency=1, task=small_task, poll=0.05)
    runner.start()
    try:
        wait_for(finished(store, job.id))
    finally:
        runner.stop()
    resumed = store.get(job.id)
    assert resumed.status == JobStatus.succeeded and resumed.attempts == 2
    assert computed.read_text().split() == [str(k) for k in range(1, 13)]
    reference = small_task(request(iterations=12, delay=0.0), _mk(tmp_path / "ref"))
    assert store.result(job.id) == reference
    store.close()


def _mk(path):
    path.mkdir(parents=True)
    return path


def test_start_resumes_jobs_left_running(store, small_task):
    job = store.submit(request())
    store.claim_next()  # as if a server died while running it
    runner = Runner(store, concurrency=1, task=small_task, poll=0.05)
    assert runner.start() == [job.id]
    try:
        wait_for(finished(store, job.id))
    finally:
        runner.stop()
    assert store.get(job.id).status == JobStatus.succeeded


def test_concurrency_zero_keeps_jobs_queued(store, small_task):
    runner = Runner(store, concurrency=0, task=small_task)
    runner.start()
    try:
        job = store.submit(request())
        runner.notify()
        time.sleep(0.2)
        assert store.get(job.id).status == JobStatus.queued
    finally:
        runner.stop()


def test_a_second_runner_on_the_same_store_is_refused(store, tmp_path):
    runner = Runner(store, concurrency=0)
    runner.start()
    other = JobStore(tmp_path / "jobs.db")
    try:
        with pytest.raises(StoreLocked):
            Runner(other, concurrency=0).start()
    finally:
        runner.stop()
        other.close()
    again = Runner(store, concurrency=0)  # the lock is released by stop()
    again.start()
    again.stop()


@pytest.mark.slow
def test_results_name_artifacts_relative_to_the_job_folder(real_tasks, tmp_path):
    """A parallel inversion's result names its files by their names in the job's folder;
    no string of the result carries the server's path (it did, absolute, before)."""
    workdir = tmp_path / "job"
    result = real_tasks.run_task({"kind": "invert", "system": "parallel",
                                  "output": "rigid", "method": "classical"}, workdir)
    assert result["status"] == "ok"
    assert result["artifacts"] == ["inversion.csv", "error.png", "errors.csv"]
    assert all((workdir / name).is_file() for name in result["artifacts"])
    assert str(tmp_path) not in json.dumps(result)
