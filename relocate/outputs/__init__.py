"""System outputs: the linearly combined output y = q_r + Gamma q_e of Eq. (6) with the
geometric Gamma of Eq. (13)-(16) (``linear``), and for machines with kinematic loops the
weighted end-effector output of Eq. (57) and the linearly combined output of Eq. (34)
(``weighted``)."""

from .linear import (
    LinearOutput,
    gamma_mask,
    geometric_gamma,
    linearized_gamma,
    pose_of,
    read_output_file,
    serial_chain,
    task_gamma,
    task_jacobian,
    task_mask,
)
from .weighted import LinearServoOutput, OutputKinematics, WeightedOutput, parallel_gamma

__all__ = ["LinearOutput", "geometric_gamma", "serial_chain", "gamma_mask", "read_output_file",
           "task_gamma", "task_mask", "linearized_gamma", "task_jacobian", "pose_of",
           "OutputKinematics", "WeightedOutput", "LinearServoOutput", "parallel_gamma"]
