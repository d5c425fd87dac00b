"""The classical inversion of one linearly combined output in compiled code, with its
states on a grid: the fast path of a feedforward on demand (relocate.relocation.
feedforward).

The internal dynamics Eq. (9) are integrated from rest at the trajectory's t0 to its
horizon by the criterion's compiled engine (relocate.inversion.classical_compiled: the
same Dormand-Prince 5(4), step control, divergence bound and right-hand side, so the
same steps as step 2 of the criterion), and the dense output is sampled at the requested
times instead of being reduced to max e(t). u_d, q and qd then follow from the states
by Eq. (6), (8) in array code (relocate.inversion.classical.evaluate_inverse_model).
"""

from __future__ import annotations

import numba
import numpy as np

from .classical import DIVERGENCE_BOUND
from .classical_compiled import (
    _A,
    _B,
    _C,
    _E,
    _P,
    _rhs,
    _workspace,
    dp_combine,
    dp_control,
    model_data,
)

__all__ = ["integrate_states"]


def integrate_states(system, trajectory, Gamma, t, *, rtol: float = 1e-6, atol: float = 1e-9,
                     max_steps: int = 20000, bound: float = DIVERGENCE_BOUND,
                     h0: float = 1e-4, h_max: float = 0.02):
    """The internal states x = [q_e, qd_e] (T, 2 f_e) of the output ``Gamma`` (m, f_e)
    at the times ``t`` (T,) (s, increasing): zero before the trajectory's t0 (at rest),
    NaN after a stop.

    Returns ``(x, status, t_stop, nsteps)``: ``status`` 0 finished, 1 |q_e| beyond
    ``bound``, 2 ``max_steps`` attempts used, 3 step size collapsed (relocate.integrate's
    codes), ``t_stop`` the time of a stop (NaN otherwise)."""
    model = model_data(system)
    t0p, tfp, hnode, coef = trajectory.pieces()
    G = np.ascontiguousarray(np.asarray(Gamma, float))
    tq = np.ascontiguousarray(np.asarray(t, float))
    x = np.zeros((tq.size, 2 * G.shape[1]))
    x[tq > trajectory.t0] = np.nan
    out = np.zeros(3)
    _one(G, coef, t0p, tfp, hnode, model, float(trajectory.t0), float(trajectory.horizon),
         tq, float(rtol), float(atol), float(h0), float(h_max), int(max_steps),
         float(bound), _A, _B, _C, _E, _P, x, out)
    status = int(out[0])
    return x, status, (float(out[1]) if status else float("nan")), int(out[2])


@numba.njit(cache=True)
def _record(ta, ha, xa, Kst, P_, tq, j, x):  # pragma: no cover - compiled
    """x[j..] = the dense output at the times tq[j..] in (ta, ta + ha]; the next j."""
    d = xa.shape[0]
    while j < tq.shape[0] and tq[j] <= ta + ha * (1 + 1e-12):
        theta = (tq[j] - ta) / ha
        for i in range(d):
            a = 0.0
            pw = 1.0
            for p in range(P_.shape[1]):
                pw *= theta
                c = 0.0
                for s in range(Kst.shape[0]):
                    c += Kst[s, i] * P_[s, p]
                a += c * pw
            x[j, i] = xa[i] + ha * a
        j += 1
    return j


@numba.njit(cache=True, nogil=True)
def _one(Gp, coef, t0p, tfp, hnode, model, t0, t1, tq, rtol, atol, h0, h_max, max_steps,
         bound, A_, B_, C_, E_, P_, xout, out):  # pragma: no cover - compiled
    """Dormand-Prince 5(4) for one Gamma from rest at t0, the loop of
    classical_compiled._members with the dense output recorded at ``tq``."""
    n_r, n_e = Gp.shape
    f = n_r + n_e
    d = 2 * n_e
    ns = C_.shape[0]
    ws = _workspace(model, f)
    buf = (np.zeros(f), np.zeros(f), np.zeros(n_r), np.zeros(n_r), np.zeros(n_r),
           np.zeros((f, f)), np.zeros(f), np.zeros(f), np.zeros((n_e, n_e)), np.zeros(n_e),
           np.zeros(n_e))
    Kst = np.zeros((ns + 1, d))
    x = np.zeros(d)
    xn = np.zeros(d)
    xs = np.zeros(d)
    fa = np.zeros(d)
    h_min = 1e-10 * max(abs(t1 - t0), 1e-300)
    j = 0
    while j < tq.shape[0] and tq[j] <= t0:
        j += 1
    t, h, status, t_stop, nsteps, attempts = t0, h0, -1, np.nan, 0, 0
    _rhs(t, x, Gp, coef, t0p, tfp, hnode, model, ws, buf, fa)
    while status < 0:
        ha = min(h, t1 - t)
        Kst[0, :] = fa
        for s in range(1, ns + 1):
            if s < ns:
                dp_combine(x, ha, A_[s], Kst, s, xs)
                ts, xv = t + C_[s] * ha, xs
            else:
                dp_combine(x, ha, B_, Kst, ns, xn)
                ts, xv = t + ha, xn
            _rhs(ts, xv, Gp, coef, t0p, tfp, hnode, model, ws, buf, Kst[s])
        accept, h = dp_control(x, xn, Kst, E_, ha, rtol, atol, h_max)
        attempts += 1
        if accept:
            j = _record(t, ha, x, Kst, P_, tq, j, xout)
            t = t + ha
            x[:] = xn
            fa[:] = Kst[ns]
            nsteps += 1
            if t >= t1 - 1e-12 * max(1.0, abs(t1)):
                status = 0
                break
        elif h < h_min:
            status, t_stop = 3, t
            break
        if attempts >= max_steps:
            status, t_stop = 2, t
        if accept:
            big = 0.0
            for i in range(n_e):
                big = max(big, abs(x[i]))
            if big > bound:
                status, t_stop = 1, t
    # grid points at the horizon within rounding
    while status == 0 and j < tq.shape[0]:
        xout[j, :] = x
        j += 1
    out[0], out[1], out[2] = status, t_stop, nsteps
