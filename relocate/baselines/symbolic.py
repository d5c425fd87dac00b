"""The project's equations of motion Eq. (1) and point kinematics as CasADi functions, for
the optimal-control feedforward (relocate.baselines.ocp).

Nothing here re-derives the model. The compiled kernels of relocate.model (``_kernels``
for the linear deformation kinematics, ``_quadratic_kernels`` for the quadratic ones) are
written as scalar loops over the packed arrays of the tree (TreeData, QuadraticData);
numba keeps each kernel's Python source as ``py_func``. This module runs that same
source with CasADi symbols in place of the numbers: every kernel of the module is rebound
to its Python function in a namespace whose ``np.cos``, ``np.sin`` and ``np.zeros`` take
symbols, and the state and scratch arrays are numpy object arrays of ``casadi.SX``
scalars. The result is the project's M(q), k(q, qd), g(q, qd) (and a marked point's
position) as SX expressions, exact up to the order of floating-point operations, which
CasADi differentiates (tests/test_ocp.py checks them against ``system.dynamics`` and the
array reference ``_dynamics_numpy`` at random states to 1e-10 relative).
"""

from __future__ import annotations

import math
import types

import casadi as ca
import numpy as np

from ..model import _kernels, _quadratic_kernels
from ..model.quadratic import MAX_COMPILED_MODES, QuadraticSystem
from .feedforward import tree_of

__all__ = ["dynamics_function", "point_function"]


class _SymbolicNumpy(types.ModuleType):
    """numpy for the rebound kernels: cos, sin of symbols, object-array zeros."""

    def __getattr__(self, name):
        return getattr(np, name)


def _cos(x):
    return math.cos(x) if isinstance(x, int | float) else ca.cos(x)


def _sin(x):
    return math.sin(x) if isinstance(x, int | float) else ca.sin(x)


def _zeros(shape, dtype=None):
    return np.zeros(shape, dtype=object) + 0.0


_NP = _SymbolicNumpy("numpy (casadi symbols)")
_NP.cos, _NP.sin, _NP.zeros = _cos, _sin, _zeros


def _python_kernels(module) -> dict:
    """The module's namespace with every numba kernel replaced by its Python source
    (``py_func``), calling each other and ``_NP`` instead of the compiled versions. A
    kernel imported from another module (``frames.material_point``) brings the names of
    its own module that ``module`` lacks (its constants, the kernels it calls), and those
    kernels are rebound in turn."""
    ns = dict(vars(module))
    ns["np"] = _NP
    rebound: set[str] = set()
    while True:
        todo = [(name, obj.py_func) for name, obj in list(ns.items())
                if name not in rebound
                and isinstance(getattr(obj, "py_func", None), types.FunctionType)]
        if not todo:
            return ns
        for name, fn in todo:
            for key, value in fn.__globals__.items():
                ns.setdefault(key, value)
            ns[name] = types.FunctionType(fn.__code__, ns, name, fn.__defaults__,
                                          fn.__closure__)
            rebound.add(name)


_LINEAR = _python_kernels(_kernels)
_QUADRATIC = _python_kernels(_quadratic_kernels)


def _objects(arrays):
    return tuple(np.asarray(a).astype(object) for a in arrays)


def _symbols(name, n):
    x = ca.SX.sym(name, n)
    return x, np.array([x[i] for i in range(n)], dtype=object)


def _matrix(a) -> ca.SX:
    a = np.atleast_2d(a)
    return ca.vertcat(*[ca.horzcat(*[ca.SX(v) for v in row]) for row in a])


def _quadratic(tree) -> bool:
    if isinstance(tree, QuadraticSystem):
        if not tree.compiled:
            raise ValueError(f"the symbolic dynamics use the packed body tensors, which take "
                             f"at most {MAX_COMPILED_MODES} shape functions per body")
        return True
    return False


def dynamics_function(system) -> ca.Function:
    """``M(q)``, ``k(q, qd)``, ``g(q, qd)`` of Eq. (1) as a CasADi function.

    Parameters
    ----------
    system : FlexibleMultibodySystem or QuadraticSystem (a ConstrainedSystem: its tree,
        the open system of Eq. (25a))

    Returns
    -------
    casadi.Function ``dynamics(q, qd) -> (M (f, f), k (f,), g (f,))`` in SX: the
    kernel ``dynamics_state`` (linear kinematics) or ``quadratic_state`` (quadratic)
    evaluated on symbols (module docstring).
    """
    tree = tree_of(system)
    f, nb = tree.f, len(tree.bodies)
    q, qs = _symbols("q", f)
    qd, qds = _symbols("qd", f)
    M = np.zeros((f, f), dtype=object)
    k = np.zeros(f, dtype=object)
    g = np.zeros(f, dtype=object)
    if _quadratic(tree):
        data = _quadratic_kernels.quadratic_data(tree)
        ws = _objects(_quadratic_kernels.quadratic_workspace.py_func(nb, f))
        _QUADRATIC["quadratic_state"](qs, qds, *data.arrays(), ws, 0, M, k, g)
    else:
        data = _kernels.tree_data(tree)
        ws = _objects(_kernels.dynamics_workspace.py_func(nb, f, data.C1.shape[2]))
        _LINEAR["dynamics_state"](qs, qds, *data.arrays(), ws, 0, M, k, g)
    return ca.Function("dynamics", [q, qd], [_matrix(M), _matrix(k).T, _matrix(g).T],
                       ["q", "qd"], ["M", "k", "g"])


def point_function(system, name="end_effector") -> ca.Function:
    """The position r(q) (2,) of a marked point as a CasADi function, by the kernel of
    ``system.point_position`` (with the second-order term for the quadratic
    kinematics) evaluated on symbols.

    Parameters
    ----------
    system : as for ``dynamics_function``
    name : a marked point's name or a MarkedPoint of the tree

    Returns
    -------
    casadi.Function ``r(q) -> (2,)`` in SX.
    """
    tree = tree_of(system)
    f, nb = tree.f, len(tree.bodies)
    q, qs = _symbols("q", f)
    out = np.zeros(2, dtype=object)
    if _quadratic(tree):
        data, body, p0, Sp, Qp = tree.quadratic_kernel_data(name)
        ws = _objects(_quadratic_kernels.quadratic_workspace.py_func(nb, f))
        _QUADRATIC["quadratic_point_state"](qs, *data.arrays()[:10], body, float(p0[0]),
                                            float(p0[1]), Sp, Qp, ws, out)
    else:
        data, body, p0, S = tree.kernel_data(name)
        res = np.zeros((1, 2), dtype=object)
        _LINEAR["_point_position"](qs[None], data.parent, data.prismatic, data.angle,
                                   data.axis, data.at, data.S, data.Psi, data.e0, data.n,
                                   body, p0, S, res)
        out = res[0]
    return ca.Function("point", [q], [_matrix(out).T], ["q"], ["r"])
