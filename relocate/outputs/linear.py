"""System outputs: the linearly combined output y = q_r + Gamma q_e (paper Eq. (6), (16),
(17)) and the geometric Gamma of Eqs. (13)-(16) from the model's own shape functions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model import FlexibleMultibodySystem

__all__ = ["LinearOutput", "geometric_gamma", "serial_chain", "gamma_mask", "read_output_file"]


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
