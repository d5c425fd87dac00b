"""The engine model linearized at its start: locked joints and natural frequencies."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["lock_joints", "frequencies"]


def lock_joints(model) -> None:
    """Lock every joint of an engine model before it is assembled: a revolute joint's
    relative rotation (``ObjectJointGeneric`` on the rotation axis only), a car's slide
    (a coordinate constraint on its node).

    Parameters
    ----------
    model : EngineModel (relocate.verify.engine) being built
    """
    from exudyn.itemInterface import (
        MarkerNodeCoordinate,
        ObjectConnectorCoordinate,
        ObjectJointGeneric,
    )

    mbs = model.mbs
    for info in model.joint_info:
        if info["kind"] == "revolute":
            if info["m_parent"] is None:
                raise ValueError("cannot lock a joint inside an elastic part")
            mbs.AddObject(ObjectJointGeneric(markerNumbers=[info["m_parent"], info["m_child"]],
                                             constrainedAxes=[0, 0, 0, 0, 0, 1]))
        else:
            c = 0 if abs(math.cos(info["axis"])) >= abs(math.sin(info["axis"])) else 1
            mg = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=model.ground_node(),
                                                    coordinate=0))
            mn = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=info["child"].node,
                                                    coordinate=c))
            mbs.AddObject(ObjectConnectorCoordinate(markerNumbers=[mg, mn]))


def frequencies(model, n: int | None = None) -> np.ndarray:
    """Undamped natural frequencies (Hz) of an engine model linearized at its start
    configuration (at rest), the constraints included by Exudyn's null-space projection
    (``ComputeODE2Eigenvalues``).

    Parameters
    ----------
    model : EngineModel (assembled)
    n : only the lowest ``n`` elastic frequencies (default: all)

    Returns
    -------
    ndarray, ascending. With free joints the mechanism's rigid-body modes (as many as its
    degrees of freedom, ``model.rigid_modes``) are dropped.
    """
    sim = model.exu.SimulationSettings()
    w2, _ = model.mbs.ComputeODE2Eigenvalues(simulationSettings=sim, useAbsoluteValues=True)
    f = np.sort(np.sqrt(np.abs(np.asarray(w2, float))) / (2 * np.pi))
    f = f[model.rigid_modes:]
    return f if n is None else f[:n]
