"""Verification simulation of the parallel manipulator (paper Sec. 4 and 7): the DAE of
Eq. (25) driven by the feedforward u_d of the inverse model plus a PID on the car
positions s1, s2, and the end-effector error of the full deformed kinematics.

Two formulations keep the loop constraints satisfied without Baumgarte terms:

``partitioning`` (default)
    the minimal form Eq. (33) in q_i = [s1, alpha, q_e]; s2, beta from c(q) = 0 by Newton
    at every evaluation (relocate.inversion.minimal), so |c| stays at the Newton
    tolerance (1e-12 m). The right-hand side runs in compiled code
    (relocate.inversion.minimal_compiled, Newton from the reference's own guess; the
    array code is its reference and evaluates any state that fails there, with the
    reason).
``projection``
    the index-reduced DAE (Eq. (25a) with Eq. (27)) in all coordinates, solved by the
    null-space projection (ConstrainedSystem.projected_accelerations); the state is
    projected back onto c(q) = 0 and C qd = 0 after every output interval. The drift
    accumulated within an interval (before projection) is recorded.

Both use a stiff-capable implicit solver (Radau by default, vectorised finite-difference
Jacobian). The inputs are

    u = u_d(t) + K_p (s_d - s) + K_i int (s_d - s) dt + K_d (sd_d - sd),

with u_d, s_d, sd_d interpolated (cubic splines) from the inverse model on a fine grid.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from ..inversion.classical import TrajectoryResultStatus
from ..inversion.minimal import MinimalCoordinates, parallel_minimal
from ..inversion.minimal_compiled import compiled_minimal
from ..model.constraints import ConstrainedSystem
from .common import path_errors

__all__ = [
    "CarPID",
    "Feedforward",
    "ParallelSimulation",
    "simulate_parallel",
    "SIM_RTOL",
    "SIM_ATOL",
]

#: default tolerances of the verification simulation
SIM_RTOL = 1e-8
SIM_ATOL = 1e-10


@dataclass(frozen=True)
class CarPID:
    """PID gains on the car positions (the same for both cars).

    Defaults (*chosen*): K_p = 4.0e3 N/m, K_i = 2.0e4 N/(m s), K_d = 1.6e2 N s/m, about
    34 rad/s and damping 0.7 for the ~3.5 kg moved by each car. The feedforward is exact,
    so the feedback only has to correct numerical errors (paper Sec. 4).
    """

    kp: float = 4.0e3
    ki: float = 2.0e4
    kd: float = 1.6e2


@dataclass
class Feedforward:
    """u_d(t) (m inputs) and the desired car trajectories s_d(t), sd_d(t) (2 each) as
    cubic splines on a grid; held constant outside it."""

    t: np.ndarray
    u: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    _splines: tuple = field(init=False, repr=False)

    def __post_init__(self):
        self._splines = tuple(CubicSpline(self.t, a, axis=0) for a in (self.u, self.s, self.sd))

    def __call__(self, t):
        """(u_d, s_d, sd_d) at times t, each (..., 2)."""
        tc = np.clip(t, self.t[0], self.t[-1])
        return tuple(sp(tc) for sp in self._splines)

    @classmethod
    def from_inverse(cls, inv, result, dt: float = 2.5e-4, cars=(0, 1)) -> Feedforward:
        """From a ServoResult with dense output (``result.sol.sol``): the inverse model is
        re-evaluated (Eq. (54), (56)) on a grid of step ``dt`` (s) over its horizon."""
        if result.sol is None or getattr(result.sol, "sol", None) is None:
            raise ValueError("the inverse-model result has no dense output")
        t0, t1 = float(result.t[0]), float(result.t[-1])
        n = int(np.ceil((t1 - t0) / dt)) + 1
        tg = np.linspace(t0, t1, n)
        x = result.sol.sol(tg).T
        st = inv.evaluate(tg, x)
        c = list(cars)
        return cls(tg, st.u, st.q[:, c], st.qd[:, c])


@dataclass
class ParallelSimulation(TrajectoryResultStatus):
    """Result of the verification simulation.

    ``t`` (T,); ``q``, ``qd`` (T, f) full coordinates; ``u`` (T, m) total input and
    ``u_ff`` the feedforward part; ``r_ee`` (T, 2) end-effector of the full deformed
    kinematics, ``r_d`` the desired one, ``e_abs``, ``e_ip``, ``e_op`` (T,) the error, in
    path direction and orthogonal to it (m); ``residual_position`` (T,) max |c| (m) and
    ``residual_velocity`` (T,) max |C qd| (m/s) of the reported states; ``drift`` (T,)
    max |c| before the projection (``projection`` formulation; equal to
    ``residual_position`` otherwise); ``status``/``message``; ``info`` solver data.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    u_ff: np.ndarray
    r_ee: np.ndarray
    r_d: np.ndarray
    e_abs: np.ndarray
    e_ip: np.ndarray
    e_op: np.ndarray
    residual_position: np.ndarray
    residual_velocity: np.ndarray
    drift: np.ndarray
    formulation: str
    status: str = "ok"
    message: str = ""
    info: dict = field(default_factory=dict)

    @property
    def max_constraint_residual(self) -> float:
        """Largest |c| over the trajectory, including the drift before projection (m)."""
        return float(max(np.max(self.residual_position), np.max(self.drift)))


