"""Desired trajectories from the spec's end-effector path: the output trajectory y_d(t)
of the rigid inverse kinematics (``KinematicTrajectory``: Eq. (10)'s y = q_r for the
serial arm, Eq. (34)'s [s1, alpha] for the parallel machine) and the end-effector
trajectory that the servo-constraints of Eq. (35b) track with the output of Eq. (57)
(``EndEffectorTrajectory``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..trajectory import PathTrajectory, StraightLine
from .newton import RigidKinematics, _tree, chain_coordinates, start_configuration
from .paths import chord_direction, make_path

__all__ = ["KinematicTrajectory", "EndEffectorTrajectory", "desired_trajectories", "GRID_DT",
           "path_task"]

#: largest node spacing (s) of KinematicTrajectory. Not finer: the truncation error falls
#: as h^6 (y), h^4 (ydd), but the nodes' rounding enters ydd as ~60 noise / h^2; on 1 s
#: motions ydd is best near 2 ms and 4 times worse at 0.5 ms than at 1 ms (measured).
GRID_DT = 1e-3

def _hermite_coefficients(h, q, qd, qdd):
    """Quintic Hermite polynomials between nodes (spacing h) of q, qd, qdd (n + 1, m) in
    s in [0, 1]: (n, 15, m), the coefficients of s^0..5 of y, s^0..4 of yd, s^0..3 of ydd."""
    P0, P1 = q[:-1], q[1:]
    V0, V1 = h * qd[:-1], h * qd[1:]
    A0, A1 = h**2 * qdd[:-1], h**2 * qdd[1:]
    D = P1 - P0
    c3 = 10 * D - 6 * V0 - 4 * V1 - 1.5 * A0 + 0.5 * A1
    c4 = -15 * D + 8 * V0 + 7 * V1 + 1.5 * A0 - A1
    c5 = 6 * D - 3 * V0 - 3 * V1 - 0.5 * A0 + 0.5 * A1
    c = np.stack([P0, V0, 0.5 * A0, c3, c4, c5], axis=1)
    k = np.arange(6.0)[None, :, None]
    cd = (k * c)[:, 1:]
    cdd = (k[:, :5] * cd)[:, 1:]
    return np.concatenate([c, cd / h, cdd / h**2], axis=1)


#: the powers of s of those 15 coefficients, and which of y, yd, ydd each belongs to
_POWERS = np.concatenate([np.arange(6.0), np.arange(5.0), np.arange(4.0)])
_ROWS = np.zeros((3, 15))
_ROWS[0, :6] = _ROWS[1, 6:11] = _ROWS[2, 11:] = 1.0


def _path_at(path, t):
    """p, pd, pdd (T, d) of the path at the nodes t, by its ``precise`` evaluation where
    it has one (StraightLine.precise: the rest-to-rest law from its nearer end)."""
    return getattr(path, "precise", path)(t)


@dataclass(frozen=True)
class KinematicTrajectory(PathTrajectory):
    """The desired output y_d(t) of a built machine by the rigid inverse kinematics
    along its end-effector path (interface of relocate.trajectory.OutputTrajectory:
    ``__call__(t) -> (y, yd, ydd)`` each (T, m), ``end_effector``, ``rest``, ``t0``, ``tf``).

    Parameters
    ----------
    system : the built model; path : StraightLine (or any path of
        relocate.kinematics.paths) in the coordinates of ``task``, at rest outside
        [t0, tf]
    horizon : end of the analysis horizon (s)
    coordinates : y = q_r[coordinates]; default ``chain_coordinates``: [alpha, beta]
        (Eq. (10)'s y = q_r + Gamma q_e at q_e = 0) serial, [s1, alpha] (Eq. (34)) parallel
    guess : (n_r,) guess at the path's start (the branch); default ``start_configuration``'s
    dt : largest node spacing (s) on [t0, tf]
    task : the coordinates of ``path``: ``end_effector`` (x, y), ``pose`` (x, y, phi) or
        ``joints`` (the actuated joints; the ``joint`` kind of trajectory)

    Notes
    -----
    Newton (``RigidKinematics.along``) runs once on the nodes; between them (q, qd, qdd)
    are the quintic Hermite interpolant, constant outside [t0, tf]. With dt = 1 ms,
    against the closed forms on the presets and both examples (tests/test_kinematics.py):
    y < 7e-14 (the closed forms' own path rounding), yd < 2e-11 and ydd < 5e-9 of their
    peaks; a call costs ~20 us (1 time) and ~50 us (100). ``dataclasses.replace`` solves
    again.
    """

    system: object = field(repr=False, compare=False)
    path: StraightLine
    horizon: float = 1.6
    coordinates: tuple[int, ...] | None = None
    guess: tuple[float, ...] | None = None
    dt: float = GRID_DT
    task: str = "end_effector"
    nodes: tuple = field(init=False, repr=False, compare=False)
    _coef: np.ndarray = field(init=False, repr=False, compare=False)
    _ycoef: np.ndarray = field(init=False, repr=False, compare=False)
    _h: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        kin = RigidKinematics(self.system, self.task)
        coords = (chain_coordinates(self.system) if self.coordinates is None
                  else tuple(int(i) for i in self.coordinates))
        if not all(0 <= i < kin.n_r for i in coords):
            raise ValueError(f"coordinates {coords} outside the {kin.n_r} joint coordinates")
        object.__setattr__(self, "coordinates", coords)
        if self.guess is not None:
            object.__setattr__(self, "guess", tuple(float(x) for x in self.guess))
        p = self.path
        q_start = start_configuration(self.system, p.start, self.guess, t=p.t0,
                                      task=self.task)
        n = max(1, math.ceil((p.tf - p.t0) / self.dt - 1e-9))
        t = np.linspace(p.t0, p.tf, n + 1)
        q, qd, qdd = kin.along(t, *_path_at(p, t), q_start)
        h = (p.tf - p.t0) / n
        object.__setattr__(self, "nodes", (t, q, qd, qdd))
        object.__setattr__(self, "_h", h)
        coef = _hermite_coefficients(h, q, qd, qdd)
        object.__setattr__(self, "_coef", coef)
        object.__setattr__(self, "_ycoef", np.ascontiguousarray(coef[:, :, coords]))

    @classmethod
    def from_spec(cls, spec, system=None, coordinates=None, guess=None,
                  dt: float = GRID_DT) -> KinematicTrajectory:
        """The trajectory of a spec's test path (``spec.trajectory`` of any kind, in the
        coordinates of ``spec.task``; the ``joint`` kind in the joints'); ``guess``
        defaults to the trajectory's own."""
        if spec.trajectory is None:
            raise ValueError(f"the spec {spec.name!r} has no trajectory")
        tr = spec.trajectory
        path = make_path(tr)
        system = spec.build() if system is None else system
        if guess is None:
            guess = getattr(tr, "guess", None)
        return cls(system, path, tr.horizon, coordinates, guess, dt, path_task(spec))

    def end_effector(self, t):
        """The desired end-effector point r_d (T, 2) at times t: the path's position,
        or for a path in joint coordinates the rigid end-effector of the joint motion."""
        t = np.atleast_1d(np.asarray(t, float))
        if self.task != "joints":
            return self.path(t)[0][:, :2]
        return _tree(self.system).point_position(self.configuration(t))

    def pose(self, t):
        """The desired pose (x, y, phi) (T, 3): the path's for the pose task, else the
        rigid end-effector and its body's axis angle along the joint motion."""
        t = np.atleast_1d(np.asarray(t, float))
        if self.task == "pose":
            return self.path(t)[0]
        tree = _tree(self.system)
        q = self.configuration(t)
        body = tree.points["end_effector"].body
        return np.concatenate([self.end_effector(t), tree.frame(q, body=body)[1][:, None]],
                              axis=1)

    @property
    def direction(self) -> np.ndarray:
        """Unit vector of the desired end-effector path's chord (start to end), along
        which e_ip is measured."""
        if self.task != "joints":
            return self.path.direction
        r = self.end_effector(np.array([0.0, self.horizon]))
        return chord_direction(r[0], r[1])

    def _interpolate(self, t, coef):
        """(y, yd, ydd) (T, m) of the piecewise polynomials ``coef`` (n, 15, m) at t."""
        t = np.atleast_1d(np.asarray(t, float))
        n = coef.shape[0]
        u = np.clip((t - self.path.t0) * (1.0 / self._h), 0.0, n)
        i = np.minimum(u.astype(np.intp), n - 1)
        P = np.power((u - i)[:, None], _POWERS)
        # at rest outside [t0, tf]: no rates (the polynomials are held at the ends)
        P[:, 6:] *= ((t > self.path.t0) & (t < self.path.tf))[:, None]
        out = (P[:, None, :] * _ROWS) @ coef[i]
        return out[:, 0], out[:, 1], out[:, 2]

    def pieces(self):
        """``(t0, tf, h, coef)`` of the output's quintic Hermite pieces, coef (n, 15, m):
        what ``__call__`` evaluates, for compiled callers
        (relocate.inversion.classical_compiled)."""
        return (float(self.path.t0), float(self.path.tf), float(self._h),
                np.ascontiguousarray(self._ycoef, dtype=float))

    def __call__(self, t):
        """y_d, yd_d, ydd_d (T, m) at times t (constant outside [t0, tf])."""
        return self._interpolate(t, self._ycoef)

    def joints(self, t):
        """All joint coordinates q_r, qd_r, qdd_r (T, n_r) of the rigid motion at t (for
        the parallel machine [s1, s2, alpha, beta]; ``__call__`` gives the outputs)."""
        return self._interpolate(t, self._coef)

    def configuration(self, t) -> np.ndarray:
        """The rigid configurations q (T, f) at t (q_e = 0): consistent (c = 0)."""
        q_r = self.joints(t)[0]
        q = np.zeros((q_r.shape[0], _tree(self.system).f))
        q[:, : q_r.shape[1]] = q_r
        return q


@dataclass(frozen=True)
class EndEffectorTrajectory(PathTrajectory):
    """Desired end-effector trajectory y_d(t) = r_d(t): the target of the weighted output
    of Eq. (57) in the servo-constraints h(q, t) = y(q; w) - y_d(t) (Eq. (35b)).
    ``__call__(t)`` returns ``(y, yd, ydd)`` each (T, 2); ``end_effector(t)`` returns r_d;
    ``branch`` names the branch of the closed-form starting guesses (``right``:
    cos alpha > 0); ``rigid`` the KinematicTrajectory of the same path (the rigid inverse
    kinematics, whose nodes start the Newton iterations of any loop topology), if known."""

    path: StraightLine
    horizon: float = 1.6
    branch: str = "right"
    rigid: object = field(default=None, repr=False, compare=False)

    def __call__(self, t):
        return self.path(np.atleast_1d(np.asarray(t, float)))


def path_task(spec) -> str:
    """The coordinates of a spec's trajectory: those of its task, or the joints' for a
    trajectory of kind ``joint``."""
    if getattr(spec.trajectory, "kind", "line") == "joint":
        return "joints"
    return getattr(spec, "task", "end_effector")


def desired_trajectories(spec, system=None, coordinates=None):
    """The desired trajectories of a spec's test path: a KinematicTrajectory of the rigid
    output (the joint coordinates ``coordinates``, default those of the end-effector's
    chain), and for a machine with
    loops also the EndEffectorTrajectory of the servo-constraints (the end-effector
    task along a line). Returns ``(output_trajectory, end_effector_trajectory or
    None)``."""
    system = spec.build() if system is None else system
    if spec.loops and (getattr(spec, "task", "end_effector") != "end_effector"
                       or getattr(spec.trajectory, "kind", "line") != "line"):
        raise ValueError(f"{spec.name!r}: a machine with kinematic loops tracks its "
                         "end-effector (task 'end_effector') along a line (trajectory kind "
                         "'line')")
    output = KinematicTrajectory.from_spec(spec, system, coordinates)
    if not spec.loops:
        return output, None
    return output, EndEffectorTrajectory(output.path, output.horizon, rigid=output)
