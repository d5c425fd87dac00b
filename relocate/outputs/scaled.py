"""The weighted end-effector output of any machine with kinematic loops: the end-effector
point of the model with the elastic coordinates that move it scaled by the weights,

    y(q; w) = r_ee(q_r, W q_e),    W = diag(w) on the end-effector's elastic coordinates,

    y = r_rigid(q_r) + J_e(q_r) W q_e + (second-order term)                 (to first order)

so that w = 0 is the rigid end-effector r_ee(q_r, 0) and w = 1 the exact one, on either
deformation kinematics: on the model with second-order kinematics (relocate.model.
quadratic) the point carries its axial term, -1/2 (W q_e)^T Q (W q_e), the foreshortening
of the deflection the output represents. The weights are one per elastic coordinate
whose shape moves the end-effector point in the cut tree (a non-zero column of J_e at the
start of the path): those of the bodies on the end-effector's chain.

The two-car preset keeps relocate.outputs.weighted.WeightedOutput (the paper's secant
frame, Eq. (57)); in the tangent frame that output is this one exactly (its transverse
coefficients are w_i Phi_i, its axial term W Q W), and the secant weights map onto these
(docs/machines.md, "Loops").

This is the ``tangent`` frame of a machine with loops; its ``secant`` frame, the closed
machine's end-effector, is relocate.inversion.loop_output.LoopPointOutput.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.system import MarkedPoint
from .weighted import OutputKinematics

__all__ = ["ScaledPointOutput", "moving_columns", "MOVE_TOL"]

#: a column of J_e smaller than this (relative to the largest) does not move the point
MOVE_TOL = 1e-12


def moving_columns(tree, q0, name: str = "end_effector") -> np.ndarray:
    """Indices into q (f) of the elastic coordinates whose shape moves the point ``name``
    at the configuration q0 (f,): the non-zero columns of its Jacobian J_e."""
    H = tree.point(np.atleast_2d(q0), None, name).H[0]
    He = np.abs(H[:, tree.n_r:]).max(axis=0)
    if not He.size or He.max() == 0.0:
        return np.zeros(0, dtype=int)
    return tree.n_r + np.flatnonzero(He > MOVE_TOL * He.max())


@dataclass(frozen=True)
class ScaledPointOutput:
    """y = r_ee(q_r, W q_e) (module docstring) on a marked point of the cut tree.

    ``cols`` the weighted coordinates (indices into q), ``weights`` (n_w,) or (B, n_w)
    (one weight vector per row of a batch of states), ``phi`` (n_w,) the length of each
    weighted column of J_e at the start (m per unit q_e; the interface of WeightedOutput
    that sizes the weight vectors), ``name`` the point.
    """

    cols: np.ndarray
    weights: np.ndarray
    phi: np.ndarray
    f: int
    name: str = "end_effector"

    @classmethod
    def at_start(cls, system, q0, weights=0.0, name: str = "end_effector"):
        """The output with the weighted columns of ``moving_columns`` at q0."""
        tree = getattr(system, "tree", system)
        cols = moving_columns(tree, q0, name)
        H = tree.point(np.atleast_2d(q0), None, name).H[0]
        phi = np.linalg.norm(H[:, cols], axis=0)
        w = np.asarray(weights, float)
        w = np.broadcast_to(w, w.shape[:-1] + phi.shape if w.ndim else phi.shape).copy()
        return cls(cols, w, phi, tree.f, name)

    def with_weights(self, weights) -> ScaledPointOutput:
        """The same output with other weights ((n_w,), a scalar, or (B, n_w))."""
        w = np.asarray(weights, float)
        w = np.broadcast_to(w, w.shape[:-1] + self.phi.shape if w.ndim else
                            self.phi.shape).copy()
        return ScaledPointOutput(self.cols, w, self.phi, self.f, self.name)

    @property
    def m(self) -> int:
        return 2

    @property
    def origin(self) -> MarkedPoint:
        """The point of the servo kinematics' shared evaluation (unused here: the output is
        evaluated on the scaled coordinates)."""
        return MarkedPoint(0, 0.0)

    def scale(self, weights=None, batch: int = 1) -> np.ndarray:
        """s (B, f): ones, the weights on the weighted columns."""
        w = self.weights if weights is None else np.asarray(weights, float)
        w = np.atleast_2d(w)
        s = np.ones((max(batch, w.shape[0]), self.f))
        s[:, self.cols] = w
        return s

    def evaluate(self, tree, q, qd, _pre=None) -> OutputKinematics:
        """y, H = H_p(S q) S, H qd and a = a_p(S q, S qd) (batched (B, f) states)."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        s = self.scale(batch=q.shape[0])
        pk = tree.point(s * q, s * qd, self.name)
        H = pk.H * s[:, None, :]
        return OutputKinematics(pk.r, H, np.einsum("bif,bf->bi", H, qd), pk.a)

    def rest_jacobian(self, tree, q0, W) -> np.ndarray:
        """Xi's output rows H (P, 2, f) at the rest configuration q0 (1, f) (q_e = 0) for the
        weight vectors W (P, n_w): H_p(q0) with the weighted columns scaled."""
        H = tree.point(np.atleast_2d(q0), None, self.name).H
        return H * self.scale(np.atleast_2d(W))[:, None, :]
