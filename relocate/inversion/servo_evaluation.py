"""The servo-constraint inverse model (relocate.inversion.servo, Eq. (54), (56)) evaluated
in the compiled kernels on the inversion paths: the classical forward integration with
scipy's Radau (``ServoConstraintInversion.classical``), the stable inversion's BVP
(relocate.inversion.servo_stable) and the feedforward's grid (relocate.simulation.loops.
Feedforward.from_inverse) all ask ``evaluate`` for the consistent state; here it runs
Newton on xi(q, t) = [y(q) - y_d; c(q)] = 0, the driven velocities from xi_dot = 0, the
dynamics and the accelerations with u_d and lambda in machine code, one state after
another, instead of numpy over single states.

The kernels are the swarm's (relocate.inversion.servo_kernels on the paper's two-car
machine, relocate.inversion.loop_kernels on any other loop machine): the same frame
recursion, the same Newton and acceptance (max |xi| <= tol, or a stall at <= 1e-10),
the accelerations and [u_d; lambda] as the unique solution of the saddle-point system
[M, -Theta; Xi, 0] [qdd; mu] = [g - k; -xi''] that the QR projections of Eq. (41)-(56)
solve. Newton warm-starts from the last solution (the previous state of the batch, or
of the previous call, within WARM_DT of it) and falls back to the kernels' own start
(the closed form, or the rigid inverse kinematics' nearest node) where that fails. The
array code stays the reference (tests/test_servo_evaluation.py: the same states to
rounding); where a compiled state fails (Newton, a singular driven block or saddle
point) that state is evaluated by the array code, which raises with the reason as
before, or gives its value.
"""

from __future__ import annotations

import numba
import numpy as np

from .classical_compiled import _dynamics, _solve
from .loop_compiled import loop_arguments, loop_supported
from .loop_kernels import _kinematics as _loop_kinematics
from .loop_kernels import loop_buffers, loop_newton, loop_solve_driven
from .projections import ServoState
from .servo import ServoConstraintInversion
from .servo_compiled import _arguments, _buffers, compiled_supported
from .servo_kernels import _cond, _path, _set_output, solve_driven
from .servo_kernels import _kinematics as _two_car_kinematics

__all__ = ["CompiledServoInversion", "compiled_inversion", "WARM_DT"]

#: Newton warm-starts from the last solution only within this time of it (s): a nearby
#: state of the same motion, on the same branch
WARM_DT = 1e-2


def compiled_inversion(inv: ServoConstraintInversion, warm: bool = True):
    """``inv`` with ``evaluate`` in the compiled kernels where they describe it
    (servo_compiled.compiled_supported), else ``inv`` itself (the array code)."""
    if isinstance(inv, CompiledServoInversion) or not compiled_supported(inv):
        return inv
    return CompiledServoInversion(inv, warm)


