"""Compiled (numba) kernels of the servo-constraint right-hand side Eq. (54) for the
weighted output of *any* machine with kinematic loops (relocate.inversion.loop_output),
for one state of one weight vector: what ServoConstraintInversion computes in array code
with a LoopPointOutput (frame ``secant``) or a ScaledPointOutput (``tangent``), the
driven coordinates all the joint coordinates and the internal ones the elastic
coordinates.

The output of the closed machine, y(q; w) = r_ee(q_a, p~, W q_e) with c(q_a, p~, W q_e) =
0, has a Newton iteration of its own (``_closed_output``): the passive joints p~ of the
scaled machine from the real ones, then their rates from C~ qd~ = 0, the end-effector's
kinematics at the scaled state and its Jacobian and local acceleration over the
independent coordinates, H_i = H~_i - Z C~_i and a_i = a~ - Z c~'' with Z = H~_d C~_d^-1
(the reference's H J_c and a + H b'' of relocate.inversion.minimal, Eq. (29)-(30)). The
tangent frame has no passive joints to solve (an empty ``dep``): y = r_ee(q_r, W q_e).

The outer Newton on xi = [y - y_d; c(q)] starts from the rigid inverse kinematics' node
nearest to y_d (relocate.kinematics.guesses.RigidStart) and accepts as
relocate.model.constraints.newton; the accelerations are the saddle-point system of
relocate.inversion.servo_kernels (the QR projections' unique solution). The values agree
with the array reference to rounding (tests/test_five_bar_compiled.py).
"""

from __future__ import annotations

import numba
import numpy as np

from ..model.frames import AUTO, frames, frames_workspace
from .classical_compiled import _dynamics, _solve, _workspace
from .servo_kernels import _cond, _path, _point

__all__ = ["loop_rhs", "loop_solve_driven", "loop_newton", "loop_buffers"]


@numba.njit(cache=True)
def loop_buffers(model, f, n_c, n_d):  # pragma: no cover - compiled
    """The kernels' scratch for f coordinates, n_c loop equations and n_d passive joints
    of the output: dynamics workspace ws, servo buffers sb, inner buffers ib and dynamics
    buffers db."""
    nb = model[0][0].shape[0]
    nx = 2 + n_c
    n_r = nx
    ws = _workspace(model[1], f)
    sb = (frames_workspace(nb, f), np.zeros(f), np.zeros(f), np.zeros(f), np.zeros(nx),
          np.zeros((nx, f)), np.zeros(nx), np.zeros((n_r, n_r)), np.zeros(n_r),
          np.zeros(n_r), np.zeros(2), np.zeros((n_r, n_r)))
    ib = (np.zeros(f), np.zeros(f), np.zeros(n_c), np.zeros((n_c, f)), np.zeros(n_c),
          np.zeros((n_d, n_d)), np.zeros((n_d, n_d)), np.zeros(n_d), np.zeros(n_d),
          np.zeros(2), np.zeros((2, f)), np.zeros(2), np.zeros((2, n_d)), np.zeros((2, f)),
          np.zeros(2))
    db = (np.zeros(2), np.zeros(2), np.zeros(2), np.zeros((f, f)), np.zeros(f),
          np.zeros(f), np.zeros((f + nx, f + nx)), np.zeros(f + nx), np.zeros(f + nx))
    return ws, sb, ib, db


@numba.njit(cache=True)
def _frames_at(qb, qdb, fr, fw):  # pragma: no cover - compiled
    """The frames at qb, qdb into fw (``frames``, not inlined: the kernels below call it
    as functions, which keeps their compilation small)."""
    parent, prismatic, angle, axis, at, S, Psi, Q, e0, n = fr
    frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, fw, True)


@numba.njit(cache=True)
def _loops(qb, qdb, fr, fw, pts, c, C, a, row0):  # pragma: no cover - compiled
    """The frames at qb, qdb, then c = r_a - r_b, C and c'' (local) of every loop (points
    1, 2, 3, 4, ... of the point data: a_1, b_1, a_2, ...) into rows row0.."""
    e0, n = fr[8], fr[9]
    pbody, pp0, pS, pQ = pts
    _frames_at(qb, qdb, fr, fw)
    nl = (pbody.shape[0] - 1) // 2
    for i in range(row0, row0 + 2 * nl):
        c[i] = 0.0
        a[i] = 0.0
        for j in range(C.shape[1]):
            C[i, j] = 0.0
    for lp in range(nl):
        _point(1.0, 1 + 2 * lp, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, c, C, a,
               row0 + 2 * lp, AUTO)
        _point(-1.0, 2 + 2 * lp, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, c, C, a,
               row0 + 2 * lp, AUTO)


