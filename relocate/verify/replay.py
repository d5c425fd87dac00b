"""Replay a feedforward in the engine and compare the end-effector with the desired path.

The engine model (relocate.verify.engine) starts at the CSV's joint coordinates and rates
at t = 0, undeformed, and is driven by the CSV's inputs (cubic splines through its grid,
as the project's own verification simulation does), open loop and with the joint (or car)
PID tracking the CSV's joint references. The end-effector errors are those of the
project (relocate/simulate.py): e = r_d - r split along the path direction (e_ip), normal
to it (e_op, positive to the left) and e_abs = |e|, on the CSV's grid.

PID gains (``default_gains``):

- joints with torques (the serial arm): the project's design, by value: with J the
  rigid-coordinate block M_rr of the project's mass matrix at the start (the arms taken
  rigid; over the actuated joints), w = 2 pi bandwidth: K_p = w^2 J, K_d = 2 w J,
  K_i = 0.1 w K_p (full matrices), 5 Hz by default. A bandwidth per joint gives
  the diagonal gains K_p,i = w_i^2 J_ii, K_d,i = 2 w_i J_ii, K_i,i = 0.1 w_i K_p,i.
- cars (the parallel machine): the project's CarPID by value, K_p = 4.0e3 N/m,
  K_i = 2.0e4 N/(m s), K_d = 1.6e2 N s/m per car; with a bandwidth, the formula above
  with J = M_rr of the cut tree over the car coordinates.
- ``--kp``/``--kd``/``--ki`` give diagonal gains directly (K_i 0 unless given).
"""

from __future__ import annotations

import time

import numpy as np

from .engine import DEFAULT_ELEMENTS, DEFAULT_STEP, EngineModel, PIDGains
from .feedforward import Feedforward

__all__ = [
    "PID_BANDWIDTH_HZ",
    "CAR_PID",
    "rigid_inertia",
    "default_gains",
    "path_errors",
    "replay",
    "error_summary",
    "predicted_errors",
    "pose_errors",
    "START_TOL",
]

#: the project's joint PID bandwidth (relocate/simulate.py), Hz
PID_BANDWIDTH_HZ = 5.0
#: the project's car PID (relocate/simulate_parallel.py CarPID): kp, ki, kd
CAR_PID = (4.0e3, 2.0e4, 1.6e2)
#: largest distance (m) of the spec's end-effector at the CSV's first joint coordinates
#: from the desired path's start: a CSV of another system is refused
START_TOL = 1e-3


def rigid_inertia(spec, q_r0) -> np.ndarray:
    """The rigid inertia M_rr (n_r x n_r) of the project's model at ``q_r0``, q_e = 0
    (the cut tree for a spec with loops).

    Parameters
    ----------
    spec : ManipulatorSpec
    q_r0 : joint coordinates (n_r,)

    Returns
    -------
    ndarray (n_r, n_r)
    """
    tree = spec.build_tree()
    q = np.zeros(tree.f)
    q[: tree.n_r] = q_r0
    return np.asarray(tree.mass_matrix(q[None]))[0][: tree.n_r, : tree.n_r]


def _per_joint(values, m, name):
    v = np.atleast_1d(np.asarray(values, float))
    if v.size == 1:
        v = np.full(m, float(v[0]))
    if v.size != m:
        raise ValueError(f"{name}: give one value or one per actuated joint ({m})")
    return v