def _pid(gains, ff, t, s, sd, z):
    u_ff, s_d, sd_d = ff(t)
    e = s_d - s
    u = u_ff + gains.kp * e + gains.ki * z + gains.kd * (sd_d - sd)
    return u, u_ff, e


def simulate_parallel(system: ConstrainedSystem, feedforward: Feedforward, q0, qd0, t_eval,
                      gains: CarPID | None = CarPID(), trajectory=None,
                      formulation: str = "partitioning", method: str = "Radau",
                      rtol: float = SIM_RTOL, atol: float = SIM_ATOL,
                      minimal: MinimalCoordinates | None = None, cars=(0, 1),
                      first_step: float | None = 1e-4) -> ParallelSimulation:
    """Simulate the closed loop (or the open loop with ``gains=None``).

    Parameters
    ----------
    system : the ConstrainedSystem of the parallel manipulator
    feedforward : u_d(t) and the car references (Feedforward)
    q0, qd0 : consistent initial state (f,) (c(q0) = 0, C qd0 = 0)
    t_eval : output times (T,), also the projection instants of ``projection``
    gains : CarPID, or None for the open loop u = u_d(t)
    trajectory : optional desired trajectory (``end_effector(t)``, ``path.direction``)
        for the error; without it the errors are NaN
    formulation : ``partitioning`` or ``projection`` (see the module docstring)
    method, rtol, atol : scipy solver and tolerances (defaults Radau, SIM_RTOL, SIM_ATOL)
    minimal : the MinimalCoordinates for ``partitioning`` (default: parallel_minimal)
    cars : indices of the car coordinates s1, s2 in q

    Returns
    -------
    ParallelSimulation (status ``failed`` with a message instead of an exception when the
    integrator or the assembly fails)
    """
    t_eval = np.asarray(t_eval, float)
    q0, qd0 = np.asarray(q0, float), np.asarray(qd0, float)
    f = system.f
    cars = list(cars)
    g = gains if gains is not None else CarPID(0.0, 0.0, 0.0)
    t_start = time.perf_counter()
    info = {"method": method, "rtol": rtol, "atol": atol, "formulation": formulation,
            "gains": {"kp": g.kp, "ki": g.ki, "kd": g.kd}, "nfev": 0}
    if formulation not in ("partitioning", "projection"):
        raise ValueError(f"formulation {formulation!r}: use 'partitioning' or 'projection'")
    drift = np.zeros(len(t_eval))
    opts = dict(method=method, rtol=rtol, atol=atol, first_step=first_step)
    try:
        if formulation == "partitioning":
            mc = compiled_minimal(minimal if minimal is not None else parallel_minimal(system),
                                  warm=False)  # cold starts: see LoopPlant._invert_servo
            q, qd, Z = _partitioning(system, mc, feedforward, g, cars, q0, qd0, t_eval, info,
                                     opts)
        else:
            q, qd, Z = _projection(system, feedforward, g, cars, q0, qd0, t_eval, info, drift,
                                   opts)
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
        info["elapsed"] = time.perf_counter() - t_start
        return _failed(t_eval, f, formulation, str(exc), info)
    info["elapsed"] = time.perf_counter() - t_start
    u, u_ff, _ = _pid(g, feedforward, t_eval, q[:, cars], qd[:, cars], Z)
    ck = system.constraints(q, qd)
    res_p = np.abs(ck.c).max(axis=1)
    res_v = np.abs(ck.cd).max(axis=1)
    if formulation == "partitioning":
        drift = res_p.copy()
    r_ee = system.tree.point(q, qd, "end_effector").r
    if trajectory is not None:
        r_d = trajectory.end_effector(t_eval)
        e_ip, e_op, e_abs = path_errors(r_d, r_ee, trajectory.path.direction)
    else:
        r_d = np.full_like(r_ee, np.nan)
        e_abs = e_ip = e_op = np.full(len(t_eval), np.nan)
    return ParallelSimulation(t_eval, q, qd, u, u_ff, r_ee, r_d, e_abs, e_ip, e_op, res_p,
                              res_v, drift, formulation, "ok", "", info)


