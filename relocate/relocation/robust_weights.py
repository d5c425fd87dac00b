"""The robust criterion (issue 16) for the weights w of the parallel manipulator's output
Eq. (57): a candidate is scored by how its nominal feedforward does on an ensemble of
varied machines, each a machine with a kinematic loop driven by that feedforward and the
car PID.

Step 1: the servo-constraint zero dynamics' largest real part at the rest configurations
(relocate.relocation.weights, Eq. (19)) <= -``margin``; and step 2 of the nominal
criterion (forward integration of Eq. (54), the compiled engine) must finish.
Step 2: for every such candidate the compiled engine integrates Eq. (54) once more and
records its internal states on the feedforward grid (FEEDFORWARD_DT, the grid of
``LoopPlant.invert``); the inverse model evaluated there gives u_d(t) and the car
references (relocate.simulation.loops.Feedforward), and every ensemble member is simulated
under them with the car PID (relocate.simulation.loops.simulate_parallel, formulation
``partitioning``, Radau at SIM_RTOL). The cost is the worst (or mean) max e_abs over the
members.

Loops are simulated one member after another (about 10 s each): the batched ensemble of
relocate.simulation.ensemble covers trees only. A swarm spreads the candidates over its
joblib workers (the objective pickles as data, like WeightsObjective).
"""

from __future__ import annotations

import json

import numpy as np

from ..inversion.minimal import parallel_minimal
from ..simulation.loops import SIM_RTOL, CarPID, Feedforward, simulate_parallel
from ..systems.variation import check_name, vary_many
from .criterion import DEFAULT_COST, Criterion
from .robust import AGGREGATES, ensemble_members
from .weights import ServoFamily, WeightsObjective

__all__ = ["RobustWeightsObjective", "FEEDFORWARD_DT"]

#: grid of the recorded feedforward (s): LoopPlant.invert's (relocate.plant.loops)
FEEDFORWARD_DT = 2.5e-4

_WORKER_CACHE: dict = {}


