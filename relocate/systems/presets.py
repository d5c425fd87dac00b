"""Built-in presets: the seed paper's serial manipulator (shared/spec/REFERENCE.md sec. 1)
in the default reduction and in the paper's (``serial-paper``), and the parallel one.

Values marked *chosen* in REFERENCE.md (E, damping, rigid-part inertias, the path) are
the defaults here and are documented in the README.
"""

from __future__ import annotations

import math

from .schema import ManipulatorSpec

__all__ = ["PRESETS", "preset", "serial_spec"]


def serial_spec(thickness_e1: float = 0.9e-3, modes: int = 3, reduction: str = "arm",
                elements: int = 16, name: str | None = None,
                kinematics: str = "quadratic") -> ManipulatorSpec:
    """The serial flexible manipulator of paper Sec. 3-4 (Fig. 1).

    ``thickness_e1`` (m): 0.9 mm reproduces the paper's Eq. (22); the text says 1.27 mm
    (preset ``serial-1.27``). Arm 1 hangs from joint 1 pointing along -y at alpha = 0
    (the frame of Eq. (10)); beta is relative to arm 1's tip frame.

    ``modes`` and ``reduction``: 3 ``arm`` eigenmodes per elastic part by default, the
    smallest reduction whose locked- and free-joint frequencies are all within 1 % of the
    independent engine's and whose verified swarm optimum is within 10 % of its
    prediction (README, "Verification in an independent engine"); the paper's 2 ``bare``
    modes per arm are preset ``serial-paper``.

    ``kinematics``: ``quadratic`` by default, the second-order deformation kinematics
    whose open-loop gap to the independent engine is 94 times smaller than the linear
    model's under S1's torques (README, "Second-order deformation kinematics");
    ``serial-paper`` keeps the paper's ``linear`` one.
    """
    arm1 = {
        "name": "arm1",
        "joint": {"kind": "revolute", "parent": "ground", "at": [0.0, 0.0],
                  "angle": -math.pi / 2},
        "parts": [
            {"kind": "rigid", "start": 0.0, "end": 0.0635, "mass": 0.50, "inertia": 3.0e-4},
            {"kind": "elastic", "start": 0.0635, "end": 0.2725, "thickness": thickness_e1,
             "height": 0.0762, "elements": elements},
            {"kind": "rigid", "start": 0.2725, "end": 0.351, "mass": 1.00, "inertia": 5.0e-4},
        ],
    }
    arm2 = {
        "name": "arm2",
        "joint": {"kind": "revolute", "parent": "arm1", "at": 0.351, "angle": 0.0},
        "parts": [
            {"kind": "rigid", "start": 0.0, "end": 0.0625, "mass": 0.25, "inertia": 1.0e-4},
            {"kind": "elastic", "start": 0.0625, "end": 0.2725, "thickness": 0.9e-3,
             "height": 0.0381, "elements": elements},
            {"kind": "rigid", "start": 0.2725, "end": 0.2875, "mass": 0.10, "inertia": 5.0e-6},
        ],
    }
    return ManipulatorSpec.model_validate({
        "name": name or ("serial" if abs(thickness_e1 - 0.9e-3) < 1e-12
                         else f"serial-{thickness_e1*1e3:g}"),
        "material": {"E": 2.1e11, "rho": 7850.0, "damping": 1.0e-3},
        "modes": modes,
        "reduction": reduction,
        "kinematics": kinematics,
        "bodies": [arm1, arm2],
        "end_effector": {"body": "arm2"},
        "trajectory": {"start": [0.15, -0.45], "end": [0.35, -0.45], "t0": 0.2, "tf": 1.2,
                       "horizon": 1.6},
    })


PRESETS = {
    "serial": lambda: serial_spec(0.9e-3),
    # the paper's model: 2 bare clamped-free modes per arm and linear kinematics (its
    # Eq. (22) is computed on it)
    "serial-paper": lambda: serial_spec(0.9e-3, modes=2, reduction="bare",
                                        name="serial-paper", kinematics="linear"),
    "serial-1.27": lambda: serial_spec(1.27e-3),
    # lazy: relocate.systems.parallel imports this package's schema
    "parallel": lambda: __import__("relocate.systems.parallel",
                                   fromlist=["parallel_spec"]).parallel_spec(),
}


def preset(name: str) -> ManipulatorSpec:
    """The spec of a built-in preset by name (see PRESETS)."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise KeyError(f"unknown preset {name!r}; presets: {', '.join(PRESETS)}") from None
