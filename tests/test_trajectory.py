"""Desired trajectories (relocate.trajectory): the ninth-order rest-to-rest polynomial,
straight lines and the rigid inverse kinematics of Eq. (10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from relocate.kinematics import KinematicTrajectory, two_link_fk, two_link_ik
from relocate.trajectory import StraightLine, WorkspaceError, rest_to_rest

L1, L2 = 0.351, 0.2875
#: REFERENCE.md sec. 1: s(tau) = 126 tau^5 - 420 tau^6 + 540 tau^7 - 315 tau^8 + 70 tau^9
POLY9 = np.polynomial.Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])


def d_dt(fun, t, h):
    """Fourth-order central difference of ``fun`` (returning a tuple of arrays) at ``t``."""
    vals = [fun(t + k * h) for k in (-2, -1, 1, 2)]
    return [(a - 8 * b + 8 * c - d) / (12 * h) for a, b, c, d in zip(*vals, strict=True)]


def test_rest_to_rest_is_the_reference_polynomial_inside():
    tau = np.linspace(0.01, 0.99, 41)
    out = rest_to_rest(tau, derivatives=4)
    for k, val in enumerate(out):
        np.testing.assert_allclose(val, POLY9.deriv(k)(tau) if k else POLY9(tau),
                                   rtol=1e-12, atol=1e-10)


def test_rest_to_rest_boundary_values_and_vanishing_derivatives():
    # the polynomial itself: s(0) = 0, s(1) = 1, derivatives 1..4 zero at both ends
    assert POLY9(0.0) == 0.0 and POLY9(1.0) == pytest.approx(1.0, abs=1e-12)
    for k in range(1, 5):
        assert abs(POLY9.deriv(k)(0.0)) < 1e-9 and abs(POLY9.deriv(k)(1.0)) < 1e-9, k
    # the function approaches them continuously and is held at rest outside [0, 1]
    eps = 1e-3
    near = rest_to_rest(np.array([eps, 1 - eps]), derivatives=4)
    np.testing.assert_allclose(near[0], [0.0, 1.0], atol=1e-12)
    for k in range(1, 5):
        # s = 126 tau^5 + O(tau^6) (and s(1 - tau) = 1 - s(tau)): d^k s = O(eps^(5 - k))
        bound = 1.1 * 126 * math.perm(5, k) * eps ** (5 - k) + 1e-11
        assert np.all(np.abs(near[k]) < bound), (k, near[k], bound)
    out = rest_to_rest(np.array([-0.5, 0.0, 1.0, 1.5]), derivatives=4)
    np.testing.assert_allclose(out[0], [0.0, 0.0, 1.0, 1.0], atol=1e-15)
    for k in range(1, 5):
        np.testing.assert_allclose(out[k], 0.0, atol=1e-9)


def test_rest_to_rest_derivatives_match_finite_differences():
    tau = np.linspace(0.05, 0.95, 19)
    out = rest_to_rest(tau, derivatives=4)
    fd = d_dt(lambda x: rest_to_rest(x, derivatives=4), tau, 1e-4)
    for k in range(4):
        np.testing.assert_allclose(out[k + 1], fd[k], rtol=1e-7,
                                   atol=1e-7 * np.abs(fd[k]).max())


def test_straight_line_ends_direction_and_peak_speed():
    line = StraightLine((0.15, -0.45), (0.35, -0.45), 0.2, 1.2)
    assert line.length == pytest.approx(0.2)
    r, v, a = line(np.array([0.0, 0.2, 0.7, 1.2, 1.6]))
    np.testing.assert_allclose(r[[0, 1]], [[0.15, -0.45]] * 2, atol=1e-15)
    np.testing.assert_allclose(r[[3, 4]], [[0.35, -0.45]] * 2, atol=1e-15)
    np.testing.assert_allclose(v[[0, 1, 3, 4]], 0.0, atol=1e-15)
    np.testing.assert_allclose(a[[0, 1, 3, 4]], 0.0, atol=1e-12)
    # s'(tau) = 630 tau^4 (1 - tau)^4 peaks at 630 / 256 in the middle
    np.testing.assert_allclose(v[2], [0.2 * 630 / 256, 0.0], rtol=1e-12)
    np.testing.assert_allclose(line.direction, [1.0, 0.0])


def test_straight_line_derivatives_match_finite_differences():
    line = StraightLine((0.15, -0.45), (0.30, -0.35), 0.2, 1.2)
    t = np.linspace(0.25, 1.15, 13)
    r, v, a = line(t)
    r_t, v_t, _ = d_dt(line, t, 1e-4)
    np.testing.assert_allclose(v, r_t, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(a, v_t, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("branch", ["positive", "negative"])
def test_inverse_kinematics_round_trips_through_forward_kinematics(branch, rng):
    n = 200
    rho = rng.uniform(abs(L1 - L2) + 0.02, L1 + L2 - 0.02, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    r = np.stack([rho * np.cos(phi), rho * np.sin(phi)], axis=1)
    y, _, _ = two_link_ik(np.arange(n), r, np.zeros_like(r), np.zeros_like(r), L1, L2, branch)
    np.testing.assert_allclose(two_link_fk(y, L1, L2), r, atol=1e-13)
    y2 = y[:, 1]
    assert np.all((y2 > 0) & (y2 < np.pi)) if branch == "positive" else np.all(
        (y2 < 0) & (y2 > -np.pi))


def test_output_trajectory_derivatives_match_finite_differences(serial, serial_spec):
    traj = KinematicTrajectory.from_spec(serial_spec, serial)
    t = np.linspace(0.0, 1.6, 81)
    y, yd, ydd = traj(t)
    np.testing.assert_allclose(two_link_fk(y, L1, L2), traj.end_effector(t), atol=1e-13)
    y_t, yd_t, _ = d_dt(traj, t, 1e-4)
    np.testing.assert_allclose(yd, y_t, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(ydd, yd_t, rtol=1e-7, atol=1e-8)
    # at rest before t0 and after tf, at the path's ends
    np.testing.assert_allclose(yd[[0, -1]], 0.0, atol=1e-15)
    np.testing.assert_allclose(two_link_fk(traj.rest("start"), L1, L2), [0.15, -0.45],
                               atol=1e-14)
    np.testing.assert_allclose(two_link_fk(traj.rest("end"), L1, L2), [0.35, -0.45],
                               atol=1e-14)
    assert np.all((y[:, 1] > 0) & (y[:, 1] < np.pi))


def test_point_out_of_reach_names_time_and_point():
    line = StraightLine((0.15, -0.45), (0.75, -0.45), 0.2, 1.2)
    t = np.linspace(0.0, 1.6, 161)
    r, rd, rdd = line(t)
    with pytest.raises(WorkspaceError) as info:
        two_link_ik(t, r, rd, rdd, L1, L2)
    err = info.value
    i = int(np.argmax(np.hypot(*r.T) > (L1 + L2) * (1 - 1e-7)))
    assert err.t == pytest.approx(t[i])
    np.testing.assert_allclose(err.point, r[i])
    msg = str(err)
    assert f"t = {t[i]:.6g} s" in msg
    assert f"({r[i, 0]:.6g}, {r[i, 1]:.6g})" in msg
    assert "outside the workspace" in msg


def test_point_inside_the_inner_radius_is_out_of_reach():
    r = np.array([[0.01, -0.02]])
    with pytest.raises(WorkspaceError, match=r"t = 0\.5 s"):
        two_link_ik(np.array([0.5]), r, np.zeros_like(r), np.zeros_like(r), L1, L2)
