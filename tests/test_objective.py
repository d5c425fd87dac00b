"""The two-step criterion f(p) (paper Sec. 3.2) and its batched evaluation."""

import numpy as np
import pytest

from relocate.inversion.classical import classical_inversion
from relocate.relocation.criterion import DEFAULT_COST, SerialObjective, evaluate_gammas
from relocate.systems import preset


@pytest.fixture(scope="module")
def objective():
    return SerialObjective(preset("serial-paper"))


@pytest.fixture(scope="module")
def swarm(objective):
    """A reproducible swarm: uniform in the +/-20 % box plus points near a feasible one."""
    rng = np.random.default_rng(7)
    lo, hi = objective.bounds
    p = lo + (hi - lo) * rng.random((40, lo.size))
    return p


def test_collocated_output_is_feasible(objective):
    c = evaluate_gammas(objective.system, objective.trajectory, np.zeros((1, 2, 4)))
    assert c.reason[0] == "ok"
    assert c.margin[0] < 0
    # the paper's S1: end-effector deviation of centimetres
    assert 0.01 < c.cost[0] < 0.5


def test_geometric_gamma_fails_step_one(objective):
    c = evaluate_gammas(objective.system, objective.trajectory, objective.geometric)
    assert c.reason[0] == "unstable_zero_dynamics"
    assert c.margin[0] > 0
    assert c.cost[0] == DEFAULT_COST


def test_batched_equals_per_candidate(objective, swarm):
    batch = objective.evaluate(swarm)
    ok = np.flatnonzero(batch.feasible)
    assert ok.size >= 3, "the test swarm should hold feasible candidates"
    assert set(batch.reason) <= {"ok", "unstable_zero_dynamics"}
    for i in range(len(swarm)):
        single = objective.evaluate(swarm[i : i + 1])
        assert single.reason[0] == batch.reason[i]
        np.testing.assert_allclose(single.cost[0], batch.cost[i], rtol=1e-6)


def test_batched_agrees_with_solve_ivp_reference(objective, swarm):
    batch = objective.evaluate(swarm)
    for i in np.flatnonzero(batch.feasible)[:4]:
        G = objective.parameterization.gammas(swarm[i])[0]
        ref = classical_inversion(objective.system, G, objective.trajectory, rtol=1e-10,
                                  atol=1e-13)
        assert ref.ok
        f_ref = ref.end_effector_error(objective.system, objective.trajectory).max()
        assert abs(batch.cost[i] - f_ref) <= 1e-4 * f_ref


def test_diverging_candidate_is_a_value_not_an_error(objective, swarm):
    """With a divergence bound below the bounded solutions' size every feasible candidate
    'diverges': each is reported with its reason and time, none raises."""
    c = evaluate_gammas(objective.system, objective.trajectory,
                        objective.parameterization.gammas(swarm), bound=1e-5)
    ok = np.flatnonzero(c.margin < 0)
    assert np.all(c.reason[ok] == "diverged")
    assert np.all(c.cost[ok] == DEFAULT_COST)
    assert np.all((c.t_blowup[ok] > objective.trajectory.t0)
                  & (c.t_blowup[ok] < objective.trajectory.horizon))


def test_singular_decoupling_is_reported(objective):
    """Gamma with rows making q_r + Gamma q_e insensitive to the inputs: y2 = beta + ... with
    a Gamma that makes H M^-1 B singular at the start (found by scaling a direction)."""
    from relocate.inversion.normal_form import decoupling_matrix

    s, tr = objective.system, objective.trajectory
    q0 = np.zeros(s.f)
    q0[:2] = tr.rest("start")
    # det(H M^-1 B) is affine in each entry of Gamma: find the root along Gamma[1, 3]
    def det(x):
        G = np.zeros((2, 4))
        G[1, 3] = x
        return np.linalg.det(decoupling_matrix(s, G, q0)[0])

    a, b = det(0.0), det(1.0)
    x = -a / (b - a)
    G = np.zeros((2, 4))
    G[1, 3] = x
    assert abs(det(x)) < 1e-9 * abs(a)
    c = evaluate_gammas(s, tr, G)
    # the linearized zero dynamics divide by H M^-1 B, so their eigenvalues are rounding
    # here (measured: largest Re -0.041 1/s with one numpy/scipy build, +1.5e15 with
    # another); the decoupling check must name the cause whatever sign they come out with
    assert c.reason[0] == "singular_decoupling"
    assert c.cost[0] == DEFAULT_COST


@pytest.mark.parametrize("reduction, modes", [("bare", 2), ("arm", 3)])
def test_compiled_engine_equals_batched_reference(reduction, modes):
    """The compiled engine (relocate.inversion.classical_compiled) against the array reference
    (integrate_batch over inverse_model): the same Dormand-Prince steps, so f, the
    reasons and the blow-up times agree to rounding (measured: <= 2e-14 relative on
    feasible candidates; 1e-9 leaves room for other compilers and BLAS)."""
    from relocate.systems.presets import serial_spec

    obj = SerialObjective(serial_spec(modes=modes, reduction=reduction, kinematics="linear"))
    lo, hi = obj.bounds
    rng = np.random.default_rng(3)
    p = lo + (hi - lo) * rng.random((60, lo.size))
    G = obj.parameterization.gammas(p)
    a = evaluate_gammas(obj.system, obj.trajectory, G, engine="compiled")
    b = evaluate_gammas(obj.system, obj.trajectory, G, engine="batched")
    # a tight bound makes some candidates stop as diverged on both paths
    c = evaluate_gammas(obj.system, obj.trajectory, G, engine="compiled", bound=2e-3)
    d = evaluate_gammas(obj.system, obj.trajectory, G, engine="batched", bound=2e-3)
    assert a.feasible.sum() >= 1
    np.testing.assert_array_equal(a.reason, b.reason)
    np.testing.assert_allclose(a.cost, b.cost, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(c.reason, d.reason)
    np.testing.assert_allclose(c.t_blowup, d.t_blowup, rtol=1e-9, atol=0)
    np.testing.assert_allclose(c.cost, d.cost, rtol=1e-9, atol=0)


def test_compiled_engine_is_independent_of_the_batch(objective, swarm):
    """Each candidate is integrated on its own in the compiled loop: its f is the same
    bits alone or in any batch (so a swarm split over workers gives the same result)."""
    batch = objective.evaluate(swarm)
    order = np.random.default_rng(0).permutation(len(swarm))
    shuffled = objective.evaluate(swarm[order])
    np.testing.assert_array_equal(shuffled.cost, batch.cost[order])
    for i in np.flatnonzero(batch.feasible)[:3]:
        assert objective.evaluate(swarm[i : i + 1]).cost[0] == batch.cost[i]
