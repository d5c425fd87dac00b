"""The compiled engine of step 2 for the parallel manipulator's weights (case P2): the
index-1 form Eq. (54) of every candidate output Eq. (57) integrated in machine code, with
e(t) = |r_d - r_ef(q)| and f = max e(t) of Eq. (20), (21) on the output grid.

The same method as relocate.integrate.integrate_batch (Dormand-Prince 5(4), scipy's RK45
tableau and quartic dense output, per-member step control, step budget, divergence stop,
step-collapse rule), one candidate after another in one compiled loop, each right-hand
side the kernels of relocate.inversion.servo_kernels (Newton on the servo- and loop
constraints, the projected dynamics). The batched array path of
relocate.relocation.weights (engine ``batched``) stays as the reference that
tests/test_weights_compiled.py compares this engine with.

Both deformation kinematics run here: on the model with second-order kinematics
(relocate.model.quadratic) the kernels take the points' second-order terms, the output's
axial term Q_w of Eq. (57) per candidate and the dynamics of
relocate.model._quadratic_kernels (see _arguments and servo_kernels); numba compiles
each model's variant of the same kernels.
"""

from __future__ import annotations

from collections import namedtuple

import numba
import numpy as np
from numba.extending import overload

from ..integrate import problem_class, problem_error, problem_rhs, problem_scratch, run_members
from ..model.frames import frames_workspace
from ..trajectory import _C9_TABLE
from .classical_compiled import _point_model, _position, _workspace, model_data
from .loop_compiled import integrate_loop_weights, loop_supported
from .servo_kernels import _path, servo_rhs, solve_driven

__all__ = ["integrate_weights", "internal_rhs", "driven_coordinates", "compiled_supported"]


def compiled_supported(inv) -> bool:
    """Whether the compiled kernels describe the inverse model ``inv`` (a
    ServoConstraintInversion of servo_setup.parallel_servo): driven = the joint
    coordinates, internal = the elastic ones, two inputs on the first rows, one loop, a
    StraightLine path on the right branch, and the WeightedOutput of Eq. (57) on a point
    of the arm's axis, on either model: linear, or second-order kinematics with the
    output's axial term (the kernels take it as the output point's Q). Any other machine
    with loops: relocate.inversion.loop_compiled.loop_supported."""
    if loop_supported(inv):
        return True
    tree = inv.tree
    quadratic = hasattr(tree, "quadratic_kernel_data")
    return (inv.driven == list(range(tree.n_r)) and inv.output.m == 2
            and inv.system.n_c == 2 and len(inv.system.loops) == 1
            and inv._B.shape[1] == 2 and hasattr(inv.trajectory, "path")
            and getattr(inv.trajectory, "branch", "right") == "right"
            and type(inv.output).__name__ == "WeightedOutput"
            # the output carries the model's kinematics: Q on the quadratic model only
            and (getattr(inv.output, "Q", None) is not None) == quadratic)


def _geometry(inv, nmax, quadratic: bool):
    """The padded point data (output, loop a, loop b): bodies, p0, S and, on the quadratic
    model, Q (3, 2, nmax, nmax) (the output's axial term Q_w written per candidate), and
    the closed-form start's data."""
    system, tree, out = inv.system, inv.tree, inv.output
    lp = system.loops[0]
    pbody = np.array([out.body, lp.a.body, lp.b.body], dtype=np.int64)
    pp0 = np.array([[out.x, 0.0], [lp.a.x, lp.a.y], [lp.b.x, lp.b.y]], float)
    pS = np.zeros((3, 2, nmax))
    pQ = np.zeros((3, 2, nmax, nmax) if quadratic else (3, 2, 0, 0))
    for i, mp in ((1, lp.a), (2, lp.b)):
        S = tree.bodies[mp.body].shape_at(mp.x, mp.y)[0]
        pS[i, :, :S.shape[1]] = S
        if quadratic:
            k = S.shape[1]
            pQ[i, :, :k, :k] = tree.quadratic_term(mp)
    S_long = np.ascontiguousarray(tree.bodies[lp.b.body].shape_at(lp.b.x)[0], float)
    S_short = np.ascontiguousarray(tree.bodies[lp.a.body].shape_at(lp.a.x)[0], float)
    gl = (S_long, S_short, int(tree.e_slices[lp.b.body].start),
          int(tree.e_slices[lp.a.body].start), float(lp.b.x), float(lp.a.x))
    return pbody, pp0, pS, pQ, gl


