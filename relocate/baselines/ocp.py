"""Optimal-control feedforward: the tracking problem of the end-effector solved on the full
nonlinear model by direct collocation and IPOPT (CasADi), the accuracy ceiling an inverse
model is measured against.

The problem, on the plant's horizon [0, T] (pre- and post-actuation allowed: the input
acts on the whole horizon, the desired point r_d(t) rests before t0 and after tf):

    min  1/T int_0^T |r_ee(q) - r_d(t)|^2 / e_s^2 dt  +  rho / T int_0^T sum_i (udot_i / s_i)^2 dt
    s.t. M(q) qdd + k(q, qd) = g(q, qd) + B u (+ C(q)^T lambda),   c(q) = 0 (loops),
         q(0), qd(0) = the path's start at rest, u(0) = 0,
         qd(T) = 0, q_e(T) = 0, u(T) = 0 (at rest, undeformed, unloaded: a static
         equilibrium),

with M, k, g, B, r_ee and c the project's own (relocate.baselines.symbolic: the model's
kernels evaluated on CasADi symbols), e_s = 1 mm, s_i the largest rate of the rigid
computed torque (the warm start) and the stated small weight rho on the input rate.

Transcription: direct collocation on N equal intervals (``dt``), Radau IIA of degree 3
(``casadi.collocation_points``/``collocation_coeff``) for the states [q, qd, u], the
input rate udot piecewise constant per interval (so u is continuous and piecewise
linear), the accelerations qdd (and the reactions lambda) algebraic at the collocation
points, the dynamics in implicit form, the loop constraints c(q) = 0 at every collocation
point (index 3; Radau IIA is stiffly accurate, so c = 0 holds at every mesh point too).
The cost is the collocation quadrature, a sum of squares of residuals. IPOPT (MUMPS)
solves it with the Gauss-Newton Hessian of that sum (2 J^T J, J by CasADi's AD; its
first-order optimality conditions are the exact ones; ``hessian="exact"`` for the
exact Hessian of the Lagrangian), twice: from the rigid computed torque's inverse model
with the end left free (that model's arms still vibrate at T), then, warm-started from
that optimum (primal and dual), with the end at rest. A solve that IPOPT does not
report as converged (``Solve_Succeeded`` or ``Solved_To_Acceptable_Level``) gives status
``failed`` with IPOPT's return status (relocate.baselines.collocation.solve_ocp).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..defaults import OCP_DT, OCP_RATE_WEIGHT, OCP_WARM_DT
from .feedforward import tree_of

__all__ = ["OCPOptions", "OCPSolution", "OCPUnavailable", "lagrange_basis",
           "dynamics_residual", "OCP_DEGREE", "ocp_refusal"]

#: degree of the Radau IIA collocation
OCP_DEGREE = 3


class OCPUnavailable(ImportError):
    """CasADi (the optional extra ``compare``) is not installed: the solver,
    relocate.baselines.collocation.solve_ocp, cannot be imported."""


def ocp_refusal(plant) -> str | None:
    """Why the problem (module docstring) does not fit ``plant``, or None: its cost is
    the end-effector point's distance (a pose task's orientation is not in it), and it
    starts and ends unloaded at q_e = 0, which under gravity is no static equilibrium."""
    from ..inversion.equilibrium import has_gravity

    if getattr(plant, "task", None) == "pose":
        return ("the OCP's cost is the end-effector point's distance from its path; the "
                "pose task's error also weighs the orientation, which it does not track")
    if has_gravity(tree_of(plant.system)):
        return ("the OCP starts and ends at rest unloaded with the beams undeformed, "
                "which under gravity is no static equilibrium")
    return None


@dataclass(frozen=True)
class OCPOptions:
    """Options of the optimal-control feedforward.

    ``dt`` interval length (s; the horizon is split into round(T / dt) equal intervals);
    ``degree`` Radau collocation degree; ``error_scale`` e_s (m); ``rate_weight`` rho;
    ``tol`` IPOPT's tolerance (its scaled NLP error) and ``max_iter`` its iteration
    limit per solve; ``constr_viol_tol`` IPOPT's absolute tolerance on the constraints
    (scaled: the collocation residuals by each state's magnitude along the warm start,
    the dynamics by each row's largest force); ``hessian`` ``gauss-newton`` or
    ``exact``; ``warm_dt`` the grid of the warm start: when it is coarser than ``dt``,
    the OCP is first solved on intervals of ``warm_dt`` from the guess, and the fine
    grid's solve starts from that solution (its collocation polynomials at the fine
    grid's points) with the end at rest (None: from the guess on ``dt`` only).
    """

    dt: float = OCP_DT
    degree: int = OCP_DEGREE
    error_scale: float = 1e-3
    rate_weight: float = OCP_RATE_WEIGHT
    tol: float = 1e-10
    constr_viol_tol: float = 1e-10
    max_iter: int = 300
    hessian: str = "gauss-newton"
    warm_dt: float | None = OCP_WARM_DT

    @property
    def coarse(self):
        """The options of the warm start's coarse solve, or None (no coarser grid)."""
        if self.warm_dt is None or not self.warm_dt > 1.5 * self.dt:
            return None
        return replace(self, dt=self.warm_dt, warm_dt=None)

    def to_dict(self) -> dict:
        return {"dt": self.dt, "degree": self.degree, "error_scale_m": self.error_scale,
                "rate_weight": self.rate_weight, "tol": self.tol,
                "constr_viol_tol": self.constr_viol_tol, "max_iter": self.max_iter,
                "warm_dt": None if self.coarse is None else self.warm_dt,
                "transcription": f"direct collocation, Radau IIA degree {self.degree}, "
                                 "input rate piecewise constant"}


@dataclass
class OCPSolution:
    """The solved transcription: ``status`` (``ok`` or ``failed``), ``message`` and
    IPOPT's ``return_status``, ``iterations``, ``objective``; the mesh ``t_mesh``
    (N + 1,) and per interval the collocation values ``X`` (N, d + 1, n_x) of the states
    [q, qd, u], ``Z`` (N, d, n_z) of [qdd, lambda]; ``tau`` the collocation points on
    [0, 1] (with 0); ``build_seconds`` and ``solve_seconds``; ``sizes`` (variables,
    constraints, intervals); ``dynamics_residual`` the largest |M qdd + k - g - B u -
    C^T lambda| at the collocation points by the project's numerical model, relative to
    the largest |B u|."""

    status: str
    message: str
    return_status: str
    iterations: int
    objective: float
    t_mesh: np.ndarray
    X: np.ndarray
    Z: np.ndarray
    tau: np.ndarray
    f: int
    m: int
    build_seconds: float
    solve_seconds: float
    sizes: dict
    options: OCPOptions
    dynamics_residual: float = float("nan")
    info: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def states(self, t):
        """q, qd (T, f) and u (T, m) at times t by the collocation polynomials."""
        t = np.atleast_1d(np.asarray(t, float))
        h = np.diff(self.t_mesh)
        k = np.clip(np.searchsorted(self.t_mesh, t, side="right") - 1, 0, len(h) - 1)
        s = (t - self.t_mesh[k]) / h[k]
        L = lagrange_basis(self.tau, s)  # (T, d + 1)
        x = np.einsum("tr,trn->tn", L, self.X[k])
        f = self.f
        return x[:, :f], x[:, f:2 * f], x[:, 2 * f:]


def lagrange_basis(tau, s) -> np.ndarray:
    """The Lagrange polynomials through the nodes ``tau`` (d + 1,) at ``s`` (T,):
    (T, d + 1), the interpolation of the collocation states within an interval."""
    tau = np.asarray(tau, float)
    s = np.asarray(s, float)[:, None]
    L = np.ones((s.shape[0], tau.size))
    for r in range(tau.size):
        for j in range(tau.size):
            if j != r:
                L[:, r] *= (s[:, 0] - tau[j]) / (tau[r] - tau[j])
    return L


def _guess(system, guess, t_all):
    """States [q, qd, u] and [qdd, lambda] at the times t_all from a guess: an inverse
    model (its q, qd, u interpolated) or an OCPSolution (its collocation polynomials);
    qdd, lambda from the project's model."""
    if isinstance(guess, OCPSolution):
        q, qd, u = guess.states(t_all)
    else:
        cols = lambda a: np.stack([np.interp(t_all, guess.t, a[:, i]) for i in  # noqa: E731
                                   range(a.shape[1])], axis=1)
        q, qd, u = cols(guess.q), cols(guess.qd), cols(guess.u)
    acc = system.accelerations(q, qd, u)
    qdd, lam = acc if isinstance(acc, tuple) else (acc, np.zeros((len(t_all), 0)))
    return np.concatenate([q, qd, u], axis=1), np.concatenate([qdd, lam], axis=1)


def _scales(xg, zg):
    """Nominal magnitudes of the variables (per component, from the guess, with floors
    of 1e-3 of their block's largest)."""

    def nominal(a):
        s = np.abs(a).max(axis=0)
        return np.maximum(s, 1e-3 * max(s.max(), 1e-12)) if s.size else s
    return nominal(xg), nominal(zg)


def _force_scales(system, xg, zg, f):
    """Per row of the dynamics, the largest magnitude of its terms along the guess."""
    tree = tree_of(system)
    q, qd, u = xg[:, :f], xg[:, f:2 * f], xg[:, 2 * f:]
    M, k, g = tree.dynamics(q, qd)
    terms = [np.einsum("bij,bj->bi", M, zg[:, :f]), k, g, u @ tree.input_matrix().T]
    s = np.max([np.abs(a).max(axis=0) for a in terms], axis=0)
    return np.maximum(s, 1e-6 * max(s.max(), 1e-12))


def dynamics_residual(system, sol: OCPSolution) -> float:
    """The largest residual of Eq. (1) (Eq. (25a) with the reactions for loops) at the
    collocation points of ``sol``, by the project's numerical model (``dynamics``,
    ``constraints``), relative to the largest |B u| there."""
    tree = tree_of(system)
    f = sol.f
    x = sol.X[:, 1:].reshape(-1, sol.X.shape[2])
    z = sol.Z.reshape(-1, sol.Z.shape[2])
    q, qd, u = x[:, :f], x[:, f:2 * f], x[:, 2 * f:]
    M, k, g = tree.dynamics(q, qd)
    Bu = u @ tree.input_matrix().T
    r = np.einsum("bij,bj->bi", M, z[:, :f]) + k - g - Bu
    if z.shape[1] > f:
        C = system.constraints(q).C
        r = r - np.einsum("bci,bc->bi", C, z[:, f:])
    return float(np.abs(r).max() / max(np.abs(Bu).max(), 1e-300))
