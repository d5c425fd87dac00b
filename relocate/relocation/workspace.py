"""The two-step criterion over a set of motions (a workspace): one output for all of
them (docs/workspace.md).

For every candidate and every motion k, step 1 (Eq. (19)) checks the zero dynamics at
the motion's start and end rest configurations (for a tree also at STEP1_NODES
configurations along it, frozen at rest there, and for a random set a grid over its
box, in one batched call before any integration), and step 2 (Eq. (20), (21)) integrates
the motion's internal dynamics and takes f_k(p) = max_t e_k(t), by the single-motion
criterion of the plant (relocate.relocation.criterion.evaluate_gammas, compiled; the
array path relocate.plant.tree_objective.evaluate_task_gammas under gravity or for the
pose task; relocate.relocation.weights.evaluate_weights for a machine with loops). The
candidate's f is the worst f_k (default) or their mean; a candidate that fails on any
motion (unstable zero dynamics, divergence) gets DEFAULT_COST with that motion's reason.

Where the plant's compiled engine applies to every motion (a tree without gravity and
the position task, or the parallel machine's weights on lines), the motions of one
candidate run in the same compiled loop as the candidates
(relocate.relocation.workspace_compiled: members over (candidate, motion) pairs, a
candidate stopped at its first failure). Elsewhere, and as the reference (``engine=
"sequential"``), the motions run one after another, each one batched call of the
single-motion criterion with all the candidates still feasible; both give the same
values to the bit (tests/test_workspace.py).
"""

from __future__ import annotations

import json

import numpy as np

from ..plant.tree_objective import evaluate_task_gammas
from ..systems.motions import MotionSet, with_trajectory
from ..zero_dynamics import batch_margins
from .criterion import (
    DEFAULT_COST,
    Criterion,
    GammaParameterization,
    evaluate_gammas,
    step2_cutoff,
)
from .weights import evaluate_weights
from .workspace_compiled import MotionProblems

__all__ = ["WorkspaceObjective", "workspace_objective", "STEP1_NODES", "BOX_GRID"]

_WORKER_CACHE: dict = {}

#: configurations of step 1 along each motion of a tree (t0 to tf, evenly; its start
#: and end among them): the zero dynamics frozen at rest there, Eq. (19)
STEP1_NODES = 9
#: points per side of the grid over a random set's box that step 1 checks too
BOX_GRID = 5


