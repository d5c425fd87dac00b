"""``relocate cases --check`` (relocate.cases.check) without its swarms: the comparison
with the stored references (a planted mismatch fails, a match passes), the command's exit
code and message, the nightly's ``check`` job, and the stored references themselves (each
entry has one, written by the command, with the tolerances of the code)."""

from __future__ import annotations

import json

import pytest

from relocate.cases import check as check_mod
from relocate.cases.check import ENTRIES, TOLERANCE, compare_values


def test_compare_values_passes_within_the_tolerance_and_names_a_mismatch():
    tol = {"rel": 1e-4, "abs": 1e-12}
    ref = {"f": 1.0e-3, "G": [[1.0, 2.0]], "verdict": "minimum_phase"}
    assert compare_values(ref, {"f": 1.00005e-3, "G": [[1.0, 2.0001]],
                                "verdict": "minimum_phase"}, tol, "x") == []
    bad = compare_values(ref, {"f": 1.2e-3, "G": [[1.0, 2.0]], "verdict": "non_minimum_phase"},
                         tol, "x")
    assert len(bad) == 2 and "x.f: 0.0012, reference 0.001" in bad[0]
    assert "x.verdict: 'non_minimum_phase', reference 'minimum_phase'" in bad[1]
    assert compare_values([1.0, 2.0], [1.0], tol, "G") == ["G: [1.0], reference [1.0, 2.0] "
                                                           "(shape differs)"]
    assert compare_values(1.0, float("nan"), tol, "f")
    assert compare_values(1.0, None, tol, "f")


def _values(name, scale=1.0):
    return {k: (0.5e-3 * scale if k.endswith("_m") else "ok" if k == "status" else
                "minimum_phase" if k == "verdict" else [[1.0, 2.0]])
            for k in ENTRIES[name]["keys"]}


def test_check_written_then_matched_then_a_planted_mismatch_fails(tmp_path):
    name = "S3-serial"
    written = check_mod.check([name], write=True, folder=tmp_path,
                              runner=lambda n: _values(n))
    stored = json.loads((tmp_path / f"{name}.json").read_text())
    assert stored["values"] == _values(name) and stored["command"].startswith(
        "relocate cases --check --write-reference")
    assert stored["tolerances"]["max_e_abs_m"] == TOLERANCE and not written.mismatches
    assert check_mod.check([name], folder=tmp_path, runner=lambda n: _values(n)).mismatches == []
    found = check_mod.check([name], folder=tmp_path, runner=lambda n: _values(n, 1.01))
    assert found.mismatches and all(m.startswith(f"{name}: ") for m in found.mismatches)
    assert any("max_e_abs_m: 0.000505, reference 0.0005" in m for m in found.mismatches)


def test_cli_check_exit_codes(tmp_path, monkeypatch, capsys):
    from relocate.cli import main

    monkeypatch.setattr(check_mod, "REFERENCE_DIR", tmp_path)
    monkeypatch.setattr(check_mod, "run_entry", lambda n, *a, **k: _values(n))
    assert main(["cases", "--check", "--entry", "P2-parallel"]) == 2  # no reference yet
    assert "no reference" in capsys.readouterr().err
    assert main(["cases", "--check", "--write-reference", "--entry", "P2-parallel"]) == 0
    assert "1 entries written" in capsys.readouterr().out
    assert main(["cases", "--check", "--entry", "P2-parallel", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    monkeypatch.setattr(check_mod, "run_entry", lambda n, *a, **k: _values(n, 2.0))
    assert main(["cases", "--check", "--entry", "P2-parallel"]) == 1
    out = capsys.readouterr().out
    assert "MISMATCH P2-parallel: max_e_abs_m: 0.001, reference 0.0005" in out
    assert main(["cases", "--check", "--entry", "nope"]) == 2


def test_nightly_check_job_fails_on_a_mismatch(tmp_path, monkeypatch):
    import datetime as dt

    from relocate.nightly import load_config, run_nightly

    monkeypatch.setattr(check_mod, "REFERENCE_DIR", tmp_path / "ref")
    monkeypatch.setattr(check_mod, "run_entry", lambda n, *a, **k: _values(n))
    check_mod.check(["P2-parallel"], write=True)
    config = tmp_path / "nightly.yaml"
    config.write_text("jobs:\n  - name: cases-check\n    check: [P2-parallel]\n")
    ok = run_nightly(load_config(config), tmp_path / "out", date=dt.date(2026, 1, 1))
    assert ok.exit_code == 0 and ok.report["jobs"][0]["status"] == "succeeded"
    monkeypatch.setattr(check_mod, "run_entry", lambda n, *a, **k: _values(n, 3.0))
    bad = run_nightly(load_config(config), tmp_path / "out", date=dt.date(2026, 1, 2))
    assert bad.exit_code == 1 and "P2-parallel: max_e_abs_m" in bad.failures[0]
    config.write_text("jobs:\n  - name: c\n    check: [nope]\n")
    with pytest.raises(ValueError, match="unknown entries"):
        load_config(config)


@pytest.mark.parametrize("name", list(ENTRIES))
def test_every_entry_has_its_reference_with_the_codes_tolerances(name):
    ref = check_mod.load_reference(name)
    assert ref["entry"] == name and ref["run"] == ENTRIES[name]["run"]
    assert ref["tolerances"] == ENTRIES[name]["keys"]
    assert set(ref["values"]) == set(ENTRIES[name]["keys"])
    assert ref["values"].get("status") in (None, "ok")
