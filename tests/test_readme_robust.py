"""Pins docs/results.md's section "Sensitivity and robust relocation": the engine's
replay of the nominal S3 optimum's feedforward at payload x0.8 and x1.2 on the quadratic
model, against the project's prediction of the varied machines (batched: the batched
simulation equals Plant.simulate to 2e-10, tests/test_sensitivity.py), with the joint PID
and open loop. The section's tables on the linear kinematics (the payload tables of the
nominal and robust outputs, of P4 and of the robust weights, the engine's replay on the
linear model) are retired: they no longer describe the product.

The output is printed in the document (5 decimals); the table is computed from it, so it
is recomputed here exactly."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from readme_tables import assert_printed, documents_text, numbers, table_after

from relocate.plant import make_plant
from relocate.simulation.ensemble import Feedforwards, simulate_rows
from relocate.systems.variation import vary_spec

SECTION = "# Sensitivity and robust relocation"


def _outputs() -> dict:
    text = documents_text()
    start = text.index(SECTION)
    block = re.search(r"```json\n(.*?)\n```", text[start:], re.S).group(1)
    return {k: np.array(v, float) for k, v in json.loads(block).items()}


@pytest.mark.slow
def test_engine_replay_of_the_varied_payload_on_the_quadratic_model(tmp_path):
    """The table of the quadratic model: the nominal output's feedforward inverted on it,
    the varied machines' prediction on it, and the engine's replay; the prediction is
    within the 20 % asked for."""
    plant = make_plant("serial", kinematics="quadratic")
    inv = plant.invert({"gamma": _outputs()["nominal"].tolist()}, "classical")
    assert inv.ok, inv.message
    ratios = _check_engine_validation(plant, inv, "Validation on the quadratic model",
                                      tmp_path)
    assert all(abs(r - 1) <= 0.2 for r in ratios)


def _check_engine_validation(plant, inv, marker, tmp_path):
    """The table after ``marker``: the project's prediction (the varied machines under
    ``inv``'s feedforward, batched) and the engine's replay (relocate verify of the
    varied spec), with the PID and open loop; returns the ratios."""
    from relocate.report import write_csv
    from relocate.verify.feedforward import read_feedforward
    from relocate.verify.report import verify_feedforward

    csv = write_csv(tmp_path / "s3.csv", plant.columns(inv, plant.simulate(inv)))
    rows = table_after(marker)
    factors = [float(r["payload factor"]) for r in rows]
    systems = [vary_spec(plant.spec, "payload", f).build() for f in factors]
    n = len(systems)
    ff = Feedforwards.of([inv])
    open_loop = simulate_rows(systems, ff, np.arange(n), np.zeros(n, int), plant.trajectory,
                              feedback=False).max_e_abs
    pid = simulate_rows(systems, ff, np.arange(n), np.zeros(n, int),
                        plant.trajectory).max_e_abs
    ratios = []
    for j, (r, f) in enumerate(zip(rows, factors, strict=True)):
        spec = vary_spec(plant.spec, "payload", f)
        out = verify_feedforward(spec, read_feedforward(csv, spec))
        engine = {"PID": out["pid"]["max_e_abs_m"], "open loop": out["open_loop"]["max_e_abs_m"]}
        project = {"PID": pid[j], "open loop": open_loop[j]}
        for key in ("PID", "open loop"):
            assert_printed(project[key], numbers(r[f"project, {key}"])[0], scale=1e3,
                           what=f"project, {key} at x{f}")
            assert_printed(engine[key], numbers(r[f"engine, {key}"])[0], scale=1e3,
                           what=f"engine, {key} at x{f}")
            ratios.append(project[key] / engine[key])
            assert_printed(ratios[-1], numbers(r[f"project / engine, {key}"])[0],
                           what=f"ratio at x{f}")
    return ratios
