"""Cases P1-P4 of the parallel flexible manipulator (paper Sec. 7), the criterion over the
weights of Eq. (57) (case P2), the API and the CLI of the parallel system.

Every check can fail: the pattern of the paper (P1 millimetres to centimetres; P2
minimum phase and better than P1; P3, P4 non-minimum phase, solved by stable inversion,
better than P2), constraint residuals along every inverse-model and simulated trajectory,
the batched criterion against per-particle runs and against the solve_ivp reference,
the two inversion approaches against each other, the CSV column order.

Run time: the cases P1, P3 and P4 with their verification simulations and the mode
refinement of P4 dominate. Case P2 on the linear kinematics (its 100 x 50 swarm, the
inverse model and the simulation of the weights it finds) is pinned at full size by the
nightly ``relocate cases --check`` (entries P1-, P2-, P3-, P4-parallel-linear); its row
comes from that entry's reference here, with the batched criterion recomputed at its
weights (test_p2_minimum_phase_and_at_least_five_times_better_than_p1).
"""

from __future__ import annotations

import csv
import json
import pickle

import numpy as np
import pytest
from readme_tables import (
    assert_parallel_case_table,
    assert_printed,
    documents_text,
    numbers,
    reference_result,
    table_after,
)

from relocate.cases import TABLE_KEYS, cases_for, solve_case
from relocate.cli import main
from relocate.inversion.normal_form import inverse_model
from relocate.inversion.servo_setup import linear_servo
from relocate.kinematics import start_configuration
from relocate.outputs import parallel_gamma
from relocate.plant import LoopPlant
from relocate.plant.loops import CSV_HEAD
from relocate.relocation.criterion import DEFAULT_COST, REASONS
from relocate.relocation.weights import WeightsObjective, evaluate_weights
from relocate.systems import preset
from relocate.tasks import build_problem, run_task, validate_request
from relocate.zero_dynamics import analyze, servo_zero_dynamics

#: constraint residuals demanded along every trajectory (m)
RESIDUAL = 1e-9


@pytest.fixture(scope="module")
def problem():
    """The parallel preset on the linear kinematics, on which the README's discussion of
    P1-P4 was made (its default model, quadratic, in tests/test_parallel_default.py)."""
    return LoopPlant(preset("parallel").with_options(kinematics="linear"))


@pytest.fixture(scope="module")
def p1(problem):
    return solve_case("P1", problem)


class StoredCase:
    """A case's pinned numbers from the nightly check's reference (``summary``: the
    entry's keys, nested); it has no trajectories (``inverse``, ``simulation``)."""

    def __init__(self, entry: str):
        self.summary = reference_result(entry)
        self.inverse = self.simulation = None


@pytest.fixture(scope="module")
def p2():
    """Case P2 on the linear kinematics as ``relocate cases parallel --kinematics linear``
    runs it, from the reference of the nightly check (entry P2-parallel-linear: the 100 x
    50 swarm, seed 1, and the inverse model and simulation of the weights it finds, about
    2 min on one core), whose weights the documents print to 6 decimals (checked here).
    The weights swarm's engine is compared with the batched reference in
    tests/test_weights_compiled.py, the swarm at reduced size runs in
    tests/test_parallel_default.py, small weights swarms end to end in
    tests/test_examples.py and through the CLI and the API below."""
    stored = StoredCase("P2-parallel-linear")
    text = " ".join(documents_text().split())
    head = text.index("P2's weights ") + len("P2's weights ")
    printed = numbers(text[head:text.index(" from a swarm", head)])
    for w, t in zip(stored.summary["weights"], printed, strict=True):
        assert_printed(w, t, what="P2 weight")
    return stored


@pytest.fixture(scope="module")
def p3(problem):
    return solve_case("P3", problem)


@pytest.fixture(scope="module")
def p4(problem):
    return solve_case("P4", problem)


@pytest.fixture(scope="module")
def runs(p1, p2, p3, p4):
    return {"P1": p1, "P2": p2, "P3": p3, "P4": p4}


