"""Normal form and classical inversion (relocate.inversion): bad input gets a clear
error, S1 (Gamma = 0) is minimum phase with centimetre end-effector errors, classical
inversion of the non-minimum-phase geometric output diverges and says when."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from relocate.inversion.classical import classical_inversion
from relocate.inversion.normal_form import (
    SingularDecouplingError,
    check_gamma,
    decoupling_matrix,
    inverse_model,
)
from relocate.inversion.stable import stable_inversion
from relocate.kinematics import KinematicTrajectory
from relocate.outputs import geometric_gamma
from relocate.systems import load_spec
from relocate.trajectory import WorkspaceError
from relocate.zero_dynamics import analyze


def singular_gamma(system, q0) -> np.ndarray:
    """A Gamma whose decoupling matrix H M^-1 B (Eq. (4)) is singular at q0.

    With P = M(q0)^-1 and B = [I; 0]: H M^-1 B = P_rr + Gamma P_er. The first row of Gamma
    is chosen as -P_rr[0] (P_er^T P_er)^-1 P_er^T, which makes the first row of the
    decoupling matrix vanish (rank 1); the second row is the geometric one."""
    M = system.mass_matrix(np.atleast_2d(q0))[0]
    P = np.linalg.inv(M)
    n_r = system.n_r
    Prr, Per = P[:n_r, :n_r], P[n_r:, :n_r]
    G = geometric_gamma(system)
    G[0] = -Prr[0] @ np.linalg.solve(Per.T @ Per, Per.T)
    return G


@pytest.fixture(scope="module")
def s1(serial, trajectory):
    """Classical inversion of the collocated output (case S1)."""
    return classical_inversion(serial, np.zeros((serial.n_r, serial.n_e)), trajectory)


def test_gamma_of_the_wrong_shape_is_a_clear_error(serial, trajectory):
    for bad in (np.zeros((2, 3)), np.zeros((3, 4)), np.zeros(4)):
        with pytest.raises(ValueError, match=r"Gamma has shape .* needs \(2, 4\)"):
            check_gamma(serial, bad)
        with pytest.raises(ValueError, match="Gamma has shape"):
            classical_inversion(serial, bad, trajectory)
        with pytest.raises(ValueError, match="Gamma has shape"):
            stable_inversion(serial, bad, trajectory)
    with pytest.raises(ValueError, match="non-finite"):
        check_gamma(serial, np.full((2, 4), np.nan))


def test_singular_decoupling_matrix_is_detected(serial, trajectory):
    y0 = trajectory.rest("start")
    q0 = np.r_[y0, np.zeros(serial.n_e)]
    G = singular_gamma(serial, q0)
    D = decoupling_matrix(serial, G, q0[None])[0]
    s = np.linalg.svd(D, compute_uv=False)
    assert s[-1] < 1e-12 * s[0]  # the construction works: rank 1
    with pytest.raises(SingularDecouplingError, match=r"H M\^-1 B .*singular"):
        inverse_model(serial, G, y0[None], 0 * y0[None], 0 * y0[None],
                      np.zeros((1, serial.n_e)), np.zeros((1, serial.n_e)))
    res = classical_inversion(serial, G, trajectory)
    assert res.status == "singular_decoupling" and "singular" in res.message
    assert np.all(np.isnan(res.u))
    res = stable_inversion(serial, G, trajectory)
    assert res.status == "singular_decoupling" and "Eq. (4)" in res.message
    assert res.method == "stable" and np.all(np.isnan(res.q))


def test_trajectory_leaving_the_workspace_is_a_clear_error(serial_dict):
    data = copy.deepcopy(serial_dict)
    data["trajectory"]["end"] = [0.70, -0.45]  # |r| = 0.83 m > l1 + l2 = 0.6385 m
    spec = load_spec(data)
    system = spec.build()
    # the rigid inverse kinematics runs along the path when the trajectory is built, so
    # the point out of reach is reported there, with its time (inside the motion)
    with pytest.raises(WorkspaceError, match=r"outside the workspace.*") as err:
        KinematicTrajectory.from_spec(spec, system)
    assert 0.2 < err.value.t < 1.2


def test_s1_is_minimum_phase_with_centimetre_errors(serial, trajectory, s1):
    zd = analyze(serial, np.zeros((2, 4)), [trajectory.rest("start"), trajectory.rest("end")])
    assert zd.verdict == "minimum_phase" and zd.margin < 0
    assert s1.ok, s1.message
    e = s1.end_effector_error(serial, trajectory)  # Eq. (20)
    assert 0.01 < e.max() < 0.5  # centimetres (paper Fig. 3: "several cm")
    # the collocated output tracks exactly: q_r = y_d
    np.testing.assert_allclose(s1.q[:, :2], s1.y, atol=1e-14)


def test_inverse_model_reproduces_the_equations_of_motion(serial, s1):
    """u_d of Eq. (8) and qdd_e of Eq. (9) satisfy Eq. (1) at every grid point."""
    G = s1.Gamma
    qedd, u, q, qd = inverse_model(serial, G, s1.y, s1.yd, s1.ydd, s1.qe(serial),
                                   s1.qd[:, 2:])
    qdd = np.concatenate([s1.ydd - qedd @ G.T, qedd], axis=1)
    M, k, g = serial.dynamics(q, qd)
    res = np.einsum("bij,bj->bi", M, qdd) + k - g - u @ serial.input_matrix().T
    assert np.abs(res).max() < 1e-10 * max(1.0, np.abs(u).max())


def test_classical_inversion_of_the_geometric_output_diverges(serial, trajectory):
    G = geometric_gamma(serial)
    zd = analyze(serial, G, [trajectory.rest("start"), trajectory.rest("end")])
    assert zd.verdict == "non_minimum_phase"
    res = classical_inversion(serial, G, trajectory)
    assert res.status == "diverged"
    assert 0.0 < res.t_blowup < trajectory.horizon
    assert "unbounded" in res.message or "stopped" in res.message
