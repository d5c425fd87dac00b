"""The manipulator problem that every algorithm asks for what it needs (the *plant*): the
desired trajectory, the output family (Gamma of y = q_r + Gamma q_e, Eq. (6), or the
weights w of Eq. (57)), the inverse model of an output by a method, the verification
simulation, and the batched two-step criterion of a swarm (Sec. 3.2).

``Plant`` states the interface; relocate.plant.tree (a tree of bodies: the serial arm)
and relocate.plant.loops (a machine with kinematic loops: the parallel two-car machine)
implement it, and relocate.plant.make_plant chooses between them from the spec, the one
place where that choice is made.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from ..inversion.classical import TrajectoryResultStatus
from ..report import plot_errors, to_jsonable, write_csv
from ..simulation import path_errors

__all__ = ["Plant", "Inverse", "METHODS", "INVERSE_DT"]

#: the inversion methods of Sec. 2.2
METHODS = ("classical", "stable")
#: output grid of the inverse models and the verification (s): the 1 ms grid of Eq. (21)
INVERSE_DT = 1.0e-3


@dataclass
class Inverse(TrajectoryResultStatus):
    """An inverse model of a plant along its test trajectory, in the full coordinates.

    ``output`` describes the output (``{"gamma": [[...]]}`` or ``{"weights": [...],
    "frame": ...}``), ``label`` names it; ``t`` (T,), ``q``, ``qd`` (T, f), ``u`` (T, m)
    the feedforward u_d; ``r_d``, ``r_ee`` (T, 2) the desired end-effector and the inverse
    model's (full deformed kinematics), ``e_abs`` (T,) Eq. (20); ``zero_dynamics`` the
    verdict of the output at rest; ``raw`` the inversion's own result. ``status`` ``ok``
    or why not (``diverged``, ``singular_decoupling``, ``failed``) with ``message``;
    ``info`` the solver's data. A machine with loops adds ``feedforward`` (u_d and the car
    references on a fine grid, what its verification replays), ``loop_residual`` and
    ``output_residual`` (T,) (max |c| and max |y - y_d|, m).
    """

    method: str
    approach: str | None
    output: dict
    label: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    r_d: np.ndarray
    r_ee: np.ndarray
    e_abs: np.ndarray
    zero_dynamics: object
    raw: object = field(repr=False)
    status: str = "ok"
    message: str = ""
    seconds: float = 0.0
    info: dict = field(default_factory=dict)
    feedforward: object = field(default=None, repr=False)
    loop_residual: np.ndarray | None = field(default=None, repr=False)
    output_residual: np.ndarray | None = field(default=None, repr=False)

    @property
    def max_constraint_residual(self) -> float | None:
        """Largest |c| and |y - y_d| along the inverse model (m); None without loops."""
        if self.loop_residual is None:
            return None
        return float(max(np.max(self.loop_residual), np.max(self.output_residual)))

    @property
    def peak_input(self) -> list:
        """max_t |u_i| per input (N m or N)."""
        return [float(v) for v in np.max(np.abs(self.u), axis=0)]


class Plant(ABC):
    """A manipulator problem built from a ManipulatorSpec (see the module docstring).

    Attributes every implementation sets: ``spec``, ``system`` (the built model),
    ``trajectory`` (the desired output y_d of the rigid inverse kinematics,
    relocate.kinematics.KinematicTrajectory) and ``path`` (the end-effector path).
    """

    kind: str = ""
    #: the approaches of invert (a tree has one, named None)
    approaches: tuple = (None,)
    #: the output an inversion request without one inverts
    default_output: str = "rigid"
    spec: object
    system: object
    trajectory: object

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def path(self):
        return self.trajectory.path

    # ------------------------------------------------------------- the interface
    @abstractmethod
    def output(self, choice) -> tuple[dict, str, str | None]:
        """Resolve an output choice (``rigid``, ``geometric``, ``exact``, ``{"gamma":
        [[...]]}``, ``{"weights": [...]}``) to ``(output, label, default approach)``;
        ValueError for one the plant does not have, or of the wrong shape."""

    @abstractmethod
    def invert(self, output, method: str = "classical", approach: str | None = None, *,
               tol: float | None = None, grid_dt: float = INVERSE_DT) -> Inverse:
        """The inverse model of ``output`` (a choice or a resolved output) by ``method``
        (Sec. 2.2) and, for a machine with loops, ``approach`` (``servo`` Sec. 6 or
        ``transform`` Sec. 5); a failed inversion is an Inverse with its status."""

    @abstractmethod
    def simulate(self, inverse: Inverse, *, feedback: bool = True,
                 bandwidth_hz: float | None = None, rtol: float | None = None):
        """The verification simulation of ``inverse`` on the plant's full model (u_d plus
        the joint or car PID; paper Sec. 4): a result with ``ok``, ``status``,
        ``message``, ``u``, ``e_ip``, ``e_op``, ``e_abs`` (T,) and ``max_e_abs``."""

    @abstractmethod
    def objective(self, parameters: str | None = None, bounds: dict | None = None):
        """The batched two-step criterion (Sec. 3.2) over the output family
        ``parameters`` (``gamma`` or ``weights``) in ``bounds``: ``(objective, lower,
        upper, meta)``; ValueError for a family the plant does not have."""

    @abstractmethod
    def best_output(self, objective, p) -> dict:
        """The output of the design vector ``p`` of ``objective``'s family."""

    @abstractmethod
    def optimum_fields(self, objective, p) -> tuple[dict, dict]:
        """The family-specific keys of an optimisation's result for the best design
        vector ``p`` (the output, its zero-dynamics verdict, margin and eigenvalues, and
        the same for reference outputs), and the eigenvalues to plot by label."""

    @abstractmethod
    def summary(self, inverse: Inverse, simulation=None) -> dict:
        """The JSON-able numbers of an inverse model and its verification."""

    @abstractmethod
    def columns(self, inverse: Inverse, simulation=None) -> dict:
        """The time series of an inverse model (and its verification) as ordered columns
        for relocate.report.write_csv."""

    # --------------------------------------------------------- shared behaviour
    def fidelity_note(self, n: int = 4) -> dict:
        """How far the plant's modal model is from the unreduced finite-element model of
        the same spec: its deformation kinematics (``linear``, ``quadratic``), reduction,
        shape functions per body and elastic coordinates, and the largest relative error
        of its ``n`` lowest locked- and free-joint natural frequencies at the start of the
        test path (relocate.verify.fidelity.project_frequencies; for a machine with loops
        with the loop's constraints). The engine's verification is the independent check
        (kind ``verify``)."""
        from ..kinematics import start_configuration
        from ..verify.fidelity import project_frequencies

        traj = self.trajectory
        q_r = start_configuration(self.system, self.path.start, getattr(traj, "guess", None),
                                  task=getattr(traj, "task", "end_effector"))
        q_r = q_r[: len(self.spec.bodies)]
        linear = self.system if self.spec.kinematics == "linear" else None
        reduced = project_frequencies(self.spec, q_r, n, system=linear)
        full = project_frequencies(self.spec.with_options(reduction="full"), q_r, n)
        errors = [abs(a / b - 1.0) for key in ("locked_hz", "free_hz")
                  for a, b in zip(reduced[key], full[key], strict=False) if b > 0]
        tree = getattr(self.system, "tree", self.system)
        return {"kinematics": self.spec.kinematics, "reduction": self.spec.reduction,
                "shape_functions": [int(b.n_modes) for b in tree.bodies],
                "elastic_coordinates": reduced["coordinates"],
                "reference": f"unreduced FE model ({full['coordinates']} elastic "
                             "coordinates)",
                "frequencies_compared": len(errors),
                "max_frequency_error": max(errors) if errors else None}

    def check_inversion(self, output, method: str = "classical", approach=None,
                        grid_dt: float = INVERSE_DT) -> None:
        """What an inversion request is checked against before any work: the method,
        the approach, the output's shape and a positive grid (the trajectory, its
        workspace and the model were built with the plant). Raises ValueError."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, not {method!r}")
        if approach not in self.approaches:
            raise ValueError("approach applies to systems with a kinematic loop (parallel)"
                             if self.approaches == (None,) else
                             f"approach {approach!r}: use 'servo' or 'transform'")
        if not grid_dt > 0:
            raise ValueError("the output grid step must be positive")
        self.output(output)

    def errors(self, inverse: Inverse, simulation=None):
        """``(e_ip, e_op, e_abs, what)``: the verification simulation's end-effector errors
        along the path, orthogonal to it and absolute, or the inverse model's."""
        if simulation is not None and simulation.ok:
            return simulation.e_ip, simulation.e_op, simulation.e_abs, \
                "verification simulation"
        direction = getattr(self.trajectory, "direction", None)
        e_ip, e_op, e_abs = path_errors(inverse.r_d, inverse.r_ee,
                                        self.path.direction if direction is None else direction)
        return e_ip, e_op, e_abs, "inverse model"

    def invert_with_artifacts(self, output, method: str = "classical",
                              approach: str | None = None, *, simulate: bool = False,
                              csv_path=None, plot_path=None, errors_path=None,
                              tol: float | None = None, grid_dt: float = INVERSE_DT) -> dict:
        """One inverse model with its artifacts (the work behind ``relocate invert`` and
        the ``invert`` job): the summary, and when the inversion succeeded the CSV of
        ``columns`` (``csv_path``), a plot of the end-effector errors (``plot_path``) and
        those errors as CSV (``errors_path``: t, e_ip, e_op, e_abs in m; the
        simulation's when it ran, else the inverse model's, named in the summary's
        ``errors_source``). Returns the JSON-able summary with ``system``, ``artifacts``
        (paths as given) and ``seconds``."""
        t0 = time.perf_counter()
        inv = self.invert(output, method, approach, tol=tol, grid_dt=grid_dt)
        sim = self.simulate(inv) if simulate and inv.ok else None
        summary = {"system": self.name, **self.summary(inv, sim)}
        artifacts = []
        if inv.ok:
            good = sim if sim is not None and sim.ok else None
            if csv_path:
                write_csv(csv_path, self.columns(inv, good))
                artifacts.append(str(csv_path))
            e_ip, e_op, e_abs, what = self.errors(inv, good)
            summary["errors_source"] = what
            if plot_path:
                plot_errors(inv.t, e_ip, e_op, e_abs, plot_path,
                            f"{self.name}, {inv.label}, {inv.method}: {what}")
                artifacts.append(str(plot_path))
            if errors_path:
                write_csv(errors_path, {"t": inv.t, "e_ip": e_ip, "e_op": e_op,
                                        "e_abs": e_abs})
                artifacts.append(str(errors_path))
        summary["artifacts"] = artifacts
        summary["seconds"] = time.perf_counter() - t0
        return to_jsonable(summary)
