"""A robust criterion for the swarm (issue 16): an output is scored by how its nominal
feedforward does on an ensemble of varied machines, not on the nominal model alone.

Step 1: the zero dynamics' eigenvalues at the rest configurations (Eq. (19)) must have
largest real part <= -``margin`` (``margin`` = 0: the paper's step 1, any Re < 0).
Step 2: the inverse model of every feasible candidate is computed on the nominal model
(classical inversion, Eq. (9), the internal dynamics of the whole swarm integrated
together as in relocate.relocation.criterion), and its feedforward u_d drives each
ensemble member, the full model Eq. (1) with the joint PID (relocate.simulation.ensemble:
swarm x members rows in one batch). The cost is the worst (or mean) end-effector error
max_t |r_d - r_sim| over the members; the nominal model's error is reported beside it.

The ensemble: ``ranges`` name -> relative half width (``{"payload": 0.2}``: factors
0.8 .. 1.2; names of relocate.systems.variation). With n ranges, ``ensemble`` = 2^n + 1
(the default) takes the corners and the centre; any other K the centre and K - 1 points
of a Latin hypercube seeded by ``seed``. The centre (the nominal model) is always member
0.
"""

from __future__ import annotations

import itertools
import json

import numpy as np

from ..integrate import integrate_batch
from ..inversion.classical import DIVERGENCE_BOUND
from ..inversion.normal_form import DECOUPLING_RCOND, decoupling_matrix, inverse_model
from ..outputs import geometric_gamma
from ..simulation.ensemble import Feedforwards, simulate_rows
from ..simulation.tree import PID_BANDWIDTH_HZ
from ..systems.variation import check_name, vary_many
from ..zero_dynamics import batch_margins
from .criterion import ATOL, DEFAULT_COST, GRID_DT, MAX_STEPS, RTOL, Criterion

__all__ = ["RobustObjective", "ensemble_members", "AGGREGATES"]

AGGREGATES = ("worst", "mean")


def ensemble_members(ranges: dict, ensemble: int | None = None, seed: int = 0) -> list[dict]:
    """The members (name -> factor) of ``ranges`` (name -> relative half width in
    (0, 1)): the centre first, then the 2^n corners, or with another ``ensemble`` K,
    K - 1 points of a Latin hypercube (``seed``). ValueError for a bad width or K."""
    names = list(ranges)
    if not names:
        raise ValueError("robust: give at least one range, e.g. payload=0.2")
    for n, w in ranges.items():
        if not (np.isfinite(w) and 0 < w < 1):
            raise ValueError(f"robust: the half width of {n!r} must be in (0, 1), not {w}")
    corners = 2 ** len(names) + 1
    K = corners if ensemble is None else int(ensemble)
    if K < 2:
        raise ValueError("ensemble must be at least 2 (the centre and one varied member)")
    centre = dict.fromkeys(names, 1.0)
    if K == corners:
        return [centre] + [{n: float(1.0 + s * ranges[n])
                            for n, s in zip(names, signs, strict=True)}
                           for signs in itertools.product((-1.0, 1.0), repeat=len(names))]
    rng = np.random.default_rng(seed)
    u = np.stack([(rng.permutation(K - 1) + rng.random(K - 1)) / (K - 1) for _ in names], 1)
    return [centre] + [{n: float(1.0 + (2.0 * u[i, j] - 1.0) * ranges[n])
                        for j, n in enumerate(names)} for i in range(K - 1)]


def _inverse_models(system, trajectory, G, grid_dt, rtol, atol, max_steps, bound):
    """Classical inversion of candidates G (C, m, f_e) on the grid 0 .. horizon, together:
    ``(Feedforwards, status (C,))``, status ``ok``, ``diverged``, ``step_limit`` or
    ``singular_decoupling``."""
    n_r, n_e = system.n_r, system.n_e
    C = G.shape[0]
    n_grid = int(round(trajectory.horizon / grid_dt))
    tg = grid_dt * np.arange(n_grid + 1)
    yg, ydg, yddg = trajectory(tg)
    q0 = np.zeros((C, system.f))
    q0[:, :n_r] = trajectory.rest("start")
    with np.errstate(all="ignore"):
        rc = 1.0 / np.linalg.cond(decoupling_matrix(system, G, q0))
    status = np.where(rc > DECOUPLING_RCOND, "ok", "singular_decoupling").astype(object)
    X = np.full((C, tg.size, 2 * n_e), np.nan)
    run = np.flatnonzero(status == "ok")
    if run.size:
        Gr = G[run]

        def rhs(t, x, idx):
            y, yd, ydd = trajectory(t)
            qedd, *_ = inverse_model(system, Gr[idx], y, yd, ydd, x[:, :n_e], x[:, n_e:],
                                     check="mask")
            return np.concatenate([x[:, n_e:], qedd], axis=1)

        def observer(k, x, idx):
            X[run[idx], k] = x

        def stop(x, idx):
            return np.max(np.abs(x[:, :n_e]), axis=1) > bound

        res = integrate_batch(rhs, np.zeros((run.size, 2 * n_e)), 0.0, n_grid * grid_dt,
                              grid_dt=grid_dt, observer=observer, stop=stop, rtol=rtol,
                              atol=atol, max_steps=max_steps)
        status[run] = np.where(res.status == 0, "ok",
                               np.where(res.status == 2, "step_limit", "diverged"))
    ok = np.flatnonzero(status == "ok")
    T = tg.size
    u = np.zeros((ok.size, T, system.m))
    q = np.zeros((ok.size, T, system.f))
    qd = np.zeros_like(q)
    if ok.size:
        def rep(a):
            return np.broadcast_to(a, (ok.size,) + a.shape).reshape(-1, a.shape[-1])

        xs = X[ok].reshape(-1, 2 * n_e)
        _, uu, qq, qqd = inverse_model(system, np.repeat(G[ok], T, axis=0), rep(yg), rep(ydg),
                                       rep(yddg), xs[:, :n_e], xs[:, n_e:], check="mask")
        u, q, qd = (a.reshape(ok.size, T, -1) for a in (uu, qq, qqd))
    return Feedforwards(tg, u, q, qd), status.astype(str), ok


