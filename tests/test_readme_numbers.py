"""Every number of the README's serial result tables, recomputed and compared with what
the README prints (tests/readme_tables.py reads the tables): the fidelity table
(``relocate fidelity serial``), the geometric Gamma against the paper's Eq. (22), the
case table S1-S3 (``relocate cases serial``) and command 1's printout (the S3 swarm).
The parallel case table is pinned in tests/test_parallel_cases.py, beside its fixtures.

Tolerances. A number is compared at the precision the README prints it with (half a unit
of its last digit), which is wider than every spread measured under refinement and across
runs, and narrower than any regression worth the name:

- max e_abs of S1, S2-0.97 and S3's Gamma: halving the BVP tolerance and the u_d grid and
  tightening the simulation's rtol from 1e-8 to 1e-9 moves them by 1.1e-10, 8.1e-11 and
  9.7e-9 relative; repeated runs give the same bits (the swarm is seeded);
- peak inputs: S1's and S2-0.97's move by < 1e-10 relative under that refinement, S3's
  T2 by 0.6 % (0.1506 -> 0.1515 N m: the peak of u_d + PID sits on a fast transient), so
  S3's peaks are checked to 1 %;
- frequencies: the 64-element reference is converged to 8e-7 % (README), far below the
  printed 0.01 Hz and 0.001 %;
- the geometric Gamma: 16 -> 32 elements per part moves its entries by up to 9e-4
  (88.8991 -> 88.8982), below the printed 3 decimals' 5e-4 only at 16 elements, the
  preset's count, which is what the README states.
"""

from __future__ import annotations

import numpy as np
import pytest
from readme_tables import assert_printed, numbers, table_after

from relocate.cases import CASES, run_case
from relocate.outputs import geometric_gamma

GAMMA_PAPER = np.array([[25.779, 47.552, 0.0, 0.0], [13.500, 88.897, 32.316, 39.470]])
VERDICT = {"minimum phase": "minimum_phase", "non-minimum phase": "non_minimum_phase"}


def _matrix_after(marker: str, text: str) -> np.ndarray:
    """The first [[...], [...]] after ``marker`` in ``text`` (a 2-row matrix)."""
    i = text.index(marker) + len(marker)
    j = text.index("]]", i) + 2
    return [numbers(row) for row in text[text.index("[[", i):j].split("], [")]


@pytest.fixture(scope="module")
def readme_text():
    from readme_tables import README

    return " ".join(README.read_text().split())  # line breaks inside sentences removed


@pytest.fixture(scope="module")
def serial_cases():
    """``relocate cases serial`` (S1, S2, S2* with its search, S2-0.97, S3 with its
    100 x 50 swarm, seed 1)."""
    return {name: run_case(name) for name in ("S1", "S2", "S2*", "S2-0.97", "S3")}


# ------------------------------------------------------------------ Eq. (22)
def test_geometric_gamma_is_the_readmes_and_within_0_56_percent_of_eq_22(serial,
                                                                         readme_text):
    G = geometric_gamma(serial)
    printed = _matrix_after("The geometric Gamma of the serial preset", readme_text)
    for i, row in enumerate(printed):
        for j, text in enumerate(row):
            assert_printed(G[i, j], text, what=f"Gamma[{i}, {j}]")
    nz = GAMMA_PAPER != 0
    assert np.all(G[~nz] == 0)
    rel = np.abs(G[nz] / GAMMA_PAPER[nz] - 1)
    # README: "largest difference 0.56 %, in the arm-2 entries"
    assert_printed(100 * rel.max(), "0.56", what="largest difference to Eq. (22) (%)")
    assert np.argmax(rel) in (4, 5)  # the row-2 arm-2 entries, Gamma_23 and Gamma_24


# ------------------------------------------------------------------ fidelity table
def _row_key(row: dict) -> tuple:
    red = row["reduction"].split()[0]
    per_part = row["shape functions per part"]
    return red, (None if red == "full" else int(per_part)), int(row["elements per part"])


def test_fidelity_table(fidelity_rows):
    printed = table_after("### The model: fidelity of the reduction")
    computed = {(r["reduction"], r["modes"], r["elements"]): r for r in fidelity_rows}
    assert len(printed) == len(computed) == 11
    for row in printed:
        r = computed[_row_key(row)]
        for col, key in (("locked f (Hz)", "locked_hz"), ("free f (Hz)", "free_hz")):
            for v, text in zip(r[key], numbers(row[col]), strict=True):
                assert_printed(v, text, what=f"{_row_key(row)} {col}")
        for col, key in (("locked err (%)", "locked_rel_err"), ("free err (%)", "free_rel_err")):
            for v, text in zip(r[key], numbers(row[col]), strict=True):
                assert_printed(100 * v, text, what=f"{_row_key(row)} {col}")
        assert int(row["elastic coords"]) == r["coordinates"]
        assert (row["within 1 %"] == "yes") == r["within_1pct"]
        # max err (%) is printed to 2 significant digits
        assert_printed(100 * r["max_rel_err"], row["max err (%)"],
                       rel=0.05 if r["max_rel_err"] > 0 else 0.0,
                       what=f"{_row_key(row)} max err")


