"""The nightly comparison rules and config loading (the runs themselves, in process and
against a server, are in test_api_service.py)."""

from __future__ import annotations

import json

import pytest

from relocate.nightly import (
    compare_reports,
    cost_of,
    load_config,
    metrics_of,
    model_changes,
    model_of,
    previous_report,
)


def report(*jobs):
    return {"jobs": [dict(name=n, status=s, cost=c, verdict=v) for n, s, c, v in jobs]}


def test_within_tolerance_is_not_a_regression():
    old = report(("a", "succeeded", 1.0, "stable"))
    assert compare_reports(report(("a", "succeeded", 1.049, "stable")), old, 0.05) == []
    assert compare_reports(report(("a", "succeeded", 0.5, "stable")), old, 0.05) == []


def test_worse_cost_changed_verdict_and_new_failure_are_regressions():
    old = report(("a", "succeeded", 1.0, "stable"), ("b", "succeeded", 2.0, "stable"),
                 ("c", "succeeded", 1.0, "stable"), ("d", "failed", None, None))
    new = report(("a", "succeeded", 1.06, "stable"), ("b", "succeeded", 2.0, "unstable"),
                 ("c", "failed", None, None), ("d", "failed", None, None),
                 ("e", "succeeded", 9.0, "stable"))
    found = compare_reports(new, old, 0.05)
    assert len(found) == 3
    assert found[0].startswith("a: f = 1.06 is worse than 1 by 6.0 %")
    assert "verdict changed from 'stable' to 'unstable'" in found[1]
    assert found[2].startswith("c: failed (succeeded before)")


#: a fidelity note as relocate.plant.Plant.fidelity_note gives it (the default serial model)
NOTE = {"kinematics": "quadratic", "reduction": "arm", "shape_functions": [3, 3],
        "elastic_coordinates": 6, "reference": "unreduced FE model (192 elastic coordinates)",
        "frequencies_compared": 8, "max_frequency_error": 4.4e-4}


def with_model(rep, **changes):
    """``rep`` with every job's model: NOTE with ``changes``, version 1.0."""
    for job in rep["jobs"]:
        job["model"] = model_of({"fidelity": {**NOTE, **changes}, "version": "1.0"})
    return rep


def test_the_model_of_a_result_is_its_fidelity_note_and_version():
    model = model_of({"fidelity": NOTE, "version": "2.1"})
    assert model == {"kinematics": "quadratic", "reduction": "arm", "shape_functions": [3, 3],
                     "elastic_coordinates": 6, "reference": NOTE["reference"],
                     "max_frequency_error": 4.4e-4, "version": "2.1"}
    assert model_of({"fidelity": NOTE}, version="3.0")["version"] == "3.0"
    assert model_of({"best_cost": 1.0}) is None and model_of(None) is None


def test_a_changed_model_is_reported_as_such_and_not_as_a_regression():
    """The same job, worse by half and with another verdict, on the linear kinematics
    after the quadratic: a change of model naming the field, no regression; on the same
    model, the same numbers are two regressions."""
    old = with_model(report(("a", "succeeded", 1.0, "minimum_phase"),
                            ("b", "succeeded", 1.0, "minimum_phase")))
    new = report(("a", "succeeded", 1.5, "non_minimum_phase"),
                 ("b", "succeeded", 1.0, "minimum_phase"))
    with_model(new, kinematics="linear", shape_functions=[2, 2], elastic_coordinates=4)
    new["jobs"][1]["model"] = old["jobs"][1]["model"]
    changes = model_changes(new, old)
    assert len(changes) == 1 and changes[0].startswith("a: model changed (")
    assert "kinematics 'quadratic' -> 'linear'" in changes[0]
    assert "shape_functions [3, 3] -> [2, 2]" in changes[0]
    assert "version 1.0 -> 1.0" in changes[0]
    assert compare_reports(new, old, 0.05) == []
    new["jobs"][0]["model"] = old["jobs"][0]["model"]
    assert model_changes(new, old) == []
    assert len(compare_reports(new, old, 0.05)) == 2


def test_another_discretisation_or_a_new_version_alone():
    """The same fields with another largest frequency error (another element count) is
    a change of model; a new version on the same model is not: that is what a
    regression is."""
    old = with_model(report(("a", "succeeded", 1.0, "stable")))
    new = with_model(report(("a", "succeeded", 1.5, "stable")), max_frequency_error=5e-4)
    assert "max_frequency_error 0.00044 -> 0.0005" in model_changes(new, old)[0]
    assert compare_reports(new, old, 0.05) == []
    new = with_model(report(("a", "succeeded", 1.5, "stable")))
    new["jobs"][0]["model"]["version"] = "1.1"
    assert model_changes(new, old) == []
    assert compare_reports(new, old, 0.05)[0].startswith("a: f = 1.5 is worse")


