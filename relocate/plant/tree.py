"""The plant of a tree of flexible bodies: the serial manipulator of paper Sec. 3, 4
(REFERENCE.md section 1), or any spec without loops whose task fixes its joints (the
end-effector point, the pose, or the joints themselves; in either plane).

The output is the linearly combined y = q_r + Gamma q_e of Eq. (6) (``rigid``: Gamma = 0,
the collocated output; ``geometric``: the task's Gamma, Eq. (13)-(16) and its
generalisation relocate.outputs.task_gamma); its inverse model is the normal form
Eq. (7)-(9) by classical inversion (forward integration of Eq. (9)) or stable inversion
(the two-point BVP), from the rest state (under gravity the static equilibrium with the
beams deflected), verified by the full model with the joint PID
(relocate.simulation.tree). The error e(t) is the task's (relocate.plant.tree_objective):
the end-effector's distance from the desired one, for the pose task with the orientation
error weighed by the end-effector body's length.
"""

from __future__ import annotations

import time

import numpy as np

from ..inversion.classical import classical_inversion
from ..inversion.equilibrium import has_gravity
from ..inversion.normal_form import check_gamma
from ..inversion.stable import STABLE_TOL, stable_inversion
from ..kinematics import KinematicTrajectory
from ..outputs import geometric_gamma, pose_of, task_gamma, task_mask
from ..relocation.criterion import GammaParameterization, SerialObjective
from ..report import to_jsonable
from ..simulation import path_errors
from ..simulation.tree import PID_BANDWIDTH_HZ, SIM_RTOL, simulate
from ..zero_dynamics import analyze
from .base import INVERSE_DT, METHODS, Inverse, Plant
from .tree_objective import TaskError, TreeObjective, pose_length

__all__ = ["TreePlant", "joint_names"]


def joint_names(n_r: int) -> list[str]:
    """Names of the joint coordinates in CSV columns: alpha, beta for two joints."""
    return ["alpha", "beta"] if n_r == 2 else [f"q{i + 1}" for i in range(n_r)]


