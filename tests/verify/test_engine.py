"""The engine model itself (relocate.verify.engine) against physics and against the
project's unreduced finite-element model: analytic cantilever frequencies and static
deflection, convergence under element refinement, the rigid limit, the loop closure of
the parallel machine. Tolerances are set from the measured spread written beside them.
"""

from __future__ import annotations

import numpy as np
import pytest

from relocate.systems import load_spec, resolve
from relocate.verify.engine import EngineModel, start_configuration
from relocate.verify.fidelity import engine_frequencies, project_frequencies

E, RHO = 2.1e11, 7850.0
L, T, H = 0.21, 0.9e-3, 0.0381
EI = E * H * T**3 / 12
MU = RHO * T * H
#: roots of cos(b) cosh(b) = -1 (clamped-free Euler-Bernoulli beam)
BETA = np.array([1.8751040687, 4.6940911330, 7.8547574382])


def cantilever(damping=0.0):
    return load_spec({
        "name": "cantilever", "material": {"E": E, "rho": RHO, "damping": damping},
        "bodies": [{"name": "beam", "joint": {"kind": "revolute", "at": [0, 0]},
                    "parts": [{"kind": "elastic", "start": 0, "end": L, "thickness": T,
                               "height": H}]}],
        "end_effector": {"body": "beam"}})


def analytic_hz():
    return BETA**2 / (2 * np.pi) * np.sqrt(EI / (MU * L**4))


@pytest.fixture(scope="module")
def serial_start():
    spec = resolve("serial")
    # rigid inverse kinematics of the path start (0.15, -0.45), the branch of Eq. (10)
    return spec, start_configuration(spec)


def parallel_start(spec):
    """REFERENCE.md sec. 2: s1 = 0, alpha = 60 deg, s2 and beta (branch 90-180 deg) from
    the rigid loop closure, in closed form from the spec's loop stations."""
    lp = spec.loops[0]
    alpha = np.pi / 3
    px, py = lp.x_b * np.cos(alpha), lp.x_b * np.sin(alpha)
    beta = np.pi - np.arcsin(py / lp.x_a)
    return np.array([0.0, px - lp.x_a * np.cos(beta), alpha, beta])


def test_cantilever_frequencies_match_euler_bernoulli():
    # measured with 8 elements: +2.1e-6, +8.0e-5, +6.1e-4 (the ANCF cable is a cubic
    # Hermite element like the analytic model's discretisations: errors O(h^4), positive)
    f = EngineModel(cantilever(), [0.0], lock=True, elements=8, damping=False).frequencies(3)
    rel = f / analytic_hz() - 1.0
    assert np.all(rel > -1e-7)
    assert np.all(np.abs(rel) < [1e-5, 4e-4, 3e-3])


def test_damping_is_the_projects_kelvin_voigt():
    # D = beta_d K (the project's) gives every mode the damping ratio zeta = beta_d w / 2;
    # the cable's bendingDamping = beta_d E I, axialDamping = beta_d E A reproduce it:
    # measured zeta / (beta_d w / 2) - 1 = -2.5e-10, -2.6e-11, -9.0e-12 for modes 1-3
    beta = 1e-3
    em = EngineModel(cantilever(damping=beta), [0.0], lock=True, elements=8)
    lam, _ = em.mbs.ComputeODE2Eigenvalues(computeComplexEigenvalues=True,
                                           useAbsoluteValues=False)
    lam = np.asarray(lam)
    lam = lam[np.imag(lam) > 1e-6]
    lam = lam[np.argsort(np.abs(lam))][:3]
    w = np.abs(lam)
    zeta = -np.real(lam) / w
    assert np.allclose(zeta, beta * w / 2, rtol=1e-8)
    assert np.allclose(w / (2 * np.pi), analytic_hz(), rtol=1e-3)


def test_cantilever_frequencies_converge_at_fourth_order():
    # measured errors of mode 3: 7.7e-3, 6.1e-4, 4.0e-5 for 4, 8, 16 elements, a ratio of
    # 12.7 and 15.3 per halving (O(h^4) gives 16)
    errs = []
    for n in (4, 8, 16):
        f = EngineModel(cantilever(), [0.0], lock=True, elements=n, damping=False)
        errs.append(abs(f.frequencies(3)[2] / analytic_hz()[2] - 1.0))
    assert errs[0] / errs[1] > 10 and errs[1] / errs[2] > 12