def default_gains(spec, q_r0, bandwidth_hz=None, kp=None, kd=None, ki=None) -> PIDGains:
    """The PID gains of the replay (see the module docstring).

    Parameters
    ----------
    spec : ManipulatorSpec
    q_r0 : joint coordinates at the start (n_r,)
    bandwidth_hz : None (the project's default), one value, or one per actuated joint
    kp, kd, ki : diagonal gains (one value or one per actuated joint); ``kp`` and ``kd``
        together replace the bandwidth design

    Returns
    -------
    PIDGains over the actuated joints.
    """
    act = [i for i, b in enumerate(spec.bodies) if b.joint.actuated]
    m = len(act)
    if (kp is None) != (kd is None):
        raise ValueError("give --kp and --kd together")
    if kp is not None:
        kpv, kdv = _per_joint(kp, m, "--kp"), _per_joint(kd, m, "--kd")
        kiv = np.zeros(m) if ki is None else _per_joint(ki, m, "--ki")
        return PIDGains(np.diag(kpv), np.diag(kiv), np.diag(kdv), "given diagonal gains")
    kinds = {spec.bodies[i].joint.kind for i in act}
    if bandwidth_hz is None and kinds == {"prismatic"}:
        kp_, ki_, kd_ = CAR_PID
        eye = np.eye(m)
        return PIDGains(kp_ * eye, ki_ * eye, kd_ * eye,
                        "the project's car PID (kp 4.0e3 N/m, ki 2.0e4 N/(m s), kd 1.6e2 N s/m)")
    J = rigid_inertia(spec, q_r0)[np.ix_(act, act)]
    bw = PID_BANDWIDTH_HZ if bandwidth_hz is None else bandwidth_hz
    bwv = np.atleast_1d(np.asarray(bw, float))
    if bwv.size == 1:
        w = 2 * np.pi * float(bwv[0])
        kp_m = w**2 * J
        return PIDGains(kp_m, 0.1 * w * kp_m, 2 * w * J,
                        f"Kp = w^2 J, Kd = 2 w J, Ki = 0.1 w Kp at {float(bwv[0]):g} Hz "
                        "(J = M_rr at the start)")
    w = 2 * np.pi * _per_joint(bwv, m, "--bandwidth")
    Jd = np.diag(J)
    kpv = w**2 * Jd
    return PIDGains(np.diag(kpv), np.diag(0.1 * w * kpv), np.diag(2 * w * Jd),
                    "per joint Kp,i = w_i^2 J_ii, Kd,i = 2 w_i J_ii, Ki,i = 0.1 w_i Kp,i at "
                    + ", ".join(f"{b:g}" for b in bwv) + " Hz")


def path_errors(r_d, r, direction):
    """(e_ip, e_op, e_abs) of e = r_d - r (T, 2) along the unit ``direction``, normal to it
    (positive to the left) and absolute (m).

    Parameters
    ----------
    r_d, r : ndarray (T, 2)
    direction : (2,)

    Returns
    -------
    tuple of three ndarray (T,)
    """
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    n = np.array([-d[1], d[0]])
    e = np.asarray(r_d) - np.asarray(r)
    return e @ d, e @ n, np.linalg.norm(e, axis=1)


def error_summary(e_ip, e_op, e_abs) -> dict:
    """The maxima of the errors.

    Parameters
    ----------
    e_ip, e_op, e_abs : arrays (T,) (m)

    Returns
    -------
    dict ``max_e_abs_m``, ``max_e_ip_m`` (of |e_ip|), ``max_e_op_m`` (of |e_op|)
    """
    return {"max_e_abs_m": float(np.max(e_abs)), "max_e_ip_m": float(np.max(np.abs(e_ip))),
            "max_e_op_m": float(np.max(np.abs(e_op)))}


def pose_errors(spec, e_abs, phi_d, phi):
    """The pose task's e_abs = sqrt(e^2 + (l e_phi)^2) with e_phi = phi_d - phi (rad) and
    l the end-effector's distance from its body's joint (relocate.plant.tree_objective),
    and e_phi."""
    ee = spec.end_effector
    body = next(b for b in spec.bodies if b.name == ee.body)
    length = float(np.hypot(body.length if ee.x is None else ee.x, ee.y))
    e_phi = np.asarray(phi_d) - np.asarray(phi)
    return np.sqrt(np.asarray(e_abs) ** 2 + (length * e_phi) ** 2), e_phi


