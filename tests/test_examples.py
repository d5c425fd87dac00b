"""Every case on the two example machines of other proportions (examples/): the serial
cases S1-S3 on examples/two_link.yaml and the parallel cases P1-P4 on
examples/parallel_two_car.yaml, with the swarms the README's commands give, through the
same plant and case runner as the presets. The README's tables of both are pinned to
their printed digits (tests/readme_tables.py; every run gives the same bits, the swarms
are seeded), and the pattern the parallel cases must show holds: every loop closed to
1e-9 m, P4 non-minimum phase and exact to the solver's tolerance, P1 > P2 > P3 > P4."""

from __future__ import annotations

from pathlib import Path

import pytest
from readme_tables import assert_printed, assert_printed_mm, numbers, table_after

from relocate.cases import run_cases
from relocate.plant import make_plant

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: the swarms of the README's commands (``relocate cases FILE --particles N --iters K``
#: [``--seed S``])
TWO_LINK_SWARM = {"particles": 30, "iterations": 12}
TWO_CAR_SWARM = {"particles": 12, "iterations": 4, "seed": 0}
VERDICT = {"minimum phase": "minimum_phase", "non-minimum phase": "non_minimum_phase"}


@pytest.fixture(scope="module")
def two_link():
    plant = make_plant(EXAMPLES / "two_link.yaml")
    names = ["S1", "S2", "S2-0.97", "S3"]
    return {r["case"]: r for r in run_cases(plant, names, swarm=TWO_LINK_SWARM)}


@pytest.fixture(scope="module")
def two_car():
    plant = make_plant(EXAMPLES / "parallel_two_car.yaml")
    names = ["P1", "P2", "P3", "P4"]
    return {r["case"]: r for r in run_cases(plant, names, swarm=TWO_CAR_SWARM)}


def _check_table(marker, rows):
    printed = {row["case"]: row for row in table_after(marker)}
    assert list(printed) == list(rows)
    for name, row in printed.items():
        r = rows[name]
        assert r["verdict"] == VERDICT[row["verdict"]], name
        cell = row["max e_abs (simulation)"]
        if r["max_e_abs_m"] is None:
            assert cell.startswith("no bounded inverse"), (name, r["message"])
            continue
        assert_printed_mm(r["max_e_abs_m"], numbers(cell)[0], what=f"{name} e_abs")
        for v, text in zip(r["peak_input"], numbers(row["peak inputs"]), strict=True):
            assert_printed(v, text, rel=0.01, what=f"{name} peak")


def test_two_link_runs_s1_to_s3(two_link):
    assert list(two_link) == ["S1", "S2", "S2-0.97", "S3"]
    assert two_link["S1"]["status"] == "ok" and two_link["S1"]["verdict"] == "minimum_phase"
    assert two_link["S3"]["status"] == "ok" and two_link["S3"]["verdict"] == "minimum_phase"
    # the optimised output beats the collocated one by an order of magnitude
    assert two_link["S3"]["max_e_abs_m"] < two_link["S1"]["max_e_abs_m"] / 10
    for r in two_link.values():  # a failure is a reported status, never an exception
        assert r["status"] in ("ok", "singular_decoupling"), (r["case"], r["message"])
    _check_table("## The same cases on a two-link arm of other proportions", two_link)


def test_two_car_runs_p1_to_p4_with_the_paper_pattern(two_car):
    assert list(two_car) == ["P1", "P2", "P3", "P4"]
    for r in two_car.values():
        assert r["status"] == "ok", (r["case"], r["message"])
        assert r["max_constraint_residual"] < 1e-9, r["case"]
    assert two_car["P1"]["verdict"] == two_car["P2"]["verdict"] == "minimum_phase"
    assert two_car["P3"]["verdict"] == two_car["P4"]["verdict"] == "non_minimum_phase"
    # P4 tracks the exact end-effector: its inverse model's error is the BVP's tolerance
    assert two_car["P4"]["max_e_inverse_m"] < 1e-9
    e = [two_car[n]["max_e_abs_m"] for n in ("P1", "P2", "P3", "P4")]
    assert e[0] > e[1] > e[2] > e[3], e
    _check_table("## The same cases on a two-car machine of other proportions", two_car)
