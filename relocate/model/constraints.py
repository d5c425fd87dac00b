"""Loop-closing constraints of planar multibody systems with kinematic loops, Eq. (24)-(25).

A kinematic loop is cut at a revolute joint: the tree (FlexibleMultibodySystem) keeps
both sides, and a ``LoopClosure`` demands that the two material points that formed the
cut joint coincide,

    c(q) = r_a(q) - r_b(q) = 0                         (Eq. (24), n_c = 2 per loop)
    C(q) = dc/dq = H_a - H_b                            (Jacobian, (n_c, f))
    c_dd = C(q) qdd + c''(q, qd),  c'' = a_a - a_b      (Eq. (27), local accelerations)

where ``H`` and ``a`` are the point Jacobians and local accelerations of the tree's
point kinematics (``rdd = H qdd + a``). A revolute cut joint transmits no moment, so
only the positions are constrained.

``ConstrainedSystem`` wraps the tree and its loops: the DAE of Eq. (25)

    M(q) qdd + k(q, qd) = g(q, qd) + B u + C^T(q) lambda,     c(q) = 0,

assembly of consistent positions (Newton on the dependent coordinates, Eq. (26)-(29)),
consistent velocities (C qd = 0), the index-reduced accelerations with the reaction
forces, and the projection of a drifted state back onto c = 0, C qd = 0.

Every method is batched over a leading axis like the tree's (a single state ``(f,)`` is
accepted and returns unbatched results).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .system import FlexibleMultibodySystem, MarkedPoint, PointKinematics

__all__ = [
    "LoopClosure",
    "ConstraintKinematics",
    "ConstrainedSystem",
    "AssemblyError",
    "SingularConstraintError",
    "EVALUATION_ERRORS",
    "points_and_frames",
    "newton",
    "ASSEMBLY_TOL",
    "COND_MAX",
    "STALL_TOL",
]

#: Newton tolerance of the position assembly: largest |c| (m) accepted.
ASSEMBLY_TOL = 1e-12
#: largest condition number of the dependent constraint Jacobian C_d accepted as regular.
COND_MAX = 1e10
#: a Newton iteration that stops improving (rounding floor, for large deformations) is
#: accepted when its residual is below this (m); ASSEMBLY_TOL is the target.
STALL_TOL = 1e-10


def newton(evaluate, q, idx, tol: float = ASSEMBLY_TOL, max_iter: int = 30,
           stall_tol: float = STALL_TOL):
    """Batched Newton iterations on the coordinates ``idx`` of q (B, f).

    ``evaluate(q) -> (r, J, data)`` gives the residuals r (B, n), their Jacobian J
    (B, n, n) with respect to q[:, idx], and anything else (``data``, returned for the
    last, converged iterate). An entry converges when max |r| <= tol, or when it stops
    improving (rounding floor) with max |r| <= stall_tol. Returns ``(q, res, J, data,
    converged)``; the caller raises on entries that did not converge.
    """
    q = np.array(q, dtype=float)
    prev = np.full(q.shape[0], np.inf)
    done = np.zeros(q.shape[0], dtype=bool)
    for _ in range(max_iter + 1):
        r, J, data = evaluate(q)
        res = np.abs(r).max(axis=1)
        done = (res <= tol) | ((res >= 0.5 * prev) & (res <= stall_tol))
        if np.all(done):
            break
        act = ~done
        dq = np.linalg.solve(J[act], r[act][..., None])[..., 0]
        q[np.ix_(act, idx)] -= dq
        prev = res
        if not np.all(np.isfinite(q)):
            break
    return q, res, J, data, done


class AssemblyError(RuntimeError):
    """The loop-closing constraints c(q) = 0 could not be solved for the dependent
    coordinates (Newton did not converge: for example a loop that cannot close)."""

    def __init__(self, message: str, q=None, residual: float | None = None):
        self.q = None if q is None else np.asarray(q, float)
        self.residual = residual
        super().__init__(message)


class SingularConstraintError(ValueError):
    """The Jacobian C_d of the constraints with respect to the dependent coordinates is
    singular (or its condition number exceeds the limit): the coordinate partitioning of
    Eq. (26)-(29) is not valid at this configuration.

    Attributes ``q`` (the configuration), ``cond`` (the condition number of C_d) and
    ``dependent`` (the names of the dependent coordinates).
    """

    def __init__(self, q, cond: float, dependent, names=None, limit: float = COND_MAX):
        self.q = np.asarray(q, float)
        self.cond = float(cond)
        self.dependent = list(dependent)
        self.limit = limit
        if names is None:
            names = [f"q[{i}]" for i in range(self.q.size)]
        conf = ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, self.q, strict=False))
        dep = ", ".join(names[i] for i in self.dependent)
        super().__init__(
            f"the constraint Jacobian C_d with respect to the dependent coordinates [{dep}] is "
            f"singular at the configuration ({conf}): condition number {self.cond:.3g} "
            f"(limit {limit:.3g}); choose other dependent coordinates or avoid this pose")


#: the errors of a model evaluation at a state where the model has no solution: the loop
#: cannot be closed there (AssemblyError), its partitioning is singular
#: (SingularConstraintError) or a linear system is (LinAlgError). Integrators and BVP
#: solvers that meet them treat the state as not evaluable (a rejected step, a failure
#: with the reason) instead of passing the exception on.
EVALUATION_ERRORS = (AssemblyError, SingularConstraintError, np.linalg.LinAlgError)


def points_and_frames(tree: FlexibleMultibodySystem, q, qd, points):
    """Kinematics of several marked points (list of PointKinematics, batched) and the
    body frames (with ``th``, ``w``, ``Jth``, ``aR``, ``ath`` per body) from *one* pass over
    the tree, for speed: ``tree.point`` recomputes all frames at every call.

    Uses the frame recursion of FlexibleMultibodySystem (``_frames``, ``_point_on``), the
    same code path as ``tree.point``; q, qd batched (B, f).
    """
    frames = tree._frames(q, qd)
    out = []
    cache = tree._point_cache
    for mp in points:
        key = (mp.body, mp.x, mp.y)
        if key not in cache:
            cache[key] = tree.bodies[mp.body].shape_at(mp.x, mp.y)
        S, Psi = cache[key]
        r, v, H, a = tree._point_on(frames[mp.body], np.array([mp.x, mp.y]), S, Psi, mp.body,
                                    q, qd, getattr(tree, "quadratic_term", lambda mp: None)(mp))
        out.append(PointKinematics(r, v, H, a))
    return out, frames


@dataclass
class ConstraintKinematics:
    """Loop constraints at a batch of states: ``c`` (B, n_c) of Eq. (24), Jacobian ``C``
    (B, n_c, f), velocity ``cd`` = C qd (B, n_c) and local acceleration ``local`` = c''
    (B, n_c) of Eq. (27), so that c_dd = C qdd + c''."""

    c: np.ndarray
    C: np.ndarray
    cd: np.ndarray
    local: np.ndarray


@dataclass(frozen=True)
class LoopClosure:
    """A revolute cut joint: the material points ``a`` and ``b`` (on two different bodies)
    must coincide, c = r_a - r_b (2 equations)."""

    a: MarkedPoint
    b: MarkedPoint
    name: str = "loop"

    n_c = 2

    def evaluate(self, system: FlexibleMultibodySystem, q, qd) -> ConstraintKinematics:
        """c, C = H_a - H_b, C qd and c'' = a_a - a_b for batched q, qd (B, f)."""
        (pa, pb), _ = points_and_frames(system, q, qd, [self.a, self.b])
        return self.from_points(pa, pb)

    @staticmethod
    def from_points(pa: PointKinematics, pb: PointKinematics) -> ConstraintKinematics:
        """The constraint kinematics from the two points' kinematics."""
        return ConstraintKinematics(pa.r - pb.r, pa.H - pb.H, pa.v - pb.v, pa.a - pb.a)


