"""Closed-form kinematics of the two machine types of the paper, with every length an
argument (no preset's geometry): the rigid two-link arm of Eq. (10) and its inverse, the
long arm on car 1 of Eq. (57) with w = 0 and its inverse, and the closure of the loop
between the two arms (rigid and deformed). relocate.kinematics.newton solves the same
equations from the model for any machine; these closed forms are its starting guesses
and its test oracles.
"""

from __future__ import annotations

import numba
import numpy as np

from ..trajectory import WorkspaceError

__all__ = ["two_link_fk", "two_link_ik", "long_arm_fk", "long_arm_ik", "rigid_closure",
           "deformed_closure"]


def two_link_fk(y, l1: float, l2: float):
    """Eq. (10): r(y) = [l1 sin y1 + l2 sin(y1 + y2), -l1 cos y1 - l2 cos(y1 + y2)]."""
    y = np.asarray(y, dtype=float)
    y1, y12 = y[..., 0], y[..., 0] + y[..., 1]
    return np.stack([l1 * np.sin(y1) + l2 * np.sin(y12), -l1 * np.cos(y1) - l2 * np.cos(y12)],
                    axis=-1)


def two_link_ik(t, r, rd, rdd, l1: float, l2: float, branch: str = "positive",
                margin: float = 1e-6):
    """Rigid inverse kinematics of Eq. (10) with analytic derivatives.

    Parameters
    ----------
    t : times (T,) (only for error messages)
    r, rd, rdd : end-effector position, velocity, acceleration (T, 2)
    l1, l2 : link lengths (m)
    branch : ``positive`` for 0 < y2 < pi (the paper's), ``negative`` for -pi < y2 < 0
    margin : smallest |sin y2| accepted (a singular configuration is an error)

    Returns
    -------
    y, yd, ydd : (T, 2) output trajectory and its first two derivatives

    Raises
    ------
    WorkspaceError naming the first time and point out of reach.
    """
    t = np.atleast_1d(np.asarray(t, float))
    r, rd, rdd = (np.ascontiguousarray(np.atleast_2d(np.asarray(a, float)))
                  for a in (r, rd, rdd))
    sgn = 1.0 if branch == "positive" else -1.0
    y, yd, ydd, bad = _two_link_ik(r, rd, rdd, float(l1), float(l2), sgn, float(margin))
    if np.any(bad):
        i = int(np.argmax(bad))
        dist = np.hypot(*r[i])
        raise WorkspaceError(
            t[i], r[i], f"distance {dist:.6g} m from joint 1 not within the reach "
            f"[{abs(l1 - l2):.6g}, {l1 + l2:.6g}] m (or too close to a singular pose)")
    return y, yd, ydd


@numba.njit(cache=True)
def _two_link_ik(r, rd, rdd, l1, l2, sgn, margin):  # pragma: no cover - compiled
    """The closed-form two-link inverse kinematics per point (see two_link_ik):
    r = l1 e(y1) + l2 e(y1 + y2) with e(a) = [sin a, -cos a], then rd = J yd and
    rdd = J ydd + Jdot yd solved by Cramer's rule."""
    n = r.shape[0]
    y, yd, ydd = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    bad = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        c2 = (r[i, 0] ** 2 + r[i, 1] ** 2 - l1**2 - l2**2) / (2.0 * l1 * l2)
        if abs(c2) > 1.0 - margin:
            bad[i] = True
            continue
        y2 = sgn * np.arccos(c2)
        y1 = np.arctan2(r[i, 0], -r[i, 1]) - np.arctan2(l2 * np.sin(y2), l1 + l2 * np.cos(y2))
        c1, s1, c12, s12 = np.cos(y1), np.sin(y1), np.cos(y1 + y2), np.sin(y1 + y2)
        J00, J01 = l1 * c1 + l2 * c12, l2 * c12
        J10, J11 = l1 * s1 + l2 * s12, l2 * s12
        det = J00 * J11 - J01 * J10
        v0 = (J11 * rd[i, 0] - J01 * rd[i, 1]) / det
        v1 = (J00 * rd[i, 1] - J10 * rd[i, 0]) / det
        w12 = v0 + v1
        b0 = rdd[i, 0] - (-l1 * s1 * v0**2 - l2 * s12 * w12**2)
        b1 = rdd[i, 1] - (l1 * c1 * v0**2 + l2 * c12 * w12**2)
        y[i, 0], y[i, 1] = y1, y2
        yd[i, 0], yd[i, 1] = v0, v1
        ydd[i, 0] = (J11 * b0 - J01 * b1) / det
        ydd[i, 1] = (J00 * b1 - J10 * b0) / det
    return y, yd, ydd, bad


def long_arm_fk(s1, alpha, l_long: float):
    """y = [s1 + l cos alpha, l sin alpha] (..., 2): Eq. (57) with w = 0."""
    s1, alpha = np.asarray(s1, float), np.asarray(alpha, float)
    return np.stack([s1 + l_long * np.cos(alpha), l_long * np.sin(alpha)], axis=-1)


def long_arm_ik(t, r, rd, rdd, l_long: float, branch: str = "right",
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


def rigid_closure(s1, alpha, x_loop: float, l_short: float):
    """Closed-form loop closure of the rigid model: s2 and beta (branch 90-180 deg) such
    that the short arm's end meets the long arm at ``x_loop``; arrays broadcast.

    Raises ValueError where the short arm cannot reach (|y| of the loop point > l_short).
    """
    s1, alpha = np.asarray(s1, float), np.asarray(alpha, float)
    px = s1 + x_loop * np.cos(alpha)
    py = x_loop * np.sin(alpha)
    ratio = py / l_short
    if np.any(np.abs(ratio) > 1.0):
        raise ValueError("the short arm cannot reach the loop point (|y| > l_short)")
    beta = np.pi - np.arcsin(ratio)
    s2 = px - l_short * np.cos(beta)
    return s2, beta


def deformed_closure(s1, alpha, S_loop_long, qe_long, S_tip_short, qe_short,
                     x_loop: float, l_short: float):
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
