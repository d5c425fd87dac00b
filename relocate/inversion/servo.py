"""Model inversion with servo-constraints and projections, paper Sec. 6 (Eq. (35)-(56)).

The inverse-model problem of a system with kinematic loops is the DAE of Eq. (35),

    M(q) qdd + k(q, qd) = g(q, qd) + B u + C^T lambda                (35a)
    h(q, t) = y(q) - y_d(t) = 0                                       (35b)  servo-constraints
    c(q) = 0                                                          (35c)  loop closure

written with Theta = [B, C^T] and xi = [h; c] as M qdd + k = g + Theta [u; lambda],
xi(q, t) = 0 (Eq. (36)). Its derivatives are xi_dot = Xi qd + xi' and
xi_dd = Xi qdd + xi'' with Xi = [H; C] (Eq. (37), (38)), where here
xi' = [-yd_d; 0] and xi'' = [a_y - ydd_d; c''] (a_y the local acceleration of the output).

Projections (Sec. 6.2): the complete QR decompositions Xi^T = [Q_r1, J_r] [R_r1; 0] and
Theta = [Q_l1, J_l] [R_l1; 0] (Eq. (41)) give the null space J_r of Xi and the left null
space J_l of Theta (Xi J_r = 0, J_l^T Theta = 0, Eq. (43)); then

    qdd = Mhat (g - k + M Q_r1 R_r1^-T xi'') - Q_r1 R_r1^-T xi'',  Mhat = J_r (J_l^T M J_r)^-1 J_l^T
                                                                       (Eq. (50))
    qd  = J_r (J_l^T J_r)^-1 J_l^T (qd + Q_r1 R_r1^-T xi') - Q_r1 R_r1^-T xi'   (Eq. (53))
    [u_d; lambda] = -(Q_r1^T M^-1 Theta)^-1 (R_r1^-T xi'' + Q_r1^T M^-1 (g - k))  (Eq. (56))

Index-1 form without drift (Eq. (54)): the elastic coordinates q_e (which describe the
internal dynamics) are integrated as an ODE; the rigid coordinates (here s1, s2, alpha,
beta) are algebraic: at every time they are found from xi(q, t) = 0 by Newton's method and
their velocities from xi_dot = 0, and qdd_e is the elastic part of Eq. (50).

The output of the parallel manipulator is Eq. (57),

    y(q; w) = [s1, 0] + R(alpha) ([l_long, 0] + [0, sum_i w_i Phi_i q_ei]),

(``WeightedOutput``); w = 1 is the end-effector. Frames: the model describes the long
arm in a tangent frame clamped at its joint; the paper describes it in a secant frame
through the loop joint, and its rigid output (w = 0, case P1) is the secant one. The
weights are therefore taken in the secant frame by default (``frame="secant"``, mapped
to the tangent-frame coefficients to first order in q_e, exact at w = 1). With the
tangent frame's w = 0 the zero dynamics are unstable (real eigenvalues near +950 and
+360 1/s for the preset): the arm's direction at its passive joint would be held through
the loop force acting across the elastic link 1, a non-collocated output.

The zero dynamics of the weighted output (``servo_zero_dynamics``,
``servo_zero_dynamics_matrix``, ``servo_batch_margins``) are linearized in closed form
at rest configurations; they feed step 1 of the criterion, Eq. (19).

Everything that is evaluated per state is batched over a leading axis.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from ..model.body import E2
from ..model.constraints import (
    ASSEMBLY_TOL,
    COND_MAX,
    EVALUATION_ERRORS,
    AssemblyError,
    ConstrainedSystem,
    newton,
    points_and_frames,
)
from ..model.system import FlexibleMultibodySystem, MarkedPoint
from .classical import TrajectoryResultStatus

__all__ = [
    "closed_form_start",
    "WeightedOutput",
    "OutputKinematics",
    "ServoKinematics",
    "Projections",
    "ServoState",
    "ServoResult",
    "ServoConstraintInversion",
    "projections",
    "parallel_servo",
    "SERVO_DIVERGENCE_BOUND",
    "SERVO_RTOL",
    "SERVO_ATOL",
]

#: |q_e| (mass-normalised elastic coordinates) beyond which the forward integration of
#: the internal dynamics counts as diverged (tip deflections of metres).
SERVO_DIVERGENCE_BOUND = 1.0
#: default relative and absolute tolerances of the forward integration of Eq. (54)
#: (P1: max e_abs agrees to 1e-8 relative with rtol = 1e-6 and 1e-8)
SERVO_RTOL = 1e-7
SERVO_ATOL = 1e-9


# ----------------------------------------------------------------------- the output
@dataclass
class OutputKinematics:
    """Output ``y`` (B, m), Jacobian ``H`` (B, m, f), velocity ``v`` = H qd and local
    acceleration ``a`` (B, m), so that y_dd = H qdd + a (Eq. (3))."""

    y: np.ndarray
    H: np.ndarray
    v: np.ndarray
    a: np.ndarray


@dataclass(frozen=True)
class WeightedOutput:
    """The weighted end-effector output of Eq. (57) on body ``body``:

        y = R + A(theta) ([x, 0] + [0, sum_i c_i q_ei]),

    with R, theta the body's frame (the model's tangent frame), ``x`` the station of the
    point (m) and the coefficients c over the body's elastic coordinates ``e_slice``.

    The coefficients come from the weights w in one of two frames of reference:

    ``tangent``
        c_i = w_i Phi_i, Phi_i the transverse value of the i-th shape function at the
        point in the model's tangent frame: Eq. (57) literally. w = 0 is the rigid output
        of the tangent frame (the direction of the arm at its joint), w = 1 the exact
        point.
    ``secant``
        the paper's frame for the long arm (Sec. 7): the secant through the joint (x = 0)
        and the station ``x_s`` (the loop joint). To first order in q_e the secant turns
        by v_s q_e / x_s (v_s the transverse shape values at x_s) and the shape values
        relative to it are Phi^s = Phi - (x / x_s) v_s, so Eq. (57) in the secant frame is
        c = (x / x_s) v_s + w Phi^s. w = 0 is the paper's rigid output (the arm's chord
        through the loop joint, to first order in q_e), w = 1 again exactly the point.

    ``weights`` is (n,), or (B, n) with one weight vector per row of a batch of states
    (for evaluating a swarm of outputs at once).
    """

    body: int
    x: float
    phi: np.ndarray
    weights: np.ndarray
    e_slice: slice
    frame: str = "tangent"
    x_s: float | None = None
    v_s: np.ndarray | None = None

    @classmethod
    def at_point(cls, system, weights=0.0, name: str = "end_effector", frame: str = "tangent",
                 x_s: float | None = None) -> WeightedOutput:
        """The output of Eq. (57) for the marked point ``name`` of ``system`` with weights
        (a scalar or one per elastic coordinate of the point's body) in ``frame``
        (``tangent`` or ``secant`` through the station ``x_s`` of the same body)."""
        tree = getattr(system, "tree", system)
        mp = tree.points[name]
        body = tree.bodies[mp.body]
        S0, _ = body.shape_at(0.0)
        if S0.size and np.abs(S0).max() > 1e-12:
            raise ValueError("Eq. (57) needs the frame origin at x = 0 of the body (a frame "
                             "clamped there); this body's shape functions move x = 0")
        S, _ = body.shape_at(mp.x, mp.y)
        n = body.n_modes
        w = np.asarray(weights, float)
        w = np.broadcast_to(w, w.shape[:-1] + (n,) if w.ndim else (n,)).copy()
        v_s = None
        if frame == "secant":
            if x_s is None or not 0.0 < x_s <= body.length:
                raise ValueError(f"secant frame: give the station x_s in (0, {body.length}]")
            v_s = body.shape_at(x_s)[0][1].copy()
        elif frame != "tangent":
            raise ValueError(f"frame {frame!r}: use 'tangent' or 'secant'")
        return cls(mp.body, float(mp.x), S[1].copy(), w, tree.e_slices[mp.body], frame,
                   None if x_s is None else float(x_s), v_s)

    def with_weights(self, weights) -> WeightedOutput:
        """The same output with other weights ((n,), a scalar, or (B, n))."""
        w = np.asarray(weights, float)
        w = np.broadcast_to(w, w.shape[:-1] + self.phi.shape if w.ndim else
                            self.phi.shape).copy()
        return WeightedOutput(self.body, self.x, self.phi, w, self.e_slice, self.frame,
                              self.x_s, self.v_s)

    def coefficients(self, weights=None) -> np.ndarray:
        """c (..., n) of the weights (default: this output's), batched over leading axes."""
        w = self.weights if weights is None else np.asarray(weights, float)
        if self.frame == "tangent":
            return w * self.phi
        base = (self.x / self.x_s) * self.v_s
        return base + w * (self.phi - base)

    @property
    def m(self) -> int:
        return 2

    @property
    def origin(self) -> MarkedPoint:
        """The frame origin of the body (x = 0, where the tangent frame is clamped)."""
        return MarkedPoint(self.body, 0.0)

    def evaluate(self, tree: FlexibleMultibodySystem, q, qd, _pre=None) -> OutputKinematics:
        """y, H, H qd and the local acceleration a (batched (B, f) states)."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        if _pre is None:
            (o,), frames = points_and_frames(tree, q, qd, [self.origin])
        else:
            o, frames = _pre
        fr = frames[self.body]
        th, w, Jth = fr.th, fr.w, fr.Jth
        c = self.coefficients()
        d = np.sum(q[:, self.e_slice] * c, axis=-1)
        dd = np.sum(qd[:, self.e_slice] * c, axis=-1)
        A = np.stack([np.stack([np.cos(th), -np.sin(th)], -1),
                      np.stack([np.sin(th), np.cos(th)], -1)], -2)
        v = np.stack([np.full_like(d, self.x), d], axis=-1)
        Av = np.einsum("bij,bj->bi", A, v)
        AEv = Av @ E2.T
        y = o.r + Av
        H = o.H + AEv[:, :, None] * Jth[:, None, :]
        H[:, :, self.e_slice] += A[:, :, 1][:, :, None] * np.atleast_2d(c)[:, None, :]
        # theta is linear in q for planar trees, so its local acceleration vanishes
        a = o.a - (w**2)[:, None] * Av + 2.0 * (w * dd)[:, None] * (A[:, :, 1] @ E2.T)
        return OutputKinematics(y, H, np.einsum("bif,bf->bi", H, qd), a)


# ------------------------------------------------------------------- projections
@dataclass
class Projections:
    """The two complete QR decompositions of Eq. (41), batched.

    ``Q_r1`` (B, f, n), ``R_r1`` (B, n, n), ``J_r`` (B, f, f - n) of Xi^T, and ``Q_l1``,
    ``R_l1``, ``J_l`` of Theta, with n = m + n_c.
    """

    Q_r1: np.ndarray
    R_r1: np.ndarray
    J_r: np.ndarray
    Q_l1: np.ndarray
    R_l1: np.ndarray
    J_l: np.ndarray


def projections(Xi, Theta) -> Projections:
    """Eq. (41): Xi^T = Q_r R_r = Q_r1 R_r1 and Theta = Q_l R_l = Q_l1 R_l1 (numpy QR,
    mode "complete"); J_r spans the null space of Xi, J_l the left null space of Theta."""
    Xi, Theta = np.atleast_3d(Xi), np.atleast_3d(Theta)
    n = Xi.shape[1]
    Qr, Rr = np.linalg.qr(Xi.transpose(0, 2, 1), mode="complete")
    Ql, Rl = np.linalg.qr(Theta, mode="complete")
    return Projections(Qr[:, :, :n], Rr[:, :n, :], Qr[:, :, n:], Ql[:, :, :n], Rl[:, :n, :],
                       Ql[:, :, n:])


# -------------------------------------------------------------------- the problem
@dataclass
class ServoKinematics:
    """xi (B, n) of Eq. (36b), Xi (B, n, f) of Eq. (37), xi' (B, n) (explicit time
    derivative), xi'' (B, n) of Eq. (38), and xi_dot = Xi qd + xi' (B, n)."""

    xi: np.ndarray
    Xi: np.ndarray
    xi_t: np.ndarray
    xi_dd: np.ndarray
    xi_dot: np.ndarray


@dataclass
class ServoState:
    """Everything of Eq. (50)-(56) at a batch of consistent states: ``q``, ``qd``, ``qdd``
    (B, f), ``u`` (B, m) the input u_d, ``lam`` (B, n_c) the loop reactions, the
    kinematics ``kin`` and the projections ``proj``."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    kin: ServoKinematics
    proj: Projections


@dataclass
class ServoResult(TrajectoryResultStatus):
    """The servo-constraint inverse model along a trajectory.

    ``t`` (T,); ``q``, ``qd``, ``qdd`` (T, f); ``u`` (T, m) the feedforward u_d; ``lam``
    (T, n_c); ``y_d`` (T, m) the desired output; ``r_ee`` (T, 2) the end-effector of the
    full deformed kinematics and ``e_abs`` (T,) = |r_d - r_ee| (Eq. (20)) with the desired
    end-effector ``r_d``; ``residual_position`` (T,) max |xi| (servo- and loop constraints,
    m) and ``residual_velocity`` (T,) max |xi_dot| (m/s); ``loop_residual`` (T,) max |c|;
    ``status`` ``ok``, ``diverged`` or ``failed`` (with ``message``); ``sol`` the dense
    output of the internal dynamics (x = [q_e, qd_e]); ``info`` solver data.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    y_d: np.ndarray
    r_d: np.ndarray
    r_ee: np.ndarray
    e_abs: np.ndarray
    residual_position: np.ndarray
    residual_velocity: np.ndarray
    loop_residual: np.ndarray
    weights: np.ndarray
    status: str = "ok"
    message: str = ""
    sol: object = field(default=None, repr=False)
    info: dict = field(default_factory=dict)

    @property
    def max_constraint_residual(self) -> float:
        """Largest |xi| over the trajectory (servo- and loop constraints, m)."""
        return float(np.max(self.residual_position))


class ServoConstraintInversion:
    """The servo-constraint inverse model of a ConstrainedSystem (Sec. 6).

    Parameters
    ----------
    system : ConstrainedSystem (M, k, g, B of the cut tree and the loop constraints)
    output : WeightedOutput of Eq. (57)
    trajectory : y_d(t): ``trajectory(t) -> (y, yd, ydd)`` each (T, m)
        (relocate.parallel.EndEffectorTrajectory)
    driven : indices of the rigid coordinates found algebraically (default: all joint
        coordinates; their number must be m + n_c)
    guess : optional ``guess(q, y_d) -> q_driven`` (B, n): starting point of the Newton
        iterations for xi(q, t) = 0 given q with the internal (elastic) entries set and
        the desired outputs y_d (B, m); default: the driven entries of
        ``system.reference``
    tol : Newton tolerance on max |xi| (m)
    max_iter : Newton iterations
    cond_max : largest accepted condition number of the driven block of Xi (a larger one
        raises SingularConstraintError naming the configuration)
    """

    def __init__(self, system: ConstrainedSystem, output: WeightedOutput, trajectory,
                 driven=None, guess: Callable | None = None, tol: float = ASSEMBLY_TOL,
                 max_iter: int = 30, cond_max: float = COND_MAX):
        self.system = system
        self.tree = system.tree
        self.output = output
        self.trajectory = trajectory
        self.driven = list(range(self.tree.n_r)) if driven is None else [int(i) for i in driven]
        self.internal = [i for i in range(self.tree.f) if i not in self.driven]
        self.n_xi = output.m + system.n_c
        if len(self.driven) != self.n_xi:
            raise ValueError(f"{len(self.driven)} driven coordinates for m + n_c = {self.n_xi} "
                             "constraints")
        self.n_i = len(self.internal)
        self.guess = guess
        self.tol = tol
        self.max_iter = max_iter
        self.cond_max = cond_max
        self._B = self.tree.input_matrix()

    @property
    def weights(self) -> np.ndarray:
        return self.output.weights

    # ------------------------------------------------------------ constraints
    def target(self, t):
        """y_d, its first and second derivatives (each (B, m)) at times t (B,)."""
        return self.trajectory(np.atleast_1d(np.asarray(t, float)))

    def kinematics(self, q, qd, t, target=None) -> ServoKinematics:
        """xi, Xi, xi', xi'' and xi_dot at batched states q, qd (B, f) and times t (B,);
        ``target`` = (y_d, yd_d, ydd_d) overrides the trajectory at those times."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        t = np.broadcast_to(np.atleast_1d(np.asarray(t, float)), (q.shape[0],))
        yd, ydd_, yddd = self.target(t) if target is None else target
        pks, frames = points_and_frames(self.tree, q, qd,
                                        [self.output.origin] + self.system.loop_points)
        ok = self.output.evaluate(self.tree, q, qd, _pre=(pks[0], frames))
        ck = self.system.constraints_from(pks[1:])
        xi = np.concatenate([ok.y - yd, ck.c], axis=1)
        Xi = np.concatenate([ok.H, ck.C], axis=1)
        xi_t = np.concatenate([-ydd_, np.zeros_like(ck.c)], axis=1)
        xi_dd = np.concatenate([ok.a - yddd, ck.local], axis=1)
        xi_dot = np.concatenate([ok.v, ck.cd], axis=1) + xi_t
        return ServoKinematics(xi, Xi, xi_t, xi_dd, xi_dot)

    def theta(self, q, kin: ServoKinematics | None = None) -> np.ndarray:
        """Theta = [B, C^T] (B, f, m + n_c) of Eq. (36a) (C taken from ``kin`` if given)."""
        q = np.atleast_2d(q)
        m = self.output.m
        C = self.system.constraints(q).C if kin is None else kin.Xi[:, m:, :]
        Bm = np.broadcast_to(self._B, (q.shape[0],) + self._B.shape)
        return np.concatenate([Bm, C.transpose(0, 2, 1)], axis=2)

    # --------------------------------------------------- algebraic part of Eq. (54)
    def solve_driven(self, q_int, qd_int, t, target=None):
        """Consistent q, qd (B, f) from the internal coordinates (elastic, (B, n_i)) and
        their velocities at times t (B,): Newton on xi(q, t) = 0 for the driven
        coordinates, then xi_dot = Xi qd + xi' = 0 for their velocities. ``target`` =
        (y_d, yd_d, ydd_d) overrides the trajectory.

        Raises AssemblyError (Newton not converged) or SingularConstraintError (the driven
        block of Xi singular) naming the configuration.
        """
        q_int = np.atleast_2d(np.asarray(q_int, float))
        qd_int = np.atleast_2d(np.asarray(qd_int, float))
        nB = q_int.shape[0]
        t = np.broadcast_to(np.atleast_1d(np.asarray(t, float)), (nB,))
        target = self.target(t) if target is None else target
        q = np.zeros((nB, self.tree.f))
        q[:, self.internal] = q_int
        if self.guess is not None:
            q[:, self.driven] = self.guess(q, target[0])
        elif self.system.reference is not None:
            q[:, self.driven] = self.system.reference[self.driven]
        zero = np.zeros_like(q)

        def evaluate(qq):
            kin = self.kinematics(qq, zero, t, target)
            Xd = kin.Xi[:, :, self.driven]
            self.system._check_Cd(qq, Xd, self.driven, self.cond_max)
            return kin.xi, Xd, kin

        q, res, Xd, kin, done = newton(evaluate, q, self.driven, self.tol, self.max_iter)
        if not np.all(done):
            i = int(np.argmax(~done))
            raise AssemblyError(
                f"servo- and loop constraints xi(q, t) = 0 not solved at t = {t[i]:.6g} s after "
                f"{self.max_iter} Newton iterations: |xi| = {res[i]:.3g} (tolerance "
                f"{self.tol:.1g})", q[i], float(res[i]))
        qd = np.zeros_like(q)
        qd[:, self.internal] = qd_int
        xi_t = np.concatenate([-target[1], np.zeros((nB, self.system.n_c))], axis=1)
        rhs = np.einsum("bnf,bf->bn", kin.Xi[:, :, self.internal], qd_int) + xi_t
        qd[:, self.driven] = -np.linalg.solve(Xd, rhs[..., None])[..., 0]
        return q, qd

    # ------------------------------------------------------------ projected dynamics
    def state(self, q, qd, t) -> ServoState:
        """Eq. (41), (50) and (56) at consistent states q, qd (B, f), times t (B,)."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        kin = self.kinematics(q, qd, t)
        Th = self.theta(q, kin)
        pr = projections(kin.Xi, Th)
        M, k, g = self.tree.dynamics(q, qd)
        v = np.linalg.solve(pr.R_r1.transpose(0, 2, 1), kin.xi_dd[..., None])[..., 0]
        Q1v = np.einsum("bfn,bn->bf", pr.Q_r1, v)  # Q_r1 R_r1^-T xi''
        JlT = pr.J_l.transpose(0, 2, 1)
        rhs = g - k + np.einsum("bij,bj->bi", M, Q1v)
        zdd = np.linalg.solve(JlT @ M @ pr.J_r,
                              np.einsum("bif,bf->bi", JlT, rhs)[..., None])[..., 0]  # (49)
        qdd = np.einsum("bfi,bi->bf", pr.J_r, zdd) - Q1v  # (47), (50)
        Q1T = pr.Q_r1.transpose(0, 2, 1)
        MiTh = np.linalg.solve(M, Th)
        Migk = np.linalg.solve(M, (g - k)[..., None])[..., 0]
        ul = -np.linalg.solve(Q1T @ MiTh,
                              (v + np.einsum("bnf,bf->bn", Q1T, Migk))[..., None])[..., 0]  # (56)
        m = self.output.m
        return ServoState(q, qd, qdd, ul[:, :m], ul[:, m:], kin, pr)

    def projected_accelerations(self, q, qd, t) -> np.ndarray:
        """qdd of Eq. (50) (B, f)."""
        return self.state(q, qd, t).qdd

    def projected_velocities(self, q, qd, t) -> np.ndarray:
        """qd of Eq. (53) (B, f): the velocities projected onto xi_dot = 0."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        kin = self.kinematics(q, qd, t)
        pr = projections(kin.Xi, self.theta(q, kin))
        v = np.linalg.solve(pr.R_r1.transpose(0, 2, 1), kin.xi_t[..., None])[..., 0]
        w = qd + np.einsum("bfn,bn->bf", pr.Q_r1, v)
        JlT = pr.J_l.transpose(0, 2, 1)
        z = np.linalg.solve(JlT @ pr.J_r, np.einsum("bif,bf->bi", JlT, w)[..., None])[..., 0]
        return np.einsum("bfi,bi->bf", pr.J_r, z) - np.einsum("bfn,bn->bf", pr.Q_r1, v)

    def projected_rhs(self, t, x):
        """The projected dynamics Eq. (50), (53) as a first-order ODE in x = [q, qd]
        (2 f,) or (2 f, K) (vectorised like scipy's solvers pass it). Its solutions drift
        off xi = 0 (the 2 (m + n_c) zero eigenvalues of the back transformation, Sec. 6.2);
        use ``internal_dynamics`` for forward integration."""
        X = np.atleast_2d(np.asarray(x, float).T)
        f = self.tree.f
        q, qd = X[:, :f], X[:, f:]
        tt = np.broadcast_to(np.atleast_1d(t), (X.shape[0],))
        out = np.concatenate([self.projected_velocities(q, qd, tt),
                              self.projected_accelerations(q, qd, tt)], axis=1)
        return out[0] if np.ndim(x) == 1 else out.T

    # ------------------------------------------------------ index-1 form, Eq. (54)
    def evaluate(self, t, x) -> ServoState:
        """The full ServoState from internal states x = [q_i, qd_i] (B, 2 n_i) at times
        t (B,): algebraic part (Newton) then Eq. (50) and (56)."""
        X = np.atleast_2d(np.asarray(x, float))
        t = np.broadcast_to(np.atleast_1d(np.asarray(t, float)), (X.shape[0],))
        q, qd = self.solve_driven(X[:, :self.n_i], X[:, self.n_i:], t)
        return self.state(q, qd, t)

    def internal_dynamics(self, t, x):
        """Right-hand side of the differential part of Eq. (54), x = [q_e, qd_e] (2 n_i,)
        or (2 n_i, K) (vectorised like scipy's solvers pass it)."""
        X = np.atleast_2d(np.asarray(x, float).T)
        st = self.evaluate(np.broadcast_to(np.atleast_1d(t), (X.shape[0],)), X)
        out = np.concatenate([X[:, self.n_i:], st.qdd[:, self.internal]], axis=1)
        return out[0] if np.ndim(x) == 1 else out.T

    def rest_state(self) -> np.ndarray:
        """Internal state x = 0 (the rest equilibrium q_e = 0, qd_e = 0)."""
        return np.zeros(2 * self.n_i)

    def classical(self, t_eval=None, x0=None, t_span=None, method: str = "Radau",
                  rtol: float = SERVO_RTOL, atol: float = SERVO_ATOL,
                  max_step: float = np.inf, first_step: float | None = 1e-4,
                  divergence_bound: float = SERVO_DIVERGENCE_BOUND) -> ServoResult:
        """Classical inversion: forward integration of Eq. (54) from rest (Sec. 2.2).

        Parameters
        ----------
        t_eval : output times (default: 1 ms grid on [0, horizon])
        x0 : internal state at the start (default: rest, x = 0)
        t_span : integration interval (default: [t_eval[0], t_eval[-1]])
        method : scipy solver (stiff-capable ``Radau`` by default; ``BDF``, ``LSODA``)
        rtol, atol : integration tolerances (defaults SERVO_RTOL, SERVO_ATOL)
        max_step : largest step (s)
        first_step : initial step (s); the default keeps the step-size selection from
            jumping across the rest phase, where the right-hand side vanishes
        divergence_bound : |q_e| beyond which the internal dynamics count as unbounded

        Returns
        -------
        ServoResult; an unbounded integration (|q_e| beyond the bound, or the step size
        collapsing before the end) is returned with status ``diverged`` and the time it
        stopped in ``info["t_stop"]``, a failing one with ``failed``, each with a message,
        not raised.
        """
        horizon = getattr(self.trajectory, "horizon", 1.6)
        if t_eval is None:
            t_eval = np.linspace(0.0, horizon, int(round(horizon / 1e-3)) + 1)
        t_eval = np.asarray(t_eval, float)
        t_span = (t_eval[0], t_eval[-1]) if t_span is None else tuple(t_span)
        x0 = self.rest_state() if x0 is None else np.asarray(x0, float)
        n_i = self.n_i

        def blowup(t, x):
            return divergence_bound - np.max(np.abs(x[:n_i]))

        blowup.terminal = True
        t_start = time.perf_counter()
        status, message, t_stop = "ok", "", None
        try:
            with np.errstate(all="ignore"):
                sol = solve_ivp(self.internal_dynamics, t_span, x0, method=method,
                                t_eval=t_eval, rtol=rtol, atol=atol, vectorized=True,
                                dense_output=True, events=blowup, max_step=max_step,
                                first_step=first_step)
            if sol.status == 1:
                status, t_stop = "diverged", float(sol.t_events[0][0])
                message = f"internal dynamics unbounded: |q_e| > {divergence_bound:g} at " \
                          f"t = {t_stop:.4g} s"
            elif sol.status != 0 and sol.t.size and sol.t[-1] < t_span[1]:
                # the step size collapsed before the end: the internal dynamics run away
                # (a non-minimum-phase output) or the model turned singular on the way
                status, t_stop = "diverged", float(sol.t[-1])
                message = f"integrator stopped at t = {t_stop:.4g} s with |q_e| = " \
                          f"{np.abs(sol.y[:n_i, -1]).max():.3g}: {sol.message}"
            elif sol.status != 0:
                status, message = "failed", sol.message
        except (*EVALUATION_ERRORS, ValueError) as exc:
            status, message, sol = "failed", str(exc), None
        elapsed = time.perf_counter() - t_start
        if status != "ok":
            nT, f = len(t_eval), self.tree.f
            nan = np.full
            return ServoResult(
                t_eval, nan((nT, f), np.nan), nan((nT, f), np.nan), nan((nT, f), np.nan),
                nan((nT, self.output.m), np.nan), nan((nT, self.system.n_c), np.nan),
                self.trajectory(t_eval)[0], self.trajectory(t_eval)[0],
                nan((nT, 2), np.nan), nan(nT, np.inf), nan(nT, np.nan), nan(nT, np.nan),
                nan(nT, np.nan), self.weights.copy(), status, message, sol,
                {"elapsed": elapsed, "rtol": rtol, "atol": atol, "method": method,
                 "t_stop": t_stop})
        result = self.along(sol.t, sol.y.T)
        result.sol = sol
        result.info.update({"elapsed": elapsed, "rtol": rtol, "atol": atol, "method": method,
                            "nfev": int(sol.nfev), "njev": int(sol.njev),
                            "nlu": int(sol.nlu)})
        return result

    def along(self, t, x) -> ServoResult:
        """The inverse model (ServoResult) at times t (T,) from internal states x (T, 2 n_i)."""
        t = np.asarray(t, float)
        st = self.evaluate(t, x)
        kin = self.kinematics(st.q, st.qd, t)
        r_d = self.trajectory(t)[0]
        if hasattr(self.trajectory, "end_effector"):
            r_d = self.trajectory.end_effector(t)
        r_ee = self.tree.point(st.q, st.qd, "end_effector").r
        loop = np.abs(self.system.constraints(st.q).c).max(axis=1)
        return ServoResult(
            t, st.q, st.qd, st.qdd, st.u, st.lam, self.trajectory(t)[0], r_d, r_ee,
            np.linalg.norm(r_d - r_ee, axis=1), np.abs(kin.xi).max(axis=1),
            np.abs(kin.xi_dot).max(axis=1), loop, self.weights.copy())


# --------------------------------------------------------------- the parallel preset
def closed_form_start(system: ConstrainedSystem, trajectory):
    """Starting points for the Newton iterations of the parallel manipulator's driven
    coordinates: the output equation of Eq. (57) solved for s1 and alpha in closed form
    (the weighted deflection enters as an angle offset), then the closure of the deformed
    arms for s2 and beta (branch 90-180 deg).

    Returns ``make(out)``: for a WeightedOutput ``out``, the callable
    ``guess(q (B, f), r_d (B, 2)) -> [s1, s2, alpha, beta] (B, 4)``. The loop's shape data
    are computed once here, so a swarm can make one guess per weight vector cheaply.
    """
    from ..parallel import deformed_closure

    lp = system.loops[0]
    tree = system.tree
    long_b, short_b = lp.b.body, lp.a.body
    S_long, _ = tree.bodies[long_b].shape_at(lp.b.x)
    S_short, _ = tree.bodies[short_b].shape_at(lp.a.x)
    sl_long, sl_short = tree.e_slices[long_b], tree.e_slices[short_b]
    branch = getattr(trajectory, "branch", "right")

    def make(out):
        c = out.coefficients()

        def guess(q, r):
            d = np.sum(q[:, out.e_slice] * c, axis=-1)
            rho = np.hypot(out.x, d)
            ang = np.arcsin(np.clip(r[:, 1] / rho, -1.0, 1.0))  # alpha + atan(d / x)
            if branch == "left":
                ang = np.pi - ang
            alpha = ang - np.arctan2(d, out.x)
            s1 = r[:, 0] - rho * np.cos(ang)
            s2, beta = deformed_closure(s1, alpha, S_long, q[:, sl_long], S_short,
                                        q[:, sl_short], lp.b.x, lp.a.x)
            return np.stack([s1, s2, alpha, beta], axis=1)

        return guess

    return make


def parallel_servo(system: ConstrainedSystem, trajectory, weights=0.0, frame: str = "secant",
                   **kwargs) -> ServoConstraintInversion:
    """The servo-constraint inverse model of the parallel manipulator with the output of
    Eq. (57): weights w over the long arm's shape functions (0 = rigid, 1 = end-effector)
    in the paper's ``secant`` frame through the loop joint (default) or the model's
    ``tangent`` frame (see WeightedOutput).

    With the tangent frame, w = 0 is non-minimum phase for this machine: holding the
    arm's direction *at its passive joint* through the loop force, which acts across the
    elastic link 1, is a non-collocated problem. The paper's rigid output is the secant
    one, whose zero dynamics are stable (case P1).

    The Newton iterations start from closed_form_start.
    """
    out = WeightedOutput.at_point(system, weights, frame=frame, x_s=system.loops[0].b.x)
    guess = closed_form_start(system, trajectory)(out)
    kwargs.setdefault("guess", guess)
    return ServoConstraintInversion(system, out, trajectory, driven=[0, 1, 2, 3], **kwargs)
