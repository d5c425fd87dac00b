"""The plant of a machine with a kinematic loop: the parallel two-car manipulator of paper
Sec. 5-7 (REFERENCE.md section 2), or any spec of that topology.

Two approaches invert the same machine:

``servo``
    servo-constraints with projections (Sec. 6): the DAE Eq. (35) with the output of
    Eq. (57) (weights w) or the linearly combined output of Eq. (34) as servo-constraint;
    the index-1 form Eq. (54), integrated forward (``classical``) or solved as a
    two-point boundary value problem on its differential part (``stable``,
    relocate.inversion.servo_stable);
``transform``
    coordinate transformation (Sec. 2, 5): the minimal form Eq. (33) in
    q_i = [s1, alpha, q_e] (relocate.inversion.minimal) with the output Eq. (34),
    y1 = s1, y2 = alpha + Gamma q_e, through the classical and stable inversions of the
    normal form (relocate.inversion.classical, .stable) unchanged.

The geometric Gamma of Eq. (34) (relocate.outputs.parallel_gamma) makes alpha + Gamma q_e
the angle of the end-effector seen from the car-1 joint, to first order in q_e; its zero
dynamics are those of the exact output w = 1. The verification simulation is the DAE of
Eq. (25) with the car PID (relocate.simulation.loops).
"""

from __future__ import annotations

import time

import numpy as np

from ..inversion.classical import classical_inversion
from ..inversion.linearization import (
    rest_configurations,
    servo_zero_dynamics_matrix,
    zero_dynamics_matrix,
)
from ..inversion.loop_output import loop_gamma, passive_joints
from ..inversion.minimal import loop_minimal
from ..inversion.servo_evaluation import compiled_inversion
from ..inversion.servo_setup import linear_servo
from ..inversion.servo_stable import BVP_TOL, servo_stable_inversion
from ..inversion.stable import stable_inversion
from ..kinematics import chain_coordinates, desired_trajectories
from ..kinematics.newton import two_car_topology
from ..outputs import parallel_gamma
from ..relocation.weights import ServoFamily, build_weights_problem
from ..report import to_jsonable
from ..simulation.loops import SIM_ATOL, SIM_RTOL, CarPID, Feedforward, simulate_parallel
from ..trajectory import WorkspaceError
from ..verify.feedforward import joint_names
from ..zero_dynamics import analyze, servo_zero_dynamics
from .base import INVERSE_DT, METHODS, Inverse, Plant

__all__ = ["LoopPlant", "FEEDFORWARD_DT", "SERVO_CASE_RTOL", "SERVO_CASE_ATOL", "CSV_HEAD"]

#: grid of the feedforward u_d handed to the verification simulation (s); u_d is
#: interpolated by cubic splines between these samples
FEEDFORWARD_DT = 2.5e-4
#: integration tolerances of the classical servo inversion (solve_ivp Radau) in the cases
SERVO_CASE_RTOL, SERVO_CASE_ATOL = 1.0e-8, 1.0e-10
#: the CSV columns that come first, in this order (then the elastic coordinates, the
#: inverse model's end-effector x, y and, with a simulation, x_sim, y_sim, e_abs)
CSV_HEAD = ("t", "F1", "F2", "s1", "s2", "s1_dot", "s2_dot", "x_d", "y_d", "alpha", "beta")

_DEFAULT_GAINS = CarPID()


def _grid(T, dt):
    return np.linspace(0.0, T, int(round(T / dt)) + 1)


