"""The two-step optimisation criterion f(p) of paper Sec. 3.2, for a whole swarm at once.

Step 1 (Eq. (19)): the eigenvalues of the linearized zero dynamics A(p) at the start and
end rest configurations of the test trajectory; any Re >= 0 gives the default value.
Step 2 (Eq. (20), (21)): classical inversion along the test trajectory and
f(p) = max_t e(t), the end-effector deviation |r_d - r_ef(q_r, q_e)| of the inverse
model, sampled on a GRID_DT output grid; a diverging integration gives the default
value too.

The feasible candidates of a swarm are integrated in compiled code, one after another
in one loop (relocate.inversion.classical_compiled), not by a Python loop over solve_ivp
calls; the batched array path (relocate.integrate.integrate_batch over inverse_model,
per-candidate step control, one right-hand-side call per stage for the whole batch)
takes the same steps and is the reference the tests compare it with
(``engine="batched"``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from ..integrate import integrate_batch
from ..inversion.classical import DIVERGENCE_BOUND
from ..inversion.classical_compiled import integrate_internal
from ..inversion.normal_form import (
    DECOUPLING_RCOND,
    check_gamma,
    decoupling_matrix,
    inverse_model,
)
from ..outputs import gamma_mask, geometric_gamma
from ..zero_dynamics import batch_margins

__all__ = [
    "DEFAULT_COST",
    "GRID_DT",
    "REASONS",
    "step2_cutoff",
    "step2_reasons",
    "Criterion",
    "GammaParameterization",
    "SerialObjective",
    "evaluate_gammas",
]

#: The large default value of the criterion (m) for candidates that fail step 1 or
#: diverge in step 2: far above any feasible deviation (the collocated output S1 has
#: about 0.1 m).
DEFAULT_COST = 10.0

#: Output grid of e(t) for f(p) = max_t e(t) (s).
GRID_DT = 1.0e-3

#: Integrator tolerances of step 2 (relative, absolute on q_e / qd_e).
RTOL = 1.0e-6
ATOL = 1.0e-9

#: Step attempts per candidate before it is given up as ``step_limit``: about 20 times
#: what a typical feasible candidate of the serial preset needs (~250 steps), so only
#: extremely stiff internal dynamics (near a singular decoupling matrix) reach it.
MAX_STEPS = 5000

#: ``bounded``: stopped by bounded evaluation (a swarm's cutoff, its particle's personal
#: best): the running max e reached it, so f is at least that and cannot be a new best;
#: its cost is that running max, a lower bound of f, not f.
REASONS = ("ok", "unstable_zero_dynamics", "diverged", "singular_decoupling", "step_limit",
           "bounded")


def step2_cutoff(cutoff, default: float):
    """The engines' per-candidate stop values of bounded evaluation: the caller's cutoff
    (a personal best) where it is at most ``default`` (a candidate stopped there would,
    if it failed later, cost ``default``, not less), else none (inf)."""
    if cutoff is None:
        return None
    c = np.asarray(cutoff, float)
    return np.where(c <= default, c, np.inf)


def step2_reasons(singular, status):
    """The reasons of the engines' statuses (relocate.integrate.dp_members)."""
    return np.where(singular, "singular_decoupling", np.where(
        status == 0, "ok", np.where(status == 2, "step_limit",
                                    np.where(status == 5, "bounded", "diverged"))))


@dataclass
class Criterion:
    """Criterion values of a batch of P candidates.

    ``cost`` (P,) f(p) in m, DEFAULT_COST where not feasible; ``reason`` (P,) one of
    REASONS; ``margin`` (P,) largest real part of the zero-dynamics eigenvalues (1/s);
    ``eigenvalues`` (P, n_conf, 2 f_e); ``t_blowup`` (P,) time of divergence (NaN
    otherwise); ``nfev`` right-hand-side calls of the batched integrator.
    """

    cost: np.ndarray
    reason: np.ndarray
    margin: np.ndarray
    eigenvalues: np.ndarray
    t_blowup: np.ndarray
    nfev: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def feasible(self) -> np.ndarray:
        return self.reason == "ok"

    @classmethod
    def concatenate(cls, parts: list[Criterion]) -> Criterion:
        """One Criterion from the chunks of a swarm (in order)."""
        n = max(p.eigenvalues.shape[-1] for p in parts)
        return cls(
            np.concatenate([p.cost for p in parts]),
            np.concatenate([p.reason for p in parts]),
            np.concatenate([p.margin for p in parts]),
            np.concatenate([p.eigenvalues.reshape(len(p.cost), -1, n) for p in parts]),
            np.concatenate([p.t_blowup for p in parts]),
            sum(p.nfev for p in parts),
        )


