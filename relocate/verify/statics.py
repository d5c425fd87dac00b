"""Gravity in the engine model (relocate.verify.engine) and its static start.

In-plane gravity is a mass-proportional load on every rigid body and every ANCF cable
element (``LoadMassProportional`` on a ``MarkerBodyMass``). A machine in the vertical
plane starts as the project's inverse model does, from the static equilibrium under
gravity with the beams deflected: the engine's own equilibrium with every joint held at
the start's joint coordinates (a twin of the model with the joints held there,
``hold_joints``, solved by Exudyn's static solver), whose
coordinates become the initial ones of the model that is integrated. The joints are
then free, driven by the feedforward (which at t = 0 holds the project's model against
gravity) and, with feedback, the PID.
"""

from __future__ import annotations

import math

import numpy as np

from .run import NEWTON_ATOL

__all__ = ["add_gravity", "hold_joints", "static_coordinates"]


def add_gravity(model) -> None:
    """Add the spec's in-plane gravity to an engine model being built: a
    mass-proportional load on each rigid segment's body and each cable element."""
    from exudyn.itemInterface import LoadMassProportional, MarkerBodyMass

    g = [float(model.spec.gravity[0]), float(model.spec.gravity[1]), 0.0]
    for segs in model.bodies:
        for s in segs:
            for obj in ([s.obj] if s.kind == "rigid" else s.elements):
                marker = model.mbs.AddMarker(MarkerBodyMass(bodyNumber=obj))
                model.mbs.AddLoad(LoadMassProportional(markerNumber=marker, loadVector=g))


def _turned_parent_marker(model, info, angle):
    """A rigid marker on the joint's parent frame at the joint, turned by ``angle``
    (rad): on the ground or on a rigid parent part; None on a cable node."""
    import exudyn as exu
    from exudyn.itemInterface import MarkerBodyRigid

    c, s = math.cos(angle), math.sin(angle)
    rotation = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    seg = info["parent_seg"]
    if seg is None:
        body, local = model.ground, [float(info["at"][0]), float(info["at"][1]), 0.0]
    elif seg.kind == "rigid":
        xc, yc = seg.centre
        body, local = seg.obj, [info["x_parent"] - xc, -yc, 0.0]
    else:
        return None
    return model.mbs.AddMarker(MarkerBodyRigid(
        bodyNumber=body, localHT=exu.HT(rotation=rotation, translation=local)))


def hold_joints(model) -> None:
    """Hold every joint of an assembled engine model at its start: a revolute joint's
    relative rotation at the start's (``ObjectJointGeneric`` on the rotation axis, the
    parent's joint frame turned by the start's relative angle, angle + q_r0), a car's
    slide (relocate.verify.linear.lock_joints); then assemble again.

    Raises ValueError for a joint on a cable node away from a rigid part (no frame to
    turn there)."""
    from exudyn.itemInterface import ObjectJointGeneric

    from .linear import lock_joints

    cars = [i for i in model.joint_info if i["kind"] != "revolute"]
    for i, info in enumerate(model.joint_info):
        if info["kind"] != "revolute":
            continue
        marker = _turned_parent_marker(model, info, info["angle"] + float(model.q_r0[i]))
        if marker is None:
            raise ValueError("the engine holds a joint under gravity on a rigid part or "
                             "the ground, not on a cable node")
        model.mbs.AddObject(ObjectJointGeneric(markerNumbers=[marker, info["m_child"]],
                                               constrainedAxes=[0, 0, 0, 0, 0, 1]))
    if cars:
        saved, model.joint_info = model.joint_info, cars
        try:
            lock_joints(model)
        finally:
            model.joint_info = saved
    model.mbs.Assemble()


def static_coordinates(model_class, spec, q_r0, **options) -> tuple[np.ndarray, dict]:
    """The ODE2 coordinates of the static equilibrium under gravity with every joint held
    at ``q_r0`` (a twin of the model with hold_joints), and what it reached:
    ``end_effector`` (m) and ``deflection_m``, its distance from the rigid end-effector.

    Raises
    ------
    RuntimeError if Exudyn's static solver does not converge.
    """
    twin = model_class(spec, q_r0, static_start=False, **options)
    hold_joints(twin)
    rigid = twin.end_effector().copy()
    exu = twin.exu
    sim = exu.SimulationSettings()
    sim.staticSolver.verboseMode = 0
    newton = sim.staticSolver.newton
    # the residual's round-off floor is about 2e-8 N (relocate.verify.run.NEWTON_ATOL)
    newton.relativeTolerance = 1e-8
    newton.absoluteTolerance = NEWTON_ATOL * max(1.0, twin.stiffness_factor)
    sim.solution.file.write = False
    exu.config.printToConsole = False
    try:
        ok = exu.SolveStatic(twin.mbs, sim, showHints=False, showCausingItems=False)
    finally:
        exu.config.printToConsole = True
    if not ok:
        raise RuntimeError("the engine's static equilibrium under gravity did not converge")
    ee = twin.end_effector().copy()
    coords = np.asarray(twin.mbs.systemData.GetODE2Coordinates(), float)
    return coords, {"end_effector": ee.tolist(),
                    "deflection_m": float(np.linalg.norm(ee - rigid))}
