"""relocate.describe and the ``describe`` / ``fidelity`` commands: masses, modal data,
natural frequencies (locked and free joints), geometric Gamma, reduction fidelity."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from relocate import cli
from relocate.describe import (
    decoupling_ratio,
    describe,
    free_frequencies,
    locked_frequencies,
    start_configuration,
)
from relocate.fidelity import fidelity_markdown, fidelity_summary, fidelity_table
from relocate.kinematics import two_link_fk
from relocate.outputs import geometric_gamma
from relocate.systems import load_spec, resolve

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "two_link.yaml"
GAMMA_PAPER = np.array([[25.779, 47.552, 0.0, 0.0], [13.500, 88.897, 32.316, 39.470]])
JSON_KEYS = {"name", "total_mass", "masses", "bodies", "frequencies_locked_hz",
             "frequencies_free_hz", "gamma_geometric", "modes", "reduction", "elements",
             "coordinates", "start_configuration", "decoupling_ratio_geometric"}
CLAMPED_FREE_BETA_L = np.array([1.8751040687, 4.6940911330])


@pytest.fixture(scope="module")
def serial_description():
    return describe("serial-paper")


def _q0(description, system):
    q0 = np.zeros(system.f)
    q0[: system.n_r] = description["start_configuration"]["q_r"]
    return q0


def test_describe_has_the_documented_keys_and_is_json(serial_description):
    d = serial_description
    assert JSON_KEYS <= set(d)
    assert (d["modes"], d["reduction"], d["elements"]) == (2, "bare", 16)
    assert d["coordinates"] == {"f": 6, "n_r": 2, "n_e": 4}
    assert json.loads(json.dumps(d)) == d


def test_masses_equal_the_sum_of_the_parts(serial_description, serial_dict):
    rho = serial_dict["material"]["rho"]
    expected = {}
    for b in serial_dict["bodies"]:
        expected[b["name"]] = sum(
            p["mass"] if p["kind"] == "rigid"
            else rho * p["thickness"] * p["height"] * (p["end"] - p["start"])
            for p in b["parts"])
    assert serial_description["masses"] == pytest.approx(expected, rel=1e-12)
    assert serial_description["total_mass"] == pytest.approx(sum(expected.values()), rel=1e-12)


def test_bare_modal_data_match_clamped_free_beam_theory(serial_description):
    """Bare modes: omega_n = (beta_n L)^2 sqrt(EI / (rho A L^4)) and, mass-normalised,
    every clamped-free mode has the tip value |phi_n(L)| = 2 / sqrt(m_part)."""
    for body in serial_description["bodies"]:
        (e,) = [p for p in body["parts"] if p["kind"] == "elastic"]
        L = e["end"] - e["start"]
        A, I = e["thickness"] * e["height"], e["height"] * e["thickness"] ** 3 / 12
        omega = CLAMPED_FREE_BETA_L**2 * np.sqrt(2.1e11 * I / (7850.0 * A * L**4))
        f_model = np.array([m["frequency_hz"] for m in body["modes"]])
        np.testing.assert_allclose(f_model, omega / (2 * np.pi), rtol=1e-3)
        phi = np.array([m["Phi_tip"] for m in body["modes"]])
        np.testing.assert_allclose(phi, 2 / np.sqrt(e["mass"]), rtol=1e-3)
        assert all(m["Psi_tip"] > 0 for m in body["modes"])


def test_start_configuration_is_the_inverse_kinematics_of_p0(serial_description):
    s = serial_description["start_configuration"]
    np.testing.assert_allclose(two_link_fk(np.array(s["q_r"]), 0.351, 0.2875), [0.15, -0.45],
                               atol=1e-14)
    np.testing.assert_allclose(s["end_effector"], [0.15, -0.45], atol=1e-14)
    assert 0 < s["q_r"][1] < np.pi


def test_locked_frequencies_solve_the_elastic_eigenproblem(serial_description, serial):
    q0 = _q0(serial_description, serial)
    M = serial.mass_matrix(q0)
    e = serial.e_slice
    w2 = scipy.linalg.eigh(serial.stiffness[e, e], M[e, e], eigvals_only=True)
    np.testing.assert_allclose(serial_description["frequencies_locked_hz"],
                               np.sqrt(w2) / (2 * np.pi), rtol=1e-9)


def test_free_frequencies_are_the_nonzero_modes_of_the_whole_system(serial_description,
                                                                     serial):
    q0 = _q0(serial_description, serial)
    w2 = scipy.linalg.eigh(serial.stiffness, serial.mass_matrix(q0), eigvals_only=True)
    # two rigid-body zero modes (joint coordinates carry no stiffness), then the elastic
    assert np.all(np.abs(w2[:2]) < 1e-6 * w2[2])
    np.testing.assert_allclose(serial_description["frequencies_free_hz"],
                               np.sqrt(w2[2:]) / (2 * np.pi), rtol=1e-7)


def test_freeing_the_joints_raises_every_frequency(serial_description):
    """Eliminating the joint coordinates lowers the effective elastic mass (Schur
    complement <= M_ee), so by Courant-Fischer each free frequency >= the locked one."""
    locked = np.array(serial_description["frequencies_locked_hz"])
    free = np.array(serial_description["frequencies_free_hz"])
    assert np.all(free > locked)


def test_gamma_geometric_is_eq_22(serial_description, serial):
    G = np.array(serial_description["gamma_geometric"])
    np.testing.assert_array_equal(G, geometric_gamma(serial))


@pytest.mark.parametrize("reduction", ["bare", "arm"])
def test_geometric_output_tends_to_lose_relative_degree_with_more_modes(reduction):
    """A torque at the joint does not accelerate the tip of a continuous beam at once, so
    the decoupling matrix of the linearized end-effector output (geometric Gamma) tends to
    singular as shape functions are added: det(H M^-1 B) relative to the collocated
    output's falls by more than a factor 3 per added shape function (to ~5e-6 with 4)."""
    ratios = []
    for modes in (1, 2, 3, 4):
        spec = resolve("serial-paper", modes=modes, reduction=reduction)
        system = spec.build()
        q0, _ = start_configuration(system, spec)
        ratios.append(decoupling_ratio(system, geometric_gamma(system), q0))
    ratios = np.array(ratios)
    assert np.all(ratios > 0) and np.all(ratios[1:] < ratios[:-1] / 3), ratios
    assert ratios[-1] < 1e-5