# ------------------------------------------------------------ the README's table
def test_parallel_case_table(runs):
    """Every number of the README's table of P1-P4 on the linear kinematics (``relocate
    cases parallel --kinematics linear``), at the
    precision it is printed with (tests/readme_tables.py); P1, P3 and P4 recomputed,
    P2 from the nightly check's reference (its swarm's). Measured spread: repeated runs
    give the same bits (P2's swarm is seeded); tightening the servo integration (rtol
    1e-8 -> 1e-9), the BVP tolerance (1e-6 -> 5e-7) and the simulation (rtol 1e-8 ->
    1e-9) moves P1's and P3's errors by 4.8e-10 and 2.3e-9 relative, their peak forces
    by < 3e-9. P4's error is the solver's noise (2.9e-8 mm, printed to 2 digits; 3.7e-8
    mm with single-threaded BLAS): checked to SOLVER_NOISE_REL (tests/readme_tables.py).
    The constraint residuals are rounding (3e-16 m): checked to be below 1e-9 m and
    within a factor 10 of what is printed."""
    assert_parallel_case_table(table_after("The same cases on the linear kinematics"), runs,
                               RESIDUAL)
    assert cases_for("loops") == ["P1", "P2", "P3", "P4"]
    # "P2 is 7.6 times better than P1"
    assert_printed(runs["P1"].summary["max_e_abs_m"] / runs["P2"].summary["max_e_abs_m"], "7.6",
                   what="P1 / P2")


# ------------------------------------------------------------ the paper's pattern
def test_p1_rigid_output_millimetres_to_centimetres(p1):
    s = p1.summary
    assert s["status"] == "ok", s["message"]
    assert s["verdict"] == "minimum_phase" and s["margin"] < 0
    assert (s["approach"], s["method"]) == ("servo", "classical")
    assert 1e-3 < s["max_e_abs_m"] < 5e-2, s["max_e_abs_m"]
    # the simulation reproduces the inverse model's deviation (exact feedforward)
    assert abs(s["max_e_abs_m"] - s["max_e_inverse_m"]) < 1e-5


def test_p2_minimum_phase_and_at_least_five_times_better_than_p1(problem, p1, p2):
    """REFERENCE.md section 3: P1 >= 5 P2 must hold. The paper's factor of more than ten
    belongs to its parameters; on this model the stability boundary of the zero dynamics
    caps it at 6-8 (README, test_the_stability_boundary_of_the_uniform_weights), and 5
    asks the case's small swarm to get most of the way to that boundary."""
    s = p2.summary
    assert s["status"] == "ok", s["message"]
    assert s["verdict"] == "minimum_phase" and s["margin"] < 0
    assert len(s["weights"]) == 6 and all(-1 <= w <= 1 for w in s["weights"])
    assert 5 * s["max_e_abs_m"] <= p1.summary["max_e_abs_m"]
    # the swarm's criterion f (Eq. (21), the compiled engine at rtol 1e-6) of these weights
    # is the inverse model's max e (Radau at rtol 1e-8)
    f = problem.objective()[0].evaluate(np.array([s["weights"]])).cost[0]
    assert f == pytest.approx(s["max_e_inverse_m"], rel=1e-4)


@pytest.mark.xfail(strict=True, reason=(
    "measured, not met with the project's parameters: P1 7.66 mm; P2 1.006 mm with "
    "P2_SWARM (7.6x), the best weights found by a targeted search 0.968 mm (7.9x). The "
    "stability boundary of the zero dynamics (a pair near 100 rad/s crossing the "
    "imaginary axis; nearby a real eigenvalue passes through infinity, spectral radius "
    "~1e4 1/s at the optimum) caps w1 ~ 0.89, w2 ~ 0.76 within [-1, 1], leaving part of "
    "the first two shape functions' deflection in the error (paper: 12 mm -> 0.6 mm). "
    "The factor grows with the end-effector mass: 60 x 25 particles give 7.2x with the "
    "preset's 0.30 kg, 9.6x with 0.60 kg (examples/parallel_heavy_tip.yaml)."))
def test_p2_ten_times_better_than_p1(p1, p2):
    assert p2.summary["max_e_abs_m"] * 10 <= p1.summary["max_e_abs_m"]


