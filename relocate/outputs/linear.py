"""System outputs: the linearly combined output y = q_r + Gamma q_e (paper Eq. (6), (16),
(17)) and the geometric Gamma of Eqs. (13)-(16) from the model's own shape functions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model import FlexibleMultibodySystem

__all__ = ["LinearOutput", "geometric_gamma", "serial_chain", "gamma_mask", "read_output_file",
           "task_gamma", "task_mask", "linearized_gamma", "task_jacobian", "pose_of"]


def serial_chain(system: FlexibleMultibodySystem) -> list[int]:
    """Body indices of a serial chain of revolute joints (ground -> end-effector), or a
    ValueError naming what breaks the chain."""
    chain = []
    b = system.points["end_effector"].body
    while b >= 0:
        chain.append(b)
        j = system.joints[b]
        if j.kind != "revolute":
            raise ValueError(f"body {system.bodies[b].name!r}: joint is {j.kind}, the "
                             "geometric Gamma of Eqs. (13)-(16) needs revolute joints")
        b = j.parent
    chain.reverse()
    if len(chain) != system.n_r:
        raise ValueError("the geometric Gamma of Eqs. (13)-(16) needs a serial chain from "
                         "the ground to the end-effector through every body")
    return chain


def geometric_gamma(system: FlexibleMultibodySystem) -> np.ndarray:
    """Gamma (m x f_e) of Eqs. (13)-(16), generalised to a serial chain of n arms.

    Arm k (link length l_k from its joint to the next joint or the end-effector) has the
    elastic tip displacement ``v_k`` = Phi + l_r Psi (Eq. (11)) and tip rotation ``psi_k``
    = Psi (Eq. (12)) at that point. The auxiliary angle y_k (Fig. 1) is the joint angle plus
    the chord angle v_k / l_k of arm k, corrected by the rotation of the previous arm's
    tip frame relative to its chord, psi_{k-1} - v_{k-1} / l_{k-1} (Eq. (15)):

        Gamma[k, arm k]   = v_k / l_k                     (Eq. (13), (14))
        Gamma[k, arm k-1] = psi_{k-1} - v_{k-1} / l_{k-1}  (Eq. (15))
    """
    chain = serial_chain(system)
    G = np.zeros((system.n_r, system.n_e))
    ee = system.points["end_effector"]
    prev = None
    for row, b in enumerate(chain):
        body = system.bodies[b]
        nxt = chain[row + 1] if row + 1 < len(chain) else None
        if nxt is None:
            x_link = ee.x
        else:
            x_link = system.joints[nxt].at[0]
        S, psi = body.shape_at(x_link)
        v = S[1]
        cols = _ecols(system, b)
        G[row, cols] = v / x_link
        if prev is not None:
            pv, ppsi, pl, pcols = prev
            G[row, pcols] = ppsi - pv / pl
        prev = (v, psi, x_link, cols)
    return G


def pose_of(system, q) -> np.ndarray:
    """The end-effector's pose (x, y, phi) (B, 3) on the deformed model at q (B, f): its
    point and the angle of its body's axis there, the body frame's angle plus the slope
    Psi q_e of the deformation at the point (phi of the pose task)."""
    q = np.atleast_2d(np.asarray(q, float))
    ee = system.points["end_effector"]
    _, psi = system.bodies[ee.body].shape_at(ee.x, ee.y)
    th = system.frame(q, body=ee.body)[1] + q[:, system.e_slices[ee.body]] @ psi
    return np.concatenate([system.point_position(q), th[:, None]], axis=1)


def task_jacobian(system, task: str, q0) -> np.ndarray:
    """d T / d q (n_task, f) of the deformed task coordinates at the configuration q0
    (f,): the end-effector point (its H) or the pose (H and the angle row: the frame's
    Jtheta plus Psi at the point)."""
    q0 = np.asarray(q0, float)
    H = system.point(q0).H
    if task == "end_effector":
        return H
    if task != "pose":
        raise ValueError(f"task_jacobian: task {task!r} has no point Jacobian")
    ee = system.points["end_effector"]
    _, psi = system.bodies[ee.body].shape_at(ee.x, ee.y)
    row = np.array(system.frame(q0, body=ee.body)[5], float)
    row[system.e_slices[ee.body]] += psi
    return np.concatenate([H, row[None]], axis=0)


def linearized_gamma(system, task: str, q0) -> np.ndarray:
    """Gamma = J_r^-1 J_e (n_r x f_e) of the task Jacobian J = [J_r, J_e] at q0: the
    output y = q_r + Gamma q_e whose rigid task coordinates T(y) are the deformed ones to
    first order in q_e, T(q_r, q_e) = T(y, 0) + O(q_e^2). For a serial revolute chain and
    the end-effector point it is Eqs. (13)-(16) at every configuration; for the pose task
    it depends on the configuration (taken at the start of the path)."""
    J = task_jacobian(system, task, q0)
    n_r = system.n_r
    if J.shape[0] != n_r:
        raise ValueError(f"the task {task!r} has {J.shape[0]} coordinates for n_r = {n_r} "
                         "joint coordinates: its Jacobian is not square")
    Jr = J[:, :n_r]
    if np.linalg.cond(Jr) > 1e10:
        raise ValueError(f"the task {task!r} is singular at the start configuration "
                         "(the rigid task Jacobian has condition number "
                         f"{np.linalg.cond(Jr):.3g})")
    G = np.linalg.solve(Jr, J[:, n_r:])
    # entries that vanish in exact arithmetic (an arm's modes do not move the joints
    # before it) come out at rounding level: make them zero
    G[np.abs(G) <= 1e-12 * np.abs(G).max()] = 0.0
    return G


def task_gamma(system, task: str = "end_effector", q0=None) -> np.ndarray:
    """The geometric Gamma (n_r x f_e) of a task, generalising Eqs. (13)-(16).

    - ``end_effector`` of a serial chain of revolute joints: Eqs. (13)-(16)
      (geometric_gamma); of another tree: linearized_gamma at ``q0``;
    - ``joints``: the chord angles of Eqs. (13)-(16) (geometric_gamma): each joint
      coordinate plus the angle at which its arm's chord (joint to next joint, or to the
      end-effector) is deflected, relative to the previous chord; for a single link
      v(x_ee) / x_ee, the tip deflection seen as an angle from the hub;
    - ``pose``: linearized_gamma at ``q0`` (the start configuration), the point and the
      axis angle at the end-effector to first order.
    """
    if task == "pose":
        if q0 is None:
            raise ValueError("the pose task's Gamma needs the configuration q0")
        return linearized_gamma(system, task, q0)
    try:
        return geometric_gamma(system)
    except ValueError:
        if task != "end_effector" or q0 is None:
            raise
        return linearized_gamma(system, task, q0)


def task_mask(system, task: str = "end_effector", q0=None) -> np.ndarray:
    """The design variables of the swarm for a task: the structurally non-zero entries
    of its geometric Gamma (gamma_mask for the chord angles, the non-zero entries of
    linearized_gamma otherwise)."""
    if task != "pose":
        try:
            return gamma_mask(system)
        except ValueError:
            pass
    G = task_gamma(system, task, q0)
    return np.abs(G) > 1e-12 * max(float(np.abs(G).max()), 1e-300)


def _ecols(system, b):
    sl = system.e_slices[b]
    return np.arange(sl.start, sl.stop) - system.n_r


def gamma_mask(system: FlexibleMultibodySystem) -> np.ndarray:
    """Boolean mask of the structurally non-zero entries of the geometric Gamma (the
    design variables of the paper's optimisation, Sec. 4)."""
    chain = serial_chain(system)
    mask = np.zeros((system.n_r, system.n_e), dtype=bool)
    for row, b in enumerate(chain):
        mask[row, _ecols(system, b)] = True
        if row:
            mask[row, _ecols(system, chain[row - 1])] = True
    return mask


@dataclass(frozen=True)
class LinearOutput:
    """The linearly combined output y = q_r + Gamma q_e (Eq. (6)).

    ``Gamma`` has shape (m, f_e), or (P, m, f_e) for a batch of P candidate outputs.
    """

    Gamma: np.ndarray

    @property
    def batched(self) -> bool:
        return np.ndim(self.Gamma) == 3

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """y for states q (B, f); with a batched Gamma, B must equal P."""
        m = self.Gamma.shape[-2]
        qr, qe = q[..., :m], q[..., m:]
        if self.batched:
            return qr + np.einsum("pij,pj->pi", self.Gamma, qe)
        return qr + qe @ self.Gamma.T


def read_output_file(path) -> dict:
    """The parsed JSON of an output file (``{"gamma": ...}``, ``{"weights": ...}``), or a
    FileNotFoundError / ValueError with a one-line message; the caller checks its form."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"no such output file: {path}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    return data
