"""The compiled engine of step 2 for linearly combined outputs: the internal dynamics
Eq. (9) of every candidate Gamma integrated in machine code, with e(t) and
f = max e(t) of Eq. (20), (21) on the output grid.

It runs the same method as relocate.integrate.integrate_batch (Dormand-Prince 5(4), the
tableau of scipy's RK45 with its quartic dense output, the same per-member step-size
control, step budget, divergence stop and step-collapse rule), but one candidate after
another inside one compiled loop: the normal form (q_r = y - Gamma q_e, Eq. (6)), the
dynamics M, k, g of Eq. (1) (relocate.model._kernels.dynamics_state, or on the model
with second-order deformation kinematics relocate.model._quadratic_kernels.quadratic_state:
see model_data), the solve of
[M T_e, -B] [qdd_e; u] = g - k - M T_y ydd (relocate.inversion.normal_form), the desired
output's quintic Hermite pieces (relocate.kinematics.KinematicTrajectory) and the
end-effector position on the grid. Nothing is left to array code per step, so a
right-hand-side call costs what its arithmetic costs (1.5-2 us for the serial preset's
arm x 3 model, about 1 us of it the dynamics), and a stiff candidate's step count is its
own, never the batch's. Where the zero dynamics are stiff (6 shape functions per part:
|lambda| ~ 4e4 1/s) the explicit method is bound by stability and candidates end as
``step_limit`` (status 2), as with the reference.

The batched array path (integrate_batch with inverse_model) stays as the reference that
tests/test_objective.py compares this engine with: both take the same steps, so f agrees
to rounding (measured <= 2e-14 relative); tests/test_quadratic_compiled.py does the same
on the quadratic model.
"""

from __future__ import annotations

import warnings
from collections import namedtuple

import numba
import numpy as np
from numba.extending import overload

from ..integrate import (
    TYPING_ONLY,
    problem_class,
    problem_error,
    problem_rhs,
    problem_scratch,
    run_members,
)
from ..model._kernels import dynamics_state, dynamics_workspace
from ..model._quadratic_kernels import quadratic_state, quadratic_workspace
from ..model.closure import solve
from ..model.frames import LINEAR, QUADRATIC, point_positions, point_state

__all__ = ["integrate_internal"]

# numba's pedantic SSA check ("variable ... is not in scope. This warning came from an
# internal pedantic check") fires, on compiling only, for the dynamics kernel and the
# right-hand side inlined through the overloads _dynamics and problem_rhs below; the
# machine code is what the tests compare with the batched reference (and
# tests/test_kernels.py's swarms). Only these variables' warnings are silenced.
warnings.filterwarnings("ignore", message=r".*variable '_(dynamics|rhs)_impl__locals__",
                        category=numba.errors.NumbaIRAssumptionWarning)



def integrate_internal(system, trajectory, Gammas, *, grid_dt: float, rtol: float,
                       atol: float, max_steps: int, bound: float, h0: float = 1e-4,
                       h_max: float = 0.02, cutoff=None):
    """Step 2 for candidates Gammas (P, m, f_e) from rest at the trajectory's t0 to its
    horizon.

    Returns ``(status, t_stop, nsteps, emax, nfev)``, each (P,) but ``nfev`` (total
    right-hand-side calls): ``status`` as relocate.integrate.BatchResult (0 finished,
    1 |q_e| beyond ``bound``, 2 ``max_steps`` attempts used, 3 step size collapsed,
    5 stopped where max e reached ``cutoff`` (P,), if given), ``emax`` max e(t) over the
    grid points reached (m).
    """
    t0p, tfp, hnode, coef = trajectory.pieces()
    t0, t1 = trajectory.t0, trajectory.horizon
    n_grid = int(round((t1 - t0) / grid_dt))
    tg = t0 + grid_dt * np.arange(n_grid + 1)
    prob = GammaProblem(coef, t0p, tfp, hnode, np.ascontiguousarray(trajectory(tg)[0]),
                        np.ascontiguousarray(trajectory.end_effector(tg)), model_data(system))
    G = np.ascontiguousarray(Gammas, dtype=float)
    return run_members(prob, G, f=G.shape[1] + G.shape[2], n_e=G.shape[2], t0=t0, t1=t1,
                       grid_dt=grid_dt, rtol=rtol, atol=atol, max_steps=max_steps,
                       bound=bound, h0=h0, h_max=h_max, cutoff=cutoff)


