"""The flexible multibody model (relocate.model.system) of the serial manipulator, and of
a general tree with prismatic joints and gravity, checked against independent
computations: kinetic energy from material point velocities, energy conservation,
Lagrange's equations, finite differences, a rigid two-link arm and the paper's Eq. (22).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from relocate.kinematics import two_link_fk
from relocate.model import ElasticPart, MarkedPoint, RigidPart
from relocate.outputs import geometric_gamma
from relocate.systems import load_spec

#: Gauss-Legendre points per element for the independent kinetic energy (the model's own
#: quadrature uses 4).
KE_GAUSS_POINTS = 7

#: Paper Eq. (22).
GAMMA_PAPER = np.array([[25.779, 47.552, 0.0, 0.0], [13.500, 88.897, 32.316, 39.470]])


@pytest.fixture
def system(any_system):
    """Each test system in turn (conftest.any_system): the serial preset, the general tree."""
    return any_system


# --------------------------------------------------------------------------- M(q)
def test_mass_matrix_is_symmetric_positive_definite(system, make_states, rng):
    q, qd = make_states(system, 50, rng)
    M = system.mass_matrix(q)
    np.testing.assert_allclose(M, M.transpose(0, 2, 1), rtol=0, atol=1e-14 * np.abs(M).max())
    lam = np.linalg.eigvalsh(M)
    assert np.all(lam > 0), lam.min()
    np.linalg.cholesky(M)  # raises if not positive definite


def _material_points(body):
    """Stations x and weights (kg) of a Gauss quadrature with KE_GAUSS_POINTS per element
    along every elastic part of ``body`` (mass on the axis: Euler-Bernoulli)."""
    gx, gw = np.polynomial.legendre.leggauss(KE_GAUSS_POINTS)
    xs, ws = [], []
    for k, part in enumerate(body.fe.parts):
        if not isinstance(part, ElasticPart):
            continue
        i0, i1 = body.fe.part_span(k)
        nodes = body.fe.nodes[i0 : i1 + 1]
        for a, b in zip(nodes[:-1], nodes[1:], strict=True):
            xs.extend(0.5 * (a + b) + 0.5 * (b - a) * gx)
            ws.extend(part.rho * part.area * 0.5 * (b - a) * gw)
    return np.array(xs), np.array(ws)


def _independent_kinetic_energy(system, q, qd, h=1e-6):
    """Kinetic energy summed over material points and rigid parts, with velocities by
    central differences of the points' positions along qd (B states)."""
    nB = q.shape[0]
    qp, qm = q + h * qd, q - h * qd
    both = np.concatenate([qp, qm])
    T = np.zeros(nB)
    for b, body in enumerate(system.bodies):
        xs, ws = _material_points(body)
        for x, w in zip(xs, ws, strict=True):
            r = system.point(both, None, MarkedPoint(b, float(x))).r
            v = (r[:nB] - r[nB:]) / (2 * h)
            T += 0.5 * w * np.sum(v**2, axis=1)
        th = system.frame(both, None, b)[1]
        th_dot = (th[:nB] - th[nB:]) / (2 * h)
        for part in body.rigid_parts:
            r = system.point(both, None, MarkedPoint(b, part.centre_x, part.centre_y)).r
            v = (r[:nB] - r[nB:]) / (2 * h)
            _, Psi = body.shape_at(part.centre_x, part.centre_y)
            omega = th_dot + qd[:, system.e_slices[b]] @ Psi
            T += 0.5 * part.mass * np.sum(v**2, axis=1) + 0.5 * part.inertia * omega**2
    return T


def test_kinetic_energy_equals_sum_over_elements_and_rigid_parts(system, make_states, rng):
    q, qd = make_states(system, 4, rng)
    T_model = system.kinetic_energy(q, qd)
    np.testing.assert_allclose(T_model, 0.5 * np.einsum("bi,bij,bj->b", qd,
                                                        system.mass_matrix(q), qd))
    np.testing.assert_allclose(_independent_kinetic_energy(system, q, qd), T_model, rtol=1e-7)


def test_kinetic_energy_with_arm_modes_and_more_shape_functions(serial_spec, make_states,
                                                                 rng):
    system = serial_spec.with_options(modes=3, reduction="arm", elements=6).build()
    q, qd = make_states(system, 3, rng)
    np.testing.assert_allclose(_independent_kinetic_energy(system, q, qd),
                               system.kinetic_energy(q, qd), rtol=1e-7)


