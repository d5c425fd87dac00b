"""The paths of a desired motion beyond the straight line: waypoints, an arc and a
user's samples, in the coordinates of the spec's task (the end-effector point (x, y),
the pose (x, y, phi) or the joint coordinates), and ``make_path``, which builds the path
of a spec's trajectory of any kind.

Every path is at rest before its ``t0`` and after its ``tf`` and is called as
``path(t) -> (p, pd, pdd)``, each (T, d); ``precise(t)`` gives the same values with the
rest-to-rest law evaluated from its nearer end (the nodes of
relocate.kinematics.KinematicTrajectory, whose Hermite interpolation differentiates them
twice, want the last bits). Continuity of p(t):

- ``line`` (relocate.trajectory.StraightLine), ``arc``, ``joint`` and the segments of
  ``waypoints`` with ``blend: rest``: the ninth-order rest-to-rest polynomial, C^4 at
  every rest (the first four derivatives vanish there) and polynomial in between;
- ``waypoints`` with ``blend: smooth`` and ``samples``: an interpolating spline of
  degree 9 through the points at their times with the first four derivatives zero at both
  ends: C^8 inside, C^4 at the two rests, so p and its first four derivatives exist and
  are continuous everywhere (at rest at the inner points it does not stop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import make_interp_spline

from ..trajectory import StraightLine, rest_to_rest

__all__ = ["Waypoints", "Arc", "SampledPath", "make_path", "rest_law", "chord_direction",
           "SPLINE_DEGREE", "REST_TOL", "ROUGHNESS_TOL"]

#: degree of the interpolating splines (smooth waypoints, samples): 9, so that with the
#: first four derivatives zero at both ends they are C^4 at the rests, like the
#: ninth-order polynomial
SPLINE_DEGREE = 9
#: largest speed between the first (last) two samples, relative to the samples' peak
#: speed, of samples that count as at rest at their ends (a ninth-order rest-to-rest
#: motion sampled at 5 points has 11 %, at 10 points 0.4 %)
REST_TOL = 0.2
#: largest change of the interpolant's peak acceleration, relative to it, when every
#: second sample is left out: more, and the samples are too rough (noisy or too sparse
#: for their motion) to give the accelerations the inverse model needs
ROUGHNESS_TOL = 0.1


def rest_law(tau):
    """The rest-to-rest polynomial s, ds/dtau, d^2s/dtau^2 at tau (held outside [0, 1]),
    evaluated from the nearer end (s(tau) = 1 - s(1 - tau) for tau > 1/2): Horner's sum
    loses 7e-14 near tau = 1, which the Hermite interpolation of the rigid inverse
    kinematics would amplify by ~60 / h^2 in the accelerations."""
    tau = np.asarray(tau, float)
    late = tau > 0.5
    s, sd, sdd = rest_to_rest(np.where(late, 1.0 - tau, tau))
    return np.where(late, 1.0 - s, s), sd, np.where(late, -sdd, sdd)


def chord_direction(start, end) -> np.ndarray:
    """The unit vector from the positions (x, y) of ``start`` to those of ``end``; the
    x axis when they coincide (a closed path)."""
    d = np.subtract(end, start)[:2].astype(float)
    n = float(np.linalg.norm(d))
    return d / n if n > 0 else np.array([1.0, 0.0])


class _Held:
    """Shared by the paths: rest outside [t0, tf], the chord direction, the dimension."""

    @property
    def dim(self) -> int:
        return len(self.start)

    @property
    def direction(self) -> np.ndarray:
        """Unit vector of the chord from the start's position to the end's."""
        return chord_direction(self.start, self.end)

    def precise(self, t):
        """``__call__`` (the paths below evaluate their law from its nearer end already)."""
        return self(t)


@dataclass(frozen=True)
class Waypoints(_Held):
    """A path through ``points`` (each of d coordinates) reached at ``times`` (s,
    increasing; the motion runs from times[0] to times[-1]).

    ``blend``: ``rest`` stops at every point (each segment the ninth-order rest-to-rest
    polynomial, a pick-and-place); ``smooth`` passes through the inner points without
    stopping (the degree-9 spline of the module docstring), at rest at the first and
    last point.
    """

    points: tuple
    times: tuple
    blend: str = "rest"
    _spline: object = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self):
        pts = tuple(tuple(float(x) for x in p) for p in self.points)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "times", tuple(float(x) for x in self.times))
        if self.blend == "smooth":
            object.__setattr__(self, "_spline", _rest_spline(self.times, pts))

    @property
    def t0(self) -> float:
        return self.times[0]

    @property
    def tf(self) -> float:
        return self.times[-1]

    @property
    def start(self):
        return self.points[0]

    @property
    def end(self):
        return self.points[-1]

    def __call__(self, t):
        """p, pd, pdd (T, d) at times t."""
        t = np.atleast_1d(np.asarray(t, float))
        if self._spline is not None:
            return _held_spline(self._spline, t, self.t0, self.tf)
        tk, P = np.asarray(self.times), np.asarray(self.points)
        k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
        T = tk[k + 1] - tk[k]
        s, sd, sdd = rest_law((t - tk[k]) / T)
        d = P[k + 1] - P[k]
        return (P[k] + s[:, None] * d, (sd / T)[:, None] * d, (sdd / T**2)[:, None] * d)


@dataclass(frozen=True)
class Arc(_Held):
    """A circular arc about ``centre`` (m) of ``radius`` (m) from ``start_angle`` to
    ``end_angle`` (rad, from the x axis; the sign of their difference is the sense), the
    angle on the ninth-order rest-to-rest law from ``t0`` to ``tf``. For the pose task
    ``phi`` = (start, end) of the orientation on the same law."""

    centre: tuple
    radius: float
    start_angle: float
    end_angle: float
    t0: float = 0.2
    tf: float = 1.2
    phi: tuple | None = None

    def _at(self, theta, phi):
        p = np.asarray(self.centre, float) + self.radius * np.array(
            [math.cos(theta), math.sin(theta)])
        return tuple(p.tolist()) + (() if phi is None else (float(phi),))

    @property
    def start(self):
        return self._at(self.start_angle, None if self.phi is None else self.phi[0])

    @property
    def end(self):
        return self._at(self.end_angle, None if self.phi is None else self.phi[1])

    def __call__(self, t):
        """p, pd, pdd (T, 2 or 3) at times t."""
        t = np.atleast_1d(np.asarray(t, float))
        T = self.tf - self.t0
        s, sd, sdd = rest_law((t - self.t0) / T)
        dth = self.end_angle - self.start_angle
        th, w, a = self.start_angle + s * dth, sd * dth / T, sdd * dth / T**2
        c, n = np.stack([np.cos(th), np.sin(th)], 1), np.stack([-np.sin(th), np.cos(th)], 1)
        R = self.radius
        p = np.asarray(self.centre, float) + R * c
        pd = R * w[:, None] * n
        pdd = R * a[:, None] * n - R * (w**2)[:, None] * c
        if self.phi is None:
            return p, pd, pdd
        dphi = self.phi[1] - self.phi[0]
        return (np.concatenate([p, (self.phi[0] + s * dphi)[:, None]], 1),
                np.concatenate([pd, (sd * dphi / T)[:, None]], 1),
                np.concatenate([pdd, (sdd * dphi / T**2)[:, None]], 1))


@dataclass(frozen=True)
class SampledPath(_Held):
    """A user's samples ``points`` (n, d) at times ``t`` (n,), at rest before t[0] and
    after t[-1], interpolated by the degree-9 spline of the module docstring (C^8 inside,
    C^4 at the rests).

    Raises ValueError (naming ``trajectory.points``) for samples that are not at rest at
    their ends (REST_TOL) or too rough for accelerations (ROUGHNESS_TOL).
    """

    t: tuple
    points: tuple
    _spline: object = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self):
        t = np.asarray(self.t, float)
        P = np.atleast_2d(np.asarray(self.points, float))
        object.__setattr__(self, "t", tuple(t.tolist()))
        object.__setattr__(self, "points", tuple(map(tuple, P.tolist())))
        check_samples(t, P)
        object.__setattr__(self, "_spline", _rest_spline(t, P))
        rough = roughness(t, P, self._spline)
        if rough > ROUGHNESS_TOL:
            raise ValueError(
                f"trajectory.points: the samples are too rough for the inverse model: the "
                f"peak acceleration of their interpolant changes by {100 * rough:.3g} % "
                f"(more than {100 * ROUGHNESS_TOL:g} %) when every second sample is left "
                "out; they are noisy or too sparse for their motion: sample finer or "
                "smooth them")

    t0 = property(lambda self: self.t[0])
    tf = property(lambda self: self.t[-1])
    start = property(lambda self: self.points[0])
    end = property(lambda self: self.points[-1])

    def __call__(self, t):
        """p, pd, pdd (T, d) at times t."""
        return _held_spline(self._spline, np.atleast_1d(np.asarray(t, float)), self.t0,
                            self.tf)


def _rest_spline(t, P):
    """The degree-9 interpolating spline through P (n, d) at t with the derivatives 1..4
    zero at both ends (for two points: the ninth-order rest-to-rest polynomial)."""
    P = np.asarray(P, float)
    rest = [(k, np.zeros(P.shape[1])) for k in range(1, 5)]
    return make_interp_spline(np.asarray(t, float), P, k=SPLINE_DEGREE,
                              bc_type=(rest, rest))


def _held_spline(spline, t, t0, tf):
    tc = np.clip(t, t0, tf)
    moving = ((t > t0) & (t < tf))[:, None]
    return spline(tc), spline(tc, 1) * moving, spline(tc, 2) * moving


def check_samples(t, P) -> None:
    """Times increasing, at least two samples, and the first and last two samples at
    rest (their speed at most REST_TOL of the samples' peak speed); ValueError naming
    the field otherwise."""
    if t.ndim != 1 or t.size < 2 or P.shape[0] != t.size:
        raise ValueError(f"trajectory: give as many samples as times, at least two "
                         f"({t.size} times, {P.shape[0]} samples)")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(f"trajectory.t: the times must increase (t[{k}] = {t[k]:.6g} s, "
                         f"t[{k + 1}] = {t[k + 1]:.6g} s)")
    if t.size < 3:
        return
    v = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.diff(t)
    peak = float(v.max())
    for where, k in (("start", 0), ("end", -1)):
        if peak > 0 and v[k] > REST_TOL * peak:
            raise ValueError(
                f"trajectory.points: the samples are not at rest at their {where}: the "
                f"{'first' if k == 0 else 'last'} two move at {v[k]:.4g} (m or rad) per s, "
                f"{100 * v[k] / peak:.3g} % of their peak speed (at most "
                f"{100 * REST_TOL:g} %); a motion from rest to rest starts and ends with "
                "zero velocity")


def roughness(t, P, spline) -> float:
    """How much the interpolant's acceleration depends on the sampling: the largest
    change of the acceleration at the samples when every second sample is left out,
    relative to the peak acceleration (0 for fewer than five samples)."""
    if t.size < 5:
        return 0.0
    keep = np.unique(np.r_[np.arange(0, t.size, 2), t.size - 1])
    half = _rest_spline(t[keep], P[keep])
    a, ah = spline(t, 2), half(t, 2)
    peak = float(np.abs(a).max())
    return float(np.abs(a - ah).max() / peak) if peak > 0 else 0.0


def make_path(tr):
    """The path of a spec's trajectory (relocate.systems.schema, any ``kind``), in the
    coordinates its kind and the task give: ``line`` and ``joint`` a StraightLine (the
    joint kind between joint configurations), ``waypoints`` Waypoints, ``arc`` Arc,
    ``samples`` SampledPath."""
    kind = getattr(tr, "kind", "line")
    if kind in ("line", "joint"):
        return StraightLine(tuple(tr.start), tuple(tr.end), tr.t0, tr.tf)
    if kind == "waypoints":
        return Waypoints(tuple(map(tuple, tr.points)), tuple(tr.times), tr.blend)
    if kind == "arc":
        return Arc(tuple(tr.centre), tr.radius, tr.start_angle, tr.end_angle, tr.t0,
                   tr.tf, None if tr.phi is None else tuple(tr.phi))
    if kind == "samples":
        return SampledPath(tuple(tr.t), tuple(map(tuple, tr.points)))
    raise ValueError(f"trajectory.kind: unknown kind {kind!r}")