def replay(spec, ff: Feedforward, *, gains: PIDGains | None = None,
           elements: int = DEFAULT_ELEMENTS, step: float = DEFAULT_STEP,
           horizon: float | None = None, **engine_options) -> dict:
    """Replay ``ff`` in the engine, open loop (``gains=None``) or with the PID.

    Parameters
    ----------
    spec : ManipulatorSpec
    ff : Feedforward (relocate.verify.feedforward.read_feedforward)
    gains : PIDGains over the actuated joints, or None for the open loop
    elements : ANCF elements per elastic part
    step : time step (s)
    horizon : end time (default: the CSV's last time)
    engine_options : passed to EngineModel (``stiffness_factor``, ``damping``)

    Returns
    -------
    dict with ``status``, ``message``, ``max_e_abs_m``, ``max_e_ip_m``, ``max_e_op_m``
    (None if failed), ``max_loop_residual_m``, ``max_joint_deviation`` and
    ``final_joint_deviation`` (engine minus the CSV's joint coordinates, per joint, rad or
    m), ``seconds``, ``gains`` (or None) and the
    time series ``series`` (``t``, ``x``, ``y``, ``e_ip``, ``e_op``, ``e_abs`` on the CSV
    grid, ``u`` the engine's total inputs).
    """
    t_wall = time.perf_counter()
    u_ff, refs = ff.splines()
    model = EngineModel(spec, ff.q[0], ff.qd[0], elements=elements, **engine_options)
    start = model.end_effector() if model.static_start_info is None else np.asarray(
        model.static_start_info["end_effector"])
    # under gravity the start is deflected: compare with the inverse model's own start
    ref = ff.r_d[0] if model.static_start_info is None or ff.r_model is None else ff.r_model[0]
    gap = float(np.linalg.norm(start - ref))
    if gap > START_TOL:
        raise ValueError(f"{ff.path}: at the CSV's start joint coordinates the end-effector of "
                         f"{spec.name!r} is {1e3 * gap:.3g} mm from the desired path's start; "
                         "is the CSV of another system?")
    act = model.actuated

    def ref_act(t):
        q, qd = refs(t)
        return q[act], qd[act]

    T = float(ff.t[-1]) if horizon is None else float(horizon)
    run = model.simulate(T, u_ff, step=step, references=ref_act if gains else None,
                         gains=gains)
    out = {"status": run.status, "message": run.message, "gains":
           None if gains is None else gains.to_dict(), "info": run.info}
    if not run.ok or len(run.t) < 2:
        out.update(max_e_abs_m=None, max_e_ip_m=None, max_e_op_m=None,
                   max_loop_residual_m=None, seconds=time.perf_counter() - t_wall,
                   series=None)
        return out
    t = ff.t[ff.t <= run.t[-1] + 1e-12]
    r = np.stack([np.interp(t, run.t, run.r_ee[:, k]) for k in range(2)], axis=1)
    e_ip, e_op, e_abs = path_errors(ff.r_d[: t.size], r, ff.direction)
    e_phi = None
    if ff.phi_d is not None:
        e_abs, e_phi = pose_errors(spec, e_abs, ff.phi_d[: t.size], np.interp(t, run.t, run.phi))
    out.update(error_summary(e_ip, e_op, e_abs))
    if e_phi is not None:
        out["max_e_phi_rad"] = float(np.abs(e_phi).max())
    if model.static_start_info is not None:
        out["static_start"] = model.static_start_info
    out["max_loop_residual_m"] = float(np.max(run.loop_residual))
    q_eng = np.stack([np.interp(t, run.t, run.q_r[:, k]) for k in range(run.q_r.shape[1])], 1)
    dq = q_eng - ff.q[: t.size]
    out["max_joint_deviation"] = np.abs(dq).max(axis=0).tolist()
    out["final_joint_deviation"] = dq[-1].tolist()
    out["seconds"] = time.perf_counter() - t_wall
    out["series"] = {"t": t, "x": r[:, 0], "y": r[:, 1], "e_ip": e_ip, "e_op": e_op,
                     "e_abs": e_abs}
    return out


def predicted_errors(ff: Feedforward, other: Feedforward | None = None, spec=None):
    """The project's predicted error of a feedforward, and what it is.

    Parameters
    ----------
    ff : the replayed feedforward
    other : optionally a second CSV of the same case with the project's simulation
        columns (``relocate invert --simulate --csv``)
    spec : the ManipulatorSpec, for the pose task's inverse-model error (pose_errors)

    Returns
    -------
    (label, (e_ip, e_op, e_abs)) or (None, None): the project's verification simulation
    when a CSV carries it, else the inverse model's own end-effector (x, y columns).
    """
    for src in (ff, other):
        if src is not None and src.predicted is not None:
            p = src.predicted
            return "project simulation", (p["e_ip"], p["e_op"], p["e_abs"])
    if ff.r_model is not None:
        e_ip, e_op, e_abs = path_errors(ff.r_d, ff.r_model, ff.direction)
        if spec is not None and ff.phi_d is not None and ff.phi_model is not None:
            e_abs = pose_errors(spec, e_abs, ff.phi_d, ff.phi_model)[0]
        return "project inverse model", (e_ip, e_op, e_abs)
    return None, None
