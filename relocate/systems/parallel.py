"""The parallel flexible manipulator of paper Sec. 5-7 (Fig. 5, 6): shared/spec/REFERENCE.md
section 2.

Two cars on one rail (the inertial x axis; prismatic joints, forces F1, F2 are the only
inputs), a long arm on car 1 and a short arm on car 2 (passive revolute joints), the loop
cut at the revolute joint between the far end of the short arm (x = 0.560 m on it) and
the middle of the long arm (x = 0.5405 m on it).

Coordinates (body order car_1, car_2, long_arm, short_arm)::

    q = [s1, s2, alpha, beta, q_e(long arm), q_e(short arm)]

with alpha and beta the arm angles from +x (the cars do not rotate, so the relative joint
angles are the absolute ones).

Reduction and frame (the project's choice; the paper uses proper orthogonal decomposition
with 12 + 6 shape functions and a secant frame for the long arm): each arm is one elastic
body whose shape functions are the lowest eigenmodes of the finite-element model of the
*whole* arm (elastic links and rigid parts together), reduction ``arm``, mass-normalised,
with the body frame a **tangent frame clamped at the arm's joint** (x = 0 on the arm).
Defaults: 6 shape functions for the long arm, 3 for the short arm. The output weights of
Eq. (57) are nevertheless taken in the paper's secant frame by default (see
relocate.inversion.servo): with the tangent frame the rigid output w = 0 is non-minimum
phase for this machine.
``ManipulatorSpec.modes`` counts shape functions per elastic part for the ``arm``
reduction (the long arm has two elastic links), so the long arm's body gets
``modes_long / 2`` and the short arm's ``modes_short``.

The cars are rigid bodies of 2.0 kg each (*chosen*), modelled as a point mass at the arm
joint (their rotary inertia plays no role: they only translate). Values marked *chosen*
in REFERENCE.md are the defaults here.
"""

from __future__ import annotations

import math

from .schema import ManipulatorSpec

__all__ = [
    "L_LONG",
    "L_SHORT",
    "X_LOOP_LONG",
    "ALPHA0",
    "DISPLACEMENT",
    "parallel_spec",
]

#: long arm length (m), end-effector station on the long arm
L_LONG = 1.081
#: short arm length (m): its far end is the loop joint
L_SHORT = 0.560
#: station of the loop joint on the long arm (m)
X_LOOP_LONG = 0.5405
#: initial long-arm angle (rad) and car-1 position (m)
ALPHA0 = math.radians(60.0)
S1_0 = 0.0
#: the test path runs from the initial end-effector point P0 to P0 + DISPLACEMENT (m)
DISPLACEMENT = (0.20, -0.15)


def _steel(start, end, elements):
    return {"kind": "elastic", "start": start, "end": end, "thickness": 0.002,
            "height": 0.080, "elements": elements}


def parallel_spec(modes_long: int = 6, modes_short: int = 3, elements: int = 16,
                  car_mass: float = 2.0, kinematics: str = "quadratic") -> ManipulatorSpec:
    """The parallel flexible manipulator of REFERENCE.md section 2 as a ManipulatorSpec.

    Parameters
    ----------
    modes_long : shape functions of the long arm (even: it has two elastic links and the
        ``arm`` reduction counts modes per elastic part)
    modes_short : shape functions of the short arm
    elements : finite elements per elastic link
    car_mass : mass of each car (kg, *chosen* 2.0)
    kinematics : deformation kinematics, ``quadratic`` (default: P4 replayed in the
        independent engine to 0.002 mm instead of the linear model's 0.074 mm) or
        ``linear`` (the paper's)

    Returns
    -------
    ManipulatorSpec with one loop (``build()`` gives a ConstrainedSystem) and the test
    trajectory from the initial end-effector point P0 = l_long [cos 60 deg, sin 60 deg]
    to P0 + (0.20, -0.15) m, t0 = 0.2 s, tf = 1.2 s, horizon 1.6 s.
    """
    if modes_long < 2 or modes_long % 2:
        raise ValueError(f"modes_long = {modes_long}: the long arm has two elastic links and "
                         "the 'arm' reduction counts modes per link, so give an even number")
    car = {"kind": "rigid", "start": 0.0, "end": 0.0, "mass": car_mass, "inertia": 0.0}
    long_arm = {
        "name": "long_arm",
        "joint": {"kind": "revolute", "parent": "car_1", "at": 0.0, "actuated": False},
        "modes": modes_long // 2,
        "parts": [
            {"kind": "rigid", "start": 0.0, "end": 0.060, "mass": 0.30, "inertia": 1.5e-4},
            _steel(0.060, 0.460, elements),
            {"kind": "rigid", "start": 0.460, "end": 0.621, "mass": 0.60, "inertia": 1.5e-3},
            _steel(0.621, 1.021, elements),
            {"kind": "rigid", "start": 1.021, "end": 1.081, "mass": 0.30, "inertia": 1.5e-4},
        ],
    }
    short_arm = {
        "name": "short_arm",
        "joint": {"kind": "revolute", "parent": "car_2", "at": 0.0, "actuated": False},
        "modes": modes_short,
        "parts": [
            {"kind": "rigid", "start": 0.0, "end": 0.080, "mass": 0.30, "inertia": 2.0e-4},
            _steel(0.080, 0.480, elements),
            {"kind": "rigid", "start": 0.480, "end": 0.560, "mass": 0.20, "inertia": 1.5e-4},
        ],
    }
    p0 = (S1_0 + L_LONG * math.cos(ALPHA0), L_LONG * math.sin(ALPHA0))
    p1 = (p0[0] + DISPLACEMENT[0], p0[1] + DISPLACEMENT[1])
    return ManipulatorSpec.model_validate({
        "name": "parallel",
        "material": {"E": 2.1e11, "rho": 7850.0, "damping": 1.0e-3},
        "modes": modes_short,
        "reduction": "arm",
        "kinematics": kinematics,
        "bodies": [
            {"name": "car_1", "joint": {"kind": "prismatic", "parent": "ground",
                                        "at": [0.0, 0.0], "axis": 0.0}, "parts": [car]},
            {"name": "car_2", "joint": {"kind": "prismatic", "parent": "ground",
                                        "at": [0.0, 0.0], "axis": 0.0}, "parts": [car]},
            long_arm,
            short_arm,
        ],
        "end_effector": {"body": "long_arm", "x": L_LONG},
        "loops": [{"body_a": "short_arm", "x_a": L_SHORT, "body_b": "long_arm",
                   "x_b": X_LOOP_LONG, "name": "short_arm-long_arm"}],
        "trajectory": {"start": list(p0), "end": list(p1), "t0": 0.2, "tf": 1.2,
                       "horizon": 1.6},
    })