# ------------------------------------------------------------------------ k(q, qd)
def test_k_follows_from_M_by_lagranges_equations(system, make_states, rng):
    """k = Mdot qd - d/dq (1/2 qd^T M qd), by central differences of M."""
    q, qd = make_states(system, 5, rng)
    _, k, _ = system.dynamics(q, qd)
    h = 1e-6
    Mdot = (system.mass_matrix(q + h * qd) - system.mass_matrix(q - h * qd)) / (2 * h)
    dTdq = np.empty_like(q)
    for i in range(system.f):
        e = np.zeros(system.f)
        e[i] = h
        dTdq[:, i] = (system.kinetic_energy(q + e, qd)
                      - system.kinetic_energy(q - e, qd)) / (2 * h)
    k_lagrange = np.einsum("bij,bj->bi", Mdot, qd) - dTdq
    scale = np.abs(k_lagrange).max(axis=1, keepdims=True)
    np.testing.assert_allclose(k, k_lagrange, rtol=0, atol=1e-6 * scale.max())
    assert np.all(np.abs(k - k_lagrange) <= 1e-6 * scale)


def test_applied_forces_derive_from_the_potential(system, make_states, rng):
    """g = -dV/dq - D qd: elastic forces and in-plane gravity are conservative."""
    q, qd = make_states(system, 5, rng)
    _, _, g = system.dynamics(q, qd)
    h = 1e-6
    dVdq = np.empty_like(q)
    for i in range(system.f):
        e = np.zeros(system.f)
        e[i] = h
        dVdq[:, i] = (system.potential_energy(q + e) - system.potential_energy(q - e)) / (2 * h)
    expected = -dVdq - qd @ system.damping.T
    np.testing.assert_allclose(g, expected, rtol=0, atol=1e-7 * np.abs(expected).max())


def _total_energy(system, x):
    f = system.f
    return system.kinetic_energy(x[:, :f], x[:, f:]) + system.potential_energy(x[:, :f])


def test_free_undamped_motion_conserves_energy(serial_undamped, make_states, rng):
    """Three random states integrated together (one ODE, the batch evaluated at once)."""
    system = serial_undamped
    assert np.all(system.damping == 0)
    n, f = 3, system.f
    q0, qd0 = make_states(system, n, rng, qe_scale=2e-3)

    def rhs(t, x):
        x = x.reshape(n, 2 * f)
        qdd = system.accelerations(x[:, :f], x[:, f:])
        return np.concatenate([x[:, f:], qdd], axis=1).ravel()

    sol = solve_ivp(rhs, (0.0, 1.0), np.concatenate([q0, qd0], axis=1).ravel(),
                    method="DOP853", rtol=1e-9, atol=1e-11)
    assert sol.success
    x = sol.y.T.reshape(-1, n, 2 * f)
    for i in range(n):
        E = _total_energy(system, x[:, i])
        # the motion exchanges energy between rigid and elastic coordinates
        V = system.potential_energy(x[:, i, :f])
        assert V.max() - V.min() > 1e-3 * E[0]
        assert np.max(np.abs(E - E[0])) / E[0] < 1e-6


def test_power_balance_with_damping_and_torques(system, make_states, rng):
    """dE/dt = u^T B^T qd - qd^T D qd along the motion of Eq. (1)."""
    q, qd = make_states(system, 4, rng)
    u = rng.normal(size=(4, system.m))
    qdd = system.accelerations(q, qd, u)
    def energy(s):  # along the line (q + s qd, qd + s qdd): d/ds at 0 is dE/dt
        return _total_energy(system, np.concatenate([q + s * qd, qd + s * qdd], axis=1))

    h = 1e-5  # fourth-order central difference (the elastic qdd reach 1e4 here)
    dEdt = (energy(-2 * h) - 8 * energy(-h) + 8 * energy(h) - energy(2 * h)) / (12 * h)
    power = np.einsum("bm,fm,bf->b", u, system.input_matrix(), qd) \
        - np.einsum("bi,ij,bj->b", qd, system.damping, qd)
    np.testing.assert_allclose(dEdt, power, rtol=1e-6,
                               atol=1e-6 * np.abs(power).max())


