"""Build once per request: a request's model (ManipulatorSpec.build) and its test
trajectory (the Newton solution of the rigid inverse kinematics) are built once, from
the validation of an ``optimize`` request through its swarm to its artifacts, and once
for a ``verify`` job's inversion and its replay. Counted with monkeypatch, not timed."""

from __future__ import annotations

import pytest

from relocate.kinematics import KinematicTrajectory
from relocate.systems.schema import ManipulatorSpec
from relocate.tasks import run_task, validate_request


@pytest.fixture
def builds(monkeypatch):
    """Counts of ``model`` builds of the request's model and ``trajectory`` solutions made
    while the test runs; ``other`` counts the other models built (the fidelity note's
    unreduced reference, relocate.plant.base.Plant.fidelity_note)."""
    counts = {"model": 0, "trajectory": 0, "other": 0}
    build, from_spec = ManipulatorSpec.build, KinematicTrajectory.from_spec.__func__

    def counted_build(self, *a, **k):
        counts["model" if self.reduction != "full" else "other"] += 1
        return build(self, *a, **k)

    def counted_from_spec(cls, *a, **k):
        counts["trajectory"] += 1
        return from_spec(cls, *a, **k)

    monkeypatch.setattr(ManipulatorSpec, "build", counted_build)
    monkeypatch.setattr(KinematicTrajectory, "from_spec", classmethod(counted_from_spec))
    return counts


def test_an_optimize_request_builds_once(builds, tmp_path):
    # as `relocate optimize` runs it: validated, then run on the validated plant
    request = {"kind": "optimize", "system": "serial-paper",
               "options": {"particles": 2, "iterations": 1, "seed": 1}}
    plant = validate_request(request)
    assert builds == {"model": 1, "trajectory": 1, "other": 0}
    result = run_task(request, tmp_path, plant=plant)
    assert builds == {"model": 1, "trajectory": 1, "other": 1}
    assert result["iterations_run"] == 1 and "convergence.png" in result["artifacts"]


def test_run_task_alone_builds_once(builds, tmp_path):
    run_task({"kind": "optimize", "system": "serial-paper",
              "options": {"particles": 2, "iterations": 1, "seed": 1}}, tmp_path)
    assert builds == {"model": 1, "trajectory": 1, "other": 1}


def test_a_verify_job_builds_its_plant_once(builds, tmp_path, monkeypatch):
    # the engine's replay stubbed out: it builds its own (independent) model, not ours
    import relocate.verify.report as verify_report

    def replay(spec, ff, **kw):
        assert ff.t.size > 0
        return {"open_loop": {"max_e_abs_m": 0.0}}

    monkeypatch.setattr(verify_report, "verify_feedforward", replay)
    out = run_task({"kind": "verify", "system": "serial-paper", "output": "rigid"}, tmp_path)
    assert out["status"] == "ok" and out["engine_open_loop_m"] == 0.0
    assert builds == {"model": 1, "trajectory": 1, "other": 1}


def test_a_weights_request_builds_its_machine_once(builds):
    # the machine with a loop: the weights objective takes the plant's system and its
    # servo trajectory
    validate_request({"kind": "optimize", "system": "parallel", "parameters": "weights"})
    assert builds["model"] == 1