class CompiledServoInversion(ServoConstraintInversion):
    """A ServoConstraintInversion whose ``evaluate`` (and so ``internal_dynamics``,
    ``classical``, ``along``) runs in the compiled kernels; everything else is the
    wrapped inverse model's (``reference``, the array code). ``warm``: Newton starts
    from the last solution (else from the kernels' own start at every state)."""

    def __init__(self, inv: ServoConstraintInversion, warm: bool = True):
        self.__dict__.update(inv.__dict__)
        self.reference = inv
        self.warm = bool(warm)
        self.loop = loop_supported(inv)
        if self.loop:
            W, self._geo, self._path, self._model, self._Bin = loop_arguments(inv,
                                                                              inv.weights)
        else:
            W, self._geo, self._path, self._model, self._Bin = _arguments(inv, inv.weights)
        self._cand = np.ascontiguousarray(W[0])
        self._last = np.full(self.tree.f + 1, np.nan)  # the last solution and its t
        self.fallbacks = 0  # states the array code evaluated

    def reset(self):
        """Forget the last solution (the next state starts from the kernels' own start)."""
        self._last[:] = np.nan

    def evaluate(self, t, x) -> ServoState:
        """The ServoState of the reference (q, qd, qdd, u, lam; no kinematics or
        projections: ``kin`` and ``proj`` are None) at internal states x (B, 2 n_i),
        times t (B,)."""
        X = np.ascontiguousarray(np.atleast_2d(np.asarray(x, float)))
        nB, f = X.shape[0], self.tree.f
        t = np.ascontiguousarray(np.broadcast_to(np.atleast_1d(np.asarray(t, float)), (nB,)))
        nx = self.n_xi
        Q, QD, QDD, MU = (np.zeros((nB, f)), np.zeros((nB, f)), np.zeros((nB, f)),
                          np.zeros((nB, nx)))
        ok = np.zeros(nB, dtype=np.bool_)
        kernel = _loop_states if self.loop else _two_car_states
        kernel(t, X, self._cand, self._geo, self._path, self._model, self._Bin, self.warm,
               self._last, Q, QD, QDD, MU, ok)
        bad = ~(ok & np.isfinite(QDD).all(axis=1) & np.isfinite(MU).all(axis=1))
        if bad.any():  # the reference: raises with the reason, or has the value
            self.fallbacks += int(bad.sum())
            st = self.reference.evaluate(t[bad], X[bad])
            Q[bad], QD[bad], QDD[bad] = st.q, st.qd, st.qdd
            MU[bad] = np.concatenate([st.u, st.lam], axis=1)
        m = self.output.m
        return ServoState(Q, QD, QDD, MU[:, :m], MU[:, m:], None, None)


@numba.njit(cache=True, inline="always")
def _saddle(M, k, g, Bin, Xi, xidd, K, rr, sol):  # pragma: no cover - compiled
    """[qdd; mu] = sol of [M, -Theta; Xi, 0] [qdd; mu] = [g - k; -xi''], Theta = [B, C^T]
    with C the rows of Xi after the outputs' (NaN where the system is singular)."""
    f, nu, nx = M.shape[0], Bin.shape[1], Xi.shape[0]
    for i in range(f + nx):
        for j in range(f + nx):
            K[i, j] = 0.0
    for i in range(f):
        for j in range(f):
            K[i, j] = M[i, j]
        for j in range(nu):
            K[i, f + j] = -Bin[i, j]
        for j in range(nx - nu):
            K[i, f + nu + j] = -Xi[nu + j, i]
        rr[i] = g[i] - k[i]
    for i in range(nx):
        for j in range(f):
            K[f + i, j] = Xi[i, j]
        rr[f + i] = -xidd[i]
    _solve(K, rr, sol)


@numba.njit(cache=True, inline="always")
def _store(b, t, q, qd, sol, f, Q, QD, QDD, MU, last):  # pragma: no cover - compiled
    last[f] = t
    for j in range(f):
        Q[b, j], QD[b, j], QDD[b, j] = q[j], qd[j], sol[j]
        last[j] = q[j]
    for i in range(MU.shape[1]):
        MU[b, i] = sol[f + i]


@numba.njit(cache=True)
def _two_car_newton(x, y, yd, start, geo, model, sb):  # pragma: no cover - compiled
    """servo_kernels.solve_driven (the output data already set) from the joint
    coordinates start[:n_r] instead of the closed form: the same Newton, acceptance and
    condition check, then xi_dot = 0 for the driven rates. False where it fails."""
    pbody, pp0, pS = geo[0], geo[1], geo[2]
    tol, stall, max_iter, cond_max = geo[6], geo[7], geo[8], geo[9]
    fw, q, qd, z, xi, Xi, xidd, Xd, r4, s4, yddz, Wk = sb
    f = q.shape[0]
    n_i = x.shape[0] // 2
    n_r = f - n_i
    for j in range(n_r):
        q[j] = start[j]
    for j in range(n_i):
        q[n_r + j] = x[j]
    prev = np.inf
    done = False
    for _ in range(max_iter + 1):
        _two_car_kinematics(q, z, model, fw, pbody, pp0, pS, y, yddz, xi, Xi, xidd)
        for i in range(n_r):
            for j in range(n_r):
                Xd[i, j] = Xi[i, j]
        if not _cond(Xd, Wk) <= cond_max:
            return False
        res = 0.0
        for i in range(n_r):
            res = max(res, abs(xi[i]))
        if res != res:
            return False
        done = res <= tol or (res >= 0.5 * prev and res <= stall)
        if done:
            break
        r4[:] = xi
        _solve(Xd, r4, s4)
        for j in range(n_r):
            q[j] -= s4[j]
            if not np.isfinite(q[j]):
                return False
        prev = res
    if not done:
        return False
    for j in range(n_r):
        for i in range(n_r):
            Xd[i, j] = Xi[i, j]
    for i in range(n_r):
        a = -yd[i] if i < 2 else 0.0
        for j in range(n_i):
            a += Xi[i, n_r + j] * x[n_i + j]
        r4[i] = a
    _solve(Xd, r4, s4)
    for j in range(n_r):
        qd[j] = -s4[j]
    for j in range(n_i):
        qd[n_r + j] = x[n_i + j]
    return True


