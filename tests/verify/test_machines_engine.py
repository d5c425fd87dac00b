"""Your own machine in the independent engine (relocate.verify): gravity's static start
against the project's deflected rest, the pose task's orientation error, and one to four
bodies replayed open loop, each against the project's own prediction."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from relocate.plant import make_plant
from relocate.systems import load_spec
from relocate.verify.engine import EngineModel
from relocate.verify.feedforward import read_feedforward
from relocate.verify.replay import path_errors, pose_errors, replay

pytestmark = pytest.mark.slow
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _feedforward(plant, tmp_path, output="rigid"):
    path = tmp_path / f"{plant.name}.csv"
    summary = plant.invert_with_artifacts(output, "classical", csv_path=path)
    assert summary["status"] == "ok"
    return summary, read_feedforward(path, plant.spec)


def _predicted(spec, ff, horizon):
    """The project's inverse model's largest e(t) up to ``horizon`` (from the CSV)."""
    k = ff.t <= horizon + 1e-12
    e = path_errors(ff.r_d[k], ff.r_model[k], ff.direction)[2]
    if ff.phi_d is not None:
        e = pose_errors(spec, e, ff.phi_d[k], ff.phi_model[k])[0]
    return float(e.max())


def test_the_static_start_under_gravity_is_the_project_s_deflected_rest(tmp_path):
    """The vertical two-link arm at rest with the joints held at the start: the engine's
    own equilibrium deflects the end-effector as the project's quadratic model does
    (measured 5.913 mm and 5.917 mm, 0.07 %), and open loop from there the engine follows
    the project's inverse model of the rigid output (to 0.6 s, 0.03 % apart)."""
    plant = make_plant(EXAMPLES / "vertical_two_link.yaml")
    summary, ff = _feedforward(plant, tmp_path)
    model = EngineModel(plant.spec, ff.q[0])
    start = np.asarray(model.static_start_info["end_effector"])
    np.testing.assert_allclose(start, ff.r_model[0], atol=2e-5)  # m
    assert model.static_start_info["deflection_m"] == pytest.approx(5.917e-3, rel=5e-3)
    out = replay(plant.spec, ff, elements=8, step=5e-4, horizon=0.6)
    assert out["status"] == "ok" and "static_start" in out
    assert out["max_e_abs_m"] == pytest.approx(_predicted(plant.spec, ff, 0.6), rel=2e-3)


def test_the_pose_task_s_orientation_error_in_the_engine(tmp_path):
    """The three-link pose arm, rigid output, open loop up to the end of the motion: the
    engine reports the hand's orientation error, and its e_abs (position and orientation
    weighed by the hand's 0.12 m) is the project's within 1 % (measured 0.59 %; on the
    whole horizon the orientation alone 0.2071 rad against 0.2113 rad, 2.0 %: two shape
    functions per link give the forearm's tip slope less well than its deflection)."""
    plant = make_plant(EXAMPLES / "three_link_pose.yaml")
    summary, ff = _feedforward(plant, tmp_path)
    assert ff.phi_d is not None and ff.phi_model is not None
    out = replay(plant.spec, ff, elements=8, step=5e-4, horizon=1.2)
    assert out["status"] == "ok" and out["max_e_phi_rad"] > 0.1
    assert out["max_e_abs_m"] == pytest.approx(_predicted(plant.spec, ff, 1.2), rel=0.01)


def _chain(n):
    """n identical flexible links in series, each a hub, a beam and a joint mass, the
    joints task (one joint coordinate per link, a small rest-to-rest joint motion)."""
    link = {"parts": [
        {"kind": "rigid", "start": 0.0, "end": 0.03, "mass": 0.3, "inertia": 1e-4},
        {"kind": "elastic", "start": 0.03, "end": 0.23, "thickness": 4e-3, "height": 0.03,
         "elements": 8},
        {"kind": "rigid", "start": 0.23, "end": 0.25, "mass": 0.1, "inertia": 1e-5}]}
    bodies = []
    for i in range(n):
        b = copy.deepcopy(link)
        b["name"] = f"link{i + 1}"
        b["joint"] = ({"at": [0.0, 0.0]} if i == 0 else
                      {"parent": f"link{i}", "at": 0.25, "angle": 0.3})
        bodies.append(b)
    return load_spec({
        "name": f"chain{n}", "material": {"E": 7e10, "rho": 2700, "damping": 1e-3},
        "task": "joints", "bodies": bodies, "end_effector": {"body": f"link{n}"},
        "trajectory": {"kind": "joint", "start": [0.0] * n, "end": [0.2] * n,
                       "t0": 0.1, "tf": 0.6, "horizon": 0.8}})


@pytest.mark.parametrize("n", [1, 4])
def test_one_to_four_bodies_replay_open_loop_as_predicted(n, tmp_path):
    """A chain of one and of four flexible links moved in joint space: the engine's
    open-loop end-effector error is the project's prediction within 1 % (measured 0.37 %
    and 0.19 %: 2 shape functions per link against 4 ANCF elements)."""
    plant = make_plant(_chain(n))
    summary, ff = _feedforward(plant, tmp_path)
    out = replay(plant.spec, ff, elements=4, step=5e-4)
    assert out["status"] == "ok"
    assert out["max_e_abs_m"] == pytest.approx(summary["max_e_inverse_m"], rel=0.01)
