"""Beam finite elements (relocate.model.beam) against Euler-Bernoulli beam theory."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq

from relocate.model import ArmFE, ElasticPart, RigidPart, beam_element_matrices, hermite

# A bare steel strip: the serial manipulator's e1 (REFERENCE.md sec. 1).
E, RHO = 2.1e11, 7850.0
L, T, H = 0.209, 0.9e-3, 0.0762

#: Element count at which the first three clamped-free frequencies are within 0.1 %.
ELEMENTS_FOR_0P1_PERCENT = 8


def clamped_free_beta_l(n: int) -> np.ndarray:
    """The first ``n`` roots of 1 + cos(x) cosh(x) = 0 (clamped-free Euler-Bernoulli)."""
    return np.array([brentq(lambda x: 1.0 + np.cos(x) * np.cosh(x),
                            (k - 0.5) * np.pi - 1.0, (k - 0.5) * np.pi + 1.0)
                     for k in range(1, n + 1)])


def bending_frequencies(elements: int) -> np.ndarray:
    """Circular frequencies (rad/s) of the bending DOFs of the bare clamped-free strip,
    lowest first.

    Solved as M x = mu K x with mu = 1 / w^2: the lowest frequencies are then the
    largest eigenvalues, resolved to rounding relative to themselves. Solving K x = w^2 M x
    resolves them only to eps * w_max^2 / w_1^2 (3e8 at 32 elements): measured, the
    first frequency's error at 32 elements came out 6.9e-9 that way against 8.2e-9, which
    broke the convergence order."""
    fe = ArmFE([ElasticPart(0.0, L, E, RHO, T, H, elements)])
    bend = np.ones(fe.n_dof, dtype=bool)
    bend[0::3] = False  # drop the axial DOFs u
    mu = scipy.linalg.eigh(fe.M[np.ix_(bend, bend)], fe.K[np.ix_(bend, bend)],
                           eigvals_only=True)
    return 1.0 / np.sqrt(mu[::-1])


def analytic_frequencies(n: int) -> np.ndarray:
    part = ElasticPart(0.0, L, E, RHO, T, H)
    return clamped_free_beta_l(n) ** 2 * np.sqrt(E * part.second_moment
                                                  / (RHO * part.area * L**4))


def test_beta_l_roots_match_textbook_values():
    np.testing.assert_allclose(clamped_free_beta_l(3), [1.8751, 4.6941, 7.8548], atol=5e-5)


@pytest.mark.parametrize("elements", [ELEMENTS_FOR_0P1_PERCENT, 16])
def test_first_three_clamped_free_frequencies_within_0p1_percent(elements):
    rel = bending_frequencies(elements)[:3] / analytic_frequencies(3) - 1.0
    assert np.all(np.abs(rel) < 1e-3), rel


def test_clamped_free_frequencies_converge_from_above_at_fourth_order():
    counts = [2, 4, 8, 16, 32]
    exact = analytic_frequencies(3)
    errs = np.array([bending_frequencies(n)[:3] / exact - 1.0 for n in counts])
    # consistent-mass Hermite elements are a Ritz method: upper bounds, monotone in n
    assert np.all(errs > 0)
    assert np.all(np.diff(errs, axis=0) < 0)
    # eigenvalue error O(h^4): halving h divides the error by ~16 once resolved
    order = np.log2(errs[-2] / errs[-1])
    np.testing.assert_allclose(order, 4.0, atol=0.15)


def _tip_load(fe: ArmFE, force: float) -> np.ndarray:
    """Independent-DOF load vector of a transverse tip force on ``fe``."""
    n_nodes = len(fe.nodes)
    f_nodes = np.zeros(3 * n_nodes)
    f_nodes[3 * (n_nodes - 1) + 1] = force
    return fe.T.T @ f_nodes  # virtual work: f_indep = T^T f_nodes


@pytest.mark.parametrize("elements", [1, 4, 16])
def test_static_tip_deflection_equals_fl3_over_3ei(elements):
    fe = ArmFE([ElasticPart(0.0, L, E, RHO, T, H, elements)])
    F = 0.7
    u = np.linalg.solve(fe.K, _tip_load(fe, F))
    _, v, psi = fe.interpolate([L], u[:, None])
    I = fe.parts[0].second_moment
    np.testing.assert_allclose(v[0, 0], F * L**3 / (3 * E * I), rtol=1e-3)
    np.testing.assert_allclose(psi[0, 0], F * L**2 / (2 * E * I), rtol=1e-3)


def test_static_deflection_with_rigid_parts():
    """Clamp, rigid hub (length a), elastic beam (L), rigid end (length c); a tip force F at
    the far end of the rigid end loads the beam with shear F and moment F c."""
    a, c, F = 0.0635, 0.0785, 0.3
    fe = ArmFE([RigidPart(0.0, a, 0.5, 3e-4),
                ElasticPart(a, a + L, E, RHO, T, H, 8),
                RigidPart(a + L, a + L + c, 1.0, 5e-4)])
    u = np.linalg.solve(fe.K, _tip_load(fe, F))
    EI = E * fe.parts[1].second_moment
    v_e = F * L**3 / (3 * EI) + F * c * L**2 / (2 * EI)
    psi_e = F * L**2 / (2 * EI) + F * c * L / EI
    _, v, psi = fe.interpolate([a, a + L, a + L + c], u[:, None])
    np.testing.assert_allclose(v[:, 0], [0.0, v_e, v_e + c * psi_e], rtol=1e-3, atol=1e-15)
    np.testing.assert_allclose(psi[:, 0], [0.0, psi_e, psi_e], rtol=1e-3, atol=1e-15)


def test_static_deflection_of_elastic_rigid_elastic_arm():
    """Two beams joined by a rigid block (the parallel manipulator's long arm), tip force F
    at the far end Lt: by the unit-load method v = int F (Lt - x)^2 / EI dx and
    psi = int F (Lt - x) / EI dx over the elastic parts only."""
    F = 0.2
    parts = [RigidPart(0.0, 0.06, 0.3, 1.5e-4),
             ElasticPart(0.06, 0.46, E, RHO, 2e-3, 0.08, 10),
             RigidPart(0.46, 0.621, 0.6, 1.5e-3),
             ElasticPart(0.621, 1.021, E, RHO, 2e-3, 0.08, 10),
             RigidPart(1.021, 1.081, 0.3, 1.5e-4)]
    fe = ArmFE(parts)
    u = np.linalg.solve(fe.K, _tip_load(fe, F))
    Lt = 1.081
    v_exact = psi_exact = 0.0
    for p in parts:
        if isinstance(p, ElasticPart):
            EI = p.E * p.second_moment
            a, b = Lt - p.end, Lt - p.start
            v_exact += F * (b**3 - a**3) / (3 * EI)
            psi_exact += F * (b**2 - a**2) / (2 * EI)
    _, v, psi = fe.interpolate([Lt], u[:, None])
    np.testing.assert_allclose(v[0, 0], v_exact, rtol=1e-3)
    np.testing.assert_allclose(psi[0, 0], psi_exact, rtol=1e-3)


def test_hermite_nodal_values_and_derivative():
    Le = 0.03
    N, dN = hermite(np.array([0.0, 1.0]), Le)
    np.testing.assert_allclose(N, [[1, 0, 0, 0], [0, 0, 1, 0]], atol=1e-15)
    np.testing.assert_allclose(dN, [[0, 1, 0, 0], [0, 0, 0, 1]], atol=1e-15)
    xi = np.linspace(0.05, 0.95, 7)
    h = 1e-6
    Np, _ = hermite(xi + h, Le)
    Nm, _ = hermite(xi - h, Le)
    _, dN = hermite(xi, Le)
    np.testing.assert_allclose((Np - Nm) / (2 * h * Le), dN, rtol=1e-7, atol=1e-9)


def test_element_matrices_rigid_modes_and_mass():
    Le, A, I = 0.05, T * H, H * T**3 / 12
    M, K = beam_element_matrices(Le, E, A, I, RHO)
    m = RHO * A * Le
    np.testing.assert_allclose(M, M.T)
    np.testing.assert_allclose(K, K.T)
    axial = np.array([1.0, 0, 0, 1, 0, 0])
    transverse = np.array([0, 1.0, 0, 0, 1, 0])
    rotation = np.array([0, 0, 1.0, 0, Le, 1])  # small rotation about node 1
    for r in (axial, transverse, rotation):
        np.testing.assert_allclose(K @ r, 0.0, atol=1e-9 * np.abs(K).max())
    np.testing.assert_allclose(axial @ M @ axial, m)
    np.testing.assert_allclose(transverse @ M @ transverse, m)
    np.testing.assert_allclose(rotation @ M @ rotation, m * Le**2 / 3)  # no rotary inertia


def test_mass_points_carry_the_arm_mass_and_first_moment():
    parts = [RigidPart(0.0, 0.05, 0.5, 3e-4), ElasticPart(0.05, 0.3, E, RHO, T, H, 5),
             RigidPart(0.3, 0.35, 1.0, 5e-4, centre=0.31)]
    fe = ArmFE(parts)
    m, p0, S, J, Psi = fe.mass_points(np.eye(fe.n_dof))
    beam = parts[1]
    np.testing.assert_allclose(m.sum(), 0.5 + beam.mass + 1.0)
    np.testing.assert_allclose(m @ p0[:, 0], 0.5 * 0.025 + beam.mass * 0.175 + 1.0 * 0.31)
    np.testing.assert_allclose(J, [3e-4, 5e-4])
    # the quadrature (point masses plus the rigid parts' rotary inertias) reproduces the
    # consistent FE mass matrix exactly
    Mq = np.einsum("k,kia,kib->ab", m, S, S) + np.einsum("j,ja,jb->ab", J, Psi, Psi)
    np.testing.assert_allclose(Mq, fe.M, rtol=1e-12, atol=1e-12 * np.abs(fe.M).max())


def test_interpolate_rejects_stations_outside_the_arm():
    fe = ArmFE([ElasticPart(0.0, L, E, RHO, T, H, 2)])
    with pytest.raises(ValueError, match="outside"):
        fe.interpolate([L * 1.01], np.eye(fe.n_dof))
