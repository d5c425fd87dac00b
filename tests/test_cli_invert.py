"""The ``relocate invert`` and ``relocate cases`` commands: CSV columns in order, JSON,
plot, and bad input as a one-line error with exit code 2."""

from __future__ import annotations

import copy
import csv
import json

import numpy as np
import pytest

from relocate.cli import main
from relocate.kinematics import KinematicTrajectory
from relocate.outputs import geometric_gamma

HEAD = ["t", "T1", "T2", "alpha", "beta", "alpha_dot", "beta_dot", "x_d", "y_d"]


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def one_line_error(capsys, text):
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("relocate: error:") and text in err, err
    return err


def test_invert_writes_csv_json_and_plot(tmp_path, capsys):
    out_csv, out_json, out_png = tmp_path / "s1.csv", tmp_path / "s1.json", tmp_path / "e.png"
    rc = main(["invert", "serial-paper", "--output", "rigid", "--method", "classical", "--simulate",
               "--csv", str(out_csv), "--json", str(out_json), "--plot", str(out_png)])
    printed = capsys.readouterr().out
    assert rc == 0
    assert "minimum_phase" in printed and "max e_abs" in printed and "T1" in printed
    names, data = read_csv(out_csv)
    assert names == HEAD + ["qe1", "qe2", "qe3", "qe4", "x", "y",
                            "x_sim", "y_sim", "e_ip", "e_op", "e_abs"]
    assert data.shape == (1601, len(names))
    col = {n: data[:, i] for i, n in enumerate(names)}
    np.testing.assert_allclose(col["t"][[0, -1]], [0.0, 1.6])
    np.testing.assert_allclose([col["x_d"][0], col["y_d"][0]], [0.15, -0.45], atol=1e-12)
    np.testing.assert_allclose([col["x_d"][-1], col["y_d"][-1]], [0.35, -0.45], atol=1e-12)
    np.testing.assert_allclose(col["e_abs"], np.hypot(col["e_ip"], col["e_op"]), atol=1e-12)
    e_sim = np.hypot(col["x_d"] - col["x_sim"], col["y_d"] - col["y_sim"])
    np.testing.assert_allclose(col["e_abs"], e_sim, atol=1e-9)
    assert 0.01 < col["e_abs"].max() < 0.5  # S1: centimetres
    summary = json.loads(out_json.read_text())
    assert summary["verdict"] == "minimum_phase" and summary["status"] == "ok"
    assert summary["simulation"]["max_e_abs_m"] == pytest.approx(col["e_abs"].max(), rel=1e-6)
    assert len(summary["peak_input"]) == 2
    assert out_png.stat().st_size > 10_000 and out_png.read_bytes()[:4] == b"\x89PNG"


def test_invert_spec_file_modes_and_stable_method(tmp_path, serial_dict, capsys):
    spec_file = tmp_path / "arm.json"
    spec_file.write_text(json.dumps(serial_dict))
    out_csv = tmp_path / "o.csv"
    rc = main(["invert", str(spec_file), "--output", "rigid", "--method", "stable",
               "--modes", "3", "--csv", str(out_csv)])
    assert rc == 0, capsys.readouterr().err
    assert "BVP: residual" in capsys.readouterr().out
    names, data = read_csv(out_csv)
    assert names == HEAD + [f"qe{i}" for i in range(1, 7)] + ["x", "y"]
    assert np.all(np.isfinite(data))


def test_gamma_file_of_the_wrong_shape(tmp_path, capsys):
    f = tmp_path / "g.json"
    f.write_text(json.dumps({"gamma": [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]}))
    assert main(["invert", "serial-paper", "--output", str(f), "--method", "classical"]) == 2
    one_line_error(capsys, "Gamma has shape (2, 3)")
    f.write_text(json.dumps({"G": []}))
    assert main(["invert", "serial-paper", "--output", str(f), "--method", "stable"]) == 2
    one_line_error(capsys, '"gamma"')
    assert main(["invert", "serial-paper", "--output", str(tmp_path / "missing.json"),
                 "--method", "stable"]) == 2
    one_line_error(capsys, "no such output file")


def test_singular_decoupling_output(tmp_path, serial, serial_spec, capsys):
    # first row of H M^-1 B = P_rr + Gamma P_er (P = M^-1) made zero at the start
    tr = KinematicTrajectory.from_spec(serial_spec, serial)
    P = np.linalg.inv(serial.mass_matrix(np.r_[tr.rest("start"), np.zeros(4)][None])[0])
    G = geometric_gamma(serial)
    G[0] = -P[0, :2] @ np.linalg.solve(P[2:, :2].T @ P[2:, :2], P[2:, :2].T)
    f = tmp_path / "sing.json"
    f.write_text(json.dumps({"gamma": G.tolist()}))
    for method in ("classical", "stable"):
        assert main(["invert", "serial-paper", "--output", str(f), "--method", method]) == 2
        one_line_error(capsys, "singular")


