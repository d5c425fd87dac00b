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

from .inversion.normal_form import decoupling_matrix
from .kinematics import start_configuration as kinematic_start
from .model import ElasticPart, FlexibleMultibodySystem, RigidPart
from .outputs import geometric_gamma
from .systems import ManipulatorSpec, resolve

__all__ = [
    "start_configuration",
    "locked_frequencies",
    "free_frequencies",
    "describe",
    "decoupling_ratio",
    "spec_of",
    "build_tree",
]


def spec_of(spec) -> ManipulatorSpec:
    spec = resolve(spec)
    if getattr(spec, "loops", None):
        raise ValueError(f"{spec.name!r} has kinematic loops; describe handles tree "
                         "systems (locked/free frequencies of a closed loop need its "
                         "constraints)")
    return spec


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
    Without a trajectory, or for a system whose joints the end-effector does not fix
    (not two joint coordinates), ``q_r = 0``.
    """
    q0 = np.zeros(system.f)
    if spec.trajectory is None or system.n_r != 2:
        why = "no trajectory" if spec.trajectory is None else f"{system.n_r} joint coordinates"
        return q0, {"q_r": q0[: system.n_r].tolist(),
                    "source": f"zero joint coordinates ({why})"}
    start = tuple(spec.trajectory.start)
    q0 = kinematic_start(system, start)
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
    """
    spec = spec_of(spec)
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
    try:
        G = geometric_gamma(system)
    except ValueError as exc:
        out["gamma_geometric"] = out["decoupling_ratio_geometric"] = None
        out["gamma_geometric_note"] = str(exc)
    else:
        out["gamma_geometric"] = G.tolist()
        out["decoupling_ratio_geometric"] = decoupling_ratio(system, G, q0)
    return out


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