def test_the_stability_boundary_of_the_uniform_weights(problem):
    """The boundary that caps P1/P2 (README, P1-P4): with all six weights 0.70 the
    output is minimum phase, with all 0.73 it is not, with the largest real parts the
    README prints (the zero dynamics at the start configuration, secant frame)."""
    import re

    text = " ".join(documents_text().split())
    m = re.search(r"with all six weights ([\d.]+) the output is minimum phase \(largest Re "
                  r"([-\d.]+) 1/s\).*?with all ([\d.]+) it is not \(([\d.]+) 1/s\)", text)
    assert m, "the README's sentence on the boundary"
    w_in, re_in, w_out, re_out = float(m[1]), m[2], float(m[3]), m[4]
    inside = servo_zero_dynamics(problem.family.base, np.full(6, w_in))
    outside = servo_zero_dynamics(problem.family.base, np.full(6, w_out))
    assert inside.verdict == "minimum_phase" and outside.verdict == "non_minimum_phase"
    assert_printed(inside.margin, re_in, what=f"largest Re at w = {w_in}")
    assert_printed(outside.margin, re_out, what=f"largest Re at w = {w_out}")


@pytest.mark.parametrize("name", ["P3", "P4"])
def test_p3_p4_non_minimum_phase_stable_inversion_better_than_p2(name, runs):
    s, s2 = runs[name].summary, runs["P2"].summary
    assert s["status"] == "ok", s["message"]
    assert s["verdict"] == "non_minimum_phase" and s["margin"] > 0
    assert s["method"] == "stable"
    assert s["bvp"]["residual"] <= s["bvp"]["tol"]
    assert s["max_e_abs_m"] < s2["max_e_abs_m"]
    # bounded inputs of the same size as the rigid output's (no blow-up)
    assert max(s["peak_input"]) < 2 * max(runs["P1"].summary["peak_input"])


def test_p3_and_p4_have_the_same_zero_dynamics(p3, p4):
    """Eq. (34) with the geometric Gamma linearizes Eq. (57) with w = 1, so the two
    outputs' zero dynamics at rest agree (two different formulations: the minimal form
    with the linearly combined output, the projected servo-constraint dynamics)."""
    assert p3.summary["approach"] != p4.summary["approach"]
    assert p3.summary["margin"] == pytest.approx(p4.summary["margin"], rel=1e-6)


def test_p3_error_is_the_approximation_of_the_linear_output(p3, p4):
    """P3 tracks alpha + Gamma q_e exactly; its end-effector error is the second-order
    approximation of Eq. (34) (tens of micrometres), P4's only numerical."""
    assert 1e-6 < p3.summary["max_e_inverse_m"] < 1e-3
    assert p4.summary["max_e_inverse_m"] < 1e-9
    assert p4.summary["max_e_abs_m"] < 1e-6
    assert p4.inverse.info["residual_ends"] < RESIDUAL  # position level at 0 and T


def test_exact_output_forward_integration_diverges(problem, p4):
    """The verdict of P4's zero dynamics, seen by the other method: forward integration
    of Eq. (54) for the exact output runs away soon after the motion starts, within 50
    time constants 1 / Re(lambda) of the largest unstable eigenvalue (measured: 17), and
    says so (``diverged``)."""
    r = problem.invert("exact", "classical", approach="servo")
    assert r.status == "diverged", r.message
    t_stop = r.info["t_stop"]
    t0, rate = problem.trajectory.t0, p4.summary["margin"]
    assert t0 < t_stop < t0 + 50.0 / rate


def test_p4_stable_inversion_converges_under_mode_refinement(p4):
    """The servo BVP with 10 long-arm shape functions (stiffer zero dynamics on the same
    1 ms mesh) still solves, and its u_d agrees with the default 6 shape functions' to
    1e-4 of the peak force. Measured difference to the default: 7.0e-5 N with 8, 5.8e-5 N
    with 10 and 6.2e-5 N with 14 shape functions, of 6.6 N: converged from 8 on (14 takes
    twice the 48 s of 10)."""
    from relocate.systems.parallel import parallel_spec

    fine = LoopPlant(parallel_spec(10, 3, kinematics="linear")).invert("exact", "stable",
                                                                     approach="servo")
    assert fine.ok, fine.message
    assert np.max(fine.e_abs) < 1e-9
    coarse = p4.inverse
    assert np.array_equal(coarse.t, fine.t)
    peak = np.abs(fine.u).max()
    assert np.abs(coarse.u - fine.u).max() < 1e-4 * peak


