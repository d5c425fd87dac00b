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
    """The weights criterion on the linear kinematics (the quadratic one: qobjective)."""
    return WeightsObjective(preset("parallel").with_options(kinematics="linear"))


def _test_weights(objective, seed: int) -> np.ndarray:
    """w = 0 (P1), two random step-1-feasible weight vectors and w = 1 (unstable)."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(-0.6, 0.6, (40, 6))
    margin, _ = servo_batch_margins(objective.inverse, w)
    return np.vstack([np.zeros(6), w[margin < 0][:2], np.ones(6)])


@pytest.fixture(scope="module")
def weights(objective):
    return _test_weights(objective, 5)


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
    bound makes candidates ``diverged``, a small step budget ``step_limit``.

    The step counts may differ by one: the two engines sum the error norm in different
    orders (a BLAS product against a loop), so a step whose norm lies within rounding of
    1 can go either way. Measured: identical counts with one numpy build, 563 against
    564 with numpy 2.4.6 and f still equal to the last bit."""
    a = evaluate_weights(objective.system, objective.trajectory, weights, **settings)
    b = evaluate_weights(objective.system, objective.trajectory, weights,
                         engine="batched", **settings)
    np.testing.assert_array_equal(a.reason, b.reason)
    assert np.all(np.abs(a.extra["nsteps"] - b.extra["nsteps"]) <= 1)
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


# --------------------------------------------------------------- quadratic kinematics
# The same engine on the model with second-order deformation kinematics
# (relocate.model.quadratic): the output of Eq. (57) with its axial term Q_w, the loop
# points and frames with theirs, the dynamics of relocate.model._quadratic_kernels.
# Measured on this machine: the right-hand side agrees with ServoConstraintInversion to
# <= 5.0e-13 relative, f with the batched reference to <= 1.7e-14 relative on 5
# candidates; the accepted steps differ by up to 2 of ~600 (rounding moves a step's
# error norm across 1: the array reference itself takes 559 or 558 steps for the same
# candidate in batches of 4 and 6), so they are compared to 1 %.


@pytest.fixture(scope="module")
def qobjective():
    return WeightsObjective(preset("parallel").with_options(kinematics="quadratic"))


@pytest.fixture(scope="module")
def qweights(qobjective):
    return _test_weights(qobjective, 1)


def test_the_quadratic_preset_is_supported(qobjective, objective):
    assert qobjective.system.tree.kinematics == "quadratic"
    assert qobjective.inverse.output.Q is not None
    assert compiled_supported(qobjective.inverse)
    # an output without the model's second-order term is not the model's Eq. (57)
    mixed = ServoFamily(qobjective.system, qobjective.trajectory).inverse(np.zeros(6))
    mixed.output = objective.inverse.output
    assert not compiled_supported(mixed)


