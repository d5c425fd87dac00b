"""Second-order deformation kinematics (relocate.model.quadratic, issue 14 B), checked as
the linear model is in tests/test_model.py: Lagrange consistency, conservative forces,
energy conservation and power balance, Jacobians and local accelerations by finite
differences; and against independent results: the foreshortening of a statically bent
cantilever (-1/2 int (w')^2 dx, analytic), the first-order equality with the linear
model, and the centrifugal stiffening of a spinning cantilever (Southwell coefficient).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from relocate.model import Body, ElasticPart, Joint, MarkedPoint, RigidPart
from relocate.model.quadratic import QuadraticSystem, quadratic_term
from relocate.systems import load_spec, preset


@pytest.fixture(scope="module")
def q_serial(serial_dict):
    """The serial machine on the paper's model (2 bare modes per arm), quadratic."""
    data = copy.deepcopy(serial_dict)
    data["kinematics"] = "quadratic"
    return load_spec(data).build()


@pytest.fixture(scope="module")
def q_serial_arm():
    """The default serial preset (3 arm modes per part), quadratic."""
    return preset("serial").with_options(kinematics="quadratic").build()


@pytest.fixture(scope="module")
def q_tree(tree_spec):
    """The general tree of tests/conftest.py (prismatic joints, a joint on an elastic
    part, an off-axis rigid centre, gravity), quadratic."""
    data = copy.deepcopy(tree_spec)
    data["kinematics"] = "quadratic"
    return load_spec(data).build()


@pytest.fixture(params=["q_serial", "q_serial_arm", "q_tree"])
def system(request):
    return request.getfixturevalue(request.param)


def test_the_option_builds_the_quadratic_model_and_linear_stays_the_default(serial_dict):
    assert load_spec(serial_dict).kinematics == "linear"
    assert type(load_spec(serial_dict).build()).__name__ == "FlexibleMultibodySystem"
    sp = preset("serial").with_options(kinematics="quadratic")
    assert sp.kinematics == "quadratic" and isinstance(sp.build(), QuadraticSystem)
    assert sp.with_options(modes=4).kinematics == "quadratic"
    # compiled callers test for kernel_data and fall back to the array path
    assert not hasattr(sp.build(), "kernel_data")


# --------------------------------------------------------------------- M and k
def test_mass_matrix_is_symmetric_positive_definite(system, make_states, rng):
    q, qd = make_states(system, 50, rng)
    M = system.mass_matrix(q)
    np.testing.assert_allclose(M, M.transpose(0, 2, 1), rtol=0, atol=1e-14 * np.abs(M).max())
    np.linalg.cholesky(M)  # raises if not positive definite


def test_k_follows_from_M_by_lagranges_equations(system, make_states, rng):
    """k = Mdot qd - d/dq (1/2 qd^T M qd), by central differences of M (h = 1e-6; the
    difference error is O(h^2) ~ 1e-12 relative, the tolerance 1e-6 that of test_model)."""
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
    assert np.all(np.abs(k - k_lagrange) <= 1e-6 * scale)


def test_applied_forces_derive_from_the_potential(system, make_states, rng):
    """g = -dV/dq - D qd (the tree has in-plane gravity on the deformed mass points)."""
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


def test_free_undamped_motion_conserves_energy(serial_dict, make_states, rng):
    data = copy.deepcopy(serial_dict)
    data["material"]["damping"] = 0.0
    data["kinematics"] = "quadratic"
    system = load_spec(data).build()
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
        V = system.potential_energy(x[:, i, :f])
        assert V.max() - V.min() > 1e-3 * E[0]  # energy moves between rigid and elastic
        assert np.max(np.abs(E - E[0])) / E[0] < 1e-6


