"""Compiled (numba) kernels of the servo-constraint right-hand side Eq. (54) for one state
of one candidate output Eq. (57): the frame recursion, the kinematics of the output and of
the loop points (xi, Xi, xi'' of Eq. (36)-(38)), Newton's method on xi(q, t) = 0 from the
closed-form start of relocate.inversion.servo_setup, and the projected accelerations.

They compute what relocate.inversion.servo.ServoConstraintInversion computes in array
code (the tested reference), per state with scalar loops, for the machine of
relocate.inversion.servo_setup.parallel_servo: driven coordinates the n_r joint
coordinates, internal ones the elastic coordinates, desired output a StraightLine.

One difference of method, not of value: the accelerations of Eq. (50) are the unique
solution of the saddle-point system [M, -Theta; Xi, 0] [qdd; mu] = [g - k; -xi''] (M qdd
+ k = g + Theta mu and xi_dd = Xi qdd + xi'' = 0, Eq. (36), (38)), which is what the QR
projections Eq. (41)-(50) solve; it is regular exactly where Xi has full row rank, Theta
full column rank and J_l^T M J_r is regular, i.e. where the projections exist. Here it is
solved by Gaussian elimination with partial pivoting (NaN on a vanishing pivot, where
numpy's solve raises LinAlgError in the reference); the values agree to rounding.

Either deformation kinematics: the variant helpers of relocate.inversion.servo_variants.
"""

from __future__ import annotations

import numba
import numpy as np

from .classical_compiled import _solve
from .servo_variants import _column, _curvature, _dynamics, _set_output, _shorten

__all__ = ["frames_workspace", "servo_rhs", "solve_driven", "driven_condition"]


@numba.njit(cache=True)
def frames_workspace(nb, f):  # pragma: no cover - compiled
    """Scratch arrays of ``_frames`` and of the kinematics for nb bodies, f coordinates."""
    return (np.zeros((nb, 2)), np.zeros(nb), np.zeros((nb, 2, f)), np.zeros((nb, f)),
            np.zeros((nb, 2)), np.zeros(nb), np.zeros((nb, 2, 2)), np.zeros((2, f)),
            np.zeros(f), np.zeros(2))