def _arguments(inv, weights):
    """The compiled kernels' arguments ``(cw, geo, path, model, Bin)``: per candidate the
    output data of Eq. (57), the coefficients c (P, 1, n), on the quadratic model (P,
    1 + n, n) with the axial term Q_w under c; the geometry; the path; the model tuple
    (frame arrays, the points' second-order terms, end-effector model: the model of
    relocate.inversion.classical_compiled.model_data, whose arrays are also the dynamics
    kernel's); the input matrix."""
    tree, out, traj = inv.tree, inv.output, inv.trajectory
    quadratic = hasattr(tree, "quadratic_kernel_data")
    data = (tree.quadratic_kernel_data if quadratic else tree.kernel_data)()[0]
    frames = data.arrays()[:10]  # parent .. n, the second-order terms Q among them
    pbody, pp0, pS, pQ, gl = _geometry(inv, data.S.shape[2], quadratic)
    W = np.atleast_2d(np.asarray(weights, float))
    cw = np.atleast_2d(out.coefficients(W))[:, None, :]
    if quadratic:
        cw = np.concatenate([cw, out.second_order(W)], axis=1)
    geo = (pbody, pp0, pS, int(out.e_slice.start), float(out.x), gl, float(inv.tol),
           1e-10, int(inv.max_iter), float(inv.cond_max))
    pth = traj.path
    path = (np.asarray(pth.start, float), np.subtract(pth.end, pth.start).astype(float),
            np.array([pth.t0, pth.tf - pth.t0], float), _C9_TABLE)
    return (np.ascontiguousarray(cw, dtype=float), geo, path, (frames, pQ, model_data(tree)),
            np.ascontiguousarray(inv._B, dtype=float))


def internal_rhs(inv, weights, t: float, x) -> np.ndarray:
    """The compiled right-hand side of Eq. (54) at one state x (2 n_i,) for one weight
    vector: what ServoConstraintInversion.internal_dynamics gives (for the tests)."""
    cw, geo, path, model, Bin = _arguments(inv, weights)
    out = np.zeros(2 * inv.tree.n_e)
    _one_rhs(float(t), np.asarray(x, float), cw[0], geo, path, model, Bin, out)
    return out


def driven_coordinates(inv, weights, t: float, x):
    """The compiled algebraic part at one internal state x (2 n_i,) for one weight vector:
    q, qd (f,) from Newton on the servo- and loop constraints (what
    ServoConstraintInversion.solve_driven gives; NaN where it fails), for the tests."""
    cw, geo, path, model, Bin = _arguments(inv, weights)
    f = Bin.shape[0]
    q, qd = np.zeros(f), np.zeros(f)
    if not _one_solve(float(t), np.asarray(x, float), cw[0], geo, path, model, f, q, qd):
        q[:], qd[:] = np.nan, np.nan
    return q, qd


@numba.njit(cache=True)
def _one_solve(t, x, c, geo, path, model, f, q, qd):  # pragma: no cover - compiled
    ws, sb, db = _buffers(model, f)
    y, yd, ydd = db[:3]
    _path(t, path[0], path[1], path[2][0], path[2][1], path[3], y, yd, ydd)
    ok = solve_driven(x, y, yd, c, geo, model, sb)
    q[:], qd[:] = sb[1], sb[2]
    return ok


@numba.njit(cache=True)
def _buffers(model, f):  # pragma: no cover - compiled
    """The kernels' scratch for f coordinates: dynamics workspace ws (the model's),
    servo buffers sb and dynamics buffers db of servo_kernels.servo_rhs."""
    nb = model[0][0].shape[0]  # one joint coordinate per body, first in q
    nx = 4  # m + n_c: two outputs, one loop (compiled_supported)
    ws = _workspace(model[2], f)
    sb = (frames_workspace(nb, f), np.zeros(f), np.zeros(f), np.zeros(f), np.zeros(nx),
          np.zeros((nx, f)), np.zeros(nx), np.zeros((nb, nb)), np.zeros(nb), np.zeros(nb),
          np.zeros(2), np.zeros((nb, nb)))
    db = (np.zeros(2), np.zeros(2), np.zeros(2), np.zeros((f, f)), np.zeros(f),
          np.zeros(f), np.zeros((f + nx, f + nx)), np.zeros(f + nx), np.zeros(f + nx))
    return ws, sb, db


@numba.njit(cache=True)
def _one_rhs(t, x, c, geo, path, model, Bin, out):  # pragma: no cover - compiled
    ws, sb, db = _buffers(model, Bin.shape[0])
    servo_rhs(t, x, c, geo, path, model, Bin, ws, sb, db, out)