def test_constraint_residuals_along_every_trajectory(runs):
    assert runs["P2"].summary["max_constraint_residual"] < RESIDUAL  # the check's run
    for name, run in runs.items():
        if run.inverse is None:  # P2: from the check's reference
            continue
        inv, sim = run.inverse, run.simulation
        assert inv.ok and sim is not None and sim.ok, (name, inv.message, sim.message)
        assert np.max(inv.loop_residual) < RESIDUAL, name
        assert np.max(inv.output_residual) < RESIDUAL, name
        assert sim.max_constraint_residual < RESIDUAL, name
        assert np.max(sim.residual_velocity) < RESIDUAL, name
        assert run.summary["max_constraint_residual"] < RESIDUAL, name
        assert set(TABLE_KEYS) <= set(run.summary), name


# ------------------------------------------------------------ the two approaches
def test_servo_and_transform_give_the_same_u_d(problem, rng):
    """Eq. (34) with the geometric Gamma as servo-constraint (Eq. (35), (56)) and in the
    normal form of the minimal model (Eq. (8), (9), (33)): the same u_d, qdd_e and q."""
    G = parallel_gamma(problem.system)
    inv = linear_servo(problem.system, G, problem.rigid_trajectory)
    mc = problem.minimal
    t = np.array([0.1, 0.5, 0.9, 1.4])
    qe = 3e-3 * rng.standard_normal((4, mc.n_e))
    qed = 3e-2 * rng.standard_normal((4, mc.n_e))
    st = inv.state(*inv.solve_driven(qe, qed, t), t)
    y, yd, ydd = problem.rigid_trajectory(t)
    qedd, u, q, _ = inverse_model(mc, G, y, yd, ydd, qe, qed)
    np.testing.assert_allclose(u, st.u, rtol=1e-8, atol=1e-9 * np.abs(u).max())
    np.testing.assert_allclose(qedd, st.qdd[:, 4:], atol=1e-8 * np.abs(qedd).max())
    np.testing.assert_allclose(q, mc.independent_of(st.q), atol=1e-12)


@pytest.fixture(scope="module")
def brisk(problem):
    """The linear machine on a shorter horizon (the same system and path, the motion in
    0.5 s from t = 0.05 s, at rest until 0.7 s, instead of 1 s from 0.2 s until 1.6 s):
    the same forward integrations as the cases' at 44 % of their time."""
    spec = problem.spec
    traj = spec.trajectory.model_copy(update={"t0": 0.05, "tf": 0.55, "horizon": 0.7})
    return LoopPlant(spec.model_copy(update={"trajectory": traj}), system=problem.system)


def test_forward_integration_of_both_approaches_agrees(brisk):
    """One output, Eq. (34) with Gamma(w = 0), inverted forward in time twice along the
    whole (brisk) trajectory: as servo-constraint (Eq. (54), Radau) and in the normal
    form of the minimal model (Eq. (9), DOP853), both at rtol 1e-8. The feedforward
    agrees to 1e-6 of the peak force, the motion to 1e-8 (measured 2.5e-9 of 39.4 N and
    4.6e-11 here; 7e-8 and 8e-11 on the cases' 1.6 s trajectory), and the loop stays
    closed along the minimal model's trajectory (2.8e-16 m)."""
    problem = brisk
    out = {"gamma": parallel_gamma(problem.system, 0.0).tolist()}
    tr = problem.invert(out, "classical", approach="transform")
    servo = problem.invert(out, "classical", approach="servo")
    assert tr.ok and servo.ok, (tr.message, servo.message)
    assert np.array_equal(tr.t, servo.t)
    np.testing.assert_allclose(tr.u, servo.u, rtol=0, atol=1e-6 * np.abs(servo.u).max())
    np.testing.assert_allclose(tr.q, servo.q, rtol=0, atol=1e-8)
    assert np.max(tr.loop_residual) < RESIDUAL