@numba.njit(cache=True)
def _two_car_states(T, X, cw, geo, path, model, Bin, warm, last, Q, QD, QDD, MU,
                    ok):  # pragma: no cover - compiled
    """Per state b: Newton (warm from ``last``, else servo_kernels.solve_driven's
    closed-form start), then Eq. (38) and the saddle point into Q, QD, QDD, MU[b]."""
    f = Bin.shape[0]
    ws, sb, db = _buffers(model, f)
    fw, q, qd, xi, Xi, xidd = sb[0], sb[1], sb[2], sb[4], sb[5], sb[6]
    y, yd, ydd, M, k, g, K, rr, sol = db
    pbody, pp0, pS = geo[0], geo[1], geo[2]
    _set_output(model[1], cw, pS)
    for b in range(X.shape[0]):
        x = X[b]
        _path(T[b], path[0], path[1], path[2][0], path[2][1], path[3], y, yd, ydd)
        done = False
        if warm and np.isfinite(last[0]) and abs(T[b] - last[f]) <= WARM_DT:
            done = _two_car_newton(x, y, yd, last, geo, model, sb)
        if not done:
            done = solve_driven(x, y, yd, cw, geo, model, sb)
        ok[b] = done
        if not done:
            continue
        _two_car_kinematics(q, qd, model, fw, pbody, pp0, pS, y, ydd, xi, Xi, xidd)
        _dynamics(model[2], q, qd, ws, 0, M, k, g)
        _saddle(M, k, g, Bin, Xi, xidd, K, rr, sol)
        _store(b, T[b], q, qd, sol, f, Q, QD, QDD, MU, last)


@numba.njit(cache=True)
def _loop_states(T, X, w, geo, path, model, Bin, warm, last, Q, QD, QDD, MU,
                 ok):  # pragma: no cover - compiled
    """_two_car_states for any other loop machine (loop_kernels: the closed machine's
    output, Newton from the rigid inverse kinematics' nearest node when cold)."""
    f = Bin.shape[0]
    ws, sb, ib, db = loop_buffers(model, f, geo[0][0].shape[0] - 1, geo[1].shape[0])
    q, qd, Xi, xidd = sb[2], sb[3], sb[5], sb[6]
    y, yd, ydd, M, k, g, K, rr, sol = db
    for b in range(X.shape[0]):
        x = X[b]
        _path(T[b], path[0], path[1], path[2][0], path[2][1], path[3], y, yd, ydd)
        done = False
        if warm and np.isfinite(last[0]) and abs(T[b] - last[f]) <= WARM_DT:
            done = loop_newton(x, y, yd, w, last, geo, model, sb, ib)
        if not done:
            done = loop_solve_driven(x, y, yd, w, geo, model, sb, ib)
        ok[b] = done
        if not done:
            continue
        if not _loop_kinematics(q, qd, w, geo, model, sb, ib, y, ydd):
            ok[b] = False
            continue
        _dynamics(model[1], q, qd, ws, 0, M, k, g)
        _saddle(M, k, g, Bin, Xi, xidd, K, rr, sol)
        _store(b, T[b], q, qd, sol, f, Q, QD, QDD, MU, last)
