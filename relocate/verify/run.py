"""Time integration of an engine model (relocate.verify.engine): the inputs, the joint
(or car) PID and the recording of the end-effector, joints and loop residual.

Generalized-alpha (index-3 constraints), a fixed step. The inputs are loads whose user
functions evaluate the feedforward at the solver's time. The PID's proportional and
derivative parts are connectors whose offsets are the references at the end of each step
(so they are implicit): ``ObjectConnectorTorsionalSpringDamper`` per revolute joint,
``ObjectConnectorCoordinateSpringDamperExt`` per car (rails along x). The integral part
and any off-diagonal gain are explicit, from the state at the start of each step, held
over it. Exudyn's pre-step callback receives the step's END time while the state is
still the step's start: everything recorded there is dated one step earlier.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["PIDGains", "EngineRun", "simulate", "set_start", "DEFAULT_STEP", "SPECTRAL_RADIUS",
           "NEWTON_ATOL"]

#: time step of the generalized-alpha integration (s)
DEFAULT_STEP = 1e-4
#: spectral radius at infinity of the generalized-alpha method (Exudyn's default)
SPECTRAL_RADIUS = 0.9
#: absolute Newton tolerance on the residual (forces, N and N m). Exudyn's default 1e-10
#: is below the residual's round-off floor of this model (about 2e-8, seen while the
#: inputs are still zero), so Newton would never converge; 1e-6 N on masses of the order
#: of 0.1-1 kg is an acceleration error below 1e-5 m/s^2.
NEWTON_ATOL = 1e-6
#: Exudyn's solver verbosity (0: silent)
VERBOSE = 0


@dataclass(frozen=True)
class PIDGains:
    """Joint (or car) PID gains, matrices over the actuated joints (m x m):
    ``u_fb = kp e + ki int(e) dt + kd de/dt`` with ``e = q_ref - q``; ``label`` says how
    they were obtained."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    label: str = ""

    def to_dict(self) -> dict:
        """The gains as JSON-able lists."""
        return {"kp": np.asarray(self.kp).tolist(), "ki": np.asarray(self.ki).tolist(),
                "kd": np.asarray(self.kd).tolist(), "label": self.label}


@dataclass
class EngineRun:
    """A time integration of the engine model.

    ``t`` (T,) output times; ``r_ee`` (T, 2) end-effector (far end of the end-effector
    point, exact kinematics); ``q_r``, ``qd_r`` (T, n_r) joint coordinates and rates;
    ``u`` (T, m) the total inputs at the start of each step (feedforward + feedback);
    ``loop_residual`` (T,) the largest distance of the two points of a cut loop joint
    (m, 0 without loops); ``status`` ``ok`` or ``failed`` (``message``); ``info`` solver
    data; ``phi`` (T,) the end-effector body's axis angle (rad) for a spec with the pose
    task (zeros otherwise).
    """

    t: np.ndarray
    r_ee: np.ndarray
    q_r: np.ndarray
    qd_r: np.ndarray
    u: np.ndarray
    loop_residual: np.ndarray
    status: str = "ok"
    message: str = ""
    info: dict = field(default_factory=dict)
    phi: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        """True if the integration reached the end."""
        return self.status == "ok"


