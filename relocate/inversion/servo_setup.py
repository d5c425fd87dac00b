"""The servo-constraint inverse models (relocate.inversion.servo) of a machine with one
kinematic loop closed between two arms on two cars (paper Sec. 7): which coordinates the
servo- and loop constraints drive (s1, s2, alpha, beta), and Newton's starting guesses
from the closed-form kinematics of the rigid and the deformed arms.

``parallel_servo`` has the weighted output of Eq. (57) (relocate.outputs.WeightedOutput),
``linear_servo`` the linearly combined output of Eq. (34) as servo-constraint
(relocate.outputs.LinearServoOutput).
"""

from __future__ import annotations

import numpy as np

from ..kinematics.closed_forms import deformed_closure
from ..model.constraints import ConstrainedSystem
from ..outputs.weighted import LinearServoOutput, WeightedOutput
from .servo import ServoConstraintInversion

__all__ = ["closed_form_start", "parallel_servo", "linear_servo"]


def closed_form_start(system: ConstrainedSystem, trajectory):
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

    The Newton iterations start from closed_form_start.
    """
    out = WeightedOutput.at_point(system, weights, frame=frame, x_s=system.loops[0].b.x)
    guess = closed_form_start(system, trajectory)(out)
    kwargs.setdefault("guess", guess)
    return ServoConstraintInversion(system, out, trajectory, driven=[0, 1, 2, 3], **kwargs)


def linear_servo(system, gamma, trajectory) -> ServoConstraintInversion:
    """The servo-constraint inverse model (Eq. (35), (54)) with the output Eq. (34)
    tracking ``trajectory`` (relocate.kinematics.KinematicTrajectory: y_d = [s1_d,
    alpha_d]). Newton starts from the closed form s1 = y1 - Gamma_1 q_e,
    alpha = y2 - Gamma_2 q_e and the closure of the deformed arms."""
    tree = system.tree
    G = np.asarray(gamma, float)
    if G.shape != (2, tree.n_e):
        raise ValueError(f"Gamma has shape {G.shape}; Eq. (34) needs (2, {tree.n_e})")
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
