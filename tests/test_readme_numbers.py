"""Every number of the README's serial result tables, recomputed and compared with what
the README prints (tests/readme_tables.py reads the tables): the fidelity table
(``relocate fidelity serial``), the geometric Gamma against the paper's Eq. (22) (on
``serial-paper``, the paper's 2 bare modes per arm) and the default model's, the case
tables S1-S3 on the default model (``relocate cases serial``, 3 ``arm`` modes per part,
quadratic kinematics), on its reduction with linear kinematics (``--kinematics linear``)
and on the paper's model (``relocate cases serial-paper``), command 1's printout (the
default S3 swarm). The engine verification tables are pinned in tests/test_readme_engine.py,
the parallel case table in tests/test_parallel_cases.py, beside its fixtures.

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
from readme_tables import assert_nearest_row, assert_printed, numbers, table_after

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
    from readme_tables import documents_text

    return " ".join(documents_text().split())  # line breaks inside sentences removed


SERIAL_CASES = ("S1", "S2", "S2-0.97")

#: the README's serial case tables: the default model (preset ``serial``: 3 ``arm`` modes
#: per part, quadratic kinematics), the same reduction on the linear kinematics
#: (``--kinematics linear``) and the paper's model (``serial-paper``): table key ->
#: (system, kinematics override, the README's marker of the table, the row of the
#: nearest-invertible table that gives S2*'s bracket)
SERIAL_MODELS = {
    "serial": ("serial", None, "On the default model (3 `arm` modes per elastic part",
               "arm 3 (quadratic)"),
    "serial-linear": ("serial", "linear", "(`relocate cases serial --kinematics linear`), on which",
                      "arm 3 (linear)"),
    "serial-paper": ("serial-paper", None, "On the paper's model (`relocate cases", None),
}


def _serial_cases(key: str, s3_case) -> dict:
    """``relocate cases`` on one of SERIAL_MODELS: S1, S2, S2-0.97, S3 at its 100 x 50
    swarm's optimum, seed 1 (the nightly check's reference; shared, conftest; on the
    linear kinematics S3's row is the reference's own, pinned at full size by the nightly
    ``relocate cases --check``, entry S3-serial-linear), and S2* from the bracket its
    search ended with (the search itself, 14.5 min or more on these models, is not rerun:
    tests/test_nearest.py runs it on the paper's model and checks the brackets)."""
    system, kinematics, _, bracket = SERIAL_MODELS[key]
    cases = {name: run_case(name, system, kinematics=kinematics) for name in SERIAL_CASES}
    if kinematics == "linear":
        from readme_tables import reference_result

        cases["S3"] = {**reference_result("S3-serial-linear"), "method": CASES["S3"].method}
    else:
        cases["S3"] = s3_case(system, kinematics)
    cases["S2*"] = _s2_star_from_its_bracket(system, kinematics, bracket)
    return cases


@pytest.fixture(scope="module")
def serial_cases(s3_case):
    """The cases on the default model (``relocate cases serial``)."""
    return _serial_cases("serial", s3_case)


@pytest.fixture(scope="module")
def linear_cases(s3_case):
    """The cases on the default reduction with linear kinematics (``relocate cases serial
    --kinematics linear``)."""
    return _serial_cases("serial-linear", s3_case)


@pytest.fixture(scope="module")
def paper_cases(s2_star_paper, s3_case):
    """``relocate cases serial-paper``: the same cases on the paper's model, S3 and S2*
    with its search shared with other files (conftest)."""
    return {**{name: run_case(name, "serial-paper") for name in SERIAL_CASES},
            "S3": s3_case("serial-paper"), "S2*": s2_star_paper}


@pytest.fixture(scope="module")
def cases_of(serial_cases, linear_cases, paper_cases):
    return {"serial": serial_cases, "serial-linear": linear_cases,
            "serial-paper": paper_cases}


def _s2_star_from_its_bracket(system: str, kinematics: str | None, reduction: str) -> dict:
    """Case S2*'s summary on ``system`` (with ``kinematics``) from the README's
    nearest-invertible table's entry row of ``reduction``: the found entry move (printed
    to its bisection digits) inverted and simulated as the case does, with the row's
    distance and errors, and the other end of the bracket not invertible (the row's
    check, done here once instead of in tests/test_nearest.py as well)."""
    from relocate.plant import make_plant

    row = next(r for r in table_after("# S2: the nearest invertible output")
               if r["reduction"] == reduction and r["family"] == "entry")
    entry, move = numbers(row["found"])
    plant = make_plant(system, kinematics=kinematics)
    G0 = plant.gamma("geometric")
    G, inv, sim = assert_nearest_row(plant, row)
    summary = {"case": "S2*", **plant.summary(inv, sim)}
    summary["nearest"] = {"found": {
        "entry": [int(c) for c in entry], "move": float(move) / 100,
        "distance": float(np.linalg.norm(G - G0) / np.linalg.norm(G0))}}
    return summary


# ------------------------------------------------------------------ Eq. (22)
def test_geometric_gamma_is_the_readmes_and_within_0_56_percent_of_eq_22(serial,
                                                                         readme_text):
    G = geometric_gamma(serial)  # conftest: the paper's model, serial-paper
    printed = _matrix_after("The geometric Gamma on the paper's model", readme_text)
    for i, row in enumerate(printed):
        for j, text in enumerate(row):
            assert_printed(G[i, j], text, what=f"Gamma[{i}, {j}]")
    nz = GAMMA_PAPER != 0
    assert np.all(G[~nz] == 0)
    rel = np.abs(G[nz] / GAMMA_PAPER[nz] - 1)
    # README: "largest difference 0.56 %, in the arm-2 entries"
    assert_printed(100 * rel.max(), "0.56", what="largest difference to Eq. (22) (%)")
    assert np.argmax(rel) in (4, 5)  # the row-2 arm-2 entries, Gamma_23 and Gamma_24


def test_geometric_gamma_of_the_default_model(readme_text):
    from relocate.plant import make_plant

    G = geometric_gamma(make_plant("serial").system)
    assert G.shape == (2, 6)
    for marker in ("On the default model (`relocate describe serial`",
                   "geometric Gamma of this model is"):
        printed = _matrix_after(marker, readme_text)
        for i, row in enumerate(printed):
            for j, text in enumerate(row):
                assert_printed(G[i, j], text, what=f"default Gamma[{i}, {j}] ({marker})")


# ------------------------------------------------------------------ fidelity table
def _row_key(row: dict) -> tuple:
    red = row["reduction"].split()[0]
    per_part = row["shape functions per part"]
    return red, (None if red == "full" else int(per_part)), int(row["elements per part"])


def test_fidelity_table(fidelity_rows):
    printed = table_after("# The model: fidelity of the reduction")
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
@pytest.mark.parametrize("system", list(SERIAL_MODELS))
def test_serial_case_table(cases_of, system):
    printed = {row["case"]: row for row in table_after(SERIAL_MODELS[system][2])}
    assert list(printed) == ["S1", "S2", "S2*", "S2-0.97", "S3"] == [c for c in CASES if
                                                                     c in printed]
    for name, row in printed.items():
        r = cases_of[system][name]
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


@pytest.mark.parametrize("system, stall", [("serial", "14.3"), ("serial-linear", "1.4"),
                                           ("serial-paper", "6.8")])
def test_s2_stalls_where_the_readme_says(cases_of, system, stall):
    """README: the continuation stalls at 14.3 % of the path on the default model, at
    1.4 % on its reduction with linear kinematics, at 6.8 % on the paper's model."""
    info = cases_of[system]["S2"]["inversion"]
    assert_printed(100 * info["lambda_reached"], stall, what="S2 stall (% of the path)")
    assert "decoupling matrix" in cases_of[system]["S2"]["message"]
    if system == "serial":  # "where the decoupling matrix's sigma_min/sigma_max falls to 4.5e-5"
        assert "sigma_min/sigma_max 4.5e-05 " in cases_of[system]["S2"]["message"]


@pytest.mark.parametrize("system, s2, s3", [("serial", "93", "83"),
                                            ("serial-linear", "96", "80"),
                                            ("serial-paper", "94", "109")])
def test_s2_097_and_s3_factors_over_s1(cases_of, system, s2, s3):
    """README: S2-0.97 is 96 times better than S1, S3 80 times on the default reduction
    with linear kinematics (93 and 83 times on the default model, 94 and 109 on the
    paper's model)."""
    c = cases_of[system]
    s1 = c["S1"]["max_e_abs_m"]
    assert_printed(s1 / c["S2-0.97"]["max_e_abs_m"], s2, what="S1/S2-0.97")
    assert_printed(s1 / c["S3"]["max_e_abs_m"], s3, what="S1/S3")
    # the orderings the README states: S2-0.97 < S3 on the default reduction (both
    # kinematics), S3 < S2-0.97 on the paper's model
    assert (c["S2-0.97"]["max_e_abs_m"] < c["S3"]["max_e_abs_m"]) == (system != "serial-paper")


@pytest.mark.parametrize("options, stall", [({"modes": 3, "reduction": "bare"}, "1.2"),
                                            ({"modes": 2, "reduction": "arm"}, "8.8")])
def test_s2_stalls_with_other_reductions(options, stall):
    """README: S2 also stalls with 3 bare shape functions per arm (at 1.2 % of the path)
    and with 2 ``arm`` modes (8.8 %)."""
    r = run_case("S2", "serial-paper", **options, simulate=False)
    assert r["status"] == "singular_decoupling", r["message"]
    assert_printed(100 * r["inversion"]["lambda_reached"], stall, what=f"S2 {options}")


def test_serial_1_27_s1_and_s2(readme_text):
    """README: on ``serial-1.27`` (default reduction, linear kinematics) S1 misses by
    24.2 mm and S2 stalls at 5.5 % of the path."""
    s1, s2 = (run_case(n, "serial-1.27", kinematics="linear") for n in ("S1", "S2"))
    assert_printed(s1["max_e_abs_m"], "24.2", scale=1e3, what="serial-1.27 S1")
    assert s2["status"] == "singular_decoupling"
    assert_printed(100 * s2["inversion"]["lambda_reached"], "5.5", what="serial-1.27 S2")


def test_command_1_printout(serial_cases, linear_cases, readme_text):
    """Command 1 (``relocate optimize serial --particles 100 --iters 50 --seed 1``) is
    the swarm of case S3 on the default model: its best f (the inverse model's max e,
    Eq. (21)), the margin and the optimum's Gamma as the README prints them; and the
    same swarm's best f on the linear kinematics, which the text beside it names."""
    s3 = serial_cases["S3"]
    assert (s3["reduction"], s3["modes"]) == ("arm", 3)
    head = readme_text.index("(`--kinematics linear`) gives best f = ")
    assert_printed(linear_cases["S3"]["optimization"]["best_cost_m"],
                   numbers(readme_text[head + 20:head + 60])[0], scale=1e3,
                   what="best f on the linear kinematics (mm)")
    head = readme_text.index("best f = ")
    f_text, margin_text = numbers(readme_text[head:head + 120])[:2]
    assert_printed(s3["max_e_inverse_m"], f_text, scale=1e3, what="best f (mm)")
    assert_printed(s3["margin"], margin_text, what="largest Re of the zero dynamics")
    printed = _matrix_after("after 50 iterations", readme_text)
    for i, row in enumerate(printed):
        for j, text in enumerate(row):
            assert_printed(s3["Gamma"][i][j], text, what=f"Gamma*[{i}, {j}]")


def test_s3_swarm_at_reduced_size_and_the_full_references(serial_cases, paper_cases):
    """The swarm of case S3 at reduced size (10 x 5, seed 1: the code path of the full 100
    x 50 swarm, swarm, criterion, inversion and simulation, in seconds) against its
    reference (relocate/cases/reference/S3-serial-reduced.json); the full swarms' optima,
    pinned by the nightly ``relocate cases --check``, are the optima of the criterion
    recomputed here: their best f is the recomputed inverse model's max e (Eq. (21)), to
    the criterion's own integration (its compiled step 2 against the inverse model's
    DOP853 at rtol 1e-8: measured 3e-8 relative on ``serial``)."""
    from relocate.cases.check import check, load_reference

    assert check(["S3-serial-reduced"]).mismatches == []
    for name, cases in (("S3-serial", serial_cases), ("S3-serial-paper", paper_cases)):
        best = load_reference(name)["values"]["optimization.best_cost_m"]
        assert cases["S3"]["max_e_inverse_m"] == pytest.approx(best, rel=1e-6), name


def test_the_papers_model_s3(paper_cases, readme_text):
    """README: ``relocate optimize serial-paper ...`` gives best f = 1.0626 mm, and the
    Gamma and margin printed under the serial-paper case table."""
    s3 = paper_cases["S3"]
    head = readme_text.index("relocate optimize serial-paper --particles 100")
    f_text = numbers(readme_text[head:head + 200])[3]
    assert_printed(s3["max_e_inverse_m"], f_text, scale=1e3, what="paper best f (mm)")
    marker = "S3's Gamma on the paper's model:"
    printed = _matrix_after(marker, readme_text)
    for i, row in enumerate(printed):
        for j, text in enumerate(row):
            assert_printed(s3["Gamma"][i][j], text, what=f"paper Gamma*[{i}, {j}]")
    tail = readme_text[readme_text.index(marker):]
    margin = numbers(tail[tail.index("largest Re"):])[0]
    assert_printed(s3["margin"], margin, what="paper S3 margin")


def test_fidelity_notes_of_the_presets(readme_text):
    """README (engine verification, in jobs): every result carries the model's fidelity
    note; the serial preset's 3 ``arm`` modes are 0.044 % off the unreduced FE model,
    ``serial-paper``'s 2 bare modes 40.4 % (the fidelity table's rows, to their printed
    digits), the parallel preset's 6 + 3 ``arm`` modes 0.18 %."""
    from relocate.plant import make_plant

    head = readme_text.index("the largest error of the 4 lowest locked and free")
    # "...: 0.044 % for the serial preset's 3 `arm` modes, 40.4 % for `serial-paper`'s 2
    # bare modes, 0.18 % for the parallel preset's 6 + 3 `arm` modes"
    nums = numbers(readme_text[head:head + 300])
    for system, text in (("serial", nums[1]), ("serial-paper", nums[3]),
                         ("parallel", nums[5])):
        assert_printed(100 * make_plant(system).fidelity_note()["max_frequency_error"],
                       text, what=f"{system}'s frequency error (%)")