class TreePlant(Plant):
    """The plant of a spec without loops (``make_plant`` builds it). Attributes: ``spec``,
    ``system`` (FlexibleMultibodySystem), ``trajectory`` (y_d = q_r,d of the rigid inverse
    kinematics along the spec's path, relocate.kinematics.KinematicTrajectory)."""

    kind = "tree"
    default_output = "geometric"

    def __init__(self, spec, trajectory=None, system=None):
        if spec.loops:
            raise ValueError(f"system {spec.name!r} has a kinematic loop: use LoopPlant")
        self.spec = spec
        self.task = spec.task
        # ``system``: the spec's model already built (a feedforward server's cache)
        self.system = spec.build() if system is None else system
        self.trajectory = (KinematicTrajectory.from_spec(spec, self.system)
                           if trajectory is None else trajectory)
        # the objective (the spec's test trajectory) reuses it only when it is the spec's
        self._spec_trajectory = trajectory is None
        self.q_start = self.trajectory.configuration(np.array([0.0]))[0]

    def geometric(self) -> np.ndarray:
        """The task's geometric Gamma (relocate.outputs.task_gamma; for the pose task at
        the start configuration)."""
        return task_gamma(self.system, self.task, self.q_start)

    @property
    def compiled_criterion(self) -> bool:
        """Whether the swarm's step 2 runs in the compiled engine (SerialObjective): no
        gravity (its start is q_e = 0), the end-effector or joints task (its error is the
        end-effector's) on a serial chain of revolute joints; else the array reference
        path (relocate.plant.tree_objective.TreeObjective)."""
        if has_gravity(self.system) or self.task == "pose":
            return False
        try:
            geometric_gamma(self.system)
        except ValueError:
            return False
        return True

    def task_error(self, t, q) -> np.ndarray:
        """The task's error e(t) (T,) (m) of the states q (T, f) at times t (the module
        docstring of relocate.plant.tree_objective)."""
        t = np.atleast_1d(np.asarray(t, float))
        return TaskError(self.system, self.trajectory, self.task, t)(np.arange(t.size), q)

    def rest_outputs(self) -> np.ndarray:
        """The output at the start and end rest configurations."""
        return np.stack([self.trajectory.rest("start"), self.trajectory.rest("end")])

    # ------------------------------------------------------------------ outputs
    def output(self, choice):
        system = self.system
        if isinstance(choice, np.ndarray):
            choice = {"gamma": choice}
        if choice == "rigid":
            return {"gamma": np.zeros((system.n_r, system.n_e)).tolist()}, "rigid", None
        if choice == "geometric":
            return {"gamma": self.geometric().tolist()}, "geometric", None
        if isinstance(choice, dict) and "gamma" in choice:
            G = check_gamma(system, choice["gamma"])
            if G.ndim != 2:
                raise ValueError("output.gamma must be one matrix (m, f_e)")
            return {"gamma": G.tolist()}, choice.get("label", "gamma"), None
        raise ValueError(f"output {choice!r} is not a linearly combined output of a serial "
                         "manipulator: use 'rigid', 'geometric' or {'gamma': [[...]]} "
                         "(weights and 'exact' belong to the servo-constraint inversion)")

    def gamma(self, output) -> np.ndarray:
        """The Gamma (m, f_e) of an output choice."""
        return np.asarray(self.output(output)[0]["gamma"], float)

    # ---------------------------------------------------------------- inversion
    def invert(self, output, method: str = "classical", approach: str | None = None, *,
               tol: float | None = None, grid_dt: float = INVERSE_DT) -> Inverse:
        """Classical or stable inversion of Eq. (7)-(9) on a ``grid_dt`` grid; ``tol`` the
        BVP tolerance (default STABLE_TOL). ``approach`` does not apply (ValueError)."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, not {method!r}")
        if approach is not None:
            raise ValueError("approach applies to systems with a kinematic loop (parallel)")
        t_start = time.perf_counter()
        desc, label, _ = self.output(output)
        G = np.asarray(desc["gamma"], float)
        system, traj = self.system, self.trajectory
        T = traj.horizon
        t_eval = np.linspace(0.0, T, int(round(T / grid_dt)) + 1)
        traj(t_eval)  # WorkspaceError (a ValueError) before any work
        zd = analyze(system, G, self.rest_outputs())
        if method == "stable":
            inv = stable_inversion(system, G, traj, t_eval=t_eval,
                                   tol=STABLE_TOL if tol is None else tol)
        else:
            inv = classical_inversion(system, G, traj, t_eval=t_eval)
        if inv.ok:
            r_ee = inv.end_effector(system)
            e_abs = self.task_error(inv.t, inv.q)
        else:
            r_ee = np.full((len(inv.t), 2), np.nan)
            e_abs = np.full(len(inv.t), np.inf)
        return Inverse(method, None, desc, label, inv.t, inv.q, inv.qd, inv.u,
                       traj.end_effector(inv.t), r_ee, e_abs, zd, inv, inv.status,
                       inv.message, time.perf_counter() - t_start, inv.info)

    # ---------------------------------------------------------------- verification
    def simulate(self, inverse: Inverse, *, feedback: bool = True,
                 bandwidth_hz: float | None = None, rtol: float | None = None, gains=None):
        """The full model Eq. (1) with u_d plus the joint PID (relocate.simulation.tree:
        Kp = w^2 J, Kd = 2 w J, Ki = 0.1 w Kp at ``bandwidth_hz``, default 5 Hz, J the
        rigid inertia at the start; or ``gains``), Radau at ``rtol`` (default 1e-8)."""
        return simulate(self.system, inverse.raw, self.trajectory, feedback=feedback,
                        gains=gains,
                        bandwidth_hz=PID_BANDWIDTH_HZ if bandwidth_hz is None else bandwidth_hz,
                        rtol=SIM_RTOL if rtol is None else rtol,
                        pose_length=pose_length(self.system) if self.task == "pose" else None)

    def errors(self, inverse: Inverse, simulation=None):
        """``(e_ip, e_op, e_abs, what)``: the end-effector errors along the path's chord,
        normal to it and the task's e(t) (with the orientation for the pose task), of the
        verification simulation or of the inverse model."""
        if simulation is not None and simulation.ok:
            return simulation.e_ip, simulation.e_op, simulation.e_abs, \
                "verification simulation"
        e_ip, e_op, _ = path_errors(inverse.r_d, inverse.r_ee, self.trajectory.direction)
        return e_ip, e_op, inverse.e_abs, "inverse model"

    # ------------------------------------------------------------------ criterion
    def objective(self, parameters: str | None = None, bounds: dict | None = None):
        """The criterion over the non-zero entries of Gamma (relocate.relocation.criterion),
        ``bounds`` ``{"relative": r}`` around the task's geometric Gamma (default 0.2, the
        paper's +/-20 %) or ``{"lower": [...], "upper": [...]}``: the compiled
        SerialObjective, or where it does not apply (``compiled_criterion``) the
        TreeObjective of the array reference path."""
        parameters = parameters or "gamma"
        if parameters != "gamma":
            raise ValueError(f"parameters {parameters!r} are not available for system "
                             f"{self.name!r}; use 'gamma'")
        base = self.geometric()
        mask = task_mask(self.system, self.task, self.q_start)
        bounds = bounds or {"relative": 0.2}
        if "relative" in bounds:
            frac = float(bounds["relative"])
            if not 0 < frac < 10:
                raise ValueError("bounds.relative must be in (0, 10)")
            param = GammaParameterization.relative(base, mask, frac)
        else:
            param = GammaParameterization.absolute(base, mask, bounds.get("lower"),
                                                   bounds.get("upper"))
        cls = SerialObjective if self.compiled_criterion else TreeObjective
        objective = cls(self.spec, param, system=self.system,
                        trajectory=self.trajectory if self._spec_trajectory else None)
        meta = {"system": self.spec.model_dump(mode="json"), "parameters": parameters,
                "base": base.tolist(), "mask": mask.tolist()}
        return objective, param.lower, param.upper, meta

    def best_output(self, objective, p) -> dict:
        return {"gamma": objective.parameterization.gammas(p)[0].tolist()}

    def optimum_fields(self, objective, p) -> tuple[dict, dict]:
        """``gamma``, ``gamma_geometric``, ``verdict``, ``margin``, ``eigenvalues`` (start
        configuration, [re, im]) and ``eigenvalues_geometric``; the eigenvalues of the
        optimum and the geometric output to plot."""
        G = objective.parameterization.gammas(p)[0]
        zd = analyze(self.system, G, self.rest_outputs())
        zg = analyze(self.system, objective.geometric, self.rest_outputs())
        fields = {"gamma": G.tolist(), "gamma_geometric": objective.geometric.tolist(),
                  "verdict": zd.verdict, "margin": zd.margin,
                  "eigenvalues": [[float(z.real), float(z.imag)] for z in zd.eigenvalues[0]],
                  "eigenvalues_geometric": [[float(z.real), float(z.imag)]
                                            for z in zg.eigenvalues[0]]}
        return fields, {"optimized": zd.eigenvalues[0], "geometric": zg.eigenvalues[0]}

    # ------------------------------------------------------------------ reports
    def summary(self, inverse: Inverse, simulation=None) -> dict:
        """Keys: ``verdict``, ``margin``, ``eigenvalues`` and ``eigenvalues_start`` (the
        start configuration, [re, im]), ``status``, ``message``, ``method``, ``output``
        (the label), ``Gamma``, ``modes``, ``reduction``, ``inversion`` (solver info),
        ``max_e_inverse_m`` (Eq. (20)), ``peak_input`` (of the simulation's total input
        when simulated, else of u_d), ``peak_feedforward`` (of u_d), ``max_e_abs_m`` (None
        without a simulation) and with one ``simulation`` (its summary), ``max_e_ip_m``,
        ``max_e_op_m``, ``feedback_share``; ``task`` and for the pose task
        ``max_e_phi_inverse_rad`` (and with a simulation ``max_e_phi_rad``)."""
        zd = inverse.zero_dynamics
        eig = [[float(z.real), float(z.imag)] for z in zd.eigenvalues[0]]
        out = {"system": self.name, "modes": self.spec.modes,
               "reduction": self.spec.reduction, "output": inverse.label,
               "Gamma": inverse.output["gamma"], "method": inverse.method,
               "verdict": zd.verdict, "margin": zd.margin, "eigenvalues": eig,
               "eigenvalues_start": eig, "status": inverse.status,
               "message": inverse.message, "inversion": inverse.info, "max_e_abs_m": None,
               "peak_input": None}
        if inverse.ok:
            out["max_e_inverse_m"] = inverse.max_error
            out["peak_input"] = out["peak_feedforward"] = inverse.peak_input
        if self.task != "end_effector":
            out["task"] = self.task
        if self.task == "pose" and inverse.ok:
            out["max_e_phi_inverse_rad"] = float(np.abs(self._phi_error(inverse)).max())
        if simulation is not None:
            out["simulation"] = {k: v for k, v in simulation.summary().items() if k != "atol"}
            if simulation.ok:
                out.update(max_e_abs_m=simulation.max_e_abs,
                           max_e_ip_m=float(np.abs(simulation.e_ip).max()),
                           max_e_op_m=float(np.abs(simulation.e_op).max()),
                           peak_input=np.abs(simulation.u).max(axis=0).tolist(),
                           feedback_share=simulation.feedback_share.tolist())
                if simulation.e_phi is not None:
                    out["max_e_phi_rad"] = float(np.abs(simulation.e_phi).max())
            else:
                out.update(status="simulation_failed", message=simulation.message)
        return to_jsonable(out)

    def columns(self, inverse: Inverse, simulation=None) -> dict:
        """Order: ``t``, the inputs ``T1..Tm`` (u_d, N m), the joint angles (``alpha``,
        ``beta`` for two joints, rad) and rates (``alpha_dot``, ``beta_dot``), the desired
        end-effector ``x_d``, ``y_d`` (m), the elastic coordinates ``qe1..qeN``, the
        inverse model's end-effector ``x``, ``y`` (full deformed kinematics), and with a
        simulation ``x_sim``, ``y_sim``, ``e_ip``, ``e_op``, ``e_abs`` (m). The pose task
        adds ``phi_d`` and ``phi`` (rad) after ``y_d`` and ``y``, and ``e_phi``."""
        system = self.system
        n_r = system.n_r
        names = joint_names(n_r)
        cols = {"t": inverse.t}
        for i in range(system.m):
            cols[f"T{i + 1}"] = inverse.u[:, i]
        for i, nm in enumerate(names):
            cols[nm] = inverse.q[:, i]
        for i, nm in enumerate(names):
            cols[f"{nm}_dot"] = inverse.qd[:, i]
        cols["x_d"], cols["y_d"] = inverse.r_d[:, 0], inverse.r_d[:, 1]
        pose = self.task == "pose"
        if pose:
            cols["phi_d"] = self.trajectory.pose(inverse.t)[:, 2]
        for j in range(system.n_e):
            cols[f"qe{j + 1}"] = inverse.q[:, n_r + j]
        cols["x"], cols["y"] = inverse.r_ee[:, 0], inverse.r_ee[:, 1]
        if pose:
            cols["phi"] = pose_of(system, inverse.q)[:, 2]
        if simulation is not None:
            cols["x_sim"], cols["y_sim"] = simulation.r_sim[:, 0], simulation.r_sim[:, 1]
            cols["e_ip"], cols["e_op"], cols["e_abs"] = (simulation.e_ip, simulation.e_op,
                                                         simulation.e_abs)
            if simulation.e_phi is not None:
                cols["e_phi"] = simulation.e_phi
        return cols

    def _phi_error(self, inverse: Inverse) -> np.ndarray:
        """phi_d - phi (T,) of the inverse model (rad), the pose task's orientation."""
        return self.trajectory.pose(inverse.t)[:, 2] - pose_of(self.system, inverse.q)[:, 2]
