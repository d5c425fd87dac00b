"""The weighted end-effector output of any machine with kinematic loops, in its two
frames, and the Gamma of Eq. (34) that it linearizes.

``secant`` (default, ``LoopPointOutput``)
    the end-effector of the *closed* machine with the actuated joints where they are and
    the elastic coordinates scaled by the weights, the passive joints following the loop
    closure:

        y(q; w) = r_ee(q_a, p(q_a, W q_e), W q_e),   c(q_a, p, W q_e) = 0,

    to first order y = r_rigid(q_a) + J_e W q_e with J_e the closed machine's Jacobian of
    the end-effector over the elastic coordinates (every elastic coordinate whose shape
    moves the end-effector through the loop gets a weight). w = 0 is the rigid forward
    kinematics of the actuated joints, w = 1 the exact end-effector; on the model with
    second-order kinematics the points carry their axial terms, so w = 1 stays exact.
    Each body is described between its joint and its loop point: the chord of a body
    through its loop joint is the paper's secant frame. On the two-car machine the
    paper's secant weights w of Eq. (57) are these with w on the long arm and 1 on the
    short arm, to first order (docs/machines.md, "Loops").
``tangent`` (relocate.outputs.scaled.ScaledPointOutput)
    y = r_ee(q_r, W q_e) on the cut tree: every joint coordinate of the end-effector's
    chain held, the bodies in their tangent frames clamped at their joints.

``loop_gamma``: Gamma of y = q_r[independent] + Gamma q_e (Eq. (34)) in the minimal
coordinates whose rigid independent coordinates are the actuated joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.constraints import ConstrainedSystem
from ..model.system import MarkedPoint
from ..outputs.scaled import MOVE_TOL
from ..outputs.weighted import OutputKinematics
from .minimal import MinimalCoordinates

__all__ = ["LoopPointOutput", "passive_joints", "loop_gamma"]


def passive_joints(system: ConstrainedSystem) -> list[int] | None:
    """The joint coordinates that are not actuated, if they are as many as the loop
    equations (then the actuated joints and q_e are independent coordinates), else None."""
    tree = system.tree
    act = set(tree.actuated)
    passive = [i for i in range(tree.n_r) if i not in act]
    return passive if len(passive) == system.n_c else None


@dataclass(frozen=True)
class LoopPointOutput:
    """y(q; w) of the closed machine (module docstring, ``secant``).

    ``cols`` the weighted coordinates (indices into q), ``weights`` (n_w,) or (B, n_w),
    ``phi`` (n_w,) each weighted column's length in the closed machine's J_e at the start
    (m per unit q_e; it sizes the weight vectors), ``dependent`` the passive joints.
    """

    system: ConstrainedSystem
    dependent: tuple
    cols: np.ndarray
    weights: np.ndarray
    phi: np.ndarray
    name: str = "end_effector"

    @classmethod
    def at_start(cls, system, q0, weights=0.0, name: str = "end_effector"):
        dep = passive_joints(system)
        if dep is None:
            raise ValueError("the closed machine's output needs as many passive joints as "
                             "loop equations")
        probe = cls(system, tuple(dep), np.zeros(0, int), np.zeros(0), np.zeros(0), name)
        H = probe.jacobian(np.atleast_2d(q0))[0]
        tree = system.tree
        He = np.abs(H[:, tree.n_r:]).max(axis=0)
        cols = tree.n_r + np.flatnonzero(He > MOVE_TOL * max(He.max(initial=0.0), 1e-300))
        phi = np.linalg.norm(H[:, cols], axis=0)
        w = np.asarray(weights, float)
        w = np.broadcast_to(w, w.shape[:-1] + phi.shape if w.ndim else phi.shape).copy()
        return cls(system, tuple(dep), cols, w, phi, name)

    def with_weights(self, weights) -> LoopPointOutput:
        w = np.asarray(weights, float)
        w = np.broadcast_to(w, w.shape[:-1] + self.phi.shape if w.ndim else
                            self.phi.shape).copy()
        return LoopPointOutput(self.system, self.dependent, self.cols, w, self.phi, self.name)

    @property
    def m(self) -> int:
        return 2

    @property
    def origin(self) -> MarkedPoint:
        return MarkedPoint(0, 0.0)

    def _minimal(self, q_guess=None) -> MinimalCoordinates:
        dep = list(self.dependent)
        guess = None if q_guess is None else (lambda qq: q_guess[:, dep])
        return MinimalCoordinates(self.system, dep, guess=guess)

    def scale(self, weights=None, batch: int = 1) -> np.ndarray:
        """s (B, f): ones, the weights on the weighted columns."""
        w = np.atleast_2d(self.weights if weights is None else np.asarray(weights, float))
        s = np.ones((max(batch, w.shape[0]), self.system.tree.f))
        s[:, self.cols] = w
        return s

    def _kinematics(self, q, qd, s):
        mc = self._minimal(q)
        ind = mc.independent
        pk = mc.point((s * q)[:, ind], (s * qd)[:, ind], self.name)
        H = np.zeros((q.shape[0], 2, q.shape[1]))
        H[:, :, ind] = pk.H * s[:, None, ind]
        return pk.r, H, pk.a

    def jacobian(self, q) -> np.ndarray:
        """H (B, 2, f) of the unweighted closed machine (w = 1) at q (B, f)."""
        q = np.atleast_2d(q)
        return self._kinematics(q, np.zeros_like(q), np.ones_like(q))[1]

    def evaluate(self, tree, q, qd, _pre=None) -> OutputKinematics:
        """y, H, H qd and the local acceleration (batched (B, f) states): the closed
        machine at the scaled coordinates, its Jacobian over the independent ones scaled
        (zero over the passive joints: y does not depend on them)."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        r, H, a = self._kinematics(q, qd, self.scale(batch=q.shape[0]))
        return OutputKinematics(r, H, np.einsum("bif,bf->bi", H, qd), a)

    def rest_jacobian(self, tree, q0, W) -> np.ndarray:
        """Xi's output rows (P, 2, f) at the rest configuration q0 (1, f) for the weight
        vectors W (P, n_w) (q_e = 0: the scaling changes only the columns)."""
        H = self.jacobian(np.atleast_2d(q0))
        return H * self.scale(np.atleast_2d(W))[:, None, :]


