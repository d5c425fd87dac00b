"""The two model variants of the servo kernels (relocate.inversion.servo_kernels).

Two models, one code path. On the model with second-order deformation kinematics
(relocate.model.quadratic) every material point the kernels use (the attachment points
of the frames, the loop points, the output of Eq. (57)) is p0 + S q_e - 1/2 [q_e^T Q q_e]:
its Jacobian columns are A (S - Q q_e) and its local acceleration gains A (-[qd_e^T Q
qd_e]) (relocate.model._quadratic_kernels._material_point), the closed-form start takes
the output's axial term (WeightedOutput.local) and the loop points' (_guess), and the
dynamics are relocate.model._quadratic_kernels.quadratic_state. The second-order data enter as the
model tuple's ``sq`` (servo_compiled._arguments): two empty tuples on the linear model,
where the helpers below compile to nothing (the linear kernels' arithmetic as before:
the same f bits, measured), the attachments' Q (nb, 2, nmax, nmax) and the points' Q
(3, 2, nmax, nmax) on the quadratic one; numba.extending.overload picks the variant at
compile time.
"""

from __future__ import annotations

import warnings

import numba
from numba.core import types
from numba.extending import overload

from ..model._kernels import dynamics_state
from ..model._quadratic_kernels import quadratic_state

# numba's pedantic SSA check ("variable ... is not in scope. This warning came from an
# internal pedantic check") fires, on compiling only, for the second-order helpers
# inlined through the overloads below (as for classical_compiled's _dynamics); the
# machine code is what tests/test_weights_compiled.py compares with the array reference.
# Only these variables' warnings are silenced.
warnings.filterwarnings(
    "ignore", message=r".*variable '_(shorten|column|curvature|set_output|dynamics)_impl__"
    r"locals__", category=numba.errors.NumbaIRAssumptionWarning)

__all__ = ["_shorten", "_column", "_curvature", "_set_output", "_dynamics"]


def _second_order(Q):
    """At compile time: whether a point's second-order data ``Q`` is an array (the
    quadratic model) rather than the linear model's empty tuple."""
    return isinstance(Q, types.Array)


def _shorten(Q, i, qb, e, nn, p0, p1):  # pragma: no cover - compiled only
    """(p0, p1) - 1/2 [q_e^T Q[i, c] q_e] over the coordinates e..e+nn."""
    raise NotImplementedError("compiled only")


def _column(Q, S, i, m, qb, e, nn):  # pragma: no cover - compiled only
    """Column m of the point's Jacobian in the body frame: S[i, :, m] - Q[i, :, m] q_e."""
    raise NotImplementedError("compiled only")


def _curvature(Q, i, qdb, e, nn, A00, A01, A10, A11, a0, a1):  # pragma: no cover
    """(a0, a1) + A (-[qd_e^T Q[i, c] qd_e]): the second-order term's local acceleration."""
    raise NotImplementedError("compiled only")


def _set_output(Qp, cw, pS):  # pragma: no cover - compiled only
    """The candidate's output (Eq. (57)) into point 0 of the point data: its shape row c
    (and, on the quadratic model, its axial term Q_w)."""
    raise NotImplementedError("compiled only")


def _dynamics(sq, dyn, q, qd, ws, M, k, g):  # pragma: no cover - compiled only
    """M, k, g (all rows) of the model's dynamics kernel with its arrays ``dyn``."""
    raise NotImplementedError("compiled only")


@overload(_shorten, inline="always")
def _shorten_impl(Q, i, qb, e, nn, p0, p1):  # pragma: no cover - compiled
    if not _second_order(Q):
        return lambda Q, i, qb, e, nn, p0, p1: (p0, p1)

    def quadratic(Q, i, qb, e, nn, p0, p1):
        h0 = h1 = 0.0  # 1/2 q^T Q_c q
        for a in range(nn):
            qa = qb[e + a]
            for b in range(nn):
                qq = 0.5 * qa * qb[e + b]
                h0 += Q[i, 0, a, b] * qq
                h1 += Q[i, 1, a, b] * qq
        return p0 - h0, p1 - h1
    return quadratic


@overload(_column, inline="always")
def _column_impl(Q, S, i, m, qb, e, nn):  # pragma: no cover - compiled
    if not _second_order(Q):
        return lambda Q, S, i, m, qb, e, nn: (S[i, 0, m], S[i, 1, m])

    def quadratic(Q, S, i, m, qb, e, nn):
        s0, s1 = S[i, 0, m], S[i, 1, m]
        for b in range(nn):  # Q symmetric: the gradient of 1/2 q^T Q q is Q q
            s0 -= Q[i, 0, m, b] * qb[e + b]
            s1 -= Q[i, 1, m, b] * qb[e + b]
        return s0, s1
    return quadratic


@overload(_curvature, inline="always")
def _curvature_impl(Q, i, qdb, e, nn, A00, A01, A10, A11, a0, a1):  # pragma: no cover
    if not _second_order(Q):
        return lambda Q, i, qdb, e, nn, A00, A01, A10, A11, a0, a1: (a0, a1)

    def quadratic(Q, i, qdb, e, nn, A00, A01, A10, A11, a0, a1):
        d0 = d1 = 0.0
        for a in range(nn):
            qda = qdb[e + a]
            for b in range(nn):
                d0 -= Q[i, 0, a, b] * qda * qdb[e + b]
                d1 -= Q[i, 1, a, b] * qda * qdb[e + b]
        return a0 + A00 * d0 + A01 * d1, a1 + A10 * d0 + A11 * d1
    return quadratic


@overload(_set_output, inline="always")
def _set_output_impl(Qp, cw, pS):  # pragma: no cover - compiled
    if not _second_order(Qp):  # cw: c (n,)
        def linear(Qp, cw, pS):
            for m in range(cw.shape[0]):
                pS[0, 1, m] = cw[m]
        return linear

    def quadratic(Qp, cw, pS):  # cw: [c; Q_w] (1 + n, n)
        n = cw.shape[1]
        for m in range(n):
            pS[0, 1, m] = cw[0, m]
            for b in range(n):
                Qp[0, 0, m, b] = cw[1 + m, b]
    return quadratic


@numba.njit(cache=True)
def _quadratic_dynamics(dyn, q, qd, ws, M, k, g):  # pragma: no cover - compiled
    # the arrays spread as they come (QuadraticData.arrays), so fields it gains later
    # reach the kernel without a change here
    quadratic_state(q, qd, *dyn, ws, 0, M, k, g)


@overload(_dynamics, inline="always")
def _dynamics_impl(sq, dyn, q, qd, ws, M, k, g):  # pragma: no cover - compiled
    if not _second_order(sq[0]):
        # dynamics_state is inlined, and numba inlines no call with *args: the arrays of
        # relocate.model._kernels.TreeData.arrays by name (the kernels as before)
        def linear(sq, dyn, q, qd, ws, M, k, g):
            (parent, prismatic, angle, axis, at, S, Psi, e0, n, mass, c0, C1, I0, I1, Mt,
             Mee, G0, Gs, Kt, Dt, grav) = dyn
            dynamics_state(q, qd, parent, prismatic, angle, axis, at, S, Psi, e0, n, mass,
                           c0, C1, I0, I1, Mt, Mee, G0, Gs, Kt, Dt, grav, ws, 0, M, k, g)
        return linear
    # a module-level function: numba compiles no *args call inside an overload's closure
    return lambda sq, dyn, q, qd, ws, M, k, g: _quadratic_dynamics(dyn, q, qd, ws, M, k, g)
