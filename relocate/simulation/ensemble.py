"""The verification simulation (relocate.simulation.tree, paper Sec. 4) of many rows at
once: each row is one model (a member of an ensemble of varied specs) driven by one
feedforward (u_d and the joint references of an inverse model), plus the joint PID.

All rows are integrated together by relocate.integrate.integrate_batch (Dormand-Prince
with per-row step control, so a row's solution does not depend on the others); the
right-hand side groups the rows by their model and evaluates each model's Eq. (1) once
for its rows. The feedforward and the references are interpolated by the same cubic
splines (not-a-knot) through the inverse-model grid as the single simulation, and every
row is started from its inverse model's initial state. The PID of a row is designed on
its own model (``pid_gains`` at the initial state), as ``Plant.simulate`` of the varied
spec and the engine's replay of it do.

The joint PID makes the system stiff (the light hubs against K_d: about -1e4 1/s for the
serial preset), which limits the explicit steps to a few 1e-4 s; the rows are cheap
(compiled dynamics), so a batch of hundreds of rows still runs in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from ..integrate import integrate_batch
from ..inversion.classical import DIVERGENCE_BOUND
from ..inversion.normal_form import _input_matrix
from .tree import PID_BANDWIDTH_HZ, pid_gains

__all__ = ["Feedforwards", "EnsembleResult", "simulate_rows", "ENSEMBLE_RTOL"]

#: relative tolerance of the batched verification (the explicit steps are stability
#: limited by the PID, so a tight tolerance costs little)
ENSEMBLE_RTOL = 1e-8
#: step attempts per row (the stiff PID needs about 6000 over the serial preset's 1.6 s)
MAX_STEPS = 200_000


@dataclass
class Feedforwards:
    """C inverse models on one grid ``t`` (T,): ``u`` (C, T, m) the feedforward u_d,
    ``q``, ``qd`` (C, T, f) the inverse model's coordinates and velocities (the joint
    references are their rigid part; the initial state their first row)."""

    t: np.ndarray
    u: np.ndarray
    q: np.ndarray
    qd: np.ndarray

    @classmethod
    def of(cls, inverses) -> Feedforwards:
        """The feedforwards of inverse models (each with ``t``, ``u``, ``q``, ``qd`` on the
        same grid, e.g. relocate.plant.Inverse)."""
        return cls(np.asarray(inverses[0].t, float), np.stack([i.u for i in inverses]),
                   np.stack([i.q for i in inverses]), np.stack([i.qd for i in inverses]))


@dataclass
class EnsembleResult:
    """Per row: ``max_e_abs`` (R,) max_t |r_d - r_sim| (m; NaN where not ``ok``),
    ``status`` (R,) ``ok``, ``diverged`` or ``step_limit``; ``e_abs`` (R, T) the error on
    the grid ``t`` when recorded; ``nfev`` right-hand-side calls of the batch."""

    t: np.ndarray
    max_e_abs: np.ndarray
    status: np.ndarray
    e_abs: np.ndarray | None
    nfev: int


class _Splines:
    """Cubic splines (not-a-knot) through C tables on one grid, evaluated per row at its
    own time and for its own table."""

    def __init__(self, t, values):
        self.t = t
        self.c = CubicSpline(t, values, axis=1).c  # (4, T-1, C, n)

    def __call__(self, t, which):
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        dt = (t - self.t[k])[:, None]
        c = self.c[:, k, which]  # (4, n_rows, n)
        return ((c[0] * dt + c[1]) * dt + c[2]) * dt + c[3]


def simulate_rows(systems, feedforwards: Feedforwards, row_system, row_ff, trajectory, *,
                  feedback: bool = True, bandwidth_hz: float = PID_BANDWIDTH_HZ,
                  rtol: float = ENSEMBLE_RTOL, record: bool = False,
                  bound: float = DIVERGENCE_BOUND) -> EnsembleResult:
    """Simulate rows (model ``systems[row_system[r]]`` under feedforward ``row_ff[r]``) of
    the full model Eq. (1) with u = u_d + PID (or u_d alone without ``feedback``), from
    the inverse model's initial state to the end of its grid, together.

    ``trajectory`` gives the desired end-effector (``end_effector(t)``); the error of a
    row is |r_d - r_sim| on the grid (r_sim by the full deformed kinematics). The
    absolute tolerance is ``rtol`` times each coordinate's largest magnitude along the
    inverse models (at least 1e-3 of its block's largest), as in the single simulation.
    A row whose |q_e| exceeds ``bound`` stops as ``diverged``.
    """
    row_system = np.asarray(row_system, int)
    row_ff = np.asarray(row_ff, int)
    R = row_system.size
    first = systems[0]
    n_r, f = first.n_r, first.f
    tg = feedforwards.t
    spl_u = _Splines(tg, feedforwards.u)
    spl_q = _Splines(tg, feedforwards.q[:, :, :n_r])
    spl_qd = _Splines(tg, feedforwards.qd[:, :, :n_r])
    q0, qd0 = feedforwards.q[row_ff, 0], feedforwards.qd[row_ff, 0]
    Bm = np.stack([_input_matrix(systems[s], q0[r:r + 1])[0] for r, s in enumerate(row_system)])
    gains = {}
    for r, (s, c) in enumerate(zip(row_system, row_ff, strict=True)):
        if (s, c) not in gains:
            gains[s, c] = pid_gains(systems[s], q0[r], bandwidth_hz)
    zero = np.zeros((first.m, n_r))
    Kp, Ki, Kd = (np.stack([getattr(gains[s, c], k) if feedback else zero
                            for s, c in zip(row_system, row_ff, strict=True)])
                  for k in ("kp", "ki", "kd"))
    groups = [(s, row_system == s) for s in np.unique(row_system)]

    def rhs(t, x, idx):
        q, qd, xi = x[:, :f], x[:, f:2 * f], x[:, 2 * f:]
        c = row_ff[idx]
        e = spl_q(t, c) - q[:, :n_r]
        ed = spl_qd(t, c) - qd[:, :n_r]
        u = spl_u(t, c) + np.einsum("bij,bj->bi", Kp[idx], e) \
            + np.einsum("bij,bj->bi", Ki[idx], xi) + np.einsum("bij,bj->bi", Kd[idx], ed)
        qdd = np.empty_like(q)
        for s, member in groups:
            sel = np.flatnonzero(member[idx])
            if sel.size:
                M, k, g = systems[s].dynamics(q[sel], qd[sel])
                F = g - k + np.einsum("bij,bj->bi", Bm[idx[sel]], u[sel])
                qdd[sel] = np.linalg.solve(M, F[..., None])[..., 0]
        return np.concatenate([qd, qdd, e], axis=1)

    n_grid = tg.size - 1
    rd = trajectory.end_effector(tg)
    emax = np.zeros(R)
    e_abs = np.full((R, tg.size), np.nan) if record else None

    def observer(k, x, idx):
        e = np.empty(k.size)
        for s, member in groups:
            sel = np.flatnonzero(member[idx])
            if sel.size:
                r = systems[s].point_position(x[sel, :f])
                e[sel] = np.linalg.norm(rd[k[sel]] - r, axis=1)
        np.maximum.at(emax, idx, e)
        if record:
            e_abs[idx, k] = e

    def stop(x, idx):
        return ~np.all(np.isfinite(x), axis=1) | (np.max(np.abs(x[:, n_r:f]), axis=1) > bound)

    x0 = np.concatenate([q0, qd0, np.zeros((R, n_r))], axis=1)
    typ = np.concatenate([np.abs(feedforwards.q).max((0, 1)), np.abs(feedforwards.qd).max((0, 1))])
    for b in (slice(0, n_r), slice(n_r, f), slice(f, f + n_r), slice(f + n_r, 2 * f)):
        typ[b] = np.maximum(typ[b], 1e-3 * max(typ[b].max(), 1e-12))
    atol = rtol * np.concatenate([typ, np.full(n_r, 1e-3)])
    dt = float(tg[1] - tg[0])
    res = integrate_batch(rhs, x0, float(tg[0]), float(tg[0]) + n_grid * dt, grid_dt=dt,
                          observer=observer, stop=stop, rtol=rtol, atol=atol, h0=1e-5,
                          max_steps=MAX_STEPS)
    status = np.where(res.status == 0, "ok",
                      np.where(res.status == 2, "step_limit", "diverged")).astype(object)
    out = np.where(status == "ok", emax, np.nan)
    return EnsembleResult(tg, out, status.astype(str), e_abs, res.nfev)
