"""Desired trajectories: the ninth-order rest-to-rest polynomial, straight-line paths and
the rigid inverse kinematics of Eq. (10) that gives the output trajectory y_d.

All functions take arrays of times and are vectorised; derivatives are analytic.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def _horner(c, x):
    y = np.full_like(x, c[-1])
    for a in c[-2::-1]:
        y = y * x + a
    return y


def rest_to_rest(tau, derivatives: int = 2):
    """The ninth-order rest-to-rest polynomial on tau in [0, 1] and its derivatives.

    s(0) = 0, s(1) = 1, and the first four derivatives vanish at both ends. Outside
    [0, 1] it is held constant (0 before, 1 after). Returns a list
    ``[s, ds/dtau, ..., d^k s/dtau^k]`` for k = ``derivatives`` (at most 4).
    """
    if not 0 <= derivatives <= 4:
        raise ValueError("derivatives must be between 0 and 4")
    tau = np.asarray(tau, dtype=float)
    tc = np.clip(tau, 0.0, 1.0)
    inside = (tau > 0.0) & (tau < 1.0)
    out = []
    for d in range(derivatives + 1):
        val = _horner(_C9_DERIVATIVES[d], tc)
        out.append(val if d == 0 else np.where(inside, val, 0.0))
    return out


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


def _two_link_jac(y, l1, l2):
    y1, y12 = y[..., 0], y[..., 0] + y[..., 1]
    c1, s1, c12, s12 = np.cos(y1), np.sin(y1), np.cos(y12), np.sin(y12)
    J = np.empty(y.shape[:-1] + (2, 2))
    J[..., 0, 0] = l1 * c1 + l2 * c12
    J[..., 0, 1] = l2 * c12
    J[..., 1, 0] = l1 * s1 + l2 * s12
    J[..., 1, 1] = l2 * s12
    return J


def _solve2(J, b):
    """Solve the 2 x 2 systems J x = b (batched) by Cramer's rule."""
    det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
    x0 = (J[..., 1, 1] * b[..., 0] - J[..., 0, 1] * b[..., 1]) / det
    x1 = (J[..., 0, 0] * b[..., 1] - J[..., 1, 0] * b[..., 0]) / det
    return np.stack([x0, x1], axis=-1)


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
    r, rd, rdd = (np.atleast_2d(np.asarray(a, float)) for a in (r, rd, rdd))
    d2 = np.sum(r**2, axis=-1)
    c2 = (d2 - l1**2 - l2**2) / (2 * l1 * l2)
    bad = np.abs(c2) > 1.0 - margin
    if np.any(bad):
        i = int(np.argmax(bad))
        dist = np.sqrt(d2[i])
        raise WorkspaceError(
            t[i], r[i], f"distance {dist:.6g} m from joint 1 not within the reach "
            f"[{abs(l1 - l2):.6g}, {l1 + l2:.6g}] m (or too close to a singular pose)")
    sgn = 1.0 if branch == "positive" else -1.0
    y2 = sgn * np.arccos(c2)
    # r = l1 e(y1) + l2 e(y1 + y2) with e(a) = [sin a, -cos a]
    k1 = l1 + l2 * np.cos(y2)
    k2 = l2 * np.sin(y2)
    y1 = np.arctan2(r[:, 0], -r[:, 1]) - np.arctan2(k2, k1)
    y = np.stack([y1, y2], axis=-1)
    J = _two_link_jac(y, l1, l2)
    yd = _solve2(J, rd)
    # rdd = J ydd + Jdot yd
    y12d = yd[:, 0] + yd[:, 1]
    y1, y12 = y[:, 0], y[:, 0] + y[:, 1]
    a_loc = np.stack([
        -l1 * np.sin(y1) * yd[:, 0] ** 2 - l2 * np.sin(y12) * y12d**2,
        l1 * np.cos(y1) * yd[:, 0] ** 2 + l2 * np.cos(y12) * y12d**2,
    ], axis=-1)
    ydd = _solve2(J, rdd - a_loc)
    return y, yd, ydd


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
