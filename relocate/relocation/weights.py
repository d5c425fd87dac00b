"""The two-step criterion f(w) of paper Sec. 3.2 for the weights w of the parallel
manipulator's output Eq. (57) (case P2 of Sec. 7), evaluated for a whole swarm at once.

The design variables are the weights w (one per shape function of the long arm, 6 by
default) of the servo-constraint output Eq. (57), in the paper's secant frame
(relocate.inversion.servo.WeightedOutput); the paper varies them in [-1, 1].

Step 1 (Eq. (19)): the eigenvalues of the linearized zero dynamics of the
servo-constraint problem (relocate.zero_dynamics.servo_batch_margins, closed form,
batched over the weight vectors) at the start and end rest configurations of the test
trajectory; any Re >= 0 gives DEFAULT_COST with reason ``unstable_zero_dynamics``.

Step 2 (Eq. (20), (21)): classical inversion, i.e. forward integration of the
differential part of the index-1 form Eq. (54) (the internal states x = [q_e, qd_e],
driven coordinates s1, s2, alpha, beta solved from xi(q, t) = 0 at every evaluation)
from rest at t0 to the horizon by Dormand-Prince 5(4) with per-candidate step control.
The default engine (``compiled``, relocate.inversion.servo_compiled) integrates one
candidate after another in one numba loop, the right-hand side (Newton on the servo- and
loop constraints, the projected dynamics Eq. (50)) in relocate.inversion.servo_kernels;
the reference (``batched``) integrates all step-1-feasible candidates together by
relocate.integrate.integrate_batch over ServoConstraintInversion (one array-code call
per stage for the whole batch, each row with its own weight vector). Both take the same
steps; f agrees to rounding (tests/test_weights_compiled.py). ``nfev`` counts the
compiled engine's per-candidate calls and the reference's batched calls. f(w) = max_t
e(t) on the GRID_DT (1 ms) grid, with e(t) = |r_d(t) - r_ef(q)| and r_ef the
end-effector of the full deformed kinematics of the inverse model's q (tree.point), r_d
the desired path. Before t0 the output is at rest and x = 0 stays put, so e = 0 there.

Stiffness. Eq. (54) is integrated with an explicit method, and for this machine the step
size is bound by stability, not accuracy: the stiff eigenvalues of the linearized zero
dynamics (the higher arm modes, damped by the stiffness-proportional material damping)
limit RK45 to h < 3.3 / rho. Measured with the preset: w = 0 (P1, spectral radius rho =
963 1/s) takes 563 accepted steps on [t0, horizon] at rtol = 1e-6 and 638 at rtol = 1e-8
(f equal to 1e-10 relative); random feasible weights 550-700 steps; near the stability
boundary, where the best weights lie, rho grows to ~1e4 1/s and a candidate needs ~4500
steps (about 60 s of the batched reference, ~0.2 s compiled). Candidates beyond
``max_steps`` get reason ``step_limit`` (DEFAULT_COST); each candidate's rho and step
count are reported in ``Criterion.extra`` (``spectral_radius``, ``nsteps``).

Failures are values: a Newton failure of the algebraic part (AssemblyError), a singular
driven block of Xi (SingularConstraintError) or a singular projected system
(LinAlgError) in a right-hand-side call makes the affected rows non-finite, which the
integrator rejects; a candidate whose state stays non-finite at vanishing steps, or whose
|q_e| exceeds ``bound``, is ``diverged``; one that cannot be evaluated at rest at t0 is
``singular_decoupling``.
"""

from __future__ import annotations

import json

import numpy as np

from ..integrate import integrate_batch
from ..inversion.servo import SERVO_DIVERGENCE_BOUND, ServoConstraintInversion
from ..inversion.servo_compiled import compiled_supported, integrate_weights
from ..inversion.servo_setup import closed_form_start, parallel_servo
from ..model.constraints import EVALUATION_ERRORS
from ..zero_dynamics import servo_batch_margins
from .criterion import DEFAULT_COST, GRID_DT, Criterion, step2_cutoff, step2_reasons

__all__ = [
    "WeightsObjective",
    "evaluate_weights",
    "build_weights_problem",
    "ServoFamily",
    "RTOL",
    "ATOL",
    "MAX_STEPS",
]

