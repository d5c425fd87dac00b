"""Case S3 (paper Sec. 4): the output from the particle swarm is minimum phase, and its
verification-simulation error is far below the collocated output's. A smaller swarm than
the case's own (100 x 50) keeps the test short; the README's table comes from the full
case (``relocate cases serial``).

The paper's third comparison, S3 between the geometric output's stable inversion and S1,
cannot be checked on this model: the geometric Gamma has no bounded inverse along the
full path (its decoupling matrix turns singular, see relocate.inversion.stable and the
README), so there is no S2 error to compare with."""

import numpy as np
import pytest

from relocate import cases


@pytest.fixture(scope="module")
def small_s3():
    # case S3 with a smaller swarm than its own (the registry is left as it is)
    return cases.run_case("S3", swarm={"particles": 30, "iterations": 12, "seed": 1})


def test_s3_is_minimum_phase_and_far_better_than_s1(small_s3):
    s1 = cases.run_case("S1")
    assert small_s3["verdict"] == "minimum_phase"
    assert small_s3["status"] == "ok"
    assert small_s3["max_e_abs_m"] < s1["max_e_abs_m"] / 10
    # the optimum stays inside the +/-20 % box around the geometric Gamma
    from relocate.outputs import geometric_gamma
    from relocate.systems import preset

    G0 = geometric_gamma(preset("serial").build())
    G = np.asarray(small_s3["Gamma"])
    nz = G0 != 0
    assert np.all(np.abs(G[nz] / G0[nz] - 1) <= 0.2 + 1e-12)
    assert np.all(G[~nz] == 0)


def test_s3_inverse_model_is_bounded(small_s3):
    """Classical inversion of the optimized output stays bounded over the whole horizon:
    millimetres of end-effector deviation, finite torques."""
    assert small_s3["max_e_inverse_m"] < 0.01
    assert np.all(np.isfinite(small_s3["peak_input"]))
