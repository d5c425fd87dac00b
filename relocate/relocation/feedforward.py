"""Feedforward on demand: for a chosen output (a Gamma of Eq. (6) or the weights w of
Eq. (57)) and a new motion of any kind, the inverse model's u_d, q_d and qd_d on a
stated grid, the predicted end-effector error e(t) of Eq. (20) and the zero-dynamics
verdict along the motion. No swarm: one inversion.

The fast path (a tree without gravity, the end-effector or joints task) is the compiled
classical inversion (relocate.inversion.classical_states: the criterion's integrator and
step control, the states recorded at the grid's times); elsewhere the plant's own
classical inversion (solve_ivp, for a machine with loops the servo-constraints). The
built model is kept per spec (``SYSTEMS``), so that a warm server answers a new motion
of a machine it has seen without building it again.

A motion outside the workspace or through a singular pose is refused before any
integration, with its time and point (relocate.trajectory.WorkspaceError from the rigid
inverse kinematics along the path).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np

from ..inversion.classical import evaluate_inverse_model
from ..inversion.classical_states import integrate_states
from ..plant import Inverse, LoopPlant, TreePlant
from ..plant.tree import joint_names
from ..report import to_jsonable
from ..systems.motions import with_trajectory
from ..zero_dynamics import batch_margins, servo_batch_margins, verdict_of
from .criterion import ATOL, RTOL, _compiled_applies

__all__ = ["Feedforward", "feedforward", "plant_for", "motion_zero_dynamics", "units_of",
           "SYSTEMS", "ZD_NODES"]

#: configurations along a motion (t0 to tf, evenly) at which the zero dynamics are
#: linearized (frozen at rest there, Eq. (19))
ZD_NODES = 21
#: built models by spec (without its trajectory), the most recent few
SYSTEMS: dict = {}
#: plants by spec and motion (the rigid inverse kinematics along it), the most recent few
PLANTS: dict = {}
_KEEP = 4


@dataclass
class Feedforward:
    """A feedforward on demand: ``columns`` (ordered name -> (T,) array on the grid),
    ``units`` (name -> unit), ``summary`` (JSON-able: status, message, rate_hz, engine,
    max_e_inverse_m, peak_feedforward, zero_dynamics along the motion, seconds)."""

    columns: dict
    units: dict
    summary: dict
    inverse: Inverse = field(repr=False)
    plant: object = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.summary["status"] == "ok"

    def to_json(self) -> dict:
        """The JSON form: the summary, ``units`` and ``data`` (name -> list; a
        non-finite value is None)."""
        data = {k: [None if not np.isfinite(x) else x for x in v.tolist()]
                if not np.all(np.isfinite(v)) else v.tolist()
                for k, v in self.columns.items()}
        return {**self.summary, "columns": list(self.columns), "units": self.units,
                "data": data}

    def write_json(self, path) -> None:
        """The JSON form into ``path``, compact (a 1 kHz export has ~30 000 numbers)."""
        from pathlib import Path

        Path(path).write_text(json.dumps(self.to_json(), separators=(",", ":"),
                                         allow_nan=False))


def _key(spec) -> str:
    data = spec.model_dump(mode="json")
    data.pop("trajectory", None)
    return json.dumps(data, sort_keys=True)


def plant_for(spec, trajectory=None):
    """The plant of ``spec`` moving along ``trajectory`` (any kind; default the spec's
    own), its model taken from SYSTEMS when the machine was built before. Raises
    WorkspaceError (a ValueError) with the time and point where the motion leaves the
    workspace or meets a singular pose."""
    moved = spec if trajectory is None else with_trajectory(spec, trajectory)
    key = _key(spec)
    motion = (key, json.dumps(moved.trajectory.model_dump(mode="json"), sort_keys=True))
    plant = PLANTS.pop(motion, None)
    if plant is None:
        plant = _plant(spec, moved, key)
    PLANTS[motion] = plant  # a request's validation builds it, its run takes it
    while len(PLANTS) > _KEEP:
        PLANTS.pop(next(iter(PLANTS)))
    return plant


def _plant(spec, moved, key):
    system = SYSTEMS.pop(key, None)
    if system is None:
        system = spec.build()
    SYSTEMS[key] = system  # the most recent last
    while len(SYSTEMS) > _KEEP:
        SYSTEMS.pop(next(iter(SYSTEMS)))
    cls = LoopPlant if spec.loops else TreePlant
    return cls(moved, system=system)


def motion_zero_dynamics(plant, output, nodes: int = ZD_NODES) -> dict:
    """The zero dynamics of ``output`` linearized at rest at ``nodes`` configurations
    along the plant's motion (t0 to tf): ``verdict`` (``minimum_phase`` when every node
    is), ``margin`` (the largest real part, 1/s), ``worst_t`` (s) where it is, and per
    node ``t`` and ``margin``. Eq. (19) along the path."""
    traj = getattr(plant, "rigid_trajectory", plant.trajectory)
    tz = np.linspace(traj.t0, traj.tf, nodes)
    desc = plant.output(output)[0]
    if "weights" in desc:
        points = plant.trajectory.end_effector(tz)
        _, ev = servo_batch_margins(plant.family.base, np.asarray(desc["weights"])[None],
                                    points)
    else:
        G = np.asarray(desc["gamma"], float)
        system = plant.minimal if plant.kind == "loops" else plant.system
        _, ev = batch_margins(system, G, traj(tz)[0])
    per = ev[0].real.max(axis=1)
    k = int(np.argmax(per))
    return {"verdict": str(verdict_of(per[k], float(np.abs(ev[0]).max()))),
            "margin": float(per[k]), "worst_t": float(tz[k]), "t": tz.tolist(),
            "margins": per.tolist()}


def units_of(plant, names) -> dict:
    """The unit of every column name of a feedforward (docs/service.md)."""
    kinds = {}
    if plant.kind == "tree":
        for nm, b in zip(joint_names(plant.system.n_r), plant.spec.bodies, strict=False):
            kinds[nm] = b.joint.kind
    out = {}
    for n in names:
        base = n.removesuffix("_dot")
        if n == "t":
            u = "s"
        elif n[0] == "T" and n[1:].isdigit():
            u = "N m" if kinds.get(joint_names(plant.system.n_r)[int(n[1:]) - 1]) \
                != "prismatic" else "N"
        elif n[0] == "F" and n[1:].isdigit():
            u = "N"
        elif base in ("s1", "s2") or kinds.get(base) == "prismatic":
            u = "m"
        elif base in kinds or base in ("alpha", "beta"):
            u = "rad"
        elif base.startswith("qe"):
            u = "1"
        elif n in ("phi_d", "phi"):
            u = "rad"
        else:  # x_d, y_d, x, y, e
            u = "m"
        out[n] = u + ("/s" if n.endswith("_dot") and u != "1" else "")
        if n.endswith("_dot") and u == "1":
            out[n] = "1/s"
    return out


def _compiled(plant, G, t, rtol, atol) -> Inverse:
    """The compiled classical inversion of a tree's output G on the grid t."""
    system, traj = plant.system, plant.trajectory
    x, status, t_stop, nsteps = integrate_states(system, traj, G, t, rtol=rtol, atol=atol)
    info = {"integrator": "compiled Dormand-Prince 5(4)", "rtol": rtol, "atol": atol,
            "nsteps": nsteps}
    desc = {"gamma": G.tolist()}
    n_e, nT = system.n_e, t.size
    r_d = traj.end_effector(t)
    if status != 0:
        why = {1: "the internal dynamics diverged", 2: "the step budget ran out",
               3: "the step size collapsed (the internal dynamics diverge)"}[status]
        nan = np.full((nT, system.f), np.nan)
        return Inverse("classical", None, desc, "gamma", t, nan, nan,
                       np.full((nT, system.m), np.nan), r_d, np.full((nT, 2), np.nan),
                       np.full(nT, np.inf), None, None,
                       "step_limit" if status == 2 else "diverged",
                       f"{why} at t = {t_stop:.4g} s", 0.0, info)
    r = evaluate_inverse_model(system, G, traj, t, x[:, :n_e], x[:, n_e:], "classical")
    e = plant.task_error(t, r.q)
    return Inverse("classical", None, desc, "gamma", t, r.q, r.qd, r.u, r_d,
                   system.point_position(r.q), e, None, r, "ok", "", 0.0, info)


