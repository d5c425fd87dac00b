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

import numba
import numpy as np
from scipy.integrate._ivp.rk import RK45

__all__ = ["BatchResult", "integrate_batch", "run_members", "problem_class", "problem_scratch",
           "problem_rhs", "problem_error", "TYPING_ONLY"]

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


# ----------------------------------------------------------------------------------------
# The compiled loop: the same method, one member after another in machine code.
#
# Both criteria's engines (relocate.inversion.classical_compiled for the Gamma criterion,
# relocate.inversion.servo_compiled for the weights of Eq. (57)) run ``dp_members``. What
# differs is the problem: its right-hand side, its error e(t) on the output grid and its
# scratch. A problem is a namedtuple of its own class, and its module registers the three
# (``problem_scratch``, ``problem_rhs``, ``problem_error``) with numba.extending.overload,
# keyed on that class: numba compiles the one loop once per problem class, with the
# problem's right-hand side inlined into it (a function passed as a value would be
# neither inlined nor cached).

#: the jit options of an ``overload(..., inline="always")``: numba compiles such an
#: implementation on its own once, only to type it (numba.core.typing.templates), and
#: then inlines its IR into the caller, which the caller's options optimise; that own
#: copy is never called, so LLVM need not optimise it (its optimisation was a third of
#: the right-hand side's compile time)
TYPING_ONLY = {"_dbg_optnone": True}

_DP = tuple(np.ascontiguousarray(a, dtype=float) for a in (_A, _B, _C, _E, _P))


def problem_class(cls):
    """The numba typing test of an overload for the problem namedtuple class ``cls``."""
    return lambda prob: (isinstance(prob, numba.core.types.BaseNamedTuple)
                         and prob.instance_class is cls)


def problem_scratch(prob, f):  # pragma: no cover - compiled only
    """The problem's scratch for f coordinates (allocated once for all members)."""
    raise NotImplementedError("compiled only")


def problem_rhs(prob, scr, t, x, cand, out):  # pragma: no cover - compiled only
    """out = x'(t) of member ``cand`` at the state x."""
    raise NotImplementedError("compiled only")


def problem_error(prob, scr, t, kk, x, cand, emax):  # pragma: no cover - compiled only
    """max(emax, e(t)) at grid point kk (t = t0 + kk dt) and state x; NaN propagates."""
    raise NotImplementedError("compiled only")


@numba.njit(cache=True, inline="always")
def dp_combine(x, ha, coef, Kst, n, out):  # pragma: no cover - compiled
    """out = x + ha * sum_{j < n} coef[j] Kst[j]: a Runge-Kutta stage or the step."""
    for i in range(x.shape[0]):
        a = 0.0
        for j in range(n):
            a += coef[j] * Kst[j, i]
        out[i] = x[i] + ha * a


@numba.njit(cache=True, inline="always")
def dp_control(x, xn, Kst, E_, ha, rtol, atol, h_max):  # pragma: no cover - compiled
    """Dormand-Prince 5(4)'s error norm (RMS, scipy's scale atol + rtol max(|x|, |xn|))
    and step-size control, as integrate_batch: (accept the step, the next step size).
    A non-finite trial step is rejected and the step shrinks by 5."""
    d = x.shape[0]
    acc = 0.0
    finite = True
    for i in range(d):
        e = 0.0
        for j in range(Kst.shape[0]):
            e += E_[j] * Kst[j, i]
        sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
        acc += (ha * e / sc) ** 2
        if not np.isfinite(xn[i]):
            finite = False
    en = np.sqrt(acc / d)
    bad = not (np.isfinite(en) and finite)
    accept = en <= 1.0 and not bad
    if bad:
        fac = 0.2
    elif en == 0.0:
        fac = 10.0
    else:
        fac = min(max(0.9 * max(en, 1e-300) ** (-1.0 / 5.0), 0.2), 10.0)
    if not accept:
        fac = min(fac, 1.0)
    return accept, min(ha * fac, h_max)


@numba.njit(cache=True, inline="always")
def _dp_observe(prob, scr, cand, ta, ha, xa, Kst, P_, t0, dt, n_grid, xs, emax,
                xrec):  # pragma: no cover - compiled
    """max e(t) over the grid points in (ta, ta + ha], from the dense output; the states
    there into ``xrec`` (n_grid + 1, d) unless it has no rows."""
    d = xa.shape[0]
    k_lo = int(np.floor((ta - t0) / dt + 1e-9)) + 1
    k_hi = min(int(np.floor((ta + ha - t0) / dt + 1e-9)), n_grid)
    for kk in range(k_lo, k_hi + 1):
        theta = (t0 + kk * dt - ta) / ha
        for i in range(d):
            a = 0.0
            pw = 1.0
            for p in range(P_.shape[1]):
                pw *= theta
                c = 0.0
                for s in range(Kst.shape[0]):
                    c += Kst[s, i] * P_[s, p]
                a += c * pw
            xs[i] = xa[i] + ha * a
        if xrec.shape[0] > 0:
            for i in range(d):
                xrec[kk, i] = xs[i]
        emax = problem_error(prob, scr, t0 + dt * kk, kk, xs, cand, emax)
        if emax != emax:
            break
    return emax