# ---------------------------------------------------------------------- kinematics
POINTS = {
    "serial": {
        "end_effector": "end_effector",
        "on e1": MarkedPoint(0, 0.15),
        "on e2": MarkedPoint(1, 0.20),
        "off-axis on r22": MarkedPoint(1, 0.28, 0.004),
    },
    "tree": {
        "end_effector": "end_effector",
        "on the car": MarkedPoint(0, 0.08, -0.02),
        "off-axis on the arm's end": MarkedPoint(1, 0.32, 0.01),
        "on the slider": MarkedPoint(2, 0.1),
    },
}
CASES = [(s, p) for s in POINTS for p in POINTS[s]]


@pytest.mark.parametrize("sys_name, name", CASES)
def test_jacobian_matches_finite_differences(request, make_states, rng, sys_name, name):
    system = request.getfixturevalue(sys_name)
    point = POINTS[sys_name][name]
    q, qd = make_states(system, 3, rng)
    kin = system.point(q, qd, point)
    h = 1e-6
    H_fd = np.empty_like(kin.H)
    for i in range(system.f):
        e = np.zeros(system.f)
        e[i] = h
        H_fd[:, :, i] = (system.point(q + e, None, point).r
                         - system.point(q - e, None, point).r) / (2 * h)
    np.testing.assert_allclose(kin.H, H_fd, rtol=0, atol=1e-8 * np.abs(H_fd).max())
    np.testing.assert_allclose(kin.v, np.einsum("bif,bf->bi", kin.H, qd), rtol=1e-12)


@pytest.mark.parametrize("sys_name, name", CASES)
def test_local_acceleration_matches_second_time_derivative(request, make_states, rng,
                                                           sys_name, name):
    """Along q(t) = q0 + qd0 t + qdd0 t^2 / 2: r''(0) = H(q0) qdd0 + a(q0, qd0)."""
    system = request.getfixturevalue(sys_name)
    point = POINTS[sys_name][name]
    q0, qd0 = make_states(system, 3, rng)
    qdd0 = rng.normal(size=q0.shape) * np.abs(qd0).max(axis=0)
    h = 1e-3

    def r(t):
        return system.point(q0 + qd0 * t + 0.5 * qdd0 * t**2, None, point).r

    # fourth-order central difference of the second derivative
    rdd = (-r(2 * h) + 16 * r(h) - 30 * r(0.0) + 16 * r(-h) - r(-2 * h)) / (12 * h**2)
    kin = system.point(q0, qd0, point)
    pred = np.einsum("bif,bf->bi", kin.H, qdd0) + kin.a
    np.testing.assert_allclose(pred, rdd, rtol=0, atol=1e-6 * np.abs(rdd).max())
    if name != "on the car":  # (a pure slide has no local acceleration)
        # the local acceleration matters: without it the prediction would be far off
        assert np.abs(kin.a).max() > 1e-2 * np.abs(rdd).max()


