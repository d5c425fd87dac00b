"""Classical inversion: forward integration of the internal dynamics Eq. (9) from rest.

Bounded only for minimum-phase outputs (paper Sec. 2.2). Unbounded growth is detected
(the elastic state leaving DIVERGENCE_BOUND, a non-finite right-hand side, or the
integrator giving up) and returned as a result with the time it blew up; no exception
escapes to the caller for a diverging or singular case.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from ..model.constraints import EVALUATION_ERRORS
from .equilibrium import static_deflection
from .normal_form import SingularDecouplingError, check_gamma, inverse_model

__all__ = ["InversionResult", "TrajectoryResultStatus", "classical_inversion", "internal_rhs",
           "DIVERGENCE_BOUND", "evaluate_inverse_model", "unsolved"]

#: |q_e| (mass-normalised elastic coordinates) beyond which the internal dynamics count
#: as diverged; 1.0 corresponds to tip deflections of metres for the presets, orders of
#: magnitude beyond any bounded solution (|q_e| ~ 1e-3 .. 1e-2).
DIVERGENCE_BOUND = 1.0


class TrajectoryResultStatus:
    """Shared by the trajectory results that carry ``status`` and an end-effector error
    history ``e_abs`` (m): ``ok``, ``max_error`` = max_t e(t) of Eq. (21) and
    ``max_e_abs`` (the same maximum whatever the status)."""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def max_error(self) -> float:
        """max_t e(t) (m), Eq. (21); inf if the computation did not succeed."""
        return float(np.max(self.e_abs)) if self.ok else float("inf")

    @property
    def max_e_abs(self) -> float:
        """max_t e_abs (m)."""
        return float(np.max(self.e_abs))


@dataclass
class InversionResult:
    """The inverse model along a trajectory.

    ``t`` (T,); ``q``, ``qd`` (T, f) generalized coordinates; ``qe``, ``qed`` (T, f_e);
    ``u`` (T, m) the feedforward u_d; ``y``, ``yd``, ``ydd`` (T, m) the desired output;
    ``status`` one of ``ok``, ``diverged``, ``singular_decoupling``, ``failed``;
    ``message`` says why when not ok; ``t_blowup`` the time the internal dynamics left
    the bound (diverged); ``info`` solver data (tolerances, mesh, residual).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    Gamma: np.ndarray
    method: str
    status: str = "ok"
    message: str = ""
    t_blowup: float | None = None
    info: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def qe(self, system) -> np.ndarray:
        return self.q[:, system.n_r:]

    def end_effector(self, system) -> np.ndarray:
        """End-effector positions (T, 2) from the full deformed kinematics of q."""
        return system.point(self.q, self.qd).r

    def end_effector_error(self, system, trajectory) -> np.ndarray:
        """e(t) of Eq. (20): |r_d(t) - r_ef(q_r, q_e)| (T,), m."""
        return np.linalg.norm(trajectory.end_effector(self.t) - self.end_effector(system),
                              axis=1)


def internal_rhs(system, Gamma, trajectory):
    """Right-hand side x' = F(t, x) of the internal dynamics Eq. (9), x = [q_e, qd_e];
    vectorised: x may be (2 f_e,) or (2 f_e, n) as scipy's solvers pass it."""
    G = np.asarray(Gamma, float)
    n_e = system.n_e

    def rhs(t, x):
        X = np.atleast_2d(np.asarray(x).T)
        tt = np.broadcast_to(np.atleast_1d(t), (X.shape[0],))
        y, yd, ydd = trajectory(tt)
        qedd, *_ = inverse_model(system, G, y, yd, ydd, X[:, :n_e], X[:, n_e:], check="mask")
        out = np.concatenate([X[:, n_e:], qedd], axis=1)
        return out[0] if np.ndim(x) == 1 else out.T

    return rhs


def evaluate_inverse_model(system, Gamma, trajectory, t, qe, qed, method: str,
                           **status) -> InversionResult:
    """Assemble an InversionResult from elastic states along ``t`` (u_d from Eq. (8))."""
    y, yd, ydd = trajectory(t)
    _, u, q, qd = inverse_model(system, Gamma, y, yd, ydd, qe, qed, check="mask")
    return InversionResult(t, q, qd, u, y, yd, ydd, np.asarray(Gamma, float), method, **status)


