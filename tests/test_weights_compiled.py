"""The compiled engine of the parallel machine's weights criterion
(relocate.inversion.servo_compiled, servo_kernels) against the array reference
(evaluate_weights(..., engine="batched"): ServoConstraintInversion with the QR
projections, all candidates in one integrate_batch).

Measured on this machine: the right-hand side agrees to <= 3.2e-13 relative (the saddle-
point solve against the QR projections), both engines take the same accepted steps, and
f agrees to <= 1.9e-14 relative on 8 feasible candidates; 1e-9 leaves room for other
compilers and BLAS, far below the 1e-4 the criterion's tolerance (rtol 1e-6) resolves.
"""

from __future__ import annotations

import numpy as np
import pytest

from relocate.inversion.servo_compiled import compiled_supported, internal_rhs
from relocate.relocation.weights import ServoFamily, WeightsObjective, evaluate_weights
from relocate.systems.presets import preset
from relocate.zero_dynamics import servo_batch_margins


@pytest.fixture(scope="module")
def objective():
    return WeightsObjective(preset("parallel"))


@pytest.fixture(scope="module")
def weights(objective):
    """w = 0 (P1), two random step-1-feasible weight vectors and w = 1 (unstable)."""
    rng = np.random.default_rng(5)
    w = rng.uniform(-0.6, 0.6, (40, 6))
    margin, _ = servo_batch_margins(objective.inverse, w)
    return np.vstack([np.zeros(6), w[margin < 0][:2], np.ones(6)])


def test_the_preset_is_supported(objective):
    assert compiled_supported(objective.inverse)


def test_compiled_rhs_equals_servo_inversion(objective, weights):
    """Eq. (54) at random internal states: Newton, projections and dynamics."""
    fam = ServoFamily(objective.system, objective.trajectory)
    rng = np.random.default_rng(1)
    for w in weights[:3]:
        for t in (0.1, 0.5, 0.9, 1.4):
            x = rng.normal(0.0, 1e-3, 18) * np.r_[np.ones(9), 30 * np.ones(9)]
            ref = fam.inverse(w).internal_dynamics(t, x)
            got = internal_rhs(objective.inverse, w, t, x)
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize("settings", [{}, {"bound": 2e-4}, {"max_steps": 300}])
def test_compiled_engine_equals_batched_reference(objective, weights, settings):
    """f, the reasons, the step counts and the blow-up times of both engines; a tight
    bound makes candidates ``diverged``, a small step budget ``step_limit``."""
    a = evaluate_weights(objective.system, objective.trajectory, weights, **settings)
    b = evaluate_weights(objective.system, objective.trajectory, weights,
                         engine="batched", **settings)
    np.testing.assert_array_equal(a.reason, b.reason)
    np.testing.assert_array_equal(a.extra["nsteps"], b.extra["nsteps"])
    np.testing.assert_allclose(a.cost, b.cost, rtol=1e-9, atol=0)
    np.testing.assert_allclose(a.t_blowup, b.t_blowup, rtol=1e-9, atol=0)
    if not settings:
        assert list(a.reason) == ["ok", "ok", "ok", "unstable_zero_dynamics"]
    elif "bound" in settings:
        assert "diverged" in set(a.reason)
    else:
        assert "step_limit" in set(a.reason)


def test_compiled_engine_is_independent_of_the_batch(objective, weights):
    """Each candidate is integrated on its own: the same bits alone or in any batch (a
    swarm split over workers gives the same result)."""
    W = np.vstack([weights, weights[1:3] * 0.5])
    batch = objective.evaluate(W)
    order = np.random.default_rng(0).permutation(len(W))
    shuffled = objective.evaluate(W[order])
    np.testing.assert_array_equal(shuffled.cost, batch.cost[order])
    np.testing.assert_array_equal(shuffled.reason, batch.reason[order])
    for i in (0, 2, 4):
        assert objective.evaluate(W[i:i + 1]).cost[0] == batch.cost[i]


def test_engine_is_validated(objective):
    with pytest.raises(ValueError, match="engine"):
        evaluate_weights(objective.system, objective.trajectory, np.zeros(6), engine="x")


def test_condition_number_equals_numpy():
    """The one-sided Jacobi condition number of the Newton check against numpy's SVD
    (numpy.linalg.cond, the reference's) up to condition numbers of 1e9 and infinite for
    a singular matrix. Against 50-digit singular values (mpmath) both are within 1e-8
    relative at 1e9 and 1e-11 at 6e4 (measured), so they agree to 1e-7 here and decide
    the limit COND_MAX = 1e10 alike but within that much of it."""
    from relocate.inversion.servo_kernels import driven_condition

    rng = np.random.default_rng(2)
    for k in range(5):
        U, s, Vt = np.linalg.svd(rng.normal(size=(4, 4)))
        s[-1] *= 10.0 ** (-2 * k)
        A = U @ np.diag(s) @ Vt
        assert driven_condition(A) == pytest.approx(np.linalg.cond(A), rel=1e-7)
    assert driven_condition(np.diag([1.0, 1.0, 1.0, 0.0])) == np.inf