def integrate_weights(inv, weights, *, grid_dt: float, rtol: float, atol: float,
                      max_steps: int, bound: float, h0: float = 1e-4, h_max: float = 0.02,
                      record: bool = False, cutoff=None):
    """Step 2 for weight vectors (P, n_w) of the output of ``inv`` (its weights ignored)
    from rest at the trajectory's t0 to its horizon.

    Returns ``(status, t_stop, nsteps, emax, nfev)``, each (P,) but ``nfev`` (total
    right-hand-side calls): ``status`` as relocate.integrate.BatchResult (0 finished,
    1 |q_e| beyond ``bound``, 2 ``max_steps`` attempts used, 3 step size collapsed) and
    4 where the right-hand side cannot be evaluated at rest at t0 (singular), 5 stopped
    where max e reached ``cutoff`` (P,) if given;
    ``emax`` max e(t) over the grid points reached (m). With ``record``, a sixth entry:
    the internal states x = [q_e, qd_e] on the grid t0 + k grid_dt, k = 0 .. n_grid,
    (P, n_grid + 1, 2 n_e), from the dense output (NaN beyond where a candidate stopped).
    """
    if loop_supported(inv):  # any other machine with loops: its own kernels
        return integrate_loop_weights(inv, weights, grid_dt=grid_dt, rtol=rtol, atol=atol,
                                      max_steps=max_steps, bound=bound, h0=h0, h_max=h_max,
                                      record=record, cutoff=cutoff)
    cw, geo, path, model, Bin = _arguments(inv, weights)
    return run_members(WeightsProblem(geo, path, model, Bin), cw, f=Bin.shape[0],
                       n_e=inv.tree.n_e, t0=inv.trajectory.t0, t1=inv.trajectory.horizon,
                       grid_dt=grid_dt, rtol=rtol, atol=atol, max_steps=max_steps,
                       bound=bound, h0=h0, h_max=h_max, check_start=True, record=record,
                       cutoff=cutoff)


@numba.njit(cache=True)
def _error(t, xs, cw, geo, path, model, sb, db, pm, qg, rpos,
           emax):  # pragma: no cover - compiled
    """max(emax, e) with e = |r_d(t) - r_ef(q)|, q from the algebraic part at t (NaN
    where it fails; NaN propagates); r_ef of the end-effector model ``pm``
    (classical_compiled._point_model)."""
    y, yd, ydd = db[:3]
    _path(t, path[0], path[1], path[2][0], path[2][1], path[3], y, yd, ydd)
    if not solve_driven(xs, y, yd, cw, geo, model, sb):
        return np.nan
    q = sb[1]
    for j in range(q.shape[0]):
        qg[0, j] = q[j]
    _position(pm, qg, rpos)
    e = np.sqrt((y[0] - rpos[0, 0]) ** 2 + (y[1] - rpos[0, 1]) ** 2)
    return e if (e > emax or e != e) else emax


WeightsProblem = namedtuple("WeightsProblem", "geo path model Bin")
WeightsProblem.__doc__ = """The weights criterion's problem for relocate.integrate.dp_members
(the arguments of _arguments but the candidates); a member is one candidate's output
data cw (1 + n_q, n)."""

_weights = problem_class(WeightsProblem)


@overload(problem_scratch)
def _scratch_impl(prob, f):  # pragma: no cover - compiled
    if not _weights(prob):
        return None

    def impl(prob, f):
        ws, sb, db = _buffers(prob.model, f)
        return ws, sb, db, _point_model(prob.model[2], ws), np.zeros((1, f)), np.zeros((1, 2))
    return impl


@overload(problem_rhs)
def _rhs_impl(prob, scr, t, x, cand, out):  # pragma: no cover - compiled
    if not _weights(prob):
        return None

    def impl(prob, scr, t, x, cand, out):
        servo_rhs(t, x, cand, prob.geo, prob.path, prob.model, prob.Bin, scr[0], scr[1],
                  scr[2], out)
    return impl


@overload(problem_error)
def _error_impl(prob, scr, t, kk, x, cand, emax):  # pragma: no cover - compiled
    if not _weights(prob):
        return None
    return lambda prob, scr, t, kk, x, cand, emax: _error(
        t, x, cand, prob.geo, prob.path, prob.model, scr[1], scr[2], scr[3], scr[4], scr[5],
        emax)