def classical_inversion(system, Gamma, trajectory, *, t_eval=None, rtol: float = 1e-8,
                        atol: float = 1e-11, method: str = "DOP853",
                        first_step: float | None = None,
                        bound: float = DIVERGENCE_BOUND) -> InversionResult:
    """Classical inversion along ``trajectory`` on [0, horizon] from rest (q_e = 0): the
    internal dynamics Eq. (9) integrated forward, u_d from Eq. (8).

    Parameters
    ----------
    system : the multibody model
    Gamma : (m, f_e) output matrix of y = q_r + Gamma q_e
    trajectory : OutputTrajectory (callable t -> y, yd, ydd; ``horizon``; ``end_effector``)
    t_eval : output times (default: 1 ms grid on the horizon)
    rtol, atol : integrator tolerances (scipy solve_ivp; atol on q_e in mass-normalised
        units ~ 1e-3)
    method : solve_ivp method; DOP853 (explicit) suits the moderately stiff internal
        dynamics of minimum-phase outputs, use ``Radau`` for very stiff ones
    first_step : initial step (s; default: solve_ivp's choice). At rest the right-hand
        side vanishes and the automatic first step can jump across the rest phase; a
        model that cannot be evaluated everywhere (the minimal coordinates of a closed
        loop) wants a small one
    bound : divergence bound on |q_e|_inf

    Returns
    -------
    InversionResult from the rest state at t = 0: q_e = 0, or in the vertical plane the
    static equilibrium with the beams deflected (relocate.inversion.equilibrium); with
    status ``diverged`` (and ``t_blowup``) when the internal
    dynamics grow without bound or the step size collapses before the horizon,
    ``singular_decoupling`` when Eq. (4) is singular at the start, ``failed`` (with the
    reason) when the integrator or the model fails otherwise. States where the model
    cannot be evaluated (relocate.model.constraints.EVALUATION_ERRORS, e.g. a
    minimal-coordinate model whose loop cannot be closed) give a NaN right-hand side,
    which the integrator rejects, instead of an exception.
    """
    G = check_gamma(system, Gamma)
    T = trajectory.horizon
    t_eval = np.linspace(0.0, T, int(round(T * 1000)) + 1) if t_eval is None else t_eval
    n_e = system.n_e
    y0, yd0, ydd0 = trajectory(np.array([0.0]))
    try:
        inverse_model(system, G, y0, yd0, ydd0, np.zeros((1, n_e)), np.zeros((1, n_e)))
        qe0 = static_deflection(system, G, y0[0])
    except SingularDecouplingError as exc:
        return unsolved(system, G, trajectory, t_eval, "classical", "singular_decoupling", str(exc))
    except ValueError as exc:  # no static equilibrium under gravity
        return unsolved(system, G, trajectory, t_eval, "classical", "failed", str(exc))
    f_model = internal_rhs(system, G, trajectory)

    def f(t, x):
        try:
            return f_model(t, x)
        except EVALUATION_ERRORS:
            return np.full(np.shape(x), np.nan)

    def blowup(t, x):
        return bound - np.max(np.abs(x[:n_e])) if np.all(np.isfinite(x)) else -1.0

    blowup.terminal = True
    x0 = np.concatenate([qe0, np.zeros(n_e)])
    with np.errstate(all="ignore"):
        try:
            sol = solve_ivp(f, (0.0, T), x0, method=method, t_eval=t_eval, rtol=rtol,
                            atol=atol, events=blowup, vectorized=True, first_step=first_step)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
            return unsolved(system, G, trajectory, t_eval, "classical", "failed",
                            f"integration failed: {exc}")
    info = {"rtol": rtol, "atol": atol, "integrator": method, "nfev": int(sol.nfev)}
    if sol.status == 1 or (sol.t.size and sol.t[-1] < T * (1 - 1e-12)):
        tb = float(sol.t_events[0][0]) if sol.t_events[0].size else float(sol.t[-1])
        res = unsolved(system, G, trajectory, t_eval, "classical", "diverged",
                      f"internal dynamics unbounded: |q_e| reached {bound} at t = {tb:.4g} s"
                      if sol.status == 1 else f"integrator stopped at t = {tb:.4g} s: "
                      f"{sol.message}")
        res.t_blowup, res.info = tb, info
        return res
    if sol.status < 0:
        return unsolved(system, G, trajectory, t_eval, "classical", "failed", sol.message)
    qe, qed = sol.y[:n_e].T, sol.y[n_e:].T
    try:
        return evaluate_inverse_model(system, G, trajectory, sol.t, qe, qed, "classical",
                                      info=info)
    except EVALUATION_ERRORS as exc:
        return unsolved(system, G, trajectory, t_eval, "classical", "failed",
                       f"the inverse model cannot be evaluated along the solution: {exc}")


def unsolved(system, G, trajectory, t, method, status, message,
             info: dict | None = None) -> InversionResult:
    """An InversionResult without a solution (NaN states and inputs) on the grid ``t``,
    with the desired output, its ``status`` and ``message``: what both inversions return
    instead of raising when the inverse model has no solution."""
    nT = len(t)
    nan = np.full
    y, yd, ydd = trajectory(t)
    return InversionResult(
        np.asarray(t), nan((nT, system.f), np.nan), nan((nT, system.f), np.nan),
        nan((nT, system.n_r), np.nan), y, yd, ydd, G, method, status=status,
        message=message, **({} if info is None else {"info": info}))
