"""The servo-constraint inverse models (relocate.inversion.servo) of a machine with
kinematic loops: which coordinates the servo- and loop constraints drive, and Newton's
starting guesses.

For any topology the driven coordinates are all the joint coordinates (the task's 2 and
the loops' n_c equations for n_r = 2 + n_c of them; the spec's validation checks the
count) and the internal ones the elastic coordinates; Newton starts from the spec's own
rigid inverse kinematics (``RigidStart``: the rigid joint coordinates at the node of the
rigid trajectory nearest to the target). For the paper's two-car topology
(relocate.kinematics.two_car_topology) the closed forms of the rigid and the deformed
arms are the faster start (``closed_form_start``); nothing requires them.

``parallel_servo`` has the weighted output: Eq. (57) (relocate.outputs.WeightedOutput)
on the two-car machine, y = r_ee(q_r, W q_e) (relocate.outputs.scaled.ScaledPointOutput)
on any other; ``linear_servo`` the linearly combined output of Eq. (34) as
servo-constraint (relocate.outputs.LinearServoOutput).
"""

from __future__ import annotations

import numpy as np

from ..kinematics.closed_forms import deformed_closure
from ..kinematics.guesses import RigidStart
from ..kinematics.newton import chain_coordinates, two_car_topology
from ..model.constraints import ConstrainedSystem
from ..outputs.scaled import ScaledPointOutput
from ..outputs.weighted import LinearServoOutput, WeightedOutput
from .loop_output import LoopPointOutput, passive_joints
from .servo import ServoConstraintInversion

__all__ = ["closed_form_start", "parallel_servo", "linear_servo", "RigidStart",
           "rigid_of", "start_of"]


def rigid_of(system, trajectory):
    """The KinematicTrajectory (rigid inverse kinematics) of ``trajectory``: its own
    (``rigid`` of an EndEffectorTrajectory, or itself), else solved here on its path."""
    from ..kinematics.trajectories import KinematicTrajectory

    rigid = getattr(trajectory, "rigid", None)
    if rigid is None and hasattr(trajectory, "nodes"):
        rigid = trajectory
    if rigid is None:
        rigid = KinematicTrajectory(system, trajectory.path, trajectory.horizon)
    return rigid


def start_of(system, trajectory):
    """``make(out)`` -> ``guess(q, r_d)`` of the driven coordinates (all joint
    coordinates): closed_form_start on the two-car topology, else RigidStart."""
    if two_car_topology(system) is not None:
        return _two_car_start(system, trajectory)
    start = RigidStart(rigid_of(system, trajectory))

    def make(out):
        def guess(q, r):
            return start(r)

        return guess

    return make


def closed_form_start(system: ConstrainedSystem, trajectory):
    """``make(out)`` -> ``guess(q, r_d)``: the closed forms of _two_car_start on the
    two-car topology; on any other topology the rigid inverse kinematics' start
    (start_of, RigidStart), so that callers of this name work for every machine."""
    if two_car_topology(system) is None:
        return start_of(system, trajectory)
    return _two_car_start(system, trajectory)


def _two_car_start(system: ConstrainedSystem, trajectory):
    """Starting points for the Newton iterations of the parallel manipulator's driven
    coordinates: the output equation of Eq. (57) solved for s1 and alpha in closed form
    (the weighted deflection enters as an angle offset), then the closure of the deformed
    arms for s2 and beta (branch 90-180 deg).

    Returns ``make(out)``: for a WeightedOutput ``out``, the callable
    ``guess(q (B, f), r_d (B, 2)) -> [s1, s2, alpha, beta] (B, 4)``. The loop's shape data
    are computed once here, so a swarm can make one guess per weight vector cheaply.
    """
    lp = system.loops[0]
    tree = system.tree
    long_b, short_b = lp.b.body, lp.a.body
    S_long, _ = tree.bodies[long_b].shape_at(lp.b.x)
    S_short, _ = tree.bodies[short_b].shape_at(lp.a.x)
    sl_long, sl_short = tree.e_slices[long_b], tree.e_slices[short_b]
    branch = getattr(trajectory, "branch", "right")

    def make(out):
        def guess(q, r):
            # the output point in the arm's frame: [x, d], on the quadratic model
            # [x - 1/2 q_e^T Q_w q_e, d] (WeightedOutput.local)
            x, d = out.local(q[:, out.e_slice])
            rho = np.hypot(x, d)
            ang = np.arcsin(np.clip(r[:, 1] / rho, -1.0, 1.0))  # alpha + atan(d / x)
            if branch == "left":
                ang = np.pi - ang
            alpha = ang - np.arctan2(d, x)
            s1 = r[:, 0] - rho * np.cos(ang)
            s2, beta = deformed_closure(s1, alpha, S_long, q[:, sl_long], S_short,
                                        q[:, sl_short], lp.b.x, lp.a.x)
            return np.stack([s1, s2, alpha, beta], axis=1)

        return guess

    return make


