"""Closed-form starting guesses of the rigid inverse kinematics
(relocate.kinematics.newton) for the paper's two machine types, recognised by their
topology: two revolute arms in series (Eq. (10)) and two cars on one rail with an arm
each and one loop (the parallel machine). Every other machine starts Newton from its
spec's joint configuration (and the homotopy); nothing requires these closed forms.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.constraints import ConstrainedSystem
from ..trajectory import WorkspaceError
from .closed_forms import long_arm_ik, rigid_closure, two_link_ik

__all__ = ["two_car_topology", "RigidStart"]


def _tree(system):
    return system.tree if isinstance(system, ConstrainedSystem) else system


def _two_link_guess(tree, point, t):
    """q_r from Eq. (10) (two_link_ik) for two revolute arms in series, or None."""
    j0, j1 = tree.joints
    ee = tree.points["end_effector"]
    if (j0.kind, j1.kind) != ("revolute", "revolute") or j1.parent != 0 or ee.body != 1:
        return None
    l1 = j1.at[0]
    l2, delta = math.hypot(ee.x, ee.y), math.atan2(ee.y, ee.x)
    p = np.subtract(point, j0.at)[None]
    z = np.zeros_like(p)
    y, _, _ = two_link_ik(np.full(1, t), p, z, z, l1, l2)
    # Eq. (10): arm 1 points along e(y1) = [sin y1, -cos y1], i.e. at the angle y1 - pi/2
    return np.array([y[0, 0] - math.pi / 2 - j0.angle, y[0, 1] - j1.angle - delta])


def two_car_topology(system):
    """``(car_a, car_b, arm_a, arm_b, pa, pb)`` (body indices, the loop's points on arm a
    and arm b) where ``system`` is two cars on one rail with an arm each, the end-effector
    on arm a and one loop to arm b (the paper's parallel machine, whose closed forms
    apply), else None."""
    if not isinstance(system, ConstrainedSystem) or len(system.loops) != 1:
        return None
    tree = system.tree
    if tree.n_r != 4:
        return None
    ee = tree.points["end_effector"]
    js = tree.joints
    arm_a = ee.body
    (lp,) = system.loops
    pa, pb = (lp.a, lp.b) if lp.a.body == arm_a else (lp.b, lp.a)
    if pa.body != arm_a:
        return None
    arm_b = pb.body
    car_a, car_b = js[arm_a].parent, js[arm_b].parent
    if min(car_a, car_b) < 0 or car_a == car_b:
        return None
    cars, arms = (js[car_a], js[car_b]), (js[arm_a], js[arm_b])
    if (any(c.kind != "prismatic" or c.parent >= 0 or c.axis != 0.0 for c in cars)
            or any(a.kind != "revolute" or a.at != (0.0, 0.0) for a in arms)
            or cars[0].at[1] != cars[1].at[1] or pa.y != 0.0 or pb.y != 0.0):
        return None
    return car_a, car_b, arm_a, arm_b, pa, pb


def _two_car_guess(system, point, t):
    """q_r from long_arm_ik and rigid_closure for two cars on one rail with an arm each,
    the end-effector on one arm and one loop to the other, or None."""
    topo = two_car_topology(system)
    if topo is None:
        return None
    car_a, car_b, arm_a, arm_b, pa, pb = topo
    tree = system.tree
    ee = tree.points["end_effector"]
    js = tree.joints
    cars, arms = (js[car_a], js[car_b]), (js[arm_a], js[arm_b])
    l_long, delta = math.hypot(ee.x, ee.y), math.atan2(ee.y, ee.x)
    p = np.subtract(point, cars[0].at)[None]
    z = np.zeros_like(p)
    qr, _, _ = long_arm_ik(np.full(1, t), p, z, z, l_long=l_long)
    s_a, alpha = qr[0, 0], qr[0, 1] - delta
    try:
        s_b, beta = rigid_closure(cars[0].at[0] + s_a - cars[1].at[0], alpha, pa.x, pb.x)
    except ValueError as exc:
        raise WorkspaceError(t, point, f"the loop cannot close: {exc}") from None
    q = np.zeros(tree.n_r)
    q[car_a], q[car_b] = s_a, float(s_b)
    q[arm_a] = alpha - cars[0].angle - arms[0].angle
    q[arm_b] = float(beta) - cars[1].angle - arms[1].angle
    return q


def _closed_form_guess(system, point, t=0.0, task: str = "end_effector"):
    """A starting guess of q_r at ``point`` from a closed form of the topology, or None."""
    tree = _tree(system)
    if task != "end_effector":
        return None
    if not isinstance(system, ConstrainedSystem) and tree.n_r == 2:
        return _two_link_guess(tree, point, t)
    if isinstance(system, ConstrainedSystem) and tree.n_r == 4 and len(system.loops) == 1:
        return _two_car_guess(system, point, t)
    return None


class RigidStart:
    """Newton's starting guesses from the rigid inverse kinematics of the spec (any
    topology): the rigid joint coordinates q_r of the node (1 ms apart on [t0, tf]) of
    the rigid trajectory whose key is nearest. Keys: the end-effector point (``key =
    "task"``, for the servo-constraints' target r_d) or the joint coordinates ``key``
    (indices, for the dependent coordinates of the minimal form given the independent
    ones). Nearest, not by time, so that a guess needs only the target; along a path the
    nodes keep the branch of the rigid solution."""

    def __init__(self, rigid, key="task"):
        t, q = rigid.nodes[0], rigid.nodes[1]
        self.q = np.asarray(q, float)
        self.keys = (rigid.end_effector(t) if isinstance(key, str)
                     else self.q[:, list(key)])

    def __call__(self, k) -> np.ndarray:
        """q_r (B, n_r) of the nodes nearest to the keys k (B, d)."""
        k = np.atleast_2d(np.asarray(k, float))
        diff = k[:, None, :] - self.keys[None]
        d = np.einsum("bnd,bnd->bn", diff, diff)
        return self.q[np.argmin(d, axis=1)]
