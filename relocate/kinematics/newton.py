"""Rigid inverse kinematics from the spec by Newton's method.

The rigid model is the flexible one at q_e = 0. Its end-effector point (Eq. (10) for the
serial arm, Eq. (57) with w = 0 for the parallel machine) and loop closures (Eq. (24))
come from the model's own point and constraint kinematics, so no closed form and no
preset length enters:

    F(q_r) = [r_ee(q_r, 0) - r_d ; c(q_r, 0)] = 0,    J = dF/dq_r = [H_r ; C_r],

square for n_r = 2 + n_c (serial: 2 + 0; parallel two-car machine: 4 = 2 + 2). The rates
follow from J qd_r = [rd ; 0] and J qdd_r = [rdd - a ; -c''] (Eq. (27)). The closed forms
(two_link_ik; long_arm_ik + rigid_closure) are only starting guesses and test oracles.

The spec's task chooses the first equations: the end-effector point (2, as above), the
pose (the point and the angle phi of the end-effector body's axis, 3) or the actuated
joint coordinates themselves (one per joint); n_r = n_task + n_c in every case.
"""

from __future__ import annotations

import numpy as np

from ..model import FlexibleMultibodySystem, MarkedPoint
from ..model.constraints import COND_MAX, ConstrainedSystem, points_and_frames
from ..trajectory import WorkspaceError
from .guesses import _closed_form_guess, two_car_topology

__all__ = ["RigidKinematics", "start_configuration", "chain_coordinates", "NEWTON_TOL",
           "TASKS", "task_size", "two_car_topology"]

#: Newton tolerance of the rigid inverse kinematics: largest |F| (m) accepted.
NEWTON_TOL = 1e-13
#: largest distance (rad or m) of a continuation's solution from its Taylor prediction:
#: more is a jump to another branch.
MAX_JUMP = 0.1


def _tree(system) -> FlexibleMultibodySystem:
    return system.tree if isinstance(system, ConstrainedSystem) else system


def chain_coordinates(system) -> tuple[int, ...]:
    """The joint coordinates from the ground to the end-effector body, ground first:
    [alpha, beta] (Eq. (10)'s y at q_e = 0) for the serial arm, [s1, alpha] (indices
    (0, 2)) for the parallel machine, the coordinates of the output of Eq. (34)."""
    tree = _tree(system)
    out = []
    b = tree.points["end_effector"].body
    while b >= 0:
        out.append(b)
        b = tree.joints[b].parent
    return tuple(reversed(out))


#: the tasks of a spec: what the trajectory prescribes (relocate.systems.schema)
TASKS = ("end_effector", "pose", "joints")
#: how an error names a point of each task's coordinates
_WHAT = {"end_effector": "end-effector point", "pose": "pose (x, y, phi)",
         "joints": "joint configuration"}


