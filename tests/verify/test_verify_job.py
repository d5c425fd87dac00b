"""The ``verify`` job kind (relocate.tasks): an inversion with its verification
simulation, replayed in the independent engine; and the nightly runs' ``verify: true``
that compares the engine's figures and their gap to the prediction night to night."""

from __future__ import annotations

import json

import pytest

from relocate.jobs.models import JobRequest
from relocate.nightly import NightlyConfig, compare_reports, metrics_of
from relocate.tasks import run_task, validate_request

#: a coarse, quick engine (4 elements per elastic part, 2e-4 s steps): S1's open-loop
#: error converges to 0.1 % at 4 elements (tests/verify/test_replay.py measures 1.33062
#: against 1.330646 mm for S3 at 4 and 8 elements)
QUICK = {"elements": 4, "step": 2e-4}


@pytest.fixture(scope="module")
def s1_verified(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("verify")
    request = JobRequest.model_validate({"kind": "verify", "system": "serial-paper",
                                         "output": "rigid", "method": "classical",
                                         "verify": QUICK}).model_dump(mode="json")
    validate_request(request)
    return run_task(request, workdir), workdir


def test_verify_job_replays_the_feedforward_in_the_engine(s1_verified):
    result, workdir = s1_verified
    assert result["kind"] == "verify" and result["status"] == "ok"
    v = result["verify"]
    assert (v["engine"], v["elements"], v["step"]) == ("exudyn", 4, 2e-4)
    assert set(result["artifacts"]) >= {"inversion.csv", "errors.csv", "verify.json",
                                        "verify.png"}
    assert all((workdir / a).is_file() for a in result["artifacts"])
    assert str(workdir) not in json.dumps(result)  # names in the job folder, no paths
    assert str(workdir) not in (workdir / "verify.json").read_text()
    # two independent models of S1's feedforward (serial-paper): the inverse model (116.3 mm)
    # and the engine open loop (110.8 mm at 8 elements, README) agree to 10 %
    assert result["engine_open_loop_m"] == pytest.approx(result["max_e_inverse_m"],
                                                         rel=0.10)
    assert result["engine_pid_m"] == pytest.approx(result["max_e_abs_m"], rel=0.10)
    gap = max(abs(result["engine_open_loop_m"] - result["max_e_inverse_m"]),
              abs(result["engine_pid_m"] - result["max_e_abs_m"]))
    assert result["engine_gap_m"] == pytest.approx(gap, rel=1e-12)


def test_nightly_flags_a_growing_gap_to_the_engine(s1_verified):
    result, _ = s1_verified
    m = metrics_of(result)
    assert m["engine_gap_m"] == result["engine_gap_m"]
    before = {"jobs": [{"name": "s1", "status": "succeeded", "metrics": m}]}
    worse = dict(m, engine_gap_m=1.5 * m["engine_gap_m"])
    after = {"jobs": [{"name": "s1", "status": "succeeded", "metrics": worse}]}
    regressions = compare_reports(after, before, tolerance=0.05)
    assert len(regressions) == 1 and "engine_gap_m" in regressions[0], regressions
    assert compare_reports(before, before, tolerance=0.05) == []


def test_nightly_verify_flag_makes_an_invert_job_a_verify_job():
    config = NightlyConfig.model_validate({"jobs": [
        {"name": "s1", "verify": True, "request": {"kind": "invert", "system": "serial-paper",
                                                    "output": "rigid"}}]})
    assert config.jobs[0].request.kind == "verify"
    with pytest.raises(ValueError, match="applies to an invert job"):
        NightlyConfig.model_validate({"jobs": [{"name": "o", "verify": True,
                                                "request": {"kind": "optimize"}}]})


def test_results_carry_the_models_fidelity_note(s1_verified):
    """The result's fidelity note (relocate.plant.Plant.fidelity_note, by the engine
    package's frequencies of the project's model) equals what relocate.fidelity's table
    computes for the same reduction against the same unreduced model (two
    implementations): the paper's 2 bare modes are 40 % off (README's fidelity table)."""
    from relocate.fidelity import fidelity_table

    note = s1_verified[0]["fidelity"]
    assert (note["reduction"], note["shape_functions"]) == ("bare", [2, 2])
    rows = fidelity_table("serial-paper", modes_list=(2,), reductions=("bare",),
                          reference_elements=(16,))
    row = next(r for r in rows if r["reduction"] == "bare")
    assert note["max_frequency_error"] == pytest.approx(row["max_rel_err"], rel=1e-6)
    assert note["frequencies_compared"] == 8
