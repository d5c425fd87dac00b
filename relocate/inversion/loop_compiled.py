"""The compiled engine of step 2 for the weights of any machine with kinematic loops (the
five-bar of examples/five_bar.yaml, any spec with loops but the paper's two-car machine):
the index-1 form Eq. (54) of every candidate output (relocate.inversion.loop_output)
integrated in machine code by the integrator of relocate.integrate.run_members, each
right-hand side the kernels of relocate.inversion.loop_kernels, with e(t) = |r_d -
r_ee(q)| and f = max e(t) of Eq. (20), (21) on the output grid.

relocate.inversion.servo_compiled dispatches here (``loop_supported``) where its own
kernels, written for the two-car machine's Eq. (57), do not apply. The array code
(ServoConstraintInversion with the QR projections) stays the reference
(tests/test_five_bar_compiled.py).
"""

from __future__ import annotations

from collections import namedtuple

import numba
import numpy as np
from numba.extending import overload

from ..integrate import problem_class, problem_error, problem_rhs, problem_scratch, run_members
from ..model.constraints import ASSEMBLY_TOL, COND_MAX
from ..trajectory import _C9_TABLE
from .classical_compiled import _point_model, _position, model_data
from .loop_kernels import loop_buffers, loop_rhs, loop_solve_driven
from .servo_kernels import _path

__all__ = ["loop_supported", "loop_arguments", "integrate_loop_weights", "loop_internal_rhs",
           "loop_driven_coordinates"]


def loop_supported(inv) -> bool:
    """Whether the loop kernels describe ``inv`` (a ServoConstraintInversion of
    servo_setup.parallel_servo on a machine other than the two-car one): driven = the
    joint coordinates, the output a LoopPointOutput (secant) or ScaledPointOutput
    (tangent) on the end-effector, a StraightLine path, two inputs, Newton from the rigid
    inverse kinematics' nodes."""
    out, tree = inv.output, inv.tree
    kind = type(out).__name__
    traj = inv.trajectory
    rigid = getattr(traj, "rigid", None)
    return (kind in ("LoopPointOutput", "ScaledPointOutput")
            and getattr(out, "name", None) == "end_effector"
            and inv.driven == list(range(tree.n_r)) and out.m == 2
            and inv._B.shape[1] == 2 and inv.system.n_c == tree.n_r - 2
            and type(getattr(traj, "path", None)).__name__ == "StraightLine"
            and rigid is not None and hasattr(rigid, "nodes")
            and (kind == "ScaledPointOutput" or len(out.dependent) == inv.system.n_c))


def _points(inv):
    """The point data [end-effector, a_1, b_1, a_2, ...]: bodies, p0, S (L, 2, nmax) and
    Q (L, 2, nmax, nmax) on the quadratic model ((L, 2, 0, 0) on the linear one)."""
    tree, system = inv.tree, inv.system
    quadratic = hasattr(tree, "quadratic_kernel_data")
    data = (tree.quadratic_kernel_data if quadratic else tree.kernel_data)()[0]
    pts = [tree.points["end_effector"], *system.loop_points]
    nmax = data.S.shape[2]
    nq = nmax if quadratic else 0
    pS, pQ = np.zeros((len(pts), 2, nmax)), np.zeros((len(pts), 2, nq, nq))
    for j, p in enumerate(pts):
        S = tree.bodies[p.body].shape_at(p.x, p.y)[0]
        k = S.shape[1]
        pS[j, :, :k] = S
        if quadratic and k:
            pQ[j, :, :k, :k] = tree.quadratic_term(p)
    pbody = np.array([p.body for p in pts], dtype=np.int64)
    pp0 = np.array([[p.x, p.y] for p in pts], float)
    return data.arrays()[:10], (pbody, pp0, pS, pQ)


def loop_arguments(inv, weights):
    """The kernels' arguments ``(W, geo, path, model, Bin)``: the weight vectors (P, n_w),
    the geometry (points, passive joints of the output, weighted columns, the rigid
    nodes (end-effector keys, q_r), Newton's settings), the path, the model tuple (frame
    arrays, classical_compiled.model_data) and the input matrix."""
    tree, out, traj = inv.tree, inv.output, inv.trajectory
    fr, pts = _points(inv)
    rigid = traj.rigid
    t_n, q_n = rigid.nodes[0], rigid.nodes[1]
    nodes = (np.ascontiguousarray(rigid.end_effector(t_n), dtype=float),
             np.ascontiguousarray(q_n, dtype=float))
    dep = np.asarray(getattr(out, "dependent", ()), dtype=np.int64)
    geo = (pts, dep, np.asarray(out.cols, dtype=np.int64), nodes, float(inv.tol), 1e-10,
           int(inv.max_iter), float(inv.cond_max), float(ASSEMBLY_TOL), float(COND_MAX))
    pth = traj.path
    path = (np.asarray(pth.start, float), np.subtract(pth.end, pth.start).astype(float),
            np.array([pth.t0, pth.tf - pth.t0], float), _C9_TABLE)
    W = np.ascontiguousarray(np.atleast_2d(np.asarray(weights, float)))
    return W, geo, path, (fr, model_data(tree)), np.ascontiguousarray(inv._B, dtype=float)


