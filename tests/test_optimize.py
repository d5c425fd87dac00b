"""The particle swarm: seeds, checkpoints, boundary handling, scale-out through joblib."""

import json

import numpy as np
import pytest

from relocate.relocation.criterion import SerialObjective
from relocate.relocation.swarm import (
    CheckpointMismatch,
    OptimizationCancelled,
    ParallelConfig,
    SwarmOptions,
    load_checkpoint,
    particle_swarm,
)
from relocate.systems import preset

OPTS = SwarmOptions(particles=10, iterations=4, seed=11)


@pytest.fixture(scope="module")
def objective():
    return SerialObjective(preset("serial-paper"))


@pytest.fixture(scope="module")
def reference(objective):
    lo, hi = objective.bounds
    return particle_swarm(objective, lo, hi, OPTS)


def _costs(res):
    return [h["best_cost"] for h in res.history]


def test_same_seed_same_result(objective, reference):
    lo, hi = objective.bounds
    again = particle_swarm(objective, lo, hi, OPTS)
    assert again.best_cost == reference.best_cost
    np.testing.assert_array_equal(again.best_parameters, reference.best_parameters)
    other = particle_swarm(objective, lo, hi, SwarmOptions(particles=10, iterations=1, seed=12))
    first = particle_swarm(objective, lo, hi, SwarmOptions(particles=10, iterations=1, seed=11))
    assert other.history[0]["best_parameters"] != first.history[0]["best_parameters"]


def test_result_improves_and_stays_in_bounds(objective, reference):
    lo, hi = objective.bounds
    costs = _costs(reference)
    assert all(b <= a for a, b in zip(costs, costs[1:], strict=False))
    assert np.all(reference.best_parameters >= lo) and np.all(reference.best_parameters <= hi)
    assert reference.best_cost < 0.01  # a minimum-phase output beats S1's centimetres


class Recording:
    """The criterion, recording every batch of positions it evaluates."""

    def __init__(self, objective):
        self.objective, self.batches = objective, []

    def __call__(self, positions):
        self.batches.append(np.array(positions))
        return self.objective(positions)