def test_power_balance_with_damping_and_torques(system, make_states, rng):
    """dE/dt = u^T B^T qd - qd^T D qd along the motion."""
    q, qd = make_states(system, 4, rng)
    u = rng.normal(size=(4, system.m))
    qdd = system.accelerations(q, qd, u)

    def energy(s):
        return _total_energy(system, np.concatenate([q + s * qd, qd + s * qdd], axis=1))

    h = 1e-5
    dEdt = (energy(-2 * h) - 8 * energy(-h) + 8 * energy(h) - energy(2 * h)) / (12 * h)
    power = np.einsum("bm,fm,bf->b", u, system.input_matrix(), qd) \
        - np.einsum("bi,ij,bj->b", qd, system.damping, qd)
    np.testing.assert_allclose(dEdt, power, rtol=1e-6, atol=1e-6 * np.abs(power).max())


# ------------------------------------------------------------------ kinematics
POINTS = {
    "q_serial_arm": ["end_effector", MarkedPoint(0, 0.15), MarkedPoint(1, 0.20),
                     MarkedPoint(1, 0.28, 0.004)],
    "q_tree": ["end_effector", MarkedPoint(1, 0.32, 0.01), MarkedPoint(1, 0.2)],
}
CASES = [(s, i) for s in POINTS for i in range(len(POINTS[s]))]


@pytest.mark.parametrize("sys_name, i", CASES)
def test_jacobian_and_local_acceleration_match_finite_differences(request, make_states,
                                                                  rng, sys_name, i):
    system = request.getfixturevalue(sys_name)
    point = POINTS[sys_name][i]
    q, qd = make_states(system, 3, rng)
    kin = system.point(q, qd, point)
    h = 1e-6
    H_fd = np.empty_like(kin.H)
    for j in range(system.f):
        e = np.zeros(system.f)
        e[j] = h
        H_fd[:, :, j] = (system.point(q + e, None, point).r
                         - system.point(q - e, None, point).r) / (2 * h)
    np.testing.assert_allclose(kin.H, H_fd, rtol=0, atol=1e-8 * np.abs(H_fd).max())
    qdd = rng.normal(size=q.shape) * np.abs(qd).max(axis=0)
    h = 1e-3

    def r(t):
        return system.point(q + qd * t + 0.5 * qdd * t**2, None, point).r

    rdd = (-r(2 * h) + 16 * r(h) - 30 * r(0.0) + 16 * r(-h) - r(-2 * h)) / (12 * h**2)
    pred = np.einsum("bif,bf->bi", kin.H, qdd) + kin.a
    np.testing.assert_allclose(pred, rdd, rtol=0, atol=1e-6 * np.abs(rdd).max())


def test_equals_the_linear_model_to_first_order(make_states, rng):
    """End-effector: quadratic - linear = O(q_e^2) (halving the amplitude quarters it);
    M: equal at q_e = 0, different at first order."""
    lin = preset("serial").with_options(kinematics="linear").build()
    quad = preset("serial").with_options(kinematics="quadratic").build()
    q, _ = make_states(lin, 4, rng, qe_scale=1.0)
    diffs = []
    for eps in (1e-3, 5e-4, 2.5e-4):
        qq = q.copy()
        qq[:, lin.n_r:] *= eps
        diffs.append(np.linalg.norm(quad.point(qq).r - lin.point(qq).r, axis=1))
        np.testing.assert_allclose(quad.point(qq).H[:, :, :lin.n_r],
                                   lin.point(qq).H[:, :, :lin.n_r], atol=3 * eps)
    ratios = diffs[0] / diffs[1], diffs[1] / diffs[2]
    # O(q^3) remainder: the ratio is 4 to within the next order's share (< 1 %)
    np.testing.assert_allclose(ratios, 4.0, rtol=1e-2)
    q0 = q.copy()
    q0[:, lin.n_r:] = 0.0
    np.testing.assert_allclose(quad.mass_matrix(q0), lin.mass_matrix(q0), rtol=1e-13,
                               atol=1e-15)


# ----------------------------------------------- independent analytic results
E_, RHO, T_, H_, L_ = 2.1e11, 7850.0, 1e-3, 0.03, 0.3