@dataclass(frozen=True)
class GammaParameterization:
    """Design variables p = the entries of Gamma selected by ``mask`` (paper Sec. 4: the
    non-zero entries of the geometric Gamma), within ``lower`` and ``upper``."""

    base: np.ndarray
    mask: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def relative(cls, base, mask, fraction: float = 0.2) -> GammaParameterization:
        """Bounds +/- ``fraction`` around the base values of the masked entries."""
        base = np.asarray(base, float)
        v = base[mask]
        a, b = v * (1 - fraction), v * (1 + fraction)
        return cls(base, mask, np.minimum(a, b), np.maximum(a, b))

    @classmethod
    def absolute(cls, base, mask, lower, upper) -> GammaParameterization:
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        d = int(np.sum(mask))
        if lower.shape != (d,) or upper.shape != (d,):
            raise ValueError(f"bounds need {d} entries each (one per design variable), got "
                             f"{lower.shape} and {upper.shape}")
        if np.any(lower > upper):
            raise ValueError("every lower bound must be <= its upper bound")
        return cls(np.asarray(base, float), mask, lower, upper)

    @property
    def dimensions(self) -> int:
        return int(self.mask.sum())

    def gammas(self, p) -> np.ndarray:
        """Gamma matrices (P, m, f_e) of design vectors p (P, d)."""
        p = np.atleast_2d(np.asarray(p, float))
        G = np.broadcast_to(self.base, (p.shape[0],) + self.base.shape).copy()
        G[:, self.mask] = p
        return G

    def parameters(self, Gamma) -> np.ndarray:
        """The design vector of one Gamma."""
        return np.asarray(Gamma, float)[self.mask]

    def to_data(self) -> list:
        """base, mask, lower, upper as JSON-able lists (an objective's pickled state)."""
        return [self.base.tolist(), self.mask.tolist(), self.lower.tolist(),
                self.upper.tolist()]

    @classmethod
    def from_data(cls, data) -> GammaParameterization:
        """The inverse of to_data."""
        base, mask, lo, hi = (np.asarray(a) for a in data)
        return cls(base.astype(float), mask.astype(bool), lo.astype(float), hi.astype(float))