def loop_internal_rhs(inv, weights, t: float, x) -> np.ndarray:
    """The compiled right-hand side of Eq. (54) at one state x (2 n_e,) for one weight
    vector (what ServoConstraintInversion.internal_dynamics gives; for the tests)."""
    W, geo, path, model, Bin = loop_arguments(inv, weights)
    out = np.zeros(2 * inv.tree.n_e)
    _one_rhs(float(t), np.asarray(x, float), W[0], geo, path, model, Bin, out)
    return out


def loop_driven_coordinates(inv, weights, t: float, x):
    """The compiled algebraic part at one internal state x: q, qd (f,) (NaN where Newton
    fails; what ServoConstraintInversion.solve_driven gives; for the tests)."""
    W, geo, path, model, Bin = loop_arguments(inv, weights)
    f = Bin.shape[0]
    q, qd = np.zeros(f), np.zeros(f)
    if not _one_solve(float(t), np.asarray(x, float), W[0], geo, path, model, f, q, qd):
        q[:], qd[:] = np.nan, np.nan
    return q, qd


@numba.njit(cache=True)
def _one_rhs(t, x, w, geo, path, model, Bin, out):  # pragma: no cover - compiled
    ws, sb, ib, db = loop_buffers(model, Bin.shape[0], geo[0][0].shape[0] - 1,
                                  geo[1].shape[0])
    loop_rhs(t, x, w, geo, path, model, Bin, ws, sb, ib, db, out)


@numba.njit(cache=True)
def _one_solve(t, x, w, geo, path, model, f, q, qd):  # pragma: no cover - compiled
    ws, sb, ib, db = loop_buffers(model, f, geo[0][0].shape[0] - 1, geo[1].shape[0])
    y, yd, ydd = db[:3]
    _path(t, path[0], path[1], path[2][0], path[2][1], path[3], y, yd, ydd)
    ok = loop_solve_driven(x, y, yd, w, geo, model, sb, ib)
    q[:], qd[:] = sb[2], sb[3]
    return ok


def integrate_loop_weights(inv, weights, *, grid_dt: float, rtol: float, atol: float,
                           max_steps: int, bound: float, h0: float = 1e-4,
                           h_max: float = 0.02, record: bool = False, cutoff=None):
    """Step 2 for weight vectors (P, n_w): as servo_compiled.integrate_weights (the same
    returns and statuses)."""
    W, geo, path, model, Bin = loop_arguments(inv, weights)
    return run_members(LoopWeightsProblem(geo, path, model, Bin), W, f=Bin.shape[0],
                       n_e=inv.tree.n_e, t0=inv.trajectory.t0, t1=inv.trajectory.horizon,
                       grid_dt=grid_dt, rtol=rtol, atol=atol, max_steps=max_steps,
                       bound=bound, h0=h0, h_max=h_max, check_start=True, record=record,
                       cutoff=cutoff)


@numba.njit(cache=True)
def _error(t, xs, w, geo, path, model, sb, ib, db, pm, qg, rpos,
           emax):  # pragma: no cover - compiled
    """max(emax, e) with e = |r_d(t) - r_ee(q)|, q from the algebraic part at t (NaN where
    it fails)."""
    y, yd, ydd = db[:3]
    _path(t, path[0], path[1], path[2][0], path[2][1], path[3], y, yd, ydd)
    if not loop_solve_driven(xs, y, yd, w, geo, model, sb, ib):
        return np.nan
    q = sb[2]
    for j in range(q.shape[0]):
        qg[0, j] = q[j]
    _position(pm, qg, rpos)
    e = np.sqrt((y[0] - rpos[0, 0]) ** 2 + (y[1] - rpos[0, 1]) ** 2)
    return e if (e > emax or e != e) else emax


LoopWeightsProblem = namedtuple("LoopWeightsProblem", "geo path model Bin")
LoopWeightsProblem.__doc__ = """The loop machines' weights criterion for
relocate.integrate.dp_members (loop_arguments but the candidates); a member is one weight
vector (n_w,)."""

_loop_weights = problem_class(LoopWeightsProblem)


@overload(problem_scratch)
def _scratch_impl(prob, f):  # pragma: no cover - compiled
    if not _loop_weights(prob):
        return None

    def impl(prob, f):
        ws, sb, ib, db = loop_buffers(prob.model, f, prob.geo[0][0].shape[0] - 1,
                                      prob.geo[1].shape[0])
        return (ws, sb, ib, db, _point_model(prob.model[1], ws), np.zeros((1, f)),
                np.zeros((1, 2)))
    return impl


@overload(problem_rhs)
def _rhs_impl(prob, scr, t, x, cand, out):  # pragma: no cover - compiled
    if not _loop_weights(prob):
        return None

    def impl(prob, scr, t, x, cand, out):
        loop_rhs(t, x, cand, prob.geo, prob.path, prob.model, prob.Bin, scr[0], scr[1],
                 scr[2], scr[3], out)
    return impl


@overload(problem_error)
def _error_impl(prob, scr, t, kk, x, cand, emax):  # pragma: no cover - compiled
    if not _loop_weights(prob):
        return None
    return lambda prob, scr, t, kk, x, cand, emax: _error(
        t, x, cand, prob.geo, prob.path, prob.model, scr[1], scr[2], scr[3], scr[4], scr[5],
        scr[6], emax)
