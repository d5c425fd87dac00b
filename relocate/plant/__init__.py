"""The manipulator problem as one interface (relocate.plant.base.Plant), implemented for
a tree of flexible bodies (``TreePlant``, the serial arm) and a machine with a kinematic
loop (``LoopPlant``, the parallel two-car manipulator). ``make_plant`` is the one place
where the choice between them is made: from the spec, by whether it has loops.

    >>> from relocate.plant import make_plant
    >>> plant = make_plant("serial")
    >>> inverse = plant.invert("rigid", "classical")      # S1: Gamma = 0, Eq. (9)
    >>> round(1e3 * plant.simulate(inverse).max_e_abs, 1)  # mm, joint PID at 5 Hz
    128.2
"""

from __future__ import annotations

from ..systems import resolve
from .base import INVERSE_DT, METHODS, Inverse, Plant
from .loops import LoopPlant
from .nearest import nearest_invertible
from .tree import TreePlant

__all__ = ["make_plant", "Plant", "Inverse", "TreePlant", "LoopPlant", "METHODS",
           "INVERSE_DT", "nearest_invertible"]


def make_plant(system="serial", modes: int | None = None,
               reduction: str | None = None, kinematics: str | None = None) -> Plant:
    """The plant of ``system`` (a preset name, a spec file path, a spec dict or a
    ManipulatorSpec; relocate.systems.resolve) with the shape-function count, the
    reduction and the deformation kinematics (``linear``, ``quadratic``) overridden if
    given: a LoopPlant for a spec with kinematic loops, else a TreePlant."""
    spec = resolve(system, modes=modes, reduction=reduction, kinematics=kinematics)
    return LoopPlant(spec) if spec.loops else TreePlant(spec)