@numba.njit(cache=True, inline="always")
def _frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Qa, e0, n,
            fw):  # pragma: no cover - compiled
    """Body frames R, theta, JR, Jtheta, local accelerations aR, angular rates w and
    rotations A (the recursion of FlexibleMultibodySystem._frames and of
    relocate.model._kernels.dynamics_state; the angles are linear in q, so their local
    accelerations vanish), the attachment points with their second-order terms Qa on the
    quadratic model (module docstring)."""
    R, th, JR, Jth, aR, w, A, JP, Jb, pa = fw
    f = qb.shape[0]
    for i in range(parent.shape[0]):
        p = parent[i]
        pa[0], pa[1] = at[i, 0], at[i, 1]
        if p < 0:
            Ap00, Ap01, Ap10, Ap11 = 1.0, 0.0, 0.0, 1.0
            Rp0 = Rp1 = wp = aRp0 = aRp1 = 0.0
            for c in range(f):
                JP[0, c] = 0.0
                JP[1, c] = 0.0
                Jb[c] = 0.0
            beta = 0.0
            np_ = 0
            ep = 0
        else:
            Ap00, Ap01, Ap10, Ap11 = A[p, 0, 0], A[p, 0, 1], A[p, 1, 0], A[p, 1, 1]
            Rp0, Rp1, wp = R[p, 0], R[p, 1], w[p]
            aRp0, aRp1 = aR[p, 0], aR[p, 1]
            for c in range(f):
                JP[0, c] = JR[p, 0, c]
                JP[1, c] = JR[p, 1, c]
                Jb[c] = Jth[p, c]
            np_ = n[p]
            ep = e0[p]
            beta = th[p]
            for m in range(np_):
                pa[0] += S[i, 0, m] * qb[ep + m]
                pa[1] += S[i, 1, m] * qb[ep + m]
                Jb[ep + m] += Psi[i, m]
                beta += Psi[i, m] * qb[ep + m]
            pa[0], pa[1] = _shorten(Qa, i, qb, ep, np_, pa[0], pa[1])
        Apa0 = Ap00 * pa[0] + Ap01 * pa[1]
        Apa1 = Ap10 * pa[0] + Ap11 * pa[1]
        P0, P1 = Rp0 + Apa0, Rp1 + Apa1
        if p >= 0:
            for c in range(f):
                JP[0, c] += -Apa1 * Jth[p, c]
                JP[1, c] += Apa0 * Jth[p, c]
        aP0 = aRp0 - wp * wp * Apa0
        aP1 = aRp1 - wp * wp * Apa1
        if p >= 0 and np_ > 0:
            v0 = 0.0
            v1 = 0.0
            for m in range(np_):
                s0, s1 = _column(Qa, S, i, m, qb, ep, np_)
                AS0 = Ap00 * s0 + Ap01 * s1
                AS1 = Ap10 * s0 + Ap11 * s1
                JP[0, ep + m] += AS0
                JP[1, ep + m] += AS1
                v0 += AS0 * qdb[ep + m]
                v1 += AS1 * qdb[ep + m]
            aP0 += 2.0 * wp * (-v1)
            aP1 += 2.0 * wp * v0
            aP0, aP1 = _curvature(Qa, i, qdb, ep, np_, Ap00, Ap01, Ap10, Ap11, aP0, aP1)
        wb = 0.0
        for c in range(f):
            wb += Jb[c] * qdb[c]
        s = qb[i]
        sd = qdb[i]
        if prismatic[i]:
            thi = beta + angle[i]
            d0, d1 = np.cos(beta + axis[i]), np.sin(beta + axis[i])
            R[i, 0], R[i, 1] = P0 + d0 * s, P1 + d1 * s
            for c in range(f):
                JR[i, 0, c] = JP[0, c] - d1 * s * Jb[c]
                JR[i, 1, c] = JP[1, c] + d0 * s * Jb[c]
                Jth[i, c] = Jb[c]
            JR[i, 0, i] += d0
            JR[i, 1, i] += d1
            aR[i, 0] = aP0 - wb * wb * s * d0 - 2.0 * wb * sd * d1
            aR[i, 1] = aP1 - wb * wb * s * d1 + 2.0 * wb * sd * d0
        else:
            thi = beta + angle[i] + s
            R[i, 0], R[i, 1] = P0, P1
            for c in range(f):
                JR[i, 0, c] = JP[0, c]
                JR[i, 1, c] = JP[1, c]
                Jth[i, c] = Jb[c]
            Jth[i, i] += 1.0
            aR[i, 0], aR[i, 1] = aP0, aP1
        th[i] = thi
        ct, st = np.cos(thi), np.sin(thi)
        A[i, 0, 0], A[i, 0, 1], A[i, 1, 0], A[i, 1, 1] = ct, -st, st, ct
        wi = 0.0
        for c in range(f):
            wi += Jth[i, c] * qdb[c]
        w[i] = wi


