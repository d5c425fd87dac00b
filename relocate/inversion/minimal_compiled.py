"""The minimal form Eq. (33) by coordinate partitioning (relocate.inversion.minimal) in
compiled code, for the verification simulation of loop machines
(relocate.simulation.loops, formulation ``partitioning``): per state Newton on
c(q) = 0 (Eq. (24)) for the dependent coordinates, warm-started from the last solution
(the previous state of the batch, or of the previous call, where it is near: WARM_NEAR;
the reference's guess where that fails), the condition of C_d, the dependent rates from
C qd = 0, J_c and b'' of Eq. (29)-(30), the dynamics M, k, g
(relocate.inversion.classical_compiled._dynamics) and Mbar, kbar, gbar, Bbar of
Eq. (33), all in machine code.

The loop points are relocate.model.frames' material points (relocate.model.closure's
data), Newton's acceptance that of relocate.model.constraints.newton (max |c| <= tol or
a stall at <= 1e-10) and the step solves C_d dq = c by relocate.model.closure.solve. The
array code (MinimalCoordinates.reduce) stays the reference (tests/test_servo_evaluation.py:
the same terms to rounding); a state that fails here (Newton, cond(C_d) beyond the
limit, a singular C_d) is evaluated by the array code, which raises with the reason.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model.closure import closure_data, solve
from ..model.constraints import STALL_TOL
from ..model.frames import AUTO, frames_workspace
from .classical_compiled import _dynamics, _workspace, model_data
from .loop_kernels import _frames_at
from .minimal import MinimalCoordinates, Partition
from .servo_kernels import _cond, _point

__all__ = ["CompiledMinimal", "compiled_minimal", "WARM_NEAR"]

#: Newton warm-starts from the last solution only where every independent coordinate
#: is within this of the last one's (m or rad): a nearby state, on the same branch
WARM_NEAR = 1e-2


def compiled_minimal(mc: MinimalCoordinates, warm: bool = True):
    """``mc`` with ``reduce`` in compiled code (CompiledMinimal), or ``mc`` itself if it
    already is."""
    return mc if isinstance(mc, CompiledMinimal) else CompiledMinimal(mc, warm)


class CompiledMinimal(MinimalCoordinates):
    """A MinimalCoordinates whose ``reduce`` (Eq. (26)-(33) at a batch of independent
    states) runs in compiled code; the rest is the wrapped form's (``reference``)."""

    def __init__(self, mc: MinimalCoordinates, warm: bool = True):
        self.__dict__.update(mc.__dict__)
        self.reference = mc
        self.warm = bool(warm)
        frames_, pbody, pp0, pS, pQ = closure_data(self.system)
        self._fr, self._pts = frames_, (pbody, pp0, pS, pQ)
        self._model = model_data(self.tree)
        self._B = np.ascontiguousarray(self.tree.input_matrix(), dtype=float)
        self._idx = (np.asarray(self.independent, dtype=np.int64),
                     np.asarray(self.dependent, dtype=np.int64))
        self._set = np.array([self.tol, STALL_TOL, 30.0, self.cond_max])
        self._last = np.full(self.tree.f, np.nan)
        self.fallbacks = 0

    def reset(self):
        """Forget the last solution."""
        self._last[:] = np.nan

    def reduce(self, q_i, qd_i=None):
        """As MinimalCoordinates.reduce: ``(part, Mbar, kbar, gbar, Bbar)``."""
        q_i = np.ascontiguousarray(np.atleast_2d(np.asarray(q_i, float)))
        qd_i = (np.zeros_like(q_i) if qd_i is None
                else np.ascontiguousarray(np.atleast_2d(np.asarray(qd_i, float))))
        nB, ft, fi = q_i.shape[0], self.tree.f, self.f
        q0 = np.zeros((nB, ft))
        q0[:, self.independent] = q_i
        if self.guess is not None:
            q0[:, self.dependent] = self.guess(q0)
        elif self.system.reference is not None:
            q0[:, self.dependent] = self.system.reference[self.dependent]
        Q, QD, b = np.zeros((nB, ft)), np.zeros((nB, ft)), np.zeros((nB, ft))
        Jc, cond = np.zeros((nB, ft, fi)), np.zeros(nB)
        Mb, kb, gb = np.zeros((nB, fi, fi)), np.zeros((nB, fi)), np.zeros((nB, fi))
        Bb = np.zeros((nB, fi, self._B.shape[1]))
        ok = np.zeros(nB, dtype=np.bool_)
        _reduce_states(q0, qd_i, self._idx[0], self._idx[1], self._fr, self._pts,
                       self._model, self._B, self._set, self.warm, self._last, Q, QD, Jc, b,
                       cond, Mb, kb, gb, Bb, ok)
        bad = ~(ok & np.isfinite(Mb).all(axis=(1, 2)) & np.isfinite(kb).all(axis=1))
        if bad.any():  # the reference: raises with the reason, or has the value
            self.fallbacks += int(bad.sum())
            part, *terms = self.reference.reduce(q_i[bad], qd_i[bad])
            Q[bad], QD[bad], Jc[bad], b[bad], cond[bad] = (part.q, part.qd, part.Jc,
                                                           part.b, part.cond)
            Mb[bad], kb[bad], gb[bad], Bb[bad] = terms
        return Partition(Q, QD, Jc, b, cond), Mb, kb, gb, Bb