class RobustWeightsObjective(WeightsObjective):
    """The robust criterion of weight vectors (P, n_w) of Eq. (57).

    Parameters
    ----------
    spec : ManipulatorSpec of the parallel manipulator
    lower, upper : bounds of every weight (as WeightsObjective)
    ranges : name -> relative half width (relocate.systems.variation names)
    ensemble, seed : members (relocate.relocation.robust.ensemble_members)
    aggregate : ``worst`` or ``mean`` over the members
    margin : sigma >= 0, step 1 requires Re <= -sigma
    frame : frame of the weights (``secant``, the paper's)
    sim_rtol : the members' simulations (Radau; absolute tolerance SIM_ATOL)
    """

    parameters_kind = "weights"
    #: its cost is the members' simulated errors, not the engine's f: no cutoff applies,
    #: and the simulations are array code (particle_swarm's defaults as before)
    bounded_evaluation = False
    compiled_engine = False

    def __init__(self, spec, lower=-1.0, upper=1.0, ranges: dict | None = None, *,
                 ensemble: int | None = None, seed: int = 0, aggregate: str = "worst",
                 margin: float = 0.0, frame: str = "secant", sim_rtol: float = SIM_RTOL):
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {AGGREGATES}, not {aggregate!r}")
        if not (np.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be >= 0 (1/s), not {margin}")
        ranges = dict(ranges or {})
        for name in ranges:
            check_name(spec, name)
        super().__init__(spec, lower, upper, frame=frame)
        self.members = ensemble_members(ranges, ensemble, seed)
        systems = [vary_many(spec, m).build() for m in self.members[1:]]
        self.member_systems = [self.system, *systems]
        self.minimals = [parallel_minimal(s) for s in self.member_systems]
        self.family = ServoFamily(self.system, self.trajectory, frame)
        self.robust = {"ranges": ranges, "ensemble": len(self.members), "seed": seed,
                       "aggregate": aggregate, "margin": float(margin),
                       "feedback": "car PID (relocate.simulation.loops.CarPID)",
                       "sim_rtol": float(sim_rtol), "members": self.members}
        self.sim_rtol = float(sim_rtol)

    def __getstate__(self):
        return {"spec": self.spec.model_dump(mode="json"), "lower": self.lower.tolist(),
                "upper": self.upper.tolist(), "frame": self.frame,
                "robust": {k: v for k, v in self.robust.items()
                           if k not in ("members", "feedback")}}

    def __setstate__(self, state):
        key = json.dumps(state, sort_keys=True)
        cached = _WORKER_CACHE.get(key)
        if cached is None:
            from ..systems import ManipulatorSpec

            r = dict(state["robust"])
            cached = RobustWeightsObjective(
                ManipulatorSpec.model_validate(state["spec"]), state["lower"],
                state["upper"], r.pop("ranges"), **r, frame=state["frame"])
            _WORKER_CACHE.clear()
            _WORKER_CACHE[key] = cached
        self.__dict__.update(cached.__dict__)

    def feedforward(self, w) -> tuple[Feedforward, np.ndarray, np.ndarray] | None:
        """The nominal inverse model's feedforward of one weight vector and its initial
        state ``(ff, q0, qd0)``, from the compiled engine's states on the FEEDFORWARD_DT
        grid (at rest before the motion starts); None if the integration does not
        finish."""
        from ..inversion.servo_compiled import integrate_weights

        s, traj = self.settings, self.trajectory
        w = np.asarray(w, float)[None]
        st, _, _, _, _, xrec = integrate_weights(
            self.family.base, w, grid_dt=FEEDFORWARD_DT, rtol=s["rtol"], atol=s["atol"],
            max_steps=s["max_steps"], bound=s["bound"], record=True)
        x = xrec[0]
        if st[0] != 0 or not np.all(np.isfinite(x)):
            return None
        t0, T = float(traj.t0), float(traj.horizon)
        n_pre = int(round(t0 / FEEDFORWARD_DT))
        tg = np.concatenate([np.linspace(0.0, t0, n_pre + 1)[:-1], t0 + FEEDFORWARD_DT
                             * np.arange(x.shape[0])])
        tg[-1] = min(tg[-1], T)
        X = np.concatenate([np.zeros((n_pre, x.shape[1])), x])
        inv = self.family.inverse(w[0])
        state = inv.evaluate(tg, X)
        ff = Feedforward(tg, state.u, state.q[:, [0, 1]], state.qd[:, [0, 1]])
        return ff, state.q[0], state.qd[0]

    def member_errors(self, w) -> np.ndarray:
        """max e_abs (m) of every member under the nominal feedforward of ``w`` with the
        car PID, NaN where a simulation fails (all NaN if the inverse model does not
        finish)."""
        K = len(self.members)
        got = self.feedforward(w)
        if got is None:
            return np.full(K, np.nan)
        ff, q0, qd0 = got
        traj = self.trajectory
        t_eval = np.linspace(0.0, float(traj.horizon), int(round(float(traj.horizon)
                                                                / 1e-3)) + 1)
        e = np.full(K, np.nan)
        for k, (system, mc) in enumerate(zip(self.member_systems, self.minimals,
                                             strict=True)):
            sim = simulate_parallel(system, ff, q0, qd0, t_eval, gains=CarPID(),
                                    trajectory=traj, rtol=self.sim_rtol, minimal=mc)
            if sim.ok:
                e[k] = sim.max_e_abs
        return e

    def evaluate(self, w) -> Criterion:
        """The robust criterion of weight vectors (P, n_w); ``extra``: ``nominal`` (P,)
        the nominal member's error, ``members`` (P, K) (NaN where not run),
        ``criterion`` (P,) the nominal criterion f(w) of the inverse model itself."""
        W = np.atleast_2d(np.asarray(w, float))
        crit = super().evaluate(W)
        P, K = W.shape[0], len(self.members)
        reason = crit.reason.astype(object)
        reason[(reason == "ok") & (crit.margin > -self.robust["margin"])] = \
            "unstable_zero_dynamics"
        cost = np.full(P, DEFAULT_COST)
        members = np.full((P, K), np.nan)
        for p in np.flatnonzero(reason == "ok"):
            e = self.member_errors(W[p])
            members[p] = e
            if not np.all(np.isfinite(e)):
                reason[p] = "diverged"
                continue
            cost[p] = e.max() if self.robust["aggregate"] == "worst" else e.mean()
        return Criterion(cost, reason.astype(str), crit.margin, crit.eigenvalues,
                         crit.t_blowup, crit.nfev,
                         extra={"nominal": members[:, 0], "members": members,
                                "criterion": crit.cost})

    def __call__(self, w) -> Criterion:
        """The criterion of weight vectors (P, n_w) (the evaluator of particle_swarm)."""
        return self.evaluate(w)
