"""Defaults that the ``relocate`` command shows before it builds a model.

The parser prints them in its help, so they live in a module that imports nothing: the
help of ``relocate`` must not wait for numba, scipy or the cases. The modules that use
them import them from here (relocate.inversion.stable, relocate.simulation.tree,
relocate.plant.nearest, relocate.cases.runner).
"""

from __future__ import annotations

__all__ = ["STABLE_TOL", "PID_BANDWIDTH_HZ", "NEAREST_RESOLUTION", "SCAN_STEP", "MAX_MOVE",
           "MOVE_STEP", "FAMILIES", "TABLE_KEYS", "COMPARE_METHODS", "OCP_DT", "OCP_RATE_WEIGHT",
           "OCP_WARM_DT"]

#: default collocation tolerance of solve_bvp (relative residual of the scaled states)
STABLE_TOL = 1e-6
#: closed-loop bandwidth of the joint PID (Hz), see relocate.simulation.tree.pid_gains
PID_BANDWIDTH_HZ = 5.0

#: default resolution of the nearest-invertible bisection, in the family's parameter
#: (s, or the move m)
NEAREST_RESOLUTION = 1e-3
#: default grid step of the scale s
SCAN_STEP = 5e-3
#: default largest relative move of a single entry, and its grid step
MAX_MOVE = 0.05
MOVE_STEP = 0.01
#: the families of outputs searched for the nearest invertible output
FAMILIES = ("scale", "entry")

#: keys of every row of ``relocate cases --json`` (a machine with loops adds
#: ``max_constraint_residual``)
TABLE_KEYS = ("case", "verdict", "max_e_abs_m", "peak_input", "seconds")

#: the feedforward methods of ``relocate compare``, in their order (relocate.baselines)
COMPARE_METHODS = ("rigid", "zv", "zvd", "ei", "relocation", "exact", "ocp")
#: the optimal-control feedforward's collocation interval (s) and weight on the input
#: rate (relocate.baselines.ocp.OCPOptions)
OCP_DT = 5e-3
OCP_RATE_WEIGHT = 1e-6
#: the coarser grid (s) that the OCP is solved on first, to start the fine grid from
OCP_WARM_DT = 0.02
