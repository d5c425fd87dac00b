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

import numba
import numpy as np
from numba.extending import overload
from scipy.integrate._ivp.rk import RK45

from ..model._kernels import _point_position, dynamics_state, dynamics_workspace
from ..model._quadratic_kernels import quadratic_point_state, quadratic_state, quadratic_workspace

__all__ = ["integrate_internal"]

# numba's pedantic SSA check ("variable ... is not in scope. This warning came from an
# internal pedantic check") fires, on compiling only, for the dynamics kernel inlined
# through the overload _dynamics below; the machine code is what the tests compare with
# the batched reference (linear: the same f bits as before the overload). Only these
# variables' warnings are silenced.
warnings.filterwarnings("ignore", message=r".*variable '_dynamics_impl__locals__",
                        category=numba.errors.NumbaIRAssumptionWarning)

_A = np.ascontiguousarray(RK45.A, dtype=float)
_B = np.ascontiguousarray(RK45.B, dtype=float)
_C = np.ascontiguousarray(RK45.C, dtype=float)
_E = np.ascontiguousarray(RK45.E, dtype=float)
_P = np.ascontiguousarray(RK45.P, dtype=float)


def integrate_internal(system, trajectory, Gammas, *, grid_dt: float, rtol: float,
                       atol: float, max_steps: int, bound: float, h0: float = 1e-4,
                       h_max: float = 0.02):
    """Step 2 for candidates Gammas (P, m, f_e) from rest at the trajectory's t0 to its
    horizon.

    Returns ``(status, t_stop, nsteps, emax, nfev)``, each (P,) but ``nfev`` (total
    right-hand-side calls): ``status`` as relocate.integrate.BatchResult (0 finished,
    1 |q_e| beyond ``bound``, 2 ``max_steps`` attempts used, 3 step size collapsed),
    ``emax`` max e(t) over the grid points reached (m).
    """
    model = model_data(system)
    t0p, tfp, hnode, coef = trajectory.pieces()
    t0, t1 = trajectory.t0, trajectory.horizon
    n_grid = int(round((t1 - t0) / grid_dt))
    tg = t0 + grid_dt * np.arange(n_grid + 1)
    yg = np.ascontiguousarray(trajectory(tg)[0])
    rdg = np.ascontiguousarray(trajectory.end_effector(tg))
    G = np.ascontiguousarray(Gammas, dtype=float)
    P = G.shape[0]
    out_i = np.zeros((P, 3), dtype=np.int64)  # status, nsteps, nfev
    out_f = np.zeros((P, 2))  # t_stop, emax
    _members(G, coef, t0p, tfp, hnode, yg, rdg, model, float(t0),
             float(t1), float(grid_dt), n_grid, float(rtol), float(atol), float(h0),
             float(h_max), int(max_steps), float(bound), _A, _B, _C, _E, _P, out_i, out_f)
    return out_i[:, 0], out_f[:, 0], out_i[:, 1], out_f[:, 1], int(out_i[:, 2].sum())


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


@overload(_workspace)
def _workspace_impl(model, f):  # pragma: no cover - compiled
    if _is_quadratic(model):
        return lambda model, f: quadratic_workspace(model[0][0].shape[0], f)
    return lambda model, f: dynamics_workspace(model[0][0].shape[0], f,
                                               model[0][11].shape[2])


@overload(_dynamics, inline="always")
def _dynamics_impl(model, q, qd, ws, row0, M, k, g):  # pragma: no cover - compiled
    if _is_quadratic(model):
        def quadratic(model, q, qd, ws, row0, M, k, g):
            quadratic_state(q, qd, *model[0], ws, row0, M, k, g)
        return quadratic

    def linear(model, q, qd, ws, row0, M, k, g):
        (parent, prismatic, angle, axis, at, S, Psi, e0, n, mass, c0, C1, I0, I1, Mt, Mee,
         G0, Gs, K, D, grav) = model[0]
        dynamics_state(q, qd, parent, prismatic, angle, axis, at, S, Psi, e0, n, mass, c0,
                       C1, I0, I1, Mt, Mee, G0, Gs, K, D, grav, ws, row0, M, k, g)
    return linear


