"""Desired trajectories: the ninth-order rest-to-rest polynomial, straight-line paths and
the rigid inverse kinematics of Eq. (10) that gives the output trajectory y_d.

All functions take arrays of times and are vectorised; derivatives are analytic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

__all__ = [
    "rest_to_rest",
    "StraightLine",
    "WorkspaceError",
    "two_link_ik",
    "two_link_fk",
    "OutputTrajectory",
    "PathTrajectory",
    "serial_output_trajectory",
]

# s(tau) = 126 tau^5 - 420 tau^6 + 540 tau^7 - 315 tau^8 + 70 tau^9
_C9 = np.array([0, 0, 0, 0, 0, 126.0, -420.0, 540.0, -315.0, 70.0])


def _derivative_coefficients(c, k):
    out = [np.asarray(c, float)]
    for _ in range(k):
        out.append(np.polynomial.polynomial.polyder(out[-1]))
    return out


_C9_DERIVATIVES = _derivative_coefficients(_C9, 4)


# (5, 10): row d = the coefficients of d^d s / dtau^d, zero-padded
_C9_TABLE = np.array([np.pad(c, (0, _C9.size - c.size)) for c in _C9_DERIVATIVES])


@numba.njit(cache=True)
def _rest_to_rest(table, tau, derivatives):  # pragma: no cover - compiled
    """Horner evaluation of the rows 0..derivatives of ``table``, held at the ends."""
    out = np.zeros((derivatives + 1, tau.size))
    nc = table.shape[1]
    for i in range(tau.size):
        x = min(max(tau[i], 0.0), 1.0)
        inside = 0.0 < tau[i] < 1.0
        for d in range(derivatives + 1):
            if d > 0 and not inside:
                continue
            y = table[d, nc - 1]
            for j in range(nc - 2, -1, -1):
                y = y * x + table[d, j]
            out[d, i] = y
    return out


def rest_to_rest(tau, derivatives: int = 2):
    """The ninth-order rest-to-rest polynomial on tau in [0, 1] and its derivatives.

    s(0) = 0, s(1) = 1, and the first four derivatives vanish at both ends. Outside
    [0, 1] it is held constant (0 before, 1 after). Returns a list
    ``[s, ds/dtau, ..., d^k s/dtau^k]`` for k = ``derivatives`` (at most 4).
    """
    if not 0 <= derivatives <= 4:
        raise ValueError("derivatives must be between 0 and 4")
    tau = np.asarray(tau, dtype=float)
    out = _rest_to_rest(_C9_TABLE, np.ascontiguousarray(tau.ravel()), derivatives)
    return [row.reshape(tau.shape) for row in out]


@dataclass(frozen=True)
class StraightLine:
    """End-effector path from ``start`` to ``end`` (m), the arc length following the
    rest-to-rest polynomial from ``t0`` to ``tf`` (s); at rest outside [t0, tf]."""

    start: tuple[float, float]
    end: tuple[float, float]
    t0: float = 0.2
    tf: float = 1.2

    @property
    def length(self) -> float:
        return float(np.hypot(*(np.subtract(self.end, self.start))))

    @property
    def direction(self) -> np.ndarray:
        """Unit vector along the path."""
        d = np.subtract(self.end, self.start)
        return d / np.linalg.norm(d)

    def __call__(self, t):
        """Position, velocity and acceleration (each shape t.shape + (2,)) at times t."""
        t = np.asarray(t, dtype=float)
        T = self.tf - self.t0
        s, sd, sdd = rest_to_rest((t - self.t0) / T)
        d = np.subtract(self.end, self.start)
        p0 = np.asarray(self.start, float)
        r = p0 + s[..., None] * d
        v = (sd / T)[..., None] * d
        a = (sdd / T**2)[..., None] * d
        return r, v, a


class WorkspaceError(ValueError):
    """A desired end-effector point outside the workspace of the rigid kinematics."""

    def __init__(self, t: float, point, reason: str):
        self.t, self.point = float(t), tuple(float(x) for x in point)
        super().__init__(
            f"desired end-effector point ({self.point[0]:.6g}, {self.point[1]:.6g}) m at "
            f"t = {self.t:.6g} s is outside the workspace: {reason}")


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


class PathTrajectory:
    """What every desired trajectory defined along a ``path`` (StraightLine) on
    ``[0, horizon]`` shares: the desired end-effector point, the motion's start and end
    times, and the output at rest. Subclasses define ``__call__(t) -> (y, yd, ydd)``."""

    def end_effector(self, t):
        """The desired end-effector point r_d (T, 2) at times t."""
        return self.path(np.atleast_1d(np.asarray(t, float)))[0]

    @property
    def t0(self) -> float:
        return self.path.t0

    @property
    def tf(self) -> float:
        return self.path.tf

    def rest(self, where: str = "start") -> np.ndarray:
        """The output y at the start or end rest configuration."""
        t = 0.0 if where == "start" else self.horizon
        return self(np.array([t]))[0][0]


@dataclass(frozen=True)
class OutputTrajectory(PathTrajectory):
    """A desired output trajectory y_d(t) defined through an end-effector path and a rigid
    inverse kinematics. ``__call__(t)`` returns ``(y, yd, ydd)`` each (T, m);
    ``end_effector(t)`` returns the desired point r_d (T, 2)."""

    path: StraightLine
    l1: float
    l2: float
    horizon: float = 1.6
    branch: str = "positive"

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        r, rd, rdd = self.path(t)
        return two_link_ik(t, r, rd, rdd, self.l1, self.l2, self.branch)


def serial_output_trajectory(system, spec) -> OutputTrajectory:
    """y_d for a two-arm serial manipulator: the spec's straight path through Eq. (10),
    with link lengths from joint 1 to joint 2 and from joint 2 to the end-effector."""
    from .outputs import serial_chain

    chain = serial_chain(system)
    if len(chain) != 2:
        raise ValueError("Eq. (10) is the kinematics of a two-arm manipulator; this system "
                         f"has {len(chain)} arms in its chain")
    if spec.trajectory is None:
        raise ValueError(f"the spec {spec.name!r} has no trajectory")
    l1 = system.joints[chain[1]].at[0]
    l2 = system.points["end_effector"].x
    tr = spec.trajectory
    path = StraightLine(tuple(tr.start), tuple(tr.end), tr.t0, tr.tf)
    return OutputTrajectory(path, l1, l2, horizon=tr.horizon)