#: Integrator tolerances of step 2 (relative; absolute on q_e / qd_e, mass-normalised:
#: |q_e| ~ 1e-3 and |qd_e| ~ 1e-2 along the test trajectory). With these, f(w) of P1
#: agrees with the Radau reference (solve_ivp, rtol 1e-7) to about 1e-6 relative.
RTOL = 1.0e-6
ATOL = 1.0e-9

#: Accepted steps per candidate before it is given up as ``step_limit``: about ten times
#: what the rigid output w = 0 needs (563 steps), so that spectral radii of the zero
#: dynamics up to ~1.3e4 1/s (RK45's stability bound over the 1.4 s) are integrated.
MAX_STEPS = 6000

_ERRORS = (*EVALUATION_ERRORS, ValueError)


class ServoFamily:
    """The servo-constraint inverse models (Eq. (35), (54)) of the parallel manipulator for
    any weights of Eq. (57), sharing what does not depend on the weights.

    ``inverse(weights)`` returns the ServoConstraintInversion of
    relocate.inversion.servo.parallel_servo for one weight vector (n,) or one per row of a
    state batch (B, n); the shape values of the output and of the loop points are
    computed once here instead of at every right-hand-side call (they cost about 1.3 ms
    per construction, an eighth of a right-hand-side call for a swarm).
    """

    def __init__(self, system, trajectory, frame: str = "secant"):
        self.system = system
        self.trajectory = trajectory
        self.frame = frame
        self.base = parallel_servo(system, trajectory, 0.0, frame=frame)
        self._start = closed_form_start(system, trajectory)

    def inverse(self, weights) -> ServoConstraintInversion:
        """The inverse model with the output weights ``weights`` ((n,) or (B, n))."""
        out = self.base.output.with_weights(weights)
        return ServoConstraintInversion(self.system, out, self.trajectory,
                                        driven=self.base.driven, guess=self._start(out))


def _guarded(fn, n_rows, *args):
    """``fn(rows, *args)`` for all rows at once; where that raises, row by row, with
    ``None`` for the rows that fail on their own (a failing member must not take the
    batch down)."""
    rows = np.arange(n_rows)
    try:
        return [fn(rows, *args)], [rows]
    except _ERRORS:
        pass
    outs, kept = [], []
    for i in rows:
        try:
            outs.append(fn(np.array([i]), *args))
            kept.append(np.array([i]))
        except _ERRORS:
            continue
    return outs, kept


def _rowwise(fn, n_rows, width, *args) -> np.ndarray:
    """``fn`` over all rows (_guarded) as one array (n_rows, width), NaN where a row
    failed."""
    out = np.full((n_rows, width), np.nan)
    outs, kept = _guarded(fn, n_rows, *args)
    for o, rows in zip(outs, kept, strict=True):
        out[rows] = o
    return out


