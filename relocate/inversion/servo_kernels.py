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

Either deformation kinematics: the frames, the output and the loop points are
relocate.model.frames' recursion and material points, with the second-order terms as
optional inputs (the model tuple's Q and pQ, empty on the linear model), the dynamics
the model's kernel (classical_compiled._dynamics). The closed-form start (_guess) takes
the output's axial term and the loop points' (_shorten).
"""

from __future__ import annotations

import numba
import numpy as np

from ..model.frames import frames, material_point
from .classical_compiled import _dynamics, _solve, model_kinematics

__all__ = ["servo_rhs", "solve_driven", "driven_condition"]


@numba.njit(cache=True, inline="always")
def _shorten(Q, i, qb, e, nn, p0, p1):  # pragma: no cover - compiled
    """(p0, p1) - 1/2 [q_e^T Q[i, c] q_e] over the coordinates e..e+nn (nothing where Q's
    last axes are empty: the linear model)."""
    if Q.shape[3] == 0:
        return p0, p1
    h0 = h1 = 0.0  # 1/2 q^T Q_c q
    for a in range(nn):
        qa = qb[e + a]
        for b in range(nn):
            qq = 0.5 * qa * qb[e + b]
            h0 += Q[i, 0, a, b] * qq
            h1 += Q[i, 1, a, b] * qq
    return p0 - h0, p1 - h1


@numba.njit(cache=True, inline="always")
def _set_output(Qp, cw, pS):  # pragma: no cover - compiled
    """The candidate's output (Eq. (57)) into point 0 of the point data: its shape row
    c = cw[0] and, on the quadratic model, its axial term Q_w = cw[1:]."""
    n = cw.shape[1]
    for m in range(n):
        pS[0, 1, m] = cw[0, m]
    if Qp.shape[3] > 0:
        for m in range(n):
            for b in range(n):
                Qp[0, 0, m, b] = cw[1 + m, b]


@numba.njit(cache=True, inline="always")
def _point(sgn, j, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, r, H, a, row,
           kinematics):  # pragma: no cover - compiled
    """Add sgn times position, Jacobian and local acceleration of the material point j,
    pp0[j] + pS[j] q_e - 1/2 [q_e^T pQ[j] q_e] of body pbody[j] (the second-order term on
    the quadratic model only; FlexibleMultibodySystem._point_on), to rows row, row + 1
    (``kinematics``: the model's, relocate.model.frames)."""
    R, th, w, JR, Jth, aR, A, I2, z2, zf, z2f, Jk, out, jr = fw
    f = qb.shape[0]
    body = pbody[j]
    material_point(qb, qdb, pp0[j, 0], pp0[j, 1], pS[j], pQ[j], e0[body], n[body], A[body],
                   R[body], JR[body], Jth[body], aR[body], w[body], Jk, out, True,
                   kinematics)
    r[row] += sgn * out[0]
    r[row + 1] += sgn * out[1]
    for c in range(f):
        H[row, c] += sgn * Jk[0, c]
        H[row + 1, c] += sgn * Jk[1, c]
    a[row] += sgn * out[2]
    a[row + 1] += sgn * out[3]


@numba.njit(cache=True, inline="always")
def _kinematics(qb, qdb, model, fw, pbody, pp0, pS, y, ydd, xi, Xi,
                xidd):  # pragma: no cover - compiled
    """xi = [y(q) - y_d; c], Xi = [H; C] and xi'' = [a_y - ydd_d; c''] (Eq. (36)-(38)) of
    the output (point 0: the origin-frame point [x, d] of Eq. (57), on the quadratic
    model [x - 1/2 q_e^T Q_w q_e, d]) and the loop c = r_a - r_b (points 1, 2)."""
    parent, prismatic, angle, axis, at, S, Psi, Q, e0, n = model[0]
    pQ = model[1]
    kin = model_kinematics(model[2])  # a constant: no branch on the other model's terms
    frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, fw, True, kin)
    xi[:] = 0.0
    Xi[:, :] = 0.0
    xidd[:] = 0.0
    _point(1.0, 0, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, xi, Xi, xidd, 0, kin)
    _point(1.0, 1, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, xi, Xi, xidd, 2, kin)
    _point(-1.0, 2, pbody, pp0, pS, pQ, qb, qdb, e0, n, fw, xi, Xi, xidd, 2, kin)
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
    pQ = model[1]
    f = q.shape[0]
    n_i = x.shape[0] // 2
    n_r = f - n_i
    _set_output(pQ, cw, pS)  # the candidate's output: c (and Q_w) of Eq. (57)
    q[:] = 0.0
    for j in range(n_i):
        q[n_r + j] = x[j]
    _guess(q, y, pS, pQ, model[0][9][pbody[0]], e_out, x_out, gl, q)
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
    _dynamics(model[2], q, qd, ws, 0, M, k, g)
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
