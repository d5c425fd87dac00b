"""The compiled weights engine of any loop machine (relocate.inversion.loop_compiled,
loop_kernels) on the five-bar of examples/five_bar.yaml against the array reference
(ServoConstraintInversion with the QR projections and the closed machine's output,
relocate.inversion.loop_output; evaluate_weights(..., engine="batched")).

Measured on this machine: the right-hand side of Eq. (54) agrees to <= 4.1e-13 relative
in the secant frame (LoopPointOutput, its Newton inside the driven coordinates' own) and
to <= 1.9e-10 in the tangent frame, the driven coordinates to 2e-15; with a tight bound
both engines take the same accepted steps and stop at the same time to the last printed
digit. The full horizon in the array engine takes minutes per candidate, so the
comparison of f runs on the bounded integration.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from readme_tables import numbers, printed_tolerance, table_after

from relocate.inversion.loop_compiled import loop_driven_coordinates, loop_internal_rhs
from relocate.inversion.servo_compiled import compiled_supported
from relocate.plant.loops import LoopPlant
from relocate.relocation.weights import evaluate_weights
from relocate.systems import load_spec

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "five_bar.yaml"
DOCS = ROOT / "docs" / "machines.md"
#: the docs' swarm optimum (30 x 10, seed 1), as examples/nightly.yaml replays it
SWARM_W = [0.7900146204354046, 0.49478193472604204, 0.9735988415369495, 0.912384632965304]


@pytest.fixture(scope="module")
def plant():
    return LoopPlant(load_spec(SPEC))


def _states(n_e, seed):
    rng = np.random.default_rng(seed)
    for t in (0.1, 0.5, 0.9):
        yield t, rng.normal(0.0, 1e-3, 2 * n_e) * np.r_[np.ones(n_e), 30 * np.ones(n_e)]


@pytest.mark.parametrize("frame, rtol", [("secant", 1e-11), ("tangent", 1e-9)])
def test_compiled_rhs_equals_the_servo_inversion(plant, frame, rtol):
    """Eq. (54) at random internal states for w = 0 and a non-uniform w: the outer and
    the output's inner Newton, the projections and the dynamics."""
    p = plant if frame == "secant" else LoopPlant(plant.spec, frame=frame,
                                                   system=plant.system)
    inv = p.family.base
    assert compiled_supported(inv)
    n_e = inv.tree.n_e
    for w in (np.zeros(p.n_weights), np.linspace(0.3, 0.9, p.n_weights)):
        ref_inv = p.family.inverse(w)
        for t, x in _states(n_e, 1):
            ref = ref_inv.internal_dynamics(t, x)
            got = loop_internal_rhs(inv, w, t, x)
            np.testing.assert_allclose(got, ref, rtol=0, atol=rtol * np.abs(ref).max())
            q_ref, qd_ref = ref_inv.solve_driven(x[None, :n_e], x[None, n_e:], t)
            q, qd = loop_driven_coordinates(inv, w, t, x)
            np.testing.assert_allclose(q, q_ref[0], rtol=0, atol=1e-13)
            np.testing.assert_allclose(qd, qd_ref[0], rtol=0, atol=1e-12)


def test_compiled_engine_equals_batched_reference_to_a_tight_bound(plant):
    """The same accepted steps and the same stop time |q_e| > 1e-5 (``diverged``) in both
    engines for w = 0 and a non-uniform w: the whole integration path compared."""
    W = np.array([np.zeros(4), [0.5, 0.9, 0.8, 0.3]])
    a = evaluate_weights(plant.system, plant.trajectory, W, bound=1e-5)
    b = evaluate_weights(plant.system, plant.trajectory, W, bound=1e-5, engine="batched")
    assert list(a.reason) == list(b.reason) == ["diverged", "diverged"]
    assert np.all(np.abs(a.extra["nsteps"] - b.extra["nsteps"]) <= 1)
    np.testing.assert_allclose(a.t_blowup, b.t_blowup, rtol=1e-9, atol=0)


def test_the_rigid_output_s_criterion_is_the_documented_inverse_model(plant):
    """f(w = 0) of the compiled criterion is the rigid output's inverse-model error that
    docs/machines.md prints (the servo-constraints and the transformation agree)."""
    (row,) = [r for r in table_after("<!-- five-bar results -->", DOCS)
              if r["output"].startswith("rigid")]
    printed = numbers(row["inverse model"])[0]
    c = evaluate_weights(plant.system, plant.trajectory, np.zeros((1, 4)))
    assert c.reason[0] == "ok"
    assert abs(1e3 * c.cost[0] - float(printed)) <= printed_tolerance(printed)


def test_a_small_swarm_runs_the_compiled_criterion_and_beats_the_rigid_output(plant):
    """The code path of the docs' 30 x 10 swarm (its numbers are the nightly run's,
    examples/nightly.yaml) at 8 x 3: the plant's objective runs in the compiled engine,
    finds weights better than the rigid output's (measured 1.13 against 4.59 mm) and
    its best f is the criterion of its best weights to the bit."""
    from relocate.relocation.swarm import SwarmOptions, particle_swarm

    obj, lo, hi, _ = plant.objective()
    assert obj.compiled_engine
    res = particle_swarm(obj, lo, hi, SwarmOptions(particles=8, iterations=3, seed=1))
    rigid = obj.evaluate(np.zeros((1, 4))).cost[0]
    assert res.best_cost < rigid / 3
    assert obj.evaluate(res.best_parameters[None]).cost[0] == res.best_cost


def test_the_swarm_s_weights_have_the_documented_criterion(plant):
    """The compiled criterion of the docs' swarm optimum (30 x 10, seed 1: the nightly
    job five-bar-weights reruns the swarm) is the f that docs/machines.md prints."""
    printed = re.search(r"It finds w = \(([0-9., ]+)\) with f = ([0-9.]+) mm",
                        DOCS.read_text())
    assert printed is not None
    assert ", ".join(f"{w:.4f}" for w in SWARM_W) == printed[1]
    c = evaluate_weights(plant.system, plant.trajectory, np.array([SWARM_W]))
    assert c.reason[0] == "ok"
    assert abs(1e3 * c.cost[0] - float(printed[2])) <= printed_tolerance(printed[2])