def test_quadratic_compiled_rhs_equals_servo_inversion(qobjective, qweights):
    """Eq. (54) on the quadratic model at random internal states, w = 1 included (its
    right-hand side exists; only its zero dynamics are unstable)."""
    fam = ServoFamily(qobjective.system, qobjective.trajectory)
    rng = np.random.default_rng(4)
    for w in qweights:
        for t in (0.1, 0.5, 0.9, 1.4):
            x = rng.normal(0.0, 1e-3, 18) * np.r_[np.ones(9), 30 * np.ones(9)]
            ref = fam.inverse(w).internal_dynamics(t, x)
            got = internal_rhs(qobjective.inverse, w, t, x)
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_quadratic_w1_is_the_exact_end_effector(qobjective, objective):
    """With w = 1 the compiled algebraic part puts the quadratic model's end-effector
    (QuadraticSystem.point, with its foreshortening) on r_d and closes the loop, and
    its q is the reference's: the output the kernels evaluate is the exact point."""
    from relocate.inversion.servo_compiled import driven_coordinates

    inv = ServoFamily(qobjective.system, qobjective.trajectory).inverse(np.ones(6))
    tree, rng = qobjective.system.tree, np.random.default_rng(6)
    for t in (0.3, 0.8, 1.2):
        x = rng.normal(0.0, 3e-3, 18) * np.r_[np.ones(9), 30 * np.ones(9)]
        q, qd = driven_coordinates(qobjective.inverse, np.ones(6), t, x)
        r_d = qobjective.trajectory.end_effector(np.array([t]))[0]
        np.testing.assert_allclose(tree.point(q).r, r_d, rtol=0, atol=1e-10)
        assert np.abs(qobjective.system.residual(q)).max() < 1e-10
        q_ref, qd_ref = inv.solve_driven(x[None, :9], x[None, 9:], np.array([t]))
        np.testing.assert_allclose(q, q_ref[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(qd, qd_ref[0], rtol=0, atol=1e-10)
        # the linear model's point (no foreshortening) is off by far more than that
        assert np.abs(objective.system.tree.point(q).r - r_d).max() > 1e-6


@pytest.mark.parametrize("settings", [{}, {"bound": 2e-4}])
def test_quadratic_compiled_engine_equals_batched_reference(qobjective, qweights, settings):
    """f, the reasons and the blow-up times of both engines on the quadratic model."""
    a = evaluate_weights(qobjective.system, qobjective.trajectory, qweights, **settings)
    b = evaluate_weights(qobjective.system, qobjective.trajectory, qweights,
                         engine="batched", **settings)
    np.testing.assert_array_equal(a.reason, b.reason)
    np.testing.assert_allclose(a.cost, b.cost, rtol=1e-9, atol=0)
    np.testing.assert_allclose(a.t_blowup, b.t_blowup, rtol=1e-9, atol=0)
    np.testing.assert_allclose(a.extra["nsteps"], b.extra["nsteps"], rtol=0.01, atol=0)
    if not settings:
        assert list(a.reason) == ["ok", "ok", "ok", "unstable_zero_dynamics"]
    else:
        assert "diverged" in set(a.reason)


def test_quadratic_recorded_states_give_the_criterion(qobjective, qweights):
    """integrate_weights(record=True) on the quadratic model (robust_weights'
    feedforward): the recorded internal states, through the reference's algebraic part
    and QuadraticSystem.point, give the compiled engine's f on the same grid."""
    from relocate.inversion.servo_compiled import integrate_weights

    w, dt = qweights[1], 0.01
    st, _, _, emax, _, xrec = integrate_weights(
        qobjective.inverse, w[None], grid_dt=dt, rtol=1e-6, atol=1e-9, max_steps=6000,
        bound=1.0, record=True)
    assert st[0] == 0 and np.all(np.isfinite(xrec)) and np.all(xrec[0, 0] == 0.0)
    traj = qobjective.trajectory
    tg = traj.t0 + dt * np.arange(xrec.shape[1])
    inv = ServoFamily(qobjective.system, traj).inverse(w)
    q, _ = inv.solve_driven(xrec[0, :, :9], xrec[0, :, 9:], tg)
    e = np.linalg.norm(traj.end_effector(tg) - qobjective.system.tree.point(q).r, axis=1)
    assert e.max() == pytest.approx(emax[0], rel=1e-9)


def test_readme_p2_weights_on_both_kinematics(objective, qobjective):
    """README (issue 14 B, Cost): the criterion f of P2's printed weights on the quadratic
    model and on the linear one, both minimum phase."""
    import re

    from readme_tables import assert_printed, documents_text, numbers

    text = " ".join(documents_text().split())
    m = re.search(r"P2 weights give f = ([\d.]+) mm on the quadratic model against ([\d.]+) "
                  r"mm on the linear one", text)
    assert m, "the README's sentence on P2's weights on both models"
    head = text.index("P2's weights ") + len("P2's weights ")
    w = np.array([float(v) for v in numbers(text[head:text.index(" from a swarm", head)])])
    for obj, printed in ((qobjective, m[1]), (objective, m[2])):
        c = obj.evaluate(w[None])
        assert c.reason[0] == "ok" and c.margin[0] < 0
        assert_printed(c.cost[0], printed, scale=1e3, what=f"{obj.spec.kinematics} f (mm)")