def test_static_tip_deflection_matches_beam_theory():
    from exudyn.itemInterface import LoadForceVector

    # a constant tip force on the locked cantilever, overdamped (beta_d = 2e-2 s gives
    # the first mode a damping ratio of 1.07), settled after 0.5 s
    P = 1e-3  # N: tip deflection 0.16 mm = 7.7e-4 L, geometric nonlinearity ~ 1e-6

    def tip_force(engine):
        engine.mbs.AddLoad(LoadForceVector(markerNumber=engine.ee_marker,
                                           loadVector=[0.0, P, 0.0]))

    em = EngineModel(cantilever(damping=2e-2), [0.0], lock=True, elements=8)
    run = em.simulate(0.5, lambda t: np.zeros(1), loads=[tip_force])
    assert run.ok, run.message
    # cubic elements reproduce the cubic static deflection exactly: measured -9.5e-10
    # relative at t = 0.45 s and 0.5 s alike (settled)
    assert run.r_ee[-1, 1] == pytest.approx(P * L**3 / (3 * EI), rel=1e-6)


def test_frequencies_match_the_projects_unreduced_fe_model(serial_start):
    # the project's full FE model with 64 elements per elastic part (converged to 1e-6 %)
    # against the engine with 8: measured largest difference 3.2e-5 over the 4 lowest
    # locked and free frequencies (1.5-85 Hz), 2.5e-4 at the 6th (211, 218 Hz)
    spec, q0 = serial_start
    ref = project_frequencies(spec.with_options(reduction="full", elements=64), q0, 6)
    eng = engine_frequencies(spec, q0, 6, elements=8)
    for key in ("locked_hz", "free_hz"):
        rel = np.array(eng[key]) / np.array(ref[key]) - 1.0
        assert np.all(np.abs(rel[:4]) < 1e-4), (key, rel)
        assert np.all(np.abs(rel) < 1e-3), (key, rel)


def test_engine_frequencies_converge_to_the_fe_model(serial_start):
    # differences to the FE model at 4, 8, 16 elements, 6th free frequency (218 Hz):
    # 3.8e-3, 2.4e-4, 1.5e-5 (ratios 15.5, 15.9: O(h^4))
    spec, q0 = serial_start
    ref = project_frequencies(spec.with_options(reduction="full", elements=64), q0, 6)
    d = [abs(engine_frequencies(spec, q0, 6, n)["free_hz"][5] / ref["free_hz"][5] - 1.0)
         for n in (4, 8, 16)]
    assert d[0] / d[1] > 12 and d[1] / d[2] > 12


def _pulses(t, amps, t0=0.05, width=0.2):
    """Smooth torque pulses: +a then -a (sin^2 ramps), rest-to-rest-like."""
    t = np.asarray(t, float)
    out = np.zeros((t.size, len(amps)))
    for k, a in enumerate(amps):
        for sgn, start in ((1.0, t0), (-1.0, t0 + width)):
            x = np.clip((t - start) / width, 0.0, 1.0)
            out[:, k] += sgn * a * np.sin(np.pi * x) ** 2
    return out


def _feedforward(spec, q0, amps, horizon):
    from relocate.verify.feedforward import Feedforward

    t = np.linspace(0.0, horizon, int(round(horizon / 1e-3)) + 1)
    q = np.tile(q0, (t.size, 1))
    r0 = EngineModel(spec, q0).end_effector()  # the desired path: stay at the start
    return Feedforward(t, _pulses(t, amps), [f"T{i + 1}" for i in range(len(amps))], q,
                       np.zeros_like(q), np.tile(r0, (t.size, 1)), None, None, "synthetic")