def _partitioning(system, mc, feedforward, g, cars, q0, qd0, t_eval, info, opts):
    """The minimal form Eq. (33) in q_i integrated at once; (q, qd, int e) on t_eval."""
    n = mc.f

    def rhs(t, x):
        X = np.atleast_2d(np.asarray(x, float).T)
        qi, qdi, z = X[:, :n], X[:, n:2 * n], X[:, 2 * n:]
        part, Mbar, kbar, gbar, Bbar = mc.reduce(qi, qdi)
        u, _, e = _pid(g, feedforward, t, part.q[:, cars], part.qd[:, cars], z)
        rr = gbar - kbar + np.einsum("bim,bm->bi", Bbar, u)
        qdd = np.linalg.solve(Mbar, rr[..., None])[..., 0]
        out = np.concatenate([qdi, qdd, e], axis=1)
        return out[0] if np.ndim(x) == 1 else out.T

    ind = mc.independent
    x0 = np.concatenate([q0[ind], qd0[ind], np.zeros(len(cars))])
    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), x0, t_eval=t_eval, vectorized=True,
                    **opts)
    info["nfev"] = int(sol.nfev)
    if sol.status != 0:
        raise RuntimeError(sol.message)
    part = mc.partition(sol.y[:n].T, sol.y[n:2 * n].T)
    return part.q, part.qd, sol.y[2 * n:].T


def _projection(system, feedforward, g, cars, q0, qd0, t_eval, info, drift, opts):
    """The projected DAE in all coordinates, projected back onto c = 0, C qd = 0 after
    every output interval (the drift before projection into ``drift``)."""
    f = system.f

    def rhs(t, x):
        X = np.atleast_2d(np.asarray(x, float).T)
        qq, qqd, z = X[:, :f], X[:, f:2 * f], X[:, 2 * f:]
        u, _, e = _pid(g, feedforward, t, qq[:, cars], qqd[:, cars], z)
        qdd, _ = system.projected_accelerations(qq, qqd, u)
        out = np.concatenate([qqd, qdd, e], axis=1)
        return out[0] if np.ndim(x) == 1 else out.T

    X = np.zeros((len(t_eval), 2 * f + len(cars)))
    X[0] = np.concatenate([q0, qd0, np.zeros(len(cars))])
    opts = dict(opts)
    for k in range(len(t_eval) - 1):
        sol = solve_ivp(rhs, (t_eval[k], t_eval[k + 1]), X[k], vectorized=True, **opts)
        info["nfev"] += int(sol.nfev)
        if sol.status != 0:
            raise RuntimeError(f"at t = {t_eval[k]:.4g} s: {sol.message}")
        xe = sol.y[:, -1]
        drift[k + 1] = np.abs(system.residual(xe[:f])).max()
        qp, qdp = system.project(xe[:f], xe[f:2 * f])
        X[k + 1] = np.concatenate([qp, qdp, xe[2 * f:]])
        if len(sol.t) > 1:
            opts["first_step"] = min(max(float(np.diff(sol.t)[-1]), 1e-7),
                                     t_eval[k + 1] - t_eval[k])
    return X[:, :f], X[:, f:2 * f], X[:, 2 * f:]


def _failed(t_eval, f, formulation, message, info) -> ParallelSimulation:
    """A ParallelSimulation without a solution (NaN states), status ``failed``."""
    nT = len(t_eval)
    nan = np.full((nT, f), np.nan)
    n2 = np.full((nT, 2), np.nan)
    e = np.full(nT, np.inf)
    return ParallelSimulation(t_eval, nan, nan.copy(), n2, n2.copy(), n2.copy(), n2.copy(),
                              e, e.copy(), e.copy(), e.copy(), e.copy(), e.copy(),
                              formulation, "failed", message, info)