@numba.njit(cache=True)
def _inner_newton(qs, geo, fr, fw, ib):  # pragma: no cover - compiled
    """The scaled machine's passive joints qs[dep] from c(qs) = 0 (Newton from their
    values in qs, the acceptance and condition check of ConstrainedSystem.
    solve_positions); False where it fails. On return cc, CC hold c, C at the solution."""
    pts, dep = geo[0], geo[1]
    tol, stall, cond_max = geo[8], geo[5], geo[9]
    zq, qds, cc, CC, ac, Cd, Wc, rc, sc = ib[:9]
    nd = dep.shape[0]
    prev = np.inf
    for _ in range(30 + 1):  # solve_positions' max_iter
        _loops(qs, zq, fr, fw, pts, cc, CC, ac, 0)
        for i in range(nd):
            for k in range(nd):
                Cd[i, k] = CC[i, dep[k]]
        if not _cond(Cd, Wc) <= cond_max:
            return False
        res = 0.0
        for i in range(nd):
            res = max(res, abs(cc[i]))
        if res != res:
            return False
        if res <= tol or (res >= 0.5 * prev and res <= stall):
            return True
        for i in range(nd):
            rc[i] = cc[i]
        _solve(Cd, rc, sc)
        for k in range(nd):
            qs[dep[k]] -= sc[k]
            if not np.isfinite(qs[dep[k]]):
                return False
        prev = res
    return False


@numba.njit(cache=True)
def _closed_output(q, qd, w, geo, fr, fw, ib, qs, Hy, ay):  # pragma: no cover - compiled
    """The weighted output at q, qd (module docstring): y (ib[9]), H (Hy, 2 x f, zero
    over the passive joints dep) and the local acceleration ay; False where the inner
    Newton fails. qs (sb[1]) and qds (ib[1]) hold the scaled state."""
    pts, dep, cols = geo[0], geo[1], geo[2]
    zq, qds, cc, CC, ac, Cd, Wc, rc, sc, ee_r, ee_H, ee_a, Z = ib[:13]
    pbody, pp0, pS, pQ = pts
    e0, n = fr[8], fr[9]
    f = q.shape[0]
    nd = dep.shape[0]
    for j in range(f):
        qs[j], qds[j] = q[j], qd[j]
    for m in range(cols.shape[0]):
        qs[cols[m]] = w[m] * q[cols[m]]
        qds[cols[m]] = w[m] * qd[cols[m]]
    if nd > 0:
        if not _inner_newton(qs, geo, fr, fw, ib):
            return False
        for k in range(nd):
            qds[dep[k]] = 0.0
        for i in range(nd):
            a = 0.0
            for j in range(f):
                a += CC[i, j] * qds[j]
            rc[i] = a
            for k in range(nd):
                Cd[i, k] = CC[i, dep[k]]
        _solve(Cd, rc, sc)
        for k in range(nd):
            qds[dep[k]] = -sc[k]
        _loops(qs, qds, fr, fw, pts, cc, CC, ac, 0)  # c~'' at the scaled state
    else:
        _frames_at(qs, qds, fr, fw)
    ee_r[:] = 0.0
    ee_H[:, :] = 0.0
    ee_a[:] = 0.0
    _point(1.0, 0, pbody, pp0, pS, pQ, qs, qds, e0, n, fw, ee_r, ee_H, ee_a, 0, AUTO)
    for r in range(2):  # Z[r] = C~_d^-T H~_d[r]
        for i in range(nd):
            rc[i] = ee_H[r, dep[i]]
            for k in range(nd):
                Cd[i, k] = CC[k, dep[i]]
        _solve(Cd, rc, sc)
        for i in range(nd):
            Z[r, i] = sc[i]
    for r in range(2):
        acc = ee_a[r]
        for i in range(nd):
            acc -= Z[r, i] * ac[i]
        ay[r] = acc
        for j in range(f):
            h = ee_H[r, j]
            for i in range(nd):
                h -= Z[r, i] * CC[i, j]
            Hy[r, j] = h
        for k in range(nd):
            Hy[r, dep[k]] = 0.0
        for m in range(cols.shape[0]):
            Hy[r, cols[m]] *= w[m]
    return True


@numba.njit(cache=True)
def _kinematics(q, qd, w, geo, model, sb, ib, y, ydd):  # pragma: no cover - compiled
    """xi = [y(q; w) - y_d; c], Xi = [H; C], xi'' = [a_y - ydd_d; c''] (Eq. (36)-(38));
    False where the output's inner Newton fails."""
    fw, qs, _, _, xi, Xi, xidd = sb[:7]
    fr = model[0]
    yv, Hy, ay = ib[9], ib[13], ib[14]
    if not _closed_output(q, qd, w, geo, fr, fw, ib, qs, Hy, ay):
        return False
    for r in range(2):
        xi[r] = yv[r] - y[r]
        xidd[r] = ay[r] - ydd[r]
        for j in range(q.shape[0]):
            Xi[r, j] = Hy[r, j]
    _loops(q, qd, fr, fw, geo[0], xi, Xi, xidd, 2)
    return True


