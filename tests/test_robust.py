"""Issue 16, item 2: the robust criterion (ensemble of varied machines under the nominal
feedforward with the joint PID), its options in the CLI and the API's job request."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from relocate.cli import main
from relocate.jobs.models import JobRequest
from relocate.plant import make_plant
from relocate.relocation.criterion import DEFAULT_COST, evaluate_gammas
from relocate.relocation.robust import RobustObjective, ensemble_members
from relocate.sensitivity import sensitivity
from relocate.tasks import run_task, validate_request


def test_ensemble_is_the_corners_and_centre_or_a_seeded_latin_hypercube():
    ranges = {"payload": 0.2, "E": 0.05}
    m = ensemble_members(ranges)
    assert m[0] == {"payload": 1.0, "E": 1.0} and len(m) == 5
    assert sorted((a["payload"], a["E"]) for a in m[1:]) == pytest.approx(
        [(0.8, 0.95), (0.8, 1.05), (1.2, 0.95), (1.2, 1.05)])
    lhs = ensemble_members(ranges, 6, seed=3)
    assert lhs == ensemble_members(ranges, 6, seed=3) != ensemble_members(ranges, 6, seed=4)
    assert lhs[0] == {"payload": 1.0, "E": 1.0} and len(lhs) == 6
    for name, w in ranges.items():  # one point in each of the 5 strata of the range
        strata = np.floor((np.array([a[name] for a in lhs[1:]]) - (1 - w)) / (2 * w) * 5)
        assert sorted(strata) == [0, 1, 2, 3, 4]
    for bad, message in [({"payload": 1.0}, "in \\(0, 1\\)"), ({}, "at least one range")]:
        with pytest.raises(ValueError, match=message):
            ensemble_members(bad)
    with pytest.raises(ValueError, match="at least 2"):
        ensemble_members(ranges, 1)


@pytest.fixture(scope="module")
def serial():
    plant = make_plant("serial-paper")  # the paper's model
    return plant, plant.objective()[0]


@pytest.mark.slow
def test_members_are_the_sensitivity_of_the_nominal_feedforward(serial):
    """Each member's error is the sensitivity's (Plant.invert + the batched simulation)
    of the same output, the nominal member is the nominal criterion f(p) (measured
    8e-9 relative: the step-2 integrator at rtol 1e-6 against the PID simulation at
    1e-8), the cost is the worst member's; an output that fails step 1 gets the default
    cost without a simulation."""
    plant, nominal = serial
    G = np.stack([0.9 * nominal.geometric, 0.95 * nominal.geometric])
    rob = RobustObjective(plant.spec, nominal.parameterization, {"payload": 0.2})
    crit = rob.evaluate_gammas(G)
    assert list(crit.reason) == ["ok", "unstable_zero_dynamics"]
    e = crit.extra["members"][0]
    f = evaluate_gammas(plant.system, plant.trajectory, G[:1]).cost[0]
    assert crit.extra["nominal"][0] == e[0] == pytest.approx(f, rel=1e-6)
    assert crit.cost[0] == e.max() and crit.cost[1] == DEFAULT_COST
    assert np.all(np.isnan(crit.extra["members"][1]))
    sens = sensitivity(plant, {"gamma": G[0].tolist()}, ranges={"payload": [0.8, 1.2]})
    assert e[1:] == pytest.approx([r["max_e_abs_m"] for r in sens["rows"]], rel=1e-5)
    assert e[1] > e[0] and e[2] > 1.5 * e[0]  # measured 3.67, 3.77 (x0.8), 6.09 (x1.2) mm


def test_mean_aggregate_and_the_margin_of_step_1(serial):
    plant, nominal = serial
    G = 0.9 * nominal.geometric[None]  # largest Re -0.689 1/s
    mean = RobustObjective(plant.spec, nominal.parameterization, {"payload": 0.2},
                           aggregate="mean").evaluate_gammas(G)
    assert mean.cost[0] == pytest.approx(np.mean(mean.extra["members"][0]), rel=1e-12)
    assert mean.margin[0] == pytest.approx(-0.689, abs=1e-3)
    strict = RobustObjective(plant.spec, nominal.parameterization, {"payload": 0.2},
                             margin=1.0).evaluate_gammas(G)
    assert strict.reason[0] == "unstable_zero_dynamics"
    assert strict.cost[0] == DEFAULT_COST


@pytest.mark.parametrize("robust, message", [
    ({"ranges": {"payload": 1.5}}, "half width must be in (0, 1)"),
    ({"ranges": {}}, "at least 1 item"),
    ({"ranges": {"payload": 0.2}, "ensemble": 1}, "greater than or equal to 2"),
    ({"ranges": {"payload": 0.2}, "aggregate": "max"}, "'worst' or 'mean'"),
    ({"ranges": {"payload": 0.2}, "margin": -1}, "greater than or equal to 0"),
])
def test_job_options_are_validated(robust, message):
    with pytest.raises(ValidationError, match=message.replace("(", "\\(").replace(")", "\\)")):
        JobRequest.model_validate({"system": "serial", "robust": robust})


@pytest.mark.parametrize("request_, message", [
    ({"robust": {"ranges": {"mass": 0.2}}}, "unknown parameter 'mass'"),
    ({"kind": "invert", "robust": {"ranges": {"payload": 0.2}}}, "kind 'optimize' only"),
    ({"system": "parallel", "parameters": "gamma", "robust": {"ranges": {"E": 0.1}}},
     "use 'weights'"),
])
def test_requests_that_cannot_run_are_refused(request_, message):
    req = JobRequest.model_validate({"system": "serial", **request_}).model_dump(mode="json")
    with pytest.raises(ValueError, match=message):
        validate_request(req)


@pytest.mark.parametrize("argv, message", [
    (["--robust", "payload"], "write NAME=W"),
    (["--robust", "payload=1.5"], "half width must be in (0, 1)"),
    (["--robust", "foo=0.2"], "unknown parameter 'foo'"),
    (["--margin", "1"], "need --robust"),
])
def test_cli_bad_robust_input_is_one_line(argv, message, capsys, tmp_path):
    assert main(["optimize", "serial", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


@pytest.mark.slow
def test_optimize_job_reports_the_nominal_and_the_aggregate(tmp_path, serial):
    """A small robust job in a box around 0.9 x geometric (every particle feasible)."""
    _, nominal = serial
    p0 = nominal.parameterization.parameters(0.9 * nominal.geometric)
    lo, hi = np.minimum(0.99 * p0, 1.01 * p0), np.maximum(0.99 * p0, 1.01 * p0)
    req = JobRequest.model_validate({
        "system": "serial-paper",
        "bounds": {"lower": lo.tolist(), "upper": hi.tolist()},
        "robust": {"ranges": {"payload": 0.2}},
        "options": {"particles": 2, "iterations": 1, "seed": 1}}).model_dump(mode="json")
    result = run_task(req, tmp_path)
    rb = result["robust"]
    assert rb["members"] == [{"payload": 1.0}, {"payload": 0.8}, {"payload": 1.2}]
    assert rb["aggregate_m"] == max(rb["members_m"])
    # the best re-evaluated alone: the same to rounding (measured 4e-12 relative)
    assert rb["aggregate_m"] == pytest.approx(result["best_cost"], rel=1e-9)
    assert rb["nominal_m"] == rb["members_m"][0] < rb["aggregate_m"] < 0.05


def test_the_objective_travels_to_workers_as_data(serial):
    """joblib workers get the objective pickled: it is rebuilt from the spec and the
    options, with the same members and settings."""
    import pickle

    plant, nominal = serial
    rob = RobustObjective(plant.spec, nominal.parameterization, {"payload": 0.2, "E": 0.05},
                          ensemble=4, seed=2, aggregate="mean", margin=0.5)
    copy = pickle.loads(pickle.dumps(rob))
    assert copy.members == rob.members and copy.robust == rob.robust
    assert copy.settings == rob.settings and copy.spec == rob.spec
    assert np.array_equal(copy.parameterization.lower, rob.parameterization.lower)
    assert [s.n_e for s in copy.member_systems] == [s.n_e for s in rob.member_systems]


def test_around_bounds_enclose_the_given_output(tmp_path, capsys):
    import argparse
    import json

    from relocate.commands.optimize import around_bounds

    plant = make_plant("serial-paper")
    G = 0.9 * plant.gamma("geometric")
    path = tmp_path / "g.json"
    path.write_text(json.dumps({"gamma": G.tolist()}))
    args = argparse.Namespace(system="serial", modes=2, reduction="bare", parameters="gamma",
                              around=str(path), bounds=0.05)
    b = around_bounds(args)
    p = plant.objective()[0].parameterization.parameters(G)
    assert np.allclose(b["lower"], 0.95 * p) and np.allclose(b["upper"], 1.05 * p)
    assert main(["optimize", "serial", "--around", str(tmp_path / "none.json"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "no such output file" in capsys.readouterr().err
