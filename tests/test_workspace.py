"""One output for a workspace (docs/workspace.md): motion sets, the criterion over them,
the held-out evaluation, and the feedforward on demand of a chosen output along a new
motion (its compiled fast path against the reference inversion)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from relocate.cli import main
from relocate.inversion.classical import classical_inversion
from relocate.plant import make_plant
from relocate.relocation.criterion import DEFAULT_COST, SerialObjective
from relocate.relocation.evaluate import evaluate_output
from relocate.relocation.feedforward import feedforward
from relocate.relocation.workspace import WorkspaceObjective
from relocate.systems import preset
from relocate.systems.motions import load_motions, load_trajectory, with_trajectory
from relocate.trajectory import WorkspaceError

BOX = [[0.12, -0.50], [0.36, -0.35]]
MOTION = {"kind": "line", "start": [0.20, -0.40], "end": [0.32, -0.50]}


@pytest.fixture(scope="module")
def plant():
    return make_plant("serial")


@pytest.fixture(scope="module")
def gamma(plant):
    """A minimum-phase output of the serial preset: 0.9 x its geometric Gamma."""
    return 0.9 * plant.geometric()


def test_random_motions_are_seeded_lines_in_the_box():
    a = load_motions({"random": {"count": 6, "box": BOX, "duration": 0.8, "seed": 4}})
    b = load_motions({"random": {"count": 6, "box": BOX, "duration": 0.8, "seed": 4}})
    c = load_motions({"random": {"count": 6, "box": BOX, "duration": 0.8, "seed": 5}})
    lines = a.trajectories()
    assert len(a) == 6 and a.aggregate == "worst"
    assert lines == b.trajectories() and lines != c.trajectories()
    for tr in lines:
        assert tr.kind == "line" and (tr.t0, tr.tf, tr.horizon) == (0.2, 1.0, 1.4)
        for p in (tr.start, tr.end):
            assert BOX[0][0] <= p[0] <= BOX[1][0] and BOX[0][1] <= p[1] <= BOX[1][1]


def test_motion_sets_refuse_bad_input_naming_the_field(tmp_path):
    with pytest.raises(ValueError, match="box"):
        load_motions({"random": {"count": 3, "box": [[0.3, -0.5], [0.1, -0.4]]}})
    with pytest.raises(ValueError, match="motions"):
        load_motions({})
    with pytest.raises(ValueError, match="aggregate"):
        load_motions({"motions": [MOTION], "aggregate": "best"})
    f = tmp_path / "m.yaml"
    f.write_text("motions:\n  - {kind: arc, centre: [0.2, -0.4], radius: 0.05, "
                 "start_angle: 0, end_angle: 1.5}\n  - {start: [0.2, -0.4], end: "
                 "[0.3, -0.4]}\naggregate: mean\n")
    m = load_motions(f)
    assert [t.kind for t in m.trajectories()] == ["arc", "line"] and m.aggregate == "mean"
    assert load_trajectory(MOTION).end == (0.32, -0.50)


def test_the_compiled_feedforward_is_the_reference_inversion(plant, gamma):
    """The fast path (the criterion's compiled integrator, states recorded) against
    solve_ivp's DOP853 at rtol 1e-8 along the same new motion; its predicted error is
    the criterion's f of that motion (the same steps)."""
    spec = with_trajectory(preset("serial"), MOTION)
    ff = feedforward(spec, {"gamma": gamma.tolist()}, rate=1000)
    assert ff.ok and ff.summary["engine"] == "compiled" and ff.summary["samples"] == 1601
    ref_plant = make_plant(spec)
    ref = classical_inversion(ref_plant.system, gamma, ref_plant.trajectory,
                              t_eval=ff.inverse.t)
    u_peak = np.abs(ref.u).max()
    assert np.abs(ff.inverse.u - ref.u).max() < 1e-6 * u_peak
    assert np.abs(ff.inverse.q - ref.q).max() < 1e-8
    f = SerialObjective(spec, ref_plant.objective()[0].parameterization).evaluate(
        ref_plant.objective()[0].parameterization.parameters(gamma)[None]).cost[0]
    assert abs(ff.summary["max_e_inverse_m"] - f) < 1e-12
    assert ff.summary["zero_dynamics"]["verdict"] == "minimum_phase"
    assert ff.units["T1"] == "N m" and ff.units["alpha_dot"] == "rad/s"


def test_feedforward_grid_rate_and_refusals(gamma):
    spec = preset("serial")
    ff = feedforward(spec, {"gamma": gamma.tolist()}, MOTION, rate=250)
    np.testing.assert_allclose(np.diff(ff.columns["t"]), 1 / 250, rtol=1e-12)
    assert ff.columns["t"][-1] == pytest.approx(1.6)
    with pytest.raises(WorkspaceError, match=r"outside the workspace") as err:
        feedforward(spec, {"gamma": gamma.tolist()}, {**MOTION, "end": [0.70, -0.50]})
    assert "t = " in str(err.value) and "(0." in str(err.value)
    bad = feedforward(spec, "geometric", MOTION)
    assert bad.summary["status"] == "diverged" and "t = " in bad.summary["message"]
    assert bad.summary["zero_dynamics"]["verdict"] == "non_minimum_phase"


def test_the_workspace_criterion_is_the_worst_or_mean_of_the_motions(plant, gamma):
    objective = plant.objective()[0]
    motions = {"random": {"count": 3, "box": BOX, "seed": 2}}
    ws = WorkspaceObjective(plant.spec, motions, objective)
    p = objective.parameterization.parameters(gamma)
    geo = objective.parameterization.parameters(plant.geometric())
    c = ws.evaluate(np.stack([p, geo]))
    single = [SerialObjective(with_trajectory(plant.spec, tr),
                              objective.parameterization).evaluate(p[None]).cost[0]
              for tr in ws.motion_set.trajectories()]
    assert c.reason.tolist() == ["ok", "unstable_zero_dynamics"]
    assert c.cost[0] == pytest.approx(max(single), rel=1e-12) and c.cost[1] == DEFAULT_COST
    mean = WorkspaceObjective(plant.spec, {**motions, "aggregate": "mean"}, objective)
    assert mean.evaluate(p[None]).cost[0] == pytest.approx(np.mean(single), rel=1e-12)
    import pickle

    again = pickle.loads(pickle.dumps(ws))
    assert again.evaluate(p[None]).cost[0] == c.cost[0]


def test_held_out_evaluation_and_the_cli(gamma, tmp_path):
    out = tmp_path / "g.json"
    out.write_text(json.dumps({"gamma": gamma.tolist()}))
    held = tmp_path / "held.yaml"
    held.write_text(f"random: {{count: 4, box: {BOX}, seed: 9}}\n")
    r = evaluate_output(preset("serial"), {"gamma": gamma.tolist()}, load_motions(held))
    assert r["output_summary"]["non_minimum_phase"] == 0 and r["output_summary"]["ok"] == 4
    # the relocated output beats the rigid one on every motion
    assert all(m["f_m"] < m["rigid_f_m"] for m in r["motions"])
    assert main(["evaluate", "serial", "--output", str(out), "--motions", str(held),
                 "--json", str(tmp_path / "e.json"), "--plot", str(tmp_path / "e.png")]) == 0
    assert json.loads((tmp_path / "e.json").read_text())["count"] == 4
    assert (tmp_path / "e.png").stat().st_size > 1000
    traj = tmp_path / "m.yaml"
    traj.write_text("kind: line\nstart: [0.2, -0.4]\nend: [0.32, -0.5]\n")
    assert main(["feedforward", "serial", "--output", str(out), "--trajectory", str(traj),
                 "--rate", "500", "--csv", str(tmp_path / "ff.csv")]) == 0
    rows = list(csv.reader((tmp_path / "ff.csv").open()))
    assert rows[0][0] == "t" and rows[0][-1] == "e" and len(rows) == 1 + 801


def test_small_workspace_optimum_stays_minimum_phase_on_held_out_motions(plant):
    """The report of docs/workspace.md at a small size: the single-path swarm and the
    workspace swarm (4 training motions, step 1 on a grid over their box), 16 particles
    x 4 iterations each, evaluated on 6 held-out motions of the same box: the workspace
    optimum is minimum phase and finite on every one, and beats the rigid output on
    each (the full-size figures are the nightly's and docs/workspace.md's commands)."""
    from relocate.relocation.swarm import SwarmOptions, particle_swarm

    objective, lo, hi, _ = plant.objective()
    opts = SwarmOptions(particles=16, iterations=4, seed=1)
    ws = WorkspaceObjective(plant.spec, {"random": {"count": 4, "box": BOX, "seed": 1}},
                            objective)
    best = particle_swarm(ws, lo, hi, opts)
    assert best.best_cost < DEFAULT_COST
    G = objective.parameterization.gammas(best.best_parameters)[0]
    held = {"random": {"count": 6, "box": BOX, "seed": 1001}}
    r = evaluate_output(plant.spec, {"gamma": G.tolist()}, held)
    s = r["output_summary"]
    assert (s["ok"], s["non_minimum_phase"], s["diverged"]) == (6, 0, 0)
    assert all(m["f_m"] < m["rigid_f_m"] for m in r["motions"])
    assert s["worst_m"] < 2e-3  # measured 1.34 mm (the rigid output's worst: 83 mm)


def test_the_motions_of_a_candidate_in_one_compiled_loop_are_the_motion_by_motion_path(
        plant, gamma):
    """The compiled loop over (candidate, motion) members against the reference, one
    batched single-motion criterion per motion: the same f, reasons and margins to the
    bit, with and without the early stop, for both aggregates. The divergence bound is
    set between the deflections of the first two motions, so that a candidate finishes
    the first, diverges on the second and is not integrated on the third."""
    from relocate.inversion.classical_states import integrate_states

    objective = plant.objective()[0]
    motions = [{"kind": "line", "start": [0.24, -0.45], "end": [0.25, -0.455]},
               {"kind": "line", "start": [0.14, -0.48], "end": [0.34, -0.40]}, MOTION]
    probe = WorkspaceObjective(plant.spec, {"motions": motions}, objective)
    peak = []
    for tr in probe.trajectories[:2]:
        t = np.arange(tr.t0, tr.horizon, 1e-3)
        x = integrate_states(plant.system, tr, gamma, t)[0]
        peak.append(np.abs(x[:, :plant.system.n_e]).max())
    assert peak[1] > 4 * peak[0]  # the long line bends the arm more
    base = SerialObjective(plant.spec, objective.parameterization,
                           bound=np.sqrt(peak[0] * peak[1]), system=objective.system,
                           trajectory=objective.trajectory)
    p0 = objective.parameterization.parameters(gamma)
    rng = np.random.default_rng(3)
    p = np.vstack([p0, p0 * (1 + 0.04 * (rng.random((4, p0.size)) - 0.5)),
                   objective.parameterization.parameters(plant.geometric())])
    for aggregate in ("worst", "mean"):
        data = {"motions": motions, "aggregate": aggregate}
        ws = WorkspaceObjective(plant.spec, data, base)
        ref = WorkspaceObjective(plant.spec, data, base, engine="sequential")
        assert ws._compiled_motions(ws._designs(p)) is not None
        for stop_early in (True, False):
            a = ws.outputs(ws._designs(p), stop_early)
            b = ref.outputs(ref._designs(p), stop_early)
            for x, y in zip(a[::2], b[::2], strict=True):
                assert np.array_equal(x, y, equal_nan=True)
            assert a[1].tolist() == b[1].tolist()
            if stop_early:
                assert a[1][0].tolist() == ["ok", "diverged", "skipped"]
                assert a[1][-1].tolist() == ["unstable_zero_dynamics", "skipped", "skipped"]
            else:
                assert a[1][0].tolist()[:2] == ["ok", "diverged"]
        c, d = ws.evaluate(p), ref.evaluate(p)
        assert np.array_equal(c.cost, d.cost) and c.reason.tolist() == d.reason.tolist()
        assert np.array_equal(c.margin, d.margin)


def test_the_parallel_machines_motions_in_one_compiled_loop_are_the_sequential_path():
    """The same for the weights of the parallel preset (WeightsProblem members): the
    single-path optimum of docs/workspace.md, the rigid output and the exact
    end-effector (w = 1) on two short lines, and with a step budget that the first
    motion exhausts (the second then skipped)."""
    from relocate.relocation.weights import WeightsObjective

    plant = make_plant("parallel")
    objective = plant.objective()[0]
    timing = {"t0": 0.1, "tf": 0.4, "horizon": 0.5}
    motions = {"motions": [{"kind": "line", "start": [0.60, 0.85], "end": [0.63, 0.83],
                            **timing},
                           {"kind": "line", "start": [0.70, 0.80], "end": [0.68, 0.82],
                            **timing}]}
    W = np.array([[0.8191, 0.6887, -0.2493, -0.879, -0.8813, 0.9035], np.zeros(6),
                  np.ones(6)])
    for max_steps in (objective.settings["max_steps"], 50):
        base = WeightsObjective(plant.spec, max_steps=max_steps, system=objective.system,
                                trajectories=(objective.rigid_trajectory,
                                              objective.trajectory))
        ws = WorkspaceObjective(plant.spec, motions, base)
        ref = WorkspaceObjective(plant.spec, motions, base, engine="sequential")
        assert ws._compiled_motions(W) is not None
        for stop_early in (True, False) if max_steps == 50 else (False,):
            a, b = ws.outputs(W, stop_early), ref.outputs(W, stop_early)
            for x, y in zip(a[::2], b[::2], strict=True):
                assert np.array_equal(x, y, equal_nan=True)
            assert a[1].tolist() == b[1].tolist()
        if max_steps == 50:
            assert a[1][1].tolist() == ["step_limit", "step_limit"]
            assert ws.outputs(W, True)[1][1].tolist() == ["step_limit", "skipped"]
            continue
        assert a[1][:2].tolist() == [["ok", "ok"], ["ok", "ok"]]
        # two threads at once (a swarm's chunks) give what one gives
        from concurrent.futures import ThreadPoolExecutor

        W4 = np.vstack([W, 0.5 * W[:1]])
        one = ws.outputs(W4, False)
        with ThreadPoolExecutor(2) as pool:
            parts = list(pool.map(lambda X, ws=ws: ws.outputs(X, False), (W4[:2], W4[2:])))
        for i in (0, 2):
            assert np.array_equal(one[i], np.concatenate([q[i] for q in parts]),
                                  equal_nan=True)


def test_a_workspace_swarm_bounded_in_the_compiled_loop_finds_the_same_bits(plant):
    """particle_swarm over the compiled loop (two threads, each particle's personal best
    as its cutoff: the worst case stops a candidate once its running max e on a motion
    reaches it) and over the sequential path (one worker, no cutoff): the same best f
    and parameters to the bit, with fewer members integrated to the end."""
    from relocate.relocation.swarm import SwarmOptions, particle_swarm
    from relocate.relocation.workers import default_parallel

    objective, lo, hi, _ = plant.objective()
    motions = {"random": {"count": 3, "box": BOX, "seed": 2}}
    ws = WorkspaceObjective(plant.spec, motions, objective)
    ref = WorkspaceObjective(plant.spec, motions, objective, engine="sequential")
    assert ws.bounded_evaluation and default_parallel(ws).workers == 2
    assert not ref.bounded_evaluation and default_parallel(ref).workers == 1
    # the box of 0.9 x the geometric Gamma +/- 4 %: most candidates minimum phase
    p0 = objective.parameterization.parameters(0.9 * plant.geometric())
    box = (np.minimum(0.96 * p0, 1.04 * p0), np.maximum(0.96 * p0, 1.04 * p0))
    opts = SwarmOptions(particles=8, iterations=4, seed=1)
    a, b = particle_swarm(ws, *box, opts), particle_swarm(ref, *box, opts)
    assert a.best_cost < DEFAULT_COST
    assert a.best_cost == b.best_cost
    assert np.array_equal(a.best_parameters, b.best_parameters)
    assert sum(h["reasons"].get("bounded", 0) for h in a.history) > 0