def test_geometric_gamma_includes_the_chord_rotation(problem):
    """Gamma_2 = Phi / l = v_s / x_s + Phi^s / l, and its zero dynamics are those of the
    exact output w = 1 of Eq. (57)."""
    G = parallel_gamma(problem.system)
    out = problem.family.base.output
    phi_s = out.phi - (out.x / out.x_s) * out.v_s
    cols = np.arange(problem.system.f)[out.e_slice] - problem.system.n_r
    np.testing.assert_allclose(G[1, cols], out.v_s / out.x_s + phi_s / out.x, atol=1e-14)
    # independently: the derivative of the end-effector's direction seen from the car-1
    # joint with respect to q_e, by central differences of the full deformed kinematics
    # (step 1e-6 in mass-normalised units; truncation ~1e-12, rounding ~1e-10 rad/unit)
    tree = problem.system.tree
    q0 = start_configuration(problem.system, problem.spec.trajectory.start)

    def direction(q):
        R = tree.frame(q, body=out.body)[0]
        d = tree.point_position(q) - R
        return np.arctan2(d[1], d[0])

    h = 1e-6
    dtheta = []
    for j in cols + problem.system.n_r:
        qp, qm = q0.copy(), q0.copy()
        qp[j] += h
        qm[j] -= h
        dtheta.append((direction(qp) - direction(qm)) / (2 * h))
    np.testing.assert_allclose(G[1, cols], dtheta, rtol=1e-6, atol=1e-8)
    assert np.all(G[0] == 0) and np.all(np.delete(G[1], cols) == 0)
    zd_t = analyze(problem.minimal, G, problem.rest_outputs())
    zd_s = servo_zero_dynamics(problem.family.base, np.ones(6))
    np.testing.assert_allclose(np.sort_complex(zd_t.eigenvalues[0]),
                               np.sort_complex(zd_s.eigenvalues[0]), rtol=1e-7)


# ------------------------------------------------------------ the criterion
@pytest.fixture(scope="module")
def batch(problem, p2):
    """w = 0 (P1), P2's weights, w = 1 (unstable zero dynamics) in one batch."""
    W = np.stack([np.zeros(6), np.asarray(p2.summary["weights"]), np.ones(6)])
    return W, evaluate_weights(problem.system, problem.trajectory, W)


def test_batched_criterion_reasons(batch):
    W, c = batch
    assert list(c.reason) == ["ok", "ok", "unstable_zero_dynamics"]
    assert set(c.reason) <= set(REASONS)
    assert c.cost[2] == DEFAULT_COST and c.margin[2] > 0
    assert c.eigenvalues.shape == (3, 2, 18)
    assert np.all(c.extra["nsteps"][:2] > 100) and c.extra["nsteps"][2] == 0


def test_batched_equals_per_particle(problem, batch):
    W, c = batch
    for i in range(2):
        one = evaluate_weights(problem.system, problem.trajectory, W[i:i + 1])
        assert one.reason[0] == c.reason[i]
        assert one.cost[0] == pytest.approx(c.cost[i], rel=1e-6)


def test_batched_criterion_agrees_with_solve_ivp(batch, p1, p2):
    """Against ServoConstraintInversion.classical (Radau, rtol 1e-8) of P1 and P2 (P2's
    from the nightly check's reference)."""
    _, c = batch
    assert c.cost[0] == pytest.approx(p1.inverse.max_error, rel=1e-4)
    # P2's inverse model from the nightly check's run (entry P2-parallel-linear)
    assert c.cost[1] == pytest.approx(p2.summary["max_e_inverse_m"], rel=1e-4)


def test_objective_pickles_as_data():
    obj = WeightsObjective(preset("parallel"))
    state = obj.__getstate__()
    json.dumps(state)  # plain data: the spec, the bounds, the settings
    back = pickle.loads(pickle.dumps(obj))
    assert back.__getstate__() == state
    again = pickle.loads(pickle.dumps(obj))
    assert again.system is back.system  # rebuilt once per process (worker cache)
    c = back(np.ones((1, 6)))
    assert c.reason[0] == "unstable_zero_dynamics"


# ------------------------------------------------------------ API and CLI
def test_api_request_builds_the_weights_problem():
    req = {"kind": "optimize", "system": "parallel", "parameters": "weights"}
    obj, lo, hi, meta = build_problem(req)
    assert isinstance(obj, WeightsObjective) and meta["parameters"] == "weights"
    np.testing.assert_array_equal(lo, -np.ones(6))
    np.testing.assert_array_equal(hi, np.ones(6))
    _, lo, hi, _ = build_problem(req | {"bounds": {"relative": 0.2}})
    np.testing.assert_allclose([lo[0], hi[0]], [0.8, 1.2])
    with pytest.raises(ValueError, match="use 'weights'"):
        validate_request(req | {"parameters": "gamma"})
    with pytest.raises(ValueError, match="6 entries"):
        validate_request(req | {"bounds": {"lower": [-1, -1], "upper": [1, 1]}})
    with pytest.raises(ValueError, match="not available"):
        validate_request({"kind": "optimize", "system": "serial", "parameters": "weights"})


