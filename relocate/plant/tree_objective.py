"""The two-step criterion of Sec. 3.2 for a tree whose machine or task the compiled
engine of relocate.relocation.criterion does not describe: in-plane gravity (the internal
dynamics start from the static equilibrium with the beams deflected, which depends on
Gamma) and the pose task (the error has an orientation part).

Step 1 (Eq. (19)) is relocate.zero_dynamics.batch_margins, which linearizes about the
deflected rest states under gravity (relocate.inversion.equilibrium). Step 2 (Eq. (20),
(21)) is the tested array reference path of the criterion, relocate.integrate.
integrate_batch over the inverse model Eq. (8), (9) (the same Dormand-Prince 5(4), step
control, divergence bound and step budget), from each candidate's rest state at the
trajectory's t0 instead of q_e = 0, with the task's error e(t) (task_error):

- ``end_effector`` and ``joints``: e = |r_d - r_ef(q)| (m), the end-effector's distance
  from the rigid machine's along the desired motion (for the joints task: from where the
  desired joint motion puts a rigid machine's end-effector);
- ``pose``: e = sqrt(|r_d - r_ef|^2 + (l (phi_d - phi))^2) (m), the orientation error
  weighed by the end-effector body's length l from its joint to the end-effector (the
  displacement it causes there).

Without gravity and for the end-effector or joints task the plant uses the compiled
SerialObjective instead (same criterion, same steps).
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..integrate import integrate_batch
from ..inversion.classical import DIVERGENCE_BOUND
from ..inversion.equilibrium import static_deflection
from ..inversion.normal_form import DECOUPLING_RCOND, check_gamma, decoupling_matrix, inverse_model
from ..kinematics import KinematicTrajectory
from ..outputs import pose_of, task_gamma, task_mask
from ..relocation.criterion import (
    ATOL,
    DEFAULT_COST,
    GRID_DT,
    MAX_STEPS,
    RTOL,
    Criterion,
    GammaParameterization,
)
from ..zero_dynamics import batch_margins

__all__ = ["TreeObjective", "evaluate_task_gammas", "TaskError", "pose_length"]


def pose_length(system) -> float:
    """The length l (m) that weighs the pose task's orientation error: the distance of
    the end-effector point from its body's joint."""
    ee = system.points["end_effector"]
    return float(math.hypot(ee.x, ee.y))


class TaskError:
    """e(t) of a task on a grid of times: ``targets`` the desired end-effector (and for
    the pose task its angle) at the grid points, ``__call__(k, q)`` the error (n,) of the
    states q (n, f) at the grid indices k."""

    def __init__(self, system, trajectory, task: str, t):
        self.system, self.task = system, task
        if task == "pose":
            self.target = trajectory.pose(t)
            self.length = pose_length(system)
        else:
            self.target = trajectory.end_effector(t)

    def __call__(self, k, q):
        if self.task != "pose":
            return np.linalg.norm(self.target[k] - self.system.point_position(q), axis=1)
        d = self.target[k] - pose_of(self.system, q)
        return np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (self.length * d[:, 2]) ** 2)


def _rest_states(system, G, y0):
    """q_e of the rest state (P, n_e) per candidate, NaN rows where none is found."""
    try:
        return static_deflection(system, G, y0)
    except ValueError:
        out = np.full((G.shape[0], system.n_e), np.nan)
        for i in range(G.shape[0]):
            try:
                out[i] = static_deflection(system, G[i], y0)
            except ValueError:
                pass
        return out


