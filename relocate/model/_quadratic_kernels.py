"""Compiled (numba) dynamics of the model with second-order deformation kinematics
(relocate.model.quadratic): M(q), k(q, qd), g(q, qd) from the mass points.

The same recursion as ``QuadraticSystem._dynamics_numpy`` (the array reference the tests
compare this kernel with), per batch member with scalar loops: body frames from the ground
outwards (every attachment point with its second-order term), then every mass point's
Jacobian J_k (2, f) and local acceleration a_k, accumulated as M += m J^T J,
k += m J^T a, g += m J^T gravity, and the rotary inertias of the rigid parts. Every frame
angle is linear in q (joint coordinates and slopes Psi q_e), so the frames have no local
angular acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["QuadraticData", "quadratic_data", "quadratic_dynamics", "quadratic_point_position",
           "quadratic_point_padded"]


@dataclass(frozen=True)
class QuadraticData:
    """A QuadraticSystem as padded arrays (nmax: the most shape functions of a body)."""

    parent: np.ndarray  # (nb,) int
    prismatic: np.ndarray  # (nb,) bool
    angle: np.ndarray  # (nb,)
    axis: np.ndarray  # (nb,)
    at: np.ndarray  # (nb, 2)
    S: np.ndarray  # (nb, 2, nmax) attachment shape on the parent
    Psi: np.ndarray  # (nb, nmax) attachment slope on the parent
    Q: np.ndarray  # (nb, 2, nmax, nmax) attachment second-order term on the parent
    e0: np.ndarray  # (nb,) int
    n: np.ndarray  # (nb,) int
    kb: np.ndarray  # (K,) int body of each mass point
    m: np.ndarray  # (K,)
    p0: np.ndarray  # (K, 2)
    Sk: np.ndarray  # (K, 2, nmax)
    Qk: np.ndarray  # (K, 2, nmax, nmax)
    rb: np.ndarray  # (R,) int body of each rotary inertia
    J: np.ndarray  # (R,)
    Psir: np.ndarray  # (R, nmax)
    K: np.ndarray  # (f, f)
    D: np.ndarray  # (f, f)
    gravity: np.ndarray  # (2,)

    def arrays(self):
        return (self.parent, self.prismatic, self.angle, self.axis, self.at, self.S, self.Psi,
                self.Q, self.e0, self.n, self.kb, self.m, self.p0, self.Sk, self.Qk, self.rb,
                self.J, self.Psir, self.K, self.D, self.gravity)


def quadratic_data(system) -> QuadraticData:
    """Pack a QuadraticSystem (its joints, attachments, mass points) into arrays."""
    nb = len(system.bodies)
    nmax = max([1] + [b.n_modes for b in system.bodies])
    S, Psi = np.zeros((nb, 2, nmax)), np.zeros((nb, nmax))
    Q = np.zeros((nb, 2, nmax, nmax))
    for i, ((_, Sa, Pa), Qa) in enumerate(zip(system._attach, system._attach_Q, strict=True)):
        if Sa is not None and Sa.shape[1]:
            k = Sa.shape[1]
            S[i, :, :k], Psi[i, :k], Q[i, :, :k, :k] = Sa, Pa, Qa
    kb, ms, p0s, Sks, Qks, rb, Js, Psirs = [], [], [], [], [], [], [], []
    for b, (m, p0, Sm, Qm, J, Pr) in enumerate(system._mass):
        k = system.bodies[b].n_modes
        Sk = np.zeros((len(m), 2, nmax))
        Qk = np.zeros((len(m), 2, nmax, nmax))
        Sk[:, :, :k], Qk[:, :, :k, :k] = Sm, Qm
        Pz = np.zeros((len(J), nmax))
        Pz[:, :k] = Pr
        kb += [b] * len(m)
        rb += [b] * len(J)
        for lst, x in ((ms, m), (p0s, p0), (Sks, Sk), (Qks, Qk), (Js, J), (Psirs, Pz)):
            lst.append(x)
    c = np.concatenate
    return QuadraticData(
        parent=np.array([j.parent for j in system.joints], dtype=np.int64),
        prismatic=np.array([j.kind == "prismatic" for j in system.joints]),
        angle=np.array([j.angle for j in system.joints], float),
        axis=np.array([j.axis for j in system.joints], float),
        at=np.array([j.at for j in system.joints], float), S=S, Psi=Psi, Q=Q,
        e0=np.array([sl.start for sl in system.e_slices], dtype=np.int64),
        n=np.array([b.n_modes for b in system.bodies], dtype=np.int64),
        kb=np.array(kb, dtype=np.int64), m=c(ms), p0=c(p0s), Sk=c(Sks), Qk=c(Qks),
        rb=np.array(rb, dtype=np.int64), J=c(Js).astype(float), Psir=c(Psirs),
        K=np.ascontiguousarray(system.stiffness, float),
        D=np.ascontiguousarray(system.damping, float),
        gravity=np.ascontiguousarray(system.gravity, float))


def quadratic_dynamics(data: QuadraticData, q, qd):
    """M (B, f, f), k (B, f), g (B, f) of a batch of states q, qd (B, f)."""
    q = np.ascontiguousarray(q, dtype=float)
    qd = np.ascontiguousarray(qd, dtype=float)
    nB, f = q.shape
    M, k, g = np.zeros((nB, f, f)), np.zeros((nB, f)), np.zeros((nB, f))
    _batch(q, qd, *data.arrays(), M, k, g)
    return M, k, g


@numba.njit(cache=True, inline="always")
def _material_point(qb, qdb, p00, p01, S, Q, e, ni, A, R, JR, Jth, aR, w, Jout,
                    out):  # pragma: no cover - compiled
    """Position (out[0:2]), Jacobian (Jout, 2 x f) and local acceleration (out[2:4]) of
    the point p0 + S q_e - 1/2 [q_e^T Q_c q_e] of a body with frame (A, R, JR, Jth, aR, w)
    and elastic coordinates e..e+ni."""
    f = qb.shape[0]
    p0_, p1_ = p00, p01
    v0 = v1 = 0.0  # A P qd_e
    d0 = d1 = 0.0  # pdd = -[qd^T Q_c qd]
    for c in range(f):
        Jout[0, c] = JR[0, c]
        Jout[1, c] = JR[1, c]
    for a in range(ni):
        qa, qda = qb[e + a], qdb[e + a]
        P0, P1 = S[0, a], S[1, a]
        for b in range(ni):
            P0 -= Q[0, a, b] * qb[e + b]
            P1 -= Q[1, a, b] * qb[e + b]
            d0 -= Q[0, a, b] * qda * qdb[e + b]
            d1 -= Q[1, a, b] * qda * qdb[e + b]
        # p = p0 + S q - 1/2 q^T Q q = p0 + 1/2 (S + P) q with P = S - Q q
        p0_ += 0.5 * (S[0, a] + P0) * qa
        p1_ += 0.5 * (S[1, a] + P1) * qa
        AP0 = A[0, 0] * P0 + A[0, 1] * P1
        AP1 = A[1, 0] * P0 + A[1, 1] * P1
        Jout[0, e + a] += AP0
        Jout[1, e + a] += AP1
        v0 += AP0 * qda
        v1 += AP1 * qda
    Ap0 = A[0, 0] * p0_ + A[0, 1] * p1_
    Ap1 = A[1, 0] * p0_ + A[1, 1] * p1_
    for c in range(f):
        Jout[0, c] -= Ap1 * Jth[c]
        Jout[1, c] += Ap0 * Jth[c]
    out[0], out[1] = R[0] + Ap0, R[1] + Ap1
    out[2] = aR[0] - w * w * Ap0 - 2.0 * w * v1 + A[0, 0] * d0 + A[0, 1] * d1
    out[3] = aR[1] - w * w * Ap1 + 2.0 * w * v0 + A[1, 0] * d0 + A[1, 1] * d1


@numba.njit(cache=True, inline="always")
def _frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, R, th, w, JR,
            Jth, aR, A, I2, z2, zf, z2f, Jk, out, jr):  # pragma: no cover - compiled
    """Every body frame of one state, from the ground outwards: R, th, w, JR, Jth, aR, A
    (the attachment points with their second-order terms; scratch Jk, out, jr)."""
    nb, f = parent.shape[0], qb.shape[0]
    for i in range(nb):  # frames
        p = parent[i]
        if p < 0:
            _material_point(qb, qdb, at[i, 0], at[i, 1], S[i], Q[i], 0, 0, I2, z2, z2f,
                            zf, z2, 0.0, Jk, out)
            for c in range(f):
                jr[c] = 0.0
            beta = 0.0
        else:
            _material_point(qb, qdb, at[i, 0], at[i, 1], S[i], Q[i], e0[p], n[p], A[p],
                            R[p], JR[p], Jth[p], aR[p], w[p], Jk, out)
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
def quadratic_workspace(nb, f):  # pragma: no cover - compiled
    """The scratch arrays of ``quadratic_state`` and ``quadratic_point_state`` for nb
    bodies and f coordinates (allocated once per batch, not per state): the frames R, th,
    w, JR, Jth, aR, A, the ground's constant frame I2, z2, zf, z2f (never written) and the
    point scratch Jk, out, jr."""
    return (np.zeros((nb, 2)), np.zeros(nb), np.zeros(nb), np.zeros((nb, 2, f)),
            np.zeros((nb, f)), np.zeros((nb, 2)), np.zeros((nb, 2, 2)), np.eye(2),
            np.zeros(2), np.zeros(f), np.zeros((2, f)), np.zeros((2, f)), np.zeros(4),
            np.zeros(f))


@numba.njit(cache=True)
def _batch(q, qd, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, kb, m, p0, Sk, Qk,
           rb, J, Psir, K, D, grav, Mo, ko, go):  # pragma: no cover - compiled
    ws = quadratic_workspace(parent.shape[0], q.shape[1])
    for bb in range(q.shape[0]):
        quadratic_state(q[bb], qd[bb], parent, prismatic, angle, axis, at, S, Psi, Q, e0, n,
                        kb, m, p0, Sk, Qk, rb, J, Psir, K, D, grav, ws, 0, Mo[bb], ko[bb],
                        go[bb])


@numba.njit(cache=True)  # not inlined: its callers' compile time would multiply
def quadratic_state(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, kb, m,
                    p0, Sk, Qk, rb, J, Psir, K, D, grav, ws, row0, M, k,
                    g):  # pragma: no cover - compiled
    """M (f, f), k (f,), g (f,) at one state, written into M, k, g, with the scratch
    ``ws`` of ``quadratic_workspace`` (the per-state core of ``_batch``, also called by
    the compiled internal dynamics of relocate.inversion.classical_compiled). Only the
    rows row0.. of M and k and of g's mass-point terms are computed (the others stay
    zero), as relocate.model._kernels.dynamics_state: 0 for all, n_r for the elastic
    rows of Eq. (9)."""
    R, th, w, JR, Jth, aR, A, I2, z2, zf, z2f, Jk, out, jr = ws
    f = qb.shape[0]
    M[:, :] = 0.0
    k[:] = 0.0
    g[:] = 0.0
    for i in range(f):
        for j in range(f):
            g[i] -= K[i, j] * qb[j] + D[i, j] * qdb[j]
    _frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, R, th, w, JR,
            Jth, aR, A, I2, z2, zf, z2f, Jk, out, jr)
    for kk in range(m.shape[0]):  # mass points
        b = kb[kk]
        _material_point(qb, qdb, p0[kk, 0], p0[kk, 1], Sk[kk], Qk[kk], e0[b], n[b], A[b],
                        R[b], JR[b], Jth[b], aR[b], w[b], Jk, out)
        mk = m[kk]
        for r in range(row0, f):
            j0, j1 = mk * Jk[0, r], mk * Jk[1, r]
            if j0 == 0.0 and j1 == 0.0:
                continue
            k[r] += j0 * out[2] + j1 * out[3]
            g[r] += j0 * grav[0] + j1 * grav[1]
            for c in range(f):
                M[r, c] += j0 * Jk[0, c] + j1 * Jk[1, c]
    for j in range(J.shape[0]):  # rotary inertias (no local angular acceleration)
        b = rb[j]
        for c in range(f):
            jr[c] = Jth[b, c]
        for a in range(n[b]):
            jr[e0[b] + a] += Psir[j, a]
        for r in range(row0, f):
            for c in range(f):
                M[r, c] += J[j] * jr[r] * jr[c]


def quadratic_point_position(data: QuadraticData, q, body: int, p0, S, Q):
    """Positions (B, 2) of the material point p0 + S q_e - 1/2 [q_e^T Q_c q_e] of
    ``body`` (S: 2 x n_body, Q: 2 x n_body x n_body) for a batch of states q (B, f)."""
    q = np.ascontiguousarray(q, dtype=float)
    Sp, Qp = quadratic_point_padded(data, S, Q)
    out = np.empty((q.shape[0], 2))
    _points(q, *data.arrays()[:10], int(body), float(p0[0]), float(p0[1]), Sp, Qp, out)
    return out


def quadratic_point_padded(data: QuadraticData, S, Q):
    """A marked point's S (2, n_body) and Q (2, n_body, n_body) zero-padded to the
    kernels' nmax shape functions: (2, nmax), (2, nmax, nmax)."""
    nmax = data.S.shape[2]
    Sp, Qp = np.zeros((2, nmax)), np.zeros((2, nmax, nmax))
    k = np.shape(S)[1]
    Sp[:, :k], Qp[:, :k, :k] = S, Q
    return Sp, Qp


