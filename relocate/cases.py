"""The reference cases of the serial manipulator (shared/spec/REFERENCE.md sec. 1, paper
Sec. 4) as data, and a runner that reproduces them on the project's model.

A case is an output (a factory giving Gamma for a built system and its trajectory) and an
inversion method. ``run_case`` builds the system, analyses the zero dynamics at the rest
configurations, computes the inverse model, runs the verification simulation (feedforward
plus joint PID, relocate.simulation.tree) and reports the maxima. More cases (S3 from the
optimizer) are added with ``register_case``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .inversion.classical import classical_inversion
from .inversion.stable import STABLE_TOL, stable_inversion
from .kinematics import KinematicTrajectory
from .outputs import geometric_gamma
from .simulation.tree import PID_BANDWIDTH_HZ, SIM_RTOL, simulate
from .systems import resolve
from .trajectory import PathTrajectory, StraightLine
from .zero_dynamics import analyze

__all__ = ["Case", "CASES", "register_case", "get_case", "run_case", "scaled_path",
           "inversion_columns", "run_inversion_request", "METHODS"]

METHODS = ("classical", "stable")

#: factory(system, trajectory) -> Gamma (m, f_e)
GammaFactory = Callable[[object, object], np.ndarray]


@dataclass(frozen=True)
class Case:
    """A reference case: ``gamma(system, trajectory)`` gives the output matrix of
    y = q_r + Gamma q_e (Eq. (6)), ``method`` the inversion (``classical`` or ``stable``);
    ``output`` a short name of the output, ``paper`` the paper's result for comparison;
    ``path_scale`` shortens the spec's straight test path to that fraction of its length
    (same start point and timing; 1.0 is the spec's path)."""

    name: str
    gamma: GammaFactory
    method: str
    output: str = ""
    description: str = ""
    paper: str = ""
    path_scale: float = 1.0


def _collocated(system, trajectory):
    return np.zeros((system.n_r, system.n_e))


def _geometric(system, trajectory):
    return geometric_gamma(system)


#: the registered cases, in table order
CASES: dict[str, Case] = {}


def register_case(name: str, factory: GammaFactory | Case, method: str = "classical", *,
                  output: str = "", description: str = "", paper: str = "",
                  path_scale: float = 1.0, replace: bool = False) -> Case:
    """Add a case to the registry (``relocate cases`` lists every registered case).

    Parameters
    ----------
    name : the case's name, e.g. ``"S3"``
    factory : callable(system, trajectory) -> Gamma (m, f_e), or a ready Case
    method : ``classical`` or ``stable`` inversion
    output, description, paper : labels for tables
    path_scale : fraction of the spec's test path (see Case)
    replace : allow replacing an existing case of that name
    """
    case = factory if isinstance(factory, Case) else Case(name, factory, method, output,
                                                          description, paper, path_scale)
    if case.method not in METHODS:
        raise ValueError(f"case {name!r}: method must be one of {METHODS}, not {case.method!r}")
    if name in CASES and not replace:
        raise ValueError(f"case {name!r} is already registered (replace=True to override)")
    CASES[name] = case
    return case


def get_case(name: str) -> Case:
    """The registered case ``name`` (KeyError listing the known ones)."""
    try:
        return CASES[name]
    except KeyError:
        raise KeyError(f"unknown case {name!r}; cases: {', '.join(CASES)}") from None


register_case("S1", _collocated, "classical", output="collocated (Gamma = 0)",
              description="collocated output y = q_r, classical inversion",
              paper="minimum phase; several cm")
register_case("S2", _geometric, "stable", output="geometric Gamma, Eq. (13)-(16)",
              description="linearly combined output from geometry, stable inversion (BVP)",
              paper="non-minimum phase; < 0.1 mm")
register_case(
    "S2-0.97", lambda system, trajectory: 0.97 * geometric_gamma(system), "stable",
    output="0.97 x geometric Gamma",
    description="the geometric Gamma scaled by 0.97: non-minimum phase with the same "
    "eigenvalue splitting at both ends, and an inverse model that exists along the whole "
    "path (for the geometric Gamma itself the decoupling matrix turns singular along the "
    "bounded solution), stable inversion", paper="(not in the paper)")


#: Swarm of case S3 (paper Sec. 4: 100 particles; bounds +/- 20 % around Eq. (22)).
S3_OPTIONS = {"particles": 100, "iterations": 50, "seed": 1}


def _optimized(system, trajectory, **options):
    """Gamma of case S3: the particle swarm over the non-zero entries of the geometric
    Gamma within +/- 20 % (relocate.relocation.swarm), two-step criterion of Sec. 3.2."""
    from .relocation.criterion import SerialObjective
    from .relocation.swarm import SwarmOptions, particle_swarm

    objective = SerialObjective(system.spec)
    lo, hi = objective.bounds
    res = particle_swarm(objective, lo, hi, SwarmOptions(**(S3_OPTIONS | options)))
    return objective.parameterization.gammas(res.best_parameters)[0]


register_case("S3", _optimized, "classical", output="Gamma from PSO, +/-20 % (100 particles)",
              description="optimized linearly combined output (minimum phase), classical "
              "inversion", paper="minimum phase; about 0.28 mm")


def scaled_path(trajectory: PathTrajectory, scale: float) -> PathTrajectory:
    """The trajectory along the first ``scale`` of its straight path (same start, timing
    and horizon)."""
    if scale == 1.0:
        return trajectory
    p = trajectory.path
    start = np.asarray(p.start, float)
    end = start + scale * (np.asarray(p.end, float) - start)
    return dataclasses.replace(trajectory, path=StraightLine(tuple(start), tuple(end), p.t0, p.tf))


def run_case(name: str, system="serial", modes: int | None = None,
             reduction: str | None = None, *, tol: float = STABLE_TOL,
             sim_rtol: float = SIM_RTOL, grid_dt: float = 1e-3,
             bandwidth_hz: float = PID_BANDWIDTH_HZ, feedback: bool = True,
             keep: bool = False) -> dict:
    """Run one registered case on a serial system and report its numbers.

    Parameters
    ----------
    name : a registered case (``S1``, ``S2``, ...)
    system : preset name or spec path (or a ManipulatorSpec), see relocate.systems.resolve
    modes, reduction : shape functions per elastic part and the reduction (bare, arm)
    tol : BVP tolerance of the stable inversion
    sim_rtol : relative tolerance of the verification simulation
    grid_dt : output grid of the inverse model, the knots of the u_d spline (s)
    bandwidth_hz, feedback : joint PID of the verification simulation
    keep : also return the InversionResult and SimulationResult objects (keys
        ``inversion_result``, ``simulation_result``; not JSON-able)

    Returns
    -------
    dict with ``case``, ``verdict`` (zero dynamics at the start and end rest
    configurations), ``max_e_abs_m`` (verification simulation; None when the inversion
    failed), ``peak_input`` (per input, N m, of the simulation's total input, or of u_d
    when there is no simulation), ``seconds`` (wall time of the whole case), and details:
    ``status``, ``message``, ``method``, ``output``, ``max_e_ip_m``, ``max_e_op_m``,
    ``max_e_inverse_m`` (Eq. (20) on the inverse model), ``margin``, ``eigenvalues_start``,
    ``feedback_share``, ``inversion`` info, ``simulation`` info, ``Gamma``, ``modes``,
    ``reduction``, ``system``.
    """
    t0 = time.perf_counter()
    case = get_case(name)
    spec = resolve(system, modes=modes, reduction=reduction)
    sysm = spec.build()
    traj = scaled_path(KinematicTrajectory.from_spec(spec, sysm), case.path_scale)
    G = np.asarray(case.gamma(sysm, traj), float)
    zd = analyze(sysm, G, [traj.rest("start"), traj.rest("end")])
    T = traj.horizon
    t_eval = np.linspace(0.0, T, int(round(T / grid_dt)) + 1)
    if case.method == "stable":
        inv = stable_inversion(sysm, G, traj, tol=tol, t_eval=t_eval)
    else:
        inv = classical_inversion(sysm, G, traj, t_eval=t_eval)
    out = {
        "case": case.name, "verdict": zd.verdict, "max_e_abs_m": None, "peak_input": None,
        "seconds": None, "status": inv.status, "message": inv.message,
        "method": case.method, "output": case.output, "system": spec.name,
        "modes": spec.modes, "reduction": spec.reduction, "margin": zd.margin,
        "eigenvalues_start": [[float(z.real), float(z.imag)] for z in zd.eigenvalues[0]],
        "Gamma": G.tolist(), "inversion": inv.info, "paper": case.paper,
    }
    sim = None
    if inv.ok:
        out["max_e_inverse_m"] = float(inv.end_effector_error(sysm, traj).max())
        out["peak_input"] = np.abs(inv.u).max(axis=0).tolist()
        sim = simulate(sysm, inv, traj, feedback=feedback, bandwidth_hz=bandwidth_hz,
                       rtol=sim_rtol)
        out["simulation"] = {k: v for k, v in sim.summary().items() if k != "atol"}
        if sim.ok:
            out.update(max_e_abs_m=sim.max_e_abs,
                       max_e_ip_m=float(np.abs(sim.e_ip).max()),
                       max_e_op_m=float(np.abs(sim.e_op).max()),
                       peak_input=np.abs(sim.u).max(axis=0).tolist(),
                       feedback_share=sim.feedback_share.tolist())
        else:
            out.update(status="simulation_failed", message=sim.message)
    out["seconds"] = time.perf_counter() - t0
    if keep:
        out["inversion_result"], out["simulation_result"] = inv, sim
    return out


def _joint_names(n_r: int) -> list[str]:
    return ["alpha", "beta"] if n_r == 2 else [f"q{i + 1}" for i in range(n_r)]


def inversion_columns(system, inv, trajectory, sim=None) -> dict:
    """Time series of an inverse model (and its verification simulation) as ordered
    columns for CSV export.

    Order: ``t``, the inputs ``T1..Tm`` (u_d, N m), the joint angles (``alpha``, ``beta``
    for two joints, rad) and rates (``alpha_dot``, ``beta_dot``), the desired end-effector
    ``x_d``, ``y_d`` (m), the elastic coordinates ``qe1..qeN``, the inverse model's
    end-effector ``x``, ``y`` (full deformed kinematics), and with a simulation
    ``x_sim``, ``y_sim``, ``e_ip``, ``e_op``, ``e_abs`` (m).
    """
    n_r = system.n_r
    names = _joint_names(n_r)
    r_d = trajectory.end_effector(inv.t)
    r = inv.end_effector(system)
    cols = {"t": inv.t}
    for i in range(system.m):
        cols[f"T{i + 1}"] = inv.u[:, i]
    for i, nm in enumerate(names):
        cols[nm] = inv.q[:, i]
    for i, nm in enumerate(names):
        cols[f"{nm}_dot"] = inv.qd[:, i]
    cols["x_d"], cols["y_d"] = r_d[:, 0], r_d[:, 1]
    for j in range(system.n_e):
        cols[f"qe{j + 1}"] = inv.q[:, n_r + j]
    cols["x"], cols["y"] = r[:, 0], r[:, 1]
    if sim is not None:
        cols["x_sim"], cols["y_sim"] = sim.r_sim[:, 0], sim.r_sim[:, 1]
        cols["e_ip"], cols["e_op"], cols["e_abs"] = sim.e_ip, sim.e_op, sim.e_abs
    return cols


def _request_gamma(output, system) -> tuple[np.ndarray, str]:
    from .inversion.normal_form import check_gamma

    if output == "rigid":
        return np.zeros((system.n_r, system.n_e)), "rigid"
    if output == "geometric":
        return geometric_gamma(system), "geometric"
    if isinstance(output, dict) and "gamma" in output:
        G = check_gamma(system, output["gamma"])
        if G.ndim != 2:
            raise ValueError("output.gamma must be one matrix (m, f_e)")
        return G, "gamma"
    raise ValueError(f"output {output!r} is not a linearly combined output of a serial "
                     "manipulator: use 'rigid', 'geometric' or {'gamma': [[...]]} (weights "
                     "and 'exact' belong to the servo-constraint inversion)")


def run_inversion_request(request: dict, workdir) -> dict:
    """Run an ``invert`` job request (relocate.tasks) for a serial manipulator.

    Parameters
    ----------
    request : dict with ``system`` (preset name, spec dict or path), ``modes``,
        ``reduction``, ``output`` (``rigid``, ``geometric`` or ``{"gamma": [[...]]}``),
        ``method`` (``classical`` or ``stable``), ``simulate`` (bool), optional ``tol``
        (BVP) and ``grid_dt`` (output grid, s)
    workdir : folder for the artifacts: ``inversion.csv`` (inversion_columns) and
        ``error.png`` (e_ip, e_op, e_abs in mm; of the simulation when run, else of the
        inverse model)

    Returns
    -------
    JSON-able dict: ``verdict``, ``margin``, ``eigenvalues`` (start, [re, im]),
    ``status``, ``message``, ``method``, ``output``, ``Gamma``, ``max_e_inverse_m``
    (Eq. (20)), ``peak_input``, ``inversion`` (solver info), ``simulation`` (summary, when
    run), ``max_e_abs_m``, ``artifacts``, ``seconds``. A failed inversion (diverged,
    singular decoupling, solver failure) is a result with its status, not an exception.

    Raises
    ------
    ValueError for a bad request (unknown output, Gamma of the wrong shape, trajectory
    outside the workspace).
    """
    from pathlib import Path

    from .report import plot_errors, to_jsonable, write_csv
    from .simulation import path_errors

    t0 = time.perf_counter()
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    method = request.get("method", "classical")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, not {method!r}")
    spec = resolve(request.get("system", "serial"), modes=request.get("modes"),
                   reduction=request.get("reduction"))
    system = spec.build()
    traj = KinematicTrajectory.from_spec(spec, system)
    G, label = _request_gamma(request.get("output", "geometric"), system)
    dt = float(request.get("grid_dt", 1e-3))
    T = traj.horizon
    t_eval = np.linspace(0.0, T, int(round(T / dt)) + 1)
    traj(t_eval)  # WorkspaceError (a ValueError) before any work
    zd = analyze(system, G, [traj.rest("start"), traj.rest("end")])
    if method == "stable":
        inv = stable_inversion(system, G, traj, tol=float(request.get("tol", STABLE_TOL)),
                               t_eval=t_eval)
    else:
        inv = classical_inversion(system, G, traj, t_eval=t_eval)
    out = {"system": spec.name, "modes": spec.modes, "reduction": spec.reduction,
           "output": label, "Gamma": G, "method": method, "verdict": zd.verdict,
           "margin": zd.margin, "eigenvalues": zd.eigenvalues[0], "status": inv.status,
           "message": inv.message, "inversion": inv.info, "max_e_abs_m": None,
           "artifacts": []}
    if inv.ok:
        out["max_e_inverse_m"] = float(inv.end_effector_error(system, traj).max())
        out["peak_input"] = np.abs(inv.u).max(axis=0)
        sim = None
        if request.get("simulate"):
            sim = simulate(system, inv, traj)
            out["simulation"] = sim.summary()
            if sim.ok:
                out["max_e_abs_m"] = sim.max_e_abs
                out["peak_input"] = np.abs(sim.u).max(axis=0)
            else:
                out.update(status="simulation_failed", message=sim.message)
                sim = None
        write_csv(workdir / "inversion.csv", inversion_columns(system, inv, traj, sim))
        if sim is not None:
            e, what = (sim.e_ip, sim.e_op, sim.e_abs), "verification simulation"
        else:
            e = path_errors(traj.end_effector(inv.t), inv.end_effector(system),
                            traj.path.direction)
            what = "inverse model"
        plot_errors(inv.t, *e, workdir / "error.png", f"{spec.name}, {label}, {method}: {what}")
        out["artifacts"] = ["inversion.csv", "error.png"]
    out["seconds"] = time.perf_counter() - t0
    return to_jsonable(out)
