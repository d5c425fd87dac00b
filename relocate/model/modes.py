"""Modal reduction of an arm's finite-element model to a few shape functions.

Three reductions, each returning shape vectors on the arm's independent FE DOFs:

``bare``
    The paper's choice for the serial arm: for every elastic part, the lowest clamped-free
    bending eigenmodes of the bare part alone (no rigid parts attached), mass-normalised
    (integral of rho A phi^2 over the part = 1), extended rigidly beyond the part's tip.
``arm``
    Eigenmodes of the FE model of the whole arm (all elastic and rigid parts, clamped at
    the frame origin), mass-normalised with the arm's mass matrix.
``full``
    No reduction: every independent FE DOF is a coordinate (the reference model).

Signs: each shape vector is oriented so that its transverse displacement at the arm's end
(or, for bare modes, at the part's tip) is positive.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .beam import ArmFE, ElasticPart

__all__ = ["REDUCTIONS", "reduce_arm", "bare_modes", "arm_modes"]

REDUCTIONS = ("bare", "arm", "full")


def _orient(vectors: np.ndarray, tip: np.ndarray) -> np.ndarray:
    sign = np.where(tip < 0, -1.0, 1.0)
    return vectors * sign


def _eig(K: np.ndarray, M: np.ndarray, n: int):
    if n > K.shape[0]:
        raise ValueError(f"{n} modes asked for, but the FE model has only {K.shape[0]} DOFs")
    w2, V = scipy.linalg.eigh(K, M, subset_by_index=[0, n - 1])
    return w2, V  # eigh normalises V^T M V = I


def bare_modes(fe: ArmFE, n_per_part: int) -> tuple[np.ndarray, np.ndarray]:
    """Clamped-free bending modes of every bare elastic part of ``fe``.

    Returns ``(Phi, omega)``: shape vectors (n_dof, n_parts * n_per_part) on the arm's
    independent DOFs, and the bare parts' circular frequencies (rad/s).
    """
    cols, omegas = [], []
    for k, part in enumerate(fe.parts):
        if not isinstance(part, ElasticPart):
            continue
        bare = ArmFE([ElasticPart(0.0, part.length, part.E, part.rho, part.thickness,
                                  part.height, part.elements, part.damping)])
        # bending DOFs only: [v, theta] of every free node
        bend = np.ones(bare.n_dof, dtype=bool)
        bend[0::3] = False
        w2, V = _eig(bare.K[np.ix_(bend, bend)], bare.M[np.ix_(bend, bend)], n_per_part)
        omegas.extend(np.sqrt(np.maximum(w2, 0.0)))
        i0, i1 = fe.part_span(k)
        for j in range(n_per_part):
            node_vals = np.zeros((i1 - i0 + 1, 3))
            node_vals[1:, 1:] = V[:, j].reshape(-1, 2)
            if node_vals[-1, 1] < 0:
                node_vals = -node_vals
            cols.append(_embed(fe, k, node_vals))
    return np.array(cols).T, np.array(omegas)


def _embed(fe: ArmFE, k: int, node_vals: np.ndarray) -> np.ndarray:
    """Independent-DOF vector that deforms part ``k`` as ``node_vals`` (relative to its
    start node, which stays put), leaves earlier parts undeformed and carries later parts
    rigidly with the part's tip."""
    # Solve for the independent DOFs: every node of part k gets node_vals; nodes after
    # part k follow the tip rigidly; nodes before stay at zero.
    i0, i1 = fe.part_span(k)
    target = np.zeros((len(fe.nodes), 3))
    target[i0 : i1 + 1] = node_vals
    tip = node_vals[-1]
    xt = fe.nodes[i1]
    for i in range(i1 + 1, len(fe.nodes)):
        d = fe.nodes[i] - xt
        target[i] = [tip[0], tip[1] + d * tip[2], tip[2]]
    vec, *_ = np.linalg.lstsq(fe.T, target.ravel(), rcond=None)
    if not np.allclose(fe.T @ vec, target.ravel(), atol=1e-12 * (1 + abs(target).max())):
        raise RuntimeError("bare mode could not be embedded in the arm model")
    return vec


def arm_modes(fe: ArmFE, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``n`` eigenmodes of the whole arm (clamped at x = 0), mass-normalised."""
    w2, V = _eig(fe.K, fe.M, n)
    _, tip, _ = fe.interpolate([fe.length], V)
    return _orient(V, tip[0]), np.sqrt(np.maximum(w2, 0.0))


def reduce_arm(fe: ArmFE, reduction: str, modes: int) -> tuple[np.ndarray, np.ndarray]:
    """Shape vectors and their frequencies (rad/s) for ``reduction`` in REDUCTIONS.

    ``modes`` counts shape functions per elastic part for ``bare`` and ``arm`` (so an arm
    with two elastic parts and ``modes=3`` gets six); it is ignored for ``full``.
    """
    n_el = sum(isinstance(p, ElasticPart) for p in fe.parts)
    if n_el == 0:
        return np.zeros((fe.n_dof, 0)), np.zeros(0)
    if reduction == "bare":
        return bare_modes(fe, modes)
    if reduction == "arm":
        return arm_modes(fe, modes * n_el)
    if reduction == "full":
        w2 = scipy.linalg.eigh(fe.K, fe.M, eigvals_only=True)
        return np.eye(fe.n_dof), np.sqrt(np.maximum(w2, 0.0))
    raise ValueError(f"unknown reduction {reduction!r}; choose one of {REDUCTIONS}")