@numba.njit(cache=True)
def _points(q, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, body, x, y, Sp, Qp,
            res):  # pragma: no cover - compiled
    ws = quadratic_workspace(parent.shape[0], q.shape[1])
    for bb in range(q.shape[0]):
        quadratic_point_state(q[bb], parent, prismatic, angle, axis, at, S, Psi, Q, e0, n,
                              body, x, y, Sp, Qp, ws, res[bb])


@numba.njit(cache=True)
def quadratic_point_state(qb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, body, x,
                          y, Sp, Qp, ws, res):  # pragma: no cover - compiled
    """res[0:2] = the position of the material point (x, y) + Sp q_e - 1/2 [q_e^T Qp q_e]
    of ``body`` at the state qb (the per-state core of ``_points``; scratch ``ws`` of
    ``quadratic_workspace``)."""
    R, th, w, JR, Jth, aR, A, I2, z2, zf, z2f, Jk, out, jr = ws
    _frames(qb, zf, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, R, th, w, JR, Jth,
            aR, A, I2, z2, zf, z2f, Jk, out, jr)
    _material_point(qb, zf, x, y, Sp, Qp, e0[body], n[body], A[body], R[body], JR[body],
                    Jth[body], aR[body], w[body], Jk, out)
    res[0], res[1] = out[0], out[1]