def test_trajectory_leaving_the_workspace(tmp_path, serial_dict, capsys):
    data = copy.deepcopy(serial_dict)
    data["trajectory"]["end"] = [0.70, -0.45]
    f = tmp_path / "far.json"
    f.write_text(json.dumps(data))
    assert main(["invert", str(f), "--output", "rigid", "--method", "classical"]) == 2
    one_line_error(capsys, "outside the workspace")


def test_geometric_output_reports_the_loss_of_relative_degree(capsys):
    """S2 on the full path: no inverse exists (see tests/test_stable.py); a clear
    one-line diagnosis and exit code 2, no traceback."""
    assert main(["invert", "serial-paper", "--output", "geometric", "--method", "stable"]) == 2
    one_line_error(capsys, "decoupling matrix")


def test_cases_json(capsys, serial):
    assert main(["cases", "serial-paper", "--case", "S1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert isinstance(rows, list) and len(rows) == 1
    row = rows[0]
    assert {"case", "verdict", "max_e_abs_m", "peak_input", "seconds"} <= set(row)
    assert row["case"] == "S1" and row["verdict"] == "minimum_phase"
    assert 0.01 < row["max_e_abs_m"] < 0.5 and len(row["peak_input"]) == 2
    assert main(["cases", "serial-paper", "--case", "S9"]) == 2
    one_line_error(capsys, "unknown case")


def test_gamma_file_is_used(tmp_path, serial, capsys):
    """--output FILE.json: 0.97 x the geometric Gamma, stable inversion, solved."""
    f = tmp_path / "g97.json"
    f.write_text(json.dumps({"gamma": (0.97 * geometric_gamma(serial)).tolist()}))
    out_json = tmp_path / "o.json"
    assert main(["invert", "serial-paper", "--output", str(f), "--method", "stable",
                 "--json", str(out_json)]) == 0
    s = json.loads(out_json.read_text())
    assert s["verdict"] == "non_minimum_phase" and s["status"] == "ok"
    np.testing.assert_allclose(s["Gamma"], 0.97 * geometric_gamma(serial))
    assert s["inversion"]["residual"] <= s["inversion"]["tol"]
    assert s["max_e_inverse_m"] < 5e-3


def test_report_figures_and_files(tmp_path):
    from relocate.report import (
        plot_convergence,
        plot_eigenvalues,
        to_jsonable,
        write_csv,
        write_json,
    )

    p = plot_convergence([{"best_cost": 1e-2}, {"best_cost": 5e-4}, 3e-4], tmp_path / "c.png")
    assert p.read_bytes()[:4] == b"\x89PNG"
    ev = {"start": np.array([1 + 2j, -3 - 1j]), "pairs": [[[-1.0, 5.0], [2.0, 0.0]]]}
    assert plot_eigenvalues(ev, tmp_path / "ev.svg").read_text().startswith("<?xml")
    with pytest.raises(ValueError, match="differ in length"):
        write_csv(tmp_path / "x.csv", {"a": [1, 2], "b": [1]})
    names, data = read_csv(write_csv(tmp_path / "x.csv", {"b": [1.5, 2.0], "a": [3, 4]}))
    assert names == ["b", "a"] and data.tolist() == [[1.5, 3.0], [2.0, 4.0]]
    out = json.loads(write_json(tmp_path / "x.json", {"v": np.array([1.0, np.nan]),
                                                      "z": 1 + 2j}).read_text())
    assert out == {"v": [1.0, None], "z": [1.0, 2.0]}
    assert to_jsonable(np.float64(2.5)) == 2.5


def test_inversion_request_of_the_job_runner(tmp_path):
    """relocate.tasks runs ``invert`` jobs through the plant (relocate.plant), writing
    the time series, the errors and their plot into the job's folder."""
    from relocate.tasks import run_task, validate_request

    out = run_task({"kind": "invert", "system": "serial-paper", "output": "rigid",
                    "method": "stable"}, tmp_path)
    assert out["status"] == "ok" and out["verdict"] == "minimum_phase"
    assert out["artifacts"] == ["inversion.csv", "error.png", "errors.csv"]
    e_names, e_data = read_csv(tmp_path / "errors.csv")
    assert e_names == ["t", "e_ip", "e_op", "e_abs"]
    # the CSV carries 10 significant digits (relocate.report.write_csv)
    assert np.max(e_data[:, 3]) == pytest.approx(out["max_e_inverse_m"], rel=1e-9)
    names, data = read_csv(tmp_path / "inversion.csv")
    assert names[:9] == HEAD and data.shape[0] == 1601
    json.dumps(out)  # JSON-able
    with pytest.raises(ValueError, match="not a linearly combined output"):
        validate_request({"kind": "invert", "system": "serial-paper", "output": "exact"})


def test_compile_runs_each_group_and_refuses_an_unknown_one(capsys):
    """``relocate compile`` compiles (here: loads from the cache the test run's start
    filled) the named group and prints its seconds; an unknown group is one line."""
    assert main(["compile", "serial"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 and out[0].startswith("serial: ") and out[0].endswith(" s")
    assert main(["compile", "serial", "cuda"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("relocate: error: unknown kernel group(s) cuda; choose from serial, "
                   "quadratic, loops")
