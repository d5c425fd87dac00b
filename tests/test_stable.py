"""Stable inversion (relocate.inversion.stable): the two-point BVP with pre- and
post-actuation, its boundary conditions, agreement with classical inversion for a
minimum-phase output, the non-minimum-phase geometric output S2 and refinement.

Finding (see the module docstring of relocate.inversion.stable): for the geometric Gamma
of Eq. (13)-(16) the decoupling matrix H M^-1 B of Eq. (4) is within 1e-4 (relative
determinant) of singular at rest, and it turns singular along the bounded solution once
the path exceeds about 7 % of its length, so no inverse with relative degree {2, 2}
exists for the full trajectory; the stable inversion says so. On a short path (5 %,
1 cm) the geometric Gamma is solved directly, and 0.97 x Gamma_geo (still non-minimum
phase) on the full path.
"""

from __future__ import annotations

import numpy as np
import pytest

from relocate.cases import scaled_path
from relocate.inversion.bvp import AmplitudeScaled, boundary_matrices
from relocate.inversion.classical import classical_inversion
from relocate.inversion.linearization import zero_dynamics_matrix
from relocate.inversion.normal_form import decoupling_matrix, inverse_model
from relocate.inversion.stable import stable_inversion
from relocate.kinematics import KinematicTrajectory
from relocate.outputs import geometric_gamma
from relocate.simulation.tree import simulate
from relocate.systems import resolve
from relocate.zero_dynamics import analyze


@pytest.fixture(scope="module")
def s2(serial, trajectory):
    return stable_inversion(serial, geometric_gamma(serial), trajectory)


@pytest.fixture(scope="module")
def s2_short(serial, short):
    return stable_inversion(serial, geometric_gamma(serial), short)


@pytest.fixture(scope="module")
def s2_097(serial, trajectory):
    return stable_inversion(serial, 0.97 * geometric_gamma(serial), trajectory)


def rest_states(serial, tr):
    return tr.rest("start"), tr.rest("end")


def test_boundary_matrices_select_the_eigenspaces_with_real_bases():
    rng = np.random.default_rng(3)
    # eigenvalues: two complex pairs (one unstable) and two real ones of each sign
    lam = [complex(2, 5), complex(-3, 7), 4.0, -1.0]
    blocks = []
    for z in lam:
        if isinstance(z, complex):
            blocks.append(np.array([[z.real, z.imag], [-z.imag, z.real]]))
        else:
            blocks.append(np.array([[z]]))
    n = sum(b.shape[0] for b in blocks)
    Lam = np.zeros((n, n))
    i = 0
    for b in blocks:
        k = b.shape[0]
        Lam[i:i + k, i:i + k] = b
        i += k
    V = rng.standard_normal((n, n))
    A = V @ Lam @ np.linalg.inv(V)
    W0, WT, c = boundary_matrices(A, A)
    assert W0.dtype == float and WT.dtype == float
    assert W0.shape == (3, n) and WT.shape == (3, n)
    assert c["n_unstable_start"] == 3 and c["n_stable_end"] == 3
    ev, R = np.linalg.eig(A)
    for j, z in enumerate(ev):
        v = R[:, j]
        if z.real > 0:  # unstable right eigenvector: in E^u, so W0 v = 0
            assert np.abs(W0 @ v).max() < 1e-10
            assert np.abs(WT @ v).max() > 1e-3
        else:  # stable: in E^s, so WT v = 0
            assert np.abs(WT @ v).max() < 1e-10
            assert np.abs(W0 @ v).max() > 1e-3
    with pytest.raises(ValueError, match="imaginary axis"):
        boundary_matrices(np.array([[0.0, 1.0], [-1.0, 0.0]]), A[:2, :2])


def test_s2_zero_dynamics_are_non_minimum_phase(serial, trajectory):
    G = geometric_gamma(serial)
    zd = analyze(serial, G, rest_states(serial, trajectory))
    assert zd.verdict == "non_minimum_phase"
    assert np.all(np.abs(zd.eigenvalues.imag) < 1e-6)
    # independently of the closed-form linearization (relocate.zero_dynamics): central
    # differences of the nonlinear internal dynamics Eq. (9) (the normal form's
    # inverse_model) at rest, y_d constant. The nearly singular decoupling makes Eq. (9)
    # strongly curved: the truncation error of A falls as h^2 (measured 2.2e-5, 2.2e-7,
    # 2.2e-9 of max|A| for h = 1e-6, 1e-7, 1e-8), so h = 1e-8 (eigenvalues to 5e-8)
    n_e = serial.n_e
    y0 = trajectory.rest("start")
    z = np.zeros(serial.n_r)
    h = 1e-8

    def internal(x):
        qedd, *_ = inverse_model(serial, G, y0[None], z[None], z[None], x[None, :n_e],
                                 x[None, n_e:])
        return np.r_[x[n_e:], qedd[0]]

    A = np.column_stack([(internal(h * e) - internal(-h * e)) / (2 * h)
                         for e in np.eye(2 * n_e)])
    fd = np.sort(np.linalg.eigvals(A).real)[::-1]
    ev = np.sort(zd.eigenvalues[0].real)[::-1]
    np.testing.assert_allclose(ev, fd, rtol=1e-6)
    # four unstable and four stable real eigenvalues, the largest about 1074 1/s
    assert (ev > 0).sum() == 4 and ev[0] == pytest.approx(1074.0, rel=1e-4)