def _cantilever(elements=8, rigid=0.0, reduction="full", modes=4):
    parts = [ElasticPart(0.0, L_, E_, RHO, T_, H_, elements)]
    if rigid:
        parts.append(RigidPart(L_, L_ + rigid, 0.05, 1e-6))
    body = Body("beam", parts, modes=modes, reduction=reduction)
    return QuadraticSystem([body], [Joint(0, -1, actuated=True)],
                           {"tip": MarkedPoint(0, L_), "end": MarkedPoint(0, L_ + rigid)})


@pytest.mark.parametrize("rigid", [0.0, 0.05])
def test_statically_bent_cantilever_shortens_by_half_the_integral_of_the_slope_squared(
        rigid):
    """Tip load P on a clamped cantilever: w = P x^2 (3L - x) / (6 EI), exactly a cubic,
    so the Hermite elements hold it exactly, and int_0^L (w')^2 dx = (P / 2EI)^2 8 L^5/15.
    A rigid part of length d beyond the tip rotates by w'(L) = P L^2 / 2EI and its end
    moves in by a further d w'(L)^2 / 2 (second order of d (1 - cos w'(L)))."""
    system = _cantilever(rigid=rigid)
    EI = E_ * H_ * T_**3 / 12.0
    P = 0.02 * 3 * EI / L_**3  # tip deflection 2 cm
    S_tip, _ = system.bodies[0].shape_at(L_)
    e = system.e_slice
    qe = np.linalg.solve(system.stiffness[e, e], S_tip.T @ np.array([0.0, P]))
    q = np.concatenate([[0.0], qe])
    tip = system.point(q, None, "tip").r
    np.testing.assert_allclose(tip[1], P * L_**3 / (3 * EI), rtol=1e-10)
    short = -0.5 * (P / (2 * EI)) ** 2 * 8 * L_**5 / 15
    np.testing.assert_allclose(tip[0] - L_, short, rtol=1e-10)
    slope = P * L_**2 / (2 * EI)
    end = system.point(q, None, "end").r
    np.testing.assert_allclose(end[0] - L_ - rigid, short - 0.5 * rigid * slope**2,
                               rtol=1e-10)
    # the off-axis term: a point y above the axis moves in by y psi (linear) and
    # y psi^2 / 2 on the transverse axis (second order of y cos psi)
    Q = quadratic_term(system.bodies[0], L_, 0.01)
    np.testing.assert_allclose(-0.5 * qe @ Q[1] @ qe, -0.5 * 0.01 * slope**2, rtol=1e-10)


#: Southwell coefficient of the first bending mode of a uniform cantilever spinning
#: about its clamped root (hub radius 0): omega^2 = omega_0^2 + lambda Omega^2 out of the
#: plane of rotation, lambda = 1.1933 (Wright, Smith, Thresher, Wang, J. Appl. Mech. 49,
#: 1982); in the plane of rotation the centrifugal softening -Omega^2 adds:
#: omega^2 = omega_0^2 + (lambda - 1) Omega^2.
SOUTHWELL_1 = 1.1933


