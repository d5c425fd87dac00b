"""Baselines that a user would pick instead of output relocation, on the same plant and
in the same verification: rigid computed torque, input shaping of the reference
(``shaping``: ZV, ZVD, EI), the exact output's stable inversion, and the optimal-control
feedforward (``ocp``: direct collocation of the tracking problem on the project's own
equations of motion, ``symbolic``, solved by IPOPT through CasADi). ``compare`` runs
them beside the relocated output; ``report`` makes the table, the figure and the JSON.

CasADi is the optional extra ``compare`` (``pip install 'relocate[compare]'``); only
``collocation`` (the OCP's solver, ``solve_ocp``) and ``symbolic`` import it.
"""

from .compare import (
    METHODS,
    ROW_KEYS,
    CompareOptions,
    MethodRun,
    check_methods,
    refine_ocp,
    run_comparison,
    run_method,
)
from .shaping import SHAPERS, Shaper, design_modes, make_shaper, residual_vibration

__all__ = ["METHODS", "ROW_KEYS", "CompareOptions", "MethodRun", "check_methods",
           "refine_ocp", "run_comparison", "run_method", "SHAPERS", "Shaper",
           "design_modes", "make_shaper", "residual_vibration"]