def evaluate_gammas(system, trajectory, Gammas, *, rtol: float = RTOL, atol: float = ATOL,
                    grid_dt: float = GRID_DT, max_steps: int = MAX_STEPS,
                    default: float = DEFAULT_COST, bound: float = DIVERGENCE_BOUND,
                    engine: str = "compiled", cutoff=None) -> Criterion:
    """The two-step criterion for a batch of candidate Gammas (P, m, f_e): step 1
    Eq. (19), step 2 e(t) and f(p) = max e(t) of Eq. (20), (21).

    Step 2 integrates the internal dynamics Eq. (9) of all step-1-feasible candidates
    from rest at the trajectory's t0 (before t0 the output is at rest and q_e = 0
    stays put) to its horizon. A candidate whose |q_e| exceeds ``bound`` is stopped there
    as ``diverged``; one that needs more than ``max_steps`` steps as ``step_limit``.

    ``engine``: ``compiled`` (relocate.inversion.classical_compiled: each candidate in machine
    code; used where the model and trajectory provide compiled data, i.e. a
    FlexibleMultibodySystem, linear or quadratic kinematics, with as many inputs as
    outputs and a KinematicTrajectory) or
    ``batched`` (the reference: integrate_batch over inverse_model's array code). Both
    run the same Dormand-Prince 5(4) with the same step control.

    ``cutoff`` (P,), bounded evaluation (compiled engine only): a candidate whose running
    max e reaches its cutoff (at most ``default``) stops there as ``bounded``, with that
    running max as its cost (REASONS).
    """
    if engine not in ("compiled", "batched"):
        raise ValueError(f"engine must be 'compiled' or 'batched', not {engine!r}")
    G = check_gamma(system, Gammas)
    G = G[None] if G.ndim == 2 else G
    P = G.shape[0]
    n_e = system.n_e
    outputs = np.stack([trajectory.rest("start"), trajectory.rest("end")])
    margin, ev = batch_margins(system, G, outputs)
    # singular decoupling at the start: H M^-1 B at the rest configuration (q_e = 0)
    # with a reciprocal condition number <= DECOUPLING_RCOND. It is checked before the
    # eigenvalues, which are not defined there (the linearized zero dynamics divide by
    # H M^-1 B: their computed values are rounding, of either sign)
    q0 = np.zeros((P, system.f))
    q0[:, :system.n_r] = outputs[0]
    with np.errstate(all="ignore"):
        rc = 1.0 / np.linalg.cond(decoupling_matrix(system, G, q0))
    singular = ~(rc > DECOUPLING_RCOND)
    reason = np.where(margin < 0, "ok", "unstable_zero_dynamics").astype(object)
    reason[singular] = "singular_decoupling"
    cost = np.full(P, default)
    t_blowup = np.full(P, np.nan)
    feas = np.flatnonzero(reason == "ok")
    nfev = 0
    if feas.size:
        t0, t1 = trajectory.t0, trajectory.horizon
        n_grid = int(round((t1 - t0) / grid_dt))
        tg = t0 + grid_dt * np.arange(n_grid + 1)
        yg, ydg, _ = trajectory(tg)
        rdg = trajectory.end_effector(tg)
        Gf = G[feas]
        sing = singular[feas]
        emax = np.zeros(feas.size)

        def rhs(t, x, idx):
            y, yd, ydd = trajectory(t)
            qedd, *_ = inverse_model(system, Gf[idx], y, yd, ydd, x[:, :n_e], x[:, n_e:],
                                     check="mask")
            return np.concatenate([x[:, n_e:], qedd], axis=1)

        def observer(k, x, idx):
            q = np.empty((k.size, system.f))
            qe = x[:, :n_e]
            q[:, :system.n_r] = yg[k] - np.einsum("bij,bj->bi", Gf[idx], qe)
            q[:, system.n_r:] = qe
            e = np.linalg.norm(rdg[k] - system.point_position(q), axis=1)
            np.maximum.at(emax, idx, e)

        def stop(x, idx):
            return np.max(np.abs(x[:, :n_e]), axis=1) > bound

        run = np.flatnonzero(~sing)
        x0 = np.zeros((feas.size, 2 * n_e))
        if (run.size and engine == "compiled" and np.ndim(atol) == 0
                and _compiled_applies(system, trajectory)):
            st = np.full(feas.size, -1)
            tb = np.full(feas.size, np.nan)
            cut = step2_cutoff(cutoff, default)
            st[run], tb[run], _, emax[run], nfev = integrate_internal(
                system, trajectory, Gf[run], grid_dt=grid_dt, rtol=rtol, atol=atol,
                max_steps=max_steps, bound=bound,
                cutoff=None if cut is None else cut[feas][run])
        elif run.size:
            sub = _Subset(run)
            res = integrate_batch(
                sub.wrap_rhs(rhs), x0[run], t0, t1, grid_dt=grid_dt,
                observer=sub.wrap_observer(observer), stop=sub.wrap_stop(stop), rtol=rtol,
                atol=atol, max_steps=max_steps)
            nfev = res.nfev
            st = np.full(feas.size, -1)
            st[run] = res.status
            tb = np.full(feas.size, np.nan)
            tb[run] = res.t_stop
        else:
            st = np.full(feas.size, -1)
            tb = np.full(feas.size, np.nan)
        r = step2_reasons(sing, st)
        reason[feas] = r
        good = np.isin(r, ("ok", "bounded"))
        cost[feas[good]] = emax[good]
        t_blowup[feas] = np.where(np.isin(st, (1, 3)), tb, np.nan)
    return Criterion(cost, reason.astype(str), margin, ev, t_blowup, nfev)


