"""Flexible multibody model: beam finite elements, modal reduction, shape integrals and a
planar tree of flexible bodies (floating frame of reference, small deformation)."""

from .beam import ArmFE, ElasticPart, RigidPart, beam_element_matrices, hermite
from .body import Body, ShapeIntegrals
from .modes import REDUCTIONS, arm_modes, bare_modes, reduce_arm
from .system import FlexibleMultibodySystem, Joint, MarkedPoint, PointKinematics, rot

__all__ = [
    "ArmFE", "ElasticPart", "RigidPart", "beam_element_matrices", "hermite",
    "Body", "ShapeIntegrals", "REDUCTIONS", "arm_modes", "bare_modes", "reduce_arm",
    "FlexibleMultibodySystem", "Joint", "MarkedPoint", "PointKinematics", "rot",
]
