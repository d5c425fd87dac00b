"""The servo-constraint output of Eq. (57) on the model with second-order deformation
kinematics (relocate.outputs.weighted, "Second order"; issue 14 B): w = 1 is the quadratic
model's exact end-effector, w = 0 the chord point, the Jacobian and the local acceleration
agree with finite differences, the zero-dynamics linearization about rest is the linear
model's (case P4 on the quadratic model, inverted and replayed in the engine, is in
tests/test_parallel_default.py).

Every check can fail: each compares with an independent construction (the model's own
point kinematics, finite differences, the chord through the loop joint, a numerically
integrated foreshortening) and the orders of convergence are measured, not assumed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from relocate.inversion.linearization import rest_configurations, servo_zero_dynamics_matrix
from relocate.inversion.servo_setup import parallel_servo
from relocate.kinematics import desired_trajectories
from relocate.model.system import MarkedPoint
from relocate.systems import preset


@pytest.fixture(scope="module")
def qspec():
    return preset("parallel").with_options(kinematics="quadratic")


@pytest.fixture(scope="module")
def qpar(qspec):
    return qspec.build()


@pytest.fixture(scope="module")
def lpar():
    return preset("parallel").with_options(kinematics="linear").build()


@pytest.fixture(scope="module")
def target(qspec, qpar):
    return desired_trajectories(qspec, qpar)[1]


def _states(par, rng, n=6, qe=1e-2):
    """Random tree states near the working range (the output needs no loop closure)."""
    q = np.zeros((n, par.tree.f))
    q[:, 0] = rng.uniform(-0.1, 0.1, n)
    q[:, 1] = rng.uniform(0.4, 0.7, n)
    q[:, 2] = np.radians(rng.uniform(45.0, 65.0, n))
    q[:, 3] = np.radians(rng.uniform(100.0, 140.0, n))
    q[:, 4:] = qe * rng.standard_normal((n, par.tree.n_e))
    qd = rng.standard_normal((n, par.tree.f))
    qd[:, 4:] *= 0.05
    return q, qd


def test_the_output_has_the_models_kinematics(qpar, lpar, target):
    assert parallel_servo(lpar, target, 1.0).output.Q is None
    out = parallel_servo(qpar, target, 1.0).output
    np.testing.assert_array_equal(out.Q, qpar.tree.quadratic_term(qpar.tree.points[
        "end_effector"])[0])
    assert out.with_weights(0.3).Q is out.Q


@pytest.mark.parametrize("frame", ["secant", "tangent"])
def test_w1_is_the_quadratic_end_effector(qpar, target, rng, frame):
    """y, H, v and the local acceleration of w = 1 equal QuadraticSystem.point's
    (measured over 5 seeds: 3.4e-15 m, 1.04e-13, 1.4e-14 m/s, 2.9e-14 m/s^2). The states
    have q_e ~ 1e-2 in every mode, more than P4 (its first mode reaches 7e-3, the others
    1e-3 and less), so the foreshortening the linear formula misses is 1.7-6.7 cm here,
    far above the tolerances."""
    out = parallel_servo(qpar, target, 1.0, frame=frame).output
    q, qd = _states(qpar, rng)
    ok = out.evaluate(qpar.tree, q, qd)
    pk = qpar.tree.point(q, qd)
    np.testing.assert_allclose(ok.y, pk.r, rtol=0, atol=1e-13)
    np.testing.assert_allclose(ok.H, pk.H, rtol=0, atol=1e-11)
    np.testing.assert_allclose(ok.a, pk.a, rtol=0, atol=1e-11)
    np.testing.assert_allclose(ok.v, pk.v, rtol=0, atol=1e-11)
    # the linear formula misses the foreshortening by far more than that
    lin = dataclasses.replace(out, Q=None).evaluate(qpar.tree, q, qd)
    assert np.abs(lin.y - pk.r).max() > 1e-7


@pytest.mark.parametrize("frame", ["secant", "tangent"])
def test_jacobian_and_local_acceleration_against_finite_differences(qpar, target, rng,
                                                                    frame):
    """For random weights (and a batch of weights, one per state): H = dy/dq and
    a = (dH/dq qd) qd by central differences (h = 1e-6; measured 1.4e-10, 2.4e-10)."""
    q, qd = _states(qpar, rng)
    base = parallel_servo(qpar, target, 0.0, frame=frame).output
    for w in (rng.uniform(-1.0, 1.0, base.phi.size),
              rng.uniform(-1.0, 1.0, (q.shape[0], base.phi.size))):
        out = base.with_weights(w)
        ok = out.evaluate(qpar.tree, q, qd)
        h = 1e-6
        H_fd = np.stack([(out.evaluate(qpar.tree, q + h * e, qd).y
                          - out.evaluate(qpar.tree, q - h * e, qd).y) / (2 * h)
                         for e in np.eye(qpar.tree.f)], axis=2)
        np.testing.assert_allclose(ok.H, H_fd, rtol=0, atol=1e-8)
        dH = (out.evaluate(qpar.tree, q + h * qd, qd).H
              - out.evaluate(qpar.tree, q - h * qd, qd).H) / (2 * h)
        np.testing.assert_allclose(ok.a, np.einsum("bif,bf->bi", dH, qd), rtol=0, atol=1e-8)


def test_tangent_weights_are_the_point_of_the_weighted_deflection(qpar, target, rng):
    """Tangent frame: the output with weights w is exactly the model's end-effector with
    the long arm's elastic coordinates scaled by w (the point Eq. (57) represents)."""
    out = parallel_servo(qpar, target, rng.uniform(-1.0, 1.0, 6), frame="tangent").output
    q, qd = _states(qpar, rng)
    qs = q.copy()
    qs[:, out.e_slice] *= out.weights
    np.testing.assert_allclose(out.evaluate(qpar.tree, q, qd).y, qpar.tree.point(qs).r,
                               rtol=0, atol=1e-13)