class _Controller:
    """The inputs and the PID of one run, and what the pre-step callback records."""

    def __init__(self, model, u_ff, references, gains, step, every):
        m = model.m
        self.model, self.u_ff, self.references, self.step = model, u_ff, references, step
        self.every = every
        self.use_fb = gains is not None
        self.pose = getattr(model.spec, "task", "end_effector") == "pose"
        if self.use_fb and references is None:
            raise ValueError("a PID needs the joint references")
        z = np.zeros((m, m))
        self.kp = np.atleast_2d(gains.kp) if self.use_fb else z
        self.kd = np.atleast_2d(gains.kd) if self.use_fb else z
        self.ki = np.atleast_2d(gains.ki) if self.use_fb else z
        self.kp_off = self.kp - np.diag(np.diag(self.kp))
        self.kd_off = self.kd - np.diag(np.diag(self.kd))
        self.u_now = np.zeros(m)       # total input of the current step (recorded)
        self.u_explicit = np.zeros(m)  # integral + off-diagonal feedback, held over a step
        self.integral = np.zeros(m)
        self.e_prev = np.zeros(m)
        self.t_last, self.k, self.t = None, 0, 0.0
        self.pd = []                   # (kind, input index, connector)
        self.offset = {}
        self.rec = {k: [] for k in ("t", "r", "q", "qd", "u", "c", "phi")}

    def add_inputs(self):
        """One load (pair) per actuated joint, and its P-D connector with a PID."""
        from exudyn.itemInterface import LoadForceVector, LoadTorqueVector

        mbs = self.model.mbs
        for c, i in enumerate(self.model.actuated):
            info = self.model.joint_info[i]

            def uf(t, c=c):
                return float(self.u_ff(t)[c]) + self.u_explicit[c]

            if info["kind"] == "revolute":
                mbs.AddLoad(LoadTorqueVector(
                    markerNumber=info["m_child"],
                    loadVectorUserFunction=lambda mbs_, t, load, uf=uf: [0.0, 0.0, uf(t)]))
                if info["m_parent"] is not None and info["parent_seg"] is not None:
                    mbs.AddLoad(LoadTorqueVector(
                        markerNumber=info["m_parent"],
                        loadVectorUserFunction=lambda mbs_, t, load, uf=uf: [0.0, 0.0,
                                                                              -uf(t)]))
            else:
                d = (math.cos(info["axis"]), math.sin(info["axis"]))
                mbs.AddLoad(LoadForceVector(
                    markerNumber=info["m_child"],
                    loadVectorUserFunction=lambda mbs_, t, load, uf=uf, d=d: [
                        uf(t) * d[0], uf(t) * d[1], 0.0]))
            if self.use_fb:
                self.pd.append((info["kind"], c, self._connector(info, c)))

    def _connector(self, info, c):
        from exudyn.itemInterface import (
            MarkerNodeCoordinate,
            NodeGenericData,
            ObjectConnectorCoordinateSpringDamperExt,
            ObjectConnectorTorsionalSpringDamper,
        )

        model, mbs = self.model, self.model.mbs
        k, d = float(self.kp[c, c]), float(self.kd[c, c])
        if info["kind"] == "revolute":
            gn = mbs.AddNode(NodeGenericData(initialCoordinates=[0.0],
                                             numberOfDataCoordinates=1))
            return mbs.AddObject(ObjectConnectorTorsionalSpringDamper(
                markerNumbers=[info["m_parent"], info["m_child"]], nodeNumber=gn,
                stiffness=k, damping=d))
        if abs(math.sin(info["axis"])) > 1e-12:
            raise ValueError("the engine's car PID needs rails along x")
        mg = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=model.ground_node(), coordinate=0))
        mn = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=info["child"].node, coordinate=0))
        return mbs.AddObject(ObjectConnectorCoordinateSpringDamperExt(
            markerNumbers=[mg, mn], stiffness=k, damping=d))

    def calibrate(self):
        """Offsets between the connectors' coordinates and the joint coordinates, and the
        connectors' offsets before the first step (the initial accelerations are computed
        with them: a zero offset would kick the joints at t = 0)."""
        if not self.use_fb:
            return
        exu, mbs = self.model.exu, self.model.mbs
        q_now, _ = self.model.joint_state()
        for kind, c, oc in self.pd:
            i = self.model.actuated[c]
            if kind == "revolute":
                rot0 = float(mbs.GetObjectOutput(oc, exu.OutputVariableType.Rotation))
                self.offset[c] = q_now[i] - rot0
            else:  # the marker coordinate is the car node's displacement from its reference
                self.offset[c] = q_now[i]
        self._set_offsets(0.0)

    def _set_offsets(self, t):
        q_ref, qd_ref = self.references(t)
        for _kind, c, oc in self.pd:
            self.model.mbs.SetObjectParameter(oc, "offset", float(q_ref[c] - self.offset[c]))
            self.model.mbs.SetObjectParameter(oc, "velocityOffset", float(qd_ref[c]))

    def record(self, t):
        """Store the state at time t."""
        q, qd = self.model.joint_state()
        for key, v in (("t", t), ("r", self.model.end_effector()), ("q", q), ("qd", qd),
                       ("u", self.u_now.copy()), ("c", self.model.loop_residual()),
                       ("phi", self.model.end_effector_angle() if self.pose else 0.0)):
            self.rec[key].append(v)

    def prestep(self, mbs_, t_end):
        """Exudyn's pre-step callback: called with the step's end time, the state still
        at its start."""
        t = t_end - self.step
        q, qd = self.model.joint_state()
        act = self.model.actuated
        qa, qda = q[act], qd[act]
        u = np.asarray(self.u_ff(t), float)
        if self.use_fb:
            if self.t_last is not None:
                self.integral += (t - self.t_last) * self.e_prev
            q_ref0, qd_ref0 = self.references(t)
            self.e_prev = q_ref0 - qa
            self.u_explicit[:] = (self.ki @ self.integral + self.kp_off @ (q_ref0 - qa)
                                  + self.kd_off @ (qd_ref0 - qda))
            self._set_offsets(t_end)  # implicit P and D: the references at the step's end
            u = u + self.u_explicit + self.kp.diagonal() * (q_ref0 - qa) \
                + self.kd.diagonal() * (qd_ref0 - qda)
        self.u_now[:] = u
        if self.k % self.every == 0:
            self.record(t)
        self.k += 1
        self.t_last = self.t = t
        return True


