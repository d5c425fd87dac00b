"""The compiled serial criterion (relocate.inversion.classical_compiled) on the model with
second-order deformation kinematics (relocate.model.quadratic): the same Dormand-Prince
loop on the quadratic kernels (relocate.model._quadratic_kernels), checked against the
batched array reference (integrate_batch over inverse_model, which calls the quadratic
model's ``dynamics`` and ``point_position``)."""

import numpy as np
import pytest

from relocate.inversion.classical_compiled import model_data
from relocate.relocation.criterion import SerialObjective, _compiled_applies, evaluate_gammas
from relocate.systems import preset
from relocate.systems.presets import serial_spec

#: compiled against batched f: both take the same steps with the same dynamics kernel;
#: they differ in the solve of the elastic rows (Gaussian elimination here, LAPACK there)
#: and in summation order, so they part by rounding amplified over the integration.
#: Measured on the candidates below: f <= 2.4e-11 relative (preset serial; 1.0e-14 on
#: bare-2), blow-up times <= 8.7e-11 (bare-2; 2.5e-11 serial); the linear engine parts
#: from its batched reference by 2.0e-10 on the preset serial. 1e-9 as
#: tests/test_objective.py: 11 times the largest measured.
RTOL = 1e-9


def _candidates(obj, n, seed):
    """The collocated output (Gamma = 0, feasible), the geometric Gamma (step 1 fails)
    and n uniform draws in the design box (most fail step 1, some pass)."""
    lo, hi = obj.bounds
    p = lo + (hi - lo) * np.random.default_rng(seed).random((n, lo.size))
    return np.concatenate([np.zeros_like(obj.geometric)[None], obj.geometric[None],
                           obj.parameterization.gammas(p)])


@pytest.mark.parametrize("spec", [serial_spec(modes=2, reduction="bare"), preset("serial")],
                         ids=["bare-2", "serial"])
def test_quadratic_compiled_engine_equals_batched_reference(spec):
    obj = SerialObjective(spec.with_options(kinematics="quadratic"))
    assert obj.system.kinematics == "quadratic"
    assert _compiled_applies(obj.system, obj.trajectory)
    G = _candidates(obj, 40, 3)
    a = evaluate_gammas(obj.system, obj.trajectory, G, engine="compiled")
    b = evaluate_gammas(obj.system, obj.trajectory, G, engine="batched")
    np.testing.assert_array_equal(a.reason, b.reason)
    assert a.reason[1] == "unstable_zero_dynamics"
    assert (a.reason == "ok").sum() >= 2
    np.testing.assert_allclose(a.cost, b.cost, rtol=RTOL, atol=0)
    # a tight divergence bound stops some feasible candidates as diverged on both paths
    c = evaluate_gammas(obj.system, obj.trajectory, G, engine="compiled", bound=2e-3)
    d = evaluate_gammas(obj.system, obj.trajectory, G, engine="batched", bound=2e-3)
    np.testing.assert_array_equal(c.reason, d.reason)
    assert "diverged" in set(c.reason)
    np.testing.assert_allclose(c.t_blowup, d.t_blowup, rtol=RTOL, atol=0)
    np.testing.assert_allclose(c.cost, d.cost, rtol=RTOL, atol=0)


def test_quadratic_compiled_engine_runs_the_quadratic_kinematics():
    """The engine is handed the quadratic kernels' data (the end-effector with its
    second-order term Q) and its f is the quadratic model's, not the linear one's: on the
    collocated output the two models' f differ far beyond RTOL."""
    spec = serial_spec(modes=2, reduction="bare")
    quad = SerialObjective(spec.with_options(kinematics="quadratic"))
    lin = SerialObjective(spec.with_options(kinematics="linear"))
    tree, point = model_data(quad.system)
    assert len(point) == 4 and np.any(point[3])
    assert len(model_data(lin.system)[1]) == 3
    G = np.zeros_like(quad.geometric)[None]
    fq = evaluate_gammas(quad.system, quad.trajectory, G, engine="compiled").cost[0]
    fq_ref = evaluate_gammas(quad.system, quad.trajectory, G, engine="batched").cost[0]
    fl = evaluate_gammas(lin.system, lin.trajectory, G, engine="compiled").cost[0]
    assert fq == pytest.approx(fq_ref, rel=RTOL)
    assert abs(fq - fl) > 1e3 * RTOL * fl


@pytest.mark.slow
def test_readme_swarm_on_the_quadratic_model(s3_case):
    """README (issue 14 B): ``relocate optimize serial --kinematics quadratic --particles
    100 --iters 50 --seed 1``, the swarm of case S3 on the default model, finds the
    printed best f and Gamma: its optimum as the nightly ``relocate cases --check`` pins
    it (entry S3-serial; the seeded swarm repeats to the bit), the best f recomputed at
    it (conftest: once per run, shared with command 1's printout)."""
    import re

    from readme_tables import assert_printed, documents_text, numbers

    text = " ".join(documents_text().split())
    m = re.search(r"The swarm on the quadratic model \(`relocate optimize serial --kinematics "
                  r"quadratic --particles 100 --iters 50 --seed 1`.*?finds ([\d.]+) mm "
                  r"\(Gamma (\[\[.*?\]\])\)", text)
    assert m, "the README's sentence on the quadratic model's swarm"
    assert preset("serial").kinematics == "quadratic"
    r = s3_case("serial")  # case S3 on that preset
    assert r["verdict"] == "minimum_phase" and r["modes"] == 3
    assert_printed(r["max_e_inverse_m"], m[1], scale=1e3, what="best f (mm)")
    printed = numbers(m[2])
    got = [v for row in r["Gamma"] for v in row]
    assert len(printed) == len(got) == 12
    for v, t in zip(got, printed, strict=True):
        assert_printed(v, t, what="Gamma entry")
