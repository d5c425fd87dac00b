"""Stable inversion: bounded solutions of the internal dynamics Eq. (9) as a two-point
boundary value problem (paper Sec. 2.2, "Stable Inversion"; Devasia, Chen, Paden 1996).

The internal state ``x = [q_e, qd_e]`` obeys x' = F(t, x) (Eq. (9), driven by y_d). On the
analysis horizon [0, T] (pre-actuation before t0, post-actuation after tf, the output at
rest outside [t0, tf]) the bounded solution starts in the unstable eigenspace E^u_0 of the
linearized internal dynamics at the start equilibrium and ends in the stable eigenspace
E^s_f at the end equilibrium. These are the local approximations of the unstable and
stable manifolds W^u_0, W^s_f; with the output at rest at both ends, the linearization is
the zero-dynamics matrix A(p) of Eq. (18) (relocate.inversion.linearization), the equilibria are
q_e = 0 (no in-plane gravity).

Boundary conditions. A real Schur basis of the *left* invariant subspaces keeps complex
eigenvalue pairs real: with ``Z_s`` the first n_s Schur vectors of A_0^T ordered with the
stable eigenvalues first, ``x(0)`` lies in E^u_0 exactly when ``Z_s^T x(0) = 0`` (the left
stable invariant subspace is the orthogonal complement of the right unstable one);
likewise ``Z_u^T x(T) = 0`` with the left unstable Schur vectors of A_T puts x(T) in
E^s_f. These are n_s(A_0) + n_u(A_T) conditions; the problem is well posed when that
equals 2 f_e (the same splitting at both ends), which is checked. For a minimum-phase
output (n_u = 0 at both ends) the conditions are x(0) = 0: the BVP is the initial value
problem of classical inversion, solved by the same collocation.

Solver. ``scipy.integrate.solve_bvp`` (4th-order Lobatto IIIA collocation with residual
control) with

- a vectorised right-hand side: one ``inverse_model`` call for all mesh nodes;
- a batched forward-difference Jacobian: one ``inverse_model`` call for all nodes times
  all 2 f_e + 1 perturbations (no Python loop over nodes or components);
- the constant boundary Jacobians;
- block-scaled states ``z = x / s`` (s = the quasi-static amplitudes of q_e and qd_e),
  so that ``tol``, which bounds the collocation residual relative to ``1 + |z'|``, is a
  relative accuracy of the elastic motion rather than an absolute one in mixed units.

The direct solve starts from the quasi-static motion (``quasi_static_motion``, also the
servo BVP's starting guess in relocate.parallel_cases) and, where that fails, from
q_e = 0. Measured: case P3 with 14 long-arm shape functions converges from either, in
38 s from the quasi-static guess (2930 nodes) against 120 s from zero (11277 nodes); the
geometric serial output on part of its path (S2 up to the amplitude where its
continuation stalls) converges only from zero.

Continuation. When the direct solve fails, the trajectory amplitude is continued,
``y_lam(t) = y(0) + lam (y(t) - y(0))`` from small ``lam`` to 1, each step starting from
the previous solution scaled by the amplitude ratio (the first-order predictor: for small
amplitude the solution is linear in lam). This homotopy was chosen over a homotopy of
Gamma from a minimum-phase output because the boundary conditions depend on the
splitting of the eigenvalues, which changes (eigenvalues cross the imaginary axis) on any
path from a minimum-phase Gamma to a non-minimum-phase one, so that the intermediate
problems change type; along the amplitude path Gamma and hence the splitting stay fixed
(the rest configurations move, which is checked at every step), and lam -> 0 is the
trivial solution x = 0.

Why a solve can fail for a physical reason: the internal dynamics Eq. (9) need the
decoupling matrix H M^-1 B (Eq. (4)) to stay regular along the solution; when the
bounded solution drives q_e onto a configuration where it is singular, there is no
inverse with relative degree {2, ..., 2} beyond that amplitude. The continuation then
stalls, and the result says so (status ``singular_decoupling``) with the amplitude reached
and the smallest decoupling singular value met along the last converged solution.

This is what happens for the serial preset's geometric Gamma (case S2): that output
approximates the end-effector, whose instantaneous response to the joint torques vanishes
in the continuum limit of the arms, and det(H M^-1 B) at rest is 8.7e-5 of the collocated
output's (1.7e-5 with 3 shape functions per part); it depends on q_e strongly enough
(through the attachment of arm 2 to the deformed tip of arm 1) that it changes sign along
the bounded solution once the path exceeds 6.8 % of its length (1.2 % with 3 shape
functions, 8.8 % with the arm reduction). On shorter paths, or for 0.97 Gamma_geo on the
full path, the BVP is solved directly. The paper's bvp5c failure for Eq. (22), cured by
perturbing Gamma_21 and Gamma_22, fits the same picture.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg
from scipy.integrate import solve_bvp

from .classical import InversionResult, evaluate_inverse_model
from .linearization import MARGINAL_TOL, zero_dynamics_matrix
from .normal_form import (
    SingularDecouplingError,
    check_gamma,
    coordinates_from_output,
    decoupling_matrix,
    inverse_model,
)

__all__ = [
    "stable_inversion",
    "boundary_matrices",
    "quasi_static_motion",
    "AmplitudeScaled",
    "decoupling_rcond",
    "STABLE_TOL",
    "MAX_NODES",
    "GRID_DT",
]

#: default collocation tolerance of solve_bvp (relative residual of the scaled states)
STABLE_TOL = 1e-6
#: default mesh limit of solve_bvp (its own default of 1000 is far too small here)
MAX_NODES = 100_000
#: default spacing of the initial mesh and of the output grid (s)
GRID_DT = 1e-3
#: mesh limit and collocation tolerance of intermediate continuation steps
_CONT_MAX_NODES = 10_000
_CONT_TOL = 1e-4
#: |z| (scaled state) beyond which a Newton iterate counts as diverged
_Z_BOUND = 1e4
#: relative forward-difference step of the batched Jacobian (scaled states are O(1))
_FD_STEP = 1e-7
#: reciprocal condition number sigma_min / sigma_max of the decoupling matrix below which
#: it counts as numerically singular in the diagnosis of a stalled continuation
_SINGULAR_RCOND = 1e-4


class _Abort(Exception):
    """A Newton iterate of solve_bvp left the region where Eq. (9) is defined."""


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


def decoupling_rcond(system, Gamma, trajectory, t, qe) -> np.ndarray:
    """sigma_min / sigma_max of the decoupling matrix H M^-1 B (Eq. (4)) along a solution
    (T,); 0 where it is singular."""
    y, yd, _ = trajectory(t)
    q, _ = coordinates_from_output(Gamma, y, yd, qe, np.zeros_like(qe))
    s = np.linalg.svd(decoupling_matrix(system, Gamma, q), compute_uv=False)
    return s[:, -1] / s[:, 0]


def quasi_static_motion(b, A0, t):
    """The quasi-static elastic motion of internal dynamics x' = [qd_e, A21 q_e + ... + b(t)]:
    q_e = -A21^-1 b(t), with b (T, n_e) the elastic accelerations forced at q_e = 0 along
    the trajectory at times t (T,) and A21 the stiffness block of the zero-dynamics matrix
    A0 (2 n_e, 2 n_e) at the start.

    Returns ``(x_s, s_qe, s_qed)``: x_s = [q_e, qd_e] (T, 2 n_e), the starting guess of
    both stable inversions' BVPs (this module's and the servo BVP of
    relocate.parallel_cases; the bounded solution's stiff part follows it), and its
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


