"""Verification simulation (paper Sec. 4): the full nonlinear model Eq. (1) driven by the
feedforward u_d of an inverse model plus a PID on the joint angles tracking q_r,d(t).

    M(q) qdd + k(q, qd) = g(q, qd) + B u,
    u = u_d(t) + K_p e + K_i int e dt + K_d de/dt,   e = q_r,d(t) - q_r

started from the inverse model's initial state q_d(0), qd_d(0). Because the inverse model
is exact, the feedback only compensates numerical errors (interpolation of u_d and the
integration error); without feedback the rigid coordinates are neutrally stable (free
joints) and the errors drift.

The feedforward u_d(t) and the references q_r,d(t), qd_r,d(t) are interpolated with cubic
splines (not-a-knot) through the inverse model's output grid: use a fine grid (1 ms or
less) for an accurate verification. The end-effector r_sim is taken from the full
deformed kinematics (``system.point``), the errors are split along the path direction
(e_ip), orthogonal to it (e_op), and e_abs = sqrt(e_ip^2 + e_op^2).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from ..defaults import PID_BANDWIDTH_HZ  # shown in the CLI's help
from ..inversion.classical import TrajectoryResultStatus
from ..inversion.normal_form import _input_matrix
from ..outputs import pose_of
from .common import path_errors

__all__ = [
    "PIDGains",
    "pid_gains",
    "SimulationResult",
    "simulate",
    "SIM_RTOL",
    "PID_BANDWIDTH_HZ",
]

#: relative tolerance of the verification integration (Radau)
SIM_RTOL = 1e-8


@dataclass(frozen=True)
class PIDGains:
    """Joint PID gain matrices (m x m): u_fb = kp e + ki int(e) + kd de/dt (N m/rad,
    N m/(rad s), N m s/rad); ``bandwidth_hz`` the design bandwidth (or None)."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    bandwidth_hz: float | None = None

    def to_dict(self) -> dict:
        return {"kp": self.kp.tolist(), "ki": self.ki.tolist(), "kd": self.kd.tolist(),
                "bandwidth_hz": self.bandwidth_hz}


def pid_gains(system, q0, bandwidth_hz: float = PID_BANDWIDTH_HZ,
              damping_ratio: float = 1.0, integral_ratio: float = 0.1) -> PIDGains:
    """PID gains from the rigid inertia seen by the joints.

    With ``J = M_rr(q0)`` (the rigid-coordinate block of the mass matrix at ``q0``, i.e.
    the arms taken as rigid), ``w = 2 pi bandwidth_hz`` and ``zeta = damping_ratio``:

        K_p = w^2 J,  K_d = 2 zeta w J,  K_i = integral_ratio w K_p = integral_ratio w^3 J,

    a critically damped rigid joint loop of bandwidth w with the integral action a decade
    below it (``integral_ratio = 0.1``). Modest gains (5 Hz by default): the feedforward is
    exact, the loop only removes numerical drift. The matrix gains are symmetric positive
    definite, so the collocated PD part is passive on the flexible arms whatever the
    bandwidth relative to the elastic modes (the serial preset's lowest mode with the
    joints held is at 1.5 Hz); the slow integral keeps the loop stable: for the serial
    preset at its start configuration the closed loop's least damped eigenvalue (that
    1.5 Hz mode) has Re = -0.14 1/s, the fastest (the light joint hubs against K_d)
    -1.05e4 1/s, hence the stiff integrator. Placing all three rigid poles at -w,
    (s + w)^3 with K_i = w^3 J, would destabilize the 1.5 Hz mode (Re = +0.03 1/s).
    """
    q0 = np.atleast_2d(np.asarray(q0, float))
    J = system.mass_matrix(q0)[0][: system.n_r, : system.n_r]
    w = 2.0 * np.pi * bandwidth_hz
    kp = w**2 * J
    return PIDGains(kp, integral_ratio * w * kp, 2.0 * damping_ratio * w * J, bandwidth_hz)