def test_api_optimize_weights_through_run_task(tmp_path):
    req = {"kind": "optimize", "system": "parallel", "parameters": "weights",
           "bounds": {"lower": [-1.0] * 6, "upper": [1.0] * 6},
           "options": {"particles": 3, "iterations": 1, "seed": 0}}
    res = run_task(req, tmp_path)
    for key in ("best_cost", "best_parameters", "weights", "verdict", "margin",
                "eigenvalues", "history", "iterations_run", "options", "bounds",
                "criterion", "seconds", "version"):
        assert key in res, key
    assert len(res["best_parameters"]) == 6 and res["best_parameters"] == res["weights"]
    assert res["verdict"] == "minimum_phase" and 0 < res["best_cost"] < DEFAULT_COST
    assert len(res["eigenvalues"]) == 18 and len(res["history"]) == 1
    saved = json.loads((tmp_path / "result.json").read_text())
    assert saved["best_cost"] == res["best_cost"]
    for name in ("history.csv", "convergence.png", "eigenvalues.png", "error.png"):
        assert (tmp_path / name).stat().st_size > 0, name


def test_cli_optimize_weights_prints_the_weights(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["optimize", "parallel", "--parameters", "weights", "--particles", "2",
               "--iters", "1", "--seed", "0", "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    saved = json.loads((out / "result.json").read_text())
    shown = json.loads(printed.split("weights (secant frame) =")[1].splitlines()[0])
    assert shown == [round(w, 4) for w in saved["weights"]]
    assert f"best f = {saved['best_cost'] * 1e3:.4f} mm" in printed


def test_cli_invert_parallel_csv_columns_in_order(tmp_path, capsys):
    out_csv, out_json = tmp_path / "p1.csv", tmp_path / "p1.json"
    rc = main(["invert", "parallel", "--output", "rigid", "--method", "classical",
               "--simulate", "--csv", str(out_csv), "--json", str(out_json)])
    printed = capsys.readouterr().out
    assert rc == 0 and "minimum_phase" in printed and "max e_abs" in printed
    with open(out_csv, newline="") as fh:
        rows = list(csv.reader(fh))
    names, data = rows[0], np.array(rows[1:], dtype=float)
    elastic = [f"qe{i + 1}" for i in range(9)]
    assert names == [*CSV_HEAD, *elastic, "x", "y", "x_sim", "y_sim", "e_abs", "e_ip", "e_op"]
    col = {n: data[:, i] for i, n in enumerate(names)}
    assert data.shape[0] == 1601
    np.testing.assert_allclose([col["x_d"][0], col["y_d"][0]], [0.5405, 0.9362], atol=5e-5)
    e = np.hypot(col["x_d"] - col["x_sim"], col["y_d"] - col["y_sim"])
    np.testing.assert_allclose(col["e_abs"], e, atol=1e-9)
    summary = json.loads(out_json.read_text())
    assert summary["max_e_abs_m"] == pytest.approx(col["e_abs"].max(), rel=1e-6)
    assert summary["max_constraint_residual"] < RESIDUAL


def test_cli_invert_parallel_bad_output_file(tmp_path, capsys):
    bad = tmp_path / "w.json"
    bad.write_text(json.dumps({"weights": [0.5, 0.5]}))
    rc = main(["invert", "parallel", "--output", str(bad), "--method", "classical"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("relocate: error:") and "6 finite weights" in err


def test_cli_cases_parallel_json_keys(runs, monkeypatch, capsys):
    """``relocate cases parallel --json`` rows: the serial table's keys plus
    max_constraint_residual (the computed case summaries, not recomputed here; P2's run
    is the nightly check's)."""
    import relocate.cases as cases  # relocate.commands.cases imports it when it runs

    names = ["P1", "P3", "P4"]
    monkeypatch.setattr(cases, "run_cases",
                        lambda plant, names, **kw: [runs[n].summary for n in names])
    assert main(["cases", "parallel", "--json", *(a for n in names for a in ("--case", n))]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["case"] for r in rows] == names
    for r in rows:
        assert set(r) == {"case", "verdict", "max_e_abs_m", "peak_input", "seconds",
                          "max_constraint_residual", "status", "message"}
    assert main(["cases", "parallel", *(a for n in names for a in ("--case", n))]) == 0
    table = capsys.readouterr().out
    assert "non_minimum_phase" in table and "P4" in table
