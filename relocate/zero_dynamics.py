"""Zero dynamics for the criterion's step 1 (paper Eq. (19)): eigenvalues of the
linearized zero dynamics (relocate.inversion.linearization) at rest configurations, their
largest real part (the margin) and the verdict minimum phase / non-minimum phase /
marginal, for one output or a batch of candidates; the same for the linearly combined
output of the normal form (Gamma) and for the servo-constraint output (weights w of
Eq. (57)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .inversion.linearization import (
    MARGINAL_TOL,
    rest_configurations,
    servo_zero_dynamics_matrix,
    zero_dynamics_matrix,
)
from .inversion.normal_form import check_gamma

__all__ = [
    "ZeroDynamics",
    "analyze",
    "batch_margins",
    "servo_batch_margins",
    "servo_zero_dynamics",
    "verdict_of",
    "minimum_phase_scale",
    "MARGINAL_TOL",
]


def verdict_of(max_real, scale) -> np.ndarray:
    """``minimum_phase`` (all Re < 0), ``non_minimum_phase`` (some Re > 0) or
    ``marginal`` (largest Re within MARGINAL_TOL of zero), elementwise."""
    max_real, scale = np.asarray(max_real), np.asarray(scale)
    tol = MARGINAL_TOL * (1.0 + scale)
    return np.where(max_real < -tol, "minimum_phase",
                    np.where(max_real > tol, "non_minimum_phase", "marginal"))


@dataclass
class ZeroDynamics:
    """Eigenvalues of the linearized zero dynamics at one or more rest configurations.

    ``eigenvalues`` (n_conf, 2 f_e) complex (1/s); ``margin`` the largest real part over
    all configurations; ``verdict`` one of ``minimum_phase``, ``non_minimum_phase``,
    ``marginal``."""

    eigenvalues: np.ndarray
    margin: float
    verdict: str
    configurations: np.ndarray = field(repr=False)

    def to_dict(self) -> dict:
        """JSON-able summary (eigenvalues as [re, im] pairs)."""
        return {
            "verdict": self.verdict,
            "margin": float(self.margin),
            "eigenvalues": [[[float(z.real), float(z.imag)] for z in row]
                            for row in self.eigenvalues],
            "configurations": self.configurations.tolist(),
        }


def _eigenvalues(matrices) -> np.ndarray:
    """Eigenvalues (P, n_conf, n) of the zero-dynamics matrices, one (P, n, n) stack per
    rest configuration. A candidate whose matrix is not finite (a decoupling matrix
    singular to the last bit, which the matrix divides by) gets NaN eigenvalues: its
    margin is NaN, never < 0, so step 1 does not pass it, and the criterion names the
    singular decoupling."""
    out = []
    for A in matrices:
        finite = np.all(np.isfinite(A), axis=(1, 2))
        ev = np.full(A.shape[:2], np.nan, dtype=complex)
        if finite.any():
            ev[finite] = np.linalg.eigvals(A[finite])
        out.append(ev)
    return np.stack(out, axis=1)


def _summary(ev: np.ndarray, outputs) -> ZeroDynamics:
    """ZeroDynamics of one candidate's eigenvalues (n_conf, n): sorted by decreasing real
    part, the margin and the verdict."""
    ev = np.array([row[np.argsort(-row.real)] for row in ev])
    margin = float(ev.real.max())
    return ZeroDynamics(ev, margin, str(verdict_of(margin, float(np.abs(ev).max()))),
                        np.atleast_2d(np.asarray(outputs, float)))


def batch_margins(system, Gammas, outputs) -> tuple[np.ndarray, np.ndarray]:
    """Largest real part of the zero-dynamics eigenvalues per candidate (P,) over all rest
    outputs, and the eigenvalues (P, n_conf, 2 f_e): step 1 of the criterion, Eq. (19),
    batched."""
    G = check_gamma(system, Gammas)
    G = G[None] if G.ndim == 2 else G
    outputs = np.atleast_2d(np.asarray(outputs, float))
    ev = _eigenvalues(zero_dynamics_matrix(system, G, y0) for y0 in outputs)
    return ev.real.max(axis=(1, 2)), ev


def analyze(system, Gamma, outputs) -> ZeroDynamics:
    """Zero-dynamics eigenvalues and verdict for one Gamma at the rest outputs ``outputs``
    (n_conf, m): typically the trajectory's start and end configurations (optionally also
    frozen configurations along the path, taken as rest points)."""
    G = check_gamma(system, Gamma)
    if G.ndim != 2:
        raise ValueError("analyze takes one Gamma; use batch_margins for batches")
    return _summary(batch_margins(system, G, outputs)[1][0], outputs)


def servo_batch_margins(inv, weights, outputs=None):
    """Step 1 of the criterion (Eq. (19)) for a swarm of weight vectors of the
    servo-constraint output Eq. (57): the largest real part of the zero-dynamics
    eigenvalues per candidate (P,) over the rest configurations with the output at
    ``outputs`` (n_conf, m; default: the trajectory's start and end), and the eigenvalues
    (P, n_conf, 2 n_i)."""
    W = np.atleast_2d(np.asarray(weights, float))
    if outputs is None:
        outputs = [inv.trajectory.rest("start"), inv.trajectory.rest("end")]
    qs = rest_configurations(inv, outputs)
    ev = _eigenvalues(servo_zero_dynamics_matrix(inv, W, q) for q in qs)
    return ev.real.max(axis=(1, 2)), ev


def servo_zero_dynamics(inv, weights=None, outputs=None) -> ZeroDynamics:
    """Eigenvalues of the linearized zero dynamics of the servo-constraint problem with
    the output of Eq. (57) for one weight vector (default: the inverse model's), at the
    rest configurations with the output at ``outputs`` (default: the trajectory's start
    and end), and the verdict of Eq. (19).

    Returns
    -------
    ZeroDynamics: ``eigenvalues`` (n_conf, 2 n_i) sorted by decreasing real part,
    ``margin`` (largest real part, 1/s), ``verdict`` (``minimum_phase`` /
    ``non_minimum_phase`` / ``marginal``), ``configurations`` (the rest outputs).
    """
    w = inv.weights if weights is None else np.asarray(weights, float)
    if outputs is None:
        outputs = [inv.trajectory.rest("start"), inv.trajectory.rest("end")]
    outputs = np.atleast_2d(np.asarray(outputs, float))
    return _summary(servo_batch_margins(inv, np.atleast_2d(w), outputs)[1][0], outputs)


def minimum_phase_scale(system, Gamma, outputs, *, grid: int = 41,
                        tol: float = 1e-6) -> dict:
    """Where along the family y = q_r + s Gamma q_e, s in [0, 1], the zero dynamics
    (Eq. (19), at the rest outputs ``outputs``) turn non-minimum phase: the largest real
    part of their eigenvalues on a grid of ``grid`` scales in one batch, then bisection of
    its sign change to ``tol``. For the geometric Gamma of a flexible link this is the
    classic boundary of output redefinition (s = 0 the collocated output, s = 1 the
    linearized tip).

    Returns
    -------
    dict ``scale``: the smallest s with largest Re >= 0 (None if every s <= 1 is minimum
    phase), ``bracket`` [s_below, s_above] of width <= tol, ``margins`` the largest real
    parts (1/s) at the bracket's ends, ``grid`` the scales and their margins.
    """
    G = check_gamma(system, Gamma)
    s = np.linspace(0.0, 1.0, grid)
    margin = batch_margins(system, s[:, None, None] * G[None], outputs)[0]
    out = {"grid": {"scale": s.tolist(), "margin": margin.tolist()}}
    bad = np.flatnonzero(margin >= 0)
    if bad.size == 0:
        return {**out, "scale": None, "bracket": None, "margins": None}
    k = int(bad[0])
    if k == 0:
        return {**out, "scale": 0.0, "bracket": [0.0, 0.0],
                "margins": [float(margin[0])] * 2}
    lo, hi, m_lo, m_hi = float(s[k - 1]), float(s[k]), float(margin[k - 1]), float(margin[k])
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        m = float(batch_margins(system, mid * G, outputs)[0][0])
        lo, m_lo, hi, m_hi = (mid, m, hi, m_hi) if m < 0 else (lo, m_lo, mid, m)
    return {**out, "scale": hi, "bracket": [lo, hi], "margins": [m_lo, m_hi]}