def evaluate_weights(system, trajectory, weights, *, frame: str = "secant",
                     rtol: float = RTOL, atol: float = ATOL, grid_dt: float = GRID_DT,
                     max_steps: int = MAX_STEPS, default: float = DEFAULT_COST,
                     bound: float = SERVO_DIVERGENCE_BOUND,
                     engine: str = "compiled", cutoff=None) -> Criterion:
    """The two-step criterion for a batch of weight vectors (P, n_w) of Eq. (57).

    Parameters
    ----------
    system : the ConstrainedSystem of the parallel manipulator
    trajectory : relocate.kinematics.EndEffectorTrajectory (y_d = r_d, at rest outside
        [t0, tf])
    weights : (P, n_w) or (n_w,) weights in ``frame``
    frame : ``secant`` (the paper's, default) or ``tangent`` (see WeightedOutput)
    rtol, atol : step-2 tolerances of the batched RK45 (RMS norm per candidate)
    grid_dt : output grid of e(t) (s)
    max_steps : accepted steps per candidate (beyond: ``step_limit``)
    default : criterion value of infeasible candidates (m)
    bound : |q_e| beyond which the internal dynamics count as diverged
    engine : ``compiled`` (relocate.inversion.servo_compiled: each candidate in machine
        code, default) or ``batched`` (all candidates in one integrate_batch of array
        code, the reference); the same method and step control
    cutoff : (P,) bounded evaluation (compiled engine), as
        relocate.relocation.criterion.evaluate_gammas

    Returns
    -------
    relocate.relocation.criterion.Criterion with ``cost`` (m), ``reason``
    (relocate.relocation.criterion.REASONS), ``margin`` (largest Re of the zero
    dynamics, 1/s), ``eigenvalues`` (P, 2, 2 n_e),
    ``t_blowup``, ``nfev``; ``extra`` holds ``spectral_radius`` (P,) and ``nsteps`` (P,)
    (accepted steps, 0 where not integrated).
    """
    if engine not in ("compiled", "batched"):
        raise ValueError(f"engine must be 'compiled' or 'batched', not {engine!r}")
    W = np.atleast_2d(np.asarray(weights, float))
    P = W.shape[0]
    family = ServoFamily(system, trajectory, frame)
    base = family.base
    if W.shape[1] != base.output.phi.size:
        raise ValueError(f"weights have {W.shape[1]} entries per candidate; the output of "
                         f"Eq. (57) has {base.output.phi.size} (one per shape function of "
                         "the long arm)")
    if not np.all(np.isfinite(W)):
        raise ValueError("weights have non-finite entries")
    margin, ev = servo_batch_margins(base, W)
    reason = np.where(margin < 0, "ok", "unstable_zero_dynamics").astype(object)
    cost = np.full(P, float(default))
    t_blowup = np.full(P, np.nan)
    nsteps = np.zeros(P, dtype=int)
    feas = np.flatnonzero(reason == "ok")
    nfev = 0
    if feas.size:
        fast = engine == "compiled" and compiled_supported(base) and np.ndim(atol) == 0
        kw = dict(rtol=rtol, atol=atol, grid_dt=grid_dt, max_steps=max_steps, bound=bound)
        cut = step2_cutoff(cutoff, default)
        if fast:
            kw["cutoff"] = None if cut is None else cut[feas]
        step2 = _step2_compiled if fast else _step2_batched
        sing, st, tb, ns, emax, nfev = step2(family, W[feas], **kw)
        nsteps[feas] = ns
        r = step2_reasons(sing, st)
        # a finished candidate whose end-effector could not be evaluated on the grid
        r = np.where((r == "ok") & ~np.isfinite(emax), "diverged", r)
        reason[feas] = r
        good = np.isin(r, ("ok", "bounded"))
        cost[feas[good]] = emax[good]
        t_blowup[feas] = np.where(np.isin(st, (1, 3)), tb, np.nan)
    crit = Criterion(cost, reason.astype(str), margin, ev, t_blowup, nfev)
    crit.extra = {"spectral_radius": np.abs(ev).max(axis=(1, 2)), "nsteps": nsteps}
    return crit


def _step2_compiled(family, Wf, *, rtol, atol, grid_dt, max_steps, bound, cutoff=None):
    """Step 2 of the feasible weights Wf in the compiled engine
    (relocate.inversion.servo_compiled): ``(singular, status, t_stop, nsteps, emax,
    nfev)``, each per candidate but nfev."""
    st, tb, ns, emax, nfev = integrate_weights(family.base, Wf, grid_dt=grid_dt, rtol=rtol,
                                               atol=atol, max_steps=max_steps, bound=bound,
                                               cutoff=cutoff)
    sing = st == 4
    return sing, np.where(sing, -1, st), tb, ns, emax, nfev


