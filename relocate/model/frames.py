"""The compiled (numba) frame recursion of the planar tree: one code for every kernel.

Every compiled kernel of the project walks the tree the same way: body frames from the
ground outwards (position R, angle theta, their Jacobians JR, Jtheta, the local
acceleration aR of the origin and the angular rate w), each attachment point and each
marked point a material point p0 + S q_e of its body, on the model with second-order
deformation kinematics (relocate.model.quadratic) p0 + S q_e - 1/2 [q_e^T Q_c q_e]. The
linear model's dynamics (relocate.model._kernels), the quadratic model's
(relocate.model._quadratic_kernels) and the servo-constraints' kinematics
(relocate.inversion.servo_kernels: the output and the loop points) all call ``frames``
and ``material_point`` below.

The second-order terms are an optional input: an array Q whose last two axes are empty
(shape (nb, 2, 0, 0) for the attachments, (2, 0, 0) for a point) is the linear model,
and the kernels then run the linear arithmetic, operation for operation, as before the
merge (the same bits). A kernel that knows its model passes ``kinematics=LINEAR`` or
``QUADRATIC``, a constant: ``frames`` and ``material_point`` are inlined, so the
constant reaches the compiler and each model's machine code has no branch on the
second-order terms (the dynamics kernels, the servo kernels); the default AUTO decides
per call from Q's shape (the loop closure, the grid points). Left to run time inside the
point loop, those branches made the linear serial engine 35 % slower than the separate
variants of before the merge (docs/speed.md). ``frames`` is inlined (called instead, it
made the engines 30-40 % slower: measured with benchmarks/bench_engines.py), and the
Python source runs on CasADi symbols too
(relocate.baselines.symbolic rebinds these functions by name in the modules that import
them).

Every frame angle is linear in q (joint coordinates and slopes Psi q_e of the parents),
so the frames have no local angular acceleration. ``point_positions`` is the
positions-only pass (no Jacobians, no rates: a third of the arithmetic) that the linear
model's end-effector observation uses on the grid; its sums keep that engine's order.
``second_order_terms`` is the array code's second-order term of a material point (the
frame recursion of relocate.model.system, the kernels' reference).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["frames_workspace", "material_point", "frames", "point_state", "point_positions",
           "second_order_terms", "AUTO", "LINEAR", "QUADRATIC"]

#: ``kinematics`` of ``frames`` and ``material_point``: decided per call from Q's shape,
#: or known to the caller (a compile-time constant: no branch in the machine code)
AUTO, LINEAR, QUADRATIC = -1, 0, 1


@numba.njit(cache=True)
def frames_workspace(nb, f):  # pragma: no cover - compiled
    """The scratch of ``frames`` for nb bodies and f coordinates (allocated once per
    batch): the frames R, th, w, JR, Jth, aR, A, the ground's constant frame I2, z2, zf,
    z2f (never written) and the point scratch Jk, out, jr."""
    return (np.zeros((nb, 2)), np.zeros(nb), np.zeros(nb), np.zeros((nb, 2, f)),
            np.zeros((nb, f)), np.zeros((nb, 2)), np.zeros((nb, 2, 2)), np.eye(2),
            np.zeros(2), np.zeros(f), np.zeros((2, f)), np.zeros((2, f)), np.zeros(4),
            np.zeros(f))


@numba.njit(cache=True, inline="always")
def material_point(qb, qdb, p00, p01, S, Q, e, ni, A, R, JR, Jth, aR, w, Jout, out,
                   expanded, kinematics=AUTO):  # pragma: no cover - compiled
    """Position (out[0:2]), Jacobian (Jout, 2 x f) and local acceleration (out[2:4]) of
    the point p0 + S q_e - 1/2 [q_e^T Q_c q_e] (no second-order term where Q's last axes
    are empty) of a body with frame (A, R, JR, Jth, aR, w) and elastic coordinates
    e..e+ni. The position's second-order sum in one of two orders of the same terms:
    p0 + 1/2 (S + P) q_e (the dynamics' and the end-effector's) or, ``expanded``,
    (p0 + S q_e) - 1/2 sum Q_ab q_a q_b (the servo kernels'): they differ by rounding,
    and each caller keeps the order its results were pinned with. ``kinematics``:
    LINEAR, QUADRATIC or AUTO (module docstring)."""
    f = qb.shape[0]
    second = Q.shape[2] > 0 if kinematics == AUTO else kinematics == QUADRATIC
    p0_, p1_ = p00, p01
    v0 = v1 = 0.0  # A P qd_e
    d0 = d1 = 0.0  # pdd = -[qd^T Q_c qd]
    for c in range(f):
        Jout[0, c] = JR[0, c]
        Jout[1, c] = JR[1, c]
    for a in range(ni):
        qa, qda = qb[e + a], qdb[e + a]
        P0, P1 = S[0, a], S[1, a]
        if second:
            for b in range(ni):
                P0 -= Q[0, a, b] * qb[e + b]
                P1 -= Q[1, a, b] * qb[e + b]
                d0 -= Q[0, a, b] * qda * qdb[e + b]
                d1 -= Q[1, a, b] * qda * qdb[e + b]
            if expanded:
                p0_ += S[0, a] * qa
                p1_ += S[1, a] * qa
            else:  # p = p0 + S q - 1/2 q^T Q q = p0 + 1/2 (S + P) q with P = S - Q q
                p0_ += 0.5 * (S[0, a] + P0) * qa
                p1_ += 0.5 * (S[1, a] + P1) * qa
        else:
            p0_ += S[0, a] * qa
            p1_ += S[1, a] * qa
        AP0 = A[0, 0] * P0 + A[0, 1] * P1
        AP1 = A[1, 0] * P0 + A[1, 1] * P1
        Jout[0, e + a] += AP0
        Jout[1, e + a] += AP1
        v0 += AP0 * qda
        v1 += AP1 * qda
    if second and expanded:
        h0 = h1 = 0.0  # 1/2 q^T Q_c q
        for a in range(ni):
            qa = qb[e + a]
            for b in range(ni):
                qq = 0.5 * qa * qb[e + b]
                h0 += Q[0, a, b] * qq
                h1 += Q[1, a, b] * qq
        p0_, p1_ = p0_ - h0, p1_ - h1
    Ap0 = A[0, 0] * p0_ + A[0, 1] * p1_
    Ap1 = A[1, 0] * p0_ + A[1, 1] * p1_
    for c in range(f):
        Jout[0, c] -= Ap1 * Jth[c]
        Jout[1, c] += Ap0 * Jth[c]
    out[0], out[1] = R[0] + Ap0, R[1] + Ap1
    a0 = aR[0] - w * w * Ap0 - 2.0 * w * v1
    a1 = aR[1] - w * w * Ap1 + 2.0 * w * v0
    if second:
        a0 = a0 + A[0, 0] * d0 + A[0, 1] * d1
        a1 = a1 + A[1, 0] * d0 + A[1, 1] * d1
    out[2], out[3] = a0, a1


@numba.njit(cache=True, inline="always")
def frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, fw, expanded,
           kinematics=AUTO):  # pragma: no cover - compiled
    """Every body frame of one state, from the ground outwards, into the workspace ``fw``
    of ``frames_workspace``: R, th, w, JR, Jth, aR, A (each attachment point a
    ``material_point`` of the parent, with its second-order term Q[i] if any, summed
    ``expanded`` or not; ``kinematics`` as there). ``fw`` may be longer than the
    workspace (the kernels' own scratch after it): only its first 14 entries are read."""
    R, th, w, JR, Jth, aR, A, I2, z2, zf, z2f, Jk = fw[0], fw[1], fw[2], fw[3], fw[4], \
        fw[5], fw[6], fw[7], fw[8], fw[9], fw[10], fw[11]
    out, jr = fw[12], fw[13]
    nb, f = parent.shape[0], qb.shape[0]
    for i in range(nb):
        p = parent[i]
        if p < 0:
            material_point(qb, qdb, at[i, 0], at[i, 1], S[i], Q[i], 0, 0, I2, z2, z2f,
                           zf, z2, 0.0, Jk, out, expanded, kinematics)
            for c in range(f):
                jr[c] = 0.0
            beta = 0.0
        else:
            material_point(qb, qdb, at[i, 0], at[i, 1], S[i], Q[i], e0[p], n[p], A[p],
                           R[p], JR[p], Jth[p], aR[p], w[p], Jk, out, expanded, kinematics)
            beta = th[p]
            for c in range(f):
                jr[c] = Jth[p, c]
            for a in range(n[p]):
                jr[e0[p] + a] += Psi[i, a]
                beta += Psi[i, a] * qb[e0[p] + a]
        wb = 0.0
        for c in range(f):
            wb += jr[c] * qdb[c]
        s, sd = qb[i], qdb[i]
        for c in range(f):
            JR[i, 0, c], JR[i, 1, c], Jth[i, c] = Jk[0, c], Jk[1, c], jr[c]
        if prismatic[i]:
            th[i] = beta + angle[i]
            d0, d1 = np.cos(beta + axis[i]), np.sin(beta + axis[i])
            R[i, 0], R[i, 1] = out[0] + d0 * s, out[1] + d1 * s
            for c in range(f):
                JR[i, 0, c] -= d1 * s * jr[c]
                JR[i, 1, c] += d0 * s * jr[c]
            JR[i, 0, i] += d0
            JR[i, 1, i] += d1
            aR[i, 0] = out[2] - wb * wb * s * d0 - 2.0 * wb * sd * d1
            aR[i, 1] = out[3] - wb * wb * s * d1 + 2.0 * wb * sd * d0
        else:
            th[i] = beta + angle[i] + s
            R[i, 0], R[i, 1], aR[i, 0], aR[i, 1] = out[0], out[1], out[2], out[3]
            Jth[i, i] += 1.0
        ct, st = np.cos(th[i]), np.sin(th[i])
        A[i, 0, 0], A[i, 0, 1], A[i, 1, 0], A[i, 1, 1] = ct, -st, st, ct
        wi = 0.0
        for c in range(f):
            wi += Jth[i, c] * qdb[c]
        w[i] = wi


@numba.njit(cache=True)
def point_state(qb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, body, x, y, Sp,
                Qp, fw, res):  # pragma: no cover - compiled
    """res[0:2] = the position of the material point (x, y) + Sp q_e - 1/2 [q_e^T Qp q_e]
    of ``body`` at the state qb, by ``frames`` at rest (scratch ``fw`` of
    ``frames_workspace``, or any workspace that starts with it). The quadratic model's
    (its callers': its point positions, the Gamma engine's end-effector): compiled with
    ``kinematics=QUADRATIC``, so Q and Qp must have their second-order axes (the linear
    model's end-effector is ``point_positions``)."""
    R, w, JR, Jth, aR, A, zf, Jk, out = fw[0], fw[2], fw[3], fw[4], fw[5], fw[6], fw[9], \
        fw[11], fw[12]
    frames(qb, zf, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, fw, False,
           QUADRATIC)
    material_point(qb, zf, x, y, Sp, Qp, e0[body], n[body], A[body], R[body], JR[body],
                   Jth[body], aR[body], w[body], Jk, out, False, QUADRATIC)
    res[0], res[1] = out[0], out[1]


@numba.njit(cache=True)
def point_positions(q, parent, prismatic, angle, axis, at, S, Psi, e0, n, body, p0, Sp,
                    out):  # pragma: no cover - compiled
    """out (B, 2) = the positions of the material point p0 + Sp q_e of ``body`` (linear
    kinematics) for a batch of states q (B, f): the positions-only pass of ``frames``
    (module docstring)."""
    nB = q.shape[0]
    nb = parent.shape[0]
    R = np.zeros((nb, 2))
    th = np.zeros(nb)
    for b in range(nB):
        qb = q[b]
        for i in range(body + 1):
            p = parent[i]
            pa0, pa1 = at[i, 0], at[i, 1]
            if p < 0:
                beta, Rp0, Rp1 = 0.0, 0.0, 0.0
            else:
                beta, Rp0, Rp1 = th[p], R[p, 0], R[p, 1]
                ep = e0[p]
                for m in range(n[p]):
                    pa0 += S[i, 0, m] * qb[ep + m]
                    pa1 += S[i, 1, m] * qb[ep + m]
                    beta += Psi[i, m] * qb[ep + m]
            # the attachment point in the parent frame, rotated by the parent's angle
            thp = th[p] if p >= 0 else 0.0
            ct, st = np.cos(thp), np.sin(thp)
            P0 = Rp0 + ct * pa0 - st * pa1
            P1 = Rp1 + st * pa0 + ct * pa1
            if prismatic[i]:
                th[i] = beta + angle[i]
                R[i, 0] = P0 + np.cos(beta + axis[i]) * qb[i]
                R[i, 1] = P1 + np.sin(beta + axis[i]) * qb[i]
            else:
                th[i] = beta + angle[i] + qb[i]
                R[i, 0], R[i, 1] = P0, P1
        x0, x1 = p0[0], p0[1]
        e = e0[body]
        for m in range(n[body]):
            x0 += Sp[0, m] * qb[e + m]
            x1 += Sp[1, m] * qb[e + m]
        ct, st = np.cos(th[body]), np.sin(th[body])
        out[b, 0] = R[body, 0] + ct * x0 - st * x1
        out[b, 1] = R[body, 1] + st * x0 + ct * x1


def second_order_terms(Q, S, qe, qed):
    """For p = p0 + S q_e - 1/2 [q_e^T Q_0 q_e, q_e^T Q_1 q_e] over a batch:

    Parameters
    ----------
    Q : (2, n, n) symmetric second-order terms
    S : (2, n) linear shape matrix
    qe, qed : (B, n) elastic coordinates and rates

    Returns
    -------
    ``dp`` (B, 2) the second-order displacement, ``P`` (B, 2, n) = d p / d q_e and
    ``pdd`` (B, 2) = (d P / dt) qd_e = -[qd_e^T Q_0 qd_e, qd_e^T Q_1 qd_e].
    """
    Qq = np.einsum("iab,Bb->Bia", Q, qe)
    dp = -0.5 * np.einsum("Bia,Ba->Bi", Qq, qe)
    pdd = -np.einsum("iab,Ba,Bb->Bi", Q, qed, qed)
    return dp, S[None] - Qq, pdd
