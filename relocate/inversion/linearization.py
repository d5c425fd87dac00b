"""Linearization of the zero dynamics about a rest configuration: the system matrix
A(p) of paper Eq. (18) linearized, for the linearly combined output of the normal form
(Eq. (6)-(9)) and for the servo-constraint problem (Eq. (35), (54)). The stable
inversions split their boundary conditions by these matrices' eigenspaces; the verdict
and margin of the criterion's step 1 (Eq. (19)) sit a layer above, in
relocate.zero_dynamics.

For the linearly combined output the zero dynamics are the internal dynamics (Eq. (9))
with the output held constant, y = y0. At a rest configuration q0 = [y0, 0] (q_e = 0 is
an equilibrium in the horizontal plane) their linearization is exact in closed form: the
velocity-quadratic terms k vanish to first order, M(q) qdd vanishes with qdd, and
g = -K q - D qd is linear. With the normal-form matrix N = [M T_e, -B] at q0,

    N [dqdd_e; du] = -K T_e dq_e - D T_e dqd_e,

so the elastic rows of N^-1 give A(p) = [[0, I], [A_21, A_22]] (Eq. (18) linearized).

In the vertical plane (in-plane gravity) the rest is the static equilibrium with the
beams deflected, and M(q) qdd and the gravity forces' dependence on q enter the
linearization: there A(p) is the numerical Jacobian about that deflected state
(relocate.inversion.equilibrium).
"""

from __future__ import annotations

import numpy as np

from ..outputs.weighted import WeightedOutput
from .equilibrium import has_gravity, numerical_zero_dynamics
from .normal_form import _input_matrix, check_gamma
from .servo import ServoConstraintInversion, projections

__all__ = ["zero_dynamics_matrix", "servo_zero_dynamics_matrix", "rest_configurations",
           "MARGINAL_TOL"]

#: a largest real part within this tolerance (relative to the spectral radius, plus an
#: absolute 1e-9 1/s) counts as "marginal": no dichotomy of the eigenvalues
MARGINAL_TOL = 1e-9


def zero_dynamics_matrix(system, Gamma, y0) -> np.ndarray:
    """A(p) of the zero dynamics Eq. (18) of the output Eq. (17), linearized at the rest
    configuration with output y0.

    Parameters
    ----------
    system : FlexibleMultibodySystem (constant K and D)
    Gamma : (m, f_e) or a batch (P, m, f_e)
    y0 : (m,) output at rest

    Returns
    -------
    A : (2 f_e, 2 f_e) or (P, 2 f_e, 2 f_e): in closed form about q_e = 0 without in-plane
    gravity; with it, numerically about the static equilibrium with the beams deflected
    (relocate.inversion.equilibrium.numerical_zero_dynamics)
    """
    G = check_gamma(system, Gamma)
    if has_gravity(system):
        return numerical_zero_dynamics(system, G, y0)
    single = G.ndim == 2
    Gb = G[None] if single else G
    P = Gb.shape[0]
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