@numba.njit(cache=True, inline="always")
def _point(sgn, j, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, r, H, a,
           row):  # pragma: no cover - compiled
    """Add sgn times position, Jacobian and local acceleration of the material point j,
    pp0[j] + pS[j] q_e - 1/2 [q_e^T pQ[j] q_e] of body pbody[j] (the second-order term on
    the quadratic model only; FlexibleMultibodySystem._point_on), to rows row, row + 1."""
    R, th, JR, Jth, aR, w, A = fw[:7]
    f = qb.shape[0]
    body = pbody[j]
    e = e0[body]
    pa0, pa1 = pp0[j, 0], pp0[j, 1]
    for m in range(n[body]):
        pa0 += pS[j, 0, m] * qb[e + m]
        pa1 += pS[j, 1, m] * qb[e + m]
    pa0, pa1 = _shorten(pQ, j, qb, e, n[body], pa0, pa1)
    A00, A01, A10, A11 = A[body, 0, 0], A[body, 0, 1], A[body, 1, 0], A[body, 1, 1]
    Apa0 = A00 * pa0 + A01 * pa1
    Apa1 = A10 * pa0 + A11 * pa1
    r[row] += sgn * (R[body, 0] + Apa0)
    r[row + 1] += sgn * (R[body, 1] + Apa1)
    for c in range(f):
        H[row, c] += sgn * (JR[body, 0, c] - Apa1 * Jth[body, c])
        H[row + 1, c] += sgn * (JR[body, 1, c] + Apa0 * Jth[body, c])
    wb = w[body]
    v0 = 0.0
    v1 = 0.0
    for m in range(n[body]):
        s0, s1 = _column(pQ, pS, j, m, qb, e, n[body])
        AS0 = A00 * s0 + A01 * s1
        AS1 = A10 * s0 + A11 * s1
        H[row, e + m] += sgn * AS0
        H[row + 1, e + m] += sgn * AS1
        v0 += AS0 * qdb[e + m]
        v1 += AS1 * qdb[e + m]
    a0 = aR[body, 0] - wb * wb * Apa0 - 2.0 * wb * v1
    a1 = aR[body, 1] - wb * wb * Apa1 + 2.0 * wb * v0
    a0, a1 = _curvature(pQ, j, qdb, e, n[body], A00, A01, A10, A11, a0, a1)
    a[row] += sgn * a0
    a[row + 1] += sgn * a1


@numba.njit(cache=True, inline="always")
def _kinematics(qb, qdb, model, fw, pbody, pp0, pS, y, ydd, xi, Xi,
                xidd):  # pragma: no cover - compiled
    """xi = [y(q) - y_d; c], Xi = [H; C] and xi'' = [a_y - ydd_d; c''] (Eq. (36)-(38)) of
    the output (point 0: the origin-frame point [x, d] of Eq. (57), on the quadratic
    model [x - 1/2 q_e^T Q_w q_e, d]) and the loop c = r_a - r_b (points 1, 2)."""
    parent, prismatic, angle, axis, at, S, Psi, e0, n = model[0]
    Qa, pQ = model[1]
    _frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Qa, e0, n, fw)
    xi[:] = 0.0
    Xi[:, :] = 0.0
    xidd[:] = 0.0
    _point(1.0, 0, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, xi, Xi, xidd, 0)
    _point(1.0, 1, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, xi, Xi, xidd, 2)
    _point(-1.0, 2, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, xi, Xi, xidd, 2)
    for j in range(2):
        xi[j] -= y[j]
        xidd[j] -= ydd[j]


@numba.njit(cache=True, inline="always")
def _path(t, p0, dvec, t0, T, table, y, yd, ydd):  # pragma: no cover - compiled
    """The StraightLine's r_d, its velocity and acceleration at t (rest_to_rest)."""
    tau = (t - t0) / T
    x = min(max(tau, 0.0), 1.0)
    inside = 0.0 < tau < 1.0
    nc = table.shape[1]
    s0 = s1 = s2 = 0.0
    for d in range(3):
        if d > 0 and not inside:
            continue
        v = table[d, nc - 1]
        for j in range(nc - 2, -1, -1):
            v = v * x + table[d, j]
        if d == 0:
            s0 = v
        elif d == 1:
            s1 = v
        else:
            s2 = v
    for j in range(2):
        y[j] = p0[j] + s0 * dvec[j]
        yd[j] = (s1 / T) * dvec[j]
        ydd[j] = (s2 / T**2) * dvec[j]