def _settings(exu, nsteps, step, spectral_radius, newton_tol, newton_atol):
    sim = exu.SimulationSettings()
    ti = sim.timeIntegration
    ti.numberOfSteps = nsteps
    ti.endTime = nsteps * step
    ti.verboseMode = VERBOSE
    ti.adaptiveStep = False
    ti.generalizedAlpha.spectralRadius = spectral_radius
    ti.newton.relativeTolerance = newton_tol
    ti.newton.absoluteTolerance = newton_atol
    ti.newton.useModifiedNewton = True
    sim.solution.file.write = False
    return sim


def set_start(model) -> None:
    """Make the static equilibrium under gravity (``model.start_coordinates``,
    relocate.verify.statics) the assembled model's initial and current state, at rest."""
    exu, data = model.exu, model.mbs.systemData
    for conf in (exu.ConfigurationType.Initial, exu.ConfigurationType.Current):
        data.SetODE2Coordinates(model.start_coordinates.tolist(), configuration=conf)
        data.SetODE2Coordinates_t(np.zeros_like(model.start_coordinates).tolist(),
                                  configuration=conf)


def simulate(model, horizon: float, u_ff, *, step: float = DEFAULT_STEP, references=None,
             gains: PIDGains | None = None, loads=None, output_dt: float | None = None,
             spectral_radius: float = SPECTRAL_RADIUS, newton_tol: float = 1e-8,
             newton_atol: float | None = None) -> EngineRun:
    """Integrate an engine model over [0, horizon] with the inputs ``u_ff(t)`` (+ PID).

    Parameters
    ----------
    model : EngineModel (relocate.verify.engine), not integrated before
    horizon : end time (s)
    u_ff : callable t -> (m,) feedforward inputs of the actuated joints (N m or N)
    step : fixed time step (s)
    references : callable t -> (q_ref (m,), qd_ref (m,)) of the actuated joint
        coordinates, needed with ``gains``
    gains : PIDGains, or None for the open loop
    loads : optional callables ``f(model) -> None`` run once before assembling (tests add
        tip forces with them)
    output_dt : sampling of the result (s; default ``step``)
    spectral_radius : of the generalized-alpha method
    newton_tol : relative tolerance of Newton's method per step (Exudyn's default)
    newton_atol : its absolute tolerance on the residual (N, N m; default NEWTON_ATOL
        times the model's ``stiffness_factor`` when above 1: the round-off floor scales
        with it)

    Returns
    -------
    EngineRun (status ``failed`` with a message if Exudyn stops)
    """
    if getattr(model, "_simulated", False):
        raise RuntimeError("an EngineModel integrates once; build a new one")
    model._simulated = True
    exu, mbs = model.exu, model.mbs
    t_wall = time.perf_counter()
    every = max(1, int(round((step if output_dt is None else output_dt) / step)))
    ctl = _Controller(model, u_ff, references, gains, step, every)
    ctl.add_inputs()
    for extra in loads or []:
        extra(model)
    mbs.Assemble()
    if getattr(model, "start_coordinates", None) is not None:
        set_start(model)
    ctl.calibrate()
    mbs.SetPreStepUserFunction(ctl.prestep)
    nsteps = int(round(horizon / step))
    atol = NEWTON_ATOL * max(1.0, model.stiffness_factor) if newton_atol is None \
        else newton_atol
    sim = _settings(exu, nsteps, step, spectral_radius, newton_tol, atol)
    status, message = "ok", ""
    exu.config.printToConsole = False  # the per-step allocation note of user functions
    try:
        if not exu.SolveDynamic(mbs, sim, solverType=exu.DynamicSolverType.GeneralizedAlpha,
                                showHints=False, showCausingItems=False):
            status, message = "failed", f"Exudyn stopped at t = {ctl.t:.6g} s"
    except Exception as exc:  # noqa: BLE001 - Exudyn raises plain RuntimeError/ValueError
        status, message = "failed", f"Exudyn failed at t = {ctl.t:.6g} s: {exc}"
    finally:
        exu.config.printToConsole = True
    if status == "ok" and ctl.k % every == 0:
        ctl.record(nsteps * step)
    info = {"engine": "exudyn", "engine_version": exu.__version__,
            "integrator": "generalized-alpha (index 3)", "spectral_radius": spectral_radius,
            "step": step, "steps": nsteps, "elements": model.elements,
            "coordinates": dict(model.coordinates), "seconds": time.perf_counter() - t_wall}
    if gains is not None:
        info["gains"] = gains.to_dict()
    r = {k: np.asarray(v) for k, v in ctl.rec.items()}
    if getattr(model, "static_start_info", None) is not None:
        info["static_start"] = model.static_start_info
    return EngineRun(r["t"], r["r"], r["q"], r["qd"], r["u"], r["c"], status, message, info,
                     r["phi"])
