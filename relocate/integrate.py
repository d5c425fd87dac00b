"""A batched explicit Runge-Kutta integrator with per-member step-size control.

It integrates P independent initial value problems x_p' = F(t_p, x_p) at once: every
member keeps its own time, step size and error control (Dormand-Prince 5(4), the tableau
of scipy's RK45, with its 4th-order dense output), so a member's solution does not
depend on which other members share the batch (up to rounding). Only the right-hand
side is evaluated for the whole active batch in one call: that is where a swarm of
candidate outputs gains over a loop of scipy ``solve_ivp`` calls.

The solution is reported on a uniform output grid through an observer callback, fed with
dense-output states of the grid points each accepted step crosses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate._ivp.rk import RK45

__all__ = ["BatchResult", "integrate_batch"]

_A, _B, _C, _E, _P = RK45.A, RK45.B, RK45.C, RK45.E, RK45.P
_ORDER = 4  # error estimator order (for the step-size exponent)


@dataclass
class BatchResult:
    """Outcome per member: ``status`` 0 finished, 1 stopped by the event (``t_stop``),
    2 step budget exhausted, 3 step size collapsed below 1e-10 of the interval (a
    singularity, a non-finite state); ``nsteps`` accepted steps; ``nfev``
    right-hand-side evaluations of the whole batch; ``x`` final states."""

    status: np.ndarray
    t_stop: np.ndarray
    nsteps: np.ndarray
    nfev: int
    x: np.ndarray


def integrate_batch(rhs, x0, t0: float, t1: float, *, grid_dt: float, observer=None,
                    stop=None, rtol: float = 1e-7, atol=1e-10, h0: float = 1e-4,
                    h_max: float = 0.02, max_steps: int = 5000) -> BatchResult:
    """Integrate ``x' = rhs(t, x, idx)`` for a batch of members from t0 to t1.

    Parameters
    ----------
    rhs : callable(t (n,), x (n, d), idx (n,)) -> (n, d); ``idx`` are the member indices
        of the rows (the active subset), so rhs can pick per-member data
    x0 : (P, d) initial states at t0
    grid_dt : spacing of the output grid t0 + k * grid_dt (s)
    observer : callable(k (n,), x (n, d), idx (n,)) called with the dense-output states at
        the grid indices k crossed by accepted steps (k = 0 is t0)
    stop : callable(x (n, d), idx) -> bool (n,): members to stop (e.g. divergence)
    rtol, atol : local error tolerances (per member, RMS norm as in scipy)
    h0, h_max : initial and largest step (s)
    max_steps : step attempts (accepted and rejected) per member before it is stopped
        with status 2
    """
    x = np.array(x0, dtype=float)
    P, d = x.shape
    atol = np.broadcast_to(np.asarray(atol, float), (d,))
    t = np.full(P, float(t0))
    h = np.full(P, float(h0))
    status = np.full(P, -1)
    t_stop = np.full(P, np.nan)
    nsteps = np.zeros(P, dtype=int)
    attempts = np.zeros(P, dtype=int)
    h_min = 1e-10 * max(abs(t1 - t0), 1e-300)
    n_grid = int(round((t1 - t0) / grid_dt))
    nfev = 0
    idx_all = np.arange(P)
    if observer is not None:
        observer(np.zeros(P, dtype=int), x.copy(), idx_all)
    active = idx_all.copy()
    f = rhs(t, x, idx_all)
    nfev += 1
    fa = f
    with np.errstate(all="ignore"):
        while active.size:
            ta, xa, ha = t[active], x[active], h[active]
            ha = np.minimum(ha, t1 - ta)
            n = active.size
            Ka = np.empty((len(_C) + 1, n, d))
            Ka[0] = fa
            flat = Ka.reshape(len(_C) + 1, n * d)  # stage combinations as one matmul each
            for s in range(1, len(_C)):
                dx = (_A[s, :s] @ flat[:s]).reshape(n, d) * ha[:, None]
                Ka[s] = rhs(ta + _C[s] * ha, xa + dx, active)
            x_new = xa + ha[:, None] * (_B @ flat[:-1]).reshape(n, d)
            f_new = rhs(ta + ha, x_new, active)
            nfev += 1 + len(_C) - 1
            Ka[-1] = f_new
            err = ha[:, None] * (_E @ flat).reshape(n, d)
            scale = atol + rtol * np.maximum(np.abs(xa), np.abs(x_new))
            en = np.sqrt(np.mean((err / scale) ** 2, axis=1))
            bad = ~np.isfinite(en) | ~np.all(np.isfinite(x_new), axis=1)
            accept = (en <= 1.0) & ~bad
            fac = np.where(en == 0, 10.0, 0.9 * np.maximum(en, 1e-300) ** (-1.0 / (_ORDER + 1)))
            fac = np.clip(fac, 0.2, 10.0)
            fac = np.where(bad, 0.2, fac)  # a non-finite step: shrink (NaN would stick)
            fac = np.where(accept, fac, np.minimum(fac, 1.0))
            h_next = np.minimum(ha * fac, h_max)
            if np.any(accept):
                ia = np.flatnonzero(accept)
                members = active[ia]
                if observer is not None:
                    _observe(observer, ta[ia], ha[ia], xa[ia], Ka[:, ia], t0, grid_dt, n_grid,
                             members)
                t[members] = ta[ia] + ha[ia]
                x[members] = x_new[ia]
                nsteps[members] += 1
            h[active] = h_next
            attempts[active] += 1
            # the step size collapsed (a singularity or an unbounded solution): give up,
            # as scipy does when the step falls below the spacing of the numbers
            tiny = ~accept & (h_next < h_min)
            status[active[tiny]] = 3
            t_stop[active[tiny]] = ta[tiny]
            done = accept & (t[active] >= t1 - 1e-12 * max(1.0, abs(t1)))
            status[active[done]] = 0
            over = ~done & ~tiny & (attempts[active] >= max_steps)
            status[active[over]] = 2
            t_stop[active[over]] = t[active[over]]
            if stop is not None and np.any(accept):
                ia = np.flatnonzero(accept & ~done)
                if ia.size:
                    hit = stop(x[active[ia]], active[ia])
                    status[active[ia[hit]]] = 1
                    t_stop[active[ia[hit]]] = t[active[ia[hit]]]
            keep = status[active] < 0
            fa = np.where(accept[:, None], f_new, fa)[keep]
            active = active[keep]
    return BatchResult(status, t_stop, nsteps, nfev, x)


def _observe(observer, ta, ha, xa, Ka, t0, dt, n_grid, members):
    """Dense output (RK45's quartic interpolant) at the grid points in (ta, ta + ha]."""
    k_lo = np.floor((ta - t0) / dt + 1e-9).astype(int) + 1
    k_hi = np.minimum(np.floor((ta + ha - t0) / dt + 1e-9).astype(int), n_grid)
    counts = np.maximum(k_hi - k_lo + 1, 0)
    if counts.sum() == 0:
        return
    rows = np.repeat(np.arange(len(ta)), counts)
    offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    k = k_lo[rows] + offs
    theta = (t0 + k * dt - ta[rows]) / ha[rows]
    powers = np.stack([theta**i for i in range(1, _P.shape[1] + 1)], axis=1)  # (n, 4)
    # Q = K^T P: (n, d, 4) per row
    coef = np.einsum("sp,srd->rdp", _P, Ka[:, rows])
    xs = xa[rows] + ha[rows, None] * np.einsum("rdp,rp->rd", coef, powers)
    observer(k, xs, members[rows])