class _Problem:
    """The scaled BVP for one amplitude: fun, fun_jac, bc, bc_jac for solve_bvp."""

    def __init__(self, system, G, trajectory, W0, WT, scale):
        self.system, self.G, self.trajectory = system, G, trajectory
        self.n_e = system.n_e
        self.n = 2 * self.n_e
        self.s = scale  # (n,)
        n = self.n
        self.W0s = W0 * scale[None, :]  # conditions on z = x / s
        self.WTs = WT * scale[None, :]
        k0 = W0.shape[0]
        self.Ja = np.vstack([self.W0s, np.zeros((n - k0, n))])
        self.Jb = np.vstack([np.zeros((k0, n)), self.WTs])
        self.nfev = 0

    def _F(self, y, yd, ydd, Z):
        """Scaled right-hand side for states Z (N, n) with output rows (N, m)."""
        if not np.all(np.isfinite(Z)) or np.abs(Z).max(initial=0.0) > _Z_BOUND:
            raise _Abort("a Newton iterate left the bounded region")
        X = Z * self.s
        ne = self.n_e
        qedd, *_ = inverse_model(self.system, self.G, y, yd, ydd, X[:, :ne], X[:, ne:],
                                 check="mask")
        out = np.concatenate([X[:, ne:], qedd], axis=1) / self.s
        if not np.all(np.isfinite(out)):
            raise _Abort("the decoupling matrix is singular at a Newton iterate")
        self.nfev += Z.shape[0]
        return out

    def fun(self, t, z):
        y, yd, ydd = self.trajectory(t)
        return self._F(y, yd, ydd, z.T).T

    def fun_jac(self, t, z):
        """Forward differences, all nodes and all perturbations in one batched call."""
        n, N = self.n, t.size
        y, yd, ydd = self.trajectory(t)
        h = _FD_STEP * np.maximum(1.0, np.abs(z))  # (n, N)
        Z = np.repeat(z.T[:, None, :], n + 1, axis=1)  # (N, n+1, n)
        idx = np.arange(n)
        Z[:, 1 + idx, idx] += h.T
        y, yd, ydd = (np.repeat(a, n + 1, axis=0) for a in (y, yd, ydd))
        Fv = self._F(y, yd, ydd, Z.reshape(-1, n)).reshape(N, n + 1, n)
        J = (Fv[:, 1:, :] - Fv[:, :1, :]) / h.T[:, :, None]  # (N, j, i) = dF_i / dz_j
        return J.transpose(2, 1, 0)

    def bc(self, za, zb):
        return np.concatenate([self.W0s @ za, self.WTs @ zb])

    def bc_jac(self, za, zb):
        return self.Ja, self.Jb


