"""The loop closure c(q) = 0 (Eq. (24)) in compiled code: Newton's method on the dependent
coordinates, each iterate's c and C = dc/dq from the compiled frame recursion
(relocate.model.frames: the loop points as material points, with their second-order
terms on the quadratic model), warm-started from the q it is given (the last solution
along a trajectory).

The same iteration as relocate.model.constraints.newton (the array reference,
ConstrainedSystem.solve_positions): accepted where max |c| <= tol, or where it stalls
(no halving of max |c|) at <= stall_tol; the step solves C_d dq = c by Gaussian
elimination with partial pivoting (``solve``, also the compiled engines' solver). The
two agree to rounding, not to the bit (tests/test_kernels.py). For the plants' loop
machines (relocate.plant.loops), whose array Newton over single states costs ~50 us a
call in numpy dispatch.
"""

from __future__ import annotations

import numba
import numpy as np

from .frames import frames, frames_workspace, material_point

__all__ = ["closure_data", "solve_closure", "solve"]


def closure_data(system):
    """The compiled loop closure's data of a ConstrainedSystem: the tree's frame arrays
    and its loop points [a_1, b_1, a_2, ...] as bodies (L,), p0 (L, 2), S (L, 2, nmax) and
    Q (L, 2, nmax, nmax) on the quadratic model, (L, 2, 0, 0) on the linear one."""
    tree = system.tree
    quadratic = hasattr(tree, "quadratic_kernel_data")
    data = (tree.quadratic_kernel_data if quadratic else tree.kernel_data)()[0]
    pts = system.loop_points
    nmax = data.S.shape[2]
    nq = nmax if quadratic else 0
    pbody = np.array([p.body for p in pts], dtype=np.int64)
    pp0 = np.array([[p.x, p.y] for p in pts], float)
    pS, pQ = np.zeros((len(pts), 2, nmax)), np.zeros((len(pts), 2, nq, nq))
    for j, p in enumerate(pts):
        S = tree.bodies[p.body].shape_at(p.x, p.y)[0]
        k = S.shape[1]
        pS[j, :, :k] = S
        if quadratic and k:
            pQ[j, :, :k, :k] = tree.quadratic_term(p)
    return data.arrays()[:10], pbody, pp0, pS, pQ


def solve_closure(cdata, q, dependent, *, tol: float = 1e-12, stall_tol: float = 1e-10,
                  max_iter: int = 30):
    """Newton on c(q) = 0 for the coordinates ``dependent`` from q (B, f) or (f,) (the
    others fixed). Returns ``(q, residual, converged)``: the solved q (same shape),
    max |c| (B,) at it and whether Newton converged (B,) (False also where C_d turns
    singular or an iterate is not finite)."""
    q = np.array(q, dtype=float)
    single = q.ndim == 1
    q = np.ascontiguousarray(np.atleast_2d(q))
    res, ok = np.zeros(q.shape[0]), np.zeros(q.shape[0], dtype=np.bool_)
    frames_, pbody, pp0, pS, pQ = cdata
    _close(q, np.asarray(dependent, dtype=np.int64), frames_, pbody, pp0, pS, pQ,
           float(tol), float(stall_tol), int(max_iter), res, ok)
    return (q[0], res[0], bool(ok[0])) if single else (q, res, ok)


@numba.njit(cache=True, inline="always")
def solve(N, r, sol):  # pragma: no cover - compiled
    """sol = N^-1 r by Gaussian elimination with partial pivoting (N, r overwritten);
    NaN where a pivot vanishes (a singular matrix)."""
    n = r.shape[0]
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(N[i, c]) > abs(N[p, c]):
                p = i
        if not N[p, c] != 0.0:
            sol[:] = np.nan
            return
        if p != c:
            for j in range(n):
                N[c, j], N[p, j] = N[p, j], N[c, j]
            r[c], r[p] = r[p], r[c]
        for i in range(c + 1, n):
            m = N[i, c] / N[c, c]
            for j in range(c, n):
                N[i, j] -= m * N[c, j]
            r[i] -= m * r[c]
    for i in range(n - 1, -1, -1):
        a = r[i]
        for j in range(i + 1, n):
            a -= N[i, j] * sol[j]
        sol[i] = a / N[i, i]


@numba.njit(cache=True, nogil=True)
def _close(q, dep, fr, pbody, pp0, pS, pQ, tol, stall_tol, max_iter, res,
           ok):  # pragma: no cover - compiled
    parent, prismatic, angle, axis, at, S, Psi, Q, e0, n = fr
    f = q.shape[1]
    nc = pbody.shape[0]  # two points, two equations per loop
    fw = frames_workspace(parent.shape[0], f)
    R, th, w, JR, Jth, aR, A, I2, z2, zf, z2f, Jk, out, jr = fw
    c, C = np.zeros(nc), np.zeros((nc, f))
    Cd, s = np.zeros((nc, nc)), np.zeros(nc)
    for b in range(q.shape[0]):
        qb = q[b]
        prev = np.inf
        done = False
        r_ = np.inf
        for _ in range(max_iter + 1):
            frames(qb, zf, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, fw, False)
            for j in range(nc):
                bj = pbody[j]
                material_point(qb, zf, pp0[j, 0], pp0[j, 1], pS[j], pQ[j], e0[bj], n[bj],
                               A[bj], R[bj], JR[bj], Jth[bj], aR[bj], w[bj], Jk, out,
                               False)
                row = 2 * (j // 2)
                sgn = 1.0 if j % 2 == 0 else -1.0
                if j % 2 == 0:
                    c[row], c[row + 1] = out[0], out[1]
                    for k in range(f):
                        C[row, k], C[row + 1, k] = Jk[0, k], Jk[1, k]
                else:
                    c[row] += sgn * out[0]
                    c[row + 1] += sgn * out[1]
                    for k in range(f):
                        C[row, k] += sgn * Jk[0, k]
                        C[row + 1, k] += sgn * Jk[1, k]
            r_ = 0.0
            for i in range(nc):
                r_ = max(r_, abs(c[i]))
            if r_ != r_:
                break
            done = r_ <= tol or (r_ >= 0.5 * prev and r_ <= stall_tol)
            if done:
                break
            for i in range(nc):
                for k in range(nc):
                    Cd[i, k] = C[i, dep[k]]
            solve(Cd, c, s)
            fin = True
            for k in range(nc):
                qb[dep[k]] -= s[k]
                fin = fin and np.isfinite(qb[dep[k]])
            prev = r_
            if not fin:
                break
        res[b] = r_
        ok[b] = done
