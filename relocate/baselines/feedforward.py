"""A feedforward that is not an inverse model (the optimal-control feedforward) as the
plant's ``Inverse``, so that the plant's verification simulation (``Plant.simulate``), its
CSV columns (``Plant.columns``, the columns of ``relocate invert --csv``) and the engine's
replay take it like any inverse model."""

from __future__ import annotations

import numpy as np

from ..inversion.classical import InversionResult
from ..plant.base import Inverse
from ..simulation.loops import Feedforward

__all__ = ["feedforward_inverse", "tree_of"]


def tree_of(system):
    """The tree of a system: a ConstrainedSystem's cut tree, else the system itself."""
    return getattr(system, "tree", system)


def feedforward_inverse(plant, method: str, label: str, t, q, qd, u, *, fine=None,
                        seconds: float = 0.0, info: dict | None = None,
                        status: str = "ok", message: str = "") -> Inverse:
    """The Inverse of a feedforward u(t) with its planned motion q(t), qd(t).

    Parameters
    ----------
    plant : relocate.plant.Plant
    method, label : how it was made and what it is (for tables)
    t : (T,) output grid (s); q, qd (T, f); u (T, m)
    fine : for a machine with loops, ``(t, q, qd, u)`` on the fine grid of the car
        references and inputs that its verification replays (default: the output grid)
    seconds, info, status, message : as in Inverse

    Returns
    -------
    relocate.plant.Inverse: ``raw`` an InversionResult with Gamma = 0 (a tree's
    simulation tracks q_r with its joint PID), ``feedforward`` the cars' references and
    inputs (loops), ``loop_residual`` the largest |c(q)| (loops), e_abs the planned
    end-effector's distance from the desired one.
    """
    system = plant.system
    tree = tree_of(system)
    t, q, qd, u = (np.asarray(a, float) for a in (t, q, qd, u))
    r_d = plant.trajectory.end_effector(t)
    r_ee = tree.point(q, qd).r
    e_abs = np.linalg.norm(r_d - r_ee, axis=1)
    n_r, n_e = tree.n_r, tree.n_e
    raw = InversionResult(t, q, qd, u, q[:, :n_r], qd[:, :n_r], np.zeros_like(q[:, :n_r]),
                          np.zeros((n_r, n_e)), method, status, message)
    ff = loop = out_res = None
    if getattr(system, "loops", None):
        tf_, qf, qdf, uf = (np.asarray(a, float) for a in (fine or (t, q, qd, u)))
        cars = list(tree.actuated)
        ff = Feedforward(tf_, uf, qf[:, cars], qdf[:, cars])
        loop = np.abs(system.constraints(q).c).max(axis=1)
        out_res = np.zeros_like(loop)
    return Inverse(method, None, {"feedforward": label}, label, t, q, qd, u, r_d, r_ee,
                   e_abs, None, raw, status, message, seconds, dict(info or {}), ff, loop,
                   out_res)
