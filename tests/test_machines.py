"""The example machines of docs/machines.md through the plant: the docs' table of the
rigid outputs and the scale boundaries pinned to its printed digits, the geometric Gamma
of each task, the array path of the criterion (gravity, pose) against the compiled one
and against an independent integration, small swarms that beat the rigid output tenfold,
and one clear error per bad spec."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from readme_tables import assert_printed, assert_printed_mm, numbers, table_after

from relocate.inversion.classical import classical_inversion
from relocate.outputs import linearized_gamma, pose_of
from relocate.plant import make_plant
from relocate.plant.tree_objective import TreeObjective, evaluate_task_gammas
from relocate.relocation.criterion import SerialObjective, evaluate_gammas
from relocate.relocation.swarm import SwarmOptions, particle_swarm
from relocate.systems import load_spec
from relocate.tasks import validate_request
from relocate.zero_dynamics import minimum_phase_scale

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DOCS = ROOT / "docs" / "machines.md"
MACHINES = ["single_link", "vertical_two_link", "three_link_pose", "pick_and_place",
            "two_link_arc", "two_link_samples"]


@pytest.fixture(scope="module")
def plants():
    return {name: make_plant(EXAMPLES / f"{name}.yaml") for name in MACHINES}


def _row(name):
    rows = table_after("<!-- machines table -->", DOCS)
    (row,) = [r for r in rows if r["spec"] == f"examples/{name}.yaml"]
    return row


@pytest.mark.parametrize("name", MACHINES)
def test_the_docs_table_of_rigid_outputs_and_scale_boundaries(plants, name):
    """The columns a test can afford: the rigid output's inverse model (classical) and
    where s x geometric turns non-minimum phase, to their printed digits; the swarms and
    the engine's columns are the nightly runs' (examples/nightly.yaml)."""
    plant, row = plants[name], _row(name)
    inv = plant.invert("rigid", "classical")
    assert inv.ok
    assert_printed_mm(inv.max_error, numbers(row["rigid output, e (mm)"])[0], what=name)
    mp = minimum_phase_scale(plant.system, plant.geometric(), plant.rest_outputs())
    assert_printed(mp["scale"], numbers(row["s*"])[0], what=f"{name} s*")
    assert row["task"] == plant.task and row["trajectory"] == plant.spec.trajectory.kind


def test_the_single_link_s_tip_output_and_its_boundary(plants):
    """The hub-angle task: the geometric Gamma is the tip deflection seen from the hub,
    v(x) / x at the end-effector, and just below the boundary s* the output is still
    minimum phase (the classic result of output redefinition for a flexible link)."""
    plant = plants["single_link"]
    body = plant.system.bodies[0]
    S, _ = body.shape_at(0.68)
    np.testing.assert_allclose(plant.geometric(), S[1][None] / 0.68, rtol=1e-14)
    mp = minimum_phase_scale(plant.system, plant.geometric(), plant.rest_outputs())
    lo, hi = mp["bracket"]
    assert hi - lo <= 1e-6 and mp["margins"][0] < 0 < mp["margins"][1]
    assert plant.invert("geometric", "classical").status == "diverged"


@pytest.mark.parametrize("system", ["serial", "serial-paper", "two_link"])
def test_the_point_s_linearized_gamma_is_eqs_13_to_16_everywhere(system):
    """For the end-effector point of a serial arm, J_r^-1 J_e of the point's Jacobian is
    the paper's Gamma at every configuration along the path (measured to 1.3e-12 of its
    largest entry on the quadratic preset, 1e-15 on the linear ones): two ways to the
    same geometric output."""
    from relocate.outputs import geometric_gamma

    plant = make_plant(EXAMPLES / "two_link.yaml" if system == "two_link" else system)
    G = geometric_gamma(plant.system)
    for t in (0.0, 0.7, 1.6):
        q = plant.trajectory.configuration(np.array([t]))[0]
        L = linearized_gamma(plant.system, "end_effector", q)
        assert np.abs(L - G).max() <= 1e-11 * np.abs(G).max()


def test_the_pose_gamma_is_the_pose_to_first_order(plants):
    """y = q_r + Gamma q_e with the pose task's Gamma: the rigid pose at y equals the
    deformed pose to second order in q_e (halving q_e quarters the difference)."""
    plant = plants["three_link_pose"]
    system, G = plant.system, plant.geometric()
    q0 = plant.q_start
    rng = np.random.default_rng(3)
    qe = rng.standard_normal(system.n_e) * 1e-4
    gaps, firsts = [], []
    for scale in (1.0, 0.5):
        q = np.concatenate([q0[:3], scale * qe])
        y = np.concatenate([q0[:3] + G @ (scale * qe), np.zeros(system.n_e)])
        gaps.append(np.abs(pose_of(system, q) - pose_of(system, y)).max())
        firsts.append(np.abs(pose_of(system, q) - pose_of(system, 0 * q + q0)).max())
    # second order: a quarter when q_e halves (measured 0.245), far below the first-order
    # change of the pose the deformation makes
    assert 0.2 < gaps[1] / gaps[0] < 0.3 and gaps[0] < 1e-2 * firsts[0]
    np.testing.assert_allclose(G, linearized_gamma(system, "pose", q0), atol=0)


def test_the_array_path_equals_the_compiled_criterion(plants):
    """On the pick-and-place (no gravity, the end-effector task) both step-2 engines take
    the same steps: f agrees to rounding (measured 9e-13 relative)."""
    plant = plants["pick_and_place"]
    obj, *_ = plant.objective()
    assert isinstance(obj, SerialObjective)
    base = obj.parameterization.parameters(obj.geometric)
    G = obj.parameterization.gammas(np.stack([s * base for s in (0.5, 0.8, 0.9)]))
    a = evaluate_gammas(plant.system, plant.trajectory, G)
    b = evaluate_task_gammas(plant.system, plant.trajectory, G)
    assert list(a.reason) == list(b.reason) == ["ok"] * 3
    np.testing.assert_allclose(b.cost, a.cost, rtol=1e-10)


def test_the_gravity_criterion_equals_an_independent_inversion(plants):
    """Under gravity the swarm's f of a candidate (integrate_batch from its static
    equilibrium, rtol 1e-6) equals max e(t) of scipy's DOP853 at rtol 1e-10 from the
    same rest (measured 1.3e-10 relative)."""
    plant = plants["vertical_two_link"]
    obj, *_ = plant.objective()
    assert isinstance(obj, TreeObjective)
    p = 0.9 * obj.parameterization.parameters(obj.geometric)
    crit = obj.evaluate(p[None])
    assert list(crit.reason) == ["ok"]
    inv = classical_inversion(plant.system, obj.parameterization.gammas(p)[0],
                              plant.trajectory, rtol=1e-10, atol=1e-13)
    assert crit.cost[0] == pytest.approx(plant.task_error(inv.t, inv.q).max(), rel=1e-8)


def test_the_gravity_criterion_names_a_singular_decoupling(plants):
    """Under gravity, a Gamma whose H M^-1 B is singular at its own (deflected) rest state
    is reported as ``singular_decoupling`` whatever sign the zero dynamics' eigenvalues
    come out with there (they divide by H M^-1 B: rounding). det(H M^-1 B) at the rest
    is found singular along Gamma[0, 0] by bisection on its sign."""
    from relocate.inversion.normal_form import decoupling_matrix
    from relocate.plant.tree_objective import _rest_states

    plant = plants["vertical_two_link"]
    s, y0 = plant.system, plant.trajectory.rest("start")
    G0 = plant.objective()[0].geometric

    def det(x):
        G = G0.copy()
        G[0, 0] = x
        qe = _rest_states(s, G[None], y0)[0]
        q = np.concatenate([y0 - G @ qe, qe])
        return np.linalg.det(decoupling_matrix(s, G[None], q[None])[0]), G

    xs = G0[0, 0] + np.linspace(0.0, 16.0, 33)  # det 648 at G0, -1.2e5 at +15.4
    signs = np.sign([det(x)[0] for x in xs])
    (k, *_), = np.nonzero(signs[:-1] != signs[1:])
    a, b = xs[k], xs[k + 1]
    for _ in range(60):
        m = 0.5 * (a + b)
        a, b = (m, b) if np.sign(det(m)[0]) == signs[k] else (a, m)
    G = det(0.5 * (a + b))[1]
    crit = evaluate_task_gammas(s, plant.trajectory, G)
    assert list(crit.reason) == ["singular_decoupling"]


@pytest.mark.parametrize("name, swarm", [("single_link", (8, 3)),
                                         ("three_link_pose", (12, 2))])
def test_a_small_swarm_beats_the_rigid_output_tenfold(plants, name, swarm):
    """The compiled criterion (single link, joints task) and the array path (the pose):
    a few particles already find an output ten times better than the rigid one (a fifth
    of the pose's +/-20 % box is minimum phase: 12 particles, not 8)."""
    plant = plants[name]
    obj, lo, hi, _ = plant.objective()
    res = particle_swarm(obj, lo, hi, SwarmOptions(particles=swarm[0], iterations=swarm[1],
                                                   seed=1))
    rigid = plant.invert("rigid", "classical").max_error
    assert res.best_cost < rigid / 10
    best = plant.invert(plant.best_output(obj, res.best_parameters), "classical")
    assert best.max_error == pytest.approx(res.best_cost, rel=1e-4)


# ------------------------------------------------------------------ bad specs
def _spec(name, **changes):
    data = copy.deepcopy(load_spec(EXAMPLES / f"{name}.yaml").model_dump(mode="json"))
    for key, value in changes.items():
        data[key] = value
    return data


BAD = {
    "non-square": (_spec("single_link", task="end_effector"),
                   ["task", "2 coordinates for 1 actuated joints"]),
    "unreachable": (_spec("pick_and_place", trajectory={
        "kind": "waypoints", "points": [[0.12, -0.4], [0.7, -0.3], [0.3, -0.4]],
        "times": [0.2, 0.8, 1.4], "horizon": 1.8}), ["outside the workspace", "t = "]),
    "singular": (_spec("three_link_pose", trajectory={
        "start": [0.0, -0.74, -1.5707963267948966], "end": [0.2, -0.4, 0.5],
        "guess": [0.0, 0.0, 0.0]}), ["pose (x, y, phi)", "singular", "t = 0.2 s"]),
    "rough samples": (_spec("two_link_samples"), ["trajectory.points", "too rough"]),
    "wrong dimension": (_spec("three_link_pose", trajectory={"start": [0.1, -0.4],
                                                             "end": [0.2, -0.4]}),
                        ["trajectory.start", "3"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_spec_gets_one_clear_error_naming_its_field(case):
    """Through the job validation (what the API and the CLI run first): a ValueError
    whose one message names the problem, never another exception."""
    data, words = BAD[case]
    if case == "rough samples":
        rng = np.random.default_rng(0)
        pts = np.asarray(data["trajectory"]["points"])
        data["trajectory"]["points"] = (pts + 2e-4 * rng.standard_normal(pts.shape)).tolist()
    for kind in ("invert", "optimize"):
        with pytest.raises(ValueError) as err:
            validate_request({"kind": kind, "system": data})
        msg = str(err.value)
        for w in words:
            assert w in msg, (case, msg)


def test_the_robust_criterion_is_refused_where_its_start_would_be_wrong():
    """The ensemble criterion starts its members undeformed at rest and measures the
    end-effector point: refused under gravity (and for the pose), with the reason."""
    request = {"kind": "optimize", "robust": {"ranges": {"payload": 0.2}},
               "system": _spec("vertical_two_link")}
    with pytest.raises(ValueError, match="robust: the ensemble criterion starts"):
        validate_request(request)
