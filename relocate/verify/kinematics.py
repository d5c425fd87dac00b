"""Rigid kinematics of a ManipulatorSpec for the engine: body frames for given joint
coordinates (the project's conventions, relocate/model/system.py), the rigid loop
closure and the start configuration of a two-link arm. From the spec's data alone."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rot", "rigid_frames", "rigid_point", "frame_rates", "close_loops",
           "start_configuration"]


def rot(a: float) -> np.ndarray:
    """The planar rotation matrix (2, 2) of the angle ``a`` (rad)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def _ground_point(joint) -> np.ndarray:
    at = joint.at
    return np.array(at if isinstance(at, tuple | list) else (0.0, 0.0), float)


def rigid_frames(spec, q_r) -> list[tuple[np.ndarray, float]]:
    """(origin (2,), angle) of every body frame, the arms undeformed.

    Parameters
    ----------
    spec : ManipulatorSpec
    q_r : joint coordinates (n_r,): a revolute joint's angle relative to the attachment
        frame plus its ``angle``; a prismatic joint's slide along its ``axis``

    Returns
    -------
    list of (origin, angle) in body order
    """
    names = [b.name for b in spec.bodies]
    frames = []
    for i, b in enumerate(spec.bodies):
        j = b.joint
        if j.parent == "ground":
            P, beta = _ground_point(j), 0.0
        else:
            R, th = frames[names.index(j.parent)]
            P, beta = R + rot(th) @ np.array([float(j.at), 0.0]), th
        if j.kind == "revolute":
            frames.append((P, beta + j.angle + q_r[i]))
        else:
            d = rot(beta + j.axis) @ np.array([1.0, 0.0])
            frames.append((P + d * q_r[i], beta + j.angle))
    return frames


def rigid_point(spec, q_r, body: int, x: float) -> np.ndarray:
    """The point at ``x`` on the axis of body ``body`` (2,), the arms undeformed."""
    R, th = rigid_frames(spec, q_r)[body]
    return R + rot(th) @ np.array([x, 0.0])


def frame_rates(spec, q_r, qd_r, h: float = 1e-7):
    """(origin velocity (2,), angular velocity) of every body frame at (q_r, qd_r), by a
    forward difference of rigid_frames (exact up to O(h) for the rigid motion)."""
    q_r, qd_r = np.asarray(q_r, float), np.asarray(qd_r, float)
    f0, f1 = rigid_frames(spec, q_r), rigid_frames(spec, q_r + h * qd_r)
    return [((R1 - R0) / h, (t1 - t0) / h) for (R0, t0), (R1, t1) in zip(f0, f1, strict=True)]


def _loop_residual(spec, q):
    names = [b.name for b in spec.bodies]
    out = [rigid_point(spec, q, names.index(lp.body_a), lp.x_a)
           - rigid_point(spec, q, names.index(lp.body_b), lp.x_b) for lp in spec.loops]
    return np.concatenate(out) if out else np.zeros(0)


def close_loops(spec, q_r, tol: float = 1e-14) -> np.ndarray:
    """The joint coordinates nearest to ``q_r`` (Gauss-Newton, minimum-norm steps) that
    close every loop of the rigid model.

    Raises
    ------
    ValueError if the loops cannot be closed to 1e-10 m.
    """
    q = np.array(q_r, float)
    for _ in range(50):
        c = _loop_residual(spec, q)
        if c.size == 0 or np.abs(c).max() < tol:
            break
        J = np.empty((c.size, q.size))
        for k in range(q.size):
            dq = np.zeros_like(q)
            dq[k] = 1e-7
            J[:, k] = (_loop_residual(spec, q + dq) - c) / 1e-7
        q = q - np.linalg.pinv(J) @ c
    c = _loop_residual(spec, q)
    if c.size and np.abs(c).max() > 1e-10:
        raise ValueError("the start configuration does not close the kinematic loop")
    return q


def start_configuration(spec) -> np.ndarray:
    """Joint coordinates at the start of the spec's trajectory, by rigid inverse
    kinematics of a two-link arm (the serial presets and user arms of that topology).

    Two revolute joints in a chain from the ground, the end-effector on the second body:
    the arms taken rigid, the elbow on the branch where the second body's angle relative
    to the first lies in (0, pi) (the branch 0 < y2 < pi of the paper's Eq. (10) for the
    presets). Computed here from the spec alone, in closed form.

    Parameters
    ----------
    spec : ManipulatorSpec with a ``trajectory``

    Returns
    -------
    ndarray (2,), the joint coordinates (project convention, joint ``angle`` offsets
    removed)

    Raises
    ------
    ValueError for another topology (give the start by a feedforward CSV instead: its
    first row) or a start out of reach.
    """
    b = spec.bodies
    ok = (not spec.loops and spec.trajectory is not None and len(b) == 2
          and all(x.joint.kind == "revolute" for x in b) and b[0].joint.parent == "ground"
          and b[1].joint.parent == b[0].name and spec.end_effector.body == b[1].name
          and abs(spec.end_effector.y) == 0.0)
    if not ok:
        raise ValueError(f"{spec.name!r}: the start configuration is computed for two-link "
                         "arms only; give a feedforward CSV (its first row is the start)")
    P0 = _ground_point(b[0].joint)
    l1 = float(b[1].joint.at)
    l2 = b[1].length if spec.end_effector.x is None else float(spec.end_effector.x)
    target = np.asarray(spec.trajectory.start, float) - P0
    c = (float(target @ target) - l1**2 - l2**2) / (2 * l1 * l2)
    if not -1.0 <= c <= 1.0:
        raise ValueError(f"{spec.name!r}: the trajectory start {spec.trajectory.start} is out "
                         "of reach")
    gamma = math.acos(c)
    theta1 = math.atan2(target[1], target[0]) - math.atan2(l2 * math.sin(gamma),
                                                          l1 + l2 * math.cos(gamma))
    return np.array([theta1 - b[0].joint.angle, gamma - b[1].joint.angle])