def _step2_batched(family, Wf, *, rtol, atol, grid_dt, max_steps, bound):
    """Step 2 of the feasible weights Wf in array code, all candidates in one
    integrate_batch (the reference of the compiled engine); returns as _step2_compiled."""
    system, trajectory, base = family.system, family.trajectory, family.base
    n_i, internal, tree = base.n_i, base.internal, system.tree
    P = Wf.shape[0]
    nsteps = np.zeros(P, dtype=int)
    nfev = 0
    t0, t1 = trajectory.t0, trajectory.horizon
    n_grid = int(round((t1 - t0) / grid_dt))
    tg = t0 + grid_dt * np.arange(n_grid + 1)
    rdg = trajectory.end_effector(tg)

    def qdd_rows(rows, t, x, members):
        inv = family.inverse(Wf[members[rows]])
        st = inv.evaluate(t[rows], x[rows])
        return st.qdd[:, internal]

    # singular at rest at t0 (the analogue of a singular decoupling matrix)
    z = np.zeros((P, 2 * n_i))
    qdd0 = _rowwise(qdd_rows, P, n_i, np.full(P, t0), z, np.arange(P))
    sing = ~np.all(np.isfinite(qdd0), axis=1)
    run = np.flatnonzero(~sing)
    emax = np.zeros(P)

    def rhs(t, x, idx):
        with np.errstate(all="ignore"):
            out = _rowwise(qdd_rows, x.shape[0], n_i, t, x, run[idx])
        return np.concatenate([x[:, n_i:], out], axis=1)

    def ee_rows(rows, k, x, members):
        inv = family.inverse(Wf[members[rows]])
        q, _ = inv.solve_driven(x[rows, :n_i], x[rows, n_i:], tg[k[rows]])
        return tree.point(q).r

    def observer(k, x, idx):
        members = run[idx]
        r = _rowwise(ee_rows, x.shape[0], 2, k, x, members)
        e = np.linalg.norm(rdg[k] - r, axis=1)
        np.maximum.at(emax, members, np.where(np.isfinite(e), e, np.inf))

    def stop(x, idx):
        return np.max(np.abs(x[:, :n_i]), axis=1) > bound

    st = np.full(P, -1)
    tb = np.full(P, np.nan)
    if run.size:
        res = integrate_batch(rhs, np.zeros((run.size, 2 * n_i)), t0, t1, grid_dt=grid_dt,
                              observer=observer, stop=stop, rtol=rtol, atol=atol,
                              max_steps=max_steps)
        nfev = res.nfev
        st[run] = res.status
        tb[run] = res.t_stop
        nsteps[run] = res.nsteps
    return sing, st, tb, nsteps, emax, nfev


_WORKER_CACHE: dict = {}


class WeightsObjective:
    """f(w) for the weights of the parallel manipulator's output Eq. (57) (case P2).

    Parameters
    ----------
    spec : ManipulatorSpec of the parallel manipulator (with its loop and test path)
    lower, upper : bounds of every weight (scalars or (n_w,)), default [-1, 1] (paper
        Sec. 7)
    frame : frame of the weights, ``secant`` (the paper's, default) or ``tangent``
    rtol, atol, grid_dt, max_steps, bound : step-2 settings (see module constants)
    engine : step-2 engine, ``compiled`` (default) or ``batched`` (evaluate_weights)
    system, trajectories : the spec's built system and its ``(rigid, servo)`` desired
        trajectories (relocate.kinematics.desired_trajectories) when the caller has them
        (a plant): not built again; default: built from ``spec``

    Notes
    -----
    Picklable as data: the state is the spec (JSON), the bounds and the settings; a
    joblib worker rebuilds the model once and keeps it in a per-process cache.
    """

    parameters_kind = "weights"

    def __init__(self, spec, lower=-1.0, upper=1.0, *, frame: str = "secant",
                 rtol: float = RTOL, atol: float = ATOL, grid_dt: float = GRID_DT,
                 max_steps: int = MAX_STEPS, bound: float = SERVO_DIVERGENCE_BOUND,
                 engine: str = "compiled", system=None, trajectories=None):
        from ..kinematics import desired_trajectories

        if not spec.loops:
            raise ValueError(f"system {spec.name!r} has no kinematic loop: the weights of "
                             "Eq. (57) are defined for the parallel manipulator")
        self.spec = spec
        self.system = spec.build() if system is None else system
        self.rigid_trajectory, self.trajectory = (
            desired_trajectories(spec, self.system) if trajectories is None
            else trajectories)
        self.frame = frame
        self.inverse = parallel_servo(self.system, self.trajectory, 0.0, frame=frame)
        n = self.inverse.output.phi.size
        lo = np.broadcast_to(np.asarray(lower, float), (n,)).copy()
        hi = np.broadcast_to(np.asarray(upper, float), (n,)).copy()
        if np.any(lo > hi) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("weights: every lower bound must be finite and <= its upper bound")
        self.lower, self.upper = lo, hi
        self.settings = dict(rtol=rtol, atol=atol, grid_dt=grid_dt, max_steps=max_steps,
                             bound=bound, engine=engine)

    @property
    def dimensions(self) -> int:
        return self.lower.size

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lower, self.upper

    def __getstate__(self):
        return {"spec": self.spec.model_dump(mode="json"), "lower": self.lower.tolist(),
                "upper": self.upper.tolist(), "frame": self.frame, "settings": self.settings}

    def __setstate__(self, state):
        key = json.dumps(state, sort_keys=True)
        cached = _WORKER_CACHE.get(key)
        if cached is None:
            from ..systems import ManipulatorSpec

            cached = WeightsObjective(ManipulatorSpec.model_validate(state["spec"]),
                                      state["lower"], state["upper"], frame=state["frame"],
                                      **state["settings"])
            _WORKER_CACHE.clear()
            _WORKER_CACHE[key] = cached
        self.__dict__.update(cached.__dict__)

    #: particle_swarm may pass each particle's personal best as ``cutoff``
    #: (relocate.relocation.criterion.SerialObjective)
    bounded_evaluation = True

    @property
    def compiled_engine(self) -> bool:
        """Whether step 2 runs in the compiled (GIL-free) engine (as SerialObjective's)."""
        return (self.settings["engine"] == "compiled" and np.ndim(self.settings["atol"]) == 0
                and compiled_supported(self.inverse))

    def evaluate(self, w, cutoff=None) -> Criterion:
        """The criterion with reasons for weight vectors w (P, n_w); ``cutoff`` (P,) as
        evaluate_weights."""
        return evaluate_weights(self.system, self.trajectory, w, frame=self.frame,
                                cutoff=cutoff, **self.settings)

    def __call__(self, w, cutoff=None) -> Criterion:
        """The criterion of weight vectors w (P, n_w) (the evaluator of particle_swarm)."""
        return self.evaluate(w, cutoff)