def _rigid_two_link(spec, q0, ff):
    """The rigid two-link arm of the spec's parts (Lagrange), integrated by scipy."""
    from scipy.integrate import solve_ivp
    from scipy.interpolate import CubicSpline

    def arm(body):
        m = s = J = 0.0
        for p in body.parts:
            if p.kind == "rigid":
                mp, jp = p.mass, p.inertia
            else:
                mp = RHO * p.thickness * p.height * (p.end - p.start)
                jp = mp * (p.end - p.start) ** 2 / 12.0
            xc = 0.5 * (p.start + p.end)
            m, s, J = m + mp, s + mp * xc, J + jp + mp * xc**2
        return m, s, J

    (_, _, J1), (m2, s2, J2) = arm(spec.bodies[0]), arm(spec.bodies[1])
    l1, l2 = spec.bodies[0].length, spec.bodies[1].length
    u = CubicSpline(ff.t, ff.u, axis=0)

    def rhs(t, x):
        a, b, ad, bd = x
        c, sn = np.cos(b), np.sin(b)
        M = np.array([[J1 + J2 + m2 * l1**2 + 2 * l1 * s2 * c, J2 + l1 * s2 * c],
                      [J2 + l1 * s2 * c, J2]])
        k = np.array([-l1 * s2 * sn * (2 * ad * bd + bd**2), l1 * s2 * sn * ad**2])
        return np.concatenate([[ad, bd], np.linalg.solve(M, u(t) - k)])

    sol = solve_ivp(rhs, (0, ff.t[-1]), [q0[0], q0[1], 0, 0], t_eval=ff.t, rtol=1e-10,
                    atol=1e-12, method="DOP853")
    th1 = sol.y[0] - np.pi / 2  # arm 1 hangs along -y at alpha = 0
    th2 = th1 + sol.y[1]
    return np.stack([l1 * np.cos(th1) + l2 * np.cos(th2),
                     l1 * np.sin(th1) + l2 * np.sin(th2)], 1)


def test_rigid_limit_reproduces_the_rigid_two_link_arm(serial_start):
    # beams 1e3 times stiffer: the elastic deflection falls by 1e3. Measured largest
    # end-effector distance from the rigid arm over 0.5 s (travel 87 mm): 5.8e-6 m at
    # steps 1e-4 and 5e-5 s alike (elastic, not integration error), against 2.1e-3 m with
    # the real stiffness
    spec, q0 = serial_start
    amps = [1.0, 0.15]
    ff = _feedforward(spec, q0, amps, 0.5)
    r_rigid = _rigid_two_link(spec, q0, ff)
    travel = np.linalg.norm(r_rigid - r_rigid[0], axis=1).max()
    dist = {}
    for factor in (1e3, 1.0):
        run = EngineModel(spec, q0, elements=8, stiffness_factor=factor).simulate(
            0.5, lambda t: _pulses([t], amps)[0])
        assert run.ok, run.message
        r = np.stack([np.interp(ff.t, run.t, run.r_ee[:, k]) for k in range(2)], 1)
        dist[factor] = np.linalg.norm(r - r_rigid, axis=1).max()
    assert travel > 0.05
    assert dist[1e3] < 2e-5
    assert dist[1.0] > 100 * dist[1e3]


def test_parallel_loop_stays_closed():
    # car forces driving the closed loop open loop for 0.5 s: measured largest distance of
    # the two points of the cut joint 1.7e-16 m (index-3 constraints, Newton per step)
    spec = resolve("parallel")
    q0 = parallel_start(spec)
    em = EngineModel(spec, q0, elements=8)
    assert em.loop_residual() < 1e-12
    run = em.simulate(0.5, lambda t: _pulses([t], [1.5, 6.0])[0])
    assert run.ok, run.message
    assert np.max(run.loop_residual) < 1e-9
    # and the machine moved: the end-effector travelled centimetres
    assert np.linalg.norm(run.r_ee - run.r_ee[0], axis=1).max() > 0.01


def test_parallel_frequencies_match_the_projects_unreduced_fe_model():
    # the closed loop linearized in both models (the project's: null space of the loop
    # Jacobian; the engine's: Exudyn's projection), the project's full FE model with 64
    # elements per link against the engine with 8: measured largest difference 1.8e-4 up
    # to 105 Hz (locked 4.0-105 Hz, free 3.8-66 Hz), 6.8e-4 at 201 Hz
    spec = resolve("parallel")
    q0 = parallel_start(spec)
    ref = project_frequencies(spec.with_options(reduction="full", elements=64), q0, 6)
    eng = engine_frequencies(spec, q0, 6, elements=8)
    for key in ("locked_hz", "free_hz"):
        rel = np.array(eng[key]) / np.array(ref[key]) - 1.0
        assert np.all(np.abs(rel) < 5e-4), (key, rel)
