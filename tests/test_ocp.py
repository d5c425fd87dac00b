"""The optimal-control feedforward (relocate.baselines.ocp): its equations are the
project's (the kernels evaluated on CasADi symbols), on a rigid machine it is the rigid
computed torque, its optimum satisfies the dynamics, and a failed solve says so."""

from __future__ import annotations

import numpy as np
import pytest

# CasADi is in the test extra: a missing one fails here, it is not skipped
from relocate.baselines.collocation import solve_ocp
from relocate.baselines.feedforward import feedforward_inverse
from relocate.baselines.ocp import OCPOptions
from relocate.baselines.symbolic import dynamics_function, point_function
from relocate.plant import make_plant
from relocate.systems import resolve

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _random_states(tree, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, tree.f)) * 0.5
    q[:, tree.n_r:] *= 0.05  # elastic coordinates of the size of the motions' (mass-normalised)
    return q, rng.normal(size=(n, tree.f))


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


@pytest.mark.parametrize("name", ["serial", "parallel"])
@pytest.mark.parametrize("kinematics", ["linear", "quadratic"])
def test_symbolic_dynamics_equal_the_projects_at_random_states(name, kinematics):
    """M, k, g of the CasADi function against the compiled kernels (system.dynamics) and
    the independent array code (_dynamics_numpy, which for the quadratic kinematics sums
    over the mass points instead of the body tensors), and the end-effector and loop
    points against point_position: 1e-10 relative (measured: 0 against the kernels, below
    1e-15 against the array code)."""
    system = resolve(name, kinematics=kinematics).build()
    tree = getattr(system, "tree", system)
    F = dynamics_function(tree)
    q, qd = _random_states(tree, 6, 7)
    M, k, g = tree.dynamics(q, qd)
    Ma, ka, ga = tree._dynamics_numpy(q, qd)
    for i in range(len(q)):
        Ms, ks, gs = (np.asarray(x) for x in F(q[i], qd[i]))
        for sym, ref, arr in ((Ms, M[i], Ma[i]), (ks.ravel(), k[i], ka[i]),
                              (gs.ravel(), g[i], ga[i])):
            assert _rel(sym, ref) < 1e-10
            assert _rel(sym, arr) < 1e-10
    points = ["end_effector"] + [p for lp in getattr(system, "loops", []) for p in (lp.a, lp.b)]
    for pt in points:
        P = point_function(tree, pt)
        r = tree.point_position(q, pt)
        rs = np.array([np.asarray(P(x)).ravel() for x in q])
        assert _rel(rs, r) < 1e-10


def _rigid_machine():
    """examples/two_link.yaml with every body one rigid part (no elastic coordinates)."""
    import yaml

    d = yaml.safe_load((ROOT / "examples" / "two_link.yaml").read_text())
    for b in d["bodies"]:
        parts = b["parts"]
        mass = sum(p.get("mass", 0.0) for p in parts) + 0.3
        b["parts"] = [{"kind": "rigid", "start": parts[0]["start"], "end": parts[-1]["end"],
                       "mass": mass, "inertia": 2e-3}]
    d["name"] = "rigid_two_link"
    d["trajectory"].update(t0=0.05, tf=0.45, horizon=0.5)
    return make_plant(d)


def _computed_torque(plant, t):
    """u = M(q_d) qdd_d + k(q_d, qd_d) - g of the rigid inverse kinematics (B = I)."""
    q, qd, qdd = plant.trajectory.joints(t)
    M, k, g = plant.system.dynamics(q, qd)
    return q, qd, np.einsum("bij,bj->bi", M, qdd) + k - g


@pytest.fixture(scope="module")
def rigid():
    plant = _rigid_machine()
    t = np.linspace(0.0, plant.trajectory.horizon, 501)
    q, qd, u = _computed_torque(plant, t)
    # a wrong warm start (half the torque): the OCP has to find the computed torque
    guess = feedforward_inverse(plant, "guess", "half torque", t, q, qd, 0.5 * u)
    sols = {dt: solve_ocp(plant, guess, OCPOptions(dt=dt, rate_weight=1e-9))
            for dt in (1e-2, 5e-3)}
    return plant, t, u, sols


