"""The QR projections of paper Eq. (41)-(43) and the records of the servo-constraint
inverse model (relocate.inversion.servo): the constraint kinematics xi, Xi of Eq. (37),
(38) at a batch of states, the projected state of Eq. (50), (53), (56), and the inverse
model along a trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .classical import TrajectoryResultStatus

__all__ = ["Projections", "projections", "ServoKinematics", "ServoState", "ServoResult"]


@dataclass
class Projections:
    """The two complete QR decompositions of Eq. (41), batched.

    ``Q_r1`` (B, f, n), ``R_r1`` (B, n, n), ``J_r`` (B, f, f - n) of Xi^T, and ``Q_l1``,
    ``R_l1``, ``J_l`` of Theta, with n = m + n_c.
    """

    Q_r1: np.ndarray
    R_r1: np.ndarray
    J_r: np.ndarray
    Q_l1: np.ndarray
    R_l1: np.ndarray
    J_l: np.ndarray


def projections(Xi, Theta) -> Projections:
    """Eq. (41): Xi^T = Q_r R_r = Q_r1 R_r1 and Theta = Q_l R_l = Q_l1 R_l1 (numpy QR,
    mode "complete"); J_r spans the null space of Xi, J_l the left null space of Theta."""
    Xi, Theta = np.atleast_3d(Xi), np.atleast_3d(Theta)
    n = Xi.shape[1]
    Qr, Rr = np.linalg.qr(Xi.transpose(0, 2, 1), mode="complete")
    Ql, Rl = np.linalg.qr(Theta, mode="complete")
    return Projections(Qr[:, :, :n], Rr[:, :n, :], Qr[:, :, n:], Ql[:, :, :n], Rl[:, :n, :],
                       Ql[:, :, n:])


@dataclass
class ServoKinematics:
    """xi (B, n) of Eq. (36b), Xi (B, n, f) of Eq. (37), xi' (B, n) (explicit time
    derivative), xi'' (B, n) of Eq. (38), and xi_dot = Xi qd + xi' (B, n)."""

    xi: np.ndarray
    Xi: np.ndarray
    xi_t: np.ndarray
    xi_dd: np.ndarray
    xi_dot: np.ndarray


@dataclass
class ServoState:
    """Everything of Eq. (50)-(56) at a batch of consistent states: ``q``, ``qd``, ``qdd``
    (B, f), ``u`` (B, m) the input u_d, ``lam`` (B, n_c) the loop reactions, the
    kinematics ``kin`` and the projections ``proj``."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    kin: ServoKinematics
    proj: Projections


@dataclass
class ServoResult(TrajectoryResultStatus):
    """The servo-constraint inverse model along a trajectory.

    ``t`` (T,); ``q``, ``qd``, ``qdd`` (T, f); ``u`` (T, m) the feedforward u_d; ``lam``
    (T, n_c); ``y_d`` (T, m) the desired output; ``r_ee`` (T, 2) the end-effector of the
    full deformed kinematics and ``e_abs`` (T,) = |r_d - r_ee| (Eq. (20)) with the desired
    end-effector ``r_d``; ``residual_position`` (T,) max |xi| (servo- and loop constraints,
    m) and ``residual_velocity`` (T,) max |xi_dot| (m/s); ``loop_residual`` (T,) max |c|;
    ``status`` ``ok``, ``diverged`` or ``failed`` (with ``message``); ``sol`` the dense
    output of the internal dynamics (x = [q_e, qd_e]); ``info`` solver data.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    y_d: np.ndarray
    r_d: np.ndarray
    r_ee: np.ndarray
    e_abs: np.ndarray
    residual_position: np.ndarray
    residual_velocity: np.ndarray
    loop_residual: np.ndarray
    weights: np.ndarray
    status: str = "ok"
    message: str = ""
    sol: object = field(default=None, repr=False)
    info: dict = field(default_factory=dict)

    @property
    def max_constraint_residual(self) -> float:
        """Largest |xi| over the trajectory (servo- and loop constraints, m)."""
        return float(np.max(self.residual_position))
