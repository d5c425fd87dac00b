"""Machines in the vertical plane (relocate.inversion.equilibrium): the static start under
gravity against the cantilever-with-tip-mass formula, the zero dynamics linearized about
the deflected state against the closed form (without gravity) and a rigid pendulum's
stiffness (with it), the free swing's period, an energy balance of the inverse model with
gravity, and both inversions from the same deflected rest."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from relocate.inversion.equilibrium import numerical_zero_dynamics, rest_state
from relocate.inversion.linearization import zero_dynamics_matrix
from relocate.kinematics import KinematicTrajectory
from relocate.outputs import geometric_gamma
from relocate.plant import make_plant
from relocate.systems import load_spec, preset

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
E, RHO, B, H = 7.0e10, 2700.0, 0.03, 4.0e-3  # aluminium, 30 x 4 mm


def link(gravity=(0.0, -9.81), reduction="full", modes=4, angle=0.0, tip=0.2,
         kinematics="linear"):
    """A horizontal link (joint angle 0 along x): hub [0, 0.05], beam [0.05, 0.65], a tip
    mass ``tip`` (kg) as a point at 0.65."""
    return load_spec({
        "name": "link", "gravity": list(gravity), "reduction": reduction, "modes": modes,
        "kinematics": kinematics, "material": {"E": E, "rho": RHO, "damping": 1e-3},
        "bodies": [{"name": "link", "joint": {"at": [0.0, 0.0], "angle": angle}, "parts": [
            {"kind": "rigid", "start": 0.0, "end": 0.05, "mass": 0.5, "inertia": 2e-3},
            {"kind": "elastic", "start": 0.05, "end": 0.65, "thickness": H, "height": B,
             "elements": 16},
            {"kind": "rigid", "start": 0.65, "end": 0.65, "mass": tip, "inertia": 0.0}]}],
        "end_effector": {"body": "link"}}).build()


def cantilever(tip=0.2, g=9.81, L=0.6):
    """Tip deflection (m) of a clamped beam under its weight and a tip mass."""
    EI = E * B * H**3 / 12
    return tip * g * L**3 / (3 * EI) + RHO * B * H * g * L**4 / (8 * EI)


@pytest.mark.parametrize("reduction, modes, rtol", [("full", None, 1e-9),
                                                    ("bare", 4, 1e-3)])
def test_static_start_is_the_cantilever_with_a_tip_mass(reduction, modes, rtol):
    """The joint held (Gamma = 0, y0 = 0): the rest state is the cantilever's static
    deflection. Unreduced, the cubic beam elements are exact for these loads (measured
    2e-12); four clamped-free shape functions give it to 0.047 % (two: 0.36 %)."""
    system = link(reduction=reduction, modes=modes or 2)
    q, u = rest_state(system, np.zeros((1, system.n_e)), [0.0])
    r0 = system.point_position(np.concatenate([q[:1], 0 * q[1:]]))
    dr = system.point_position(q) - r0
    assert dr[0] == pytest.approx(0.0, abs=1e-12)  # linear kinematics: no foreshortening
    assert -dr[1] == pytest.approx(cantilever(), rel=rtol)
    # the joint holds the whole weight's moment about it. Exact in exact arithmetic; the
    # static solve goes through K (condition number 3.5e8): below 1e-12 with CI's
    # numpy/scipy build, 2.6e-12 with this machine's, so 1e-10 (a missing mass term: >= 1e-3)
    w = 9.81 * (0.5 * 0.025 + RHO * B * H * 0.6 * 0.35 + 0.2 * 0.65)
    assert u[0] == pytest.approx(w, rel=1e-10)


def test_numerical_zero_dynamics_equal_the_closed_form_without_gravity():
    system = preset("serial-paper").build()
    G = geometric_gamma(system)
    for Gs in (0.0 * G, 0.5 * G, G):
        A = zero_dynamics_matrix(system, Gs, [0.3, 1.2])
        An = numerical_zero_dynamics(system, Gs, [0.3, 1.2])
        # measured 2e-9 (relative, largest entry): the central difference's truncation
        assert np.abs(A - An).max() <= 1e-8 * np.abs(A).max()


def _hinge(angle, kinematics):
    """A rigid arm (1 kg, 0.5 m) on a 1 mm steel leaf spring at the hub, undamped."""
    return load_spec({
        "name": "hinge", "gravity": [0.0, -9.81], "reduction": "full",
        "kinematics": kinematics, "material": {"E": 2.1e11, "rho": 7850, "damping": 0},
        "bodies": [{"name": "arm", "joint": {"at": [0, 0], "angle": angle}, "parts": [
            {"kind": "rigid", "start": 0, "end": 0.02, "mass": 0.1, "inertia": 1e-5},
            {"kind": "elastic", "start": 0.02, "end": 0.021, "thickness": 5e-4,
             "height": 0.01, "elements": 4},
            {"kind": "rigid", "start": 0.021, "end": 0.521, "mass": 1.0,
             "inertia": 0.25 / 12}]}],
        "end_effector": {"body": "arm"}}).build()


def test_zero_dynamics_under_gravity_carry_the_pendulum_stiffness():
    """The hub held, the arm swings on its leaf spring: hanging, gravity adds the
    pendulum's stiffness m g d to the spring's, standing up it subtracts it, so the
    squared frequencies of the zero dynamics differ by 2 m g d / I about the spring.
    Measured within 0.067 % (the pivot's place within the 1 mm spring: 0.27 % at 4 mm,
    0.13 % at 2 mm). Only the quadratic kinematics carry this second-order effect: with
    the linear ones both frequencies are the same."""
    d = 0.271 - 0.0205
    w2 = 1.0 * 9.81 * d / (0.25 / 12 + d**2)
    for kinematics, expect in (("quadratic", 2 * w2), ("linear", 0.0)):
        lam = {}
        for name, angle in (("down", -math.pi / 2), ("up", math.pi / 2)):
            system = _hinge(angle, kinematics)
            ev = np.linalg.eigvals(numerical_zero_dynamics(system, np.zeros((1, system.n_e)),
                                                           [0.0]))
            lam[name] = ev[np.argmin(np.abs(ev))]
        diff = (lam["up"] ** 2 - lam["down"] ** 2).real
        assert diff == pytest.approx(expect, rel=1e-3, abs=1e-6 * w2), kinematics


def test_a_stiff_link_swings_with_the_rigid_pendulum_s_period():
    """The link hanging from a free joint, 0.02 rad from rest: its period is the rigid
    pendulum's 2 pi sqrt(I_O / (m g d)). The beam is 100x stiffer than aluminium: its
    first bending frequency with the hub held is 40 Hz against the swing's 0.7 Hz, and its
    flexibility lengthens the period by 1.1e-6 (measured; the tolerance 5e-6)."""
    system = load_spec({
        "name": "pendulum", "gravity": [0.0, -9.81], "modes": 2,
        "material": {"E": 7e12, "rho": RHO, "damping": 1e-4},
        "bodies": [{"name": "link", "joint": {"at": [0.0, 0.0], "angle": -math.pi / 2},
                    "parts": [
                        {"kind": "rigid", "start": 0.0, "end": 0.05, "mass": 0.5,
                         "inertia": 2e-3},
                        {"kind": "elastic", "start": 0.05, "end": 0.65, "thickness": H,
                         "height": B, "elements": 8},
                        {"kind": "rigid", "start": 0.65, "end": 0.65, "mass": 0.2,
                         "inertia": 0.0}]}],
        "end_effector": {"body": "link"}}).build()
    mb = RHO * B * H * 0.6
    m_d = 0.5 * 0.025 + mb * 0.35 + 0.2 * 0.65
    I_O = 2e-3 + 0.5 * 0.025**2 + mb * (0.6**2 / 12 + 0.35**2) + 0.2 * 0.65**2
    period = 2 * math.pi * math.sqrt(I_O / (m_d * 9.81)) * (1 + 0.02**2 / 16)
    q_eq, _ = rest_state(system, np.zeros((1, system.n_e)), [0.0])
    x0 = np.concatenate([q_eq + np.r_[0.02, np.zeros(system.n_e)], np.zeros(system.f)])

    def rhs(t, x):
        return np.concatenate([x[system.f:], system.accelerations(x[:system.f],
                                                                  x[system.f:])])

    def crossing(t, x):
        return x[0]

    sol = solve_ivp(rhs, (0.0, 3.5 * period), x0, method="Radau", rtol=1e-10, atol=1e-12,
                    events=crossing)
    down = sol.t_events[0]
    measured = down[2] - down[0]
    assert measured == pytest.approx(period, rel=5e-6)


def test_the_inverse_model_with_gravity_balances_its_energy():
    """Along the vertical two-link example's inverse model (rigid output, classical),
    the work of the feedforward equals the change of kinetic plus potential energy
    (elastic and gravity) plus the dissipated work, to 1e-8 of the work done (measured
    7e-10: the 1 ms grid's trapezoidal rule, O(h^2))."""
    plant = make_plant(EXAMPLES / "vertical_two_link.yaml")
    system = plant.system
    inv = plant.invert("rigid", "classical").raw
    q, qd, u, t = inv.q, inv.qd, inv.u, inv.t
    power = np.einsum("ti,ti->t", u, qd[:, system.actuated])
    D = system.damping
    loss = np.einsum("ti,ij,tj->t", qd, D, qd)
    work = np.trapezoid(power, t)
    E0, E1 = (system.kinetic_energy(q[k], qd[k]) + system.potential_energy(q[k])
              for k in (0, -1))
    gained = E1 - E0 + np.trapezoid(loss, t)
    assert abs(work - gained) <= 1e-8 * np.trapezoid(np.abs(power), t)
    assert abs(E1 - E0) > 0.1 * np.trapezoid(np.abs(power), t)  # gravity's share is real


def test_both_inversions_start_from_the_deflected_rest_and_agree():
    """A minimum-phase output under gravity: classical inversion from the static
    equilibrium and stable inversion with boundary conditions about the deflected rests
    at both ends give the same inverse model; before t0 it does not move."""
    plant = make_plant(EXAMPLES / "vertical_two_link.yaml")
    c, s = plant.invert("rigid", "classical"), plant.invert("rigid", "stable")
    assert c.ok and s.ok
    q_rest, u_rest = rest_state(plant.system, np.zeros((2, plant.system.n_e)),
                                plant.trajectory.rest("start"))
    before = c.t < plant.trajectory.t0
    np.testing.assert_allclose(c.q[before], np.broadcast_to(q_rest, c.q[before].shape),
                               atol=1e-9)
    np.testing.assert_allclose(c.u[0], u_rest, rtol=1e-9)
    assert np.abs(c.q - s.q).max() < 1e-7 and np.abs(c.u - s.u).max() < 1e-6
    assert c.max_error == pytest.approx(s.max_error, rel=1e-6)


def test_the_trajectory_rest_outputs_are_the_joint_coordinates():
    spec = load_spec(EXAMPLES / "vertical_two_link.yaml")
    traj = KinematicTrajectory.from_spec(spec)
    np.testing.assert_allclose(traj.rest("start"), traj.joints([0.0])[0][0], atol=0)