def test_spinning_cantilever_stiffens_by_the_southwell_coefficient():
    """In-plane bending of a cantilever spinning slowly (Omega = omega_0 / 100) about its
    root: the quadratic model's first frequency follows omega_0^2 + (lambda - 1) Omega^2,
    the linear model's
    the well-known spurious softening omega_0^2 - Omega^2 (Kane, Ryan, Banerjee 1987)."""
    system = _cantilever(elements=16, reduction="full")
    lin_body = system.bodies[0]
    from relocate.model import FlexibleMultibodySystem

    linear = FlexibleMultibodySystem([lin_body], [Joint(0, -1)], {})
    e = system.e_slice
    M0 = system.mass_matrix(np.zeros(system.f))[e, e]
    K = system.stiffness[e, e]
    lam, phi = scipy.linalg.eigh(K, M0)
    w0, phi = np.sqrt(lam[0]), phi[:, 0]  # phi^T M0 phi = 1
    # the coefficient is the slope d omega^2 / d Omega^2 at Omega = 0 (at Omega = w0 the
    # in-plane eigenproblem gives 0.180 instead of 0.193, its curvature in Omega). The
    # slope is taken as first-order perturbation, phi^T Kg phi / Omega^2, exact at
    # Omega -> 0: the difference of two eigenvalues would lose 4 digits to cancellation
    # (it moved by 2.4e-6 between numpy/scipy builds)
    Omega = 0.01 * w0
    out = {}
    for name, sysm in (("quadratic", system), ("linear", linear)):
        # steady spin, q_e = 0: the elastic rows of k are linear in q_e; their derivative
        # (exact here: k_e is quadratic in q_e at most times Omega^2) is the geometric
        # stiffness. The joint row is not used: the spin is prescribed.
        qd = np.zeros(sysm.f)
        qd[0] = Omega
        h = 1e-6
        Kg = np.empty((sysm.n_e, sysm.n_e))
        for j in range(sysm.n_e):
            dq = np.zeros(sysm.f)
            dq[sysm.n_r + j] = h
            kp = sysm.dynamics(dq, qd)[1][e]
            km = sysm.dynamics(-dq, qd)[1][e]
            Kg[:, j] = (kp - km) / (2 * h)
        out[name] = phi @ (0.5 * (Kg + Kg.T)) @ phi / Omega**2
    # the linear model's softening is exactly -Omega^2 M (measured -1 + 3e-16)
    np.testing.assert_allclose(out["linear"], -1.0, rtol=1e-9)
    # measured 0.193336 with 16 elements; the reference has 4 digits
    np.testing.assert_allclose(out["quadratic"], SOUTHWELL_1 - 1.0, rtol=5e-4)


def test_compiled_kernel_equals_the_array_reference(system, make_states, rng):
    """``dynamics`` (relocate.model._quadratic_kernels) against ``_dynamics_numpy``:
    the same sums in another order, so equal to rounding (measured below 2e-15)."""
    q, qd = make_states(system, 20, rng)
    for a, b in zip(system.dynamics(q, qd), system._dynamics_numpy(q, qd), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())


@pytest.mark.parametrize("name", ["serial", "parallel"])
def test_compiled_kernel_equals_the_array_reference_with_gravity_and_row0(name, make_states,
                                                                          rng):
    """The kernel's body-level shape integrals (relocate.model._quadratic_kernels) against
    the per-mass-point sums of ``_dynamics_numpy`` on the presets' trees (the serial arm,
    the parallel machine's cut tree: prismatic cars, a 6-mode body) with in-plane gravity
    along both axes, for all rows and for the elastic rows only (row0 = n_r, as the
    internal dynamics call it): equal to rounding (measured below 1e-15 relative)."""
    from relocate.model._quadratic_kernels import quadratic_dynamics

    base = preset(name).with_options(kinematics="quadratic").build()
    base = getattr(base, "tree", base)
    system = QuadraticSystem(base.bodies, base.joints, base.points, gravity=(2.0, -9.81))
    q, qd = make_states(system, 30, rng)
    ref = system._dynamics_numpy(q, qd)
    # gravity moves g far beyond the tolerance below (measured 1e-3 of the stiffness
    # forces that dominate g)
    assert np.abs(ref[2] - base._dynamics_numpy(q, qd)[2]).max() > 1e-6 * np.abs(ref[2]).max()
    for row0 in (0, system.n_r):
        out = quadratic_dynamics(system._quadratic_data, q, qd, row0)
        Mr, kr, gr = (x.copy() for x in ref)
        # rows < row0: M and k zero, g only its stiffness and damping terms
        Mr[:, :row0], kr[:, :row0] = 0.0, 0.0
        gr[:, :row0] = -(q @ system.stiffness.T + qd @ system.damping.T)[:, :row0]
        for a, b in zip(out, (Mr, kr, gr), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())