def model_data(system):
    """``(tree, point)``, the compiled model of ``system`` and its end-effector: for the
    linear kinematics the arrays of relocate.model._kernels (``kernel_data``) and the
    point ``(body, p0, S)``; for the quadratic kinematics (relocate.model.quadratic) those
    of relocate.model._quadratic_kernels (``quadratic_kernel_data``) and ``(body, p0, S,
    Q)``, the point's second-order term included. The kernels below dispatch on the
    point's length at compile time, so each model gets its own machine code of the same
    integrator loop."""
    if hasattr(system, "quadratic_kernel_data"):
        data, body, p0, S, Q = system.quadratic_kernel_data("end_effector")
        return data.arrays(), (body, p0, S, Q)
    data, body, p0, S = system.kernel_data("end_effector")
    return data.arrays(), (body, p0, S)


def _workspace(model, f):  # pragma: no cover - replaced by the overload in compiled code
    """The dynamics' scratch arrays of ``model`` (model_data) for f coordinates."""
    raise NotImplementedError("compiled only")


def _dynamics(model, q, qd, ws, row0, M, k, g):  # pragma: no cover - compiled only
    """M, k, g of ``model`` at the state q, qd (rows row0.. of M and k)."""
    raise NotImplementedError("compiled only")


def _point_model(model, ws):  # pragma: no cover - compiled only
    """What ``_position`` needs of ``model``: the frame arrays, the point and, for the
    quadratic model, the scratch ``ws`` (passed per grid point, so kept small)."""
    raise NotImplementedError("compiled only")


def _position(pm, qg, rpos):  # pragma: no cover - compiled only
    """rpos[0] = the position of the point of ``pm`` (_point_model) at the state qg[0]."""
    raise NotImplementedError("compiled only")


def _is_quadratic(model):
    """At compile time: whether a model_data tuple is the quadratic model's (its point
    carries Q)."""
    return len(model[1]) == 4


def model_kinematics(model):  # pragma: no cover - compiled only
    """relocate.model.frames' LINEAR or QUADRATIC for a model_data tuple, a constant of
    the compiled code (so the frames of a model have no branch on the other's terms)."""
    raise NotImplementedError("compiled only")


@overload(model_kinematics, inline="always", jit_options=TYPING_ONLY)
def _model_kinematics_impl(model):  # pragma: no cover - compiled
    if _is_quadratic(model):
        return lambda model: QUADRATIC
    return lambda model: LINEAR


@overload(_workspace)
def _workspace_impl(model, f):  # pragma: no cover - compiled
    if _is_quadratic(model):
        return lambda model, f: quadratic_workspace(model[0][0].shape[0], f)
    return lambda model, f: dynamics_workspace(model[0][0].shape[0], f,
                                               model[0][12].shape[2])


@overload(_dynamics, inline="always", jit_options=TYPING_ONLY)
def _dynamics_impl(model, q, qd, ws, row0, M, k, g):  # pragma: no cover - compiled
    if _is_quadratic(model):
        def quadratic(model, q, qd, ws, row0, M, k, g):
            quadratic_state(q, qd, *model[0], ws, row0, M, k, g)
        return quadratic

    def linear(model, q, qd, ws, row0, M, k, g):
        (parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, mass, c0, C1, I0, I1, Mt,
         Mee, G0, Gs, K, D, grav) = model[0]
        dynamics_state(q, qd, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, mass,
                       c0, C1, I0, I1, Mt, Mee, G0, Gs, K, D, grav, ws, row0, M, k, g)
    return linear


@overload(_point_model)
def _point_model_impl(model, ws):  # pragma: no cover - compiled
    if _is_quadratic(model):
        return lambda model, ws: (model[0][:10], model[1], ws[:14])  # frames' part
    return lambda model, ws: (model[0][:10], model[1])


@overload(_position)
def _position_impl(pm, qg, rpos):  # pragma: no cover - compiled
    if len(pm) == 3:  # quadratic: with the scratch
        def quadratic(pm, qg, rpos):
            parent, prismatic, angle, axis, at, S, Psi, Q, e0, n = pm[0]
            body, p0, Sp, Qp = pm[1]
            point_state(qg[0], parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, body,
                        p0[0], p0[1], Sp, Qp, pm[2], rpos[0])
        return quadratic

    def linear(pm, qg, rpos):
        parent, prismatic, angle, axis, at, S, Psi, Q, e0, n = pm[0]
        body, p0, Sp = pm[1]
        point_positions(qg, parent, prismatic, angle, axis, at, S, Psi, e0, n, body, p0, Sp,
                        rpos)
    return linear


@numba.njit(cache=True, inline="always")
def _output(t, coef, t0p, tfp, hnode, y, yd, ydd):  # pragma: no cover - compiled
    """y_d, yd_d, ydd_d at t from the quintic Hermite pieces (KinematicTrajectory)."""
    n = coef.shape[0]
    u = min(max((t - t0p) * (1.0 / hnode), 0.0), float(n))
    i = min(int(u), n - 1)
    s = u - i
    rate = 1.0 if (t > t0p and t < tfp) else 0.0
    for j in range(coef.shape[2]):
        a = 0.0
        for p in range(5, -1, -1):
            a = a * s + coef[i, p, j]
        y[j] = a
        a = 0.0
        for p in range(4, -1, -1):
            a = a * s + coef[i, 6 + p, j]
        yd[j] = rate * a
        a = 0.0
        for p in range(3, -1, -1):
            a = a * s + coef[i, 11 + p, j]
        ydd[j] = rate * a