def build_weights_problem(spec, request: dict, frame: str = "secant", *, system=None,
                          trajectories=None):
    """``(objective, lower, upper, meta)`` of an ``optimize`` request for a system with
    kinematic loops (relocate.tasks.build_problem): ``parameters`` must be ``weights``.

    Bounds: ``{"lower": [...], "upper": [...]}`` (one entry per weight); ``{"relative":
    r}`` is the box [1 - r, 1 + r] around the unit weights (the exact end-effector, as
    relocate.jobs.models.RelativeBounds describes it); without ``bounds`` the paper's
    [-1, 1] (case P2). Raises ValueError for a bad request. ``system`` and
    ``trajectories``: the plant's, not built again (WeightsObjective).
    """
    parameters = request.get("parameters", "gamma")
    if parameters != "weights":
        raise ValueError(f"parameters {parameters!r} are not available for system "
                         f"{spec.name!r} (a kinematic loop); use 'weights' (Eq. (57))")
    bounds = request.get("bounds")
    objective = WeightsObjective(spec, frame=frame, system=system, trajectories=trajectories)
    n = objective.dimensions
    if not bounds:
        lower, upper = -1.0, 1.0
    elif "relative" in bounds:
        r = float(bounds["relative"])
        if not 0 < r <= 10:
            raise ValueError("bounds.relative must be in (0, 10]")
        lower, upper = 1.0 - r, 1.0 + r
    else:
        lower, upper = bounds.get("lower"), bounds.get("upper")
        if lower is None or upper is None or len(lower) != n or len(upper) != n:
            raise ValueError(f"bounds need {n} entries each (one per weight of Eq. (57))")
    lo = np.broadcast_to(np.asarray(lower, float), (n,)).copy()
    hi = np.broadcast_to(np.asarray(upper, float), (n,)).copy()
    if np.any(lo > hi) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("weights: every lower bound must be finite and <= its upper bound")
    objective.lower, objective.upper = lo, hi
    meta = {"system": spec.model_dump(mode="json"), "parameters": "weights",
            "frame": objective.frame}
    return objective, objective.lower, objective.upper, meta