def test_ocp_on_a_rigid_machine_reproduces_rigid_computed_torque(rigid):
    """With no elastic coordinates the end-effector is tracked exactly by the rigid
    computed torque, so that is the optimum, up to the piecewise-linear input: its
    distance from the computed torque falls as h^2 (measured 3.6e-3, 9.0e-4, 2.2e-4 of
    the peak torque at h = 10, 5, 2.5 ms), the joints' as h^4 or faster (2.1e-7,
    1.1e-8, 7.0e-10 rad)."""
    plant, t, u, sols = rigid
    err = {}
    for dt, sol in sols.items():
        assert sol.ok, sol.message
        q_o, _, u_o = sol.states(t)
        err[dt] = _rel(u_o, u)
        assert np.abs(q_o - plant.trajectory.joints(t)[0]).max() < 1e-6  # rad
    assert err[5e-3] < 2e-3
    assert err[1e-2] / err[5e-3] == pytest.approx(4.0, rel=0.15)


def test_the_fine_grid_starts_from_the_coarse_grids_solution(rigid):
    """By default (warm_dt = 0.02 s) the 10 and 5 ms grids are solved from the 20 ms
    grid's optimum, one solve with the end at rest; without it (warm_dt None) from the
    guess in two solves. Both reach the same optimum, to IPOPT's tolerance."""
    plant, t, u, sols = rigid
    warm = sols[5e-3]
    names = [s["stage"] for s in warm.info["stages"]]
    assert names == ["0.02 s grid: free end", "0.02 s grid: at rest at the end",
                     "at rest at the end, from the 0.02 s grid's solution"]
    assert all(s["success"] for s in warm.info["stages"])
    assert warm.options.to_dict()["warm_dt"] == 0.02
    guess = feedforward_inverse(plant, "guess", "half torque", t, *_computed_torque(plant, t)[:2],
                                0.5 * u)
    cold = solve_ocp(plant, guess, OCPOptions(dt=5e-3, rate_weight=1e-9, warm_dt=None))
    assert cold.ok and [s["stage"] for s in cold.info["stages"]] == ["free end",
                                                                     "at rest at the end"]
    assert cold.options.to_dict()["warm_dt"] is None
    assert _rel(warm.states(t)[2], cold.states(t)[2]) < 1e-6


def test_ocp_optimum_satisfies_the_dynamics_to_its_tolerance(rigid):
    """The project's numerical model (system.dynamics, not the symbols) at the
    collocation points of the optimum: the residual of Eq. (1) relative to the largest
    |B u| is within IPOPT's constraint tolerance; on the flexible serial arm too."""
    for sol in rigid[3].values():
        assert sol.dynamics_residual < 10 * sol.options.constr_viol_tol
    plant = make_plant("serial")
    guess = plant.invert("rigid", "classical")
    flex = solve_ocp(plant, guess, OCPOptions(dt=0.02))
    assert flex.ok, flex.message
    assert flex.return_status == "Solve_Succeeded"
    assert flex.dynamics_residual < 1e-8
    # the optimum tracks: its own end-effector within 1e-3 mm of the path (S1: 125 mm)
    t = np.linspace(0.0, plant.trajectory.horizon, 801)
    q, qd, u = flex.states(t)
    r = plant.system.point(q).r
    assert np.linalg.norm(r - plant.trajectory.end_effector(t), axis=1).max() < 1e-6
    # at rest at both ends, unloaded
    assert np.abs(qd[[0, -1]]).max() < 1e-9 and np.abs(u[[0, -1]]).max() < 1e-9
    assert np.abs(q[-1, plant.system.n_r:]).max() < 1e-9


def test_a_failed_solve_says_so_with_ipopts_status():
    plant = _rigid_machine()
    t = np.linspace(0.0, plant.trajectory.horizon, 101)
    q, qd, u = _computed_torque(plant, t)
    guess = feedforward_inverse(plant, "guess", "half torque", t, q, qd, 0.5 * u)
    sol = solve_ocp(plant, guess, OCPOptions(dt=0.02, max_iter=1))
    assert not sol.ok and sol.status == "failed"
    assert sol.return_status == "Maximum_Iterations_Exceeded"
    assert "Maximum_Iterations_Exceeded" in sol.message and "IPOPT" in sol.message
    # a failed coarse grid: the fine grid starts from the guess, and its failure is told
    sol = solve_ocp(plant, guess, OCPOptions(dt=0.01, max_iter=1))
    assert [s["stage"] for s in sol.info["stages"]] == ["0.02 s grid: free end", "free end"]
    assert not sol.ok and "(free end): Maximum_Iterations_Exceeded" in sol.message