def _failed(system, G, trajectory, t, status, message, info) -> InversionResult:
    nT = len(t)
    y, yd, ydd = trajectory(t)
    return InversionResult(
        np.asarray(t), np.full((nT, system.f), np.nan), np.full((nT, system.f), np.nan),
        np.full((nT, system.n_r), np.nan), y, yd, ydd, G, "stable", status=status,
        message=message, info=info)


def _jsonable(info: dict) -> dict:
    out = {}
    for k, v in info.items():
        if isinstance(v, np.ndarray):
            v = ([[float(z.real), float(z.imag)] for z in v] if np.iscomplexobj(v)
                 else v.tolist())
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


def stable_inversion(system, Gamma, trajectory, *, tol: float = STABLE_TOL,
                     bc_tol: float | None = None, t_eval=None, mesh_dt: float = GRID_DT,
                     max_nodes: int = MAX_NODES, direct: bool = True,
                     continuation: bool = True,
                     first_step: float = 1.0 / 128, min_step: float = 1e-3,
                     max_attempts: int = 30) -> InversionResult:
    """Stable inversion along ``trajectory`` on [0, horizon] (paper Sec. 2.2).

    Parameters
    ----------
    system : the multibody model (FlexibleMultibodySystem)
    Gamma : (m, f_e) output matrix of y = q_r + Gamma q_e (Eq. (6))
    trajectory : OutputTrajectory (callable t -> y, yd, ydd each (T, m); ``horizon``),
        at rest at t = 0 and t = horizon
    tol : solve_bvp tolerance on the collocation residual of the scaled states z = x / s,
        relative to 1 + |z'| (default 1e-6)
    bc_tol : tolerance on the boundary residuals (default: ``tol``)
    t_eval : output times (default: ``mesh_dt`` grid on the horizon)
    mesh_dt : spacing of the initial uniform mesh (s, default 1 ms); solve_bvp refines it
    max_nodes : mesh limit of the final solve (default 100000)
    direct : first try the full trajectory, from the quasi-static motion and then from
        q_e = 0 (False: start with continuation)
    continuation : continue the trajectory amplitude when the direct solve fails; the
        amplitude step doubles after a converged step and halves after a failed one or
        when the first-order predictor crosses a singular decoupling matrix
    first_step, min_step : first and smallest amplitude step of the continuation
    max_attempts : limit on solve_bvp calls (direct and continuation)

    Returns
    -------
    InversionResult with ``method = "stable"``. ``status`` is ``ok``; ``singular_decoupling``
    when Eq. (4) is singular at the start or becomes singular along the solution (the
    continuation stalls there); or ``failed`` with the reason (no eigenvalue splitting,
    different splittings at the two ends, trajectory not at rest at the ends, solver
    failure). ``info`` holds ``tol``, ``bc_tol``, ``residual`` (max of solve_bvp's
    rms_residuals), ``bc_residual``, ``mesh_nodes``, ``max_nodes``, ``niter``,
    ``continuation_steps`` (solve_bvp calls of the continuation, 0 when the direct solve
    converged), ``solves`` (all solve_bvp calls), ``continuation`` (amplitude, outcome,
    nodes, residual, tolerance, time of every attempt), ``lambda_reached``, the
    eigenvalue counts and eigenvalues at both ends, ``scale`` (s_qe, s_qed) and
    ``seconds``; after a stalled continuation also the decoupling matrix's reciprocal
    condition number sigma_min/sigma_max at rest and its minimum along the last converged
    solution (``decoupling_rcond_rest``, ``decoupling_rcond_min``, ``decoupling_t_min``).

    Raises
    ------
    ValueError for a Gamma of the wrong shape; WorkspaceError (a ValueError) when the
    trajectory leaves the workspace.
    """
    t_start = time.perf_counter()
    G = check_gamma(system, Gamma)
    if G.ndim != 2:
        raise ValueError("stable_inversion takes one Gamma (m, f_e), not a batch")
    T = float(trajectory.horizon)
    n_grid = int(round(T / mesh_dt)) + 1
    mesh = np.linspace(0.0, T, n_grid)
    t_eval = mesh if t_eval is None else np.asarray(t_eval, float)
    trajectory(t_eval)  # raises WorkspaceError before any work
    n_e, n = system.n_e, 2 * system.n_e
    bc_tol = tol if bc_tol is None else bc_tol
    info: dict = {"tol": tol, "bc_tol": bc_tol, "max_nodes": max_nodes, "mesh_dt": mesh_dt}

    def done(status, message, **extra):
        info.update(extra, seconds=time.perf_counter() - t_start)
        return _failed(system, G, trajectory, t_eval, status, message, _jsonable(info))

    ends = trajectory(np.array([0.0, T]))
    if np.abs(ends[1]).max() > 1e-9 or np.abs(ends[2]).max() > 1e-9:
        return done("failed", "the trajectory is not at rest at t = 0 and t = horizon: "
                    "stable inversion needs rest (pre- and post-actuation phases)")
    z0 = np.zeros((2, n_e))
    try:
        inverse_model(system, G, ends[0], ends[1], ends[2], z0, z0)
    except SingularDecouplingError as exc:
        return done("singular_decoupling", str(exc))

    def setup(lam):
        tr = AmplitudeScaled(trajectory, lam)
        y_end = tr(np.array([T]))[0][0]
        A0 = zero_dynamics_matrix(system, G, ends[0][0])
        AT = zero_dynamics_matrix(system, G, y_end)
        W0, WT, counts = boundary_matrices(A0, AT)
        return tr, A0, W0, WT, counts

    try:
        tr1, A0, W0, WT, counts = setup(1.0)
    except ValueError as exc:
        return done("failed", str(exc))
    info.update(counts)
    if W0.shape[0] + WT.shape[0] != n:
        return done("failed", (
            f"the stable/unstable splitting differs between the ends: {counts['n_unstable_start']} "
            f"unstable eigenvalues at the start, {counts['n_unstable_end']} at the end, giving "
            f"{W0.shape[0] + WT.shape[0]} boundary conditions for {n} states; the two-point "
            "BVP of stable inversion is not well posed"))
    y, yd, ydd = tr1(mesh)
    z = np.zeros((mesh.size, n_e))
    b, *_ = inverse_model(system, G, y, yd, ydd, z, z, check="mask")
    x_qs, s_qe, s_qed = quasi_static_motion(b, A0, mesh)
    scale = np.concatenate([np.full(n_e, s_qe), np.full(n_e, s_qed)])
    info["scale"] = [s_qe, s_qed]
    info["ivp"] = counts["n_unstable_start"] == 0 and counts["n_unstable_end"] == 0

    history: list[dict] = []
    n_solves = [0]

    def attempt(lam, x_mesh, z_guess, tol_, max_nodes_):
        n_solves[0] += 1
        try:
            tr, _, W0_, WT_, _ = setup(lam) if lam != 1.0 else (tr1, A0, W0, WT, counts)
        except ValueError as exc:
            history.append({"lambda": lam, "ok": False, "reason": str(exc)})
            return None, tr1
        if W0_.shape != W0.shape or WT_.shape != WT.shape:
            history.append({"lambda": lam, "ok": False,
                            "reason": "eigenvalue splitting changes along the amplitude"})
            return None, tr
        prob = _Problem(system, G, tr, W0_, WT_, scale)
        t_att = time.perf_counter()
        try:
            with np.errstate(all="ignore"):
                sol = solve_bvp(prob.fun, prob.bc, x_mesh, z_guess, fun_jac=prob.fun_jac,
                                bc_jac=prob.bc_jac, tol=tol_, bc_tol=min(bc_tol, tol_),
                                max_nodes=max_nodes_)
        except _Abort as exc:
            history.append({"lambda": lam, "ok": False, "reason": str(exc),
                            "seconds": time.perf_counter() - t_att})
            return None, tr
        except (ValueError, np.linalg.LinAlgError) as exc:
            history.append({"lambda": lam, "ok": False, "reason": f"solver error: {exc}"})
            return None, tr
        ok = sol.status == 0 and np.all(np.isfinite(sol.y))
        entry = {"lambda": lam, "ok": bool(ok), "nodes": int(sol.x.size),
                 "residual": float(np.max(sol.rms_residuals)) if sol.rms_residuals.size
                 else 0.0, "tol": tol_, "niter": int(sol.niter),
                 "seconds": time.perf_counter() - t_att}
        if not ok:
            entry["reason"] = sol.message
        history.append(entry)
        return (sol if ok else None), tr

    zeros = np.zeros((n, mesh.size))
    guesses = [(x_qs / scale).T, zeros] if np.any(x_qs) else [zeros]
    sol, n_direct = None, 0
    for guess in guesses if direct else []:
        sol = attempt(1.0, mesh, guess, tol, max_nodes)[0]
        n_direct += 1
        if sol is not None:
            break
    lam_ok, sol_ok = 0.0, None
    if sol is None and continuation:
        x_prev, z_prev = mesh, zeros
        step = first_step
        while lam_ok < 1.0 and step >= min_step and n_solves[0] < max_attempts:
            lam = min(1.0, lam_ok + step)
            final = lam == 1.0
            guess = z_prev * (lam / lam_ok) if lam_ok > 0 else z_prev
            if lam_ok > 0 and _crosses_singular(system, G, AmplitudeScaled(trajectory, lam),
                                                x_prev, (guess * scale[:, None])[:n_e].T):
                # the first-order predictor meets det(H M^-1 B) = 0: a smaller step
                history.append({"lambda": lam, "ok": False, "reason": "the predicted "
                                "solution crosses a singular decoupling matrix"})
                step *= 0.5
                continue
            s, tr_lam = attempt(lam, x_prev, guess, tol if final else max(tol, _CONT_TOL),
                                max_nodes if final else min(max_nodes, _CONT_MAX_NODES))
            if s is not None:
                lam_ok, x_prev, z_prev, sol_ok = lam, s.x, s.y, (s, tr_lam)
                step = min(2.0 * step, 1.0)
                if final:
                    sol = s
            else:
                step *= 0.5
    info["continuation"] = history
    info["solves"] = n_solves[0]
    info["continuation_steps"] = n_solves[0] - n_direct
    if sol is None:
        reached = lam_ok
        msg = ("solve_bvp did not converge "
               f"({history[0].get('reason', 'no reason given') if history else 'not run'})")
        extra = {"lambda_reached": reached}
        if sol_ok is not None:
            s, tr_lam = sol_ok
            qe = (s.y * scale[:, None])[:n_e].T
            rcond = decoupling_rcond(system, G, tr_lam, s.x, qe)
            rest = decoupling_rcond(system, G, tr_lam, np.array([0.0]), qe[:1] * 0)[0]
            i = int(np.argmin(rcond))
            extra.update(decoupling_rcond_rest=float(rest),
                         decoupling_rcond_min=float(rcond[i]), decoupling_t_min=float(s.x[i]))
            crossing = any("crosses a singular" in h.get("reason", "") for h in history)
            if crossing or rcond[i] < _SINGULAR_RCOND or rcond[i] < 1e-2 * rest:
                return done("singular_decoupling", (
                    f"no bounded inverse along the whole trajectory: the continuation of the "
                    f"trajectory amplitude stalled at {reached:.4g} of the path, where the "
                    f"decoupling matrix H M^-1 B (Eq. (4)) along the solution becomes "
                    f"singular (sigma_min/sigma_max {rcond[i]:.2g} at t = {s.x[i]:.4g} s, "
                    f"{rest:.2g} at rest): the output loses relative degree (2, ..., 2)"),
                    **extra)
            msg = (f"the continuation of the trajectory amplitude stalled at {reached:.4g} "
                   f"of the path after {n_solves[0]} solves (last: "
                   f"{history[-1].get('reason', '')})")
        elif continuation and history:
            msg = (f"no continuation step converged ({n_solves[0]} solves; last: "
                   f"{history[-1].get('reason', '')})")
        return done("failed", msg, **extra)

    x_sol = sol.sol(t_eval) * scale[:, None]
    bcres = _bc_residual(sol, W0, WT, scale)
    info.update(residual=float(np.max(sol.rms_residuals)), bc_residual=bcres,
                mesh_nodes=int(sol.x.size), niter=int(sol.niter), lambda_reached=1.0,
                seconds=time.perf_counter() - t_start)
    res = evaluate_inverse_model(system, G, trajectory, t_eval, x_sol[:n_e].T,
                                 x_sol[n_e:].T, "stable", info=_jsonable(info))
    if not (np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.q))):
        res.status = "singular_decoupling"
        res.message = "the decoupling matrix is singular on the output grid"
    return res


def _crosses_singular(system, G, trajectory, t, qe) -> bool:
    """Whether det(H M^-1 B) changes sign along the states (t, q_e) relative to rest."""
    y, yd, _ = trajectory(t)
    q, _ = coordinates_from_output(G, y, yd, qe, np.zeros_like(qe))
    d = np.linalg.det(decoupling_matrix(system, G, q))
    q0, _ = coordinates_from_output(G, y[:1], yd[:1], 0 * qe[:1], 0 * qe[:1])
    d0 = np.linalg.det(decoupling_matrix(system, G, q0))[0]
    return bool(np.any(d * d0 <= 0.0))


def _bc_residual(sol, W0, WT, scale) -> float:
    """Largest boundary residual |W0 x(0)|, |WT x(T)| in unscaled states."""
    xa = sol.y[:, 0] * scale
    xb = sol.y[:, -1] * scale
    r = np.concatenate([W0 @ xa, WT @ xb])
    return float(np.abs(r).max(initial=0.0))
