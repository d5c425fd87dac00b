"""The classical inversion of one linearly combined output in compiled code, with its
states on a grid: the fast path of a feedforward on demand (relocate.relocation.
feedforward).

The internal dynamics Eq. (9) are integrated from rest by the criterion's compiled
engine (relocate.integrate.dp_members with relocate.inversion.classical_compiled's
problem: the same Dormand-Prince 5(4), step control, divergence bound and right-hand
side as step 2 of the criterion), which records the dense output at the grid points
instead of only reducing it to max e(t). u_d, q and qd then follow from the states by
Eq. (6), (8) in array code (relocate.inversion.classical.evaluate_inverse_model).
"""

from __future__ import annotations

import numpy as np

from ..integrate import run_members
from .classical import DIVERGENCE_BOUND
from .classical_compiled import GammaProblem, model_data

__all__ = ["integrate_states"]


def integrate_states(system, trajectory, Gamma, t, *, rtol: float = 1e-6, atol: float = 1e-9,
                     max_steps: int = 20000, bound: float = DIVERGENCE_BOUND,
                     h0: float = 1e-4, h_max: float = 0.02):
    """The internal states x = [q_e, qd_e] (T, 2 f_e) of the output ``Gamma`` (m, f_e)
    on the uniform grid ``t`` (T,) (s): zero before the trajectory's t0 (at rest), NaN
    after a stop.

    The integration starts from rest at the last grid point at or before t0 (at t0
    itself when t0 is on the grid, as the criterion does: then the same steps), since
    the internal dynamics stay at rest while the output is.

    Returns ``(x, status, t_stop, nsteps)``: ``status`` 0 finished, 1 |q_e| beyond
    ``bound``, 2 ``max_steps`` attempts used, 3 step size collapsed (relocate.integrate's
    codes), ``t_stop`` the time of a stop (NaN otherwise)."""
    tq = np.asarray(t, float)
    G = np.ascontiguousarray(np.asarray(Gamma, float))
    dt = float(tq[1] - tq[0]) if tq.size > 1 else float(trajectory.horizon - trajectory.t0)
    if tq.size > 2 and not np.allclose(np.diff(tq), dt, rtol=1e-9, atol=1e-12):
        raise ValueError("integrate_states needs a uniform grid")
    k0 = int(np.floor((trajectory.t0 - tq[0]) / dt + 1e-9))
    j0 = min(max(k0, 0), tq.size - 1)
    t_start = float(tq[j0]) if k0 >= 0 else float(trajectory.t0)
    n_grid = tq.size - 1 - j0
    t_end = t_start + n_grid * dt
    tg = t_start + dt * np.arange(n_grid + 1)
    t0p, tfp, hnode, coef = trajectory.pieces()
    prob = GammaProblem(coef, t0p, tfp, hnode, np.ascontiguousarray(trajectory(tg)[0]),
                        np.ascontiguousarray(trajectory.end_effector(tg)), model_data(system))
    status, t_stop, nsteps, _, _, xrec = run_members(
        prob, G[None], f=G.shape[0] + G.shape[1], n_e=G.shape[1], t0=t_start,
        t1=max(t_end, t_start + dt), grid_dt=dt, rtol=rtol, atol=atol,
        max_steps=max_steps, bound=bound, h0=h0, h_max=h_max, record=True)
    x = np.zeros((tq.size, 2 * G.shape[1]))
    x[j0:] = xrec[0, : tq.size - j0]
    st = int(status[0])
    return x, st, (float(t_stop[0]) if st else float("nan")), int(nsteps[0])