class RobustObjective:
    """The robust two-step criterion (module docstring) for a serial manipulator's
    linearly combined output; a drop-in evaluator of relocate.relocation.swarm with the
    interface of SerialObjective (``parameterization``, ``geometric``, ``bounds``,
    ``settings``, ``evaluate``).

    Parameters
    ----------
    spec : ManipulatorSpec (a tree)
    parameterization : GammaParameterization of the design vector
    ranges : name -> relative half width of the ensemble
    ensemble, seed : members (see ensemble_members)
    aggregate : ``worst`` or ``mean`` over the members
    margin : sigma >= 0, step 1 requires Re <= -sigma
    bandwidth_hz : of the joint PID
    """

    def __init__(self, spec, parameterization, ranges: dict, *, ensemble: int | None = None,
                 seed: int = 0, aggregate: str = "worst", margin: float = 0.0,
                 bandwidth_hz: float = PID_BANDWIDTH_HZ, rtol: float = RTOL,
                 atol: float = ATOL, grid_dt: float = GRID_DT, max_steps: int = MAX_STEPS,
                 bound: float = DIVERGENCE_BOUND):
        from ..kinematics import KinematicTrajectory

        if spec.loops:
            raise ValueError("robust: systems with a kinematic loop are not covered yet")
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {AGGREGATES}, not {aggregate!r}")
        if not (np.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be >= 0 (1/s), not {margin}")
        if not (np.isfinite(bandwidth_hz) and bandwidth_hz > 0):
            raise ValueError("the PID bandwidth must be positive")
        for name in ranges:
            check_name(spec, name)
        self.spec = spec
        self.system = spec.build()
        self.trajectory = KinematicTrajectory.from_spec(spec, self.system)
        self.geometric = geometric_gamma(self.system)
        self.parameterization = parameterization
        self.members = ensemble_members(ranges, ensemble, seed)
        self.member_systems = [vary_many(spec, m).build() for m in self.members]
        self.member_systems[0] = self.system
        self.robust = {"ranges": dict(ranges), "ensemble": len(self.members), "seed": seed,
                       "aggregate": aggregate, "margin": float(margin),
                       "bandwidth_hz": float(bandwidth_hz), "members": self.members}
        self.settings = dict(rtol=rtol, atol=atol, grid_dt=grid_dt, max_steps=max_steps,
                             bound=bound)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The design space's lower and upper bounds."""
        return self.parameterization.lower, self.parameterization.upper

    def __getstate__(self):
        return {"spec": self.spec.model_dump(mode="json"),
                "param": self.parameterization.to_data(),
                "robust": {k: v for k, v in self.robust.items() if k != "members"},
                "settings": self.settings}

    def __setstate__(self, state):
        from ..systems import ManipulatorSpec
        from .criterion import GammaParameterization

        r = json.loads(json.dumps(state["robust"]))
        self.__init__(ManipulatorSpec.model_validate(state["spec"]),
                      GammaParameterization.from_data(state["param"]),
                      r.pop("ranges"), **r, **state["settings"])

    def evaluate_gammas(self, G) -> Criterion:
        """The robust criterion of Gammas (P, m, f_e); ``extra``: ``nominal`` (P,) the
        nominal model's error, ``members`` (P, K) every member's (NaN where not run)."""
        system, traj, s = self.system, self.trajectory, self.settings
        G = np.asarray(G, float).reshape((-1,) + self.geometric.shape)
        P, K = G.shape[0], len(self.members)
        outputs = np.stack([traj.rest("start"), traj.rest("end")])
        margin, ev = batch_margins(system, G, outputs)
        feasible = (margin < 0) & (margin <= -self.robust["margin"])
        reason = np.where(feasible, "ok", "unstable_zero_dynamics").astype(object)
        cost = np.full(P, DEFAULT_COST)
        members = np.full((P, K), np.nan)
        feas = np.flatnonzero(feasible)
        nfev = 0
        if feas.size:
            ff, st, ok = _inverse_models(system, traj, G[feas], s["grid_dt"], s["rtol"],
                                         s["atol"], s["max_steps"], s["bound"])
            reason[feas] = st
            if ok.size:
                rows_s = np.tile(np.arange(K), ok.size)
                rows_c = np.repeat(np.arange(ok.size), K)
                res = simulate_rows(self.member_systems, ff, rows_s, rows_c, traj,
                                    bandwidth_hz=self.robust["bandwidth_hz"],
                                    bound=s["bound"])
                nfev = res.nfev
                e = res.max_e_abs.reshape(ok.size, K)
                members[feas[ok]] = e
                bad = ~np.all(np.isfinite(e), axis=1)
                reason[feas[ok[bad]]] = "diverged"
                agg = e.max(axis=1) if self.robust["aggregate"] == "worst" else e.mean(axis=1)
                good = feas[ok[~bad]]
                cost[good] = agg[~bad]
        return Criterion(cost, reason.astype(str), margin, ev, np.full(P, np.nan), nfev,
                         extra={"nominal": members[:, 0], "members": members})

    def evaluate(self, p) -> Criterion:
        """The robust criterion of design vectors p (P, d)."""
        return self.evaluate_gammas(self.parameterization.gammas(p))

    def __call__(self, p) -> Criterion:
        """The criterion of design vectors p (P, d) (the evaluator of particle_swarm)."""
        return self.evaluate(p)
