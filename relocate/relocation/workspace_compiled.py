"""The criterion over a set of motions in one compiled loop: the members of the
integrator are (candidate, motion) pairs (relocate.relocation.workspace).

Each motion is a problem of the plant's compiled engine (relocate.inversion.
classical_compiled's GammaProblem for a tree, relocate.inversion.servo_compiled's
WeightsProblem for the parallel machine) with its trajectory's data, its own t0, horizon
and grid, built once per objective. ``dp_motions`` runs relocate.integrate.dp_members on
one member at a time, candidate after candidate and for each its motions in order, and
stops a candidate at its first failure: the same members, the same steps and the same f
as the motion-by-motion path (one batched call per motion), in one call.

Step 1 of every motion (its start and end rest configurations, Eq. (19), and for a tree
the decoupling matrix there) runs before, in array code, for all the candidates at once.
"""

from __future__ import annotations

import numba
import numpy as np
from numba.typed import List

from ..integrate import _DP, dp_members
from ..inversion.classical_compiled import GammaProblem, model_data
from ..inversion.normal_form import DECOUPLING_RCOND, decoupling_matrix
from ..inversion.servo_compiled import WeightsProblem, _arguments, compiled_supported
from ..zero_dynamics import batch_margins, servo_batch_margins
from .criterion import DEFAULT_COST, _compiled_applies, step2_reasons

__all__ = ["MotionProblems", "run_motions"]


@numba.njit(cache=True, nogil=True)
def dp_motions(probs, cands, run, cutoff, stop_early, finite_e, f, n_e, t0s, t1s, dt,
               n_grids, rtol, atol, h0, h_max, max_steps, bound, check_start, A_, B_, C_, E_,
               P_, out_i, out_f):  # pragma: no cover - compiled
    """dp_members for candidate c on motion k (the problem probs[k], the member data
    cands[k, c]) where run[c, k], motion after motion for each candidate: out_i[c, k],
    out_f[c, k] as dp_members' rows (left as they are where not integrated). With
    ``stop_early``, a candidate is not integrated on the motions after the first one
    where run[c, k] is False or where it failed (status != 0, or with ``finite_e`` a
    non-finite max e). cutoff[c]: dp_members' cutoff of candidate c on every motion (its
    running max e reaching it stops the candidate: status 5)."""
    C, K = run.shape
    cut = np.full(1, np.inf)
    xrec = np.zeros((1, 0, 2 * n_e))
    oi = np.zeros((1, 3), dtype=np.int64)
    of = np.zeros((1, 2))
    for c in range(C):
        cut[0] = cutoff[c]
        for k in range(K):
            if not run[c, k]:
                if stop_early:
                    break
                continue
            dp_members(probs[k], cands[k, c:c + 1], f, n_e, t0s[k], t1s[k], dt, n_grids[k],
                       rtol, atol, h0, h_max, max_steps, bound, cut, check_start, A_, B_,
                       C_, E_, P_, oi, of, xrec)
            out_i[c, k, :] = oi[0]
            out_f[c, k, :] = of[0]
            if stop_early and (oi[0, 0] != 0 or (finite_e and not np.isfinite(of[0, 1]))):
                break


def run_motions(probs, cands, run, *, f: int, n_e: int, t0s, t1s, grid_dt: float,
                rtol: float, atol: float, max_steps: int, bound: float, h0: float = 1e-4,
                h_max: float = 0.02, check_start: bool = False, stop_early: bool = True,
                finite_e: bool = False, cutoff=None):
    """``dp_motions`` for the problems ``probs`` (K, one per motion, of one class), the
    member data ``cands`` (K, C, ...) and the members to integrate ``run`` (C, K):
    ``(status, t_stop, nsteps, emax, nfev)``, each (C, K) but the total right-hand-side
    calls ``nfev``; status -1 (NaN, 0) where a member was not integrated. ``cutoff``
    (C,): bounded evaluation of each candidate over all its motions (default: none)."""
    t0s, t1s = np.asarray(t0s, float), np.asarray(t1s, float)
    n_grids = np.array([int(round((b - a) / grid_dt)) for a, b in zip(t0s, t1s, strict=True)],
                       dtype=np.int64)
    run = np.ascontiguousarray(run, dtype=np.bool_)
    C, K = run.shape
    out_i = np.zeros((C, K, 3), dtype=np.int64)
    out_i[:, :, 0] = -1
    out_f = np.full((C, K, 2), np.nan)
    cut = np.full(C, np.inf) if cutoff is None else np.ascontiguousarray(cutoff, dtype=float)
    if run.any():
        typed = List()
        for p in probs:
            typed.append(p)
        dp_motions(typed, np.ascontiguousarray(cands, dtype=float), run, cut, bool(stop_early),
                   bool(finite_e), int(f), int(n_e), t0s, t1s, float(grid_dt), n_grids,
                   float(rtol), float(atol), float(h0), float(h_max), int(max_steps),
                   float(bound), bool(check_start), *_DP, out_i, out_f)
    return (out_i[:, :, 0], out_f[:, :, 0], out_i[:, :, 1], out_f[:, :, 1],
            int(out_i[:, :, 2].sum()))