def feedforward(spec, output, trajectory=None, *, rate: float = 1000.0,
                rtol: float = RTOL, atol: float = ATOL) -> Feedforward:
    """The feedforward of ``output`` (``rigid``, ``geometric``, ``{"gamma": [[...]]}``,
    ``{"weights": [...]}``, or a result JSON's dict with one of them) along
    ``trajectory`` (a spec of any kind; default the spec's own) on the grid 0, 1/rate,
    ... up to the motion's horizon (s; ``rate`` in Hz).

    The fast path's ``rtol``, ``atol`` are the criterion's (its f and this predicted
    error take the same steps). Raises ValueError (WorkspaceError) for a motion outside
    the workspace or through a singular pose, and for a bad output or rate."""
    t_start = time.perf_counter()
    if not 1.0 <= rate <= 100_000.0:
        raise ValueError(f"rate: {rate} Hz outside [1, 100000]")
    plant = plant_for(spec, trajectory)
    choice = _choice(output)
    desc, label, _ = plant.output(choice)
    horizon = float(plant.trajectory.horizon)
    t = np.arange(int(np.floor(horizon * rate + 1e-9)) + 1) / rate
    fast = (plant.kind == "tree" and plant.compiled_criterion
            and _compiled_applies(plant.system, plant.trajectory))
    if fast:
        inv = _compiled(plant, np.asarray(desc["gamma"], float), t, rtol, atol)
        engine = "compiled"
    else:
        inv = plant.invert(choice, "classical", grid_dt=1.0 / rate)
        engine = "servo" if inv.approach == "servo" else "solve_ivp"
    inv.label = label
    cols = plant.columns(inv) if inv.ok else {"t": inv.t}
    if inv.ok:
        cols["e"] = inv.e_abs
    summary = {"system": plant.name, "output": label, **desc, "status": inv.status,
               "message": inv.message, "rate_hz": float(rate), "samples": int(inv.t.size),
               "horizon_s": horizon, "engine": engine,
               "trajectory": plant.spec.trajectory.model_dump(mode="json"),
               "max_e_inverse_m": inv.max_error if inv.ok else None,
               "peak_feedforward": inv.peak_input if inv.ok else None,
               "zero_dynamics": motion_zero_dynamics(plant, choice),
               "inversion": inv.info}
    summary["verdict"] = summary["zero_dynamics"]["verdict"]  # the nightly's and the UI's
    summary["seconds"] = time.perf_counter() - t_start
    return Feedforward(cols, units_of(plant, cols), to_jsonable(summary), inv, plant)