@numba.njit(cache=True)
def _constraints(q, qd, fr, fw, pts, c, C, a):  # pragma: no cover - compiled
    """The frames at q, qd, then c = r_a - r_b, C and c'' of every loop (the points
    [a_1, b_1, a_2, ...] of closure_data)."""
    pbody, pp0, pS, pQ = pts
    e0, n = fr[8], fr[9]
    _frames_at(q, qd, fr, fw)
    c[:] = 0.0
    C[:, :] = 0.0
    a[:] = 0.0
    for lp in range(pbody.shape[0] // 2):
        _point(1.0, 2 * lp, pbody, pp0, pS, pQ, q, qd, e0, n, fw, c, C, a, 2 * lp, AUTO)
        _point(-1.0, 2 * lp + 1, pbody, pp0, pS, pQ, q, qd, e0, n, fw, c, C, a, 2 * lp,
               AUTO)


@numba.njit(cache=True)
def _close(q, z, dep, fr, fw, pts, st, c, C, a, Cd, Wk, r, s):  # pragma: no cover
    """Newton on c(q) = 0 for q[dep] from q (relocate.model.constraints.newton's
    acceptance, cond(C_d) checked at every iterate: ConstrainedSystem.solve_positions);
    False where it fails."""
    tol, stall, max_iter, cond_max = st[0], st[1], int(st[2]), st[3]
    nc = dep.shape[0]
    prev = np.inf
    for _ in range(max_iter + 1):
        _constraints(q, z, fr, fw, pts, c, C, a)
        for i in range(nc):
            for k in range(nc):
                Cd[i, k] = C[i, dep[k]]
        if not _cond(Cd, Wk) <= cond_max:
            return False
        res = 0.0
        for i in range(nc):
            res = max(res, abs(c[i]))
        if res != res:
            return False
        if res <= tol or (res >= 0.5 * prev and res <= stall):
            return True
        for i in range(nc):
            r[i] = c[i]
        solve(Cd, r, s)
        for k in range(nc):
            q[dep[k]] -= s[k]
            if not np.isfinite(q[dep[k]]):
                return False
        prev = res
    return False


@numba.njit(cache=True)
def _reduce_states(Q0, QDI, ind, dep, fr, pts, model, Bin, st, warm, last, Q, QD, Jc, b,
                   cond, Mb, kb, gb, Bb, ok):  # pragma: no cover - compiled
    """Per state: _close (warm from ``last``, else from Q0's guess), then Eq. (29)-(33)."""
    nB, ft = Q0.shape
    fi, nc = ind.shape[0], dep.shape[0]
    fw = frames_workspace(fr[0].shape[0], ft)
    ws = _workspace(model, ft)
    c, C, a = np.zeros(nc), np.zeros((nc, ft)), np.zeros(nc)
    Cd, Wk, r, s = np.zeros((nc, nc)), np.zeros((nc, nc)), np.zeros(nc), np.zeros(nc)
    q, qd, z = np.zeros(ft), np.zeros(ft), np.zeros(ft)
    M, k, g, kk = np.zeros((ft, ft)), np.zeros(ft), np.zeros(ft), np.zeros(ft)
    MJ = np.zeros((ft, fi))
    for p in range(nB):
        done = False
        near = warm and np.isfinite(last[0])
        for j in range(fi):  # warm only from a nearby state: the same branch
            near = near and abs(Q0[p, ind[j]] - last[ind[j]]) <= WARM_NEAR
        if near:
            q[:] = Q0[p]
            for i in range(nc):
                q[dep[i]] = last[dep[i]]
            done = _close(q, z, dep, fr, fw, pts, st, c, C, a, Cd, Wk, r, s)
        if not done:
            q[:] = Q0[p]
            done = _close(q, z, dep, fr, fw, pts, st, c, C, a, Cd, Wk, r, s)
        ok[p] = done
        if not done:
            continue
        last[:] = q
        for i in range(nc):  # cond(C_d) at the solution (the last iterate's C)
            for kx in range(nc):
                Cd[i, kx] = C[i, dep[kx]]
        cond[p] = _cond(Cd, Wk)
        # J_c = [I; -C_d^-1 C_i] column by column, then the dependent rates
        for j in range(fi):
            Jc[p, ind[j], j] = 1.0
            for i in range(nc):
                for kx in range(nc):
                    Cd[i, kx] = C[i, dep[kx]]
                r[i] = C[i, ind[j]]
            solve(Cd, r, s)
            for i in range(nc):
                Jc[p, dep[i], j] = -s[i]
        qd[:] = 0.0
        for j in range(fi):
            qd[ind[j]] = QDI[p, j]
        for i in range(nc):
            acc = 0.0
            for j in range(fi):
                acc += Jc[p, dep[i], j] * QDI[p, j]
            qd[dep[i]] = acc
        _constraints(q, qd, fr, fw, pts, c, C, a)  # c'' at the consistent state
        for i in range(nc):
            for kx in range(nc):
                Cd[i, kx] = C[i, dep[kx]]
            r[i] = a[i]
        solve(Cd, r, s)
        for i in range(nc):
            b[p, dep[i]] = -s[i]
        for j in range(ft):
            Q[p, j], QD[p, j] = q[j], qd[j]
        _dynamics(model, q, qd, ws, 0, M, k, g)
        _project(p, M, k, g, Bin, Jc, b, kk, MJ, Mb, kb, gb, Bb)


@numba.njit(cache=True, inline="always")
def _project(p, M, k, g, Bin, Jc, b, kk, MJ, Mb, kb, gb, Bb):  # pragma: no cover
    """Mbar = J_c^T M J_c, kbar = J_c^T (k + M b''), gbar = J_c^T g, Bbar = J_c^T B."""
    ft, fi = Jc.shape[1], Jc.shape[2]
    for i in range(ft):
        acc = k[i]
        for j in range(ft):
            acc += M[i, j] * b[p, j]
        kk[i] = acc
        for j in range(fi):
            acc = 0.0
            for m in range(ft):
                acc += M[i, m] * Jc[p, m, j]
            MJ[i, j] = acc
    for i in range(fi):
        ka = ga = 0.0
        for m in range(ft):
            ka += Jc[p, m, i] * kk[m]
            ga += Jc[p, m, i] * g[m]
        kb[p, i], gb[p, i] = ka, ga
        for j in range(fi):
            acc = 0.0
            for m in range(ft):
                acc += Jc[p, m, i] * MJ[m, j]
            Mb[p, i, j] = acc
        for j in range(Bin.shape[1]):
            acc = 0.0
            for m in range(ft):
                acc += Jc[p, m, i] * Bin[m, j]
            Bb[p, i, j] = acc