class MotionProblems:
    """The compiled problems of a WorkspaceObjective's motions (its ``kind``, system,
    trajectories and settings), built once, and ``outputs(X, stop_early)``: per motion
    ``(cost, reason, margin)`` each (P, K), as the motion-by-motion path gives them.
    ``applies`` says whether every motion has the compiled engine's data."""

    def __init__(self, objective):
        self.kind = objective.kind
        self.system = objective.system
        self.trajectories = objective.trajectories
        s = dict(objective.settings)
        self.engine = s.pop("engine", "compiled")
        self.frame = getattr(objective, "frame", None)
        self.settings = s
        self.applies = self._applies(objective)
        self._probs = None

    def _applies(self, objective) -> bool:
        if self.engine != "compiled" or np.ndim(self.settings["atol"]) != 0:
            return False
        if self.kind == "gamma":
            return objective.compiled and all(_compiled_applies(self.system, tr)
                                              for tr in self.trajectories)
        from ..inversion.servo_setup import parallel_servo

        self._bases = [parallel_servo(self.system, tr, 0.0, frame=self.frame)
                       for tr in self.trajectories]
        self.n_weights = self._bases[0].output.phi.size
        return all(compiled_supported(b) for b in self._bases)

    def _problems(self):
        """One problem per motion, its t0 and horizon: built on first use for a tree;
        for the weights at every call, since their kernels write each candidate's output
        into the problem's point data (servo_kernels.solve_driven), which two threads
        must not share."""
        if self._probs is None or self.kind != "gamma":
            dt = self.settings["grid_dt"]
            probs, spans = [], []
            for k, tr in enumerate(self.trajectories):
                t0, t1 = tr.t0, tr.horizon
                if self.kind == "gamma":
                    tg = t0 + dt * np.arange(int(round((t1 - t0) / dt)) + 1)
                    t0p, tfp, hnode, coef = tr.pieces()
                    probs.append(GammaProblem(coef, t0p, tfp, hnode,
                                              np.ascontiguousarray(tr(tg)[0]),
                                              np.ascontiguousarray(tr.end_effector(tg)),
                                              model_data(self.system)))
                else:
                    zero = np.zeros((1, self.n_weights))
                    _, geo, path, model, Bin = _arguments(self._bases[k], zero)
                    probs.append(WeightsProblem(geo, path, model, Bin))
                spans.append((t0, t1))
            self._probs = probs, np.array(spans)
        return self._probs

    def _step1(self, X):
        """Step 1 of every motion for all designs X: margin (P, K) and ok (P, K), the
        reason where not ok (P, K)."""
        P, K = X.shape[0], len(self.trajectories)
        margin = np.empty((P, K))
        why = np.full((P, K), "ok", dtype=object)
        for k, tr in enumerate(self.trajectories):
            if self.kind == "gamma":
                outputs = np.stack([tr.rest("start"), tr.rest("end")])
                margin[:, k], _ = batch_margins(self.system, X, outputs)
                q0 = np.zeros((P, self.system.f))
                q0[:, :self.system.n_r] = outputs[0]
                with np.errstate(all="ignore"):
                    rc = 1.0 / np.linalg.cond(decoupling_matrix(self.system, X, q0))
                why[margin[:, k] >= 0, k] = "unstable_zero_dynamics"
                why[~(rc > DECOUPLING_RCOND), k] = "singular_decoupling"
            else:
                margin[:, k], _ = servo_batch_margins(self._bases[k], X)
                why[margin[:, k] >= 0, k] = "unstable_zero_dynamics"
        return margin, why

    def _members(self, X):
        """The member data (K, P, ...) of the designs X."""
        if self.kind == "gamma":
            return np.broadcast_to(X, (len(self.trajectories),) + X.shape)
        return np.stack([_arguments(b, X)[0] for b in self._bases])

    def outputs(self, X, stop_early: bool, cutoff=None):
        """``(cost, reason, margin)`` (P, K) of the designs X (P, ...) on every motion;
        with ``stop_early`` a design is not evaluated after its first failure (NaN,
        ``skipped``): WorkspaceObjective.outputs. ``cutoff`` (P,): a design whose
        running max e on a motion reaches it stops there (``bounded``, that running max
        its cost on that motion)."""
        K = len(self.trajectories)
        margin, why = self._step1(X)
        ok1 = why == "ok"
        run = np.cumprod(ok1, axis=1).astype(bool) if stop_early else ok1
        probs, spans = self._problems()
        s = self.settings
        n_e = self.system.n_e if self.kind == "gamma" else self._bases[0].tree.n_e
        f = X.shape[1] + X.shape[2] if self.kind == "gamma" else self._bases[0]._B.shape[0]
        st, _, _, emax, _ = run_motions(
            probs, self._members(X), run, f=f, n_e=n_e, t0s=spans[:, 0], t1s=spans[:, 1],
            grid_dt=s["grid_dt"], rtol=s["rtol"], atol=s["atol"], max_steps=s["max_steps"],
            bound=s["bound"], check_start=self.kind != "gamma", stop_early=stop_early,
            finite_e=self.kind != "gamma", cutoff=cutoff)
        sing = st == 4  # the weights' right-hand side not defined at rest at t0
        r2 = step2_reasons(sing, np.where(sing, -1, st)).astype(object)
        if self.kind != "gamma":
            r2 = np.where((r2 == "ok") & ~np.isfinite(emax), "diverged", r2)
        reason = np.where(ok1, r2, why)
        cost = np.where(np.isin(reason, ("ok", "bounded")), emax, DEFAULT_COST)
        if stop_early:
            bad = reason != "ok"
            first = np.where(bad.any(axis=1), np.argmax(bad, axis=1), K)
            reached = np.arange(K)[None, :] <= first[:, None]
            cost = np.where(reached, cost, np.nan)
            reason = np.where(reached, reason, "skipped")
            margin = np.where(reached, margin, np.nan)
        return cost, reason, margin
