"""Input-output normal form for the linearly combined output y = q_r + Gamma q_e.

With ``q_r = y - Gamma q_e`` the generalized accelerations are
``qdd = T_y ydd + T_e qdd_e`` with ``T_y = [I; 0]`` and ``T_e = [-Gamma; I]``; inserting
that into Eq. (1) gives f linear equations for the f unknowns ``[qdd_e, u]``:

    [M T_e, -B] [qdd_e; u] = g - k - M T_y ydd.

Their lower block (the elastic rows, B_e = 0) is the internal dynamics of Eq. (9),

    (M_ee - M_re^T Gamma) qdd_e = g_e - k_e - M_re^T ydd,

and their upper block then gives the input u_d of Eq. (8). Solving the coupled system
at once is algebraically the same as Eq. (7)-(9), works for any input matrix B, and is
regular exactly when the decoupling matrix H M^-1 B of Eq. (4) is (M being regular).

Every function is batched: states on a leading axis, and Gamma either one matrix (m, f_e)
shared by the batch or one per batch entry (B, m, f_e).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "SingularDecouplingError",
    "check_gamma",
    "output_jacobian",
    "decoupling_matrix",
    "inverse_model",
    "coordinates_from_output",
    "decoupling_rcond",
    "crosses_singular_decoupling",
    "DECOUPLING_RCOND",
]

#: reciprocal condition number below which the decoupling matrix counts as singular
DECOUPLING_RCOND = 1e-12


class SingularDecouplingError(ValueError):
    """The decoupling matrix H M^-1 B of Eq. (4) is singular for this output: the system
    has no vector relative degree {2, ..., 2} and Eq. (7)-(9) do not apply."""


def check_gamma(system, Gamma) -> np.ndarray:
    """Gamma as a float array of shape (m, f_e) or (P, m, f_e), or a ValueError that names
    the expected shape."""
    G = np.asarray(Gamma, dtype=float)
    want = (system.n_r, system.n_e)
    if G.ndim not in (2, 3) or G.shape[-2:] != want:
        raise ValueError(
            f"Gamma has shape {G.shape}; this system needs {want} (one row per output = rigid "
            f"coordinate, one column per elastic coordinate), or (P, {want[0]}, {want[1]})")
    if not np.all(np.isfinite(G)):
        raise ValueError("Gamma has non-finite entries")
    return G


def _gamma_batch(G, nB):
    return np.broadcast_to(G, (nB,) + G.shape[-2:]) if G.ndim == 2 else G


def coordinates_from_output(Gamma, y, yd, qe, qed):
    """q and qd from the output and the elastic states: q_r = y - Gamma q_e (Eq. (6))."""
    G = np.asarray(Gamma, float)
    if G.ndim == 2:
        qr = y - qe @ G.T
        qrd = yd - qed @ G.T
    else:
        qr = y - np.einsum("bij,bj->bi", G, qe)
        qrd = yd - np.einsum("bij,bj->bi", G, qed)
    return np.concatenate([qr, qe], axis=-1), np.concatenate([qrd, qed], axis=-1)


def output_jacobian(system, Gamma) -> np.ndarray:
    """H = [I, Gamma] (m x f, or batched) of y = q_r + Gamma q_e."""
    G = check_gamma(system, Gamma)
    eye = np.broadcast_to(np.eye(system.n_r), G.shape[:-1] + (system.n_r,))
    return np.concatenate([eye, G], axis=-1)


def _input_matrix(system, q):
    try:
        B = system.input_matrix(q)
    except TypeError:
        B = system.input_matrix()
    return np.broadcast_to(B, (q.shape[0],) + B.shape[-2:]) if B.ndim == 2 else B


def decoupling_matrix(system, Gamma, q) -> np.ndarray:
    """The decoupling matrix H M^-1 B of Eq. (4) at states q (B, f) -> (B, m, m)."""
    q = np.atleast_2d(np.asarray(q, float))
    H = _gamma_batch(output_jacobian(system, Gamma), q.shape[0])
    M = system.mass_matrix(q)
    B = _input_matrix(system, q)
    return H @ np.linalg.solve(M, B)


def inverse_model(system, Gamma, y, yd, ydd, qe, qed, *, check: str = "raise"):
    """The inverse model of Eq. (8)-(9) at a batch of states.

    Parameters
    ----------
    system : the multibody model (FlexibleMultibodySystem or a model with its interface)
    Gamma : (m, f_e) or (B, m, f_e)
    y, yd, ydd : desired output and derivatives, (B, m)
    qe, qed : elastic coordinates and velocities, (B, f_e)
    check : ``raise`` raises SingularDecouplingError where the system [M T_e, -B] is
        singular; ``mask`` returns NaN rows there instead (for swarms)

    Returns
    -------
    qedd : (B, f_e) elastic accelerations of the internal dynamics, Eq. (9)
    u : (B, m) the input u_d of Eq. (8)
    q, qd : (B, f) the generalized coordinates and velocities
    """
    G = np.asarray(Gamma, float)
    y, yd, ydd, qe, qed = (np.atleast_2d(np.asarray(a, float)) for a in (y, yd, ydd, qe, qed))
    nB = qe.shape[0]
    n_r, n_e = system.n_r, system.n_e
    q, qd = coordinates_from_output(G, y, yd, qe, qed)
    M, k, g = system.dynamics(q, qd)
    B = _input_matrix(system, q)
    Gb = _gamma_batch(G, nB)
    N = np.empty((nB, system.f, system.f))
    # M T_e = M[:, :, e] - M[:, :, r] Gamma
    N[:, :, :n_e] = M[:, :, n_r:] - M[:, :, :n_r] @ Gb
    N[:, :, n_e:] = -B
    rhs = g - k - np.einsum("bij,bj->bi", M[:, :, :n_r], ydd)
    if check == "raise":
        rc = 1.0 / np.linalg.cond(N)
        if np.any(~(rc > DECOUPLING_RCOND)):
            i = int(np.argmin(np.nan_to_num(rc, nan=0.0)))
            raise SingularDecouplingError(
                f"the decoupling matrix H M^-1 B (Eq. (4)) is singular for this output "
                f"(reciprocal condition {rc[i]:.3g} at q = {np.array2string(q[i], precision=4)})")
        sol = np.linalg.solve(N, rhs[..., None])[..., 0]
    else:
        sol = np.full((nB, system.f), np.nan)
        try:
            sol = np.linalg.solve(N, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            for i in range(nB):  # rare: locate the singular members only
                try:
                    sol[i] = np.linalg.solve(N[i], rhs[i])
                except np.linalg.LinAlgError:
                    pass
    return sol[:, :n_e], sol[:, n_e:], q, qd


def decoupling_rcond(system, Gamma, trajectory, t, qe) -> np.ndarray:
    """sigma_min / sigma_max of the decoupling matrix H M^-1 B (Eq. (4)) along a solution
    (T,); 0 where it is singular."""
    y, yd, _ = trajectory(t)
    q, _ = coordinates_from_output(Gamma, y, yd, qe, np.zeros_like(qe))
    s = np.linalg.svd(decoupling_matrix(system, Gamma, q), compute_uv=False)
    return s[:, -1] / s[:, 0]


def crosses_singular_decoupling(system, G, trajectory, t, qe) -> bool:
    """Whether det(H M^-1 B) changes sign along the states (t, q_e) relative to rest."""
    y, yd, _ = trajectory(t)
    q, _ = coordinates_from_output(G, y, yd, qe, np.zeros_like(qe))
    d = np.linalg.det(decoupling_matrix(system, G, q))
    q0, _ = coordinates_from_output(G, y[:1], yd[:1], 0 * qe[:1], 0 * qe[:1])
    d0 = np.linalg.det(decoupling_matrix(system, G, q0))[0]
    return bool(np.any(d * d0 <= 0.0))