#: the elimination of the elastic rows (relocate.model.closure.solve)
_solve = solve


@numba.njit(cache=True, inline="always")
def _rhs(t, x, Gp, coef, t0p, tfp, hnode, model, ws, buf, out):  # pragma: no cover
    """x' = [qd_e, qdd_e] of Eq. (9) for one candidate Gamma ``Gp`` (m, f_e): the elastic
    rows (M_e T_e) qdd_e = g_e - k_e - M_er ydd of [M T_e, -B] (B_e = 0, so they do not
    involve u; singular exactly where the decoupling matrix is, B_r being regular)."""
    q, qd, y, yd, ydd, M, k, g, N, r, sol = buf
    n_r, n_e = Gp.shape
    _output(t, coef, t0p, tfp, hnode, y, yd, ydd)
    for i in range(n_r):
        a, b = y[i], yd[i]
        for j in range(n_e):
            a -= Gp[i, j] * x[j]
            b -= Gp[i, j] * x[n_e + j]
        q[i], qd[i] = a, b
    for j in range(n_e):
        q[n_r + j], qd[n_r + j] = x[j], x[n_e + j]
    _dynamics(model, q, qd, ws, n_r, M, k, g)
    for i in range(n_e):
        ie = n_r + i
        a = g[ie] - k[ie]
        for j in range(n_r):
            a -= M[ie, j] * ydd[j]
        r[i] = a
        for j in range(n_e):  # M_e T_e = M_ee - M_er Gamma
            a = M[ie, n_r + j]
            for l in range(n_r):
                a -= M[ie, l] * Gp[l, j]
            N[i, j] = a
    _solve(N, r, sol)
    for j in range(n_e):
        out[j] = x[n_e + j]
        out[n_e + j] = sol[j]


@numba.njit(cache=True)
def _error(kk, xs, Gp, yg, rdg, pm, qg, rpos, emax):  # pragma: no cover - compiled
    """max(emax, e) with e = |r_d - r_ef(q)| at grid point kk (NaN propagates)."""
    n_r, n_e = Gp.shape
    for i in range(n_r):
        a = yg[kk, i]
        for j in range(n_e):
            a -= Gp[i, j] * xs[j]
        qg[0, i] = a
    for j in range(n_e):
        qg[0, n_r + j] = xs[j]
    _position(pm, qg, rpos)
    e = np.sqrt((rdg[kk, 0] - rpos[0, 0]) ** 2 + (rdg[kk, 1] - rpos[0, 1]) ** 2)
    return e if (e > emax or e != e) else emax


GammaProblem = namedtuple("GammaProblem", "coef t0p tfp hnode yg rdg model")
GammaProblem.__doc__ = """The Gamma criterion's problem for relocate.integrate.dp_members: the
desired output's quintic pieces, the desired output and end-effector positions on the
grid, the compiled model (model_data); a member is one Gamma (m, f_e)."""

_gamma = problem_class(GammaProblem)


@overload(problem_scratch)
def _scratch_impl(prob, f):  # pragma: no cover - compiled
    if not _gamma(prob):
        return None

    def impl(prob, f):
        n_r = prob.yg.shape[1]
        n_e = f - n_r
        ws = _workspace(prob.model, f)
        buf = (np.zeros(f), np.zeros(f), np.zeros(n_r), np.zeros(n_r), np.zeros(n_r),
               np.zeros((f, f)), np.zeros(f), np.zeros(f), np.zeros((n_e, n_e)),
               np.zeros(n_e), np.zeros(n_e))
        return ws, _point_model(prob.model, ws), buf, np.zeros((1, f)), np.zeros((1, 2))
    return impl


@overload(problem_rhs, inline="always", jit_options=TYPING_ONLY)
def _rhs_impl(prob, scr, t, x, cand, out):  # pragma: no cover - compiled
    if not _gamma(prob):
        return None

    def impl(prob, scr, t, x, cand, out):
        _rhs(t, x, cand, prob.coef, prob.t0p, prob.tfp, prob.hnode, prob.model, scr[0],
             scr[2], out)
    return impl


@overload(problem_error)
def _error_impl(prob, scr, t, kk, x, cand, emax):  # pragma: no cover - compiled
    if not _gamma(prob):
        return None
    return lambda prob, scr, t, kk, x, cand, emax: _error(kk, x, cand, prob.yg, prob.rdg,
                                                          scr[1], scr[3], scr[4], emax)