@numba.njit(cache=True, inline="always")
def _guess(qb, r, pS, pQ, n_out, e_out, x_out, gl, q_fill):  # pragma: no cover - compiled
    """closed_form_start: s1, alpha from the output (point 0 of pS, pQ: the point [x, d]
    in the arm's frame, WeightedOutput.local), s2, beta from the deformed closure
    (branch 90-180 deg) into q_fill[0..3] = [s1, s2, alpha, beta]. On the quadratic
    model the loop points in their arms' frames carry their second-order terms (pQ[1],
    pQ[2]), so the start closes the quadratic loop exactly, as it closes the linear one;
    servo_setup.closed_form_start closes it with the linear points on both models, from
    where Newton needs one iteration more (measured: 5.1 against 2.7 us per solve)."""
    S_long, S_short, e_long, e_short, x_loop, l_short = gl
    d = 0.0
    for m in range(n_out):
        d += qb[e_out + m] * pS[0, 1, m]
    x_out = _shorten(pQ, 0, qb, e_out, n_out, x_out, 0.0)[0]
    rho = np.hypot(x_out, d)
    ang = np.arcsin(min(max(r[1] / rho, -1.0), 1.0))
    alpha = ang - np.arctan2(d, x_out)
    s1 = r[0] - rho * np.cos(ang)
    pl0, pl1 = x_loop, 0.0
    for m in range(S_long.shape[1]):
        pl0 += S_long[0, m] * qb[e_long + m]
        pl1 += S_long[1, m] * qb[e_long + m]
    pl0, pl1 = _shorten(pQ, 2, qb, e_long, S_long.shape[1], pl0, pl1)
    ca, sa = np.cos(alpha), np.sin(alpha)
    px = s1 + ca * pl0 - sa * pl1
    py = sa * pl0 + ca * pl1
    ps0, ps1 = l_short, 0.0
    for m in range(S_short.shape[1]):
        ps0 += S_short[0, m] * qb[e_short + m]
        ps1 += S_short[1, m] * qb[e_short + m]
    ps0, ps1 = _shorten(pQ, 1, qb, e_short, S_short.shape[1], ps0, ps1)
    rho2 = np.hypot(ps0, ps1)
    ang2 = np.pi - np.arcsin(min(max(py / rho2, -1.0), 1.0))
    q_fill[0], q_fill[1] = s1, px - rho2 * np.cos(ang2)
    q_fill[2], q_fill[3] = alpha, ang2 - np.arctan2(ps1, ps0)


@numba.njit(cache=True, inline="always")
def _cond(X, Wk):  # pragma: no cover - compiled
    """The 2-norm condition number of the square X (s_max / s_min, inf if singular) by
    one-sided Jacobi (Hestenes) rotations of a copy Wk, which give the small singular
    values to high relative accuracy without LAPACK's allocations (about 1 us per call
    saved). numpy.linalg.cond, the reference's, agrees to 1e-7 up to condition numbers
    of 1e9 (tests/test_weights_compiled.py), so both decide the limit alike but within
    that much of it."""
    n = X.shape[0]
    for i in range(n):
        for j in range(n):
            Wk[i, j] = X[i, j]
    for _ in range(30):
        rotated = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                a = b = c = 0.0
                for r in range(n):
                    a += Wk[r, i] * Wk[r, i]
                    b += Wk[r, j] * Wk[r, j]
                    c += Wk[r, i] * Wk[r, j]
                if abs(c) <= 1e-15 * np.sqrt(a * b) or c == 0.0:
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * c)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / np.sqrt(1.0 + t * t)
                sn = cs * t
                for r in range(n):
                    wi, wj = Wk[r, i], Wk[r, j]
                    Wk[r, i] = cs * wi - sn * wj
                    Wk[r, j] = sn * wi + cs * wj
        if not rotated:
            break
    smax, smin = 0.0, np.inf
    for j in range(n):
        a = 0.0
        for r in range(n):
            a += Wk[r, j] * Wk[r, j]
        a = np.sqrt(a)
        smax, smin = max(smax, a), min(smin, a)
    return smax / smin if smin > 0.0 else np.inf