def parallel_servo(system: ConstrainedSystem, trajectory, weights=0.0, frame: str = "secant",
                   **kwargs) -> ServoConstraintInversion:
    """The servo-constraint inverse model of the parallel manipulator with the output of
    Eq. (57): weights w over the long arm's shape functions (0 = rigid, 1 = end-effector)
    in the paper's ``secant`` frame through the loop joint (default) or the model's
    ``tangent`` frame (see WeightedOutput).

    With the tangent frame, w = 0 is non-minimum phase for this machine: holding the
    arm's direction *at its passive joint* through the loop force, which acts across the
    elastic link 1, is a non-collocated problem. The paper's rigid output is the secant
    one, whose zero dynamics are stable (case P1).

    The Newton iterations start from closed_form_start. Any other topology has the
    output of relocate.inversion.loop_output: ``secant`` the closed machine's
    end-effector with the elastic coordinates scaled (LoopPointOutput), ``tangent``
    the cut tree's r_ee(q_r, W q_e) (ScaledPointOutput); it starts from RigidStart.
    """
    if two_car_topology(system) is None:
        rigid = rigid_of(system, trajectory)
        q0 = rigid.configuration(np.array([0.0]))[0]
        kind = LoopPointOutput if frame == "secant" else ScaledPointOutput
        if frame not in ("secant", "tangent"):
            raise ValueError(f"frame {frame!r}: use 'secant' or 'tangent'")
        out = kind.at_start(system, q0, weights)
        kwargs.setdefault("guess", start_of(system, rigid)(out))
        return ServoConstraintInversion(system, out, trajectory, **kwargs)
    out = WeightedOutput.at_point(system, weights, frame=frame, x_s=system.loops[0].b.x)
    guess = closed_form_start(system, trajectory)(out)
    kwargs.setdefault("guess", guess)
    return ServoConstraintInversion(system, out, trajectory, driven=[0, 1, 2, 3], **kwargs)


def linear_servo(system, gamma, trajectory) -> ServoConstraintInversion:
    """The servo-constraint inverse model (Eq. (35), (54)) with the output Eq. (34)
    tracking ``trajectory`` (relocate.kinematics.KinematicTrajectory: y_d = [s1_d,
    alpha_d]). Newton starts from the closed form s1 = y1 - Gamma_1 q_e,
    alpha = y2 - Gamma_2 q_e and the closure of the deformed arms on the two-car
    topology; on any other from the rigid trajectory's node nearest to y - Gamma q_e
    (RigidStart over the chain coordinates)."""
    tree = system.tree
    G = np.asarray(gamma, float)
    if G.shape != (2, tree.n_e):
        raise ValueError(f"Gamma has shape {G.shape}; Eq. (34) needs (2, {tree.n_e})")
    if two_car_topology(system) is None:
        chain = [i for i in range(tree.n_r) if i not in (passive_joints(system) or [])]
        if len(chain) != 2:
            chain = list(chain_coordinates(system))
        out = LinearServoOutput(G, tuple(chain), tree.n_r)
        start = RigidStart(rigid_of(system, trajectory), chain)

        def near(q, y):
            return start(y - q[:, tree.n_r:] @ G.T)

        return ServoConstraintInversion(system, out, trajectory, guess=near)
    out = LinearServoOutput(G, (0, 2), tree.n_r)
    lp = system.loops[0]
    S_long = tree.bodies[lp.b.body].shape_at(lp.b.x)[0]
    S_short = tree.bodies[lp.a.body].shape_at(lp.a.x)[0]
    sl_long, sl_short = tree.e_slices[lp.b.body], tree.e_slices[lp.a.body]

    def guess(q, y):
        qe = q[:, tree.n_r:]
        s1 = y[:, 0] - qe @ G[0]
        alpha = y[:, 1] - qe @ G[1]
        s2, beta = deformed_closure(s1, alpha, S_long, q[:, sl_long], S_short,
                                    q[:, sl_short], lp.b.x, lp.a.x)
        return np.stack([s1, s2, alpha, beta], axis=1)

    return ServoConstraintInversion(system, out, trajectory, driven=[0, 1, 2, 3], guess=guess)