@numba.njit(cache=True, nogil=True)  # a threading backend can run two at once
def dp_members(prob, cands, f, n_e, t0, t1, dt, n_grid, rtol, atol, h0, h_max, max_steps,
               bound, cutoff, check_start, A_, B_, C_, E_, P_, out_i, out_f,
               xrec):  # pragma: no cover - compiled
    """Dormand-Prince 5(4) per member cands[p] of ``prob`` from rest (x = 0) at t0 to t1,
    the step control, budget and stop rules of integrate_batch: out_i[p] = (status,
    accepted steps, right-hand-side calls), out_f[p] = (t_stop, max e on the grid points
    reached); status 0 finished, 1 |x[:n_e]| beyond ``bound``, 2 ``max_steps`` attempts
    used, 3 step size collapsed, 4 (with ``check_start``) a non-finite x' at rest, 5 the
    running max e passed cutoff[p] (stopped there: its f is at least that). With rows in
    xrec (P, n_grid + 1, 2 n_e): the states on the grid (NaN where not reached).

    This kernel is longer than the 110 lines the project allows a function: it is the
    integrator's loop (stages, error norm, step-size control, dense output, stop rules)
    with every buffer allocated once for all members; split, the pieces would pass a
    dozen buffers each on the hottest path of both criteria."""
    P = cands.shape[0]
    d = 2 * n_e
    ns = C_.shape[0]
    scr = problem_scratch(prob, f)
    Kst = np.zeros((ns + 1, d))
    x = np.zeros(d)
    xn = np.zeros(d)
    xs = np.zeros(d)
    fa = np.zeros(d)
    h_min = 1e-10 * max(abs(t1 - t0), 1e-300)
    for p in range(P):
        cand = cands[p]
        for i in range(d):
            x[i] = 0.0
        t = t0
        h = h0
        status = -1
        t_stop = np.nan
        nsteps = 0
        attempts = 0
        problem_rhs(prob, scr, t, x, cand, fa)
        nfev = 1
        emax = problem_error(prob, scr, t0, 0, x, cand, 0.0)
        if xrec.shape[1] > 0:
            for i in range(d):
                xrec[p, 0, i] = x[i]
        if check_start:
            for i in range(d):
                if not np.isfinite(fa[i]):
                    status = 4
        while status < 0:
            ha = min(h, t1 - t)
            for i in range(d):
                Kst[0, i] = fa[i]
            # the stages 1..ns-1, then the step's end xn (ns, first-same-as-last): one
            # call site of the inlined right-hand side, not two (half its compile time)
            for s in range(1, ns + 1):
                if s < ns:
                    dp_combine(x, ha, A_[s], Kst, s, xs)
                    ts, xv = t + C_[s] * ha, xs
                else:
                    dp_combine(x, ha, B_, Kst, ns, xn)
                    ts, xv = t + ha, xn
                problem_rhs(prob, scr, ts, xv, cand, Kst[s])
            nfev += ns
            accept, h = dp_control(x, xn, Kst, E_, ha, rtol, atol, h_max)
            attempts += 1
            if accept:
                emax = _dp_observe(prob, scr, cand, t, ha, x, Kst, P_, t0, dt, n_grid, xs,
                                   emax, xrec[p])
                t = t + ha
                for i in range(d):
                    x[i] = xn[i]
                    fa[i] = Kst[ns, i]
                nsteps += 1
                if t >= t1 - 1e-12 * max(1.0, abs(t1)):
                    status = 0
                    break
                if emax >= cutoff[p]:
                    status, t_stop = 5, t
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
        out_i[p, 0], out_i[p, 1], out_i[p, 2] = status, nsteps, nfev
        out_f[p, 0], out_f[p, 1] = t_stop, emax


def run_members(prob, cands, *, f: int, n_e: int, t0: float, t1: float, grid_dt: float,
                rtol: float, atol: float, max_steps: int, bound: float, h0: float = 1e-4,
                h_max: float = 0.02, check_start: bool = False, record: bool = False,
                cutoff=None):
    """``dp_members`` for the members ``cands`` (P, ...) of ``prob``: ``(status, t_stop,
    nsteps, emax, nfev)`` (each (P,) but the total right-hand-side calls ``nfev``) and,
    with ``record``, the grid states (P, n_grid + 1, 2 n_e) as a sixth entry. ``cutoff``
    (P,): stop a member once its running max e reaches it (status 5; default: never)."""
    n_grid = int(round((t1 - t0) / grid_dt))
    P = cands.shape[0]
    out_i = np.zeros((P, 3), dtype=np.int64)  # status, nsteps, nfev
    out_f = np.zeros((P, 2))  # t_stop, emax
    xrec = np.full((P, n_grid + 1, 2 * n_e) if record else (P, 0, 2 * n_e), np.nan)
    cut = np.full(P, np.inf) if cutoff is None else np.ascontiguousarray(cutoff, dtype=float)
    dp_members(prob, cands, int(f), int(n_e), float(t0), float(t1), float(grid_dt), n_grid,
               float(rtol), float(atol), float(h0), float(h_max), int(max_steps),
               float(bound), cut, bool(check_start), *_DP, out_i, out_f, xrec)
    out = (out_i[:, 0], out_f[:, 0], out_i[:, 1], out_f[:, 1], int(out_i[:, 2].sum()))
    return (*out, xrec) if record else out