def task_size(task: str, actuated: int) -> int:
    """The number of coordinates of ``task``: 2 (x, y), 3 (x, y, phi) or one per actuated
    joint."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {', '.join(TASKS)}, not {task!r}")
    return {"end_effector": 2, "pose": 3}.get(task, actuated)


class RigidKinematics:
    """The rigid (q_e = 0) task and loop-closure equations of a built system.

    Parameters
    ----------
    system : FlexibleMultibodySystem or ConstrainedSystem (``spec.build()``) with
        ``n_r == n_task + n_c``
    task : ``end_effector`` (the point (x, y), n_task = 2), ``pose`` (the point and the
        angle phi of the end-effector body's axis from the inertial x axis, 3) or
        ``joints`` (the actuated joint coordinates, one each)

    Notes
    -----
    F(q_r) = [T(q_r, 0) - T_d ; c(q_r, 0)] (B, n_task + n_c) (Eq. (10) or (57) with
    w = 0, and Eq. (24)); J = the rigid columns of the model's H (and of the body frame's
    angle row for phi, selection rows for the joints) and C.
    """

    def __init__(self, system, task: str = "end_effector"):
        self.system = system
        self.tree = _tree(system)
        self.loops = isinstance(system, ConstrainedSystem)
        self.n_c = system.n_c if self.loops else 0
        self.n_r, self.f = self.tree.n_r, self.tree.f
        self.task = task
        self.n_task = task_size(task, self.tree.m)
        if self.n_r != self.n_task + self.n_c:
            label = {"end_effector": "end-effector", "pose": "pose", "joints": "joint"}[task]
            raise ValueError(
                f"rigid inverse kinematics needs as many joint coordinates as equations: "
                f"{system.name!r} has n_r = {self.n_r} joint coordinates for "
                f"{self.n_task} {label} equations and {self.n_c} loop-closure equations")
        ee = self.tree.points["end_effector"]
        self._ee_body = ee.body
        self._points: list[MarkedPoint] = [ee] + (system.loop_points if self.loops else [])

    @property
    def what(self) -> str:
        """How errors name a point of the task's coordinates."""
        return _WHAT[self.task]

    def evaluate(self, q_r, qd_r=None):
        """The rigid kinematics at q_r (B, n_r) with rates qd_r (default 0).

        Returns
        -------
        r : (B, n_task) task coordinates (end-effector point (m), pose (m, m, rad) or
            actuated joint coordinates); c : (B, n_c) loop closures (Eq. (24), m)
        J : (B, n_task + n_c, n_r) [H_r ; C_r]
        a : (B, n_task + n_c) local accelerations, [rdd ; cdd] = J qdd_r + a
        """
        q_r = np.atleast_2d(np.asarray(q_r, float))
        q = np.zeros((q_r.shape[0], self.f))
        q[:, : self.n_r] = q_r
        qd = np.zeros_like(q)
        if qd_r is not None:
            qd[:, : self.n_r] = qd_r
        pks, frames = points_and_frames(self.tree, q, qd, self._points)
        ee, nr = pks[0], self.n_r
        if self.task == "end_effector":
            r, H, a_t = ee.r, ee.H[:, :, :nr], ee.a
        elif self.task == "pose":
            fr = frames[self._ee_body]
            r = np.concatenate([ee.r, fr.th[:, None]], axis=1)
            H = np.concatenate([ee.H, fr.Jth[:, None, :]], axis=1)[:, :, :nr]
            a_t = np.concatenate([ee.a, fr.ath[:, None]], axis=1)
        else:
            act = self.tree.actuated
            r = q_r[:, act]
            H = np.broadcast_to(np.eye(nr)[act], (q.shape[0], len(act), nr))
            a_t = np.zeros((q.shape[0], len(act)))
        if self.loops:
            ck = self.system.constraints_from(pks[1:])
            c, J = ck.c, np.concatenate([H, ck.C[:, :, :nr]], axis=1)
            a = np.concatenate([a_t, ck.local], axis=1)
        else:
            c, J, a = np.zeros((q.shape[0], 0)), np.array(H), a_t
        return r, c, J, a

    def residual(self, q_r, r):
        """F(q_r) (B, 2 + n_c) and J."""
        ree, c, J, _ = self.evaluate(q_r)
        return np.concatenate([ree - np.atleast_2d(r), c], axis=1), J

    def solve(self, r, guess, tol: float = NEWTON_TOL, max_iter: int = 30, t=None):
        """q_r with the rigid task coordinates at r and the loops closed: batched Newton on
        F(q_r) = 0 (Eq. (10) or (57) with w = 0, and Eq. (24)), each row its own point.

        Parameters
        ----------
        r : (B, n_task) or (n_task,) task coordinates (end-effector points, m)
        guess : (B, n_r) or (n_r,) starting q_r (it selects the branch)
        tol : largest |F| (m) accepted; max_iter : iterations before giving up
        t : optional times (B,) named in errors

        Returns
        -------
        q_r : (B, n_r), or (n_r,) for r of shape (n_task,)

        Raises
        ------
        WorkspaceError (a ValueError) naming the time (or the row) and the point where
        Newton does not converge or J is singular (condition number > 1e10).
        """
        single = np.ndim(r) == 1
        r = np.atleast_2d(np.asarray(r, float))
        B = r.shape[0]
        q = np.array(np.broadcast_to(np.asarray(guess, float), (B, self.n_r)))
        t = np.full(B, np.nan) if t is None else np.broadcast_to(np.asarray(t, float), (B,))
        act = np.arange(B)
        for it in range(max_iter + 1):
            F, J = self.residual(q[act], r[act])
            res = np.abs(F).max(axis=1)
            with np.errstate(all="ignore"):
                cond = np.linalg.cond(J)
            bad = ~(cond <= COND_MAX) | ~np.isfinite(res)
            if np.any(bad):
                k = int(np.argmax(bad))
                self._raise(t, r, act[k], q[act[k]], "the Jacobian of the task and "
                            f"loop equations is singular there (condition number "
                            f"{cond[k]:.3g} > {COND_MAX:.0e}): a singular pose or the edge of "
                            "the workspace")
            done = res <= tol
            if it == max_iter and not np.all(done):
                k = int(np.argmax(~done))
                self._raise(t, r, act[k], q[act[k]], f"Newton on the task and loop "
                            f"equations did not converge in {max_iter} iterations (residual "
                            f"{res[k]:.3g} m > {tol:.1g} m): out of reach, or no root near the "
                            "guess")
            # converged rows take one more step, from |F| <= tol to the rounding floor: the
            # Hermite interpolation of KinematicTrajectory differentiates the nodes twice
            q[act] -= np.linalg.solve(J, F[..., None])[..., 0]
            if np.all(done):
                return q[0] if single else q
            act = act[~done]
        raise AssertionError("unreachable")  # pragma: no cover

    def _raise(self, t, r, i, q_r, reason):
        where = f" (point {i} of the batch)" if np.isnan(t[i]) else ""
        conf = ", ".join(f"{v:.6g}" for v in q_r)
        raise WorkspaceError(t[i], r[i], f"{reason}; last iterate q_r = [{conf}]{where}",
                             self.what)

    def rates(self, q_r, rd, rdd):
        """qd_r, qdd_r (B, n_r) at consistent q_r (B, n_r) for the task velocity rd and
        acceleration rdd (B, n_task): J qd_r = [rd ; 0] and, with the local accelerations
        at (q_r, qd_r), J qdd_r = [rdd - a ; -c''] (Eq. (27))."""
        q_r = np.atleast_2d(np.asarray(q_r, float))
        _, _, J, _ = self.evaluate(q_r)  # at the solution (Newton's last J is one step off)
        rhs = np.zeros((q_r.shape[0], self.n_r))
        nt = self.n_task
        rhs[:, :nt] = rd
        qd = np.linalg.solve(J, rhs[..., None])[..., 0]
        _, _, _, a = self.evaluate(q_r, qd)
        rhs[:, :nt] = rdd
        qdd = np.linalg.solve(J, (rhs - a)[..., None])[..., 0]
        return qd, qdd

    def along(self, t, r, rd, rdd, q_start, tol: float = NEWTON_TOL, max_iter: int = 30,
              block: int = 64):
        """The rigid inverse kinematics along a path by continuation.

        t[0] is solved from ``q_start``; then blocks of up to ``block`` times together,
        each row from the Taylor prediction q + qd dt + qdd dt^2 / 2 of the last solution
        (with block = 1: the previous time's solution). A block that fails or jumps
        (> MAX_JUMP from the prediction) is retried an eighth as long, growing back by
        doubling; a single time that fails raises.

        Parameters
        ----------
        t : (T,) increasing times (s); r, rd, rdd : (T, n_task) the path and its rates
        q_start : (n_r,) or (f,) guess at t[0] (it selects the branch)
        tol, max_iter : as ``solve``; block : times solved together

        Returns
        -------
        q_r, qd_r, qdd_r : (T, n_r) each

        Raises
        ------
        WorkspaceError naming the first time and point out of reach (or singular, or
        where the solution jumps branch).
        """
        t = np.atleast_1d(np.asarray(t, float))
        r, rd, rdd = (np.atleast_2d(np.asarray(x, float)) for x in (r, rd, rdd))
        T = t.size
        q0 = np.asarray(q_start, float)[: self.n_r]
        Q, Qd, Qdd = (np.empty((T, self.n_r)) for _ in range(3))
        q = self.solve(r[:1], q0, tol, max_iter, t[:1])
        qd, qdd = self.rates(q, rd[:1], rdd[:1])
        Q[0], Qd[0], Qdd[0] = q[0], qd[0], qdd[0]
        i, size = 1, block
        while i < T:
            j = min(i + size, T)
            h = (t[i:j] - t[i - 1])[:, None]
            guess = Q[i - 1] + Qd[i - 1] * h + 0.5 * Qdd[i - 1] * h**2
            try:
                q = self.solve(r[i:j], guess, tol, max_iter, t[i:j])
                jump = np.abs(q - guess).max(axis=1)
                if np.any(jump > MAX_JUMP):
                    k = int(np.argmax(jump > MAX_JUMP))
                    self._raise(t[i:j], r[i:j], k, q[k], f"the solution jumped by "
                                f"{jump[k]:.3g} from the continuation's prediction (a change "
                                "of branch near a singular pose)")
            except WorkspaceError:
                if size == 1:
                    raise
                size = max(1, size // 8)
                continue
            Q[i:j] = q
            Qd[i:j], Qdd[i:j] = self.rates(q, rd[i:j], rdd[i:j])
            i, size = j, min(block, 2 * size)
        return Q, Qd, Qdd


#: steps of the homotopy from the zero configuration (start_configuration's last resort)
HOMOTOPY_STEPS = 16


def _homotopy(kin: RigidKinematics, point, t: float, q0) -> np.ndarray:
    """q_r at ``point`` continued from q0: the targets T(q0) + s (point - T(q0)) for s
    from 0 to 1, each solved from the last (a step that fails is halved, down to 1/1024)."""
    q = np.array(q0, float)
    T0 = kin.evaluate(q)[0][0]
    s, step = 0.0, 1.0 / HOMOTOPY_STEPS
    while s < 1.0:
        nxt = min(1.0, s + step)
        try:
            q = kin.solve(T0 + nxt * (point - T0), q, t=[t])
        except WorkspaceError:
            if step < 1.0 / 1024:
                raise
            step /= 2
            continue
        s = nxt
    return q


def start_configuration(spec_or_system, point, guess=None, t: float = 0.0,
                        task: str = "end_effector") -> np.ndarray:
    """The rigid configuration q (f,) (q_e = 0) with the task coordinates at ``point``
    and the loops closed (Eq. (24)), by RigidKinematics.solve.

    Parameters
    ----------
    spec_or_system : a ManipulatorSpec (built here) or its built system
    point : (n_task,) task coordinates: the end-effector point (m), the pose (x, y, phi)
        or the actuated joint coordinates
    guess : (n_r,) starting q_r (it selects the branch); default a closed form where the
        topology has one (end-effector task), with the model's stations: two revolute arms
        in series, Eq. (10) (two_link_ik, 0 < y2 < pi; l1 = joint 2's station, l2 = the
        end-effector's); two cars with an arm each and one loop, long_arm_ik
        (cos alpha > 0) and rigid_closure (beta in 90-180 deg); else q_r = 0 (the spec's
        joint angles); where Newton from the guess or q_r = 0 fails, the homotopy from
        there to the point (the branch reached continuously from that configuration)
    t : the time named in errors
    task : ``end_effector``, ``pose`` or ``joints`` (RigidKinematics)

    Raises
    ------
    WorkspaceError where the point is out of reach or Newton does not converge.
    """
    system = spec_or_system.build() if hasattr(spec_or_system, "build") else spec_or_system
    kin = RigidKinematics(system, task)
    point = np.asarray(point, float)
    if np.shape(point) != (kin.n_task,):
        raise ValueError(f"the task {task!r} has {kin.n_task} coordinates, not "
                         f"{np.size(point)}")
    homotopy = guess is not None
    if guess is None:
        guess = _closed_form_guess(system, point, t, task)
    if guess is None:
        guess, homotopy = np.zeros(kin.n_r), True
    guess = np.asarray(guess, float)[: kin.n_r]
    q = np.zeros(kin.f)
    try:
        q[: kin.n_r] = kin.solve(point, guess, t=[t])
    except WorkspaceError as direct:
        if not homotopy:
            raise
        try:
            q[: kin.n_r] = _homotopy(kin, point, t, guess)
        except WorkspaceError:
            raise direct from None  # it names the point asked for
    return q