def test_a_failure_on_a_changed_model_and_reports_without_models():
    """A job that fails after a change of model still fails (a failed job has no model);
    a report from before the models were recorded is compared as before."""
    old = with_model(report(("a", "succeeded", 1.0, "stable")))
    new = report(("a", "failed", None, None))
    new["jobs"][0]["model"] = None
    assert model_changes(new, old) == []
    assert compare_reports(new, old, 0.05)[0].startswith("a: failed (succeeded before)")
    bare = report(("a", "succeeded", 1.5, "stable"))
    assert model_changes(with_model(report(("a", "succeeded", 1.0, "stable"))), bare) == []
    assert len(compare_reports(bare, with_model(report(("a", "succeeded", 1.0,
                                                        "stable"))), 0.05)) == 1


def test_a_job_may_set_its_own_tolerance():
    old = report(("a", "succeeded", 1.0, "stable"))
    new = report(("a", "succeeded", 1.08, "stable"))
    new["jobs"][0]["tolerance"] = 0.10
    assert compare_reports(new, old, 0.05) == []


def test_previous_report_is_the_newest_earlier_one(tmp_path):
    for day in ("2026-01-01", "2026-01-03", "2026-01-05"):
        (tmp_path / day).mkdir()
        (tmp_path / day / "report.json").write_text("{}")
    (tmp_path / "2026-01-04").mkdir()  # no report.json: skipped
    (tmp_path / "notes").mkdir()
    assert previous_report(tmp_path, "2026-01-05").parent.name == "2026-01-03"
    assert previous_report(tmp_path, "2026-01-01") is None


def test_cost_of_optimize_and_invert_results():
    assert cost_of({"best_cost": 0.25}) == 0.25
    assert cost_of({"max_e_abs_m": 1e-3, "verdict": "ok"}) == 1e-3
    assert cost_of({"case": {"max_e_abs_m": 2e-3}}) == 2e-3
    assert cost_of({}) is None


def test_config_errors_name_the_problem(tmp_path):
    path = tmp_path / "nightly.yaml"
    path.write_text("jobs:\n  - name: a\n    request: {options: {particles: -1}}\n")
    with pytest.raises(ValueError, match=r"jobs\.0\.request\.options\.particles"):
        load_config(path)
    path.write_text(json.dumps({"jobs": [{"name": "a", "request": {}},
                                         {"name": "a", "request": {}}]}))
    with pytest.raises(ValueError, match="unique: a"):
        load_config(path)


def test_example_config_is_valid():
    from pathlib import Path

    config = load_config(Path(__file__).resolve().parents[2] / "examples" / "nightly.yaml")
    assert config.tolerance == 0.05 and [j.name for j in config.jobs][0] == "serial-gamma"


def entry(name, status="ok", verdict="minimum_phase", job_status="succeeded", **metrics):
    """A report entry as run_nightly writes it, with a result status and metrics."""
    m = {"status": status, "best_cost": None, "max_e_inverse_m": None, "max_e_abs_m": None}
    m.update(metrics)
    return {"name": name, "status": job_status, "verdict": verdict, "metrics": m,
            "cost": m["best_cost"] or m["max_e_abs_m"], "error": None}


def night(*entries):
    return {"jobs": list(entries)}


INVERT = {"max_e_inverse_m": 1.8e-3, "max_e_abs_m": 2.0e-3}


@pytest.mark.parametrize("now", ["diverged", "singular_decoupling", "simulation_failed"])
def test_an_inversion_that_stops_being_ok_is_a_regression(now):
    found = compare_reports(night(entry("inv", status=now)), night(entry("inv", **INVERT)))
    assert found == [f"inv: status changed from 'ok' to {now!r}"]


def test_an_inversion_job_that_now_fails_is_a_regression():
    found = compare_reports(night(entry("inv", status=None, job_status="failed")),
                            night(entry("inv", **INVERT)))
    assert len(found) == 1 and found[0].startswith("inv: failed (succeeded before)")


def test_a_larger_inverse_model_error_is_a_regression():
    old = night(entry("inv", **INVERT))
    grown = night(entry("inv", max_e_inverse_m=1.8e-3 * 1.06, max_e_abs_m=2.0e-3))
    found = compare_reports(grown, old, 0.05)
    assert found == ["inv: max_e_inverse_m = 0.001908 is worse than 0.0018 by 6.0 % "
                     "(tolerance 5 %)"]
    within = night(entry("inv", max_e_inverse_m=1.8e-3 * 1.04, max_e_abs_m=2.0e-3))
    assert compare_reports(within, old, 0.05) == []


