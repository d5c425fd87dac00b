"""The feedforward methods side by side on one plant, its test trajectory and the same
verification: the project's simulation with the joint (car) PID, and optionally the
independent engine (relocate.verify), open loop and with the PID.

Methods (``METHODS``):

``rigid``
    rigid computed torque: the inverse model of the collocated output (Gamma = 0 or
    w = 0), classical, which keeps the joints on the rigid inverse kinematics (S1, P1);
``zv``, ``zvd``, ``ei``
    the rigid computed torque of the reference shaped by that shaper
    (relocate.baselines.shaping), tuned to the collocated output's lowest modes;
``relocation``
    the swarm's output (case S3 for a tree, P2 for a machine with loops) or a given
    Gamma / w, classical inversion;
``exact``
    the stable inversion of the exact output where the plant has it (w = 1 on a machine
    with loops, P4), else of its linearization (the geometric Gamma of a tree, S2);
``ocp``
    the optimal-control feedforward (relocate.baselines.ocp).

Every method gives a feedforward CSV with the columns of ``relocate invert --csv``, a
table row (``ROW_KEYS``) and its e_abs(t) for the figure (relocate.baselines.report).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..cases import solve_case
from ..defaults import COMPARE_METHODS
from ..plant.base import INVERSE_DT
from ..plant.loops import FEEDFORWARD_DT
from ..report import write_csv
from .feedforward import feedforward_inverse
from .ocp import OCPOptions, OCPUnavailable, ocp_refusal
from .shaping import NotShapeable, design_modes, make_shaper, shaped_plant

__all__ = ["METHODS", "ROW_KEYS", "CompareOptions", "MethodRun", "check_methods",
           "run_method", "run_comparison", "refine_ocp", "engine_check",
           "import_collocation"]

#: the methods in table order
METHODS = COMPARE_METHODS
#: the keys of every row (``compute_seconds``: the feedforward's own work, without the
#: verification; a relocation row adds ``swarm_seconds`` and ``inversion_seconds``)
ROW_KEYS = ("method", "label", "status", "message", "max_e_abs_m", "max_e_inverse_m",
            "engine_open_loop_m", "engine_pid_m", "peak_input", "time_added_s",
            "actuation_s", "compute_seconds")
#: a feedforward counts as acting where |u - u(0)| exceeds this share of its peak:
#: ``actuation_s`` is [first - t0, last - tf] of those times (negative first - t0: the
#: pre-actuation; positive last - tf: the post-actuation)
ACTIVE_SHARE = 1e-3


@dataclass(frozen=True)
class CompareOptions:
    """``methods`` to run; ``engine`` ``"exudyn"`` to replay each feedforward in the
    independent engine (None: the project's simulation only) with ``engine_elements``
    ANCF elements per part and time step ``engine_step``; ``shaper_modes`` (1 or 2)
    modes shaped; ``relocation`` a given output (``{"gamma": ...}`` or ``{"weights":
    ...}``) instead of the swarm, whose options ``swarm`` override the case's;
    ``relocation_seconds`` the time of the swarm that found it (if known); ``ocp`` the
    OCPOptions."""

    methods: tuple = METHODS
    engine: str | None = None
    engine_elements: int = 8
    engine_step: float = 1e-4
    shaper_modes: int = 2
    relocation: dict | None = None
    relocation_seconds: float | None = None
    swarm: dict | None = None
    ocp: OCPOptions = field(default_factory=OCPOptions)


@dataclass
class MethodRun:
    """One method's inverse model (relocate.plant.Inverse, on ``plant``: the shaped
    methods' have the shaped motion), its verification ``simulation`` (or None), the
    table ``row`` and the engine's error series (``engine``: open_loop, pid)."""

    method: str
    plant: object
    inverse: object
    simulation: object
    row: dict
    engine: dict = field(default_factory=dict)


def check_methods(methods) -> tuple:
    """The methods as a tuple; ValueError naming an unknown one and listing the known."""
    methods = tuple(methods)
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; methods: {', '.join(METHODS)}")
    if not methods:
        raise ValueError(f"no method given; methods: {', '.join(METHODS)}")
    return methods


def _row(method, label, plant, inv, sim, seconds, extra=None, time_added=0.0) -> dict:
    tr = plant.trajectory
    row = {"method": method, "label": label, "status": inv.status,
           "message": inv.message, "max_e_abs_m": None,
           "max_e_inverse_m": inv.max_error if inv.ok else None,
           "engine_open_loop_m": None, "engine_pid_m": None,
           "peak_input": inv.peak_input if inv.ok else None,
           "time_added_s": float(time_added), "actuation_s": None,
           "compute_seconds": float(seconds), **(extra or {})}
    if inv.ok:
        u = np.asarray(inv.u)
        t = np.asarray(inv.t)
        peak = max(np.abs(u).max(), 1e-300)
        act = np.flatnonzero(np.any(np.abs(u - u[0]) > ACTIVE_SHARE * peak, axis=1))
        if act.size:
            row["actuation_s"] = [float(t[act[0]] - tr.t0), float(t[act[-1]] - tr.tf)]
    if sim is not None:
        row["verification_seconds"] = sim.info.get("verification_seconds")
        if sim.ok:
            row["max_e_abs_m"] = float(sim.max_e_abs)
        else:
            row.update(status="simulation_failed", message=sim.message)
    return row


def _simulate(plant, inv):
    """The verification simulation with the PID (None for a failed inverse model), its
    wall time in ``verification_seconds``."""
    if not inv.ok:
        return None
    t = time.perf_counter()
    sim = plant.simulate(inv)
    sim.info["verification_seconds"] = time.perf_counter() - t
    return sim


@dataclass
class _Refused:
    """The inverse model of a method that does not apply to the plant."""

    message: str
    status: str = "refused"
    ok: bool = False


def _refused(method, label, plant, message):
    inv = _Refused(message)
    return plant, inv, None, _row(method, label, plant, inv, None, 0.0)


def _rigid(plant, ctx, opts):
    t = time.perf_counter()
    inv = plant.invert("rigid", "classical")
    ctx["rigid"] = inv
    seconds = time.perf_counter() - t
    sim = _simulate(plant, inv)
    return plant, inv, sim, _row("rigid", "rigid computed torque (collocated output, "
                                 "classical)", plant, inv, sim, seconds)


def _shaped(name):
    def run(plant, ctx, opts):
        t = time.perf_counter()
        if "modes" not in ctx:
            ctx["modes"] = design_modes(plant, opts.shaper_modes)
        shaper = make_shaper(name, ctx["modes"]["design"])
        try:
            shaped = shaped_plant(plant, shaper)
        except NotShapeable as exc:
            return _refused(name, f"{shaper.name}-shaped reference", plant, str(exc))
        inv = shaped.invert("rigid", "classical")
        seconds = time.perf_counter() - t
        sim = _simulate(shaped, inv)
        extra = {"shaper": {"amplitudes": list(shaper.amplitudes),
                            "times_s": list(shaper.times), "modes": ctx["modes"]}}
        return shaped, inv, sim, _row(name, f"{shaper.name}-shaped reference, rigid "
                                      "computed torque", shaped, inv, sim, seconds, extra,
                                      shaper.duration)
    return run


def _relocation(plant, ctx, opts):
    t = time.perf_counter()
    if opts.relocation is not None:
        inv = plant.invert(dict(opts.relocation), "classical")
        swarm = None if opts.relocation_seconds is None else {
            "seconds": opts.relocation_seconds, "swarm": "from the given result"}
        label = "relocated output (given), classical"
    else:
        case = "P2" if plant.kind == "loops" else "S3"
        run = solve_case(case, plant, simulate=False, swarm=opts.swarm)
        inv, swarm = run.inverse, run.summary["optimization"]
        label = f"relocated output ({case}: the swarm's), classical"
    seconds = time.perf_counter() - t
    sim = _simulate(plant, inv)
    extra = {"output": inv.output, "inversion_seconds": float(inv.seconds),
             "swarm_seconds": None if swarm is None else float(swarm["seconds"]),
             "swarm": None if swarm is None else swarm["swarm"]}
    return plant, inv, sim, _row("relocation", label, plant, inv, sim, seconds, extra)


def _exact(plant, ctx, opts):
    t = time.perf_counter()
    loops = plant.kind == "loops"
    inv = plant.invert("exact" if loops else "geometric", "stable")
    seconds = time.perf_counter() - t
    sim = _simulate(plant, inv)
    label = ("exact output (w = 1), stable" if loops else
             "geometric Gamma (the linearized end-effector), stable")
    return plant, inv, sim, _row("exact", label, plant, inv, sim, seconds)


def import_collocation():
    """The OCP's solver module (relocate.baselines.collocation, CasADi), or
    OCPUnavailable saying how to install CasADi."""
    try:
        from . import collocation
    except ImportError as exc:
        raise OCPUnavailable("the optimal-control feedforward needs CasADi (with IPOPT): "
                             f"pip install 'relocate[compare]' ({exc})") from None
    return collocation


def _ocp(plant, ctx, opts):
    solve_ocp = import_collocation().solve_ocp
    why = ocp_refusal(plant)
    if why:
        return _refused("ocp", "optimal control (CasADi, IPOPT)", plant, why)
    guess = ctx.get("rigid") or plant.invert("rigid", "classical")
    sol = solve_ocp(plant, guess, opts.ocp)
    extra = {"ocp": {**opts.ocp.to_dict(), **sol.sizes, "iterations": sol.iterations,
                     "return_status": sol.return_status, "objective": sol.objective,
                     "dynamics_residual": sol.dynamics_residual,
                     "stages": sol.info.get("stages"),
                     "build_seconds": sol.build_seconds, "solve_seconds": sol.solve_seconds,
                     "warm_start_seconds": float(guess.seconds)}}
    T = float(plant.trajectory.horizon)
    tg = np.linspace(0.0, T, int(round(T / INVERSE_DT)) + 1)
    tf = np.linspace(0.0, T, int(round(T / FEEDFORWARD_DT)) + 1)
    inv = feedforward_inverse(plant, "ocp", "optimal control", tg, *sol.states(tg),
                              fine=(tf, *sol.states(tf)), status=sol.status,
                              message=sol.message, info=extra["ocp"])
    seconds = float(guess.seconds) + sol.build_seconds + sol.solve_seconds
    inv.seconds = seconds
    sim = _simulate(plant, inv)
    row = _row("ocp", "optimal control (CasADi, IPOPT), direct collocation", plant, inv,
               sim, seconds, extra)
    return plant, inv, sim, row


_RUNNERS = {"rigid": _rigid, "zv": _shaped("zv"), "zvd": _shaped("zvd"),
            "ei": _shaped("ei"), "relocation": _relocation, "exact": _exact, "ocp": _ocp}


def engine_check(plant, csv_path, opts: CompareOptions) -> dict:
    """The feedforward CSV replayed in the engine open loop and with the PID
    (relocate.verify.replay): ``open_loop`` and ``pid``, each the replay's summary with
    its error series."""
    from ..verify.feedforward import read_feedforward
    from ..verify.replay import default_gains, replay

    ff = read_feedforward(csv_path, plant.spec)
    kw = {"elements": opts.engine_elements, "step": opts.engine_step}
    return {"open_loop": replay(plant.spec, ff, gains=None, **kw),
            "pid": replay(plant.spec, ff, gains=default_gains(plant.spec, ff.q[0]), **kw)}


def run_method(plant, method: str, opts: CompareOptions, ctx: dict | None = None,
               out_dir=None) -> MethodRun:
    """Run one method on ``plant`` (module docstring): the feedforward, the project's
    simulation with the PID, the CSV ``out_dir/<method>.csv`` (when the method succeeded
    and ``out_dir`` is given) and, with ``opts.engine``, the engine's replay of that CSV.
    ``ctx`` is shared between the methods of one comparison (the rigid inverse model and
    the shapers' modes are computed once)."""
    check_methods([method])
    ctx = {} if ctx is None else ctx
    used, inv, sim, row = _RUNNERS[method](plant, ctx, opts)
    run = MethodRun(method, used, inv, sim, row)
    if inv.ok and out_dir is not None:
        path = Path(out_dir) / f"{method}.csv"
        good = sim if sim is not None and sim.ok else None
        write_csv(path, used.columns(inv, good))
        row["csv"] = path.name
        if opts.engine:
            eng = engine_check(used, path, opts)
            run.engine = {k: v.get("series") for k, v in eng.items()}
            row["engine_open_loop_m"] = eng["open_loop"].get("max_e_abs_m")
            row["engine_pid_m"] = eng["pid"].get("max_e_abs_m")
            row["engine"] = {k: {kk: vv for kk, vv in v.items() if kk not in
                                 ("series", "info")} for k, v in eng.items()}
    return run


def run_comparison(plant, options: CompareOptions | None = None, out_dir=None,
                   progress=None) -> list[MethodRun]:
    """Every method of ``options`` on ``plant``, in order (``progress(method, row)``
    after each). The OCP is warm-started from the rigid computed torque, computed once
    if ``rigid`` is among the methods."""
    opts = options or CompareOptions()
    methods = check_methods(opts.methods)
    if opts.engine not in (None, "exudyn"):
        raise ValueError(f"engine {opts.engine!r}: the independent engine is 'exudyn'")
    if opts.engine:
        from ..verify.engine import import_exudyn

        import_exudyn()
    if "ocp" in methods:
        import_collocation()
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
    ctx, runs = {}, []
    for m in methods:
        runs.append(run_method(plant, m, opts, ctx, out_dir))
        if progress is not None:
            progress(m, runs[-1].row)
    return runs



def refine_ocp(plant, dts, options: CompareOptions | None = None, out_dir=None,
               progress=None) -> list[MethodRun]:
    """The OCP on each collocation interval of ``dts`` (s), each verified like a method
    (the project's simulation with the PID, the engine with ``options.engine``): the
    convergence of the transcription under grid refinement. Each run's method is named
    ``ocp dt=<dt>``, its CSV ``dt<dt>/ocp.csv`` in ``out_dir``."""
    opts = options or CompareOptions()
    ctx = {"rigid": plant.invert("rigid", "classical")}
    runs = []
    for dt in dts:
        if not dt > 0:
            raise ValueError("the OCP's interval must be positive")
        o = replace(opts, ocp=replace(opts.ocp, dt=float(dt)))
        sub = None if out_dir is None else Path(out_dir) / f"dt{dt:g}"
        run = run_method(plant, "ocp", o, ctx, sub)
        run.method = run.row["method"] = f"ocp dt={dt:g}"
        runs.append(run)
        if progress is not None:
            progress(run.method, run.row)
    return runs