# ------------------------------------------------------------------ cases S1-S3
def test_serial_case_table(serial_cases):
    printed = {row["case"]: row for row in table_after("### Serial manipulator: cases S1-S3")}
    assert list(printed) == ["S1", "S2", "S2*", "S2-0.97", "S3"] == [c for c in CASES if
                                                                     c in printed]
    for name, row in printed.items():
        r = serial_cases[name]
        assert r["verdict"] == VERDICT[row["verdict"]], name
        assert r["method"] == row["inversion"], name
        cell = row["max e_abs (simulation)"]
        if name == "S2":  # no bounded inverse: no error and no inputs to report
            assert "no bounded inverse" in cell and r["status"] == "singular_decoupling"
            assert r["max_e_abs_m"] is None and row["peak T1, T2 (N m)"] == "-"
            continue
        assert r["status"] == "ok", (name, r["message"])
        if name == "S2*":  # the found output, as the output cell names it
            found = r["nearest"]["found"]
            entry, move, dist = numbers(row["output"])
            assert found["entry"] == [int(c) for c in entry]
            assert_printed(100 * found["move"], move, what="S2* move (%)")
            assert_printed(found["distance"], dist, what="S2* distance")
        assert cell.endswith(" mm")
        assert_printed(r["max_e_abs_m"], numbers(cell)[0], scale=1e3, what=f"{name} e_abs")
        for v, text in zip(r["peak_input"], numbers(row["peak T1, T2 (N m)"]), strict=True):
            assert_printed(v, text, rel=0.01 if name == "S3" else 0.0, what=f"{name} peak")


def test_s2_stalls_where_the_readme_says(serial_cases):
    """README: the continuation stalls at 6.8 % of the path."""
    info = serial_cases["S2"]["inversion"]
    assert_printed(100 * info["lambda_reached"], "6.8", what="S2 stall (% of the path)")
    assert "decoupling matrix" in serial_cases["S2"]["message"]


def test_s2_097_and_s3_factors_over_s1(serial_cases):
    """README: S2-0.97 is 94 times better than S1, S3 109 times."""
    s1 = serial_cases["S1"]["max_e_abs_m"]
    assert_printed(s1 / serial_cases["S2-0.97"]["max_e_abs_m"], "94", what="S1/S2-0.97")
    assert_printed(s1 / serial_cases["S3"]["max_e_abs_m"], "109", what="S1/S3")


def test_command_1_printout(serial_cases, readme_text):
    """Command 1 (``relocate optimize serial --particles 100 --iters 50 --seed 1``) is
    the swarm of case S3: its best f (the inverse model's max e, Eq. (21)), the margin
    and the optimum's Gamma as the README prints them."""
    s3 = serial_cases["S3"]
    head = readme_text.index("best f = ")
    f_text, margin_text = numbers(readme_text[head:head + 120])[:2]
    assert_printed(s3["max_e_inverse_m"], f_text, scale=1e3, what="best f (mm)")
    assert_printed(s3["margin"], margin_text, what="largest Re of the zero dynamics")
    printed = _matrix_after("after 50 iterations", readme_text)
    for i, row in enumerate(printed):
        for j, text in enumerate(row):
            assert_printed(s3["Gamma"][i][j], text, what=f"Gamma*[{i}, {j}]")


def test_fidelity_notes_of_the_presets(readme_text):
    """README (engine verification, in jobs): every result carries the model's fidelity
    note; the serial preset's 2 bare modes are 40.4 % off the unreduced FE model (the
    fidelity table's bare-2 row, to its printed digits), the parallel preset's 6 + 3
    `arm` modes 0.18 %."""
    from relocate.plant import make_plant

    head = readme_text.index("the largest error of the 4 lowest locked and free")
    # "... the 4 lowest ...: 40.4 % for the serial preset's 2 bare modes, 0.18 % ..."
    nums = numbers(readme_text[head:head + 260])
    serial_text, parallel_text = nums[1], nums[3]
    assert_printed(100 * make_plant("serial").fidelity_note()["max_frequency_error"],
                   serial_text, what="serial preset's frequency error (%)")
    assert_printed(100 * make_plant("parallel").fidelity_note()["max_frequency_error"],
                   parallel_text, what="parallel preset's frequency error (%)")


def test_engine_verification_of_s1(tmp_path):
    """The S1 row of the README's verification table: the project's prediction and the
    independent engine's replay (8 ANCF elements per elastic part, 1e-4 s steps, the
    README's settings; a ``verify`` job), open loop and with the joint PID. Refining the
    engine moves S3's open-loop figure by 2e-5 relative (4 -> 8 -> 16 elements,
    README), below the printed digits."""
    from relocate.tasks import run_task

    result = run_task({"kind": "verify", "system": "serial", "output": "rigid",
                       "method": "classical"}, tmp_path)
    row = next(r for r in table_after("### Verification in an independent engine")
               if r["case"] == "S1")
    predicted = numbers(row["project's prediction (its simulation, PID)"])[0]
    open_loop = numbers(row["engine, open loop: max e_abs (e_ip, e_op)"])
    assert_printed(result["max_e_abs_m"], predicted, scale=1e3, what="S1 predicted")
    assert_printed(result["engine_open_loop_m"], open_loop[0], scale=1e3, what="S1 engine")
    ol = result["verify"]["open_loop"]
    assert_printed(ol["max_e_ip_m"], open_loop[1], scale=1e3, what="S1 engine e_ip")
    assert_printed(ol["max_e_op_m"], open_loop[2], scale=1e3, what="S1 engine e_op")
    assert_printed(result["engine_pid_m"], numbers(row["engine, with PID"])[0], scale=1e3,
                   what="S1 engine with PID")