def test_describe_with_options_and_user_spec():
    d = describe(resolve("serial-paper", modes=3, reduction="arm", elements=8))
    assert d["coordinates"]["n_e"] == 6 and d["reduction"] == "arm" and d["elements"] == 8
    assert all(b["tip_values_at"] == "end of the arm" for b in d["bodies"])
    assert len(d["frequencies_locked_hz"]) == len(d["frequencies_free_hz"]) == 6
    u = describe(EXAMPLE)
    spec = load_spec(EXAMPLE)
    assert u["name"] == spec.name
    np.testing.assert_allclose(u["start_configuration"]["end_effector"],
                               spec.trajectory.start, atol=1e-13)
    assert np.all(np.diff(u["frequencies_locked_hz"]) > 0)


def test_describe_systems_outside_eq_10(tree, tree_spec):
    """No two-arm chain: the start configuration is q_r = 0; prismatic joints: no
    geometric Gamma, with the reason."""
    d = describe(tree_spec)
    assert d["start_configuration"]["q_r"] == [0.0, 0.0, 0.0]
    assert "zero joint coordinates" in d["start_configuration"]["source"]
    assert d["gamma_geometric"] is None and d["decoupling_ratio_geometric"] is None
    assert "prismatic" in d["gamma_geometric_note"]
    assert len(d["frequencies_free_hz"]) == tree.n_e
    assert d["bodies"][0]["modes"] == [] and d["bodies"][0]["tip_values_at"] is None
    np.testing.assert_allclose(d["frequencies_locked_hz"],
                               locked_frequencies(tree, np.zeros(tree.f)))
    assert np.all(np.array(d["frequencies_free_hz"]) > np.array(d["frequencies_locked_hz"]))


def test_frequency_functions_on_a_random_configuration(serial, rng):
    q = np.zeros(serial.f)
    q[:2] = rng.uniform(-np.pi, np.pi, 2)
    lf, ff = locked_frequencies(serial, q), free_frequencies(serial, q)
    assert lf.shape == ff.shape == (serial.n_e,)
    assert np.all(ff > lf)


# ----------------------------------------------------------------------- fidelity
def test_reference_is_converged_in_the_element_count(fidelity_rows):
    full = [r for r in fidelity_rows if r["reduction"] == "full"]
    assert [r["elements"] for r in full] == [16, 32, 64]
    assert full[-1]["reference"] and full[-1]["converged"]
    errs = [r["max_rel_err"] for r in full]
    # the reference row is measured against itself (0 by construction), so only the
    # coarser rows say anything: they converge monotonically towards it
    assert errs[0] >= errs[1] and errs[1] < 1e-4
    assert full[-1]["error_estimate"] < 1e-5