def _choice(output):
    """An output choice from a name, a dict with ``gamma`` or ``weights`` (a result
    JSON's other keys left out) or an array."""
    if isinstance(output, dict):
        for k in ("gamma", "weights"):
            if k in output:
                return {k: output[k], **({"label": output["label"]} if "label" in output
                                         else {})}
        raise ValueError("output: a JSON with 'gamma' or 'weights' is needed (e.g. an "
                         "optimize run's result.json)")
    return output


def run_feedforward(spec, request: dict, workdir) -> dict:
    """The ``feedforward`` job (relocate.tasks): feedforward.csv (the columns at
    ``rate``), feedforward.json (the JSON form with units) and the result: the summary,
    ``series`` (t, the inputs and e, at most 400 points, for the dashboard), ``drawing``
    (the motion and the machine at its start and end) and ``artifacts``."""
    from pathlib import Path

    from ..describe import drawing
    from ..report import write_csv

    workdir = Path(workdir)
    ff = feedforward(spec, request.get("output", "geometric"), request.get("trajectory"),
                     rate=float(request.get("rate") or 1000.0))
    out = dict(ff.summary, kind="feedforward", artifacts=[])
    if ff.ok:
        write_csv(workdir / "feedforward.csv", ff.columns)
        ff.write_json(workdir / "feedforward.json")
        e_ip, e_op, e_abs, what = ff.plant.errors(ff.inverse)
        write_csv(workdir / "errors.csv", {"t": ff.inverse.t, "e_ip": e_ip, "e_op": e_op,
                                           "e_abs": e_abs})
        out["errors_source"] = f"{what}, the feedforward's prediction"
        out["artifacts"] = ["feedforward.csv", "feedforward.json", "errors.csv"]
        step = max(1, ff.inverse.t.size // 400)
        inputs = [k for k in ff.columns if k[0] in "TF" and k[1:].isdigit()]
        out["series"] = {k: ff.columns[k][::step] for k in ["t", *inputs, "e"]}
        out["units"] = ff.units
    plant = ff.plant
    trajectory = getattr(plant, "rigid_trajectory", plant.trajectory)
    out["drawing"] = to_jsonable(drawing(plant.system, trajectory, points=120))
    return to_jsonable(out)
