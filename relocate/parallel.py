"""Rigid kinematics and desired trajectories of the parallel manipulator (paper Sec. 7).

The rigid end-effector of the long arm (Eq. (57) with w = 0) is

    y = [s1, 0] + R(alpha) [l_long, 0] = [s1 + l_long cos alpha, l_long sin alpha],

so its inverse kinematics is unique on a branch of alpha: alpha = arcsin(y2 / l_long)
(``right``: cos alpha > 0, the paper's, or ``left``), s1 = y1 - l_long cos alpha, with
analytic first and second derivatives. The loop then fixes s2 and beta
(relocate.systems.parallel.rigid_closure).

Two desired trajectories are built from the straight test path of the spec:

- ``EndEffectorTrajectory``: y_d(t) = r_d(t), the target of the servo-constraints
  h = y(q; w) - y_d(t) of Eq. (35b) with the weighted output Eq. (57);
- ``RigidOutputTrajectory``: y_d(t) = [s1_d, alpha_d](t) by the rigid inverse kinematics,
  the target of the linearly combined output y1 = s1, y2 = alpha + Gamma q_e of Eq. (34).

All functions are vectorised over times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .systems.parallel import L_LONG, L_SHORT, X_LOOP_LONG
from .trajectory import PathTrajectory, StraightLine, WorkspaceError

__all__ = [
    "long_arm_ik",
    "long_arm_fk",
    "EndEffectorTrajectory",
    "RigidOutputTrajectory",
    "parallel_trajectories",
    "rigid_configuration",
    "deformed_closure",
]


def long_arm_fk(s1, alpha, l_long: float = L_LONG):
    """y = [s1 + l cos alpha, l sin alpha] (..., 2): Eq. (57) with w = 0."""
    s1, alpha = np.asarray(s1, float), np.asarray(alpha, float)
    return np.stack([s1 + l_long * np.cos(alpha), l_long * np.sin(alpha)], axis=-1)


def long_arm_ik(t, r, rd, rdd, l_long: float = L_LONG, branch: str = "right",
                margin: float = 1e-6):
    """Rigid inverse kinematics of the long arm with analytic derivatives.

    Parameters
    ----------
    t : times (T,) (for error messages only)
    r, rd, rdd : end-effector position, velocity, acceleration (T, 2)
    l_long : arm length from the car-1 joint to the end-effector (m)
    branch : ``right`` (cos alpha > 0, -90 < alpha < 90 deg) or ``left``
    margin : smallest |cos alpha| accepted (alpha = +-90 deg is singular: s1 and alpha
        then move the end-effector in the same direction)

    Returns
    -------
    qr, qrd, qrdd : (T, 2) arrays of [s1, alpha] and their first two time derivatives

    Raises
    ------
    WorkspaceError naming the first time and point out of reach (|y2| > l_long) or at the
    singular pose.
    """
    t = np.atleast_1d(np.asarray(t, float))
    r, rd, rdd = (np.atleast_2d(np.asarray(a, float)) for a in (r, rd, rdd))
    ratio = r[:, 1] / l_long
    bad = np.abs(ratio) > np.sqrt(1.0 - margin**2)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise WorkspaceError(t[i], r[i], f"|y| = {abs(r[i, 1]):.6g} m is beyond the long "
                             f"arm's reach {l_long:.6g} m (or at the singular pose alpha = "
                             "+-90 deg)")
    if branch not in ("right", "left"):
        raise ValueError(f"branch {branch!r}: use 'right' or 'left'")
    a = np.arcsin(ratio)
    if branch == "left":
        a = np.pi - a
    ca, sa = np.cos(a), np.sin(a)
    s1 = r[:, 0] - l_long * ca
    ad = rd[:, 1] / (l_long * ca)
    s1d = rd[:, 0] + l_long * sa * ad
    # y2dd = l (cos a add - sin a ad^2); y1dd = s1dd - l (sin a add + cos a ad^2)
    add = (rdd[:, 1] + l_long * sa * ad**2) / (l_long * ca)
    s1dd = rdd[:, 0] + l_long * (sa * add + ca * ad**2)
    return (np.stack([s1, a], -1), np.stack([s1d, ad], -1), np.stack([s1dd, add], -1))


@dataclass(frozen=True)
class EndEffectorTrajectory(PathTrajectory):
    """Desired end-effector trajectory y_d(t) = r_d(t): the target of the weighted output
    of Eq. (57) in the servo-constraints h(q, t) = y(q; w) - y_d(t) (Eq. (35b)).

    ``__call__(t)`` returns ``(y, yd, ydd)`` each (T, 2); ``end_effector(t)`` returns r_d;
    ``rigid(t)`` returns the rigid inverse kinematics ``(qr, qrd, qrdd)`` of [s1, alpha].
    """

    path: StraightLine
    l_long: float = L_LONG
    horizon: float = 1.6
    branch: str = "right"

    def __call__(self, t):
        return self.path(np.atleast_1d(np.asarray(t, float)))

    def rigid(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        return long_arm_ik(t, *self.path(t), l_long=self.l_long, branch=self.branch)


@dataclass(frozen=True)
class RigidOutputTrajectory(PathTrajectory):
    """y_d(t) = [s1_d, alpha_d](t) by the rigid inverse kinematics of the long arm: the
    target of the linearly combined output of Eq. (34) (y1 = s1, y2 = alpha + Gamma q_e).
    Interface of relocate.trajectory.OutputTrajectory."""

    path: StraightLine
    l_long: float = L_LONG
    horizon: float = 1.6
    branch: str = "right"

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        return long_arm_ik(t, *self.path(t), l_long=self.l_long, branch=self.branch)


def parallel_trajectories(spec, branch: str = "right"):
    """``(EndEffectorTrajectory, RigidOutputTrajectory)`` of a parallel-manipulator spec
    (its straight test path; l_long from the end-effector station)."""
    if spec.trajectory is None:
        raise ValueError(f"the spec {spec.name!r} has no trajectory")
    tr = spec.trajectory
    path = StraightLine(tuple(tr.start), tuple(tr.end), tr.t0, tr.tf)
    l_long = spec.end_effector.x if spec.end_effector.x is not None else L_LONG
    return (EndEffectorTrajectory(path, l_long, tr.horizon, branch),
            RigidOutputTrajectory(path, l_long, tr.horizon, branch))


def rigid_configuration(system, r, branch: str = "right", l_long: float = L_LONG,
                        x_loop: float = X_LOOP_LONG, l_short: float = L_SHORT) -> np.ndarray:
    """Consistent configurations q (T, f) of the rigid model (q_e = 0) with the rigid
    end-effector at the points r (T, 2): [s1, alpha] by the inverse kinematics, [s2, beta]
    by the closure on the 90-180 deg branch."""
    from .systems.parallel import rigid_closure

    r = np.atleast_2d(np.asarray(r, float))
    z = np.zeros_like(r)
    qr, _, _ = long_arm_ik(np.zeros(len(r)), r, z, z, l_long, branch)
    s2, beta = rigid_closure(qr[:, 0], qr[:, 1], x_loop, l_short)
    q = np.zeros((len(r), system.f))
    q[:, 0], q[:, 1], q[:, 2], q[:, 3] = qr[:, 0], s2, qr[:, 1], beta
    return q


def deformed_closure(s1, alpha, S_loop_long, qe_long, S_tip_short, qe_short,
                     x_loop: float = X_LOOP_LONG, l_short: float = L_SHORT):
    """Closed-form s2 and beta (90-180 deg branch) that close the loop of the *deformed*
    arms: the short arm's deformed end ``[l_short, 0] + S_tip_short q_e`` (its frame)
    meets the long arm's deformed point ``[x_loop, 0] + S_loop_long q_e`` (its frame).

    Arrays: s1, alpha (B,); S_* (2, n); qe_* (B, n). Used as the starting guess of the
    Newton iterations (exact up to rounding, since the arms' shapes enter linearly).
    """
    s1, alpha = np.atleast_1d(s1), np.atleast_1d(alpha)
    pl = np.array([x_loop, 0.0]) + np.atleast_2d(qe_long) @ np.asarray(S_loop_long).T
    ca, sa = np.cos(alpha), np.sin(alpha)
    px = s1 + ca * pl[:, 0] - sa * pl[:, 1]
    py = sa * pl[:, 0] + ca * pl[:, 1]
    ps = np.array([l_short, 0.0]) + np.atleast_2d(qe_short) @ np.asarray(S_tip_short).T
    rho = np.hypot(ps[:, 0], ps[:, 1])
    phi = np.arctan2(ps[:, 1], ps[:, 0])
    ratio = np.clip(py / rho, -1.0, 1.0)
    ang = np.pi - np.arcsin(ratio)  # beta + phi on the 90-180 deg branch
    beta = ang - phi
    s2 = px - rho * np.cos(ang)
    return s2, beta