def _assert_same_state(a, b):
    assert a.iteration == b.iteration
    for name in ("position", "velocity", "pbest_pos", "pbest_cost", "best_pos"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.best_cost == b.best_cost
    assert a.rng_state == b.rng_state
    assert a.history == b.history


def test_resume_continues_the_interrupted_state_and_evaluates_only_the_rest(objective,
                                                                           tmp_path):
    """A run cancelled after 2 of 4 iterations, then resumed from its checkpoint:

    - the state restored from the checkpoint (positions, velocities, personal and global
      bests, the generator's state, the history) equals the state in memory at the
      interruption, which is that of an uninterrupted run after 2 iterations;
    - the resumed run evaluates exactly the 2 remaining iterations (20 particles), the
      same positions as the uninterrupted run's iterations 3 and 4, and ends with its
      result. A resume that ignored the checkpoint would evaluate 4 iterations."""
    lo, hi = objective.bounds
    whole = Recording(objective)
    reference = particle_swarm(whole, lo, hi, OPTS)
    assert len(whole.batches) == OPTS.iterations and reference.resumed_from == 0
    assert reference.evaluations == OPTS.iterations * OPTS.particles

    ckpt = tmp_path / "checkpoint.json"
    first = Recording(objective)
    with pytest.raises(OptimizationCancelled) as stop:
        particle_swarm(first, lo, hi, OPTS, checkpoint=ckpt,
                       cancel=lambda: len(first.batches) >= 2)
    at_stop = stop.value.state
    assert at_stop.iteration == 2 and len(first.batches) == 2
    np.testing.assert_array_equal(at_stop.position, whole.batches[1])
    assert [h["best_cost"] for h in at_stop.history] == _costs(reference)[:2]
    _assert_same_state(load_checkpoint(ckpt), at_stop)

    rest = Recording(objective)
    resumed = particle_swarm(rest, lo, hi, OPTS, checkpoint=ckpt)
    assert len(rest.batches) == OPTS.iterations - 2
    assert resumed.resumed_from == 2
    assert resumed.evaluations == (OPTS.iterations - 2) * OPTS.particles
    for got, expected in zip(rest.batches, whole.batches[2:], strict=True):
        np.testing.assert_array_equal(got, expected)
    assert resumed.best_cost == reference.best_cost
    np.testing.assert_array_equal(resumed.best_parameters, reference.best_parameters)
    assert _costs(resumed) == _costs(reference)

    done = Recording(objective)  # a finished run's checkpoint: nothing left to evaluate
    again = particle_swarm(done, lo, hi, OPTS, checkpoint=ckpt)
    assert done.batches == [] and again.evaluations == 0
    assert again.best_cost == reference.best_cost


@pytest.fixture
def interrupted_checkpoint(objective, tmp_path):
    lo, hi = objective.bounds
    ckpt = tmp_path / "checkpoint.json"
    calls = []
    with pytest.raises(OptimizationCancelled):
        particle_swarm(objective, lo, hi, OPTS, checkpoint=ckpt, meta={"request": {"n": 1}},
                       callback=calls.append, cancel=lambda: len(calls) >= 1)
    return ckpt


def test_a_checkpoint_of_another_request_is_refused(objective, interrupted_checkpoint):
    lo, hi = objective.bounds
    never = Recording(objective)
    for options, meta in [(SwarmOptions(particles=10, iterations=4, seed=5), {"request":
                                                                              {"n": 1}}),
                          (OPTS, {"request": {"n": 2}}),
                          (OPTS, None)]:
        with pytest.raises(CheckpointMismatch, match="different problem or options"):
            particle_swarm(never, lo, hi, options, checkpoint=interrupted_checkpoint,
                           meta=meta)
    with pytest.raises(CheckpointMismatch, match="different problem"):
        particle_swarm(never, lo, 0.5 * (lo + hi), OPTS, checkpoint=interrupted_checkpoint,
                       meta={"request": {"n": 1}})
    assert never.batches == []  # refused before any work


def test_a_checkpoint_of_another_version_is_refused(objective, interrupted_checkpoint,
                                                    monkeypatch):
    import relocate.relocation.swarm as optimize

    lo, hi = objective.bounds
    monkeypatch.setattr(optimize, "__version__", "99.0")
    with pytest.raises(CheckpointMismatch,
                       match=r"written by relocate \S+, this is relocate 99\.0"):
        particle_swarm(objective, lo, hi, OPTS, checkpoint=interrupted_checkpoint,
                       meta={"request": {"n": 1}})
    monkeypatch.undo()
    data = json.loads(interrupted_checkpoint.read_text())
    data["checkpoint_version"] = 1  # the format before fingerprints
    interrupted_checkpoint.write_text(json.dumps(data))
    with pytest.raises(CheckpointMismatch, match="format version 1"):
        particle_swarm(objective, lo, hi, OPTS, checkpoint=interrupted_checkpoint,
                       meta={"request": {"n": 1}})


def test_two_runs_in_one_process_do_not_share_random_state(objective, reference):
    lo, hi = objective.bounds
    np.random.seed(0)  # noqa: NPY002  (the legacy global state is what must not matter)
    a = particle_swarm(objective, lo, hi, OPTS)
    np.random.random(1000)  # noqa: NPY002  (global state disturbed: no effect)
    assert a.best_cost == reference.best_cost


def test_reflective_boundaries_keep_particles_inside_and_apart():
    """A criterion pulling every particle beyond the upper bound: positions stay inside
    the box and are not collapsed onto one point (pyswarms' 'random' strategy would)."""
    lo, hi = np.zeros(3), np.ones(3)
    seen = []

    def evaluator(p):
        seen.append(p.copy())
        return np.sum((p - 5.0) ** 2, axis=1)

    particle_swarm(evaluator, lo, hi, SwarmOptions(particles=16, iterations=6, seed=1))
    allp = np.concatenate(seen)
    assert np.all(allp >= lo) and np.all(allp <= hi)
    last = seen[-1]
    assert np.unique(np.round(last, 12), axis=0).shape[0] > 1


def test_cancel_and_callback(objective):
    lo, hi = objective.bounds
    infos = []
    with pytest.raises(OptimizationCancelled):
        particle_swarm(objective, lo, hi, OPTS, callback=infos.append,
                       cancel=lambda: len(infos) >= 1)
    assert len(infos) == 1
    assert 0.0 <= infos[0].feasible_fraction <= 1.0
    assert infos[0].iteration == 1 and infos[0].iterations == OPTS.iterations


def test_diverging_candidates_do_not_stop_the_swarm():
    """Every feasible particle 'diverges' (bound far below the bounded solutions): the
    swarm still completes all iterations with the default value."""
    obj = SerialObjective(preset("serial-paper"), bound=1e-5)
    lo, hi = obj.bounds
    res = particle_swarm(obj, lo, hi, SwarmOptions(particles=10, iterations=2, seed=11))
    assert res.iterations_run == 2
    assert any(h["reasons"].get("diverged", 0) > 0 for h in res.history)


def test_joblib_workers_give_the_same_result(objective, reference):
    lo, hi = objective.bounds
    par = particle_swarm(objective, lo, hi, OPTS, parallel=ParallelConfig(workers=2))
    assert par.best_cost == pytest.approx(reference.best_cost, rel=1e-9)
    np.testing.assert_allclose(par.best_parameters, reference.best_parameters, rtol=1e-9)


def test_dask_local_cluster_equals_local_run(objective):
    distributed = pytest.importorskip("dask.distributed")
    lo, hi = objective.bounds
    opts = SwarmOptions(particles=8, iterations=2, seed=4)
    local = particle_swarm(objective, lo, hi, opts, parallel=ParallelConfig(workers=2))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None, processes=True) as cluster:
        remote = particle_swarm(objective, lo, hi, opts, parallel=ParallelConfig(
            workers=2, backend="dask", scheduler=cluster.scheduler_address))
    assert remote.best_cost == pytest.approx(local.best_cost, rel=1e-9)
    np.testing.assert_allclose(remote.best_parameters, local.best_parameters, rtol=1e-9)