@pytest.mark.parametrize("sys_name, i", CASES)
def test_compiled_point_position_equals_the_array_point(request, make_states, rng,
                                                        sys_name, i):
    system = request.getfixturevalue(sys_name)
    point = POINTS[sys_name][i]
    q, _ = make_states(system, 10, rng)
    r = system.point(q, None, point).r
    np.testing.assert_allclose(system.point_position(q, point), r, rtol=0, atol=1e-14)
    np.testing.assert_allclose(system.point_position(q[0], point), r[0], rtol=0, atol=1e-14)


def test_parallel_machine_tree_kernel_and_loop_closure():
    """The parallel preset's cut tree (prismatic cars, the loop joint on the long arm's
    rigid middle part): kernel = array code, and the loop-closure constraints use the
    same second-order kinematics as the points (C = d c / dq by finite differences)."""
    system = preset("parallel").with_options(kinematics="quadratic").build()
    tree = system.tree
    rng = np.random.default_rng(7)
    q = np.zeros((3, tree.f))
    q[:, :tree.n_r] = rng.uniform(-1, 1, (3, tree.n_r))
    q[:, tree.n_r:] = 1e-2 * rng.standard_normal((3, tree.n_e))
    qd = rng.standard_normal(q.shape)
    for a, b in zip(tree.dynamics(q, qd), tree._dynamics_numpy(q, qd), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())
    C = np.asarray(system.constraints(q).C)
    h = 1e-6
    C_fd = np.empty_like(C)
    for j in range(tree.f):
        e = np.zeros(tree.f)
        e[j] = h
        C_fd[..., j] = (system.residual(q + e) - system.residual(q - e)) / (2 * h)
    np.testing.assert_allclose(C, C_fd, rtol=0, atol=1e-8 * np.abs(C_fd).max())
    # and the residual differs from the linear model's at second order in q_e
    lin = preset("parallel").with_options(kinematics="linear").build()
    assert np.abs(system.residual(q) - lin.residual(q)).max() > 1e-7


def test_requests_and_results_name_the_kinematics():
    """A request's ``kinematics`` builds the model it names, the fidelity note of every
    result says which kinematics made its numbers, and the weights criterion takes the
    quadratic model (its compiled servo engine implements both kinematics)."""
    from relocate.model.quadratic import QuadraticSystem
    from relocate.tasks import plant_of, validate_request

    plant = plant_of({"system": "serial-paper", "kinematics": "quadratic"})
    assert isinstance(plant.system, QuadraticSystem)
    assert plant.fidelity_note()["kinematics"] == "quadratic"
    assert plant_of({"system": "serial-paper"}).fidelity_note()["kinematics"] == "linear"
    validate_request({"kind": "optimize", "system": "parallel", "parameters": "weights",
                      "kinematics": "quadratic"})  # accepted: no exception


def test_a_model_beyond_the_compiled_kernels_runs_the_array_code(serial_dict, make_states,
                                                                 rng):
    """A body with more than MAX_COMPILED_MODES shape functions (the compiled kernels'
    body tensors grow as n^4) gets the array code's dynamics and points, and the
    compiled engines refuse it with the reason."""
    from relocate.model.quadratic import MAX_COMPILED_MODES

    spec = load_spec({**serial_dict, "kinematics": "quadratic", "reduction": "full",
                      "elements": 6})
    system = spec.build()
    assert max(b.n_modes for b in system.bodies) > MAX_COMPILED_MODES
    assert not system.compiled
    q, qd = make_states(system, 3, rng)
    M, k, g = system.dynamics(q, qd)
    M_ref, k_ref, g_ref = system._dynamics_numpy(q, qd)
    assert np.array_equal(M, M_ref) and np.array_equal(k, k_ref)
    assert np.array_equal(system.point_position(q), system.point(q).r)
    with pytest.raises(ValueError, match=f"at most {MAX_COMPILED_MODES} shape functions"):
        system.quadratic_kernel_data()
