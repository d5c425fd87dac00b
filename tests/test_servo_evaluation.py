"""The loop closure and the servo-constraints in compiled code on the inversion and the
simulation paths (relocate.inversion.servo_evaluation, minimal_compiled) against the
array reference (ServoConstraintInversion.evaluate with the QR projections,
MinimalCoordinates.reduce with the array Newton) at random states along the trajectory:
the two-car preset on both kinematics and the five-bar of examples/five_bar.yaml."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from relocate.inversion.minimal_compiled import compiled_minimal
from relocate.inversion.servo_evaluation import CompiledServoInversion, compiled_inversion
from relocate.plant.loops import LoopPlant
from relocate.systems import load_spec, preset

ROOT = Path(__file__).resolve().parents[1]
MACHINES = ["parallel-linear", "parallel-quadratic", "five_bar"]


def _spec(name):
    if name == "five_bar":
        return load_spec(ROOT / "examples" / "five_bar.yaml")
    return preset("parallel").with_options(kinematics=name.split("-")[1])


@pytest.fixture(scope="module", params=MACHINES)
def plant(request):
    return LoopPlant(_spec(request.param))


def _close(a, b, rtol):
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * max(np.abs(b).max(), 1e-300))


def test_compiled_servo_states_equal_the_array_reference(plant):
    """q, qd, qdd, u_d and lambda of Eq. (50), (54), (56) at random internal states for
    w = 0 and a non-uniform w, cold and warm (the batch in time order), to rounding."""
    n_w = plant.n_weights
    rng = np.random.default_rng(3)
    for w in (np.zeros(n_w), np.linspace(0.3, 0.9, n_w)):
        ref = plant.family.inverse(w)
        n = ref.n_i
        T = np.linspace(0.15, 1.5, 7)
        X = rng.normal(0.0, 1e-3, (7, 2 * n)) * np.r_[np.ones(n), 30 * np.ones(n)]
        want = ref.evaluate(T, X)
        for warm in (False, True):
            fast = compiled_inversion(ref, warm=warm)
            assert isinstance(fast, CompiledServoInversion)
            got = fast.evaluate(T, X)
            assert fast.fallbacks == 0
            _close(got.q, want.q, 1e-12)
            _close(got.qd, want.qd, 1e-11)
            for key in ("qdd", "u", "lam"):
                _close(getattr(got, key), getattr(want, key), 1e-9)
            again = fast.evaluate(T, X)  # warm from the last call's solution
            _close(again.qdd, want.qdd, 1e-9)


def test_compiled_minimal_form_equals_the_array_reference(plant):
    """The partitioning (q, qd, J_c, b'') and Mbar, kbar, gbar, Bbar of Eq. (33) at
    random states about the rigid trajectory, to rounding."""
    mc = plant.minimal
    rng = np.random.default_rng(5)
    T = np.linspace(0.15, 1.5, 7)
    q = plant.rigid_trajectory.configuration(T)
    if q.shape[1] < plant.system.f:
        q = np.concatenate([q, np.zeros((7, plant.system.f - q.shape[1]))], axis=1)
    qi = mc.independent_of(q)
    qi[:, mc.n_r:] += rng.normal(0.0, 1e-3, (7, mc.n_e))
    qdi = rng.normal(0.0, 0.1, qi.shape)
    part, *terms = mc.reduce(qi, qdi)
    fast = compiled_minimal(mc)
    got, *fterms = fast.reduce(qi, qdi)
    assert fast.fallbacks == 0
    _close(got.q, part.q, 1e-12)
    for a, b in ((got.qd, part.qd), (got.Jc, part.Jc), (got.b, part.b)):
        _close(a, b, 1e-10)
    np.testing.assert_allclose(got.cond, part.cond, rtol=1e-7)
    for a, b in zip(fterms, terms, strict=True):
        _close(a, b, 1e-10)


def test_a_failing_state_is_the_reference_s_error():
    """Where the loop cannot close the compiled state falls back to the array code, which
    raises with its reason (no made-up value): the five-bar's motors at pi and 0 put the
    elbows 0.95 m apart, beyond the distal links' 2 x 0.40 m."""
    from relocate.model.constraints import EVALUATION_ERRORS

    plant = LoopPlant(_spec("five_bar"))
    fast = compiled_minimal(plant.minimal)
    qi = np.zeros((1, plant.minimal.f))
    qi[0, :2] = np.pi, 0.0
    with pytest.raises(EVALUATION_ERRORS):
        fast.reduce(qi, np.zeros_like(qi))
    assert fast.fallbacks == 1