@overload(_point_model)
def _point_model_impl(model, ws):  # pragma: no cover - compiled
    if _is_quadratic(model):
        return lambda model, ws: (model[0][:10], model[1], ws)
    return lambda model, ws: (model[0][:9], model[1])


@overload(_position)
def _position_impl(pm, qg, rpos):  # pragma: no cover - compiled
    if len(pm) == 3:  # quadratic: with the scratch
        def quadratic(pm, qg, rpos):
            parent, prismatic, angle, axis, at, S, Psi, Q, e0, n = pm[0]
            body, p0, Sp, Qp = pm[1]
            quadratic_point_state(qg[0], parent, prismatic, angle, axis, at, S, Psi, Q, e0,
                                  n, body, p0[0], p0[1], Sp, Qp, pm[2], rpos[0])
        return quadratic

    def linear(pm, qg, rpos):
        parent, prismatic, angle, axis, at, S, Psi, e0, n = pm[0]
        body, p0, Sp = pm[1]
        _point_position(qg, parent, prismatic, angle, axis, at, S, Psi, e0, n, body, p0, Sp,
                        rpos)
    return linear


@numba.njit(cache=True, inline="always")
def dp_combine(x, ha, coef, Kst, n, out):  # pragma: no cover - compiled
    """out = x + ha * sum_{j < n} coef[j] Kst[j]: a Runge-Kutta stage or the step."""
    for i in range(x.shape[0]):
        a = 0.0
        for j in range(n):
            a += coef[j] * Kst[j, i]
        out[i] = x[i] + ha * a


@numba.njit(cache=True, inline="always")
def dp_control(x, xn, Kst, E_, ha, rtol, atol, h_max):  # pragma: no cover - compiled
    """Dormand-Prince 5(4)'s error norm (RMS, scipy's scale atol + rtol max(|x|, |xn|))
    and step-size control, as integrate_batch: (accept the step, the next step size).
    A non-finite trial step is rejected and the step shrinks by 5."""
    d = x.shape[0]
    acc = 0.0
    finite = True
    for i in range(d):
        e = 0.0
        for j in range(Kst.shape[0]):
            e += E_[j] * Kst[j, i]
        sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
        acc += (ha * e / sc) ** 2
        if not np.isfinite(xn[i]):
            finite = False
    en = np.sqrt(acc / d)
    bad = not (np.isfinite(en) and finite)
    accept = en <= 1.0 and not bad
    if bad:
        fac = 0.2
    elif en == 0.0:
        fac = 10.0
    else:
        fac = min(max(0.9 * max(en, 1e-300) ** (-1.0 / 5.0), 0.2), 10.0)
    if not accept:
        fac = min(fac, 1.0)
    return accept, min(ha * fac, h_max)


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


@numba.njit(cache=True, inline="always")
def _solve(N, r, sol):  # pragma: no cover - compiled
    """sol = N^-1 r by Gaussian elimination with partial pivoting (N, r overwritten);
    NaN where a pivot vanishes (a singular decoupling matrix, Eq. (4))."""
    n = r.shape[0]
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(N[i, c]) > abs(N[p, c]):
                p = i
        if not N[p, c] != 0.0:
            sol[:] = np.nan
            return
        if p != c:
            for j in range(n):
                N[c, j], N[p, j] = N[p, j], N[c, j]
            r[c], r[p] = r[p], r[c]
        for i in range(c + 1, n):
            m = N[i, c] / N[c, c]
            for j in range(c, n):
                N[i, j] -= m * N[c, j]
            r[i] -= m * r[c]
    for i in range(n - 1, -1, -1):
        a = r[i]
        for j in range(i + 1, n):
            a -= N[i, j] * sol[j]
        sol[i] = a / N[i, i]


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
def _observe(ta, ha, xa, Kst, P_, t0, dt, n_grid, Gp, yg, rdg, pm, qg, xs, rpos,
             emax):  # pragma: no cover - compiled
    """max e(t) over the grid points in (ta, ta + ha], from the dense output."""
    d = xa.shape[0]
    k_lo = int(np.floor((ta - t0) / dt + 1e-9)) + 1
    k_hi = min(int(np.floor((ta + ha - t0) / dt + 1e-9)), n_grid)
    for kk in range(k_lo, k_hi + 1):
        theta = (t0 + kk * dt - ta) / ha
        for i in range(d):
            a = 0.0
            pw = 1.0
            for p in range(P_.shape[1]):
                pw *= theta
                c = 0.0
                for s in range(Kst.shape[0]):
                    c += Kst[s, i] * P_[s, p]
                a += c * pw
            xs[i] = xa[i] + ha * a
        emax = _error(kk, xs, Gp, yg, rdg, pm, qg, rpos, emax)
    return emax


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


