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
to the tangent-frame coefficients to first order in q_e, exact at w = 1; on the
quadratic model with its second-order term, relocate.outputs.weighted). With the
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

import numpy as np
from scipy.integrate import solve_ivp

from ..model.constraints import (
    ASSEMBLY_TOL,
    COND_MAX,
    EVALUATION_ERRORS,
    AssemblyError,
    ConstrainedSystem,
    newton,
    points_and_frames,
)
from ..outputs.weighted import WeightedOutput
from .projections import (
    Projections,
    ServoKinematics,
    ServoResult,
    ServoState,
    projections,
)

__all__ = [
    "ServoKinematics",
    "Projections",
    "ServoState",
    "ServoResult",
    "ServoConstraintInversion",
    "projections",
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


class ServoConstraintInversion:
    """The servo-constraint inverse model of a ConstrainedSystem (Sec. 6): the DAE of
    Eq. (35).

    Parameters
    ----------
    system : ConstrainedSystem (M, k, g, B of the cut tree and the loop constraints)
    output : WeightedOutput of Eq. (57)
    trajectory : y_d(t): ``trajectory(t) -> (y, yd, ydd)`` each (T, m)
        (relocate.kinematics.EndEffectorTrajectory)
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
        """xi, Xi, xi', xi'' and xi_dot of Eq. (36)-(38) at batched states q, qd (B, f) and
        times t (B,);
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
