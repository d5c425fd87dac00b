"""Linearized zero dynamics of the linearly combined output (paper Eq. (18), (19)).

The zero dynamics are the internal dynamics (Eq. (9)) with the output held constant,
y = y0. At a rest configuration q0 = [y0, 0] (q_e = 0 is an equilibrium in the
horizontal plane) their linearization is exact in closed form: the velocity-quadratic
terms k vanish to first order, M(q) qdd vanishes with qdd, and g = -K q - D qd is linear.
With the normal-form matrix N = [M T_e, -B] at q0,

    N [dqdd_e; du] = -K T_e dq_e - D T_e dqd_e,

so the elastic rows of N^-1 give A(p) = [[0, I], [A_21, A_22]] (Eq. (18) linearized).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .inversion.normal_form import _input_matrix, check_gamma

__all__ = [
    "zero_dynamics_matrix",
    "ZeroDynamics",
    "analyze",
    "batch_margins",
    "verdict_of",
    "MARGINAL_TOL",
]

#: a largest real part within this tolerance (relative to the spectral radius, plus an
#: absolute 1e-9 1/s) counts as "marginal"
MARGINAL_TOL = 1e-9


def zero_dynamics_matrix(system, Gamma, y0) -> np.ndarray:
    """A(p) of the zero dynamics at the rest configuration with output y0.

    Parameters
    ----------
    system : FlexibleMultibodySystem (constant K and D, no in-plane gravity)
    Gamma : (m, f_e) or a batch (P, m, f_e)
    y0 : (m,) output at rest

    Returns
    -------
    A : (2 f_e, 2 f_e) or (P, 2 f_e, 2 f_e)
    """
    G = check_gamma(system, Gamma)
    single = G.ndim == 2
    Gb = G[None] if single else G
    P = Gb.shape[0]
    if np.any(getattr(system, "gravity", np.zeros(2))):
        raise ValueError("zero_dynamics_matrix: the closed-form linearization assumes no "
                         "in-plane gravity (q_e = 0 must be an equilibrium)")
    n_r, n_e, f = system.n_r, system.n_e, system.f
    q0 = np.zeros((1, f))
    q0[0, :n_r] = np.asarray(y0, float)
    M = system.mass_matrix(q0)[0]
    B = _input_matrix(system, q0)[0]
    K, D = system.stiffness, system.damping
    Te = np.zeros((P, f, n_e))
    Te[:, :n_r] = -Gb
    Te[:, n_r:] = np.eye(n_e)
    N = np.empty((P, f, f))
    N[:, :, :n_e] = M @ Te
    N[:, :, n_e:] = -B
    rhs = np.concatenate([-(K @ Te), -(D @ Te)], axis=2)  # (P, f, 2 n_e)
    X = np.linalg.solve(N, rhs)[:, :n_e]
    A = np.zeros((P, 2 * n_e, 2 * n_e))
    A[:, :n_e, n_e:] = np.eye(n_e)
    A[:, n_e:] = X
    return A[0] if single else A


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


def analyze(system, Gamma, outputs) -> ZeroDynamics:
    """Zero-dynamics eigenvalues and verdict for one Gamma at the rest outputs ``outputs``
    (n_conf, m): typically the trajectory's start and end configurations (optionally also
    frozen configurations along the path, taken as rest points)."""
    outputs = np.atleast_2d(np.asarray(outputs, float))
    G = check_gamma(system, Gamma)
    if G.ndim != 2:
        raise ValueError("analyze takes one Gamma; use zero_dynamics_matrix for batches")
    ev = np.array([np.linalg.eigvals(zero_dynamics_matrix(system, G, y0)) for y0 in outputs])
    ev = np.array([row[np.argsort(-row.real)] for row in ev])
    margin = float(ev.real.max())
    scale = float(np.abs(ev).max())
    return ZeroDynamics(ev, margin, str(verdict_of(margin, scale)), outputs)


def batch_margins(system, Gammas, outputs) -> tuple[np.ndarray, np.ndarray]:
    """Largest real part of the zero-dynamics eigenvalues per candidate (P,) over all rest
    outputs, and the eigenvalues (P, n_conf, 2 f_e): step 1 of the criterion, batched."""
    G = check_gamma(system, Gammas)
    G = G[None] if G.ndim == 2 else G
    outputs = np.atleast_2d(np.asarray(outputs, float))
    ev = np.stack([np.linalg.eigvals(zero_dynamics_matrix(system, G, y0)) for y0 in outputs],
                  axis=1)
    return ev.real.max(axis=(1, 2)), ev