@dataclass
class SimulationResult(TrajectoryResultStatus):
    """Verification simulation along ``t`` (T,).

    ``q``, ``qd`` (T, f) simulated coordinates; ``u`` (T, m) total input, ``u_ff`` the
    interpolated feedforward u_d, ``u_fb`` the feedback part; ``r_sim`` (T, 2) simulated
    end-effector (full deformed kinematics), ``r_d`` desired; ``e_ip``, ``e_op``,
    ``e_abs`` (T,) errors r_d - r_sim along the path, orthogonal to it and absolute (m);
    ``y`` (T, m) the simulated output q_r + Gamma q_e, ``y_d`` the desired one;
    ``feedback_share`` (m,) max|u_fb| / max|u_ff| per input; ``status`` ``ok`` or
    ``failed`` (``message`` says why); ``info`` integrator data and gains. For the pose
    task ``e_phi`` (T,) the orientation error phi_d - phi (rad), and e_abs includes it
    weighed by the length l: sqrt(e_ip^2 + e_op^2 + (l e_phi)^2).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    u_ff: np.ndarray
    u_fb: np.ndarray
    r_sim: np.ndarray
    r_d: np.ndarray
    e_ip: np.ndarray
    e_op: np.ndarray
    e_abs: np.ndarray
    y: np.ndarray
    y_d: np.ndarray
    feedback: bool
    feedback_share: np.ndarray
    status: str = "ok"
    message: str = ""
    info: dict = field(default_factory=dict)
    e_phi: np.ndarray | None = None

    def summary(self) -> dict:
        """JSON-able maxima (m, N m) and integrator data."""
        out = {
            "status": self.status,
            "message": self.message,
            "feedback": self.feedback,
            "max_e_abs_m": float(np.max(self.e_abs)),
            "max_e_ip_m": float(np.max(np.abs(self.e_ip))),
            "max_e_op_m": float(np.max(np.abs(self.e_op))),
            "peak_input": np.max(np.abs(self.u), axis=0).tolist(),
            "feedback_share": self.feedback_share.tolist(),
            **{k: v for k, v in self.info.items() if k != "gains"},
        }
        if self.e_phi is not None:
            out["max_e_phi_rad"] = float(np.max(np.abs(self.e_phi)))
        return out


def _path_direction(trajectory):
    if getattr(trajectory, "direction", None) is not None:
        return np.asarray(trajectory.direction, float)
    path = getattr(trajectory, "path", None)
    if path is not None and hasattr(path, "direction"):
        return np.asarray(path.direction, float)
    r = trajectory.end_effector(np.array([0.0, trajectory.horizon]))
    d = r[1] - r[0]
    return d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([1.0, 0.0])


def simulate(system, inversion, trajectory, *, feedback: bool = True,
             gains: PIDGains | None = None, bandwidth_hz: float = PID_BANDWIDTH_HZ,
             rtol: float = SIM_RTOL, atol=None, method: str = "Radau",
             t_eval=None, max_step: float | None = None,
             pose_length: float | None = None) -> SimulationResult:
    """Simulate the full model with the feedforward of ``inversion`` (and the joint PID).

    Parameters
    ----------
    system : the multibody model
    inversion : InversionResult (ok) with the grid ``t``, u_d ``u``, ``q``, ``qd``
    trajectory : the desired trajectory (``end_effector(t)``, ``path.direction``)
    feedback : add the joint PID (False: feedforward only)
    gains : PID gains (default: pid_gains at the initial state for ``bandwidth_hz``)
    rtol : relative tolerance of the integrator (default 1e-8)
    atol : absolute tolerance, scalar or per state [q, qd, int e] (default: ``rtol``
        times the largest magnitude of each coordinate along the inverse model, at least
        1e-3 of its block's largest, so that it is a relative accuracy per coordinate)
    method : solve_ivp method; ``Radau`` (implicit, L-stable, for the stiff elastic
        modes; its finite-difference Jacobian is one vectorised call) or ``BDF``
    t_eval : output times (default: the inversion grid)
    max_step : largest integrator step (s); default unbounded
    pose_length : for the pose task, the length l (m) weighing the orientation error in
        e_abs (``trajectory.pose`` gives phi_d); None: the end-effector point only

    Returns
    -------
    SimulationResult (status ``failed`` with a message when the integration fails).
    """
    t_start = time.perf_counter()
    if not inversion.ok:
        raise ValueError(f"the inverse model did not succeed ({inversion.status}): "
                         f"{inversion.message}")
    n_r, f = system.n_r, system.f
    tg = np.asarray(inversion.t, float)
    t_eval = tg if t_eval is None else np.asarray(t_eval, float)
    uff = CubicSpline(tg, inversion.u, axis=0)
    qrd = CubicSpline(tg, inversion.q[:, :n_r], axis=0)
    qrdd = CubicSpline(tg, inversion.qd[:, :n_r], axis=0)
    q0, qd0 = inversion.q[0], inversion.qd[0]
    gains = gains or pid_gains(system, q0, bandwidth_hz)
    B = _input_matrix(system, q0[None])[0]
    use_fb = bool(feedback)

    def control(t, q, qd, xi):
        u = uff(t)
        if not use_fb:
            return u, np.zeros_like(u)
        e = qrd(t) - q[..., :n_r]
        ed = qrdd(t) - qd[..., :n_r]
        fb = e @ gains.kp.T + xi @ gains.ki.T + ed @ gains.kd.T
        return u + fb, fb

    def rhs(t, x):
        X = np.atleast_2d(np.asarray(x).T)
        q, qd, xi = X[:, :f], X[:, f:2 * f], X[:, 2 * f:]
        u, _ = control(t, q, qd, xi)
        M, k, g = system.dynamics(q, qd)
        qdd = np.linalg.solve(M, (g - k + u @ B.T)[..., None])[..., 0]
        e = qrd(t) - q[:, :n_r]
        out = np.concatenate([qd, qdd, e], axis=1)
        return out[0] if np.ndim(x) == 1 else out.T

    x0 = np.concatenate([q0, qd0, np.zeros(n_r)])
    if atol is None:
        atol = _relative_atol(inversion, rtol, n_r, f)
    typ_x = np.maximum(np.abs(x0), np.atleast_1d(atol) / rtol)
    jac = _fd_jacobian(rhs, typ_x)

    opts = {} if max_step is None else {"max_step": max_step}
    if method in ("Radau", "BDF"):
        opts["jac"] = jac
    info = {"integrator": method, "rtol": rtol, "atol": np.atleast_1d(atol).tolist(),
            "feedback": use_fb, "gains": gains.to_dict() if use_fb else None,
            "interpolation": "cubic spline on the inverse-model grid",
            "grid_dt": float(np.median(np.diff(tg)))}
    with np.errstate(all="ignore"):
        try:
            sol = solve_ivp(rhs, (tg[0], tg[-1]), x0, method=method, t_eval=t_eval,
                            rtol=rtol, atol=atol, vectorized=True, **opts)
            message = sol.message if sol.status != 0 else ""
            failed = sol.status != 0 or not np.all(np.isfinite(sol.y))
        except (ValueError, np.linalg.LinAlgError) as exc:
            sol, failed, message = None, True, f"integration failed: {exc}"
    info["seconds"] = time.perf_counter() - t_start
    r_d = trajectory.end_effector(t_eval)
    y_d = trajectory(t_eval)[0]
    if failed:
        return _failed(t_eval, system, n_r, uff(t_eval), r_d, y_d, use_fb,
                       message or "integration failed", info)
    info.update(nfev=int(sol.nfev), njev=int(sol.njev), nlu=int(sol.nlu))
    X = sol.y.T
    q, qd, xi = X[:, :f], X[:, f:2 * f], X[:, 2 * f:]
    u, fb = control(t_eval, q, qd, xi)
    u_ff = uff(t_eval)
    r_sim = system.point(q, qd).r
    e_ip, e_op, e_abs = path_errors(r_d, r_sim, _path_direction(trajectory))
    G = inversion.Gamma
    y = q[:, :n_r] + q[:, n_r:] @ G.T
    share = np.max(np.abs(fb), axis=0) / np.maximum(np.max(np.abs(u_ff), axis=0), 1e-300)
    e_phi = None
    if pose_length is not None:
        e_phi = trajectory.pose(t_eval)[:, 2] - pose_of(system, q)[:, 2]
        e_abs = np.sqrt(e_abs**2 + (pose_length * e_phi) ** 2)
    return SimulationResult(t_eval, q, qd, u, u_ff, fb, r_sim, r_d, e_ip, e_op, e_abs, y,
                            y_d, use_fb, share, info=info, e_phi=e_phi)


def _relative_atol(inversion, rtol, n_r, f) -> np.ndarray:
    """``rtol`` times the largest magnitude of each coordinate along the inverse model, at
    least 1e-3 of its block's largest: a relative accuracy per coordinate of the state
    [q, qd, int e]."""
    typ = np.concatenate([np.abs(inversion.q).max(0), np.abs(inversion.qd).max(0)])
    blocks = [slice(0, n_r), slice(n_r, f), slice(f, f + n_r), slice(f + n_r, 2 * f)]
    for b in blocks:
        typ[b] = np.maximum(typ[b], 1e-3 * max(typ[b].max(), 1e-12))
    return rtol * np.concatenate([typ, np.full(n_r, 1e-3)])


def _fd_jacobian(rhs, typ_x):
    """Radau's Jacobian by forward differences, every column in one vectorised call of
    ``rhs`` (steps relative to max(|x|, typ_x))."""
    eps_fd = np.sqrt(np.finfo(float).eps)

    def jac(t, x):
        h = eps_fd * np.maximum(np.abs(x), typ_x)
        X = np.repeat(x[:, None], x.size + 1, axis=1)
        X[np.arange(x.size), 1 + np.arange(x.size)] += h
        F = rhs(t, X)
        return (F[:, 1:] - F[:, :1]) / h[None, :]

    return jac


def _failed(t_eval, system, n_r, u_ff, r_d, y_d, feedback, message, info):
    """A SimulationResult without a solution (NaN states), status ``failed``."""
    nT, f, m = t_eval.size, system.f, system.m
    nan = np.full
    return SimulationResult(
        t_eval, nan((nT, f), np.nan), nan((nT, f), np.nan), nan((nT, m), np.nan), u_ff,
        nan((nT, m), np.nan), nan((nT, 2), np.nan), r_d, nan(nT, np.nan), nan(nT, np.nan),
        nan(nT, np.nan), nan((nT, n_r), np.nan), y_d, feedback, nan(m, np.nan),
        status="failed", message=message, info=info)

