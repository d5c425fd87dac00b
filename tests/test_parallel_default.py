"""The README's table of cases P1-P4 on the default model (preset ``parallel``: 6 + 3
``arm`` modes, quadratic kinematics; ``relocate cases parallel``) and P4's replay in the
independent engine (issue 14 B's goal of 0.03 mm; the replay from the nightly check's
reference, entry engine-P4-parallel).

A file of its own beside tests/test_parallel_cases.py (the same cases on the linear
kinematics, with the paper's pattern), so that the two run on different workers.

Tolerances: the printed precision (tests/readme_tables.py). P2 takes the weights the
README prints (6 decimals) from the case's 100 x 50 swarm, seed 1 (166 s, not rerun;
the swarm on the quadratic model is compared with the batched reference in
tests/test_weights_compiled.py). P4's error is the servo solver's noise (1.6e-8 mm),
checked to SOLVER_NOISE_REL. The loop closes to the simulation's Newton tolerance
(1e-12 m; the linear model's closure is exact to rounding).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from readme_tables import (
    assert_parallel_case_table,
    assert_printed,
    documents_text,
    numbers,
    table_after,
)

from relocate.cases import solve_case
from relocate.plant import LoopPlant

#: the README's marker of the default model's table
TABLE = "On the default model (6 + 3 `arm` modes, quadratic kinematics)"
#: constraint residuals demanded along the default model's trajectories (m): the
#: simulation's Newton tolerance on the quadratic loop is 1e-12 m
RESIDUAL = 1e-11


@pytest.fixture(scope="module")
def plant():
    return LoopPlant()


@pytest.fixture(scope="module")
def runs(plant):
    """P1-P4 on the default model as ``relocate cases parallel`` runs them, P2 from its
    printed weights."""
    text = " ".join(documents_text().split())
    head = text.index("the default model's P2 weights ") + len("the default model's P2 weights ")
    weights = [float(v) for v in numbers(text[head:text.index(" from the case's swarm", head)])]
    assert len(weights) == 6
    out = {name: solve_case(name, plant) for name in ("P1", "P3", "P4")}
    out["P2"] = solve_case("P2", plant, output={"weights": weights})
    return out


def test_default_parallel_case_table(plant, runs):
    """Every number of the table at its printed precision, P1/P2 = 7.6 and P3 less than
    half the linear kinematics' P3 (its table below it)."""
    assert plant.spec.kinematics == "quadratic"
    assert_parallel_case_table(table_after(TABLE), runs, RESIDUAL)
    e = {name: run.summary["max_e_abs_m"] for name, run in runs.items()}
    assert_printed(e["P1"] / e["P2"], "7.6", what="P1 / P2")
    linear = {r["case"]: r for r in table_after("The same cases on the linear kinematics")}
    assert e["P3"] < 0.5e-3 * float(numbers(linear["P3"]["max e_abs (simulation)"])[0])
    for name, run in runs.items():
        assert np.max(run.inverse.loop_residual) < RESIDUAL, name


def test_p2_swarm_at_reduced_size():
    """Case P2's weights swarm at reduced size (10 x 5, seed 1: the code path of the full
    100 x 50 swarm whose weights the README prints, pinned by the nightly ``relocate cases
    --check``, entry P2-parallel) against its reference
    (relocate/cases/reference/P2-parallel-reduced.json)."""
    from relocate.cases.check import check, load_reference

    assert check(["P2-parallel-reduced"]).mismatches == []
    text = " ".join(documents_text().split())
    head = text.index("the default model's P2 weights ") + len("the default model's P2 weights ")
    printed = numbers(text[head:text.index(" from the case's swarm", head)])
    for w, t in zip(load_reference("P2-parallel")["values"]["weights"], printed, strict=True):
        assert_printed(w, t, what="P2 weight")


def test_p4_replayed_in_the_engine_within_the_goal(runs):
    """P4 (w = 1, servo-constraints, stable inversion) on the quadratic model: its
    end-effector error is at the Newton tolerance of the servo-constraints (measured
    1.4e-12 m), where the linear output left 6.8e-5 m (the foreshortening); and the
    engine replays its feedforward within the issue's 0.03 mm, as the documents print
    (8 ANCF elements, 1e-4 s, open loop and with the car PID): the replay, a verify job
    of P4, is pinned at full size by the nightly ``relocate cases --check`` (entry
    engine-P4-parallel), whose reference is compared here."""
    from relocate.cases.check import load_reference

    inv = runs["P4"].inverse
    assert inv.ok, inv.message
    assert inv.info["residual_ends"] <= 1e-11
    assert np.max(inv.e_abs) < 1e-10
    assert np.max(inv.loop_residual) < 1e-11
    assert np.max(inv.output_residual) < 1e-11
    reference = load_reference("engine-P4-parallel")
    assert reference["run"]["request"]["output"] == "exact"
    out = reference["values"]
    assert out["status"] == "ok"
    text = " ".join(documents_text().split())
    m = re.search(r"engine ([\d.]+) mm open loop and ([\d.]+) mm with the car PID \(goal "
                  r"0\.03 mm", text)
    assert m, "the documents' sentence on P4's replay on the quadratic model"
    for key, printed in (("engine_open_loop_m", m[1]), ("engine_pid_m", m[2])):
        e = out[key]
        assert_printed(e, printed, scale=1e3, what=f"P4 quadratic, {key}")
        assert e <= 0.03e-3  # the goal
