"""Kinematics from the spec: the rigid inverse kinematics of the end-effector and the
loop closures by Newton's method (``newton``), the closed forms of the paper's two
machine types as its starting guesses and test oracles (``closed_forms``), and the desired
trajectories along the spec's path (``trajectories``)."""

from .closed_forms import (
    deformed_closure,
    long_arm_fk,
    long_arm_ik,
    rigid_closure,
    two_link_fk,
    two_link_ik,
)
from .newton import NEWTON_TOL, RigidKinematics, chain_coordinates, start_configuration
from .trajectories import (
    GRID_DT,
    EndEffectorTrajectory,
    KinematicTrajectory,
    desired_trajectories,
)

__all__ = ["RigidKinematics", "start_configuration", "chain_coordinates", "NEWTON_TOL",
           "KinematicTrajectory", "EndEffectorTrajectory", "desired_trajectories", "GRID_DT",
           "two_link_fk", "two_link_ik", "long_arm_fk", "long_arm_ik", "rigid_closure",
           "deformed_closure"]