class WorkspaceObjective:
    """f(p) over the motions of ``motions`` (a MotionSet or its dict) for the design
    space of ``base`` (the plant's single-motion objective: SerialObjective,
    TreeObjective or WeightsObjective), aggregated by ``motions.aggregate``.

    The interface of the single-motion objectives (``evaluate``, ``__call__``,
    ``bounds``, ``settings``, ``parameterization`` and ``geometric`` or ``lower``,
    ``upper`` and ``frame``), pickled as data and rebuilt once per worker process.
    ``outputs(X)`` evaluates given Gammas (P, m, f_e) or weights (P, n_w) on every motion
    without the early stop (held-out evaluation).
    """

    def __init__(self, spec, motions, base, engine: str = "compiled"):
        if engine not in ("compiled", "sequential"):
            raise ValueError(f"engine must be 'compiled' or 'sequential', not {engine!r}")
        self.spec = spec
        self.engine = engine
        self.motion_set = motions if isinstance(motions, MotionSet) else \
            MotionSet.model_validate(motions)
        self.aggregate = self.motion_set.aggregate
        self.kind = "weights" if hasattr(base, "frame") else "gamma"
        self.settings = dict(base.settings)
        self.system = base.system
        if self.kind == "gamma":
            self.parameterization = base.parameterization
            self.geometric = base.geometric
            self.task = getattr(base, "task", None)
            self.compiled = type(base).__name__ == "SerialObjective"
        else:
            self.lower, self.upper, self.frame = base.lower, base.upper, base.frame
        self.trajectories = []
        for k, m in enumerate(self.motion_set.trajectories()):
            try:
                self.trajectories.append(self._trajectory(m))
            except ValueError as exc:  # outside the workspace: which motion, when, where
                raise ValueError(f"motion {k + 1} of {len(self.motion_set)}: {exc}") \
                    from None
        self._step1()

    def _step1(self):
        """The rest outputs of step 1 for a tree: STEP1_NODES along every motion, its
        start and end among them, and for random motions the BOX_GRID x BOX_GRID points
        of their box (the region itself, by the rigid inverse kinematics from the first
        motion's start: its branch)."""
        if self.kind != "gamma":
            return
        outputs = [tr(np.linspace(tr.t0, tr.tf, STEP1_NODES))[0] for tr in self.trajectories]
        rnd = self.motion_set.random
        if rnd is not None and len(rnd.box[0]) == 2:
            from ..kinematics import start_configuration

            tr0 = self.trajectories[0]
            guess = tr0.configuration(np.array([tr0.t0]))[0][:self.system.n_r]
            (x0, y0), (x1, y1) = rnd.box
            for x in np.linspace(x0, x1, BOX_GRID):
                for y in np.linspace(y0, y1, BOX_GRID):
                    q = start_configuration(self.system, np.array([x, y]), guess,
                                            task=self.spec.task)
                    outputs.append(q[None, list(tr0.coordinates)])
        self.step1_outputs = np.concatenate(outputs)

    def _trajectory(self, motion):
        from ..kinematics import KinematicTrajectory, desired_trajectories

        spec = with_trajectory(self.spec, motion)
        if self.kind == "weights":
            return desired_trajectories(spec, self.system)[1]
        return KinematicTrajectory.from_spec(spec, self.system)

    @property
    def bounds(self):
        if self.kind == "gamma":
            return self.parameterization.lower, self.parameterization.upper
        return self.lower, self.upper

    def __len__(self) -> int:
        return len(self.trajectories)

    # ------------------------------------------------------------ pickled as data
    def __getstate__(self):
        base = ({"param": self.parameterization.to_data(), "compiled": self.compiled}
                if self.kind == "gamma" else
                {"lower": self.lower.tolist(), "upper": self.upper.tolist(),
                 "frame": self.frame})
        return {"spec": self.spec.model_dump(mode="json"),
                "motions": self.motion_set.model_dump(mode="json"), "kind": self.kind,
                "base": base, "settings": self.settings, "engine": self.engine}

    def __setstate__(self, state):
        key = json.dumps(state, sort_keys=True)
        cached = _WORKER_CACHE.get(key)
        if cached is None:
            cached = _rebuild(state)
            _WORKER_CACHE.clear()
            _WORKER_CACHE[key] = cached
        self.__dict__.update(cached.__dict__)

    # ------------------------------------------------------------------ criterion
    def _one(self, k, X) -> Criterion:
        """The single-motion criterion of motion k for Gammas or weights X."""
        tr = self.trajectories[k]
        if self.kind == "weights":
            return evaluate_weights(self.system, tr, X, frame=self.frame, **self.settings)
        if self.compiled:
            return evaluate_gammas(self.system, tr, X, **self.settings)
        return evaluate_task_gammas(self.system, tr, X, self.task, **self.settings)

    def _designs(self, p):
        p = np.atleast_2d(np.asarray(p, float))
        return self.parameterization.gammas(p) if self.kind == "gamma" else p

    def outputs(self, X, stop_early: bool = False, cutoff=None):
        """Per motion: ``(cost, reason, margin)`` each (P, K) for the designs X (Gammas
        (P, m, f_e) or weights (P, n_w)); with ``stop_early`` a design is not evaluated
        on the motions after its first failure (NaN cost, reason ``skipped``).
        ``cutoff`` (P,), the compiled loop only: a design whose running max e on a motion
        reaches it stops there (``bounded``)."""
        X = np.asarray(X, float)
        X = X[None] if X.ndim == (2 if self.kind == "gamma" else 1) else X
        P, K = X.shape[0], len(self.trajectories)
        joint = self._compiled_motions(X)
        if joint is not None and not (self.kind == "gamma" and stop_early):
            return joint.outputs(X, stop_early, cutoff)
        cost = np.full((P, K), np.nan)
        reason = np.full((P, K), "skipped", dtype=object)
        margin = np.full((P, K), np.nan)
        alive = np.arange(P)
        if self.kind == "gamma" and stop_early:
            m_all, _ = batch_margins(self.system, X, self.step1_outputs)
            reason[m_all >= 0, 0] = "unstable_zero_dynamics"
            margin[:, 0] = np.where(m_all >= 0, m_all, np.nan)
            alive = np.flatnonzero(m_all < 0)
            if joint is not None:
                cut = None if cutoff is None else np.asarray(cutoff, float)[alive]
                if alive.size:
                    cost[alive], reason[alive], margin[alive] = joint.outputs(X[alive], True,
                                                                              cut)
                return cost, reason.astype(str), margin
        for k in range(K):
            if not alive.size:
                break
            c = self._one(k, X[alive])
            cost[alive, k], reason[alive, k], margin[alive, k] = c.cost, c.reason, c.margin
            if stop_early:
                alive = alive[c.reason == "ok"]
        return cost, reason.astype(str), margin

    def _compiled_motions(self, X):
        """The motions' compiled problems (MotionProblems, built once) when the engine
        is ``compiled`` and applies to every motion and to the designs X, else None."""
        if self.engine != "compiled":
            return None
        joint = self.__dict__.get("_joint")
        if joint is None:
            joint = self.__dict__["_joint"] = MotionProblems(self)
        if not joint.applies:
            return None
        if self.kind == "weights" and not (X.shape[1] == joint.n_weights
                                           and np.all(np.isfinite(X))):
            return None  # the single-motion criterion says what is wrong
        return joint

    @property
    def compiled_engine(self) -> bool:
        """Whether the motions run in the compiled (GIL-free) loop: particle_swarm then
        defaults to two threads (relocate.relocation.workers.default_parallel)."""
        return self._compiled_motions(self._designs(self.bounds[0][None])) is not None

    @property
    def bounded_evaluation(self) -> bool:
        """Whether particle_swarm may pass each particle's personal best as ``cutoff``:
        for the worst case in the compiled loop (a candidate's f is at least its running
        max e on any motion, so one stopped there cannot become that particle's best)."""
        return self.aggregate == "worst" and self.compiled_engine

    def evaluate(self, p, cutoff=None) -> Criterion:
        """The aggregated criterion for design vectors p (P, d); ``cutoff`` (P,) as
        relocate.relocation.criterion.evaluate_gammas (for the worst case in the
        compiled loop only; ignored otherwise): a candidate stopped there is
        ``bounded``, its cost the running max reached, a lower bound of its f."""
        X = self._designs(p)
        cut = step2_cutoff(cutoff, DEFAULT_COST) if self.bounded_evaluation else None
        cost, reason, margin = self.outputs(X, stop_early=True, cutoff=cut)
        ok = np.all(reason == "ok", axis=1)
        agg = np.max(cost, axis=1) if self.aggregate == "worst" else np.mean(cost, axis=1)
        first_bad = np.argmax(reason != "ok", axis=1)
        why = np.where(ok, "ok", reason[np.arange(len(ok)), first_bad])
        reached = np.max(np.where(np.isnan(cost), -np.inf, cost), axis=1)
        out = np.where(ok, agg, np.where(why == "bounded", reached, DEFAULT_COST))
        m = np.max(np.where(np.isnan(margin), -np.inf, margin), axis=1)
        # the eigenvalues stay with the single-motion criteria (the swarm reads cost
        # and reason); the plant's optimum_fields gives the best output's
        return Criterion(out, why.astype(str), m, np.zeros((len(ok), 1, 1), complex),
                         np.full(len(ok), np.nan), 0)

    def __call__(self, p, cutoff=None) -> Criterion:
        return self.evaluate(p, cutoff)

    def result_fields(self, p, rigid=None) -> dict:
        """The ``motions`` entry of an optimisation's result for the best design ``p``:
        count, aggregate, f and reason per motion (m), worst, mean and median."""
        cost, reason, margin = self.outputs(self._designs(p))
        f = cost[0]
        good = reason[0] == "ok"
        return {"count": len(self), "aggregate": self.aggregate,
                "f_m": [float(x) if g else None for x, g in zip(f, good, strict=True)],
                "reasons": reason[0].tolist(), "margins": margin[0].tolist(),
                "worst_m": float(np.max(f)) if good.all() else None,
                "mean_m": float(np.mean(f)) if good.all() else None,
                "median_m": float(np.median(f)) if good.all() else None}


