"""Compiled (numba) dynamics of the model with second-order deformation kinematics
(relocate.model.quadratic): M(q), k(q, qd), g(q, qd) from the mass points.

The same quantities as ``QuadraticSystem._dynamics_numpy`` (the array reference the tests
compare this kernel with), per batch member with scalar loops: body frames from the ground
outwards (every attachment point with its second-order term), then per body the mass
matrix Mb and the velocity-product and gravity forces in the body's own coordinates
u = [V, w, qd_e] (V = A^T Rdot the frame velocity in the body frame, w its angular
velocity), projected once with the body Jacobian u = Jb qd, as the linear kernel
(relocate.model._kernels.dynamics_state) does with its shape integrals. The frames are
relocate.model.frames' recursion with the attachments' second-order terms. The module
also packs the model into the kernels' arrays (QuadraticData, quadratic_data) and their
body tensors (_pair_tensors): one concept, the quadratic model's compiled dynamics.

Shape integrals of the quadratic field. With z = [1, q_e] (and zd = [0, qd_e]) a mass
point's position in the body frame is the quadratic form p_k = C_k(z, z) with
C_k[:, 0, 0] = p0, C_k[:, 0, a] = C_k[:, a, 0] = S_a / 2, C_k[:, a, b] = -Q_ab / 2
(a, b >= 1, Q symmetrised), so its velocity is V + w E p_k + P_k qd_e with
P_k[:, a] = 2 C_k(e_a, z) and its local acceleration (the frame's aR apart)
h_k = -w^2 p_k + 2 w E P_k qd_e + 2 C_k(zd, zd). Every sum over the mass points of
Mb = sum m L_k^T L_k (L_k = [I, E p_k, P_k]) and of sum m L_k^T h_k is then a contraction
of the body's fourth-order tensors

    Wd[a, b, c, d] = sum m C_k[:, a, b] . C_k[:, c, d],
    Wc[a, b, c, d] = sum m C_k[:, a, b] x C_k[:, c, d]   (2-D cross product),

and of the second-order Cs = sum m C_k and the total mass, with z and zd: the cost per
state is of order (n + 1)^4 per body (3 P^2 over the P = (n + 1)(n + 2)/2 symmetric index
pairs, ``_pair_tensors``) instead of f^2 per mass point, and no longer depends on the
number of mass points (measured 1.5 us against 10 us per state on the serial preset).
The rotary inertias J of the rigid parts add the constant J [1, Psi_r]^T [1, Psi_r] to
the (w, q_e) block of Mb (Jr) and no force (no local angular acceleration).
Every frame angle is linear in q (joint coordinates and slopes Psi q_e), so the frames
have no local angular acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .frames import (  # noqa: F401 (symbolic rebinds them here)
    QUADRATIC,
    frames,
    frames_workspace,
    material_point,
    point_state,
)

__all__ = ["QuadraticData", "quadratic_data", "quadratic_dynamics", "quadratic_point_position",
           "quadratic_point_padded"]


@dataclass(frozen=True)
class QuadraticData:
    """A QuadraticSystem as padded arrays (nmax: the most shape functions of a body,
    N = nmax + 1: the quadratic forms' index range over z = [1, q_e])."""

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
    K: np.ndarray  # (f, f)
    D: np.ndarray  # (f, f)
    gravity: np.ndarray  # (2,)
    mass: np.ndarray  # (nb,) total mass of the mass points
    Cs: np.ndarray  # (nb, 2, N, N) sum m C_k
    G: np.ndarray  # (nb, 3, P, P) Wd, Wc, Me over index pairs (_pair_tensors)
    Jr: np.ndarray  # (nb, N, N) rotary inertias: sum J [1, Psi_r]^T [1, Psi_r]
    pairs: np.ndarray  # (P, 2) int the index pairs a <= b < N, by max(a, b)

    def arrays(self):
        return (self.parent, self.prismatic, self.angle, self.axis, self.at, self.S, self.Psi,
                self.Q, self.e0, self.n, self.K, self.D, self.gravity, self.mass, self.Cs,
                self.G, self.Jr, self.pairs)


def _pairs(N):
    """The index pairs (a, b), a <= b < N, ordered by b: those of a body with N_i <= N
    indices are the first N_i (N_i + 1) / 2."""
    return np.array([(a, b) for b in range(N) for a in range(b + 1)], dtype=np.int64)


def _pair_tensors(Wd, Wc, pairs):
    """The fourth-order tensors over index pairs, G[t, r, p] (p = (a, b), r = (c, d)) with
    Sum_{a, b, c, d} T[a, b, c, d] x_a y_b z_c u_d = Sum_{p, r} G[t, r, p] xy_p zu_r for
    the symmetric products xy_p = (x_a y_b + x_b y_a) / 2, zu_r likewise, of
    T = Wd (t = 0), Wc (1) and Me (2) with Me[b, d, a, c] = 4 Wd[a, b, c, d]
    (sum m P_a . P_c = Me(z, z, a, c))."""

    def reduce(T):  # (N, N, N, N) -> (P, P): symmetrise over each pair, weight 1 or 2
        T = 0.25 * (T + T.transpose(1, 0, 2, 3) + T.transpose(0, 1, 3, 2)
                    + T.transpose(1, 0, 3, 2))
        a, b = pairs[:, 0], pairs[:, 1]
        w = np.where(a == b, 1.0, 2.0)
        return T[a, b][:, a, b] * w[:, None] * w[None, :]

    Me = 4.0 * Wd.transpose(1, 3, 0, 2)
    # stored (3, r, p): the kernel sums over p along contiguous rows
    return np.stack([reduce(Wd).T, reduce(Wc).T, reduce(Me).T])


def quadratic_data(system) -> QuadraticData:
    """Pack a QuadraticSystem (its joints, attachments, mass points) into arrays: the
    frames' attachments and, per body, the shape integrals of its mass points (module
    docstring) and of the rotary inertias of its rigid parts."""
    nb = len(system.bodies)
    nmax = max([1] + [b.n_modes for b in system.bodies])
    N = nmax + 1
    S, Psi = np.zeros((nb, 2, nmax)), np.zeros((nb, nmax))
    Q = np.zeros((nb, 2, nmax, nmax))
    for i, ((_, Sa, Pa), Qa) in enumerate(zip(system._attach, system._attach_Q, strict=True)):
        if Sa is not None and Sa.shape[1]:
            k = Sa.shape[1]
            S[i, :, :k], Psi[i, :k], Q[i, :, :k, :k] = Sa, Pa, Qa
    pairs = _pairs(N)
    P = len(pairs)
    mass, Cs = np.zeros(nb), np.zeros((nb, 2, N, N))
    G, Jr = np.zeros((nb, 3, P, P)), np.zeros((nb, N, N))
    for b, (m, p0, Sm, Qm, J, Pr) in enumerate(system._mass):
        k = system.bodies[b].n_modes
        C = np.zeros((len(m), 2, N, N))  # zero-padded: the pairs beyond the body's are 0
        C[:, :, 0, 0] = p0
        C[:, :, 0, 1:k + 1] = C[:, :, 1:k + 1, 0] = 0.5 * Sm
        C[:, :, 1:k + 1, 1:k + 1] = -0.25 * (Qm + Qm.transpose(0, 1, 3, 2))
        mass[b] = np.sum(m)
        Cs[b] = np.einsum("k,kiab->iab", m, C)
        Wd = np.einsum("k,kiab,kicd->abcd", m, C, C)
        Wc = (np.einsum("k,kab,kcd->abcd", m, C[:, 0], C[:, 1])
              - np.einsum("k,kab,kcd->abcd", m, C[:, 1], C[:, 0]))
        G[b] = _pair_tensors(Wd, Wc, pairs)
        jr = np.zeros((len(J), N))
        jr[:, 0] = 1.0
        jr[:, 1:k + 1] = np.reshape(Pr, (len(J), k))
        Jr[b] = np.einsum("j,ja,jb->ab", np.asarray(J, float), jr, jr)
    return QuadraticData(
        parent=np.array([j.parent for j in system.joints], dtype=np.int64),
        prismatic=np.array([j.kind == "prismatic" for j in system.joints]),
        angle=np.array([j.angle for j in system.joints], float),
        axis=np.array([j.axis for j in system.joints], float),
        at=np.array([j.at for j in system.joints], float), S=S, Psi=Psi, Q=Q,
        e0=np.array([sl.start for sl in system.e_slices], dtype=np.int64),
        n=np.array([b.n_modes for b in system.bodies], dtype=np.int64),
        K=np.ascontiguousarray(system.stiffness, float),
        D=np.ascontiguousarray(system.damping, float),
        gravity=np.ascontiguousarray(system.gravity, float), mass=mass, Cs=Cs, G=G, Jr=Jr,
        pairs=pairs)


def quadratic_dynamics(data: QuadraticData, q, qd, row0: int = 0):
    """M (B, f, f), k (B, f), g (B, f) of a batch of states q, qd (B, f); with row0 > 0
    only the rows row0.. of M, k and of g's mass-point terms (``quadratic_state``)."""
    q = np.ascontiguousarray(q, dtype=float)
    qd = np.ascontiguousarray(qd, dtype=float)
    nB, f = q.shape
    M, k, g = np.zeros((nB, f, f)), np.zeros((nB, f)), np.zeros((nB, f))
    _batch(q, qd, data.arrays(), int(row0), M, k, g)
    return M, k, g


@numba.njit(cache=True)
def quadratic_workspace(nb, f):  # pragma: no cover - compiled
    """The scratch arrays of ``quadratic_state`` and ``quadratic_point_state`` for nb
    bodies and f coordinates (allocated once per batch, not per state): the frames R, th,
    w, JR, Jth, aR, A, the ground's constant frame I2, z2, zf, z2f (never written), the
    point scratch Jk, out, jr, and the body scratch Mb, Jb, MJ, fb, uv (sized by f, which
    bounds every body's number of shape functions: uv holds z, zd, the three pair
    products and the six u, v of ``_body_matrices``, P the index pairs of N = f + 1)."""
    nJ = 3 + f
    P = (f + 1) * (f + 2) // 2
    return frames_workspace(nb, f) + (np.zeros((nJ, nJ)), np.zeros((3, f)),
                                      np.zeros((nJ, f)), np.zeros((2, nJ)),
                                      np.zeros((11, P)))


@numba.njit(cache=True)
def _batch(q, qd, arrays, row0, Mo, ko, go):  # pragma: no cover - compiled
    ws = quadratic_workspace(arrays[0].shape[0], q.shape[1])
    for bb in range(q.shape[0]):
        quadratic_state(q[bb], qd[bb], *arrays, ws, row0, Mo[bb], ko[bb], go[bb])


@numba.njit(cache=True, inline="always")
def _body_matrices(qb, qdb, e, ni, wi, mass, Cs, G, Jr, pairs, Mb, fb,
                   uv):  # pragma: no cover - compiled
    """The body mass matrix Mb (3 + ni square) in the body coordinates [V, w, q_e] and
    its velocity-product force fb[0] = sum m L_k^T h_k (module docstring: h_k without the
    frame's aR) of one body with elastic coordinates e..e+ni and angular velocity wi,
    from its shape integrals (mass, Cs, G, Jr: one body's slices); uv scratch."""
    N = ni + 1
    nJ = 3 + ni
    P = N * (N + 1) // 2
    z, zd = uv[0], uv[1]
    z[0], zd[0] = 1.0, 0.0
    for a in range(ni):
        z[1 + a], zd[1 + a] = qb[e + a], qdb[e + a]
    # the products z z, z zd, zd zd over the index pairs (symmetric products)
    wzz, wzd, wdd = uv[2], uv[3], uv[4]
    for p in range(P):
        a, b = pairs[p, 0], pairs[p, 1]
        wzz[p] = z[a] * z[b]
        wzd[p] = 0.5 * (z[a] * zd[b] + z[b] * zd[a])
        wdd[p] = zd[a] * zd[b]
    # per column pair r = (c, d): the sums of Wd, Wc over the row pairs with those
    # weights (and of Me with z z), accumulated in registers along G's contiguous rows;
    # then u_xy[c] = Wd(x, y, c, z) and v_xy[c] = Wc(x, y, c, z) and Mee[c, d] =
    # sum m P_c . P_d from the symmetric column pairs
    u = uv[5:11]
    for t in range(6):
        for c in range(N):
            u[t, c] = 0.0
    for r in range(nJ):
        for c in range(nJ):
            Mb[r, c] = 0.0
    for r in range(P):
        d0 = d1 = d2 = c0 = c1 = c2 = me = 0.0
        for p in range(P):
            gd, gc = G[0, r, p], G[1, r, p]
            d0 += wzz[p] * gd
            d1 += wzd[p] * gd
            d2 += wdd[p] * gd
            c0 += wzz[p] * gc
            c1 += wzd[p] * gc
            c2 += wdd[p] * gc
            me += wzz[p] * G[2, r, p]
        c, d = pairs[r, 0], pairs[r, 1]
        s = 1.0 if c == d else 0.5  # G's column weight 2 of c != d, split over (c, d)
        zc, zd_ = s * z[c], s * z[d]
        u[0, c] += d0 * zd_
        u[1, c] += d1 * zd_
        u[2, c] += d2 * zd_
        u[3, c] += c0 * zd_
        u[4, c] += c1 * zd_
        u[5, c] += c2 * zd_
        if c != d:
            u[0, d] += d0 * zc
            u[1, d] += d1 * zc
            u[2, d] += d2 * zc
            u[3, d] += c0 * zc
            u[4, d] += c1 * zc
            u[5, d] += c2 * zc
        if c > 0:
            Mb[2 + c, 2 + d] = Mb[2 + d, 2 + c] = s * me + Jr[c, d]
    # p-sums: c(z, z), 2 c(z, zd) = sum m P qd_e, 2 c(zd, zd) = sum m pdd
    cz0 = cz1 = czd0 = czd1 = cdd0 = cdd1 = 0.0
    for a in range(N):
        Pa0 = Cs[0, a, 0]  # c(a, z)
        Pa1 = Cs[1, a, 0]
        for b in range(1, N):
            Pa0 += Cs[0, a, b] * z[b]
            Pa1 += Cs[1, a, b] * z[b]
        cz0 += z[a] * Pa0
        cz1 += z[a] * Pa1
        czd0 += zd[a] * Pa0
        czd1 += zd[a] * Pa1
        if a > 0:  # sum m P_a = 2 c(a, z)
            Mb[0, 2 + a] = Mb[2 + a, 0] = 2.0 * Pa0
            Mb[1, 2 + a] = Mb[2 + a, 1] = 2.0 * Pa1
            for b in range(1, N):
                cdd0 += zd[a] * zd[b] * Cs[0, a, b]
                cdd1 += zd[a] * zd[b] * Cs[1, a, b]
    Mb[0, 0] = Mb[1, 1] = mass
    Mb[0, 2] = Mb[2, 0] = -cz1  # sum m E p
    Mb[1, 2] = Mb[2, 1] = cz0
    Iww = Jr[0, 0]
    fw = 0.0
    for c in range(N):
        Iww += u[0, c] * z[c]  # sum m p . p
        # 2 w sum m p . P qd_e + sum m p x pdd = 4 w Wd(z, zd, z, z) - 2 Wc(zd, zd, z, z)
        fw += (4.0 * wi * u[1, c] - 2.0 * u[5, c]) * z[c]
    Mb[2, 2] = Iww
    w2 = wi * wi
    fb[0, 0] = -w2 * cz0 - 4.0 * wi * czd1 + 2.0 * cdd0
    fb[0, 1] = -w2 * cz1 + 4.0 * wi * czd0 + 2.0 * cdd1
    fb[0, 2] = fw
    for a in range(1, N):
        # sum m p x P_a = 2 Wc(z, z, a, z); sum m P_a . h: -w^2 2 Wd(z, z, a, z)
        # + 2 w (-4 Wc(a, z, z, zd) = 4 Wc(z, zd, a, z)) + 4 Wd(zd, zd, a, z)
        Mb[2, 2 + a] = Mb[2 + a, 2] = 2.0 * u[3, a] + Jr[0, a]
        fb[0, 2 + a] = -2.0 * w2 * u[0, a] + 8.0 * wi * u[4, a] + 4.0 * u[2, a]


@numba.njit(cache=True)  # not inlined: its callers' compile time would multiply
def quadratic_state(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, K, D,
                    grav, mass, Cs, G, Jr, pairs, ws, row0, M, k,
                    g):  # pragma: no cover - compiled
    """M (f, f), k (f,), g (f,) at one state, written into M, k, g, with the scratch
    ``ws`` of ``quadratic_workspace`` (the per-state core of ``_batch``, also called by
    the compiled internal dynamics of relocate.inversion.classical_compiled). Only the
    rows row0.. of M and k and of g's mass-point terms are computed (the others stay
    zero), as relocate.model._kernels.dynamics_state: 0 for all, n_r for the elastic
    rows of Eq. (9).

    Per body: Mb and fb in the body coordinates (``_body_matrices``), fb completed by
    Mb's V columns times the frame's acceleration A^T aR and the gravity force
    Mb[:, V] A^T gravity, then M += Jb^T Mb Jb, k += Jb^T fb, g += Jb^T gb with
    Jb = [A^T JR; Jth; the unit rows of q_e]."""
    w, JR, Jth, aR, A = ws[2], ws[3], ws[4], ws[5], ws[6]
    Mb, Jb, MJ, fb, uv = ws[14], ws[15], ws[16], ws[17], ws[18]
    f = qb.shape[0]
    M[:, :] = 0.0
    k[:] = 0.0
    g[:] = 0.0
    for i in range(f):
        for j in range(f):
            g[i] -= K[i, j] * qb[j] + D[i, j] * qdb[j]
    frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, ws, False,
           QUADRATIC)
    gravity = grav[0] != 0.0 or grav[1] != 0.0
    for i in range(parent.shape[0]):
        ni, e = n[i], e0[i]
        nJ = 3 + ni
        _body_matrices(qb, qdb, e, ni, w[i], mass[i], Cs[i], G[i], Jr[i], pairs, Mb, fb,
                       uv)
        A00, A01, A10, A11 = A[i, 0, 0], A[i, 0, 1], A[i, 1, 0], A[i, 1, 1]
        a0 = A00 * aR[i, 0] + A10 * aR[i, 1]  # A^T aR
        a1 = A01 * aR[i, 0] + A11 * aR[i, 1]
        g0 = A00 * grav[0] + A10 * grav[1]  # A^T gravity
        g1 = A01 * grav[0] + A11 * grav[1]
        for r in range(nJ):
            fb[0, r] += Mb[r, 0] * a0 + Mb[r, 1] * a1
            fb[1, r] = Mb[r, 0] * g0 + Mb[r, 1] * g1
        for c in range(f):
            Jb[0, c] = A00 * JR[i, 0, c] + A10 * JR[i, 1, c]
            Jb[1, c] = A01 * JR[i, 0, c] + A11 * JR[i, 1, c]
            Jb[2, c] = Jth[i, c]
        # M += Jb^T Mb Jb: the rows 3.. of Jb are unit rows (the body's own elastic
        # coordinates), so only its first three rows need products
        for r in range(nJ):
            for c in range(f):
                MJ[r, c] = Mb[r, 0] * Jb[0, c] + Mb[r, 1] * Jb[1, c] + Mb[r, 2] * Jb[2, c]
            for a in range(ni):
                MJ[r, e + a] += Mb[r, 3 + a]
        for r in range(row0, f):
            J0, J1, J2 = Jb[0, r], Jb[1, r], Jb[2, r]
            k[r] += J0 * fb[0, 0] + J1 * fb[0, 1] + J2 * fb[0, 2]
            if gravity:
                g[r] += J0 * fb[1, 0] + J1 * fb[1, 1] + J2 * fb[1, 2]
            for c in range(f):
                M[r, c] += J0 * MJ[0, c] + J1 * MJ[1, c] + J2 * MJ[2, c]
        for a in range(ni):
            if e + a < row0:
                continue
            k[e + a] += fb[0, 3 + a]
            if gravity:
                g[e + a] += fb[1, 3 + a]
            for c in range(f):
                M[e + a, c] += MJ[3 + a, c]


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
    ws = frames_workspace(parent.shape[0], q.shape[1])
    for bb in range(q.shape[0]):
        point_state(q[bb], parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, body, x, y,
                    Sp, Qp, ws, res[bb])


#: res[0:2] = the position of a material point of one state (relocate.model.frames)
quadratic_point_state = point_state