def test_frame_rates_match_finite_differences(system, make_states, rng):
    q, qd = make_states(system, 3, rng)
    h = 1e-6
    for b in range(system.n_r):
        R, th, Rd, thd, JR, Jth = system.frame(q, qd, b)
        Rp, thp, *_ = system.frame(q + h * qd, None, b)
        Rm, thm, *_ = system.frame(q - h * qd, None, b)
        np.testing.assert_allclose(Rd, (Rp - Rm) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(thd, (thp - thm) / (2 * h), atol=1e-8)


def test_rigid_end_effector_is_eq_10(serial, rng):
    """With q_e = 0 the model's end-effector is the rigid kinematics of Eq. (10)."""
    q = np.zeros((20, serial.f))
    q[:, :2] = rng.uniform(-np.pi, np.pi, (20, 2))
    r = serial.point(q).r
    np.testing.assert_allclose(r, two_link_fk(q[:, :2], 0.351, 0.2875), atol=1e-14)


def test_input_matrix_and_damping(serial):
    B = serial.input_matrix()
    np.testing.assert_array_equal(B[:2], np.eye(2))
    np.testing.assert_array_equal(B[2:], 0.0)
    np.testing.assert_allclose(serial.damping, 1e-3 * serial.stiffness, rtol=1e-12,
                               atol=1e-15 * np.abs(serial.stiffness).max())
    assert np.all(serial.stiffness[:2] == 0)


# --------------------------------------------------------------------- modal data
def test_bare_modes_are_mass_normalised_on_the_bare_part(serial):
    """The paper's normalisation: integral of rho A phi^2 over the elastic part = 1."""
    for body in serial.bodies:
        x, w = _material_points(body)  # element-wise Gauss quadrature of the elastic part
        _, v, _ = body.fe.interpolate(x, body.Phi)
        gram = np.einsum("k,ka,kb->ab", w, v, v)
        np.testing.assert_allclose(gram, np.eye(body.n_modes), atol=1e-9)
        phi, psi = body.tip_values()
        assert np.all(phi > 0)


def test_arm_modes_are_eigenvectors_of_the_whole_arm(serial_spec):
    system = serial_spec.with_options(modes=3, reduction="arm").build()
    for body in system.bodies:
        fe = body.fe
        np.testing.assert_allclose(body.Phi.T @ fe.M @ body.Phi, np.eye(body.n_modes),
                                   atol=1e-10)
        np.testing.assert_allclose(body.Phi.T @ fe.K @ body.Phi, np.diag(body.mode_omega**2),
                                   rtol=1e-9, atol=1e-9 * body.mode_omega.max() ** 2)
        np.testing.assert_allclose(fe.K @ body.Phi, fe.M @ body.Phi * body.mode_omega**2,
                                   rtol=0, atol=1e-7 * np.abs(fe.K @ body.Phi).max())


# --------------------------------------------------------------------- E x 1e6
def _rigid_link(parts, material):
    """Mass (kg), centre (m from the joint) and inertia about the joint (kg m^2) of a link
    from its parts in a spec dict (slender beam: m L^2 / 12 about the centre)."""
    m = mx = J = 0.0
    for p in parts:
        xc = 0.5 * (p["start"] + p["end"])
        if p["kind"] == "rigid":
            mp, Jc = p["mass"], p["inertia"]
        else:
            length = p["end"] - p["start"]
            mp = material["rho"] * p["thickness"] * p["height"] * length
            Jc = mp * length**2 / 12.0
        m += mp
        mx += mp * xc
        J += Jc + mp * xc**2
    return m, mx / m, J


def _stiff_test_torques(t):
    """Smooth joint torques (N m), zero with zero rate at t = 0."""
    w = 2 * np.pi / 0.5
    return np.array([0.12 * (1 - np.cos(w * t)), -0.04 * np.sin(w * t) ** 2])


def test_stiff_model_follows_an_independent_rigid_two_link_arm(serial_dict, serial):
    """E x 1e6: the elastic coordinates freeze and q_r obeys the textbook rigid model

        [I1 + I2 + m2 l1^2 + 2 h c2, I2 + h c2] [a1'']   [-h s2 (2 a1' a2' + a2'^2)]
        [I2 + h c2,                  I2       ] [a2''] + [ h s2 a1'^2              ] = T

    with h = m2 l1 x2 (x2: centre of link 2 from joint 2), Ii about joint i.

    The spec's damping (D = 1e-3 K) is kept: it makes every elastic mode of the stiff
    model (1.6-91 kHz, the preset's 1.6-91 Hz times 1000) overdamped (damping ratio
    beta omega / 2 >= 4.9), so the elastic coordinates settle on their quasi-static
    deflection within about beta = 1 ms and the implicit integrator is not asked to follow
    undamped kHz oscillations (with zero damping it would either resolve them with tiny
    steps or damp them numerically). Its effect on the rigid motion scales with the
    elastic deflections, 1e-6 of the flexible model's, like the elastic effect itself.
    """
    data = copy.deepcopy(serial_dict)
    data["material"]["E"] *= 1e6
    stiff = load_spec(data).build()
    f = stiff.f
    bodies = data["bodies"]
    m1, x1, I1 = _rigid_link(bodies[0]["parts"], data["material"])
    m2, x2, I2 = _rigid_link(bodies[1]["parts"], data["material"])
    l1 = bodies[1]["joint"]["at"]
    assert l1 == pytest.approx(0.351)

    def rigid_rhs(t, x):
        a1, a2, w1, w2 = x
        h = m2 * l1 * x2
        c2, s2 = np.cos(a2), np.sin(a2)
        M = np.array([[I1 + I2 + m2 * l1**2 + 2 * h * c2, I2 + h * c2], [I2 + h * c2, I2]])
        c = np.array([-h * s2 * (2 * w1 * w2 + w2**2), h * s2 * w1**2])
        return np.concatenate([[w1, w2], np.linalg.solve(M, _stiff_test_torques(t) - c)])

    def flex_rhs(t, x):
        return np.concatenate([x[f:], stiff.accelerations(x[:f], x[f:],
                                                          _stiff_test_torques(t))])

    q0 = np.array([-0.326, 1.476])  # about the trajectory's start
    t_eval = np.linspace(0.0, 0.5, 101)
    rigid = solve_ivp(rigid_rhs, (0, 0.5), np.r_[q0, 0, 0], method="DOP853", rtol=1e-11,
                      atol=1e-12, t_eval=t_eval)
    flex = solve_ivp(flex_rhs, (0, 0.5), np.r_[q0, np.zeros(2 * f - 2)], method="Radau",
                     rtol=1e-9, atol=1e-11, t_eval=t_eval)
    assert rigid.success and flex.success
    motion = np.abs(rigid.y[:2] - q0[:, None]).max(axis=1)
    assert np.all(motion > 0.1), motion  # a large rigid motion, not a small perturbation
    err = np.abs(flex.y[:2] - rigid.y[:2]).max()
    assert err < 1e-6, err
    # the rigid-body data the textbook model uses are the model's own shape integrals
    assert m1 + m2 == pytest.approx(sum(b.integrals.mass for b in serial.bodies), rel=1e-12)


# ---------------------------------------------------------------------- Eq. (22)
def test_geometric_gamma_reproduces_eq_22(serial):
    G = geometric_gamma(serial)
    nz = GAMMA_PAPER != 0
    np.testing.assert_array_equal(G[~nz], 0.0)
    # the values against Eq. (22) (largest difference 0.56 %, in the arm-2 entries) are
    # pinned to the README's printed digits in tests/test_readme_numbers.py; here: the
    # arm-1 entries, which depend on arm 1's data only, agree to 0.13 %
    rel = np.abs(G[nz] / GAMMA_PAPER[nz] - 1)
    assert np.all(rel[:2] < 1.5e-3), rel


# ------------------------------------------------------------------ batch vs loop
def test_batched_evaluation_equals_looped_evaluation(system, make_states, rng):
    q, qd = make_states(system, 7, rng)
    M, k, g = system.dynamics(q, qd)
    kin = system.point(q, qd)
    T = system.kinetic_energy(q, qd)
    V = system.potential_energy(q)
    fr = system.frame(q, qd, 1)
    for i in range(len(q)):
        Mi, ki, gi = system.dynamics(q[i], qd[i])
        for batched, single in ((M[i], Mi), (k[i], ki), (g[i], gi)):
            np.testing.assert_allclose(batched, single, rtol=1e-13,
                                       atol=1e-14 * np.abs(single).max())
        ki_pt = system.point(q[i], qd[i])
        for name in ("r", "v", "H", "a"):
            single = getattr(ki_pt, name)
            np.testing.assert_allclose(getattr(kin, name)[i], single, rtol=1e-13,
                                       atol=1e-14 * np.abs(single).max())
        np.testing.assert_allclose(T[i], system.kinetic_energy(q[i], qd[i]), rtol=1e-13)
        np.testing.assert_allclose(V[i], system.potential_energy(q[i]), rtol=1e-13)
        for batched, single in zip(fr, system.frame(q[i], qd[i], 1), strict=True):
            np.testing.assert_allclose(batched[i], single, rtol=1e-13, atol=1e-15)
    assert M.shape == (7, system.f, system.f) and k.shape == g.shape == (7, system.f)


def test_compiled_kernel_equals_the_array_reference(system, make_states, rng):
    """The compiled dynamics and end-effector position (relocate.model._kernels) against
    the independent array code of the same recursion, on random states."""
    q, qd = make_states(system, 9, rng)
    for fast, ref in zip(system.dynamics(q, qd), system._dynamics_numpy(q, qd), strict=True):
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max())
    r = system.point(q, qd).r
    np.testing.assert_allclose(system.point_position(q), r, rtol=0, atol=1e-14 * np.abs(r).max())


def test_rigid_parts_data_reach_the_model(system):
    """Total masses from the parts equal the bodies' shape integrals."""
    for body in system.bodies:
        m = sum(p.mass for p in body.parts if isinstance(p, RigidPart)) + sum(
            p.rho * p.area * p.length for p in body.elastic_parts)
        assert body.integrals.mass == pytest.approx(m, rel=1e-12)