def driven_condition(X) -> float:
    """_cond of a square matrix (for the tests)."""
    X = np.ascontiguousarray(X, dtype=float)
    return float(_cond_py(X, np.zeros_like(X)))


@numba.njit(cache=True)
def _cond_py(X, Wk):  # pragma: no cover - compiled
    return _cond(X, Wk)


@numba.njit(cache=True)
def solve_driven(x, y, yd, cw, geo, model, sb):  # pragma: no cover - compiled
    """Consistent q, qd (in sb) from the internal state x = [q_e, qd_e] and the desired
    output y, yd: Newton on xi(q, t) = 0 for the driven coordinates from the closed-form
    start (servo.ServoConstraintInversion.solve_driven with relocate.model.constraints.
    newton's acceptance: max |xi| <= tol, or a stall at <= stall_tol), the condition of
    the driven block checked at every iterate; then xi_dot = 0 for their velocities.
    Returns False where Newton fails or the driven block is singular (the reference
    raises AssemblyError or SingularConstraintError there)."""
    (pbody, pp0, pS, e_out, x_out, gl, tol, stall, max_iter, cond_max) = geo
    fw, q, qd, z, xi, Xi, xidd, Xd, r4, s4, yddz, Wk = sb
    pQ = model[1][1]
    f = q.shape[0]
    n_i = x.shape[0] // 2
    n_r = f - n_i
    _set_output(pQ, cw, pS)  # the candidate's output: c (and Q_w) of Eq. (57)
    q[:] = 0.0
    for j in range(n_i):
        q[n_r + j] = x[j]
    _guess(q, y, pS, pQ, model[0][8][pbody[0]], e_out, x_out, gl, q)
    prev = np.inf
    done = False
    for _ in range(max_iter + 1):
        _kinematics(q, z, model, fw, pbody, pp0, pS, y, yddz, xi, Xi, xidd)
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
def servo_rhs(t, x, cw, geo, path, model, Bin, ws, sb, db, out):  # pragma: no cover
    """x' = [qd_e, qdd_e] of Eq. (54) for one candidate (coefficients cw of Eq. (57),
    on the quadratic model [c; Q_w]) on ``model`` (servo_compiled._arguments: frame
    arrays, second-order data, the dynamics kernel's model); NaN where the algebraic
    part fails or the saddle-point system is singular."""
    pbody, pp0, pS = geo[:3]
    fw, q, qd, z, xi, Xi, xidd, Xd, r4, s4, yddz, Wk = sb
    y, yd, ydd, M, k, g, K, rr, sol = db
    f = q.shape[0]
    n_i = x.shape[0] // 2
    n_r = f - n_i
    nx = xi.shape[0]
    nu = Bin.shape[1]
    _path(t, path[0], path[1], path[2][0], path[2][1], path[3], y, yd, ydd)
    if not solve_driven(x, y, yd, cw, geo, model, sb):
        out[:] = np.nan
        return
    _kinematics(q, qd, model, fw, pbody, pp0, pS, y, ydd, xi, Xi, xidd)
    _dynamics(model[1], model[2][0], q, qd, ws, M, k, g)
    for i in range(f, f + nx):
        for j in range(f, f + nx):
            K[i, j] = 0.0
    for i in range(f):
        for j in range(f):
            K[i, j] = M[i, j]
        for j in range(nu):
            K[i, f + j] = -Bin[i, j]
        for j in range(nx - nu):
            K[i, f + nu + j] = -Xi[nu + j, i]  # -C^T: Theta = [B, C^T]
        rr[i] = g[i] - k[i]
    for i in range(nx):
        for j in range(f):
            K[f + i, j] = Xi[i, j]
        rr[f + i] = -xidd[i]
    _solve(K, rr, sol)
    for j in range(n_i):
        out[j] = x[n_i + j]
        out[n_i + j] = sol[n_r + j]
