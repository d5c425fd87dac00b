"""The CasADi side of the optimal-control feedforward (relocate.baselines.ocp, whose
docstring states the problem): the collocation residuals of one interval, the NLP over
all intervals, IPOPT's two solves (``solve_ocp``) and the unpacking of the solution."""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .feedforward import tree_of
from .ocp import OCPOptions, OCPSolution, _force_scales, _guess, _scales, dynamics_residual
from .symbolic import dynamics_function, point_function

__all__ = ["solve_ocp"]


def _constraint_function(system):
    """c(q) and its Jacobian C(q) (CasADi AD) of the loops of a ConstrainedSystem, or
    None for a tree."""
    loops = getattr(system, "loops", None)
    if not loops:
        return None
    q = ca.SX.sym("q", system.tree.f)
    c = ca.vertcat(*[point_function(system, lp.a)(q) - point_function(system, lp.b)(q)
                     for lp in loops])
    return ca.Function("loops", [q], [c, ca.jacobian(c, q)])


def _interval_function(system, opts, n_c, T, rate_scale):
    """One interval's collocation residuals and cost contribution as an SX function
    ``(X0, Xc, Zc, v, Rd, h) -> (residuals, cost)``; X0 the start state, Xc (n_x, d)
    the collocation states, Zc (n_z, d) [qdd, lambda], v (m,) the input rate, Rd (2, d)
    the desired point at the collocation times."""
    tree = tree_of(system)
    f, m, d = tree.f, tree.m, opts.degree
    n_x, n_z = 2 * f + m, f + n_c
    dyn, r_ee = dynamics_function(tree), point_function(tree)
    loops = _constraint_function(system)
    B = np.asarray(tree.input_matrix(), float)
    tau = ca.collocation_points(d, "radau")
    C, _, W = (np.asarray(a, float) for a in ca.collocation_coeff(tau))
    X0, Xc = ca.SX.sym("X0", n_x), ca.SX.sym("Xc", n_x, d)
    Zc, v = ca.SX.sym("Zc", n_z, d), ca.SX.sym("v", m)
    Rd, h = ca.SX.sym("Rd", 2, d), ca.SX.sym("h")
    X = ca.horzcat(X0, Xc)
    res, resid = [], []
    for j in range(d):
        x, z = Xc[:, j], Zc[:, j]
        q, qd, u, a = x[:f], x[f:2 * f], x[2 * f:], z[:f]
        xp = ca.mtimes(X, C[:, j])
        res.append(xp - h * ca.vertcat(qd, a, v))
        M, k, g = dyn(q, qd)
        force = ca.mtimes(M, a) + k - g - ca.mtimes(B, u)
        if loops is not None:
            c, Cq = loops(q)
            force = force - ca.mtimes(Cq.T, z[f:])
            res.append(c)
        res.append(force)
        resid.append(ca.sqrt(W[j] * h / T) / opts.error_scale * (r_ee(q) - Rd[:, j]))
    resid.append(ca.sqrt(opts.rate_weight * h / T) * v / rate_scale)
    return ca.Function("interval", [X0, Xc, Zc, v, Rd, h], [ca.vertcat(*res),
                                                             ca.vertcat(*resid)])


def _stage(solver, name) -> dict:
    """IPOPT's outcome of one solve."""
    st = solver.stats()
    return {"stage": name, "success": bool(st.get("success")),
            "return_status": str(st.get("return_status")),
            "iterations": int(st.get("iter_count", 0))}


def _cols(v, n):
    """The column v repeated n times (a DM for elementwise scaling)."""
    return ca.repmat(ca.DM(np.asarray(v, float)), 1, n)


def _bounds(n_x, N, f, n_r, x_start, sx, end=True):
    """lbx = ubx on the fixed boundary values of the mesh states (scaled): the start
    state, and (``end``) qd, q_e, u at the end; +/-inf elsewhere."""
    lb = np.full((n_x, N + 1), -np.inf)
    ub = np.full((n_x, N + 1), np.inf)
    lb[:, 0] = ub[:, 0] = x_start / sx
    if end:
        lb[np.r_[n_r:f, f:n_x], N] = ub[np.r_[n_r:f, f:n_x], N] = 0.0
    return lb, ub