def test_reductions_are_ritz_upper_bounds_and_converge(fidelity_rows):
    for r in fidelity_rows:
        # reduced models and coarser FE models are Ritz approximations: never below
        assert min(r["locked_rel_err"] + r["free_rel_err"]) > -1e-8, r
        assert len(r["locked_hz"]) == len(r["free_hz"]) == 4
        assert r["within_1pct"] == (r["max_rel_err"] < 0.01)
    for red in ("bare", "arm"):
        rows = [r for r in fidelity_rows if r["reduction"] == red]
        assert [r["modes"] for r in rows] == [2, 3, 4, 6]
        errs = [r["max_rel_err"] for r in rows]
        assert all(a > b for a, b in zip(errs, errs[1:], strict=False)), (red, errs)
    paper = [r for r in fidelity_rows if r["paper"]]
    assert len(paper) == 1 and paper[0]["reduction"] == "bare" and paper[0]["modes"] == 2


def test_fidelity_summary_and_markdown(fidelity_rows):
    s = fidelity_summary(fidelity_rows)
    paper = next(r for r in fidelity_rows if r["paper"])
    assert s["paper_max_rel_err"] == paper["max_rel_err"]
    assert s["within_1pct"] == [{"reduction": r["reduction"], "modes": r["modes"]}
                                for r in fidelity_rows
                                if r["reduction"] != "full" and r["within_1pct"]]
    md = fidelity_markdown(fidelity_rows)
    table = [line for line in md.splitlines() if line.startswith("|")]
    assert len(table) == 2 + len(fidelity_rows)
    assert "Paper's choice (2 bare modes per arm)" in md and "Reference:" in md


def test_fidelity_table_accepts_a_spec_factory():
    from relocate.systems import serial_spec

    rows = fidelity_table(lambda: serial_spec(thickness_e1=1.27e-3, elements=4),
                          modes_list=(2,), reductions=("arm",), reference_elements=(4, 8),
                          n_frequencies=2)
    assert [(r["reduction"], r["elements"]) for r in rows] == [("full", 4), ("full", 8),
                                                                ("arm", 4)]
    assert rows[1]["reference"] and len(rows[2]["locked_hz"]) == 2
    # the 1.27 mm arm is stiffer than the default 0.9 mm one
    assert rows[1]["locked_hz"][0] > 1.6


# ---------------------------------------------------------------------------- CLI
def _run(args, cwd):
    return subprocess.run(args, capture_output=True, text=True, cwd=cwd, timeout=120)


def test_describe_json_runs_from_the_installed_package(tmp_path, serial_description):
    res = _run([sys.executable, "-m", "relocate.cli", "describe", "serial-paper", "--json"],
               tmp_path)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert JSON_KEYS <= set(out)
    np.testing.assert_allclose(out["gamma_geometric"], serial_description["gamma_geometric"])
    np.testing.assert_allclose(out["frequencies_locked_hz"],
                               serial_description["frequencies_locked_hz"])
    exe = shutil.which("relocate")
    if exe is None:
        pytest.skip("no `relocate` console script on PATH")
    res = _run([exe, "describe", "serial-paper", "--json"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["total_mass"] == pytest.approx(out["total_mass"])


def test_describe_text_output_of_the_example_file(tmp_path):
    res = _run([sys.executable, "-m", "relocate.cli", "describe", str(EXAMPLE)], tmp_path)
    assert res.returncode == 0, res.stderr
    for text in ("Masses (kg)", "Shape functions", "joints locked", "joints free",
                 "Geometric Gamma", "two_link_example"):
        assert text in res.stdout


def test_describe_bad_spec_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(EXAMPLE.read_text().replace("end: 0.05, mass: 0.40", "end: 0.06, mass: 0.40")
                   .replace("modes: 2", "modes: 0"))
    assert cli.main(["describe", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "modes: Input should be greater than or equal to 1" in err
    assert "bodies.0.parts: Value error, parts overlap" in err
    assert cli.main(["describe", "no-such-preset"]) == 2
    assert "unknown preset" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        cli.main(["describe", "serial-paper", "--modes", "0"])
    assert info.value.code == 2


def test_describe_options_on_the_command_line(capsys):
    assert cli.main(["describe", "serial-paper", "--json", "--modes", "3", "--reduction", "arm",
                     "--elements", "8"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["modes"], out["reduction"], out["elements"]) == (3, "arm", 8)


def test_fidelity_command(capsys):
    args = ["fidelity", "serial-paper", "--modes", "2", "3", "--reference-elements", "8", "16"]
    assert cli.main(args) == 0
    md = capsys.readouterr().out
    assert md.startswith("| reduction |") and "bare (paper)" in md
    assert cli.main(args + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["rows"]) == 2 + 2 * 2 and out["summary"]["reference"]["elements"] == 16