def test_a_larger_simulation_error_is_a_regression():
    old = night(entry("inv", **INVERT))
    doubled = night(entry("inv", max_e_inverse_m=1.8e-3, max_e_abs_m=4.0e-3))
    found = compare_reports(doubled, old, 0.05)
    assert found == ["inv: max_e_abs_m = 0.004 is worse than 0.002 by 100.0 % "
                     "(tolerance 5 %)"]


def test_a_larger_criterion_of_an_optimization_is_a_regression():
    old = night(entry("opt", status=None, best_cost=1.0e-3))
    found = compare_reports(night(entry("opt", status=None, best_cost=1.2e-3)), old, 0.05)
    assert found == ["opt: best_cost = 0.0012 is worse than 0.001 by 20.0 % "
                     "(tolerance 5 %)"]


def test_a_metric_that_lost_its_value_is_a_regression():
    found = compare_reports(night(entry("inv", max_e_inverse_m=1.8e-3)),
                            night(entry("inv", **INVERT)))
    assert found == ["inv: max_e_abs_m has no value now (it was 0.002)"]


def test_improvements_are_not_regressions():
    old = night(entry("inv", status="diverged"), entry("opt", status=None, best_cost=2e-3))
    new = night(entry("inv", **INVERT), entry("opt", status=None, best_cost=1e-3))
    assert compare_reports(new, old) == []


def test_metrics_of_every_kind_of_result():
    none = {"best_cost": None, "max_e_inverse_m": None, "max_e_abs_m": None,
            "engine_open_loop_m": None, "engine_pid_m": None, "engine_gap_m": None}
    assert metrics_of({"best_cost": 1e-3, "verdict": "minimum_phase"}) == {
        **none, "status": None, "best_cost": 1e-3}
    assert metrics_of({"status": "ok", "max_e_inverse_m": 1.8e-3, "max_e_abs_m": None}) == {
        **none, "status": "ok", "max_e_inverse_m": 1.8e-3}
    assert metrics_of({"case": {"status": "diverged", "max_e_abs_m": float("nan")}}) == {
        **none, "status": "diverged"}
    assert metrics_of({"status": "ok", "engine_gap_m": 2e-4})["engine_gap_m"] == 2e-4
    assert metrics_of(None)["status"] is None


def test_a_nightly_invert_job_whose_error_grew_is_flagged(tmp_path):
    """In process, with the real inversion: a planted earlier report with half the
    inverse model's error of tonight's makes the run exit with 1, naming the metric."""
    import datetime as dt

    from relocate.nightly import NightlyConfig, run_nightly

    config = NightlyConfig.model_validate({"jobs": [
        {"name": "s1", "request": {"kind": "invert", "system": "serial",
                                   "output": "rigid", "method": "classical"}}]})
    first = run_nightly(config, tmp_path, date=dt.date(2031, 5, 5))
    metrics = first.report["jobs"][0]["metrics"]
    assert first.exit_code == 0 and metrics["status"] == "ok"
    assert metrics["max_e_inverse_m"] > 0 and metrics["best_cost"] is None
    report = json.loads((first.folder / "report.json").read_text())
    report["jobs"][0]["metrics"]["max_e_inverse_m"] /= 2
    (first.folder / "report.json").write_text(json.dumps(report))
    second = run_nightly(config, tmp_path, date=dt.date(2031, 5, 6))
    assert second.exit_code == 1
    assert len(second.regressions) == 1
    assert second.regressions[0].startswith("s1: max_e_inverse_m = ")
    assert "by 100.0 %" in second.regressions[0]
    assert "| s1 | succeeded |" in (second.folder / "report.md").read_text()
    # each entry records its model; one planted on another model is a change, not a
    # regression, and the run exits with 0
    model = second.report["jobs"][0]["model"]
    assert model["kinematics"] == "quadratic" and model["reduction"] == "arm"
    assert model["shape_functions"] == [3, 3] and model["version"]
    report = json.loads((second.folder / "report.json").read_text())
    report["jobs"][0]["metrics"]["max_e_inverse_m"] /= 2
    report["jobs"][0]["model"]["kinematics"] = "linear"
    (second.folder / "report.json").write_text(json.dumps(report))
    third = run_nightly(config, tmp_path, date=dt.date(2031, 5, 7))
    assert third.exit_code == 0 and third.regressions == []
    assert third.model_changes[0].startswith("s1: model changed (kinematics 'linear' ->")
    text = (third.folder / "report.md").read_text()
    assert "Changes of model" in text and "quadratic, arm 3+3" in text
    assert "MODEL CHANGED: s1" in third.summary()
