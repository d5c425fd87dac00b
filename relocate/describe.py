"""Descriptions of a manipulator model: masses, modal data, natural frequencies at the
start of the test trajectory and the geometric Gamma (the fidelity of the modal
reduction against the unreduced finite-element model is relocate.fidelity).

Everything here returns plain data (dicts, lists, floats) ready for JSON; the CLI
(``relocate describe``) presents it.

Natural frequencies are those of the linearisation of Eq. (1) about a rest state
``(q0, 0)``: the quadratic velocity terms ``k`` vanish there, damping is left out
(undamped natural frequencies), so

- joints locked (``qd_r = 0``): ``K_ee v = omega^2 M_ee(q0) v``, the elastic blocks of
  the partitioned Eq. (2);
- joints free (no torque, no feedback): ``K v = omega^2 M(q0) v`` over all coordinates.
  The joint coordinates carry no stiffness, so each gives a rigid-body zero mode; the
  elastic ones are those of ``K_ee v = omega^2 (M_ee - M_re^T M_rr^-1 M_re) v`` (the
  rigid coordinates eliminated), which is how they are computed here.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .inversion.equilibrium import has_gravity, rest_state
from .inversion.loop_output import loop_frequencies, loop_gamma
from .inversion.normal_form import decoupling_matrix
from .inversion.servo_setup import parallel_servo
from .kinematics import KinematicTrajectory, desired_trajectories
from .kinematics import start_configuration as kinematic_start
from .kinematics.newton import two_car_topology
from .kinematics.paths import make_path
from .kinematics.trajectories import path_task
from .model import ElasticPart, FlexibleMultibodySystem, MarkedPoint, RigidPart
from .outputs import geometric_gamma, parallel_gamma, task_gamma
from .systems import ManipulatorSpec, resolve
from .zero_dynamics import minimum_phase_scale

__all__ = [
    "start_configuration",
    "locked_frequencies",
    "free_frequencies",
    "describe",
    "decoupling_ratio",
    "spec_of",
    "build_tree",
    "drawing",
    "describe_loops",
]


def spec_of(spec) -> ManipulatorSpec:
    return resolve(spec)


def build_tree(spec: ManipulatorSpec) -> FlexibleMultibodySystem:
    system = spec.build()
    if not isinstance(system, FlexibleMultibodySystem):
        raise ValueError(f"{spec.name!r} does not build to a tree system")
    return system


def start_configuration(system: FlexibleMultibodySystem, spec: ManipulatorSpec):
    """The rest state at the start of the spec's test trajectory.

    Parameters
    ----------
    system : the built model of ``spec``
    spec : the manipulator spec (its ``trajectory`` gives the start point)

    Returns
    -------
    q0 : ndarray (f,)
        ``q_r`` from the rigid inverse kinematics of the model's own end-effector
        (relocate.kinematics.start_configuration: Newton on Eq. (10)'s equations, so the
        output of Eq. (16) is ``y = q_r`` with ``q_e = 0``), ``q_e = 0``.
    info : dict
        ``q_r`` (rad), ``source`` (how ``q_r`` was found), and, for a trajectory start,
        ``trajectory_start`` (m) and the model's end-effector there, ``end_effector`` and
        ``rigid_end_effector`` (m; equal to the start to Newton's tolerance).

    Raises
    ------
    WorkspaceError if the trajectory's start point is out of reach.

    Notes
    -----
    Without a trajectory ``q_r = 0``. The start is that of the spec's task (the point, the
    pose, or the joints), and of the joints for a trajectory of kind ``joint``.
    """
    q0 = np.zeros(system.f)
    if spec.trajectory is None:
        return q0, {"q_r": q0[: system.n_r].tolist(),
                    "source": "zero joint coordinates (no trajectory)"}
    start = tuple(make_path(spec.trajectory).start)
    q0 = kinematic_start(system, start, spec.trajectory.guess, task=path_task(spec))
    r_model = system.point(q0).r
    return q0, {
        "q_r": q0[: system.n_r].tolist(),
        "source": "rigid inverse kinematics (Newton) of the trajectory start at t = 0",
        "trajectory_start": [float(x) for x in start],
        "end_effector": [float(x) for x in r_model],
        "rigid_end_effector": [float(x) for x in system.point_position(q0)],
    }


def _hz(w2: np.ndarray) -> np.ndarray:
    return np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi)


def _eig_w2(K: np.ndarray, M: np.ndarray, n: int | None = None) -> np.ndarray:
    """Eigenvalues omega^2 of K v = omega^2 M v, ascending, accurate for the low ones
    (only the lowest ``n`` if given).

    Solved as M v = mu K v with mu = 1 / omega^2: a dense solver's eigenvalue errors are
    of the order of eps times the largest eigenvalue, and in the flexibility form the
    largest are the low modes. (In the stiffness form, the axial DOFs of the unreduced
    FE model, 1e5-1e6 times stiffer than the first bending mode, would swamp the first
    frequencies with relative errors of 1e-5.) K must be positive definite, which it is
    for the elastic coordinates of arms clamped in their frames.
    """
    size = K.shape[0]
    if size == 0:
        return np.zeros(0)
    n = size if n is None else min(n, size)
    try:
        mu = scipy.linalg.eigh(M, K, eigvals_only=True, subset_by_index=[size - n, size - 1])
    except np.linalg.LinAlgError:  # K singular: fall back to the stiffness form
        return scipy.linalg.eigh(K, M, eigvals_only=True, subset_by_index=[0, n - 1])
    return np.sort(1.0 / mu)


def locked_frequencies(system: FlexibleMultibodySystem, q0, n: int | None = None) -> np.ndarray:
    """Natural frequencies (Hz) with every joint locked, about the rest state ``q0``.

    Parameters
    ----------
    system : the model
    q0 : ndarray (f,), the configuration
    n : only the lowest ``n`` (default: all)

    Returns
    -------
    ndarray (n_e,) or (n,), ascending: from the generalized eigenvalues of ``K_ee`` and
    ``M_ee(q0)``, the elastic blocks of Eq. (2).
    """
    M = system.mass_matrix(np.asarray(q0, float))
    e = system.e_slice
    return _hz(_eig_w2(system.stiffness[e, e], M[e, e], n))


def free_frequencies(system: FlexibleMultibodySystem, q0, n: int | None = None) -> np.ndarray:
    """Natural frequencies (Hz) with every joint free (no torque), about ``q0``.

    Parameters
    ----------
    system : the model
    q0 : ndarray (f,), the configuration
    n : only the lowest ``n`` (default: all)

    Returns
    -------
    ndarray (n_e,) or (n,), ascending: from the non-zero eigenvalues of ``K`` and ``M(q0)`` over all
    coordinates of Eq. (1); the ``n_r`` rigid-body zero modes are dropped by
    eliminating the joint coordinates, ``K_ee v = omega^2 (M_ee - M_re^T M_rr^-1 M_re) v``.
    """
    M = system.mass_matrix(np.asarray(q0, float))
    r, e = system.r_slice, system.e_slice
    M_cond = M[e, e] - M[e, r] @ np.linalg.solve(M[r, r], M[r, e])
    M_cond = 0.5 * (M_cond + M_cond.T)
    return _hz(_eig_w2(system.stiffness[e, e], M_cond, n))


def _elements(body) -> list[int]:
    return [p.elements for p in body.parts if isinstance(p, ElasticPart)]


def _body_entry(body) -> dict:
    phi, psi = body.tip_values() if body.n_modes else (np.zeros(0), np.zeros(0))
    if not body.n_modes:
        where = None
    else:
        where = "tip of the elastic part" if body.reduction == "bare" else "end of the arm"
    modes = [{"index": i + 1, "frequency_hz": float(w / (2 * np.pi)), "Phi_tip": float(p),
              "Psi_tip": float(s)}
             for i, (w, p, s) in enumerate(zip(body.mode_omega, phi, psi, strict=True))]
    parts = []
    for p in body.parts:
        if isinstance(p, RigidPart):
            parts.append({"kind": "rigid", "start": p.start, "end": p.end, "mass": p.mass,
                          "inertia": p.inertia})
        else:
            parts.append({"kind": "elastic", "start": p.start, "end": p.end,
                          "mass": p.mass, "thickness": p.thickness, "height": p.height,
                          "elements": p.elements})
    return {
        "name": body.name,
        "mass": float(body.integrals.mass),
        "length": float(body.length),
        "reduction": body.reduction,
        "shape_functions": int(body.n_modes),
        "elements": _elements(body),
        "tip_values_at": where,
        "modes": modes,
        "parts": parts,
    }


def describe(spec) -> dict:
    """Masses, modal data, natural frequencies and the geometric Gamma of a manipulator.

    Parameters
    ----------
    spec : ManipulatorSpec, a preset name, a JSON/YAML path or a dict
        (see relocate.systems.resolve)

    Returns
    -------
    dict with the keys

    - ``name``; ``modes`` (shape functions per elastic part), ``reduction``,
      ``elements`` (the element count of every elastic part if they agree, else the
      list of counts in body order); ``coordinates`` (``f``, ``n_r``, ``n_e``)
    - ``total_mass`` (kg) and ``masses`` (kg per body)
    - ``bodies``: per body its mass, length, parts and modal data: for each shape
      function its frequency (Hz; of the bare part for ``bare``, of the whole clamped
      arm for ``arm``) and the tip values ``Phi`` (transverse displacement) and ``Psi``
      (slope) used in Eqs. (11)-(15)
    - ``start_configuration`` (see start_configuration)
    - ``frequencies_locked_hz`` and ``frequencies_free_hz`` at that configuration
      (see locked_frequencies, free_frequencies)
    - ``gamma_geometric``: the Gamma of Eqs. (13)-(16) (paper Eq. (22) for the default
      serial preset) as a list of rows, or None with ``gamma_geometric_note`` for
      systems that are not serial chains of revolute joints
    - ``decoupling_ratio_geometric``: det(H M^-1 B) of the geometric output over that of
      the collocated one (Gamma = 0) at the start configuration (see decoupling_ratio);
      None without a geometric Gamma
    - with a trajectory: ``task``; ``trajectory`` (kind, times, the joint coordinates
      at the start and the end, the rigid inverse kinematics checked along the whole
      path first: a point out of reach or a singular pose raises WorkspaceError with its
      time and point); ``minimum_phase_scale``: where along s x the geometric Gamma the
      zero dynamics at the start and end turn non-minimum phase
      (relocate.zero_dynamics.minimum_phase_scale: ``scale``, ``bracket``, ``margins``)
    - with gravity: ``gravity``: the rest state of the collocated output (Gamma = 0) at
      the start, its end-effector's static deflection ``static_deflection_m`` (m) and the
      ``holding_input`` (N m or N) of Eq. (8)
    """
    spec = spec_of(spec)
    if spec.loops:
        return describe_loops(spec)
    system = build_tree(spec)
    q0, start = start_configuration(system, spec)
    bodies = [_body_entry(b) for b in system.bodies]
    counts = [n for b in bodies for n in b["elements"]]
    out = {
        "name": spec.name,
        "modes": spec.modes,
        "reduction": spec.reduction,
        "elements": counts[0] if counts and len(set(counts)) == 1 else counts,
        "coordinates": {"f": system.f, "n_r": system.n_r, "n_e": system.n_e},
        "total_mass": float(sum(b["mass"] for b in bodies)),
        "masses": {b["name"]: b["mass"] for b in bodies},
        "bodies": bodies,
        "start_configuration": start,
        "frequencies_locked_hz": locked_frequencies(system, q0).tolist(),
        "frequencies_free_hz": free_frequencies(system, q0).tolist(),
    }
    traj = None
    if spec.trajectory is not None:
        traj = KinematicTrajectory.from_spec(spec, system)
        out["task"] = spec.task
        out["trajectory"] = _trajectory_entry(spec, traj)
    try:
        G = (geometric_gamma(system) if traj is None else task_gamma(system, spec.task, q0))
    except ValueError as exc:
        out["gamma_geometric"] = out["decoupling_ratio_geometric"] = None
        out["gamma_geometric_note"] = str(exc)
        G = None
    else:
        out["gamma_geometric"] = G.tolist()
        out["decoupling_ratio_geometric"] = decoupling_ratio(system, G, q0)
    if traj is not None and G is not None:
        rest = np.stack([traj.rest("start"), traj.rest("end")])
        out["minimum_phase_scale"] = {k: v for k, v in minimum_phase_scale(
            system, G, rest).items() if k != "grid"}
    if traj is not None and has_gravity(system):
        q, u = rest_state(system, np.zeros((system.n_r, system.n_e)), traj.rest("start"))
        q_rigid = np.concatenate([q[: system.n_r], np.zeros(system.n_e)])
        out["gravity"] = {
            "vector": [float(g) for g in system.gravity],
            "static_deflection_m": float(np.linalg.norm(
                system.point_position(q) - system.point_position(q_rigid))),
            "holding_input": u.tolist(),
            "note": "the rest state of the collocated output (Gamma = 0) at the start"}
    return out


def describe_loops(spec) -> dict:
    """describe() of a machine with kinematic loops: masses and modal data of the cut
    tree's bodies, the loops, the start configuration (the rigid inverse kinematics with
    the loops closed), the constrained natural frequencies there (relocate.inversion.
    loop_output.loop_frequencies: joints locked, i.e. the actuated ones, the loops
    closed; and free), the trajectory checked along its whole path and the weights of the
    output (one per elastic coordinate that moves the end-effector, their J_e columns'
    lengths ``phi``)."""
    system = spec.build()
    tree = system.tree
    two_car = two_car_topology(system) is not None
    rigid, ee = desired_trajectories(spec, system)
    q0 = rigid.configuration(np.array([0.0]))[0]
    bodies = [_body_entry(b) for b in tree.bodies]
    locked, free = loop_frequencies(system, q0)
    out = parallel_servo(system, ee).output
    G = parallel_gamma(system) if two_car else loop_gamma(system, q0)
    counts = [n for b in bodies for n in b["elements"]]
    return {
        "name": spec.name, "modes": spec.modes, "reduction": spec.reduction,
        "elements": counts[0] if counts and len(set(counts)) == 1 else counts,
        "coordinates": {"f": tree.f, "n_r": tree.n_r, "n_e": tree.n_e, "n_c": system.n_c},
        "total_mass": float(sum(b["mass"] for b in bodies)),
        "masses": {b["name"]: b["mass"] for b in bodies}, "bodies": bodies,
        "loops": [lp.model_dump() for lp in spec.loops],
        "start_configuration": {"q_r": q0[: tree.n_r].tolist(), "source": "rigid inverse "
                                "kinematics (Newton on the task and loop equations)"},
        "frequencies_locked_hz": locked.tolist(), "frequencies_free_hz": free.tolist(),
        "frequencies_note": "constrained by the loops; locked: the actuated joints held",
        "task": spec.task, "trajectory": _trajectory_entry(spec, rigid),
        "weights": {"n": int(out.phi.size), "phi": out.phi.tolist(),
                    "frame": "secant"},
        "gamma_geometric": G.tolist(),
    }


def _trajectory_entry(spec, traj) -> dict:
    """The trajectory's kind, times and the joint coordinates at its start and end."""
    tr = spec.trajectory
    q = traj.joints(np.array([0.0, traj.horizon]))[0]
    entry = {"kind": tr.kind, "t0": float(traj.t0), "tf": float(traj.tf),
             "horizon": float(traj.horizon), "q_r_start": q[0].tolist(),
             "q_r_end": q[1].tolist(),
             "checked": "rigid inverse kinematics along the whole path (1 ms nodes)"}
    if tr.kind == "waypoints":
        entry["blend"] = tr.blend
    return entry


