"""Inverse models and cases P1-P4 of the parallel flexible manipulator (paper Sec. 5-7,
REFERENCE.md section 2).

Two approaches invert the same machine (relocate.systems.parallel):

``servo``
    servo-constraints with projections (Sec. 6): the DAE Eq. (35) with the output of
    Eq. (57) (weights w, relocate.inversion.servo) or the linearly combined output of
    Eq. (34) as servo-constraint (``LinearServoOutput``); the index-1 form Eq. (54),
    integrated forward (``classical``) or solved as a two-point boundary value problem on
    its differential part (``stable``, ``servo_stable_inversion``).
``transform``
    coordinate transformation (Sec. 2, 5): the minimal form Eq. (33) in
    q_i = [s1, alpha, q_e] (relocate.inversion.minimal) with the output Eq. (34),
    y1 = s1, y2 = alpha + Gamma q_e, in the input-output normal form of Eq. (7)-(9);
    classical inversion (relocate.inversion.classical) or stable inversion
    (relocate.inversion.stable), both used unchanged through the minimal form's duck
    interface.

The geometric Gamma of Eq. (34) (``parallel_gamma``) makes alpha + Gamma q_e the angle of
the end-effector seen from the car-1 joint, to first order in q_e. The model's alpha is
the direction of the long arm at its joint (tangent frame); the paper's is the secant
through the loop joint. In the secant frame the end-effector's angle is
alpha_s + Phi^s q_e / l_long with Phi^s = Phi - (l_long / x_s) v_s the shape values
relative to the secant, and alpha_s = alpha + v_s q_e / x_s (the chord rotation), so in
the model's coordinates

    Gamma_2 = v_s / x_s + Phi^s / l_long = Phi / l_long,

where Phi and v_s are the transverse shape values at the end-effector (l_long) and at the
loop joint (x_s) in the tangent frame. Omitting the chord rotation (Gamma_2 = Phi^s / l)
would approximate the angle relative to the secant, not the end-effector.
More generally ``parallel_gamma(system, w)`` is the linearization of the angle of the
weighted output Eq. (57), so Eq. (34) with Gamma(w) and Eq. (57) with w have the same
zero dynamics at rest.

Cases (paper Sec. 7, ``PARALLEL_CASES``): P1 rigid output w = 0, servo, forward integration; P2
weights from the particle swarm in [-1, 1] (relocate.relocation.weights), servo, forward
integration; P3 Eq. (34) with the geometric Gamma, coordinate transformation, stable
inversion; P4 exact end-effector w = 1, servo, stable inversion. Each case is verified by
the closed-loop simulation (relocate.simulation.loops: u_d plus the car PID, constraint
drift below 1e-9) and summarised by ``run_parallel_case``.

The library never prints; tolerances are stated where they are set.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .inversion.classical import TrajectoryResultStatus, classical_inversion
from .inversion.linearization import (
    rest_configurations,
    servo_zero_dynamics_matrix,
    zero_dynamics_matrix,
)
from .inversion.minimal import MinimalCoordinates, parallel_minimal
from .inversion.servo_setup import linear_servo
from .inversion.servo_stable import BVP_TOL, INVERSE_DT, servo_stable_inversion
from .kinematics import desired_trajectories
from .outputs import parallel_gamma, read_output_file
from .relocation.weights import ServoFamily
from .simulation.loops import (
    SIM_ATOL,
    SIM_RTOL,
    CarPID,
    Feedforward,
    ParallelSimulation,
    simulate_parallel,
)

__all__ = [
    "PARALLEL_CASES",
    "P2_SWARM",
    "CSV_HEAD",
    "ParallelInverse",
    "ParallelProblem",
    "CaseRun",
    "parallel_gamma",
    "invert_parallel",
    "verify_parallel",
    "solve_parallel_case",
    "run_parallel_case",
    "run_parallel_cases",
    "optimize_weights",
    "summarize",
    "parallel_columns",
    "parallel_output_from_file",
    "parallel_output_choice",
    "run_parallel_inversion",
    "format_parallel_inversion",
    "format_parallel_table",
    "TABLE_KEYS",
    "INVERSE_DT",
    "FEEDFORWARD_DT",
    "BVP_TOL",
]

#: grid of the feedforward u_d handed to the verification simulation (s); u_d is
#: interpolated by cubic splines between these samples
FEEDFORWARD_DT = 2.5e-4
#: integration tolerances of the classical servo inversion (solve_ivp Radau) in the cases
SERVO_CASE_RTOL, SERVO_CASE_ATOL = 1.0e-8, 1.0e-10

#: Particle swarm of case P2 (relocate.relocation.swarm.particle_swarm, its default coefficients,
#: seed 0), chosen so that P2 runs in a few minutes on two cores. Measured with the
#: preset: 24 particles cost about 20 s per iteration on 2 workers (the batched RK45 of
#: step 2 is stability-bound: 560 steps for w = 0, ~4500 near the stability boundary
#: where the optimum lies, spectral radius ~1e4 1/s); seed 0 reaches f = 1.279 mm at
#: iteration 7 and keeps it to iteration 10, so 8 iterations (about 3.5 min in all).
P2_SWARM = {"particles": 24, "iterations": 8, "seed": 0, "workers": 2}

#: The four cases of paper Sec. 7 (REFERENCE.md section 2), with the paper's result.
PARALLEL_CASES = {
    "P1": {"output": "rigid", "approach": "servo", "method": "classical",
           "paper": "about 12 mm", "title": "rigid output w = 0, servo-constraints, "
           "forward integration of Eq. (54)"},
    "P2": {"output": "optimized", "approach": "servo", "method": "classical",
           "paper": "minimum phase; about 0.6 mm", "title": "weights w from the particle "
           "swarm in [-1, 1], servo-constraints, forward integration"},
    "P3": {"output": "geometric", "approach": "transform", "method": "stable",
           "paper": "about 0.03 mm", "title": "Eq. (34) with the geometric Gamma, "
           "coordinate transformation, stable inversion (BVP)"},
    "P4": {"output": "exact", "approach": "servo", "method": "stable",
           "paper": "about 0.003 mm (solver tolerance)", "title": "exact end-effector "
           "w = 1, servo-constraints, stable inversion of the projected dynamics"},
}

#: the CSV columns that come first, in this order (then the elastic coordinates, the
#: inverse model's end-effector x, y and, with a simulation, x_sim, y_sim, e_abs)
CSV_HEAD = ("t", "F1", "F2", "s1", "s2", "s1_dot", "s2_dot", "x_d", "y_d", "alpha", "beta")

_DEFAULT_GAINS = CarPID()


# ------------------------------------------------------------ inverse models
@dataclass
class ParallelProblem:
    """The parallel manipulator and everything the inverse models share: the spec, the
    ConstrainedSystem, the minimal form (Eq. (33)), the two desired trajectories (r_d for
    Eq. (57), [s1_d, alpha_d] for Eq. (34)) and the servo family of Eq. (57)."""

    spec: object
    system: object
    minimal: MinimalCoordinates
    trajectory: object
    rigid_trajectory: object
    frame: str = "secant"
    family: ServoFamily | None = None

    @classmethod
    def build(cls, spec=None, frame: str = "secant") -> ParallelProblem:
        """From a spec (default: the ``parallel`` preset)."""
        from .systems import preset

        spec = preset("parallel") if spec is None else spec
        if not spec.loops:
            raise ValueError(f"system {spec.name!r} has no kinematic loop (not a parallel "
                             "manipulator)")
        system = spec.build()
        traj, rigid = desired_trajectories(spec)[::-1]
        return cls(spec, system, parallel_minimal(system), traj, rigid, frame,
                   ServoFamily(system, traj, frame))

    @property
    def n_weights(self) -> int:
        return self.family.base.output.phi.size

    def rest_outputs(self, trajectory=None) -> np.ndarray:
        tr = self.rigid_trajectory if trajectory is None else trajectory
        return np.stack([tr.rest("start"), tr.rest("end")])


@dataclass
class ParallelInverse(TrajectoryResultStatus):
    """An inverse model of the parallel manipulator along the test trajectory, in the
    full coordinates q = [s1, s2, alpha, beta, q_e] of the cut tree.

    ``t`` (T,) the INVERSE_DT grid; ``q``, ``qd`` (T, f); ``u`` (T, 2) = [F1, F2] (N);
    ``y_d`` (T, 2) the desired output; ``r_d``, ``r_ee`` (T, 2) desired end-effector and
    the inverse model's from the full deformed kinematics; ``e_abs`` (T,) |r_d - r_ee|
    (Eq. (20)); ``loop_residual`` (T,) max |c(q)| (m) and ``output_residual`` (T,)
    max |y(q) - y_d| (servo-constraints, m); ``zero_dynamics`` (ZeroDynamics of the
    output); ``feedforward`` (u_d and the car references on the FEEDFORWARD_DT grid for
    the verification); ``output`` describes the output ({"weights": [...], "frame": ...}
    or {"gamma": [[...]]}).
    """

    approach: str
    method: str
    output: dict
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    y_d: np.ndarray
    r_d: np.ndarray
    r_ee: np.ndarray
    e_abs: np.ndarray
    loop_residual: np.ndarray
    output_residual: np.ndarray
    zero_dynamics: object
    feedforward: Feedforward | None
    coordinate_names: list
    status: str = "ok"
    message: str = ""
    seconds: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def max_constraint_residual(self) -> float:
        """Largest |c| and |y - y_d| along the inverse model (m)."""
        return float(max(np.max(self.loop_residual), np.max(self.output_residual)))

    @property
    def peak_input(self) -> list:
        """max_t |F1|, max_t |F2| (N)."""
        return [float(v) for v in np.max(np.abs(self.u), axis=0)]


def _resolve_output(problem: ParallelProblem, output, approach):
    """(kind, value, approach): kind ``weights`` (value (n_w,)) or ``gamma`` ((2, n_e))."""
    n_w = problem.n_weights
    if isinstance(output, str):
        if output == "rigid":
            kind, val = "weights", np.zeros(n_w)
        elif output == "exact":
            kind, val = "weights", np.ones(n_w)
        elif output == "geometric":
            kind, val = "gamma", parallel_gamma(problem.system, 1.0, problem.frame)
        else:
            raise ValueError(f"output {output!r}: use 'rigid', 'exact', 'geometric', "
                             "{'weights': [...]} or {'gamma': [[...]]}")
    elif isinstance(output, dict) and "weights" in output:
        val = np.asarray(output["weights"], float)
        if val.ndim == 0:
            val = np.full(n_w, float(val))
        if val.shape != (n_w,) or not np.all(np.isfinite(val)):
            raise ValueError(f"output.weights: {n_w} finite weights are needed (one per "
                             "shape function of the long arm)")
        kind = "weights"
    elif isinstance(output, dict) and "gamma" in output:
        val = np.asarray(output["gamma"], float)
        n_e = problem.system.n_e
        if val.shape != (2, n_e) or not np.all(np.isfinite(val)):
            raise ValueError(f"output.gamma must be a finite (2, {n_e}) matrix (rows y1 = s1, "
                             "y2 = alpha; one column per elastic coordinate)")
        kind = "gamma"
    else:
        raise ValueError(f"output {output!r}: use 'rigid', 'exact', 'geometric', "
                         "{'weights': [...]} or {'gamma': [[...]]}")
    if approach is None:
        approach = "servo" if kind == "weights" else "transform"
    if approach not in ("servo", "transform"):
        raise ValueError(f"approach {approach!r}: use 'servo' or 'transform'")
    return kind, val, approach


def _grid(T, dt):
    return np.linspace(0.0, T, int(round(T / dt)) + 1)


def invert_parallel(problem: ParallelProblem | None = None, output="rigid",
                    method: str = "classical", approach: str | None = None, *,
                    rtol: float = SERVO_CASE_RTOL, atol: float = SERVO_CASE_ATOL,
                    tol: float = BVP_TOL) -> ParallelInverse:
    """The inverse model of the parallel manipulator for one output and method.

    Parameters
    ----------
    problem : ParallelProblem (default: the preset)
    output : ``rigid`` (w = 0), ``exact`` (w = 1), ``geometric`` (Eq. (34) with
        parallel_gamma), ``{"weights": [...]}`` (Eq. (57), n_w weights in the secant
        frame) or ``{"gamma": [[...]]}`` (Eq. (34), (2, n_e))
    method : ``classical`` (forward integration from rest) or ``stable`` (bounded
        solution of the two-point BVP)
    approach : ``servo`` (servo-constraints, Sec. 6) or ``transform`` (coordinate
        transformation on the minimal form, Sec. 5); default servo for weights, transform
        for Gamma. With ``transform``, weights w use Gamma = parallel_gamma(w); with
        ``servo``, a Gamma output is the servo-constraint LinearServoOutput
    rtol, atol : tolerances of the forward integrations (servo: solve_ivp Radau;
        transform: relocate.inversion.classical, DOP853)
    tol : collocation tolerance of the BVPs (servo_stable_inversion; stable_inversion)

    Returns
    -------
    ParallelInverse (status ``ok``, or the failing status and message of the inversion:
    ``diverged`` for a non-minimum-phase output with ``classical``, ...)
    """
    from .zero_dynamics import analyze, servo_zero_dynamics

    if method not in ("classical", "stable"):
        raise ValueError(f"method {method!r}: use 'classical' or 'stable'")
    pb = ParallelProblem.build() if problem is None else problem
    kind, val, approach = _resolve_output(pb, output, approach)
    t_start = time.perf_counter()
    T = float(pb.trajectory.horizon)
    tg = _grid(T, INVERSE_DT)
    tf = _grid(T, FEEDFORWARD_DT)
    step = int(round(INVERSE_DT / FEEDFORWARD_DT))
    system, tree = pb.system, pb.system.tree
    desc = ({"weights": val.tolist(), "frame": pb.frame} if kind == "weights"
            else {"gamma": val.tolist()})
    G = val if kind == "gamma" else parallel_gamma(system, val, pb.frame)
    if approach == "servo":
        if kind == "weights":
            inv = pb.family.inverse(val)
            zd = servo_zero_dynamics(inv)
        else:
            inv = linear_servo(system, G, pb.rigid_trajectory)
            zd = analyze(pb.minimal, G, pb.rest_outputs())
        if method == "classical":
            res = inv.classical(t_eval=tg, rtol=rtol, atol=atol)
        else:
            if kind == "weights":
                qs = [inv.trajectory.rest("start"), inv.trajectory.rest("end")]
                q0, qT = rest_configurations(inv, qs)
                A0 = servo_zero_dynamics_matrix(inv, val, q0)
                AT = servo_zero_dynamics_matrix(inv, val, qT)
            else:
                y0, yT = pb.rest_outputs()
                A0 = zero_dynamics_matrix(pb.minimal, G, y0)
                AT = zero_dynamics_matrix(pb.minimal, G, yT)
            res = servo_stable_inversion(inv, A0, AT, t_eval=tg, tol=tol)
        ok = res.ok
        ff = Feedforward.from_inverse(inv, res, FEEDFORWARD_DT) if ok else None
        info = dict(res.info)
        info["max_output_residual"] = (float(np.max(res.residual_position)) if ok
                                       else float("nan"))
        out = ParallelInverse(
            approach, method, desc, res.t, res.q, res.qd, res.u, res.y_d,
            pb.trajectory.end_effector(res.t), res.r_ee, res.e_abs, res.loop_residual,
            np.abs(inv.output.evaluate(tree, res.q, res.qd).y - res.y_d).max(axis=1)
            if ok else np.full(len(res.t), np.nan),
            zd, ff, list(system.coordinate_names), res.status, res.message, 0.0, info)
    else:
        from .inversion.stable import stable_inversion

        mc = pb.minimal
        zd = analyze(mc, G, pb.rest_outputs())
        if method == "classical":
            # a small first step: from rest the automatic one jumps across the rest phase
            # into states where the loop cannot be closed (Newton of Eq. (26)-(29) fails)
            r = classical_inversion(mc, G, pb.rigid_trajectory, t_eval=tf, rtol=rtol,
                                    atol=atol, first_step=1e-4)
        else:
            r = stable_inversion(mc, G, pb.rigid_trajectory, tol=tol, t_eval=tf)
        info = dict(r.info)
        if r.ok:
            part = mc.partition(r.q, r.qd)
            q, qd = part.q, part.qd
            ff = Feedforward(tf, r.u, q[:, [0, 1]], qd[:, [0, 1]])
            q, qd, u = q[::step], qd[::step], r.u[::step]
            r_ee = tree.point(q, qd).r
            r_d = pb.trajectory.end_effector(tg)
            e_abs = np.linalg.norm(r_d - r_ee, axis=1)
            loop = np.abs(system.constraints(q).c).max(axis=1)
            y = mc.independent_of(q)[:, :2] + mc.independent_of(q)[:, 2:] @ G.T
            out_res = np.abs(y - r.y[::step]).max(axis=1)
        else:
            nT = tg.size
            q = qd = np.full((nT, system.f), np.nan)
            u = np.full((nT, 2), np.nan)
            r_ee = np.full((nT, 2), np.nan)
            r_d = pb.trajectory.end_effector(tg)
            e_abs = np.full(nT, np.inf)
            loop = out_res = np.full(nT, np.nan)
            ff = None
        out = ParallelInverse(
            approach, method, desc, tg, q, qd, u, pb.rigid_trajectory(tg)[0], r_d, r_ee,
            e_abs, loop, out_res, zd, ff, list(system.coordinate_names), r.status,
            r.message, 0.0, info)
    out.seconds = time.perf_counter() - t_start
    out.info["gamma"] = G.tolist()
    return out


def verify_parallel(problem: ParallelProblem, inverse: ParallelInverse, *,
                    gains: CarPID | None = _DEFAULT_GAINS, rtol: float = SIM_RTOL,
                    atol: float = SIM_ATOL) -> ParallelSimulation:
    """The verification simulation (relocate.simulation.loops, formulation
    ``partitioning``: |c| at the Newton tolerance): the DAE Eq. (25) driven by the
    inverse model's u_d plus the car PID, from its initial state, on its output grid;
    the end-effector error against the desired path."""
    if not inverse.ok or inverse.feedforward is None:
        raise ValueError(f"the inverse model did not succeed ({inverse.status}: "
                         f"{inverse.message}); nothing to verify")
    return simulate_parallel(problem.system, inverse.feedforward, inverse.q[0],
                             inverse.qd[0], inverse.t, gains=gains,
                             trajectory=problem.trajectory, rtol=rtol, atol=atol,
                             minimal=problem.minimal)


# ------------------------------------------------------------------ cases
def optimize_weights(problem: ParallelProblem | None = None, swarm: dict | None = None,
                     callback=None, checkpoint=None):
    """Case P2's output relocation: relocate.relocation.swarm.particle_swarm over the weights in
    [-1, 1] with the two-step criterion of relocate.relocation.weights.WeightsObjective.

    ``swarm``: particles, iterations, seed, workers (default P2_SWARM). Returns the
    OptimizationResult."""
    from .relocation.swarm import ParallelConfig, SwarmOptions, particle_swarm
    from .relocation.weights import WeightsObjective

    pb = ParallelProblem.build() if problem is None else problem
    o = dict(P2_SWARM if swarm is None else swarm)
    workers = int(o.pop("workers", 1) or 1)
    backend = o.pop("backend", "loky")
    objective = WeightsObjective(pb.spec, -1.0, 1.0, frame=pb.frame)
    return particle_swarm(objective, objective.lower, objective.upper, SwarmOptions(**o),
                          parallel=ParallelConfig(workers=workers, backend=backend),
                          callback=callback, checkpoint=checkpoint,
                          meta={"system": pb.spec.name, "parameters": "weights"})


@dataclass
class CaseRun:
    """A case's inverse model, verification simulation and summary (``summary`` is what
    run_parallel_case returns)."""

    name: str
    inverse: ParallelInverse
    simulation: ParallelSimulation | None
    summary: dict
    optimization: object = None


def summarize(inverse: ParallelInverse, simulation: ParallelSimulation | None) -> dict:
    """The numbers of an inverse model and its verification (JSON-able).

    Keys: ``verdict``, ``margin`` (largest Re of the zero dynamics, 1/s), ``eigenvalues``
    (start configuration, [re, im]), ``status``, ``message``, ``max_e_abs_m`` (the
    simulation's max e_abs; None without a successful simulation), ``max_e_inverse_m``
    (Eq. (20) on the inverse model), ``peak_input`` ([F1, F2] peaks, N: of the
    simulation's total input when simulated, as in relocate.cases, else of u_d),
    ``peak_feedforward`` (of u_d), ``max_constraint_residual`` (largest |c| and
    |y - y_d| of the inverse model and |c| of the simulation including the drift, m),
    ``max_constraint_residual_inverse``, ``max_constraint_residual_simulation``,
    ``inversion`` (solver info) and ``simulation`` (its info).
    """
    from .report import to_jsonable

    zd = inverse.zero_dynamics
    ok = inverse.ok
    out = {
        "verdict": zd.verdict,
        "margin": float(zd.margin),
        "eigenvalues": zd.eigenvalues[0],
        "status": inverse.status,
        "message": inverse.message,
        "approach": inverse.approach,
        "method": inverse.method,
        "output": inverse.output,
        "max_e_abs_m": None,
        "max_e_inverse_m": inverse.max_error if ok else None,
        "peak_input": inverse.peak_input if ok else None,
        "peak_feedforward": inverse.peak_input if ok else None,
        "max_constraint_residual": inverse.max_constraint_residual if ok else None,
        "max_constraint_residual_inverse": inverse.max_constraint_residual if ok else None,
        "max_constraint_residual_simulation": None,
        "inverse_seconds": inverse.seconds,
        "inversion": {k: v for k, v in inverse.info.items() if k != "gamma"},
        "gamma": inverse.info.get("gamma"),
    }
    if inverse.method == "stable":
        out["bvp"] = {k: inverse.info.get(k) for k in
                      ("tol", "residual", "bc_residual", "nodes", "mesh_nodes",
                       "residual_ends", "continuation_steps") if k in inverse.info}
    if simulation is not None:
        out["simulation"] = {**simulation.info, "status": simulation.status,
                             "message": simulation.message}
        if simulation.ok:
            r_sim = simulation.max_constraint_residual
            out.update(max_e_abs_m=simulation.max_error,
                       max_e_ip_m=float(np.abs(simulation.e_ip).max()),
                       max_e_op_m=float(np.abs(simulation.e_op).max()),
                       peak_input=[float(v) for v in np.abs(simulation.u).max(axis=0)],
                       max_constraint_residual_simulation=r_sim,
                       max_constraint_residual=max(out["max_constraint_residual"], r_sim))
        else:
            out.update(status="simulation_failed", message=simulation.message)
    return to_jsonable(out)


def solve_parallel_case(name: str, problem: ParallelProblem | None = None, *,
                        simulate: bool = True, swarm: dict | None = None,
                        weights=None, callback=None) -> CaseRun:
    """Run case ``name`` (P1-P4 of PARALLEL_CASES): inverse model, verification, summary.

    Parameters
    ----------
    name : ``P1`` ... ``P4`` (PARALLEL_CASES)
    problem : ParallelProblem (default: the preset)
    simulate : run the verification simulation
    swarm : P2's particle swarm settings (default P2_SWARM)
    weights : P2 only: skip the optimisation and use these weights
    callback : P2's per-iteration callback (relocate.relocation.swarm.IterationInfo)

    Returns
    -------
    CaseRun; ``summary`` has the keys of relocate.cases.run_case's table (``case``,
    ``verdict``, ``max_e_abs_m`` of the verification simulation, ``peak_input`` in N,
    ``seconds`` of the whole case including P2's optimisation, ``status``, ``message``)
    plus ``max_constraint_residual`` (m) and the details of ``summarize``, ``title``,
    ``paper`` and, for P2, ``weights`` and ``optimization``.
    """
    if name not in PARALLEL_CASES:
        raise KeyError(f"unknown case {name!r}; cases: {', '.join(PARALLEL_CASES)}")
    c = PARALLEL_CASES[name]
    t_start = time.perf_counter()
    pb = ParallelProblem.build() if problem is None else problem
    opt = None
    output = c["output"]
    extra: dict = {}
    if output == "optimized":
        if weights is None:
            sw = dict(P2_SWARM if swarm is None else swarm)
            opt = optimize_weights(pb, sw, callback)
            weights = opt.best_parameters
            extra["optimization"] = {
                "best_cost_m": float(opt.best_cost), "iterations_run": opt.iterations_run,
                "seconds": opt.seconds, "swarm": sw,
                "history": [{k: h[k] for k in ("iteration", "best_cost", "feasible_fraction",
                                                "seconds")} for h in opt.history]}
        output = {"weights": np.asarray(weights, float).tolist()}
        extra["weights"] = output["weights"]
    inv = invert_parallel(pb, output, c["method"], c["approach"])
    sim = verify_parallel(pb, inv) if simulate and inv.ok else None
    summary = {"case": name, **summarize(inv, sim), "output": c["output"],
               "title": c["title"], "paper": c["paper"], **extra}
    summary["seconds"] = time.perf_counter() - t_start
    return CaseRun(name, inv, sim, summary, opt)


def run_parallel_case(name: str, **kwargs) -> dict:
    """The summary dict of case ``name`` (see solve_parallel_case): keys ``case``,
    ``verdict``, ``max_e_abs_m``, ``peak_input``, ``seconds``,
    ``max_constraint_residual``, ``status``, ``message`` and the details."""
    return solve_parallel_case(name, **kwargs).summary


def run_parallel_cases(names=None, problem: ParallelProblem | None = None,
                       **kwargs) -> list[dict]:
    """Summaries of several cases (default all of PARALLEL_CASES), sharing one model."""
    pb = ParallelProblem.build() if problem is None else problem
    return [run_parallel_case(n, problem=pb, **kwargs)
            for n in (names or list(PARALLEL_CASES))]


#: keys of every row of ``relocate cases parallel --json``: relocate.commands.cases'
#: TABLE_KEYS plus the largest constraint residual
TABLE_KEYS = ("case", "verdict", "max_e_abs_m", "peak_input", "seconds",
              "max_constraint_residual")


def format_parallel_table(rows: list[dict]) -> str:
    """A plain-text table of case summaries (one line per case, then the notes)."""
    head = ("case", "verdict", "max e_abs [mm]", "peak F [N]", "max |c| [m]", "seconds",
            "status")

    def mm(x):
        return "-" if x is None else f"{1e3 * x:.4g}"

    lines = []
    for r in rows:
        peak = ("-" if r.get("peak_input") is None
                else ", ".join(f"{v:.3g}" for v in r["peak_input"]))
        res = r.get("max_constraint_residual")
        lines.append((r["case"], r["verdict"], mm(r.get("max_e_abs_m")), peak,
                      "-" if res is None else f"{res:.2g}", f"{r['seconds']:.1f}",
                      r["status"]))
    widths = [max(len(h), *(len(x[i]) for x in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*x) for x in lines]
    notes = [f"{r['case']}: {r['message']}" for r in rows if r.get("message")]
    notes += [f"{r['case']}: weights {', '.join(f'{w:.4g}' for w in r['weights'])}"
              for r in rows if r.get("weights")]
    return "\n".join(out + ([""] + notes if notes else []))


# ------------------------------------------------------------------ export
def parallel_columns(system, inverse: ParallelInverse,
                     simulation: ParallelSimulation | None = None) -> dict:
    """Time series of an inverse model (and its verification simulation) as ordered
    columns for relocate.report.write_csv.

    Order: CSV_HEAD = ``t``, the inputs ``F1``, ``F2`` (u_d, N), the car positions and
    rates ``s1``, ``s2``, ``s1_dot``, ``s2_dot`` (m, m/s), the desired end-effector
    ``x_d``, ``y_d`` (m), the arm angles ``alpha``, ``beta`` (rad); the elastic
    coordinates ``qe1..qeN`` (the long arm's first, then the short arm's, as in q); the
    inverse model's end-effector ``x``, ``y`` (full deformed kinematics); with a
    simulation ``x_sim``, ``y_sim``, ``e_abs`` and then ``e_ip``, ``e_op`` (m).
    """
    q, qd = inverse.q, inverse.qd
    cols = {"t": inverse.t, "F1": inverse.u[:, 0], "F2": inverse.u[:, 1],
            "s1": q[:, 0], "s2": q[:, 1], "s1_dot": qd[:, 0], "s2_dot": qd[:, 1],
            "x_d": inverse.r_d[:, 0], "y_d": inverse.r_d[:, 1],
            "alpha": q[:, 2], "beta": q[:, 3]}
    for j in range(system.n_e):
        cols[f"qe{j + 1}"] = q[:, system.n_r + j]
    cols["x"], cols["y"] = inverse.r_ee[:, 0], inverse.r_ee[:, 1]
    if simulation is not None:
        cols["x_sim"], cols["y_sim"] = simulation.r_ee[:, 0], simulation.r_ee[:, 1]
        cols["e_abs"] = simulation.e_abs
        cols["e_ip"], cols["e_op"] = simulation.e_ip, simulation.e_op
    return cols


def parallel_output_from_file(path) -> dict:
    """An output from a JSON file: ``{"weights": [...]}`` (Eq. (57)) or
    ``{"gamma": [[...]]}`` (Eq. (34)); ValueError / FileNotFoundError with a one-line
    message."""
    data = read_output_file(path)
    if not isinstance(data, dict) or len({"weights", "gamma"} & set(data)) != 1:
        raise ValueError(f'{path}: expected an object {{"weights": [...]}} or '
                         '{"gamma": [[...], [...]]}')
    return {k: data[k] for k in ("weights", "gamma") if k in data}


def parallel_output_choice(choice: str):
    """``--output`` of ``relocate invert parallel``: ``rigid``, ``exact``, ``geometric``
    or a .json file (parallel_output_from_file)."""
    if choice in ("rigid", "exact", "geometric"):
        return choice
    if not str(choice).endswith(".json"):
        raise ValueError(f"--output must be rigid, exact, geometric or a .json file, not "
                         f"{choice!r}")
    return parallel_output_from_file(choice)


def run_parallel_inversion(output, method: str = "classical", approach: str | None = None,
                           *, spec=None, simulate: bool = False, csv_path=None,
                           json_path=None, plot_path=None, tol: float = BVP_TOL) -> dict:
    """One inverse model of the parallel manipulator with its artifacts (the work behind
    ``relocate invert parallel``).

    Parameters
    ----------
    output : as for invert_parallel (``rigid``, ``exact``, ``geometric``, a dict)
    method, approach : as for invert_parallel
    spec : the parallel manipulator's spec (default: the preset)
    simulate : run the verification simulation
    csv_path : write parallel_columns (relocate.report.write_csv)
    json_path : write the summary (relocate.report.write_json)
    plot_path : plot e_ip, e_op, e_abs (mm) of the simulation (or of the inverse model)
    tol : BVP tolerance

    Returns
    -------
    JSON-able summary (summarize plus ``system``, ``seconds``, ``artifacts``). A failed
    inversion is a summary with its status, not an exception.
    """
    from .report import plot_errors, write_csv, write_json
    from .simulation import path_errors

    t0 = time.perf_counter()
    pb = ParallelProblem.build(spec)
    inv = invert_parallel(pb, output, method, approach, tol=tol)
    sim = verify_parallel(pb, inv) if simulate and inv.ok else None
    summary = {"system": pb.spec.name, **summarize(inv, sim)}
    artifacts = []
    if inv.ok:
        if csv_path:
            write_csv(csv_path, parallel_columns(pb.system, inv, sim if sim is not None
                                                 and sim.ok else None))
            artifacts.append(str(csv_path))
        if plot_path:
            if sim is not None and sim.ok:
                e, what = (sim.e_ip, sim.e_op, sim.e_abs), "verification simulation"
            else:
                e = path_errors(inv.r_d, inv.r_ee, pb.trajectory.path.direction)
                what = "inverse model"
            plot_errors(inv.t, *e, plot_path,
                        f"{pb.spec.name}, {inv.approach}, {inv.method}: {what}")
            artifacts.append(str(plot_path))
    summary["artifacts"] = artifacts
    summary["seconds"] = time.perf_counter() - t0
    if json_path:
        write_json(json_path, summary)
    return summary


def format_parallel_inversion(summary: dict) -> str:
    """The text ``relocate invert parallel`` prints for a run_parallel_inversion summary."""
    def mm(x):
        return "-" if x is None else f"{1e3 * x:.4g} mm"

    out = summary["output"]
    label = (f"weights {', '.join(f'{w:.4g}' for w in out['weights'])} ({out['frame']})"
             if "weights" in out else "Gamma (Eq. (34))")
    lines = [f"{summary['system']}: output {label}, {summary['approach']} approach, "
             f"{summary['method']} inversion",
             f"zero dynamics: {summary['verdict']} (largest Re = {summary['margin']:.4g} 1/s)"]
    if summary["status"] not in ("ok", "simulation_failed"):
        return "\n".join(lines)
    pf = summary["peak_feedforward"]
    lines.append(f"inverse model: max e (Eq. 20) = {mm(summary['max_e_inverse_m'])}, peak "
                 f"u_d = F1 {pf[0]:.4g} N, F2 {pf[1]:.4g} N, max constraint residual "
                 f"{summary['max_constraint_residual_inverse']:.2g} m")
    if "bvp" in summary:
        b = summary["bvp"]
        nodes = b.get("nodes", b.get("mesh_nodes"))
        lines.append(f"BVP: residual {b.get('residual', float('nan')):.2g} (tol "
                     f"{b.get('tol')}), {nodes} mesh nodes")
    if summary.get("max_e_abs_m") is not None:
        pk = summary["peak_input"]
        lines.append(f"simulation (u_d + car PID): max e_abs {mm(summary['max_e_abs_m'])}, "
                     f"e_ip {mm(summary['max_e_ip_m'])}, e_op {mm(summary['max_e_op_m'])}, "
                     f"peak forces F1 {pk[0]:.4g} N, F2 {pk[1]:.4g} N, max |c| "
                     f"{summary['max_constraint_residual_simulation']:.2g} m")
    return "\n".join(lines)
