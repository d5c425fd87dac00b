"""Stable inversion: bounded solutions of the internal dynamics Eq. (9) as a two-point
boundary value problem (paper Sec. 2.2, "Stable Inversion"; Devasia, Chen, Paden 1996).

The internal state ``x = [q_e, qd_e]`` obeys x' = F(t, x) (Eq. (9), driven by y_d). On the
analysis horizon [0, T] (pre-actuation before t0, post-actuation after tf, the output at
rest outside [t0, tf]) the bounded solution starts in the unstable eigenspace E^u_0 of the
linearized internal dynamics at the start equilibrium and ends in the stable eigenspace
E^s_f at the end equilibrium. These are the local approximations of the unstable and
stable manifolds W^u_0, W^s_f; with the output at rest at both ends, the linearization is
the zero-dynamics matrix A(p) of Eq. (18) (relocate.inversion.linearization), the equilibria are
q_e = 0 without in-plane gravity and the static equilibria with the beams deflected with it
(relocate.inversion.equilibrium): the boundary conditions then hold for x minus the
equilibrium at each end.

Boundary conditions: relocate.inversion.bvp.boundary_matrices.

Solver. ``scipy.integrate.solve_bvp`` (4th-order Lobatto IIIA collocation with residual
control) with

- a vectorised right-hand side: one ``inverse_model`` call for all mesh nodes;
- a batched forward-difference Jacobian: one ``inverse_model`` call for all nodes times
  all 2 f_e + 1 perturbations (no Python loop over nodes or components);
- the constant boundary Jacobians;
- block-scaled states ``z = x / s`` (s = the quasi-static amplitudes of q_e and qd_e),
  so that ``tol``, which bounds the collocation residual relative to ``1 + |z'|``, is a
  relative accuracy of the elastic motion rather than an absolute one in mixed units.

The direct solve starts from the quasi-static motion (relocate.inversion.bvp, also the
servo BVP's starting guess in relocate.inversion.servo_stable) and, where that fails, from
q_e = 0. (Measured: P3 with 14 long-arm shape functions converges from either, 3x faster from the
quasi-static guess; S2 on part of its path only from zero.)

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

For the serial preset's geometric Gamma (case S2) the continuation stalls this way: that
output approximates the end-effector, whose instantaneous response to the joint torques
vanishes in the continuum limit of the arms (README, case S2).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_bvp

from ..defaults import STABLE_TOL  # shown in the CLI's help
from .bvp import (
    AmplitudeScaled,
    BVPAbort,
    ScaledBVP,
    boundary_matrices,
    jsonable_info,
    quasi_static_motion,
)
from .classical import InversionResult, evaluate_inverse_model, unsolved
from .equilibrium import static_deflection
from .linearization import zero_dynamics_matrix
from .normal_form import (
    SingularDecouplingError,
    check_gamma,
    crosses_singular_decoupling,
    decoupling_rcond,
    inverse_model,
)

__all__ = [
    "stable_inversion",
    "STABLE_TOL",
    "MAX_NODES",
    "GRID_DT",
]

#: default mesh limit of solve_bvp (its own default of 1000 is far too small here)
MAX_NODES = 100_000
#: default spacing of the initial mesh and of the output grid (s)
GRID_DT = 1e-3
#: mesh limit and collocation tolerance of intermediate continuation steps
_CONT_MAX_NODES = 10_000
_CONT_TOL = 1e-4
#: reciprocal condition number sigma_min / sigma_max of the decoupling matrix below which
#: it counts as numerically singular in the diagnosis of a stalled continuation
_SINGULAR_RCOND = 1e-4


class _Problem(ScaledBVP):
    """The scaled BVP of Eq. (9) for one amplitude of the trajectory."""

    nonfinite = "the decoupling matrix is singular at a Newton iterate"

    def __init__(self, system, G, trajectory, W0, WT, scale, rest=None):
        super().__init__(W0, WT, scale)
        self.system, self.G, self.trajectory = system, G, trajectory
        n = scale.size
        self.za, self.zb = ((np.zeros(n), np.zeros(n)) if rest is None
                            else (rest[0] / scale, rest[1] / scale))

    def bc(self, za, zb):
        """W0 (x(0) - x_0) = 0, WT (x(T) - x_T) = 0 about the rest states x_0, x_T."""
        return np.concatenate([self.W0s @ (za - self.za), self.WTs @ (zb - self.zb)])

    def rhs(self, t, X):
        y, yd, ydd = self.trajectory(t)
        ne = self.system.n_e
        qedd, *_ = inverse_model(self.system, self.G, y, yd, ydd, X[:, :ne], X[:, ne:],
                                 check="mask")
        return np.concatenate([X[:, ne:], qedd], axis=1)


class _StableRun:
    """The state of one stable inversion: the problem at full amplitude (boundary
    matrices, block scales, quasi-static guess), the solve_bvp attempts made and the
    output grid. ``failure`` is set by the constructor when the problem is ill-posed."""

    def __init__(self, system, G, trajectory, t_eval, mesh, mesh_dt, tol, bc_tol,
                 max_nodes):
        self.t_start = time.perf_counter()
        self.system, self.G, self.trajectory = system, G, trajectory
        self.t_eval, self.mesh = t_eval, mesh
        self.tol, self.bc_tol, self.max_nodes = tol, bc_tol, max_nodes
        self.T = float(trajectory.horizon)
        self.n_e, self.n = system.n_e, 2 * system.n_e
        self.info: dict = {"tol": tol, "bc_tol": bc_tol, "max_nodes": max_nodes,
                           "mesh_dt": mesh_dt}
        self.history: list[dict] = []
        self.solves = 0
        self.rest: dict = {}
        self.failure = self._prepare()

    def done(self, status, message, **extra) -> InversionResult:
        """A result without a solution: its status, message and the info so far."""
        self.info.update(extra, seconds=time.perf_counter() - self.t_start)
        return unsolved(self.system, self.G, self.trajectory, self.t_eval, "stable", status,
                        message, jsonable_info(self.info))

    def setup(self, lam):
        """The trajectory at amplitude ``lam`` and its boundary matrices (and the rest
        states x_0, x_T they hold about: ``self.rest[lam]``)."""
        tr = AmplitudeScaled(self.trajectory, lam)
        y_end = tr(np.array([self.T]))[0][0]
        A0 = zero_dynamics_matrix(self.system, self.G, self.ends[0][0])
        AT = zero_dynamics_matrix(self.system, self.G, y_end)
        W0, WT, counts = boundary_matrices(A0, AT)
        z = np.zeros(self.n_e)
        self.rest[lam] = (
            np.concatenate([static_deflection(self.system, self.G, self.ends[0][0]), z]),
            np.concatenate([static_deflection(self.system, self.G, y_end), z]))
        return tr, A0, W0, WT, counts

    def _prepare(self) -> InversionResult | None:
        system, G, n, n_e = self.system, self.G, self.n, self.n_e
        self.ends = self.trajectory(np.array([0.0, self.T]))
        if np.abs(self.ends[1]).max() > 1e-9 or np.abs(self.ends[2]).max() > 1e-9:
            return self.done("failed", "the trajectory is not at rest at t = 0 and t = "
                             "horizon: stable inversion needs rest (pre- and post-actuation "
                             "phases)")
        z0 = np.zeros((2, n_e))
        try:
            inverse_model(system, G, self.ends[0], self.ends[1], self.ends[2], z0, z0)
        except SingularDecouplingError as exc:
            return self.done("singular_decoupling", str(exc))
        try:
            self.full = self.setup(1.0)
        except ValueError as exc:
            return self.done("failed", str(exc))
        tr1, A0, W0, WT, counts = self.full
        self.info.update(counts)
        if W0.shape[0] + WT.shape[0] != n:
            return self.done("failed", (
                f"the stable/unstable splitting differs between the ends: "
                f"{counts['n_unstable_start']} unstable eigenvalues at the start, "
                f"{counts['n_unstable_end']} at the end, giving {W0.shape[0] + WT.shape[0]} "
                f"boundary conditions for {n} states; the two-point BVP of stable inversion "
                "is not well posed"))
        y, yd, ydd = tr1(self.mesh)
        z = np.zeros((self.mesh.size, n_e))
        b, *_ = inverse_model(system, G, y, yd, ydd, z, z, check="mask")
        self.x_qs, s_qe, s_qed = quasi_static_motion(b, A0, self.mesh)
        self.scale = np.concatenate([np.full(n_e, s_qe), np.full(n_e, s_qed)])
        self.info["scale"] = [s_qe, s_qed]
        self.info["ivp"] = counts["n_unstable_start"] == 0 and counts["n_unstable_end"] == 0
        return None

    def attempt(self, lam, x_mesh, z_guess, tol, max_nodes):
        """One solve_bvp call at amplitude ``lam``: ``(solution or None, trajectory)``."""
        self.solves += 1
        history = self.history
        _, _, W0, WT, _ = self.full
        try:
            tr, _, W0_, WT_, _ = self.setup(lam) if lam != 1.0 else self.full
        except ValueError as exc:
            history.append({"lambda": lam, "ok": False, "reason": str(exc)})
            return None, self.full[0]
        if W0_.shape != W0.shape or WT_.shape != WT.shape:
            history.append({"lambda": lam, "ok": False,
                            "reason": "eigenvalue splitting changes along the amplitude"})
            return None, tr
        prob = _Problem(self.system, self.G, tr, W0_, WT_, self.scale, self.rest[lam])
        t_att = time.perf_counter()
        try:
            with np.errstate(all="ignore"):
                sol = solve_bvp(prob.fun, prob.bc, x_mesh, z_guess, fun_jac=prob.fun_jac,
                                bc_jac=prob.bc_jac, tol=tol, bc_tol=min(self.bc_tol, tol),
                                max_nodes=max_nodes)
        except BVPAbort as exc:
            history.append({"lambda": lam, "ok": False, "reason": str(exc),
                            "seconds": time.perf_counter() - t_att})
            return None, tr
        except (ValueError, np.linalg.LinAlgError) as exc:
            history.append({"lambda": lam, "ok": False, "reason": f"solver error: {exc}"})
            return None, tr
        ok = sol.status == 0 and np.all(np.isfinite(sol.y))
        entry = {"lambda": lam, "ok": bool(ok), "nodes": int(sol.x.size),
                 "residual": float(np.max(sol.rms_residuals)) if sol.rms_residuals.size
                 else 0.0, "tol": tol, "niter": int(sol.niter),
                 "seconds": time.perf_counter() - t_att}
        if not ok:
            entry["reason"] = sol.message
        history.append(entry)
        return (sol if ok else None), tr

    def direct(self):
        """The full trajectory from the quasi-static motion, then from q_e = 0."""
        zeros = np.zeros((self.n, self.mesh.size))
        guesses = [(self.x_qs / self.scale).T, zeros] if np.any(self.x_qs) else [zeros]
        for guess in guesses:
            sol = self.attempt(1.0, self.mesh, guess, self.tol, self.max_nodes)[0]
            if sol is not None:
                return sol
        return None

    def continuation(self, first_step, min_step, max_attempts):
        """Continue the trajectory amplitude from 0 to 1 (see the module docstring).
        Returns ``(solution at 1 or None, amplitude reached, (last solution, its
        trajectory) or None)``."""
        n_e, scale = self.n_e, self.scale
        lam_ok, sol_ok, sol = 0.0, None, None
        x_prev, z_prev = self.mesh, np.zeros((self.n, self.mesh.size))
        step = first_step
        while lam_ok < 1.0 and step >= min_step and self.solves < max_attempts:
            lam = min(1.0, lam_ok + step)
            final = lam == 1.0
            guess = z_prev * (lam / lam_ok) if lam_ok > 0 else z_prev
            if lam_ok > 0 and crosses_singular_decoupling(self.system, self.G,
                                                AmplitudeScaled(self.trajectory, lam),
                                                x_prev, (guess * scale[:, None])[:n_e].T):
                # the first-order predictor meets det(H M^-1 B) = 0: a smaller step
                self.history.append({"lambda": lam, "ok": False, "reason": "the predicted "
                                     "solution crosses a singular decoupling matrix"})
                step *= 0.5
                continue
            s, tr_lam = self.attempt(
                lam, x_prev, guess, self.tol if final else max(self.tol, _CONT_TOL),
                self.max_nodes if final else min(self.max_nodes, _CONT_MAX_NODES))
            if s is not None:
                lam_ok, x_prev, z_prev, sol_ok = lam, s.x, s.y, (s, tr_lam)
                step = min(2.0 * step, 1.0)
                if final:
                    sol = s
            else:
                step *= 0.5
        return sol, lam_ok, sol_ok

    def no_solution(self, reached, sol_ok, continued: bool) -> InversionResult:
        """The result when no bounded solution was found: a stalled continuation at a
        singular decoupling matrix is ``singular_decoupling``, anything else ``failed``."""
        history, n_e = self.history, self.n_e
        msg = ("solve_bvp did not converge "
               f"({history[0].get('reason', 'no reason given') if history else 'not run'})")
        extra = {"lambda_reached": reached}
        if sol_ok is not None:
            s, tr_lam = sol_ok
            qe = (s.y * self.scale[:, None])[:n_e].T
            rcond = decoupling_rcond(self.system, self.G, tr_lam, s.x, qe)
            rest = decoupling_rcond(self.system, self.G, tr_lam, np.array([0.0]),
                                    qe[:1] * 0)[0]
            i = int(np.argmin(rcond))
            extra.update(decoupling_rcond_rest=float(rest),
                         decoupling_rcond_min=float(rcond[i]), decoupling_t_min=float(s.x[i]))
            crossing = any("crosses a singular" in h.get("reason", "") for h in history)
            if crossing or rcond[i] < _SINGULAR_RCOND or rcond[i] < 1e-2 * rest:
                return self.done("singular_decoupling", (
                    f"no bounded inverse along the whole trajectory: the continuation of the "
                    f"trajectory amplitude stalled at {reached:.4g} of the path, where the "
                    f"decoupling matrix H M^-1 B (Eq. (4)) along the solution becomes "
                    f"singular (sigma_min/sigma_max {rcond[i]:.2g} at t = {s.x[i]:.4g} s, "
                    f"{rest:.2g} at rest): the output loses relative degree (2, ..., 2)"),
                    **extra)
            msg = (f"the continuation of the trajectory amplitude stalled at {reached:.4g} "
                   f"of the path after {self.solves} solves (last: "
                   f"{history[-1].get('reason', '')})")
        elif continued and history:
            msg = (f"no continuation step converged ({self.solves} solves; last: "
                   f"{history[-1].get('reason', '')})")
        return self.done("failed", msg, **extra)

    def result(self, sol) -> InversionResult:
        """The inverse model on the output grid from the BVP solution."""
        n_e = self.n_e
        _, _, W0, WT, _ = self.full
        x_sol = sol.sol(self.t_eval) * self.scale[:, None]
        bcres = _bc_residual(sol, W0, WT, self.scale, self.rest[1.0])
        self.info.update(residual=float(np.max(sol.rms_residuals)), bc_residual=bcres,
                         mesh_nodes=int(sol.x.size), niter=int(sol.niter),
                         lambda_reached=1.0, seconds=time.perf_counter() - self.t_start)
        res = evaluate_inverse_model(self.system, self.G, self.trajectory, self.t_eval,
                                     x_sol[:n_e].T, x_sol[n_e:].T, "stable",
                                     info=jsonable_info(self.info))
        if not (np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.q))):
            res.status = "singular_decoupling"
            res.message = "the decoupling matrix is singular on the output grid"
        return res


def stable_inversion(system, Gamma, trajectory, *, tol: float = STABLE_TOL,
                     bc_tol: float | None = None, t_eval=None, mesh_dt: float = GRID_DT,
                     max_nodes: int = MAX_NODES, direct: bool = True,
                     continuation: bool = True,
                     first_step: float = 1.0 / 128, min_step: float = 1e-3,
                     max_attempts: int = 30) -> InversionResult:
    """Stable inversion along ``trajectory`` on [0, horizon] (paper Sec. 2.2): the
    bounded solution of the internal dynamics Eq. (9) as a two-point BVP.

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
    G = check_gamma(system, Gamma)
    if G.ndim != 2:
        raise ValueError("stable_inversion takes one Gamma (m, f_e), not a batch")
    T = float(trajectory.horizon)
    mesh = np.linspace(0.0, T, int(round(T / mesh_dt)) + 1)
    t_eval = mesh if t_eval is None else np.asarray(t_eval, float)
    trajectory(t_eval)  # raises WorkspaceError before any work
    run = _StableRun(system, G, trajectory, t_eval, mesh, mesh_dt, tol,
                     tol if bc_tol is None else bc_tol, max_nodes)
    if run.failure is not None:
        return run.failure
    sol = run.direct() if direct else None
    n_direct = run.solves
    reached, sol_ok = 0.0, None
    if sol is None and continuation:
        sol, reached, sol_ok = run.continuation(first_step, min_step, max_attempts)
    run.info.update(continuation=run.history, solves=run.solves,
                    continuation_steps=run.solves - n_direct)
    if sol is None:
        return run.no_solution(reached, sol_ok, continuation)
    return run.result(sol)


def _bc_residual(sol, W0, WT, scale, rest) -> float:
    """Largest boundary residual |W0 (x(0) - x_0)|, |WT (x(T) - x_T)| in unscaled states
    (x_0, x_T the rest states, zero without gravity)."""
    xa = sol.y[:, 0] * scale - rest[0]
    xb = sol.y[:, -1] * scale - rest[1]
    r = np.concatenate([W0 @ xa, WT @ xb])
    return float(np.abs(r).max(initial=0.0))