def evaluate_task_gammas(system, trajectory, Gammas, task: str = "end_effector", *,
                         rtol: float = RTOL, atol: float = ATOL, grid_dt: float = GRID_DT,
                         max_steps: int = MAX_STEPS, default: float = DEFAULT_COST,
                         bound: float = DIVERGENCE_BOUND) -> Criterion:
    """The two-step criterion for candidate Gammas (P, m, f_e) of a tree with the task's
    error, from each candidate's rest state (module docstring): step 1 Eq. (19), step 2
    f(p) = max e(t) of Eq. (20), (21). Reasons as relocate.relocation.criterion."""
    G = check_gamma(system, Gammas)
    G = G[None] if G.ndim == 2 else G
    P, n_e = G.shape[0], system.n_e
    outputs = np.stack([trajectory.rest("start"), trajectory.rest("end")])
    margin, ev = batch_margins(system, G, outputs)
    # singular decoupling at each candidate's rest state, checked before the eigenvalues,
    # which are not defined there (as relocate.relocation.criterion.evaluate_gammas)
    qe0 = _rest_states(system, G, outputs[0])
    lost = ~np.all(np.isfinite(qe0), axis=1)
    qe0[lost] = 0.0
    q0 = np.concatenate([outputs[0] - np.einsum("pij,pj->pi", G, qe0), qe0], axis=1)
    with np.errstate(all="ignore"):
        rc = 1.0 / np.linalg.cond(decoupling_matrix(system, G, q0))
    singular = ~(rc > DECOUPLING_RCOND)
    reason = np.where(margin < 0, "ok", "unstable_zero_dynamics").astype(object)
    reason[singular] = "singular_decoupling"
    cost, t_blowup = np.full(P, default), np.full(P, np.nan)
    feas = np.flatnonzero(reason == "ok")
    nfev = 0
    if feas.size:
        t0, t1 = trajectory.t0, trajectory.horizon
        n_grid = int(round((t1 - t0) / grid_dt))
        tg = t0 + grid_dt * np.arange(n_grid + 1)
        yg = trajectory(tg)[0]
        error = TaskError(system, trajectory, task, tg)
        Gf, qe0, lost = G[feas], qe0[feas], lost[feas]
        emax = np.zeros(feas.size)
        run = np.flatnonzero(~lost)

        def rhs(t, x, idx):
            y, yd, ydd = trajectory(t)
            qedd, *_ = inverse_model(system, Gf[run[idx]], y, yd, ydd, x[:, :n_e],
                                     x[:, n_e:], check="mask")
            return np.concatenate([x[:, n_e:], qedd], axis=1)

        def observer(k, x, idx):
            qe = x[:, :n_e]
            q = np.concatenate([yg[k] - np.einsum("bij,bj->bi", Gf[run[idx]], qe), qe], 1)
            np.maximum.at(emax, run[idx], error(k, q))

        def stop(x, idx):
            return np.max(np.abs(x[:, :n_e]), axis=1) > bound

        st, tb = np.full(feas.size, -1), np.full(feas.size, np.nan)
        if run.size:
            x0 = np.concatenate([qe0[run], np.zeros((run.size, n_e))], axis=1)
            res = integrate_batch(rhs, x0, t0, t1, grid_dt=grid_dt, observer=observer,
                                  stop=stop, rtol=rtol, atol=atol, max_steps=max_steps)
            nfev, st[run], tb[run] = res.nfev, res.status, res.t_stop
        r = np.where(lost | (st == 1) | (st == 3), "diverged",
                     np.where(st == 0, "ok", "step_limit"))
        reason[feas] = r
        cost[feas[r == "ok"]] = emax[r == "ok"]
        t_blowup[feas] = np.where(np.isin(st, (1, 3)), tb, np.nan)
    return Criterion(cost, reason.astype(str), margin, ev, t_blowup, nfev)


_WORKER_CACHE: dict = {}


class TreeObjective:
    """f(p) for the linearly combined output of a tree with its task, on the array
    reference path (module docstring); the interface of
    relocate.relocation.criterion.SerialObjective (``evaluate``, ``__call__``,
    ``bounds``, ``geometric``, ``parameterization``, ``settings``, pickled as data).

    Parameters
    ----------
    spec : ManipulatorSpec (the machine, its task and its trajectory)
    parameterization : GammaParameterization (default: the task's geometric Gamma's
        non-zero entries, +/- 20 %)
    rtol, atol, grid_dt, max_steps, bound : step 2's settings (the criterion's defaults)
    system, trajectory : the spec's built system and test trajectory, when the caller has
        them (a plant); default: built from ``spec`` (a worker process unpickling it)
    """

    def __init__(self, spec, parameterization: GammaParameterization | None = None, *,
                 rtol: float = RTOL, atol: float = ATOL, grid_dt: float = GRID_DT,
                 max_steps: int = MAX_STEPS, bound: float = DIVERGENCE_BOUND,
                 system=None, trajectory=None):
        self.spec = spec
        self.system = spec.build() if system is None else system
        self.trajectory = (KinematicTrajectory.from_spec(spec, self.system)
                           if trajectory is None else trajectory)
        self.task = spec.task
        q0 = self.trajectory.configuration(np.array([0.0]))[0]
        self.geometric = task_gamma(self.system, self.task, q0)
        self.parameterization = parameterization or GammaParameterization.relative(
            self.geometric, task_mask(self.system, self.task, q0), 0.2)
        self.settings = dict(rtol=rtol, atol=atol, grid_dt=grid_dt, max_steps=max_steps,
                             bound=bound)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.parameterization.lower, self.parameterization.upper

    def __getstate__(self):
        return {"spec": self.spec.model_dump(mode="json"),
                "param": self.parameterization.to_data(), "settings": self.settings}

    def __setstate__(self, state):
        key = json.dumps(state, sort_keys=True)
        cached = _WORKER_CACHE.get(key)
        if cached is None:
            from ..systems import ManipulatorSpec

            cached = TreeObjective(ManipulatorSpec.model_validate(state["spec"]),
                                   GammaParameterization.from_data(state["param"]),
                                   **state["settings"])
            _WORKER_CACHE.clear()
            _WORKER_CACHE[key] = cached
        self.__dict__.update(cached.__dict__)

    def evaluate(self, p) -> Criterion:
        """The criterion with reasons for design vectors p (P, d)."""
        return evaluate_task_gammas(self.system, self.trajectory,
                                    self.parameterization.gammas(p), self.task,
                                    **self.settings)

    def __call__(self, p) -> Criterion:
        return self.evaluate(p)