def test_minimum_phase_stable_inversion_equals_classical(serial, trajectory):
    G = np.zeros((2, 4))
    st = stable_inversion(serial, G, trajectory)
    cl = classical_inversion(serial, G, trajectory)
    assert st.ok and cl.ok
    assert st.method == "stable" and st.info["ivp"] is True
    assert st.info["n_unstable_start"] == 0 and st.info["n_unstable_end"] == 0
    assert st.info["residual"] <= st.info["tol"]
    np.testing.assert_allclose(st.t, cl.t)
    peak = np.abs(cl.u).max(axis=0)
    assert np.all(np.abs(st.u - cl.u).max(axis=0) < 1e-6 * peak)
    qe_peak = np.abs(cl.q[:, 2:]).max()
    assert np.abs(st.q - cl.q).max() < 1e-6 * qe_peak


def test_s2_geometric_gamma_has_no_inverse_on_the_full_path(serial, trajectory, s2):
    """The continuation stalls where H M^-1 B turns singular along the solution: a
    physical limit of this output on this model (not a solver failure), reported as
    ``singular_decoupling`` with the amplitude reached."""
    assert s2.status == "singular_decoupling", s2.message
    assert "Eq. (4)" in s2.message and "stalled" in s2.message
    info = s2.info
    assert 0.01 < info["lambda_reached"] < 0.2
    assert info["continuation_steps"] >= 1
    assert info["decoupling_rcond_min"] < 0.05 * info["decoupling_rcond_rest"]
    assert np.all(np.isnan(s2.u)) and np.all(np.isnan(s2.q))
    # the last converged amplitude really has a bounded inverse: solve it directly
    part = stable_inversion(serial, geometric_gamma(serial),
                            AmplitudeScaled(trajectory, info["lambda_reached"]))
    assert part.ok and part.info["continuation_steps"] == 0, part.message
    # the decoupling matrix of the geometric output is nearly singular already at rest
    q0 = np.r_[trajectory.rest("start"), np.zeros(4)][None]
    d_geo = np.linalg.det(decoupling_matrix(serial, geometric_gamma(serial), q0)[0])
    d_col = np.linalg.det(decoupling_matrix(serial, np.zeros((2, 4)), q0)[0])
    assert 0 < d_geo < 1e-3 * d_col


def test_s2_on_a_short_path_converges_with_pre_and_post_actuation(serial, short, s2_short):
    r = s2_short
    assert r.ok, r.message
    info = r.info
    assert info["n_unstable_start"] == 4 and info["n_stable_end"] == 4
    assert info["residual"] <= info["tol"] and info["mesh_nodes"] <= info["max_nodes"]
    peak = np.abs(r.u).max(axis=0)
    pre, post = r.t < short.t0, r.t > short.tf
    # non-causal: the input acts before the motion starts and after it ends ...
    assert np.abs(r.u[pre, 0]).max() > 1e-3 * peak[0]
    assert np.abs(r.u[post, 0]).max() > 1e-3 * peak[0]
    # ... and decays towards the rest states at the ends of the horizon
    assert np.abs(r.u[0]).max() < 1e-5 * peak.max()
    assert np.abs(r.u[-1]).max() < 1e-5 * peak.max()
    # boundary conditions: x(0) in E^u at the start, x(T) in E^s at the end
    G = r.Gamma
    A0 = zero_dynamics_matrix(serial, G, short.rest("start"))
    AT = zero_dynamics_matrix(serial, G, short.rest("end"))
    W0, WT, _ = boundary_matrices(A0, AT)
    x0 = np.r_[r.q[0, 2:], r.qd[0, 2:]]
    xT = np.r_[r.q[-1, 2:], r.qd[-1, 2:]]
    assert np.linalg.norm(x0) > 0
    assert np.abs(W0 @ x0).max() < 1e-8 * np.linalg.norm(x0)
    assert np.abs(WT @ xT).max() < 1e-8 * max(np.linalg.norm(xT), 1e-30) + 1e-30
    # the output is the desired one (q_r = y_d - Gamma q_e by construction)
    np.testing.assert_allclose(r.q[:, :2] + r.q[:, 2:] @ G.T, r.y, atol=1e-14)
    # bounded internal dynamics and an end-effector error far below S1's
    assert np.abs(r.q[:, 2:]).max() < 1e-3
    e = r.end_effector_error(serial, short)
    assert e.max() < 1e-5