@numba.njit(cache=True)
def loop_solve_driven(x, y, yd, w, geo, model, sb, ib):  # pragma: no cover - compiled
    """Consistent q, qd (sb[2], sb[3]) from the internal state x = [q_e, qd_e] and the
    desired output y, yd: Newton on xi(q, t) = 0 for the joint coordinates from the
    nearest rigid node (RigidStart), the driven block's condition checked at every
    iterate, then xi_dot = 0 for their rates. False where it fails (the reference raises
    AssemblyError or SingularConstraintError)."""
    keys, qn = geo[3][0], geo[3][1]
    best, dbest = 0, np.inf
    for k in range(keys.shape[0]):
        d0, d1 = y[0] - keys[k, 0], y[1] - keys[k, 1]
        d = d0 * d0 + d1 * d1
        if d < dbest:
            best, dbest = k, d
    return loop_newton(x, y, yd, w, qn[best], geo, model, sb, ib)


@numba.njit(cache=True, inline="always")
def loop_newton(x, y, yd, w, start, geo, model, sb, ib):  # pragma: no cover - compiled
    """loop_solve_driven from the joint coordinates start[:n_r] (the rigid node, or the
    last solution: relocate.inversion.servo_evaluation's warm start)."""
    tol, stall, max_iter, cond_max = geo[4], geo[5], geo[6], geo[7]
    fw, _, q, qd, xi, Xi, xidd, Xd, r4, s4, yddz, Wk = sb
    zq = ib[0]
    f = q.shape[0]
    n_i = x.shape[0] // 2
    n_r = f - n_i
    q[:] = 0.0
    for j in range(n_i):
        q[n_r + j] = x[j]
    for j in range(n_r):
        q[j] = start[j]
    prev = np.inf
    done = False
    for _ in range(max_iter + 1):
        if not _kinematics(q, zq, w, geo, model, sb, ib, y, yddz):
            return False
        for i in range(n_r):
            for j in range(n_r):
                Xd[i, j] = Xi[i, j]
        if not _cond(Xd, Wk) <= cond_max:
            return False
        res = 0.0
        for i in range(n_r):
            res = max(res, abs(xi[i]))
        if res != res:
            return False
        done = res <= tol or (res >= 0.5 * prev and res <= stall)
        if done:
            break
        r4[:] = xi
        _solve(Xd, r4, s4)
        fin = True
        for j in range(n_r):
            q[j] -= s4[j]
            fin = fin and np.isfinite(q[j])
        prev = res
        if not fin:
            return False
    if not done:
        return False
    for j in range(n_r):
        for i in range(n_r):
            Xd[i, j] = Xi[i, j]
    for i in range(n_r):
        a = -yd[i] if i < 2 else 0.0
        for j in range(n_i):
            a += Xi[i, n_r + j] * x[n_i + j]
        r4[i] = a
    _solve(Xd, r4, s4)
    for j in range(n_r):
        qd[j] = -s4[j]
    for j in range(n_i):
        qd[n_r + j] = x[n_i + j]
    return True


@numba.njit(cache=True)
def loop_rhs(t, x, w, geo, path, model, Bin, ws, sb, ib, db, out):  # pragma: no cover
    """x' = [qd_e, qdd_e] of Eq. (54) for the weights w; NaN where the algebraic part
    fails or the saddle-point system [M, -Theta; Xi, 0] is singular."""
    fw, _, q, qd, xi, Xi, xidd = sb[:7]
    y, yd, ydd, M, k, g, K, rr, sol = db
    f = q.shape[0]
    n_i = x.shape[0] // 2
    n_r = f - n_i
    nx = xi.shape[0]
    nu = Bin.shape[1]
    _path(t, path[0], path[1], path[2][0], path[2][1], path[3], y, yd, ydd)
    if not loop_solve_driven(x, y, yd, w, geo, model, sb, ib):
        out[:] = np.nan
        return
    if not _kinematics(q, qd, w, geo, model, sb, ib, y, ydd):
        out[:] = np.nan
        return
    _dynamics(model[1], q, qd, ws, 0, M, k, g)
    for i in range(f + nx):
        for j in range(f + nx):
            K[i, j] = 0.0
    for i in range(f):
        for j in range(f):
            K[i, j] = M[i, j]
        for j in range(nu):
            K[i, f + j] = -Bin[i, j]
        for j in range(nx - 2):
            K[i, f + nu + j] = -Xi[2 + j, i]  # -C^T: Theta = [B, C^T]
        rr[i] = g[i] - k[i]
    for i in range(nx):
        for j in range(f):
            K[f + i, j] = Xi[i, j]
        rr[f + i] = -xidd[i]
    _solve(K, rr, sol)
    for j in range(n_i):
        out[j] = x[n_i + j]
        out[n_i + j] = sol[n_r + j]