def loop_gamma(system, q0, weights=1.0) -> np.ndarray:
    """Gamma (n_a, n_e) of Eq. (34), y = q_a + Gamma q_e (q_a the actuated joints), whose
    rigid forward kinematics is the LoopPointOutput's with ``weights`` to first order at
    q0: Gamma = J_a^-1 J_e W (the closed machine's Jacobians)."""
    out = LoopPointOutput.at_start(system, q0, weights)
    if out.weights.ndim != 1:
        raise ValueError("loop_gamma takes one weight vector")
    tree = system.tree
    H = out.rest_jacobian(tree, q0, out.weights[None])[0]
    Ja = H[:, list(tree.actuated)]
    if Ja.shape[0] != Ja.shape[1] or np.linalg.cond(Ja) > 1e10:
        raise ValueError("the closed machine's end-effector Jacobian over the actuated "
                         "joints is not square and regular at the start")
    G = np.linalg.solve(Ja, H[:, tree.n_r:])
    G[np.abs(G) <= 1e-12 * max(np.abs(G).max(), 1e-300)] = 0.0
    return G


def loop_frequencies(system: ConstrainedSystem, q0) -> tuple[np.ndarray, np.ndarray]:
    """Undamped natural frequencies (Hz) of the closed machine about the rest state q0
    (f,) (q_e = 0): M dqdd + K dq = C^T lambda with C dq = 0, in the null space T of C
    (T^T K T v = omega^2 T^T M T v). ``locked``: the actuated joints held too (their rows
    added to C), all elastic; ``free``: no torque, the mechanism's n_r - n_c rigid-body zero
    modes dropped. Both ascending."""
    import scipy.linalg

    tree = system.tree
    q0 = np.atleast_2d(np.asarray(q0, float))
    M = tree.mass_matrix(q0)[0]
    K = tree.stiffness
    C = system.constraints(q0).C[0]
    E = np.eye(tree.f)[list(tree.actuated)]

    def eig(Cx, drop):
        T = scipy.linalg.null_space(Cx)
        w2 = scipy.linalg.eigh(T.T @ K @ T, T.T @ M @ T, eigvals_only=True)
        return np.sqrt(np.maximum(np.sort(w2)[drop:], 0.0)) / (2.0 * np.pi)

    return eig(np.vstack([C, E]), 0), eig(C, tree.n_r - system.n_c)