def _relative_foreshortening(body, x, x_s, n_int=4001):
    """Q^s(x) = int_0^x (psi - v_s / x_s)(psi - v_s / x_s)^T by Simpson's rule on the
    body's own slopes (independent of relocate.model.quadratic)."""
    xi = np.linspace(0.0, x, n_int)
    v_s = body.shape_at(x_s)[0][1]
    d = np.stack([body.shape_at(s)[1] for s in xi]) - v_s / x_s
    wts = np.ones(n_int)
    wts[1:-1:2], wts[2:-1:2] = 4.0, 2.0
    return np.einsum("k,ka,kb->ab", wts * (xi[1] - xi[0]) / 3.0, d, d)


def test_secant_weights_are_the_weighted_point_on_the_chord_to_second_order(qpar, lpar,
                                                                          target, rng):
    """Secant frame, built independently: the chord through the arm's joint and the loop
    joint (both QuadraticSystem.point), and on it the point [x - 1/2 (w q)^T Q^s (w q),
    (w q) Phi^s]. The output differs from it at third order in q_e (error ratio ~8 per
    halving; measured 7.995-7.997), w = 0 included (the chord point at distance x), while
    the linear model's formula is off at second order (measured 4.0-4.6, the third order
    still in it at the largest amplitude)."""
    tree = qpar.tree
    lp = qpar.loops[0]
    body = tree.bodies[lp.b.body]
    q0, _ = _states(qpar, rng, n=4, qe=1.0)
    Qs = None
    for w in (np.zeros(6), rng.uniform(-1.0, 1.0, 6)):
        out = parallel_servo(qpar, target, w).output
        if Qs is None:
            Qs = _relative_foreshortening(body, out.x, out.x_s)
        ps = out.phi - (out.x / out.x_s) * out.v_s
        lin = parallel_servo(lpar, target, w).output
        err, err_lin = [], []
        for s in (2e-3, 1e-3, 5e-4):
            q = q0.copy()
            q[:, 4:] *= s
            o = tree.point(q, name=MarkedPoint(lp.b.body, 0.0)).r
            u = tree.point(q, name=lp.b).r - o
            u /= np.linalg.norm(u, axis=1)[:, None]
            n = u @ np.array([[0.0, 1.0], [-1.0, 0.0]])
            wq = q[:, out.e_slice] * w
            a = out.x - 0.5 * np.einsum("ba,ac,bc->b", wq, Qs, wq)
            ref = o + a[:, None] * u + (wq @ ps)[:, None] * n
            err.append(np.abs(out.evaluate(tree, q, 0 * q).y - ref).max())
            err_lin.append(np.abs(lin.evaluate(tree, q, 0 * q).y - ref).max())
        ratios, ratios_lin = np.divide(err[:-1], err[1:]), np.divide(err_lin[:-1], err_lin[1:])
        assert np.all((ratios > 7.0) & (ratios < 9.0)), (w, err)
        assert np.all((ratios_lin > 3.0) & (ratios_lin < 6.0)), (w, err_lin)


def test_zero_dynamics_about_rest_are_the_linear_models(qpar, lpar, target):
    """The closed-form linearization (servo_zero_dynamics_matrix) at the rest
    configurations is the same on both kinematics (measured 1e-13 relative) and on the
    quadratic model equals the central-difference Jacobian of the full internal dynamics
    of Eq. (54) about rest (h = 1e-7; measured 1e-10 relative): the second-order terms
    and their gradients vanish at q_e = 0."""
    for w in (1.0, 0.0):
        qinv = parallel_servo(qpar, target, w)
        linv = parallel_servo(lpar, target, w)
        for end, t in (("start", 0.0), ("end", float(target.horizon))):
            (q0,) = rest_configurations(qinv, [target.rest(end)])
            (l0,) = rest_configurations(linv, [target.rest(end)])
            np.testing.assert_array_equal(q0, l0)
            A = servo_zero_dynamics_matrix(qinv, w, q0)
            A_lin = servo_zero_dynamics_matrix(linv, w, l0)
            scale = np.abs(A).max()
            np.testing.assert_allclose(A, A_lin, rtol=0, atol=1e-11 * scale)
            h = 1e-7
            E = np.eye(A.shape[0])
            J = (qinv.internal_dynamics(t, h * E) - qinv.internal_dynamics(t, -h * E)) / (2 * h)
            np.testing.assert_allclose(J, A, rtol=0, atol=1e-8 * scale)