@dataclass
class _Transcription:
    """The NLP of one plant and grid: the solver, its start point and bounds, and what
    unpacks the solution."""

    solver: object
    w0: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    free: tuple
    sizes: dict
    t_mesh: np.ndarray
    tau: np.ndarray
    scales: tuple
    dims: tuple


def _transcribe(plant, guess, opts: OCPOptions) -> _Transcription:
    """Direct collocation of the problem (module docstring) on round(T / dt) intervals."""
    system = plant.system
    tree = tree_of(system)
    f, m, n_r, d = tree.f, tree.m, tree.n_r, opts.degree
    n_c = getattr(system, "n_c", 0) if getattr(system, "loops", None) else 0
    n_x, n_z = 2 * f + m, f + n_c
    T = float(plant.trajectory.horizon)
    N = max(1, int(round(T / opts.dt)))
    h = T / N
    tau = np.array([0.0, *ca.collocation_points(d, "radau")])
    t_mesh = np.linspace(0.0, T, N + 1)
    t_col = (t_mesh[:-1, None] + h * tau[None, 1:]).ravel()
    xg, zg = _guess(system, guess, np.r_[t_mesh, t_col])
    xg[0, f:] = 0.0  # at rest and unloaded at t = 0
    sx, sz = _scales(xg, zg)
    rate = np.abs(np.gradient(xg[: N + 1, 2 * f:], t_mesh, axis=0)).max(axis=0)
    rate = np.maximum(rate, 1e-3 * max(rate.max(), 1e-12))
    F = _interval_function(system, opts, n_c, T, rate)
    X0s, Xcs = ca.MX.sym("X0", n_x, N + 1), ca.MX.sym("Xc", n_x, d * N)
    Zcs, Vs = ca.MX.sym("Zc", n_z, d * N), ca.MX.sym("V", m, N)
    X0, Xc = X0s * _cols(sx, N + 1), Xcs * _cols(sx, d * N)
    res, R = F.map(N)(X0[:, :N], Xc, Zcs * _cols(sz, d * N), Vs * _cols(rate, N),
                      ca.DM(plant.trajectory.end_effector(t_col).T), h)
    R = ca.vec(R)
    per_point = np.r_[sx, np.full(n_c, 1e-3), _force_scales(system, xg, zg, f)]
    res = res / _cols(np.tile(per_point, d), N)
    cont = (X0[:, 1:] - Xc[:, d - 1::d]) / _cols(sx, N)
    w = ca.vertcat(ca.vec(X0s), ca.vec(Xcs), ca.vec(Zcs), ca.vec(Vs))
    g = ca.vertcat(ca.vec(res), ca.vec(cont))
    v0 = np.diff(xg[: N + 1, 2 * f:], axis=0).T / h / rate[:, None]
    w0 = np.concatenate([(xg[: N + 1] / sx).T.ravel("F"), (xg[N + 1:] / sx).T.ravel("F"),
                         (zg[N + 1:] / sz).T.ravel("F"), v0.ravel("F")])
    inner = np.full((n_x * d + n_z * d + m) * N, np.inf)
    lb, ub = _bounds(n_x, N, f, n_r, xg[0], sx)
    flb, fub = _bounds(n_x, N, f, n_r, xg[0], sx, end=False)
    extra = {}
    if opts.hessian == "gauss-newton":  # the cost's J^T J: a least-squares cost
        sigma, lam = ca.MX.sym("sigma"), ca.MX.sym("lam", g.numel())
        JR = ca.jacobian(R, w)
        extra["hess_lag"] = ca.Function("nlp_hess_l", [w, ca.MX.sym("p", 0), sigma, lam],
                                        [ca.triu(2.0 * sigma * ca.mtimes(JR.T, JR))])
    elif opts.hessian != "exact":
        raise ValueError(f"hessian {opts.hessian!r}: use 'gauss-newton' or 'exact'")
    solver = ca.nlpsol("ocp", "ipopt", {"x": w, "f": ca.sumsqr(R), "g": g}, {
        **extra, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
        "ipopt.tol": opts.tol, "ipopt.constr_viol_tol": opts.constr_viol_tol,
        "ipopt.warm_start_init_point": "yes", "ipopt.max_iter": opts.max_iter})
    return _Transcription(
        solver, w0, np.r_[lb.ravel("F"), -inner], np.r_[ub.ravel("F"), inner],
        (np.r_[flb.ravel("F"), -inner], np.r_[fub.ravel("F"), inner]),
        {"intervals": N, "variables": int(w.numel()), "constraints": int(g.numel())},
        t_mesh, tau, (sx, sz), (f, m, n_x, n_z, d, N))


