"""The nightly comparison rules and config loading (the runs themselves, in process and
against a server, are in test_api_service.py)."""

from __future__ import annotations

import json

import pytest

from relocate.nightly import compare_reports, cost_of, load_config, previous_report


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