@numba.njit(cache=True, nogil=True)  # joblib's threading backend can run two at once
def _members(G, coef, t0p, tfp, hnode, yg, rdg, model, t0, t1, dt, n_grid, rtol, atol, h0,
             h_max, max_steps, bound, A_, B_, C_, E_, P_, out_i,
             out_f):  # pragma: no cover - compiled
    """Dormand-Prince 5(4) per candidate, the step control of integrate_batch.

    This kernel is longer than the 110 lines the project allows a function: it is the
    integrator's loop (stages, error norm, step-size control, dense output, stop rules)
    with every buffer allocated once for all candidates; split, the pieces would pass
    a dozen buffers each on the hottest path of the criterion."""
    P, n_r, n_e = G.shape
    f = n_r + n_e
    d = 2 * n_e
    ns = C_.shape[0]
    ws = _workspace(model, f)
    pm = _point_model(model, ws)
    buf = (np.zeros(f), np.zeros(f), np.zeros(n_r), np.zeros(n_r), np.zeros(n_r),
           np.zeros((f, f)), np.zeros(f), np.zeros(f), np.zeros((n_e, n_e)), np.zeros(n_e),
           np.zeros(n_e))
    Kst = np.zeros((ns + 1, d))
    x = np.zeros(d)
    xn = np.zeros(d)
    xs = np.zeros(d)
    fa = np.zeros(d)
    qg = np.zeros((1, f))
    rpos = np.zeros((1, 2))
    h_min = 1e-10 * max(abs(t1 - t0), 1e-300)
    for p in range(P):
        Gp = G[p]
        x[:] = 0.0
        t = t0
        h = h0
        status = -1
        t_stop = np.nan
        nsteps = 0
        attempts = 0
        emax = _error(0, x, Gp, yg, rdg, pm, qg, rpos, 0.0)
        _rhs(t, x, Gp, coef, t0p, tfp, hnode, model, ws, buf, fa)
        nfev = 1
        while status < 0:
            ha = min(h, t1 - t)
            Kst[0, :] = fa
            # the stages 1..ns-1, then the step's end xn (ns, first-same-as-last): one
            # call site of the inlined right-hand side, not two (half its compile time)
            for s in range(1, ns + 1):
                if s < ns:
                    dp_combine(x, ha, A_[s], Kst, s, xs)
                    ts, xv = t + C_[s] * ha, xs
                else:
                    dp_combine(x, ha, B_, Kst, ns, xn)
                    ts, xv = t + ha, xn
                _rhs(ts, xv, Gp, coef, t0p, tfp, hnode, model, ws, buf, Kst[s])
            nfev += ns
            accept, h = dp_control(x, xn, Kst, E_, ha, rtol, atol, h_max)
            attempts += 1
            if accept:
                emax = _observe(t, ha, x, Kst, P_, t0, dt, n_grid, Gp, yg, rdg, pm, qg, xs,
                                rpos, emax)
                t = t + ha
                x[:] = xn
                fa[:] = Kst[ns]
                nsteps += 1
                if t >= t1 - 1e-12 * max(1.0, abs(t1)):
                    status = 0
                    break
            elif h < h_min:
                status, t_stop = 3, t
                break
            if attempts >= max_steps:
                status, t_stop = 2, t
            if accept:
                big = 0.0
                for i in range(n_e):
                    big = max(big, abs(x[i]))
                if big > bound:
                    status, t_stop = 1, t
        out_i[p, 0], out_i[p, 1], out_i[p, 2] = status, nsteps, nfev
        out_f[p, 0], out_f[p, 1] = t_stop, emax