def _run(tr, warm) -> tuple:
    """IPOPT on the transcription ``tr``: from a coarse grid's solution (``warm``) one
    solve with the end at rest; else from the guess with the end free, then, warm-started
    from that optimum (primal and dual), with the end at rest. The last result, its
    stages and whether every stage was run and converged."""
    if warm is not None:
        out = tr.solver(x0=tr.w0, lbx=tr.lbx, ubx=tr.ubx, lbg=0.0, ubg=0.0)
        stages = [_stage(tr.solver, "at rest at the end, from the "
                         f"{warm.options.dt:g} s grid's solution")]
        return out, stages, stages[0]["success"]
    out = tr.solver(x0=tr.w0, lbx=tr.free[0], ubx=tr.free[1], lbg=0.0, ubg=0.0)
    stages = [_stage(tr.solver, "free end")]
    if stages[0]["success"]:
        out = tr.solver(x0=out["x"], lam_x0=out["lam_x"], lam_g0=out["lam_g"], lbx=tr.lbx,
                        ubx=tr.ubx, lbg=0.0, ubg=0.0)
        stages.append(_stage(tr.solver, "at rest at the end"))
    return out, stages, len(stages) == 2 and stages[-1]["success"]


def solve_ocp(plant, guess, options: OCPOptions | None = None) -> OCPSolution:
    """The optimal-control feedforward of ``plant`` along its test trajectory (module
    docstring).

    Parameters
    ----------
    plant : relocate.plant.Plant (a tree, or a machine with loops)
    guess : an inverse model of the same plant (relocate.plant.Inverse, e.g. the rigid
        computed torque): the warm start of IPOPT, its start state the problem's
    options : OCPOptions

    Returns
    -------
    OCPSolution (``status`` ``failed`` with IPOPT's return status when IPOPT does not
    report convergence on the requested grid; ``info["stages"]`` every solve's outcome,
    the warm start's first).

    Notes
    -----
    With ``options.coarse`` (``warm_dt`` coarser than ``dt``) the problem is first solved
    on the coarse grid (from the guess, as below), and its solution, evaluated by its
    collocation polynomials at the fine grid's points, starts one solve on the fine grid
    with the end at rest; if the coarse solve fails, the fine grid starts from the guess.
    From the guess IPOPT runs twice on the same NLP: with the end left free (the rigid
    computed torque leaves the arms vibrating at T, far from the end conditions), then
    from that solution (primal and dual, IPOPT's warm start) with the end at rest. The
    build and solve times include the coarse grid's.
    """
    opts = options or OCPOptions()
    warm = None if opts.coarse is None else solve_ocp(plant, guess, opts.coarse)
    start = warm if warm is not None and warm.ok else None
    t0 = time.perf_counter()
    tr = _transcribe(plant, guess if start is None else start, opts)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    out, stages, ok = _run(tr, start)
    solve = time.perf_counter() - t0
    if warm is not None:
        stages = [{**s, "stage": f"{warm.options.dt:g} s grid: {s['stage']}"}
                  for s in warm.info["stages"]] + stages
        build, solve = build + warm.build_seconds, solve + warm.solve_seconds
    f, m, n_x, n_z, d, N = tr.dims
    sx, sz = tr.scales
    x = np.asarray(out["x"]).ravel()
    a, b = n_x * (N + 1), n_x * (N + 1) + n_x * d * N
    Xm = x[:a].reshape(N + 1, n_x) * sx
    X = np.concatenate([Xm[:-1, None], x[a:b].reshape(N, d, n_x) * sx], axis=1)
    Z = x[b:b + n_z * d * N].reshape(N, d, n_z) * sz
    last = stages[-1]
    ok = ok and bool(np.all(np.isfinite(x)))
    sol = OCPSolution(
        "ok" if ok else "failed",
        "" if ok else (f"IPOPT did not converge ({last['stage']}): "
                       f"{last['return_status']} after {last['iterations']} iterations"),
        last["return_status"], sum(s["iterations"] for s in stages), float(out["f"]),
        tr.t_mesh, X, Z, tr.tau, f, m, build, solve, tr.sizes, opts,
        info={"stages": stages})
    sol.dynamics_residual = dynamics_residual(plant.system, sol)
    return sol
