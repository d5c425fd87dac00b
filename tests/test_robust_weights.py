"""The robust criterion for the parallel manipulator's weights (issue 16,
relocate.relocation.robust_weights): its nominal member is the plant's own inverse model
and verification simulation, its feedforward comes from the compiled engine's recorded
states, and the job options reach it."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from relocate.inversion.servo_compiled import integrate_weights
from relocate.plant import LoopPlant
from relocate.relocation.criterion import DEFAULT_COST
from relocate.relocation.robust_weights import RobustWeightsObjective
from relocate.tasks import build_problem, validate_request

W_HALF = [0.5] * 6  # minimum phase, finishes in about 600 steps


@pytest.fixture(scope="module")
def plant():
    return LoopPlant()


@pytest.fixture(scope="module")
def robust(plant):
    return RobustWeightsObjective(plant.spec, ranges={"payload": 0.2}, ensemble=2, seed=3)


def test_recording_changes_nothing_of_the_criterion(robust):
    """record=True returns the same status, steps and f as the criterion's call, and its
    states start at rest and end where the integration ended (finite)."""
    base = robust.family.base
    W = np.array([W_HALF, [0.3] * 6])
    kw = dict(grid_dt=1e-3, rtol=1e-6, atol=1e-9, max_steps=6000, bound=1.0)
    plain = integrate_weights(base, W, **kw)
    rec = integrate_weights(base, W, **kw, record=True)
    for a, b in zip(plain, rec[:5], strict=True):
        np.testing.assert_array_equal(a, b)
    x = rec[5]
    n_grid = int(round((base.trajectory.horizon - base.trajectory.t0) / 1e-3))
    assert x.shape == (2, n_grid + 1, 2 * base.n_i)
    assert np.all(x[:, 0] == 0) and np.all(np.isfinite(x))


def test_nominal_member_is_the_plants_inverse_and_simulation(plant, robust):
    """The nominal member's error is LoopPlant.invert (Radau on Eq. (54)) + simulate
    (car PID) of the same weights, to 1e-6 relative (measured 1e-12: the two feedforwards
    are the same inverse model from two integrators at their tolerances); the varied
    member differs; the cost is the worst member; the nominal criterion is reported."""
    crit = robust.evaluate(np.array([W_HALF]))
    assert list(crit.reason) == ["ok"]
    e = crit.extra["members"][0]
    inv = plant.invert({"weights": W_HALF}, "classical")
    sim = plant.simulate(inv)
    assert e[0] == pytest.approx(sim.max_e_abs, rel=1e-6)
    assert crit.extra["criterion"][0] == pytest.approx(inv.max_error, rel=1e-6)
    assert crit.cost[0] == e.max() and abs(e[1] / e[0] - 1) > 0.05
    assert robust.members[1]["payload"] != 1.0


def test_step_1_and_its_margin_run_no_simulation(plant, robust):
    """An unstable output and one that misses the margin get the default cost and no
    member is simulated."""
    strict = RobustWeightsObjective(plant.spec, ranges={"payload": 0.2}, margin=1e3)
    crit = strict.evaluate(np.array([W_HALF, [0.99] * 6]))
    assert list(crit.reason) == ["unstable_zero_dynamics"] * 2
    assert np.all(crit.cost == DEFAULT_COST) and np.all(np.isnan(crit.extra["members"]))


def test_pickles_as_data(robust):
    state = robust.__getstate__()
    assert "spec" in state and pickle.loads(pickle.dumps(robust)).members == robust.members


def test_job_options_reach_the_weights(plant):
    """``robust`` on the weights of the parallel preset builds this criterion; a Gamma
    of the machine with loops is refused with the reason (use the weights)."""
    request = {"kind": "optimize", "system": "parallel", "parameters": "weights",
               "robust": {"ranges": {"payload": 0.2}, "ensemble": 3}}
    validate_request(request)
    objective = build_problem(request)[0]
    assert isinstance(objective, RobustWeightsObjective) and len(objective.members) == 3
    with pytest.raises(ValueError, match="use 'weights'"):
        build_problem({**request, "parameters": "gamma"})