def test_scaled_geometric_gamma_converges_on_the_full_path(serial, trajectory, s2_097):
    r = s2_097
    zd = analyze(serial, r.Gamma, rest_states(serial, trajectory))
    assert zd.verdict == "non_minimum_phase"
    assert r.ok, r.message
    assert r.info["residual"] <= r.info["tol"]
    assert np.all(np.isfinite(r.u))
    e = r.end_effector_error(serial, trajectory)
    assert e.max() < 5e-3


def test_continuation_reaches_the_direct_solution(serial, trajectory, s2_097):
    r = stable_inversion(serial, s2_097.Gamma, trajectory, direct=False)
    assert r.ok, r.message
    steps = [h for h in r.info["continuation"] if "nodes" in h]
    assert r.info["continuation_steps"] == len(steps) >= 3
    lams = [h["lambda"] for h in steps if h["ok"]]
    assert lams == sorted(lams) and lams[-1] == 1.0
    peak = np.abs(s2_097.u).max()
    assert np.abs(r.u - s2_097.u).max() < 1e-6 * peak


def test_failed_solves_say_why(serial, trajectory, short):
    # different splittings at the two ends: 0.95 Gamma_geo has 4 unstable eigenvalues at
    # the start and 2 at the end, an ill-posed BVP
    r = stable_inversion(serial, 0.95 * geometric_gamma(serial), trajectory)
    assert r.status == "failed" and "splitting differs" in r.message
    assert np.all(np.isnan(r.u))
    # a trajectory that is not at rest at the ends of the horizon
    class Moving:
        horizon = trajectory.horizon

        def __call__(self, t):
            y, yd, ydd = trajectory(t)
            return y + 0.01 * np.asarray(t)[:, None], yd + 0.01, ydd

    r = stable_inversion(serial, geometric_gamma(serial), Moving())
    assert r.status == "failed" and "not at rest" in r.message
    # no continuation: the direct solve's failure is reported, not raised
    r = stable_inversion(serial, geometric_gamma(serial), trajectory, continuation=False)
    assert r.status == "failed" and "did not converge" in r.message


@pytest.mark.parametrize("options", [{"modes": 3}, {"reduction": "arm"}])
def test_s2_with_three_modes_and_the_arm_reduction(options):
    spec = resolve("serial-paper", **options)
    system = spec.build()
    tr = KinematicTrajectory.from_spec(spec, system)
    G = geometric_gamma(system)
    assert analyze(system, G, [tr.rest("start"), tr.rest("end")]).verdict == \
        "non_minimum_phase"
    # the geometric Gamma itself: the same loss of relative degree along the path
    r = stable_inversion(system, G, tr)
    assert r.status == "singular_decoupling" and r.info["lambda_reached"] < 0.2
    # on a short path (0.5 %, 1 mm: with 3 modes the singularity is met at 1.2 % of
    # the path already, the geometric output being closer to the tip output whose
    # decoupling matrix vanishes in the continuum limit) it is solved, and accurately
    short = scaled_path(tr, 0.005)
    r = stable_inversion(system, G, short)
    assert r.ok, r.message
    assert r.end_effector_error(system, short).max() < 1e-5
    # 0.97 Gamma_geo on the full path: solved; the simulation reproduces it
    r = stable_inversion(system, 0.97 * G, tr)
    assert r.ok, r.message
    assert r.info["residual"] <= r.info["tol"]
    sim = simulate(system, r, tr)
    assert sim.ok
    e_inv = r.end_effector_error(system, tr).max()
    assert e_inv < 5e-3
    assert abs(sim.max_e_abs - e_inv) < 1e-3 * e_inv


def _max_e_abs(system, G, tr, tol, dt, rtol):
    t = np.linspace(0.0, tr.horizon, int(round(tr.horizon / dt)) + 1)
    inv = stable_inversion(system, G, tr, tol=tol, t_eval=t)
    assert inv.ok, inv.message
    return simulate(system, inv, tr, rtol=rtol).max_e_abs


#: measured relative change of max e_abs under the refinement below (2026-12-15: 8.9e-9
#: on the 1 cm path, 1.9e-10 for S2-0.97; the README's 4e-10 is an earlier run's)
RELATIVE_CHANGE = {"short": 9e-9, "0.97": 2e-10}


@pytest.mark.parametrize("which", ["short", "0.97"])
def test_refinement_changes_max_e_abs_by_less_than_5_percent(serial, trajectory, short,
                                                             which):
    """Halving the BVP tolerance, the u_d grid (spline knots) and the simulation
    tolerance changes S2's simulated max e_abs by about what the README states for
    S2-0.97 (4e-10 relative): measured RELATIVE_CHANGE[which], checked to 10x that."""
    G = geometric_gamma(serial) * (1.0 if which == "short" else 0.97)
    tr = short if which == "short" else trajectory
    coarse = _max_e_abs(serial, G, tr, 1e-6, 1e-3, 1e-8)
    fine = _max_e_abs(serial, G, tr, 5e-7, 5e-4, 5e-9)
    assert abs(fine - coarse) < 10 * RELATIVE_CHANGE[which] * fine, (coarse, fine)
