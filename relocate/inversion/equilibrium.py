"""Rest states of the internal dynamics under gravity: the static equilibrium with the
output held, and the numerical linearization about it (a machine in the vertical
plane).

With the output at rest, y = y0, the internal dynamics Eq. (9) have an equilibrium
where their elastic accelerations vanish,

    qdd_e(q_e; y0) = 0,   q_r = y0 - Gamma q_e  (Eq. (6)),

and the input of Eq. (8) there holds the machine against gravity. Without in-plane
gravity it is q_e = 0 (the closed-form linearization of relocate.inversion.linearization
holds there); with gravity the beams are deflected and the joint coordinates move with
Gamma, so both are found numerically: Newton on the equivalent elastic force balance
g_e(y0 - Gamma q_e, q_e) = 0 with a central-difference Jacobian, and the system matrix
of the zero dynamics as the central-difference Jacobian of x' = [qd_e, qdd_e(q_e, qd_e)]
at (q_e^s, 0). Every function is batched over candidate Gammas (P, m, f_e).
"""

from __future__ import annotations

import numpy as np

from .normal_form import check_gamma, inverse_model

__all__ = ["has_gravity", "static_deflection", "rest_state", "numerical_zero_dynamics",
           "EQUILIBRIUM_TOL", "FD_STEP"]

#: Newton's tolerance on the static equilibrium: largest |dq_e| of the last step, relative
#: to 1 + |q_e| (mass-normalised elastic coordinates)
EQUILIBRIUM_TOL = 1e-13
#: central-difference step on q_e and qd_e (mass-normalised). The truncation error is
#: O((Gamma h)^2): a step of q_e moves q_r by Gamma h, and the inverse model is nonlinear
#: in q_r at the scale of a radian. Measured on the serial presets' geometric Gamma (entries
#: up to 89) against the closed form without gravity: 2e-9 (relative, largest entry) at
#: 1e-8, 6e-6 at 1e-6, no rounding floor down to 1e-10; with gravity the rounding of the
#: O(1) gravity terms is ~ eps / h ~ 2e-8 of them
FD_STEP = 1e-8


def has_gravity(system) -> bool:
    """Whether the model has in-plane gravity (its rest is not q_e = 0)."""
    return bool(np.any(getattr(system, "gravity", np.zeros(2))))


def _batch(system, Gamma, y0):
    G = check_gamma(system, Gamma)
    single = G.ndim == 2
    G = G[None] if single else G
    y0 = np.broadcast_to(np.asarray(y0, float), (G.shape[0], system.n_r))
    return G, y0, single


def _accelerations(system, G, y0, qe, qed):
    """qdd_e (P, n_e) and u (P, m) of Eq. (8), (9) at rest output y0 (P, m)."""
    z = np.zeros_like(y0)
    qedd, u, _, _ = inverse_model(system, G, y0, z, z, qe, qed, check="mask")
    return qedd, u


def _jacobian(system, G, y0, qe, qed, wrt: str, h: float = FD_STEP):
    """d qdd_e / d q_e or d qdd_e / d qd_e (P, n_e, n_e) by central differences, every
    candidate and every perturbation in one call of the inverse model."""
    P, n_e = qe.shape
    E = np.eye(n_e) * h
    base = qe if wrt == "qe" else qed
    X = np.concatenate([base[:, None] + E, base[:, None] - E], axis=1)  # (P, 2 n_e, n_e)
    other = np.repeat((qed if wrt == "qe" else qe)[:, None], 2 * n_e, axis=1)
    Xq, Xqd = (X, other) if wrt == "qe" else (other, X)
    Gr = np.repeat(G, 2 * n_e, axis=0)
    yr = np.repeat(y0, 2 * n_e, axis=0)
    f, _ = _accelerations(system, Gr, yr, Xq.reshape(-1, n_e), Xqd.reshape(-1, n_e))
    f = f.reshape(P, 2, n_e, n_e)
    return ((f[:, 0] - f[:, 1]) / (2 * h)).transpose(0, 2, 1)


def _elastic_forces(system, G, y0, qe):
    """g_e (P, n_e) of Eq. (1) at rest (qd = 0) with q_r = y0 - Gamma q_e: the elastic
    rows of the forces, zero at the static equilibrium (M qdd + k = g + B u at rest, and
    B_e = 0)."""
    q = np.concatenate([y0 - np.einsum("pij,pj->pi", G, qe), qe], axis=1)
    _, _, g = system.dynamics(q, np.zeros_like(q))
    return g[:, system.n_r:]