def servo_zero_dynamics_matrix(inv: ServoConstraintInversion, weights, q_rest) -> np.ndarray:
    """System matrix A(w) of the linearized zero dynamics of the servo-constraint problem
    with the weighted output Eq. (57), for step 1 (Eq. (19)), at a rest configuration
    q_rest (f,) (q_e = 0, consistent), in x = [q_e, qd_e].

    With y_d constant, Eq. (35) linearized about the rest equilibrium is exactly
    M0 dqdd + D dqd + K dq = Theta0 d[u; lambda], Xi0(w) dq = 0 (k is quadratic in qd;
    g = -K q - D qd; u = lambda = 0 and qdd = 0 at rest, no in-plane gravity). With
    dq = T dq_e, T = [-Xi_d^-1 Xi_e; I] (the null space of Xi0 in q_e coordinates, as in
    Eq. (54)), and J_l^T Theta0 = 0 (Eq. (41b)):

        (J_l^T M0 T) dqdd_e + (J_l^T D T) dqd_e + (J_l^T K T) dq_e = 0.

    Parameters
    ----------
    inv : the inverse model (its output's weights are replaced by ``weights``)
    weights : (n_w,) or a batch (P, n_w)
    q_rest : consistent rest configuration with q_e = 0

    Returns
    -------
    A : (2 n_i, 2 n_i) or (P, 2 n_i, 2 n_i)
    """
    W = np.asarray(weights, float)
    single = W.ndim <= 1
    out = inv.output
    W = np.atleast_2d(np.broadcast_to(W, W.shape[:-1] + out.phi.shape) if W.ndim else
                      np.broadcast_to(W, out.phi.shape))
    P = W.shape[0]
    tree = inv.tree
    q0 = np.atleast_2d(np.asarray(q_rest, float))
    if np.any(np.abs(q0[0, inv.internal]) > 0):
        raise ValueError("the rest configuration must have q_e = 0 (the equilibrium)")
    if np.any(tree.gravity):
        raise ValueError("the closed-form linearization assumes no in-plane gravity")
    z = np.zeros_like(q0)
    ck = inv.system.constraints(q0, z)
    M0 = tree.mass_matrix(q0)[0]
    K, D = tree.stiffness, tree.damping
    if hasattr(out, "rest_jacobian"):  # y = r_ee(q_r, W q_e) (relocate.outputs.scaled)
        Hy = out.rest_jacobian(tree, q0, W)
        Xi = np.concatenate([Hy, np.repeat(ck.C, P, axis=0)], axis=1)  # (P, n, f)
    else:
        rigid = WeightedOutput(out.body, out.x, out.phi, np.zeros_like(out.phi), out.e_slice)
        base = rigid.evaluate(tree, q0, z)  # c = 0: the elastic columns are added below
        _, th, *_ = tree.frame(q0, z, out.body)
        n2 = np.array([-np.sin(th[0]), np.cos(th[0])])  # A(theta) [0, 1]
        Xi = np.repeat(np.concatenate([base.H, ck.C], axis=1), P, axis=0)  # (P, n, f)
        e_cols = np.arange(tree.f)[out.e_slice]
        Xi[:, :2, e_cols] += n2[None, :, None] * out.coefficients(W)[:, None, :]
    Th = np.concatenate([tree.input_matrix(), ck.C[0].T], axis=1)
    J_l = projections(Xi[:1], Th[None]).J_l[0]  # Theta does not depend on w
    dr, it = inv.driven, inv.internal
    T = np.zeros((P, tree.f, len(it)))
    T[:, it, np.arange(len(it))] = 1.0
    T[:, dr, :] = -np.linalg.solve(Xi[:, :, dr], Xi[:, :, it])
    Mz = J_l.T @ M0 @ T
    Kz = J_l.T @ K @ T
    Dz = J_l.T @ D @ T
    n_i = len(it)
    A = np.zeros((P, 2 * n_i, 2 * n_i))
    A[:, :n_i, n_i:] = np.eye(n_i)
    A[:, n_i:, :n_i] = -np.linalg.solve(Mz, Kz)
    A[:, n_i:, n_i:] = -np.linalg.solve(Mz, Dz)
    return A[0] if single else A


def rest_configurations(inv: ServoConstraintInversion, outputs) -> np.ndarray:
    """Consistent rest configurations q (n_conf, f) with q_e = 0 and the output held at
    the points ``outputs`` (n_conf, m) (Newton on xi = 0 as in Eq. (54))."""
    outputs = np.atleast_2d(np.asarray(outputs, float))
    n = len(outputs)
    z = np.zeros_like(outputs)
    q, _ = inv.solve_driven(np.zeros((n, inv.n_i)), np.zeros((n, inv.n_i)), np.zeros(n),
                            target=(outputs, z, z))
    return q