class LoopPlant(Plant):
    """The plant of a spec with one kinematic loop (``make_plant`` builds it).

    Attributes: ``spec``, ``system`` (the ConstrainedSystem), ``minimal`` (the minimal
    form Eq. (33)), ``trajectory`` (the end-effector trajectory r_d that the servo
    constraints of Eq. (57) track), ``rigid_trajectory`` ([s1_d, alpha_d] of the rigid
    inverse kinematics, the target of Eq. (34)), ``frame`` of the weights (``secant``, the
    paper's, or ``tangent``) and ``family`` (the servo family of Eq. (57)).
    """

    kind = "loops"
    approaches = (None, "servo", "transform")
    default_output = "rigid"

    def __init__(self, spec=None, frame: str = "secant", system=None):
        from ..systems import preset

        spec = preset("parallel") if spec is None else spec
        if not spec.loops:
            raise ValueError(f"system {spec.name!r} has no kinematic loop (not a parallel "
                             "manipulator)")
        self.spec = spec
        # ``system``: the spec's model already built (a feedforward server's cache)
        self.system = spec.build() if system is None else system
        #: the paper's topology (two cars, an arm each): its closed forms start Newton
        self.two_car = two_car_topology(self.system) is not None
        tree = self.system.tree
        passive = passive_joints(self.system)
        #: the rigid coordinates of Eq. (34)'s output: [s1, alpha] on the two-car machine,
        #: else the actuated joints (the independent ones of the minimal form)
        self.chain = (chain_coordinates(self.system) if self.two_car or passive is None
                      else tuple(i for i in range(tree.n_r) if i not in passive))
        try:
            self.rigid_trajectory, self.trajectory = desired_trajectories(
                spec, self.system, None if self.two_car else self.chain)
        except WorkspaceError as exc:
            if exc.t > spec.trajectory.t0:
                raise
            names = ", ".join(f"loops.{i} ({lp.name})" for i, lp in enumerate(spec.loops))
            raise ValueError(f"{names}: the loop does not close at the start of the "
                             f"trajectory (the end-effector at {exc.point}, t = {exc.t:g} s): "
                             f"{exc}") from None
        self.minimal = loop_minimal(self.system, self.rigid_trajectory)
        self.actuated = list(self.system.tree.actuated)
        self.frame = frame
        self.family = ServoFamily(self.system, self.trajectory, frame)

    @property
    def n_weights(self) -> int:
        """Weights of the output: one per shape function of the long arm (Eq. (57), the
        two-car machine), else one per elastic coordinate whose shape moves the
        end-effector (relocate.outputs.scaled)."""
        return self.family.base.output.phi.size

    def gamma(self, weights=1.0) -> np.ndarray:
        """Gamma (2, n_e) of Eq. (34) that the weighted output linearizes: parallel_gamma
        (two-car, in the frame of the weights), else loop_gamma at the path's start."""
        if self.two_car:
            return parallel_gamma(self.system, weights, self.frame)
        q0 = self.rigid_trajectory.configuration(np.array([0.0]))[0]
        return loop_gamma(self.system, q0, weights)

    def rest_outputs(self, trajectory=None) -> np.ndarray:
        """The rigid output [s1, alpha] at the start and end rest configurations."""
        tr = self.rigid_trajectory if trajectory is None else trajectory
        return np.stack([tr.rest("start"), tr.rest("end")])

    # ------------------------------------------------------------------ outputs
    def output(self, choice):
        n_w = self.n_weights
        if isinstance(choice, dict) and ("weights" in choice or "gamma" in choice) \
                and "label" in choice:
            choice = {k: v for k, v in choice.items() if k != "label"}
        if choice == "rigid":
            return {"weights": [0.0] * n_w, "frame": self.frame}, "rigid (w = 0)", "servo"
        if choice == "exact":
            return {"weights": [1.0] * n_w, "frame": self.frame}, "exact (w = 1)", "servo"
        if choice == "geometric":
            G = self.gamma(1.0)
            return {"gamma": G.tolist()}, "geometric Gamma (Eq. (34))", "transform"
        if isinstance(choice, dict) and "weights" in choice:
            val = np.asarray(choice["weights"], float)
            if val.ndim == 0:
                val = np.full(n_w, float(val))
            if val.shape != (n_w,) or not np.all(np.isfinite(val)):
                what = ("shape function of the long arm" if self.two_car else "elastic "
                        "coordinate that moves the end-effector")
                raise ValueError(f"output.weights: {n_w} finite weights are needed (one per "
                                 f"{what})")
            return {"weights": val.tolist(), "frame": self.frame}, "weights", "servo"
        if isinstance(choice, dict) and "gamma" in choice:
            val = np.asarray(choice["gamma"], float)
            n_e = self.system.n_e
            if val.shape != (2, n_e) or not np.all(np.isfinite(val)):
                names = self.system.coordinate_names
                rows = ", ".join(f"y{k + 1} = {names[i]}" for k, i in enumerate(self.chain))
                raise ValueError(f"output.gamma must be a finite (2, {n_e}) matrix (rows "
                                 f"{rows}; one column per elastic coordinate)")
            return {"gamma": val.tolist()}, "Gamma (Eq. (34))", "transform"
        raise ValueError(f"output {choice!r}: use 'rigid', 'exact', 'geometric', "
                         "{'weights': [...]} or {'gamma': [[...]]}")

    # ---------------------------------------------------------------- inversion
    def invert(self, output, method: str = "classical", approach: str | None = None, *,
               tol: float | None = None, grid_dt: float = INVERSE_DT,
               rtol: float = SERVO_CASE_RTOL, atol: float = SERVO_CASE_ATOL) -> Inverse:
        """The inverse model (see Plant.invert): ``approach`` defaults to ``servo`` for
        weights and ``transform`` for Gamma; with ``transform``, weights w use
        Gamma = parallel_gamma(w); with ``servo``, a Gamma output is the servo-constraint
        LinearServoOutput. ``rtol``, ``atol``: the forward integrations (servo: solve_ivp
        Radau; transform: DOP853); ``tol`` the BVPs' collocation tolerance."""
        if method not in METHODS:
            raise ValueError(f"method {method!r}: use 'classical' or 'stable'")
        desc, label, default = self.output(output)
        approach = default if approach is None else approach
        if approach not in ("servo", "transform"):
            raise ValueError(f"approach {approach!r}: use 'servo' or 'transform'")
        tol = BVP_TOL if tol is None else tol
        t_start = time.perf_counter()
        G = (np.asarray(desc["gamma"]) if "gamma" in desc
             else self.gamma(np.asarray(desc["weights"])))
        run = self._invert_servo if approach == "servo" else self._invert_transform
        out = run(desc, label, G, method, tol, grid_dt, rtol, atol)
        out.seconds = time.perf_counter() - t_start
        out.info["gamma"] = G.tolist()
        return out

    def _rest_matrices(self, inv, desc, G):
        """The zero-dynamics matrices at the start and end rest configurations."""
        if "weights" in desc:
            q0, qT = rest_configurations(inv, [inv.trajectory.rest("start"),
                                               inv.trajectory.rest("end")])
            w = np.asarray(desc["weights"])
            return (servo_zero_dynamics_matrix(inv, w, q0),
                    servo_zero_dynamics_matrix(inv, w, qT))
        y0, yT = self.rest_outputs()
        return zero_dynamics_matrix(self.minimal, G, y0), zero_dynamics_matrix(self.minimal,
                                                                               G, yT)

    def _invert_servo(self, desc, label, G, method, tol, grid_dt, rtol, atol) -> Inverse:
        tg = _grid(float(self.trajectory.horizon), grid_dt)
        if "weights" in desc:
            inv = self.family.inverse(np.asarray(desc["weights"]))
            zd = servo_zero_dynamics(inv)
        else:
            inv = linear_servo(self.system, G, self.rigid_trajectory)
            zd = analyze(self.minimal, G, self.rest_outputs())
        # the array code where the kernels do not apply; cold Newton starts (smooth in x:
        # a warm start accepted at once freezes the driven coordinates under Radau's
        # finite-difference Jacobian, docs/speed.md)
        inv = compiled_inversion(inv, warm=False)
        if method == "classical":
            res = inv.classical(t_eval=tg, rtol=rtol, atol=atol)
        else:
            res = servo_stable_inversion(inv, *self._rest_matrices(inv, desc, G), t_eval=tg,
                                         tol=tol)
        ok = res.ok
        info = dict(res.info)
        info["max_output_residual"] = (float(np.max(res.residual_position)) if ok
                                       else float("nan"))
        ff = (Feedforward.from_inverse(inv, res, FEEDFORWARD_DT, cars=self.actuated) if ok
              else None)
        out_res = (np.abs(inv.output.evaluate(self.system.tree, res.q, res.qd).y
                          - res.y_d).max(axis=1) if ok else np.full(len(res.t), np.nan))
        return Inverse(method, "servo", desc, label, res.t, res.q, res.qd, res.u,
                       self.trajectory.end_effector(res.t), res.r_ee, res.e_abs, zd, res,
                       res.status, res.message, 0.0, info, ff, res.loop_residual, out_res)

    def _invert_transform(self, desc, label, G, method, tol, grid_dt, rtol, atol) -> Inverse:
        system, tree, mc = self.system, self.system.tree, self.minimal
        T = float(self.trajectory.horizon)
        tg, tf = _grid(T, grid_dt), _grid(T, FEEDFORWARD_DT)
        step = int(round(grid_dt / FEEDFORWARD_DT))
        zd = analyze(mc, G, self.rest_outputs())
        if method == "classical":
            # a small first step: from rest the automatic one jumps across the rest phase
            # into states where the loop cannot be closed (Newton of Eq. (26)-(29) fails)
            r = classical_inversion(mc, G, self.rigid_trajectory, t_eval=tf, rtol=rtol,
                                    atol=atol, first_step=1e-4)
        else:
            r = stable_inversion(mc, G, self.rigid_trajectory, tol=tol, t_eval=tf)
        r_d = self.trajectory.end_effector(tg)
        nT = tg.size
        if r.ok:
            part = mc.partition(r.q, r.qd)
            act = self.actuated
            ff = Feedforward(tf, r.u, part.q[:, act], part.qd[:, act])
            q, qd, u = part.q[::step], part.qd[::step], r.u[::step]
            r_ee = tree.point(q, qd).r
            e_abs = np.linalg.norm(r_d - r_ee, axis=1)
            loop = np.abs(system.constraints(q).c).max(axis=1)
            qi = mc.independent_of(q)
            out_res = np.abs(qi[:, :2] + qi[:, 2:] @ G.T - r.y[::step]).max(axis=1)
        else:
            q = qd = np.full((nT, system.f), np.nan)
            u, r_ee = np.full((nT, 2), np.nan), np.full((nT, 2), np.nan)
            e_abs = np.full(nT, np.inf)
            loop = out_res = np.full(nT, np.nan)
            ff = None
        return Inverse(method, "transform", desc, label, tg, q, qd, u, r_d, r_ee, e_abs, zd,
                       r, r.status, r.message, 0.0, dict(r.info), ff, loop, out_res)

    # ---------------------------------------------------------------- verification
    def simulate(self, inverse: Inverse, *, feedback: bool = True,
                 bandwidth_hz: float | None = None, rtol: float | None = None,
                 gains: CarPID | None = None, atol: float = SIM_ATOL):
        """The verification simulation (relocate.simulation.loops, formulation
        ``partitioning``: |c| at the Newton tolerance): the DAE Eq. (25) driven by the
        inverse model's u_d plus the car PID (``gains``, default CarPID(); none with
        ``feedback=False``), from its initial state, on its output grid."""
        ff = inverse.feedforward if inverse.ok else None
        if ff is None:
            raise ValueError(f"the inverse model did not succeed ({inverse.status}: "
                             f"{inverse.message}); nothing to verify")
        if bandwidth_hz is not None:
            raise ValueError("the car PID of the parallel machine has fixed gains "
                             "(relocate.simulation.loops.CarPID); no bandwidth applies")
        g = (gains or _DEFAULT_GAINS) if feedback else None
        return simulate_parallel(self.system, ff, inverse.q[0], inverse.qd[0], inverse.t,
                                 gains=g, trajectory=self.trajectory,
                                 rtol=SIM_RTOL if rtol is None else rtol, atol=atol,
                                 minimal=self.minimal, cars=self.actuated)

    # ------------------------------------------------------------------ criterion
    def objective(self, parameters: str | None = None, bounds: dict | None = None):
        """The weights criterion of Eq. (57) (relocate.relocation.weights) in ``bounds``
        (default [-1, 1], the paper's; ``{"relative": r}`` around w = 1)."""
        request = {"parameters": parameters or "weights", "bounds": bounds}
        return build_weights_problem(self.spec, request, frame=self.frame, system=self.system,
                                     trajectories=(self.rigid_trajectory, self.trajectory))

    def best_output(self, objective, p) -> dict:
        return {"weights": np.asarray(p, float).tolist()}

    def optimum_fields(self, objective, p) -> tuple[dict, dict]:
        """``weights``, ``frame``, ``verdict``, ``margin``, ``eigenvalues`` (start
        configuration, [re, im]) and those of the rigid (w = 0) and exact (w = 1)
        outputs; the eigenvalues of all three to plot."""
        w = np.asarray(p, float)

        def pairs(zd):
            return [[float(z.real), float(z.imag)] for z in zd.eigenvalues[0]]

        zd = servo_zero_dynamics(self.family.base, w)
        z0 = servo_zero_dynamics(self.family.base, np.zeros_like(w))
        z1 = servo_zero_dynamics(self.family.base, np.ones_like(w))
        fields = {"weights": w.tolist(), "frame": self.frame, "verdict": zd.verdict,
                  "margin": zd.margin, "eigenvalues": pairs(zd),
                  "eigenvalues_rigid": pairs(z0), "eigenvalues_exact": pairs(z1),
                  "verdict_rigid": z0.verdict, "verdict_exact": z1.verdict}
        plot = {"optimized": zd.eigenvalues[0], "rigid (w = 0)": z0.eigenvalues[0],
                "exact (w = 1)": z1.eigenvalues[0]}
        return fields, plot

    # ------------------------------------------------------------------ reports
    def summary(self, inverse: Inverse, simulation=None) -> dict:
        """Keys: ``verdict``, ``margin`` (largest Re of the zero dynamics, 1/s),
        ``eigenvalues`` (start configuration, [re, im]), ``status``, ``message``,
        ``approach``, ``method``, ``output``, ``max_e_abs_m`` (the simulation's; None
        without a successful one), ``max_e_inverse_m`` (Eq. (20) on the inverse model),
        ``peak_input`` ([F1, F2] peaks, N: of the simulation's total input when
        simulated, else of u_d), ``peak_feedforward``, ``max_constraint_residual``
        (largest |c| and |y - y_d| of the inverse model and |c| of the simulation, m),
        ``max_constraint_residual_inverse``, ``max_constraint_residual_simulation``,
        ``inverse_seconds``, ``inversion`` (solver info), ``gamma``, ``bvp`` (stable),
        ``simulation`` (its info) and with a simulation ``max_e_ip_m``, ``max_e_op_m``."""
        zd, ok = inverse.zero_dynamics, inverse.ok
        res = inverse.max_constraint_residual if ok else None
        out = {
            "verdict": zd.verdict, "margin": float(zd.margin), "eigenvalues": zd.eigenvalues[0],
            "status": inverse.status, "message": inverse.message,
            "approach": inverse.approach, "method": inverse.method, "output": inverse.output,
            "max_e_abs_m": None, "max_e_inverse_m": inverse.max_error if ok else None,
            "peak_input": inverse.peak_input if ok else None,
            "peak_feedforward": inverse.peak_input if ok else None,
            "max_constraint_residual": res, "max_constraint_residual_inverse": res,
            "max_constraint_residual_simulation": None, "inverse_seconds": inverse.seconds,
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

    def columns(self, inverse: Inverse, simulation=None) -> dict:
        """Order (two-car machine): CSV_HEAD = ``t``, the inputs ``F1``, ``F2`` (u_d, N),
        the car positions and rates ``s1``, ``s2``, ``s1_dot``, ``s2_dot`` (m, m/s), the
        desired end-effector ``x_d``, ``y_d`` (m), the arm angles ``alpha``, ``beta``
        (rad). Any other topology: ``t``, the inputs ``T1``.. (revolute) or ``F1``..,
        the joint coordinates and rates named by relocate.verify.feedforward.joint_names,
        ``x_d``, ``y_d``. Then the elastic coordinates ``qe1..qeN`` (as in q), the
        inverse model's end-effector ``x``, ``y`` (full deformed kinematics); with a
        simulation ``x_sim``, ``y_sim``, ``e_abs``, ``e_ip``, ``e_op`` (m)."""
        q, qd = inverse.q, inverse.qd
        if not self.two_car:  # any other topology: the names of relocate.verify
            cols = {"t": inverse.t}
            for k, i in enumerate(self.actuated):
                kind = self.system.tree.joints[i].kind
                cols[f"{'T' if kind == 'revolute' else 'F'}{k + 1}"] = inverse.u[:, k]
            names = joint_names(self.spec)
            cols.update({n: q[:, i] for i, n in enumerate(names)})
            cols.update({f"{n}_dot": qd[:, i] for i, n in enumerate(names)})
            cols["x_d"], cols["y_d"] = inverse.r_d[:, 0], inverse.r_d[:, 1]
        else:
            cols = {"t": inverse.t, "F1": inverse.u[:, 0], "F2": inverse.u[:, 1],
                    "s1": q[:, 0], "s2": q[:, 1], "s1_dot": qd[:, 0], "s2_dot": qd[:, 1],
                    "x_d": inverse.r_d[:, 0], "y_d": inverse.r_d[:, 1],
                    "alpha": q[:, 2], "beta": q[:, 3]}
        for j in range(self.system.n_e):
            cols[f"qe{j + 1}"] = q[:, self.system.n_r + j]
        cols["x"], cols["y"] = inverse.r_ee[:, 0], inverse.r_ee[:, 1]
        if simulation is not None:
            cols["x_sim"], cols["y_sim"] = simulation.r_ee[:, 0], simulation.r_ee[:, 1]
            cols["e_abs"] = simulation.e_abs
            cols["e_ip"], cols["e_op"] = simulation.e_ip, simulation.e_op
        return cols
