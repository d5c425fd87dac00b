"""Desired end-effector motion: the ninth-order rest-to-rest polynomial and straight-line
paths along it (REFERENCE.md, the test trajectories). The output trajectory y_d that the
inverse models track comes from these by the rigid inverse kinematics
(relocate.kinematics).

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
    "PathTrajectory",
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
        """Distance (m) between the start and end positions (x, y)."""
        return float(np.hypot(*(np.subtract(self.end, self.start)[:2])))

    @property
    def dim(self) -> int:
        """Coordinates of a point of the path: 2 (x, y), 3 (x, y, phi) or the joints'."""
        return len(self.start)

    @property
    def direction(self) -> np.ndarray:
        """Unit vector along the path (of its positions x, y)."""
        d = np.subtract(self.end, self.start)[:2]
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

    def precise(self, t):
        """``__call__`` with s(tau) = 1 - s(1 - tau) for tau > 1/2: Horner's sum loses
        7e-14 in s near tau = 1, which the Hermite interpolation of the rigid inverse
        kinematics (relocate.kinematics.KinematicTrajectory) would amplify by ~60 / h^2
        in the accelerations."""
        t = np.asarray(t, float)
        T = self.tf - self.t0
        tau = (t - self.t0) / T
        late = tau > 0.5
        s, sd, sdd = rest_to_rest(np.where(late, 1.0 - tau, tau))
        s = np.where(late, 1.0 - s, s)
        sdd = np.where(late, -sdd, sdd)
        d = np.subtract(self.end, self.start)
        return (np.asarray(self.start, float) + s[:, None] * d, (sd / T)[:, None] * d,
                (sdd / T**2)[:, None] * d)


class WorkspaceError(ValueError):
    """A desired end-effector point (or pose, or joint configuration: ``what``) outside
    the workspace of the rigid kinematics, with its time ``t`` and ``point``."""

    def __init__(self, t: float, point, reason: str, what: str = "end-effector point"):
        self.t, self.point = float(t), tuple(float(x) for x in point)
        values = ", ".join(f"{x:.6g}" for x in self.point)
        unit = " m" if what == "end-effector point" else ""
        super().__init__(
            f"desired {what} ({values}){unit} at t = {self.t:.6g} s is outside the "
            f"workspace: {reason}")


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
