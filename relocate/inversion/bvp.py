"""Tools that both stable inversions share (paper Sec. 2.2 and 6.3): the boundary
conditions of the two-point BVP from the eigenspaces of the linearized zero dynamics at
the two rest configurations, the quasi-static elastic motion that scales the states and
starts the iteration, the amplitude homotopy of a trajectory, and solve_bvp's batched
forward-difference Jacobian.

Boundary conditions. A real Schur basis of the *left* invariant subspaces keeps complex
eigenvalue pairs real: with ``Z_s`` the first n_s Schur vectors of A_0^T ordered with the
stable eigenvalues first, ``x(0)`` lies in E^u_0 exactly when ``Z_s^T x(0) = 0`` (the left
stable invariant subspace is the orthogonal complement of the right unstable one);
likewise ``Z_u^T x(T) = 0`` with the left unstable Schur vectors of A_T puts x(T) in
E^s_f. These are n_s(A_0) + n_u(A_T) conditions; the problem is well posed when that
equals 2 f_e (the same splitting at both ends), which is checked. For a minimum-phase
output (n_u = 0 at both ends) the conditions are x(0) = 0: the BVP is the initial value
problem of classical inversion, solved by the same collocation.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..model.constraints import EVALUATION_ERRORS
from .linearization import MARGINAL_TOL

__all__ = ["AmplitudeScaled", "BVPAbort", "ScaledBVP", "boundary_matrices", "quasi_static_motion",
           "fd_jacobian", "jsonable_info", "FD_STEP", "Z_BOUND"]

#: relative forward-difference step of the batched Jacobians (scaled states are O(1))
FD_STEP = 1e-7
#: |z| (scaled state) beyond which a Newton iterate counts as diverged
Z_BOUND = 1e4


class BVPAbort(Exception):
    """A Newton iterate of solve_bvp left the region where the internal dynamics can be
    evaluated (unbounded, non-finite, or a model that cannot be evaluated there)."""


def check_iterate(Z):
    """Raise BVPAbort for a non-finite iterate or one beyond Z_BOUND (scaled states)."""
    if not np.all(np.isfinite(Z)) or np.abs(Z).max(initial=0.0) > Z_BOUND:
        raise BVPAbort("a Newton iterate left the bounded region")


def fd_jacobian(F, t, z, step: float = FD_STEP):
    """solve_bvp's ``fun_jac`` by forward differences: ``F(t_rows, Z_rows)`` is called
    once for all N nodes times all n + 1 perturbations (rows (N (n + 1), n)).

    Returns dF_i / dz_j as (n, n, N), solve_bvp's layout."""
    n, N = z.shape
    h = step * np.maximum(1.0, np.abs(z))  # (n, N)
    Z = np.repeat(z.T[:, None, :], n + 1, axis=1)  # (N, n + 1, n)
    idx = np.arange(n)
    Z[:, 1 + idx, idx] += h.T
    Fv = F(np.repeat(t, n + 1), Z.reshape(-1, n)).reshape(N, n + 1, n)
    J = (Fv[:, 1:, :] - Fv[:, :1, :]) / h.T[:, :, None]  # (N, j, i)
    return J.transpose(2, 1, 0)


class AmplitudeScaled:
    """The trajectory with its excursion scaled by ``lam``:
    ``y_lam(t) = y(0) + lam (y(t) - y(0))`` with derivatives ``lam yd``, ``lam ydd``.

    ``lam = 1`` is the trajectory itself (returned values are identical)."""

    def __init__(self, trajectory, lam: float):
        self.trajectory = trajectory
        self.lam = float(lam)
        self.horizon = trajectory.horizon
        self._y0 = trajectory(np.array([0.0]))[0][0]

    def __call__(self, t):
        y, yd, ydd = self.trajectory(t)
        if self.lam == 1.0:
            return y, yd, ydd
        return self._y0 + self.lam * (y - self._y0), self.lam * yd, self.lam * ydd


def boundary_matrices(A0: np.ndarray, AT: np.ndarray, tol: float = MARGINAL_TOL):
    """Real boundary-condition matrices of the stable-inversion BVP.

    Parameters
    ----------
    A0, AT : (n, n) linearized internal dynamics (zero-dynamics matrices, Eq. (18)) at the
        start and end equilibria
    tol : eigenvalues with |Re| <= tol (1 + spectral radius) count as on the imaginary axis

    Returns
    -------
    W0 : (n_s(A0), n) rows with ``W0 x(0) = 0`` <=> x(0) in the unstable eigenspace E^u_0
    WT : (n_u(AT), n) rows with ``WT x(T) = 0`` <=> x(T) in the stable eigenspace E^s_f
    counts : dict with n_unstable / n_stable at both ends and the eigenvalues

    Raises
    ------
    ValueError when an eigenvalue lies on the imaginary axis (no exponential dichotomy).
    """
    out = {}
    for name, A in (("start", A0), ("end", AT)):
        ev = np.linalg.eigvals(A)
        lim = tol * (1.0 + np.abs(ev).max())
        if np.any(np.abs(ev.real) <= lim):
            raise ValueError(f"the linearized internal dynamics at the {name} equilibrium "
                             "have an eigenvalue on the imaginary axis: no stable/unstable "
                             "splitting, stable inversion is not defined")
        out[name] = ev
    # left stable Schur vectors of A0 (Schur form of A0^T, stable block first)
    _, Z0, ns0 = scipy.linalg.schur(A0.T, output="real", sort="lhp")
    _, ZT, nuT = scipy.linalg.schur(AT.T, output="real", sort="rhp")
    W0 = Z0[:, :ns0].T
    WT = ZT[:, :nuT].T
    counts = {
        "n_unstable_start": int(np.sum(out["start"].real > 0)),
        "n_stable_start": int(ns0),
        "n_unstable_end": int(nuT),
        "n_stable_end": int(np.sum(out["end"].real < 0)),
        "eigenvalues_start": out["start"],
        "eigenvalues_end": out["end"],
    }
    return W0, WT, counts


