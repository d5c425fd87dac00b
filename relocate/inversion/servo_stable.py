"""Stable inversion of the servo-constraint problem (paper Sec. 6.3): a bounded solution
of the differential part of the index-1 form Eq. (54) on the whole horizon, as a two-point
boundary value problem (scipy's solve_bvp), with the boundary conditions of the
linearized zero dynamics' eigenspaces at both rest configurations (relocate.inversion.bvp,
shared with the stable inversion of the normal form).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_bvp

from ..model.constraints import EVALUATION_ERRORS
from .bvp import BVPAbort, ScaledBVP, boundary_matrices, quasi_static_motion
from .servo import ServoConstraintInversion, ServoResult

__all__ = ["servo_stable_inversion", "BVP_TOL", "BVP_MAX_NODES", "INVERSE_DT"]

#: output grid of the inverse models and the verification (s): the 1 ms grid of Eq. (21)
INVERSE_DT = 1.0e-3
#: collocation tolerance of the servo-constraint BVP (solve_bvp's relative residual of the
#: block-scaled states, as in relocate.inversion.stable)
BVP_TOL = 1.0e-6
#: solve_bvp mesh limit of the servo-constraint BVP
BVP_MAX_NODES = 100_000


class _ScaledSolution:
    """Dense output x(t) = s * z(t) of a solve_bvp solution (``sol(t)`` -> (n, T)), the
    attribute Feedforward.from_inverse reads."""

    def __init__(self, bvp, scale):
        self.bvp = bvp
        self.scale = np.asarray(scale, float)

    def sol(self, t):
        return self.bvp.sol(np.asarray(t, float)) * self.scale[:, None]


class _ServoProblem(ScaledBVP):
    """The scaled BVP of the differential part of Eq. (54): x' = [qd_e, qdd_e] with the
    driven coordinates solved from xi(q, t) = 0 at every node."""

    def __init__(self, inv: ServoConstraintInversion, W0, WT, scale):
        super().__init__(W0, WT, scale)
        self.inv = inv

    def rhs(self, t, X):
        st = self.inv.evaluate(t, X)
        return np.concatenate([X[:, self.inv.n_i:], st.qdd[:, self.inv.internal]], axis=1)


def _unsolved(inv: ServoConstraintInversion, t_eval, message, info) -> ServoResult:
    """A ServoResult without a solution (NaN states), status ``failed``."""
    nT, f = len(t_eval), inv.tree.f
    full = np.full
    return ServoResult(
        t_eval, full((nT, f), np.nan), full((nT, f), np.nan), full((nT, f), np.nan),
        full((nT, inv.output.m), np.nan), full((nT, inv.system.n_c), np.nan),
        inv.trajectory(t_eval)[0], inv.trajectory.end_effector(t_eval),
        full((nT, 2), np.nan), full(nT, np.inf), full(nT, np.nan), full(nT, np.nan),
        full(nT, np.nan), np.asarray(inv.weights).copy(), "failed", message, None, info)


def servo_stable_inversion(inv: ServoConstraintInversion, A0, AT, *, t_eval=None,
                           tol: float = BVP_TOL, mesh_dt: float = INVERSE_DT,
                           max_nodes: int = BVP_MAX_NODES) -> ServoResult:
    """Stable inversion of the servo-constraint problem (paper Sec. 6.3): a bounded
    solution of the differential part of Eq. (54) on [0, horizon] by solve_bvp.

    The internal states x = [q_e, qd_e] are the unknowns of the BVP; at every collocation
    node the driven coordinates (s1, s2, alpha, beta) are solved algebraically from
    xi(q, t) = 0 (Newton, tolerance 1e-12 m), so the servo- and loop-closing constraints
    hold on position (and velocity) level along the whole solution, in particular at both
    ends of the horizon (Sec. 6.3: "the constraint equations on position level at t0 and
    tf"). This is the paper's first candidate representation (the internal dynamics with
    a root search per time), the one that avoids the drift of Eq. (50), (53).

    Boundary conditions: x(0) in the unstable eigenspace E^u_0 and x(T) in the stable
    eigenspace E^s_f of the linearized zero dynamics ``A0``, ``AT`` at the start and end
    rest configurations (servo_zero_dynamics_matrix), as real left Schur bases
    (relocate.inversion.bvp.boundary_matrices, shared with the serial stable
    inversion). States are block-scaled by the quasi-static elastic response, as in
    relocate.inversion.stable, so ``tol`` is a relative accuracy of the elastic motion,
    and that response q_e = -A21^-1 b(t) (with its time derivative,
    relocate.inversion.bvp.quasi_static_motion) is the initial guess:
    from a zero guess the first Newton iterates leave the bounded region once the stiff
    zero-dynamics eigenvalues are far beyond the mesh (14 long-arm shape functions,
    eigenvalues to ~-8e4 1/s on the 1 ms mesh), and the guess also saves iterations for the
    default 6 (4.3 s instead of 6.7 s for P4's inverse).

    Parameters
    ----------
    inv : the servo-constraint inverse model (trajectory at rest at 0 and horizon)
    A0, AT : (2 n_i, 2 n_i) zero-dynamics matrices at the start and end
    t_eval : output times (default: ``mesh_dt`` grid)
    tol : solve_bvp tolerance (default BVP_TOL = 1e-6); bc_tol the same
    mesh_dt : spacing of the initial mesh (s)
    max_nodes : solve_bvp mesh limit

    Returns
    -------
    ServoResult with dense output (``sol.sol(t)``) for Feedforward.from_inverse; status
    ``failed`` with the reason (no dichotomy, different splittings, solver failure, an
    iterate where Eq. (54) cannot be evaluated). ``info`` holds tol, residual, bc
    residual, nodes, iterations, the eigenvalue counts, scale, seconds and
    ``residual_ends`` (max |xi| at t = 0 and t = horizon).
    """
    t_start = time.perf_counter()
    T = float(inv.trajectory.horizon)
    mesh = np.linspace(0.0, T, int(round(T / mesh_dt)) + 1)
    t_eval = mesh if t_eval is None else np.asarray(t_eval, float)
    ni = inv.n_i
    n = 2 * ni
    info: dict = {"tol": tol, "max_nodes": max_nodes, "mesh_dt": mesh_dt}

    def failed(message):
        info["seconds"] = time.perf_counter() - t_start
        return _unsolved(inv, t_eval, message, info)

    try:
        W0, WT, counts = boundary_matrices(np.asarray(A0), np.asarray(AT))
    except ValueError as exc:
        return failed(str(exc))
    info.update({k: (v if not isinstance(v, np.ndarray) else
                     [[float(z.real), float(z.imag)] for z in v]) for k, v in counts.items()})
    if W0.shape[0] + WT.shape[0] != n:
        return failed(f"the stable/unstable splitting differs between the ends "
                      f"({counts['n_unstable_start']} unstable eigenvalues at the start, "
                      f"{counts['n_unstable_end']} at the end): the BVP is not well posed")
    # block scales from the quasi-static elastic response q_e = -A21^-1 b(t)
    try:
        b = _ServoProblem(inv, W0, WT, np.ones(n)).rhs(mesh, np.zeros((mesh.size, n)))[:, ni:]
    except EVALUATION_ERRORS as exc:
        return failed(f"Eq. (54) cannot be evaluated along the trajectory at q_e = 0: {exc}")
    x_qs, s_qe, s_qed = quasi_static_motion(b, np.asarray(A0), mesh)
    s = np.concatenate([np.full(ni, s_qe), np.full(ni, s_qed)])
    info["scale"] = [s_qe, s_qed]
    prob = _ServoProblem(inv, W0, WT, s)
    try:
        with np.errstate(all="ignore"):
            sol = solve_bvp(prob.fun, prob.bc, mesh, (x_qs / s).T, fun_jac=prob.fun_jac,
                            bc_jac=prob.bc_jac, tol=tol, bc_tol=tol, max_nodes=max_nodes)
    except BVPAbort as exc:
        return failed(f"solve_bvp: {exc}")
    info.update(nfev=prob.nfev, nodes=int(sol.x.size), niter=int(sol.niter),
                residual=float(np.max(sol.rms_residuals)) if sol.rms_residuals.size else 0.0,
                bc_residual=float(np.abs(prob.bc(sol.y[:, 0], sol.y[:, -1])).max(initial=0.0)))
    if sol.status != 0 or not np.all(np.isfinite(sol.y)):
        return failed(f"solve_bvp did not converge: {sol.message}")
    dense = _ScaledSolution(sol, s)
    try:
        res = inv.along(t_eval, dense.sol(t_eval).T)
        ends = inv.along(np.array([0.0, T]), dense.sol(np.array([0.0, T])).T)
    except EVALUATION_ERRORS as exc:
        return failed(f"the BVP solution cannot be evaluated on the output grid: {exc}")
    res.sol = dense
    info["residual_ends"] = float(ends.residual_position.max())
    info["seconds"] = time.perf_counter() - t_start
    res.info.update(info)
    return res
