"""The parallel flexible manipulator (paper Sec. 5-7, REFERENCE.md sec. 2): loop
constraints, minimal form by coordinate partitioning (Eq. (26)-(33)), servo-constraints
with projections (Eq. (35)-(56)), case P1 and the verification simulation.

Every check can fail: constraint residuals, projection identities, agreement of two
independent formulations of the same DAE, the initial configuration of the reference,
the clear error at a singular C_d, and the size of the P1 error.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from relocate.inversion.linearization import rest_configurations, servo_zero_dynamics_matrix
from relocate.inversion.minimal import MinimalCoordinates, parallel_minimal
from relocate.inversion.servo_setup import parallel_servo
from relocate.kinematics import desired_trajectories, long_arm_fk, long_arm_ik, start_configuration
from relocate.model.constraints import ConstrainedSystem, SingularConstraintError
from relocate.simulation.loops import Feedforward, simulate_parallel
from relocate.systems import SpecError, load_spec, preset
from relocate.systems.parallel import L_LONG
from relocate.zero_dynamics import servo_zero_dynamics

#: tolerances of the forward integrations in these tests (the library defaults are
#: tighter; these keep the suite fast and are ample for the checks below)
RTOL, ATOL = 1e-6, 1e-8
#: the constraint residuals demanded along every trajectory (m, m/s)
RESIDUAL = 1e-9


@pytest.fixture(scope="module")
def spec():
    return preset("parallel")


@pytest.fixture(scope="module")
def par(spec):
    return spec.build()


@pytest.fixture(scope="module")
def trajs(spec):
    rigid, end_effector = desired_trajectories(spec)
    return end_effector, rigid


@pytest.fixture(scope="module")
def p1(par, trajs):
    """Case P1: rigid (secant) output w = 0, classical inversion of Eq. (54)."""
    inv = parallel_servo(par, trajs[0], 0.0)
    return inv, inv.classical(rtol=RTOL, atol=ATOL)


@pytest.fixture(scope="module")
def p1_feedforward(p1):
    inv, res = p1
    return Feedforward.from_inverse(inv, res)


def _random_consistent(par, rng, n):
    """n random consistent states near the working range of the parallel machine."""
    mc = parallel_minimal(par)
    qi = np.zeros((n, mc.f))
    qi[:, 0] = rng.uniform(-0.1, 0.1, n)
    qi[:, 1] = np.radians(rng.uniform(45.0, 65.0, n))
    qi[:, 2:] = 5e-3 * rng.standard_normal((n, mc.n_e))
    qdi = rng.standard_normal((n, mc.f))
    qdi[:, 2:] *= 0.05
    part = mc.partition(qi, qdi)
    return mc, part


# ------------------------------------------------------------------ the preset
def test_preset_and_initial_configuration(spec, par):
    assert isinstance(par, ConstrainedSystem)
    assert [b.name for b in par.bodies] == ["car_1", "car_2", "long_arm", "short_arm"]
    assert (par.f, par.n_r, par.n_e, par.m, par.n_c) == (13, 4, 9, 2, 2)
    assert [b.n_modes for b in par.bodies] == [0, 0, 6, 3]
    assert all(b.reduction == "arm" for b in par.bodies[2:])
    assert np.isclose(par.bodies[0].integrals.mass, 2.0)
    q0 = initial_configuration(par)
    assert q0[0] == 0.0 and np.isclose(np.degrees(q0[2]), 60.0)
    assert abs(np.degrees(q0[3]) - 123.29) < 5e-3
    assert abs(q0[1] - 0.5777) < 5e-5
    r = par.point(q0).r
    np.testing.assert_allclose(r, [0.5405, 0.9362], atol=5e-5)
    assert np.abs(par.residual(q0)).max() < 1e-15
    # the same configuration by Newton from a perturbed guess, on the same branch
    guess = q0.copy()
    guess[[1, 3]] += [0.05, -0.1]
    q = par.solve_positions(guess, [1, 3])
    np.testing.assert_allclose(q, q0, atol=1e-12)
    # the test path of REFERENCE.md: P0 -> P0 + (0.20, -0.15)
    tr = spec.trajectory
    np.testing.assert_allclose(np.subtract(tr.end, tr.start), [0.20, -0.15], atol=1e-12)
    assert (tr.t0, tr.tf, tr.horizon) == (0.2, 1.2, 1.6)


def test_serial_preset_unchanged():
    s = preset("serial")
    assert s.loops == []
    assert type(s.build()).__name__ == "QuadraticSystem"  # a tree, no ConstrainedSystem


def test_loop_spec_validation(spec):
    data = spec.model_dump(mode="json")
    bad = copy.deepcopy(data)
    bad["loops"][0]["body_b"] = "no_such_arm"
    with pytest.raises(SpecError, match="unknown body"):
        load_spec(bad)
    bad = copy.deepcopy(data)
    bad["loops"][0]["x_a"] = 0.7  # beyond the short arm (0.56 m)
    with pytest.raises(SpecError, match="outside"):
        load_spec(bad)
    bad = copy.deepcopy(data)
    bad["loops"][0]["body_a"] = bad["loops"][0]["body_b"]
    with pytest.raises(SpecError, match="both"):
        load_spec(bad)
    # a round trip keeps the loop
    assert load_spec(data).build().n_c == 2


# ------------------------------------------------------------------ constraints
def test_constraint_jacobian_and_local_acceleration(par, rng):
    q = initial_configuration(par)
    q[:4] += [0.01, 0.02, 0.03, -0.02]
    q[4:] = 1e-2 * rng.standard_normal(par.n_e)
    qd = 0.3 * rng.standard_normal(par.f)
    ck = par.constraints(q, qd)
    h = 1e-6
    E = np.eye(par.f)
    C_fd = np.stack([(par.residual(q + h * e) - par.residual(q - h * e)) / (2 * h) for e in E],
                    axis=1)
    np.testing.assert_allclose(ck.C, C_fd, atol=1e-9)
    local_fd = ((par.constraints(q + h * qd).C - par.constraints(q - h * qd).C) / (2 * h)) @ qd
    np.testing.assert_allclose(ck.local, local_fd, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(ck.cd, ck.C @ qd, atol=1e-14)


def test_minimal_form_matches_the_dae(par, rng):
    """Eq. (33) in q_i and the DAE Eq. (25) (augmented system and null-space projection)
    give the same accelerations at random consistent states for the same inputs."""
    mc, part = _random_consistent(par, rng, 8)
    assert np.abs(par.constraints(part.q, part.qd).c).max() < RESIDUAL
    assert np.abs(par.constraints(part.q, part.qd).cd).max() < RESIDUAL
    u = rng.standard_normal((8, 2)) * 5.0
    qi, qdi = mc.independent_of(part.q), mc.independent_of(part.qd)
    qdd_i = mc.accelerations(qi, qdi, u)
    qdd_kkt, lam_kkt = par.accelerations(part.q, part.qd, u)
    qdd_ns, lam_ns = par.projected_accelerations(part.q, part.qd, u)
    scale = np.abs(qdd_kkt).max()
    np.testing.assert_allclose(qdd_kkt[:, mc.independent], qdd_i, atol=1e-10 * scale)
    np.testing.assert_allclose(qdd_ns, qdd_kkt, atol=1e-10 * scale)
    np.testing.assert_allclose(lam_ns, lam_kkt, rtol=1e-8, atol=1e-8)
    # Eq. (30): qdd = J_c qdd_i + b''
    full = np.einsum("bfi,bi->bf", part.Jc, qdd_i) + part.b
    np.testing.assert_allclose(full, qdd_kkt, atol=1e-10 * scale)
    # the duck-typed interface: Bbar depends on q and couples F2 into the elastic rows
    Bbar = mc.input_matrix(qi)
    assert Bbar.shape == (8, mc.f, mc.m)
    assert np.abs(Bbar[:, mc.n_r:, 1]).max() > 1e-3
    pk = mc.point(qi, qdi)
    np.testing.assert_allclose(pk.v, np.einsum("bif,bf->bi", pk.H, qdi), atol=1e-12)


def test_singular_dependent_jacobian_is_a_clear_error(par):
    """C_d = dc/d[s2, beta] = [[1, -l sin beta], [0, l cos beta]] is singular with the
    short arm vertical (beta = 90 deg: s2 and beta both move its end horizontally); and
    the partition q_d = [s1, s2] is singular everywhere (two cars on one rail)."""
    q = initial_configuration(par)
    q[3] = np.pi / 2
    with pytest.raises(SingularConstraintError) as exc:
        par.check_partition(q, [1, 3])
    err = exc.value
    assert err.cond > 1e10 and err.dependent == [1, 3]
    msg = str(err)
    assert "[car_2.s, short_arm.angle]" in msg and "condition number" in msg
    assert "short_arm.angle = 1.5708" in msg and "long_arm.angle = 1.0472" in msg
    q0 = initial_configuration(par)
    assert par.check_partition(q0, [1, 3])[0] < 10.0  # regular at the start
    mc = MinimalCoordinates(par, [0, 1])
    with pytest.raises(SingularConstraintError, match=r"\[car_1.s, car_2.s\] is singular"):
        mc.partition(mc.independent_of(q0))


# ---------------------------------------------------------------- projections
def test_projection_identities_on_random_states(par, trajs, rng):
    """Xi J_r = 0 and J_l^T Theta = 0 (Eq. (41), (43)) to rounding, and Eq. (50), (56)
    satisfy the DAE Eq. (35) on acceleration level."""
    n = 16
    inv = parallel_servo(par, trajs[0], rng.uniform(-1, 1, 6))
    t = rng.uniform(0.0, 1.6, n)
    qe = 5e-3 * rng.standard_normal((n, par.n_e))
    qed = 5e-2 * rng.standard_normal((n, par.n_e))
    q, qd = inv.solve_driven(qe, qed, t)
    st = inv.state(q, qd, t)
    kin, pr = st.kin, st.proj
    Th = inv.theta(q)
    assert np.abs(kin.xi).max() < RESIDUAL and np.abs(kin.xi_dot).max() < RESIDUAL
    assert np.abs(kin.Xi @ pr.J_r).max() < 1e-13
    assert np.abs(pr.J_l.transpose(0, 2, 1) @ Th).max() < 1e-13
    eye = np.eye(par.f)
    for Q in (np.concatenate([pr.Q_r1, pr.J_r], 2), np.concatenate([pr.Q_l1, pr.J_l], 2)):
        assert np.abs(Q.transpose(0, 2, 1) @ Q - eye).max() < 1e-13
    np.testing.assert_allclose(pr.Q_r1 @ pr.R_r1, kin.Xi.transpose(0, 2, 1), atol=1e-13)
    # Eq. (38): the accelerations of Eq. (50) meet the constraints on acceleration level
    xidd = np.einsum("bnf,bf->bn", kin.Xi, st.qdd) + kin.xi_dd
    assert np.abs(xidd).max() < 1e-9 * (1 + np.abs(st.qdd).max())
    # Eq. (35a) with u_d and lambda of Eq. (56)
    M, k, g = par.dynamics(q, qd)
    res = (np.einsum("bij,bj->bi", M, st.qdd) + k - g
           - np.einsum("bfn,bn->bf", Th, np.concatenate([st.u, st.lam], 1)))
    assert np.abs(res).max() < 1e-9 * (1 + np.abs(g).max())
    # Eq. (53) leaves consistent velocities unchanged
    np.testing.assert_allclose(inv.projected_velocities(q, qd, t), qd, atol=1e-12)
    # the projected dynamics Eq. (50), (53) as an ODE agree with the index-1 form Eq. (54)
    x = np.concatenate([q, qd], axis=1).T
    dx = inv.projected_rhs(t[0], x[:, :1])[:, 0]
    dxi = inv.internal_dynamics(t[0], np.concatenate([qe[0], qed[0]]))
    np.testing.assert_allclose(dx[par.f:][inv.internal], dxi[par.n_e:], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(dx[:par.f], qd[0], atol=1e-12)


def test_weighted_output_kinematics(par, trajs, rng):
    """Eq. (57): w = 1 is the end-effector point; H and the local acceleration agree with
    finite differences."""
    for frame in ("tangent", "secant"):
        out = parallel_servo(par, trajs[0], 1.0, frame=frame).output
        q = initial_configuration(par)
        q[4:] = 1e-2 * rng.standard_normal(par.n_e)
        qd = 0.3 * rng.standard_normal(par.f)
        ok = out.evaluate(par.tree, q, qd)
        # w = 1 is the exact point in both frames (the axial shape values vanish)
        np.testing.assert_allclose(ok.y[0], par.point(q).r, atol=1e-12)
        h = 1e-6
        H_fd = np.stack([(out.evaluate(par.tree, q + h * e, qd).y[0]
                          - out.evaluate(par.tree, q - h * e, qd).y[0]) / (2 * h)
                         for e in np.eye(par.f)], axis=1)
        np.testing.assert_allclose(ok.H[0], H_fd, atol=1e-8)
        a_fd = (out.evaluate(par.tree, q + h * qd, qd).H[0]
                - out.evaluate(par.tree, q - h * qd, qd).H[0]) / (2 * h) @ qd
        np.testing.assert_allclose(ok.a[0], a_fd, rtol=1e-6, atol=1e-8)


def test_long_arm_inverse_kinematics(trajs):
    traj = trajs[0]
    t = np.linspace(0.0, 1.6, 401)
    r, rd, rdd = traj(t)
    qr, qrd, qrdd = long_arm_ik(t, r, rd, rdd, L_LONG)
    np.testing.assert_allclose(long_arm_fk(qr[:, 0], qr[:, 1], L_LONG), r, atol=1e-14)
    np.testing.assert_allclose(qr[0], [0.0, np.radians(60.0)], atol=1e-12)
    np.testing.assert_allclose(np.gradient(qr, t, axis=0)[1:-1], qrd[1:-1], atol=2e-4)
    np.testing.assert_allclose(np.gradient(qrd, t, axis=0)[1:-1], qrdd[1:-1], atol=5e-3)
    # the Eq. (34) target is the same inverse kinematics, by Newton on the model's own
    # end-effector and loop (relocate.kinematics) interpolated between 1 ms nodes:
    # measured 7e-14 in y, 2e-11 and 5e-9 of the peaks in yd, ydd (tests/test_kinematics)
    y, yd, ydd = trajs[1](t)
    np.testing.assert_allclose(y, qr, rtol=0, atol=1e-12)
    np.testing.assert_allclose(yd, qrd, rtol=0, atol=1e-10 * np.abs(qrd).max())
    np.testing.assert_allclose(ydd, qrdd, rtol=0, atol=2e-8 * np.abs(qrdd).max())


# -------------------------------------------------------------- zero dynamics
def test_zero_dynamics_verdicts(par, trajs):
    """Secant rigid output (P1, w = 0) minimum phase, exact end-effector (w = 1) non-minimum
    phase; the tangent-frame rigid output is non-minimum phase for this machine. The
    closed-form linearization agrees with finite differences of Eq. (54)."""
    inv0 = parallel_servo(par, trajs[0], 0.0)
    zd0 = servo_zero_dynamics(inv0)
    assert zd0.verdict == "minimum_phase" and zd0.margin < 0
    zd1 = servo_zero_dynamics(inv0, np.ones(6))
    assert zd1.verdict == "non_minimum_phase" and zd1.margin > 1.0
    inv_t = parallel_servo(par, trajs[0], 0.0, frame="tangent")
    assert servo_zero_dynamics(inv_t).verdict == "non_minimum_phase"
    # finite differences of the index-1 internal dynamics at the start rest state
    for inv in (inv0, inv_t):
        q0 = rest_configurations(inv, [trajs[0].rest("start")])[0]
        A = servo_zero_dynamics_matrix(inv, inv.weights, q0)
        n = A.shape[0]
        h = 1e-7
        X = np.concatenate([h * np.eye(n), -h * np.eye(n)], axis=1)
        F = inv.internal_dynamics(0.0, X)  # at rest before t0: y_d constant
        A_fd = (F[:, :n] - F[:, n:]) / (2 * h)
        assert np.abs(A - A_fd).max() < 1e-7 * np.abs(A).max()
    # batched over a swarm of weights
    W = np.stack([np.zeros(6), np.ones(6)])
    assert servo_zero_dynamics_matrix(inv0, W, q0).shape == (2, 18, 18)


# --------------------------------------------------------------------- case P1
def test_p1_inverse_model(p1):
    inv, res = p1
    assert res.ok, res.message
    assert res.max_constraint_residual < RESIDUAL
    assert np.abs(res.residual_velocity).max() < RESIDUAL
    assert np.abs(res.loop_residual).max() < RESIDUAL
    assert np.all(np.isfinite(res.u))
    # rest before t0: no input, no deformation
    before = res.t < 0.2 - 1e-9
    # (up to the dense-output interpolation of the step across t0)
    assert np.abs(res.u[before]).max() < 1e-5 and np.abs(res.q[before, 4:]).max() < 1e-9
    # the pattern of the paper: millimetres to centimetres (paper: about 12 mm)
    e = res.max_error
    assert 1e-3 < e < 5e-2, e
    # the rigid output is tracked: y(q; 0) = y_d, so e is the elastic deflection
    y = inv.output.evaluate(par_tree(inv), res.q, res.qd).y
    np.testing.assert_allclose(y, res.y_d, atol=1e-11)


def par_tree(inv):
    return inv.system.tree


def test_p1_verification_simulation(par, trajs, p1, p1_feedforward):
    """Closed loop (Eq. (25), u_d + PID on the cars) reproduces the inverse model's motion
    and its end-effector error; constraint residuals stay below 1e-9."""
    inv, res = p1
    t = np.linspace(0.0, 1.6, 801)
    sim = simulate_parallel(par, p1_feedforward, res.q[0], res.qd[0], t, trajectory=trajs[0],
                            rtol=RTOL, atol=ATOL)
    assert sim.ok, sim.message
    assert sim.max_constraint_residual < RESIDUAL
    assert np.abs(sim.residual_velocity).max() < RESIDUAL
    e_inv = np.interp(t, res.t, res.e_abs)
    assert np.abs(sim.e_abs - e_inv).max() < 1e-5
    assert 1e-3 < sim.max_error < 5e-2
    np.testing.assert_allclose(sim.e_abs, np.hypot(sim.e_ip, sim.e_op), atol=1e-15)


def test_minimal_coordinates_and_projected_dae_same_motion(par, p1, p1_feedforward):
    """The same force history (u_d of P1, open loop) and the same consistent initial state
    give the same motion in the minimal form Eq. (33) and in the index-reduced DAE with
    null-space projection and projection onto c = 0, C qd = 0; both also reproduce the
    servo-constraint inverse model (Eq. (54)) that produced the forces."""
    inv, res = p1
    t = np.linspace(0.0, 0.9, 91)
    kw = dict(gains=None, rtol=1e-8, atol=1e-10)
    a = simulate_parallel(par, p1_feedforward, res.q[0], res.qd[0], t,
                          formulation="partitioning", **kw)
    b = simulate_parallel(par, p1_feedforward, res.q[0], res.qd[0], t,
                          formulation="projection", **kw)
    assert a.ok and b.ok, (a.message, b.message)
    assert a.max_constraint_residual < RESIDUAL and b.max_constraint_residual < RESIDUAL
    scale = np.abs(a.q).max(axis=0) + 1e-3
    assert np.abs((a.q - b.q) / scale).max() < 1e-6
    assert np.abs(a.q[-1, 4:]).max() > 1e-3  # the arms do deform
    q_inv = np.stack([np.interp(t, res.t, res.q[:, j]) for j in range(par.f)], axis=1)
    assert np.abs((a.q - q_inv) / scale).max() < 1e-4


def test_servo_constraints_and_coordinate_transformation_agree(par, trajs, rng):
    """For the same output the two inversion approaches give the same u_d and the same
    zero dynamics: the servo-constraints with the tangent-frame rigid output (Eq. (57),
    w = 0) hold s1 and alpha, which is the output y = q_r + Gamma q_e with Gamma = 0 of the
    minimal form (Eq. (33), (34)) in the normal form of Eq. (7)-(9)."""
    from relocate import zero_dynamics
    from relocate.inversion import normal_form
    traj, rigid = trajs
    mc = parallel_minimal(par)
    G = np.zeros((mc.n_r, mc.n_e))
    inv = parallel_servo(par, traj, 0.0, frame="tangent")
    t = np.array([0.1, 0.45, 0.8, 1.3])
    qe = 3e-3 * rng.standard_normal((4, par.n_e))
    qed = 3e-2 * rng.standard_normal((4, par.n_e))
    st = inv.state(*inv.solve_driven(qe, qed, t), t)
    y, yd, ydd = rigid(t)
    qedd, u, q, qd = normal_form.inverse_model(mc, G, y, yd, ydd, qe, qed)
    np.testing.assert_allclose(u, st.u, rtol=1e-9, atol=1e-9 * np.abs(u).max())
    np.testing.assert_allclose(qedd, st.qdd[:, 4:], atol=1e-9 * np.abs(qedd).max())
    np.testing.assert_allclose(q, mc.independent_of(st.q), atol=1e-12)
    zd_t = zero_dynamics.analyze(mc, G, [rigid.rest("start")])
    zd_s = servo_zero_dynamics(inv, outputs=[traj.rest("start")])
    np.testing.assert_allclose(np.sort_complex(zd_t.eigenvalues[0]),
                               np.sort_complex(zd_s.eigenvalues[0]), rtol=1e-7)


def initial_configuration(par):
    """The preset's start: the rigid configuration with the end-effector at the test
    path's start (relocate.kinematics.start_configuration)."""
    return start_configuration(par, preset("parallel").trajectory.start)