def decoupling_ratio(system, Gamma, q) -> float:
    """det(H M^-1 B) (Eq. (4)) of the output y = q_r + Gamma q_e over that of the
    collocated output (Gamma = 0), both at the configuration q (f,).

    0 means the output has lost the relative degree {2, ..., 2} of Eq. (4) there. For the
    geometric Gamma (the linearized end-effector) it falls towards 0 as shape functions
    are added: a joint torque does not accelerate the tip of a continuous beam at once.
    """
    q = np.asarray(q, float)
    d = np.linalg.det(decoupling_matrix(system, Gamma, q)[0])
    d0 = np.linalg.det(decoupling_matrix(system, np.zeros_like(Gamma), q)[0])
    return float(d / d0)


def _bodies_at(tree, q, samples: int = 2) -> list[dict]:
    """Every body's axis from x = 0 to its far end at the configuration q (f,): ``name``,
    ``x``, ``y`` (m) at ``samples`` stations (2: the rigid axis; more: a deformed one)."""
    out = []
    for b, body in enumerate(tree.bodies):
        pts = np.array([tree.point_position(q, MarkedPoint(b, float(x)))
                        for x in np.linspace(0.0, body.length, samples)])
        out.append({"name": body.name, "x": pts[:, 0].tolist(), "y": pts[:, 1].tolist()})
    return out


def drawing(system, trajectory, points: int = 200, rest=None) -> dict:
    """What a picture of a motion shows, as data: the desired end-effector path
    (``path``: ``x``, ``y`` at ``points`` times from t0 to tf), the rigid machine at the
    start and the end of the motion (``start``, ``end``: each body's axis from its joint
    to its far end) and, given ``rest`` (a configuration q (f,)), the machine there with
    its deformation (``rest``: e.g. the static equilibrium under gravity). Used by
    ``relocate describe --plot`` (plot_drawing) and by the dashboard."""
    tree = getattr(system, "tree", system)
    t = np.linspace(trajectory.t0, trajectory.tf, points)
    r = trajectory.end_effector(t)
    q = trajectory.configuration(np.array([0.0, trajectory.horizon]))
    out = {"path": {"x": r[:, 0].tolist(), "y": r[:, 1].tolist()},
           "start": _bodies_at(tree, q[0]), "end": _bodies_at(tree, q[1])}
    if rest is not None:
        out["rest"] = _bodies_at(tree, np.asarray(rest, float), 21)
    return out