def _force_jacobian(system, G, y0, qe, h: float = FD_STEP):
    """d g_e / d q_e (P, n_e, n_e) along q_r = y0 - Gamma q_e, by central differences."""
    P, n_e = qe.shape
    E = np.eye(n_e) * h
    X = np.concatenate([qe[:, None] + E, qe[:, None] - E], axis=1).reshape(-1, n_e)
    f = _elastic_forces(system, np.repeat(G, 2 * n_e, axis=0), np.repeat(y0, 2 * n_e, 0),
                        X).reshape(P, 2, n_e, n_e)
    return ((f[:, 0] - f[:, 1]) / (2 * h)).transpose(0, 2, 1)


def static_deflection(system, Gamma, y0, *, tol: float = EQUILIBRIUM_TOL,
                      max_iter: int = 30) -> np.ndarray:
    """The elastic coordinates q_e^s (P, f_e) (or (f_e,) for one Gamma) of the static
    equilibrium with the output held at y0 (m,), where qdd_e = 0 of Eq. (9) at
    yd = ydd = 0, qd_e = 0. Solved as the equivalent force balance of the elastic rows,
    g_e(y0 - Gamma q_e, q_e) = 0 (B_e = 0 and k = 0 at rest; better conditioned than the
    accelerations, which carry the decoupling matrix's inverse), by Newton from q_e = 0
    with a central-difference Jacobian. Zero without gravity.

    Raises
    ------
    ValueError if Newton does not converge (no equilibrium near the undeformed beams:
    the machine too soft for its weight) or the Jacobian is singular.
    """
    G, y, single = _batch(system, Gamma, y0)
    qe = np.zeros((G.shape[0], system.n_e))
    if not has_gravity(system) or system.n_e == 0:
        return qe[0] if single else qe
    for _ in range(max_iter):
        f = _elastic_forces(system, G, y, qe)
        J = _force_jacobian(system, G, y, qe)
        with np.errstate(all="ignore"):
            try:
                step = np.linalg.solve(J, f[..., None])[..., 0]
            except np.linalg.LinAlgError:
                step = np.full_like(qe, np.nan)
        if not np.all(np.isfinite(step)):
            raise ValueError("the static equilibrium under gravity cannot be found: the "
                             "elastic stiffness along this output is singular")
        qe = qe - step
        if np.all(np.abs(step).max(axis=1) <= tol * (1.0 + np.abs(qe).max(axis=1))):
            return qe[0] if single else qe
    raise ValueError(f"the static equilibrium under gravity did not converge in {max_iter} "
                     "Newton steps (the beams too soft for their weight?)")


def rest_state(system, Gamma, y0):
    """The rest state with the output at y0: ``(q (P, f), u (P, m))``, the configuration
    of the static equilibrium (q_r = y0 - Gamma q_e^s, Eq. (6)) and the input of Eq. (8)
    that holds it; unbatched for one Gamma."""
    G, y, single = _batch(system, Gamma, y0)
    qe = static_deflection(system, G, y)
    _, u = _accelerations(system, G, y, qe, np.zeros_like(qe))
    q = np.concatenate([y - np.einsum("pij,pj->pi", G, qe), qe], axis=1)
    return (q[0], u[0]) if single else (q, u)


def numerical_zero_dynamics(system, Gamma, y0) -> np.ndarray:
    """A(p) (P, 2 f_e, 2 f_e) (or one) of the zero dynamics Eq. (18) linearized about the
    static equilibrium with the output at y0: the central-difference Jacobian of
    [qd_e, qdd_e] at (q_e^s, 0) (module docstring)."""
    G, y, single = _batch(system, Gamma, y0)
    qe = static_deflection(system, G, y)
    zero = np.zeros_like(qe)
    n_e = system.n_e
    A = np.zeros((G.shape[0], 2 * n_e, 2 * n_e))
    A[:, :n_e, n_e:] = np.eye(n_e)
    A[:, n_e:, :n_e] = _jacobian(system, G, y, qe, zero, "qe")
    A[:, n_e:, n_e:] = _jacobian(system, G, y, qe, zero, "qed")
    return A[0] if single else A