def quasi_static_motion(b, A0, t):
    """The quasi-static elastic motion of internal dynamics x' = [qd_e, A21 q_e + ... + b(t)]:
    q_e = -A21^-1 b(t), with b (T, n_e) the elastic accelerations forced at q_e = 0 along
    the trajectory at times t (T,) and A21 the stiffness block of the zero-dynamics matrix
    A0 (2 n_e, 2 n_e) at the start.

    Returns ``(x_s, s_qe, s_qed)``: x_s = [q_e, qd_e] (T, 2 n_e), the starting guess of
    both stable inversions' BVPs (relocate.inversion.stable and
    relocate.inversion.servo_stable; the bounded solution's stiff part follows it), and its
    largest |q_e|, |qd_e|, their block scales. Zero motion and scales 1 for a trajectory
    at rest or where it cannot be computed.
    """
    n_e = b.shape[1]
    try:
        qs = -np.linalg.solve(A0[n_e:, :n_e], b.T).T
    except np.linalg.LinAlgError:
        qs = np.full_like(b, np.nan)
    if not np.all(np.isfinite(qs)):
        return np.zeros((t.size, 2 * n_e)), 1.0, 1.0
    qsd = np.gradient(qs, t, axis=0)
    s_qe, s_qed = float(np.abs(qs).max()), float(np.abs(qsd).max())
    if not (s_qe > 0 and s_qed > 0):
        return np.zeros((t.size, 2 * n_e)), 1.0, 1.0
    return np.concatenate([qs, qsd], axis=1), s_qe, s_qed


def jsonable_info(info: dict) -> dict:
    """Solver info with numpy arrays and scalars turned into lists and floats (complex
    values as [re, im] pairs)."""
    out = {}
    for k, v in info.items():
        if isinstance(v, np.ndarray):
            v = ([[float(z.real), float(z.imag)] for z in v] if np.iscomplexobj(v)
                 else v.tolist())
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


class ScaledBVP:
    """solve_bvp's ``fun``, ``fun_jac``, ``bc``, ``bc_jac`` for internal dynamics
    x' = rhs(t, x) in block-scaled states z = x / s, with the boundary conditions
    ``W0 x(0) = 0``, ``WT x(T) = 0`` (boundary_matrices). Subclasses define ``rhs(t, X)``
    for rows X (N, n) at times t (N,); an iterate that leaves the bounded region, a model
    that cannot be evaluated or a non-finite right-hand side aborts the solve
    (BVPAbort, with ``nonfinite`` as the reason for the last)."""

    nonfinite = "non-finite right-hand side at a Newton iterate"

    def __init__(self, W0, WT, scale):
        n = scale.size
        self.s = scale
        self.W0s = W0 * scale[None, :]  # conditions on z = x / s
        self.WTs = WT * scale[None, :]
        k0 = W0.shape[0]
        self.Ja = np.vstack([self.W0s, np.zeros((n - k0, n))])
        self.Jb = np.vstack([np.zeros((k0, n)), self.WTs])
        self.nfev = 0

    def rhs(self, t, X):  # pragma: no cover - abstract
        raise NotImplementedError

    def F(self, t, Z):
        """Scaled right-hand side for states Z (N, n) at times t (N,)."""
        check_iterate(Z)
        try:
            out = self.rhs(t, Z * self.s) / self.s
        except EVALUATION_ERRORS as exc:
            raise BVPAbort(f"the internal dynamics cannot be evaluated at a Newton iterate: "
                           f"{exc}") from exc
        if not np.all(np.isfinite(out)):
            raise BVPAbort(self.nonfinite)
        self.nfev += Z.shape[0]
        return out

    def fun(self, t, z):
        return self.F(t, z.T).T

    def fun_jac(self, t, z):
        """Forward differences, all nodes and all perturbations in one batched call."""
        return fd_jacobian(self.F, t, z)

    def bc(self, za, zb):
        return np.concatenate([self.W0s @ za, self.WTs @ zb])

    def bc_jac(self, za, zb):
        return self.Ja, self.Jb