def _rebuild(state) -> WorkspaceObjective:
    """A WorkspaceObjective from its pickled data (its model built once per process)."""
    from ..systems import ManipulatorSpec

    spec = ManipulatorSpec.model_validate(state["spec"])
    b = state["base"]
    obj = WorkspaceObjective.__new__(WorkspaceObjective)
    obj.__dict__.update(spec=spec, motion_set=MotionSet.model_validate(state["motions"]),
                        kind=state["kind"], settings=dict(state["settings"]),
                        system=spec.build(), engine=state.get("engine", "compiled"))
    obj.aggregate = obj.motion_set.aggregate
    if obj.kind == "gamma":
        param = GammaParameterization.from_data(b["param"])
        obj.__dict__.update(parameterization=param, geometric=param.base, task=spec.task,
                            compiled=b["compiled"])
    else:
        obj.__dict__.update(lower=np.asarray(b["lower"], float),
                            upper=np.asarray(b["upper"], float), frame=b["frame"])
    obj.trajectories = [obj._trajectory(m) for m in obj.motion_set.trajectories()]
    obj._step1()
    return obj


def workspace_objective(plant, objective, motions) -> WorkspaceObjective:
    """The plant's single-motion ``objective`` (Plant.objective) over ``motions``."""
    return WorkspaceObjective(plant.spec, motions, objective)
