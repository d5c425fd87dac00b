"""Verification simulation (relocate.simulation.tree): u_d and q_d of the inverse model are
exact, the joint PID is stable and idle, and the errors of S1 and S2 (paper Sec. 4)."""

from __future__ import annotations

import numpy as np
import pytest

from relocate.inversion.classical import classical_inversion
from relocate.inversion.stable import stable_inversion
from relocate.outputs import geometric_gamma
from relocate.simulation import path_errors
from relocate.simulation.tree import pid_gains, simulate


@pytest.fixture(scope="module")
def s1(serial, trajectory):
    return classical_inversion(serial, np.zeros((2, 4)), trajectory)


@pytest.fixture(scope="module")
def s1_open(serial, trajectory, s1):
    return simulate(serial, s1, trajectory, feedback=False)


@pytest.fixture(scope="module")
def s1_short_sim(serial, short):
    inv = classical_inversion(serial, np.zeros((2, 4)), short)
    return simulate(serial, inv, short)


@pytest.fixture(scope="module")
def s2_short(serial, short):
    return stable_inversion(serial, geometric_gamma(serial), short)


@pytest.fixture(scope="module")
def s2_short_sim(serial, short, s2_short):
    return simulate(serial, s2_short, short)


def test_pid_gains_give_a_stable_closed_loop(serial, trajectory):
    """Linearized closed loop at the start rest configuration: all Re < 0."""
    q0 = np.r_[trajectory.rest("start"), np.zeros(4)]
    g = pid_gains(serial, q0)
    J = serial.mass_matrix(q0[None])[0][:2, :2]
    w = 2 * np.pi * g.bandwidth_hz
    np.testing.assert_allclose(g.kp, w**2 * J)
    np.testing.assert_allclose(g.kd, 2 * w * J)
    M = serial.mass_matrix(q0[None])[0]
    Mi, K, D, B = np.linalg.inv(M), serial.stiffness, serial.damping, serial.input_matrix()
    f = serial.f
    Sr = np.eye(f)[:2]
    A = np.zeros((2 * f + 2, 2 * f + 2))
    A[:f, f:2 * f] = np.eye(f)
    A[f:2 * f, :f] = -Mi @ (K + B @ g.kp @ Sr)
    A[f:2 * f, f:2 * f] = -Mi @ (D + B @ g.kd @ Sr)
    A[f:2 * f, 2 * f:] = Mi @ B @ g.ki
    A[2 * f:, :f] = -Sr
    assert np.linalg.eigvals(A).real.max() < -0.05


def test_feedforward_alone_reproduces_the_output_minimum_phase(serial, trajectory, s1,
                                                               s1_open):
    """The full model driven by u_d alone from the inverse model's initial state follows
    y_d over the whole horizon, to the integration tolerance (rtol 1e-8): any error in
    u_d would be integrated twice by the free joints."""
    sim = s1_open
    assert sim.ok and not sim.feedback
    assert np.all(sim.u_fb == 0.0)
    assert np.abs(sim.y - sim.y_d).max() < 1e-7  # rad
    np.testing.assert_allclose(sim.q, s1.q, atol=1e-7 * max(1.0, np.abs(s1.q).max()))
    # and the end-effector is the inverse model's (Eq. (20) error = simulated error)
    e_inv = s1.end_effector_error(serial, trajectory)
    assert np.abs(sim.e_abs - e_inv).max() < 1e-6 * e_inv.max()


def test_feedforward_with_pid_reproduces_the_output_non_minimum_phase(s2_short,
                                                                      s2_short_sim):
    """Non-minimum-phase geometric output (short path): with the joint PID the output
    follows y_d, and the PID stays idle (it only removes numerical drift)."""
    sim = s2_short_sim
    assert s2_short.ok and sim.ok and sim.feedback
    assert np.abs(sim.y - sim.y_d).max() < 1e-9  # rad
    assert np.all(sim.feedback_share < 1e-5)
    np.testing.assert_allclose(sim.q[:, 2:], s2_short.q[:, 2:],
                               atol=1e-6 * np.abs(s2_short.q[:, 2:]).max())


def test_error_decomposition(s1_open, trajectory):
    sim = s1_open
    np.testing.assert_allclose(sim.e_ip**2 + sim.e_op**2, sim.e_abs**2,
                               atol=1e-12 * sim.e_abs.max() ** 2)
    e_ip, e_op, e_abs = path_errors([[1.0, 1.0]], [[0.0, 0.0]], [1.0, 0.0])
    assert e_ip[0] == 1.0 and e_op[0] == 1.0 and e_abs[0] == pytest.approx(np.sqrt(2))
    np.testing.assert_allclose(sim.r_d, trajectory.end_effector(sim.t))


def test_s1_simulated_error_is_centimetres(serial, trajectory, s1):
    sim = simulate(serial, s1, trajectory)
    assert sim.ok
    assert 0.01 < sim.max_e_abs < 0.5
    assert np.all(sim.feedback_share < 1e-5)
    # the residual vibration after the motion (t > tf): the collocated output does not
    # damp the arms' deflection
    assert sim.e_abs[sim.t > trajectory.tf].max() > 0.01


def test_s2_is_more_than_100_times_better_than_s1(s1_short_sim, s2_short_sim):
    """On the short path, where the geometric output has an inverse: S2's simulated max
    e_abs is at least 100 times smaller than S1's and below 0.2 mm."""
    e1, e2 = s1_short_sim.max_e_abs, s2_short_sim.max_e_abs
    assert e2 < 2e-4
    assert e1 > 100 * e2, (e1, e2)


def test_simulation_of_a_failed_inversion_is_refused(serial, trajectory):
    bad = classical_inversion(serial, geometric_gamma(serial), trajectory)
    assert not bad.ok
    with pytest.raises(ValueError, match="did not succeed"):
        simulate(serial, bad, trajectory)