class ConstrainedSystem:
    """A flexible multibody tree with loop-closing constraints: the DAE of Eq. (25).

    Parameters
    ----------
    tree : FlexibleMultibodySystem of the cut system (its M, k, g, B are Eq. (25a)'s)
    loops : the LoopClosure of every cut joint
    coordinate_names : optional names of the f coordinates (for messages); default
        ``<body>.s`` / ``<body>.angle`` for joint coordinates and ``<body>.q<i>`` for
        elastic ones
    reference : optional consistent configuration (f,) used as the default Newton guess

    Notes
    -----
    The attributes ``n_r``, ``n_e``, ``f``, ``m``, ``bodies``, ``joints``, ``points``,
    ``e_slices``, ``gravity`` and the methods ``dynamics``, ``mass_matrix``,
    ``input_matrix``, ``point``, ``frame``, ``kinetic_energy``, ``stiffness``,
    ``damping`` are the tree's (the open system of Eq. (25a), without the reactions).
    """

    def __init__(self, tree: FlexibleMultibodySystem, loops: list[LoopClosure],
                 coordinate_names: list[str] | None = None, reference=None):
        if not loops:
            raise ValueError("a ConstrainedSystem needs at least one loop closure")
        for lp in loops:
            for p in (lp.a, lp.b):
                if not 0 <= p.body < len(tree.bodies):
                    raise ValueError(f"loop {lp.name!r}: unknown body index {p.body}")
            if lp.a.body == lp.b.body:
                raise ValueError(f"loop {lp.name!r}: both points on body {lp.a.body}")
        self.tree = tree
        self.loops = list(loops)
        self.n_c = sum(lp.n_c for lp in loops)
        self.name = tree.name
        if coordinate_names is None:
            coordinate_names = []
            for b, j in zip(tree.bodies, tree.joints, strict=True):
                coordinate_names.append(f"{b.name}.{'s' if j.kind == 'prismatic' else 'angle'}")
            for b in tree.bodies:
                coordinate_names += [f"{b.name}.q{i + 1}" for i in range(b.n_modes)]
        if len(coordinate_names) != tree.f:
            raise ValueError(f"{len(coordinate_names)} coordinate names for f = {tree.f}")
        self.coordinate_names = list(coordinate_names)
        self.reference = None if reference is None else np.asarray(reference, float)

    # ------------------------------------------------------------- tree pass-through
    def __getattr__(self, name):
        # the tree's attributes and methods (n_r, n_e, f, m, dynamics, point, ...)
        if name in ("tree", "loops"):
            raise AttributeError(name)
        return getattr(self.tree, name)

    # ------------------------------------------------------------------ constraints
    @property
    def loop_points(self) -> list[MarkedPoint]:
        """The marked points of all loops, [a_1, b_1, a_2, b_2, ...]."""
        return [p for lp in self.loops for p in (lp.a, lp.b)]

    def constraints_from(self, pks: list[PointKinematics]) -> ConstraintKinematics:
        """Stacked constraint kinematics from the kinematics of ``loop_points``."""
        parts = [LoopClosure.from_points(pks[2 * i], pks[2 * i + 1])
                 for i in range(len(self.loops))]
        return ConstraintKinematics(*(np.concatenate([getattr(p, k) for p in parts], axis=1)
                                      for k in ("c", "C", "cd", "local")))

    def constraints(self, q, qd=None) -> ConstraintKinematics:
        """c (Eq. (24)), C, C qd and c'' (Eq. (27)) of all loops, stacked."""
        q, qd, single = FlexibleMultibodySystem._batch(q, qd)
        pks, _ = points_and_frames(self.tree, q, qd, self.loop_points)
        out = self.constraints_from(pks)
        if single:
            return ConstraintKinematics(out.c[0], out.C[0], out.cd[0], out.local[0])
        return out

    def residual(self, q) -> np.ndarray:
        """c(q) (B, n_c), m."""
        return self.constraints(q).c

    def _names(self, idx):
        return [self.coordinate_names[i] for i in idx]

    def check_partition(self, q, dependent, cond_max: float = COND_MAX) -> np.ndarray:
        """Condition numbers (B,) of C_d = dc/dq_d at q (B, f); raises
        SingularConstraintError naming the first configuration where cond > cond_max."""
        q = np.atleast_2d(np.asarray(q, float))
        C = self.constraints(q).C
        return self._check_Cd(q, C[:, :, list(dependent)], dependent, cond_max)

    def _check_Cd(self, q, Cd, dependent, cond_max):
        with np.errstate(all="ignore"):
            cond = np.linalg.cond(Cd)
        bad = ~(cond <= cond_max)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise SingularConstraintError(q[i], cond[i], dependent, self.coordinate_names,
                                          cond_max)
        return cond

    def solve_positions(self, q, dependent, tol: float = ASSEMBLY_TOL, max_iter: int = 30,
                        cond_max: float = COND_MAX) -> np.ndarray:
        """Solve c(q) = 0 for the dependent coordinates by Newton's method (Eq. (24)).

        Parameters
        ----------
        q : (B, f) or (f,): the independent coordinates, and the initial guess of the
            dependent ones
        dependent : indices of the n_c dependent coordinates
        tol : accepted largest |c| (m)
        max_iter : Newton iterations before giving up
        cond_max : largest accepted condition number of C_d

        Returns
        -------
        q with the dependent coordinates replaced, same shape.

        Raises
        ------
        SingularConstraintError where C_d is singular at an iterate or the solution;
        AssemblyError where Newton does not reach ``tol`` (the loop cannot close, or the
        guess is too far away).
        """
        q = np.array(q, dtype=float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        dep = list(dependent)
        if len(dep) != self.n_c:
            raise ValueError(f"{len(dep)} dependent coordinates for {self.n_c} constraints")
        def evaluate(qq):
            ck = self.constraints(qq)
            Cd = ck.C[:, :, dep]
            self._check_Cd(qq, Cd, dep, cond_max)
            return ck.c, Cd, None

        q, res, _, _, done = newton(evaluate, q, dep, tol, max_iter)
        if np.all(done):
            return q[0] if single else q
        i = int(np.argmax(~done))
        raise AssemblyError(
            f"loop closure c(q) = 0 not solved for [{', '.join(self._names(dep))}] after "
            f"{max_iter} Newton iterations: |c| = {res[i]:.3g} m (tolerance {tol:.1g} m) at "
            f"the configuration ({', '.join(f'{n} = {v:.6g}' for n, v in zip(self.coordinate_names, q[i], strict=False))})",  # noqa: E501
            q[i], float(res[i]))

    # ------------------------------------------------------------------- dynamics
    def _loaded(self, q, qd, u):
        """``M`` (B, f, f), the constraint kinematics, ``g - k + B u`` (B, f) and whether a
        single state was given: what both forms of Eq. (25) start from."""
        q, qd, single = FlexibleMultibodySystem._batch(q, qd)
        M, k, g = self.tree.dynamics(q, qd)
        rhs = g - k
        if u is not None:
            rhs = rhs + np.atleast_2d(np.asarray(u, float)) @ self.tree.input_matrix().T
        return M, self.constraints(q, qd), rhs, single

    def accelerations(self, q, qd, u=None):
        """qdd and the reactions lambda of the index-reduced DAE: Eq. (25a) with the
        constraints on acceleration level, Eq. (27),

            [[M, -C^T], [C, 0]] [qdd; lambda] = [g - k + B u; -c''].

        Returns ``(qdd (B, f), lam (B, n_c))`` (unbatched for a single state).
        """
        M, ck, rhs, single = self._loaded(q, qd, u)
        nB, f = rhs.shape
        nc = self.n_c
        A = np.zeros((nB, f + nc, f + nc))
        A[:, :f, :f] = M
        A[:, :f, f:] = -ck.C.transpose(0, 2, 1)
        A[:, f:, :f] = ck.C
        b = np.concatenate([rhs, -ck.local], axis=1)
        x = np.linalg.solve(A, b[..., None])[..., 0]
        qdd, lam = x[:, :f], x[:, f:]
        return (qdd[0], lam[0]) if single else (qdd, lam)

    def projected_accelerations(self, q, qd, u=None):
        """qdd and lambda of Eq. (25) by the null-space projection of Sec. 6.2 with the
        loop constraints only (Xi = C, Theta = C^T, so J_l = J_r):

            C^T = Q_1 R_1 (Eq. (41a)),  qdd = J_r (J_r^T M J_r)^-1 J_r^T (g - k + B u
                  + M Q_1 R_1^-T c'') - Q_1 R_1^-T c''                        (Eq. (50))
            lambda = -(Q_1^T M^-1 C^T)^-1 (R_1^-T c'' + Q_1^T M^-1 (g - k + B u)) (Eq. (56))

        Same result as ``accelerations`` (the augmented system) up to rounding.
        """
        M, ck, rhs, single = self._loaded(q, qd, u)
        nc = self.n_c
        Q, R = np.linalg.qr(ck.C.transpose(0, 2, 1), mode="complete")
        Q1, Jr, R1 = Q[:, :, :nc], Q[:, :, nc:], R[:, :nc, :]
        v = np.linalg.solve(R1.transpose(0, 2, 1), ck.local[..., None])[..., 0]
        Q1v = np.einsum("bfc,bc->bf", Q1, v)
        JrT = Jr.transpose(0, 2, 1)
        zdd = np.linalg.solve(JrT @ M @ Jr, np.einsum(
            "bif,bf->bi", JrT, rhs + np.einsum("bij,bj->bi", M, Q1v))[..., None])[..., 0]
        qdd = np.einsum("bfi,bi->bf", Jr, zdd) - Q1v
        MiCt = np.linalg.solve(M, ck.C.transpose(0, 2, 1))
        Mirhs = np.linalg.solve(M, rhs[..., None])[..., 0]
        lam = -np.linalg.solve(Q1.transpose(0, 2, 1) @ MiCt,
                               (v + np.einsum("bfc,bf->bc", Q1, Mirhs))[..., None])[..., 0]
        return (qdd[0], lam[0]) if single else (qdd, lam)

    def project(self, q, qd, tol: float = ASSEMBLY_TOL, max_iter: int = 20):
        """Project a drifted state onto c(q) = 0 and C(q) qd = 0, mass-orthogonally:
        dq = -M^-1 C^T (C M^-1 C^T)^-1 c (iterated), then the same for C qd.

        Returns ``(q, qd)``; raises AssemblyError if the positions do not converge.
        """
        q = np.array(q, dtype=float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        qd = np.atleast_2d(np.array(qd, dtype=float))
        res = np.inf
        for _ in range(max_iter):
            ck = self.constraints(q)
            res = np.abs(ck.c).max(axis=1)
            M = self.tree.mass_matrix(q)
            MiCt = np.linalg.solve(M, ck.C.transpose(0, 2, 1))
            G = ck.C @ MiCt
            if np.all(res <= tol):
                break
            lam = np.linalg.solve(G, ck.c[..., None])
            q = q - (MiCt @ lam)[..., 0]
        else:
            raise AssemblyError(
                f"projection onto c(q) = 0 did not converge: |c| = {res.max():.3g} m", q,
                float(res.max()))
        ck = self.constraints(q, qd)
        mu = np.linalg.solve(G, ck.cd[..., None])
        qd = qd - (MiCt @ mu)[..., 0]
        return (q[0], qd[0]) if single else (q, qd)

    def point(self, q, qd=None, name: str | MarkedPoint = "end_effector") -> PointKinematics:
        """The tree's point kinematics (see FlexibleMultibodySystem.point)."""
        return self.tree.point(q, qd, name)