def _compiled_applies(system, trajectory) -> bool:
    """Whether the compiled engine has the data it needs (see evaluate_gammas)."""
    # the compiled model data of the linear or the quadratic kinematics (model_data)
    compiled_model = hasattr(system, "kernel_data") or hasattr(system, "quadratic_kernel_data")
    if not (compiled_model and hasattr(trajectory, "pieces")):
        return False
    B = np.asarray(system.input_matrix())
    # the elastic rows alone give qdd_e: B_e = 0 and a regular square B_r
    return (B.shape == (system.f, system.n_r) and not np.any(B[system.n_r:])
            and abs(np.linalg.det(B[:system.n_r])) > 0.5)


class _Subset:
    """Maps the integrator's member indices (0..n-1 of a subset) to positions in the
    feasible set."""

    def __init__(self, members):
        self.members = members

    def wrap_rhs(self, f):
        return lambda t, x, idx: f(t, x, self.members[idx])

    def wrap_observer(self, f):
        return lambda k, x, idx: f(k, x, self.members[idx])

    def wrap_stop(self, f):
        return lambda x, idx: f(x, self.members[idx])


_WORKER_CACHE: dict = {}


class SerialObjective:
    """f(p) for the linearly combined output of a serial manipulator.

    Parameters
    ----------
    spec : ManipulatorSpec (the system and its test trajectory)
    parameterization : GammaParameterization (default: the geometric Gamma's non-zero
        entries, +/- 20 %)
    rtol, atol, grid_dt, max_steps, bound : step-2 integrator settings and divergence
        bound (see module constants)
    system, trajectory : the spec's built system and its test trajectory, when the caller
        has them (a plant): not built again. Default: built from ``spec`` (as a worker
        process does when it unpickles the objective).
    """

    def __init__(self, spec, parameterization: GammaParameterization | None = None, *,
                 rtol: float = RTOL, atol: float = ATOL, grid_dt: float = GRID_DT,
                 max_steps: int = MAX_STEPS, bound: float = DIVERGENCE_BOUND,
                 system=None, trajectory=None):
        from ..kinematics import KinematicTrajectory

        self.spec = spec
        self.system = spec.build() if system is None else system
        self.trajectory = (KinematicTrajectory.from_spec(spec, self.system)
                           if trajectory is None else trajectory)
        self.geometric = geometric_gamma(self.system)
        self.parameterization = parameterization or GammaParameterization.relative(
            self.geometric, gamma_mask(self.system), 0.2)
        self.settings = dict(rtol=rtol, atol=atol, grid_dt=grid_dt, max_steps=max_steps,
                             bound=bound)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.parameterization.lower, self.parameterization.upper

    # Pickled as data (the spec and the design space), rebuilt once per worker process:
    # joblib ships the evaluator with every chunk.
    def __getstate__(self):
        return {"spec": self.spec.model_dump(mode="json"),
                "param": self.parameterization.to_data(), "settings": self.settings}

    def __setstate__(self, state):
        key = json.dumps(state, sort_keys=True)
        cached = _WORKER_CACHE.get(key)
        if cached is None:
            from ..systems import ManipulatorSpec

            cached = SerialObjective(ManipulatorSpec.model_validate(state["spec"]),
                                     GammaParameterization.from_data(state["param"]),
                                     **state["settings"])
            _WORKER_CACHE.clear()
            _WORKER_CACHE[key] = cached
        self.__dict__.update(cached.__dict__)

    #: particle_swarm may pass each particle's personal best as ``cutoff`` (exact: a
    #: candidate stopped there cannot become that particle's best)
    bounded_evaluation = True

    @property
    def compiled_engine(self) -> bool:
        """Whether step 2 runs in the compiled (GIL-free) engine: particle_swarm then
        defaults to two threads (relocate.relocation.workers.default_parallel)."""
        return (np.ndim(self.settings["atol"]) == 0
                and _compiled_applies(self.system, self.trajectory))

    def evaluate(self, p, cutoff=None) -> Criterion:
        """The criterion with reasons for design vectors p (P, d); ``cutoff`` (P,) as
        evaluate_gammas."""
        return evaluate_gammas(self.system, self.trajectory, self.parameterization.gammas(p),
                               cutoff=cutoff, **self.settings)

    def __call__(self, p, cutoff=None) -> Criterion:
        """The criterion of design vectors p (P, d) (the evaluator of particle_swarm)."""
        return self.evaluate(p, cutoff)
