"""Pins the README section "Sensitivity and robust relocation" (issue 16): the error of
the nominal S3 optimum's and the robust output's feedforward against the payload, both
with the joint PID, and the engine's replay of the nominal optimum at payload x0.8 and
x1.2.

The two outputs are printed in the README (5 decimals); the tables are computed from
those printed Gammas, so they are recomputed here exactly (one batch of 2 x 8 rows: the
batched simulation equals Plant.simulate to 2e-10, tests/test_sensitivity.py)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from readme_tables import assert_printed, assert_printed_mm, documents_text, numbers, table_after

from relocate.plant import make_plant
from relocate.simulation.ensemble import Feedforwards, simulate_rows
from relocate.systems.variation import vary_spec

SECTION = "# Sensitivity and robust relocation"


def _outputs() -> dict:
    text = documents_text()
    start = text.index(SECTION)
    block = re.search(r"```json\n(.*?)\n```", text[start:], re.S).group(1)
    return {k: np.array(v, float) for k, v in json.loads(block).items()}


@pytest.fixture(scope="module")
def plant():
    return make_plant("serial", kinematics="linear")  # arm x 3, as the tables were made


@pytest.fixture(scope="module")
def inverses(plant):
    out = {}
    for name, G in _outputs().items():
        inv = plant.invert({"gamma": G.tolist()}, "classical")
        assert inv.ok, name
        out[name] = inv
    return out


@pytest.mark.slow
def test_payload_table(plant, inverses):
    rows = table_after("Error against the payload")
    factors = [float(r["payload factor"]) for r in rows]
    systems = [vary_spec(plant.spec, "payload", f).build() for f in factors]
    names = list(inverses)
    res = simulate_rows(systems, Feedforwards.of([inverses[n] for n in names]),
                        np.tile(np.arange(len(systems)), len(names)),
                        np.repeat(np.arange(len(names)), len(systems)), plant.trajectory)
    e = res.max_e_abs.reshape(len(names), len(systems))
    columns = {"nominal": "nominal S3 optimum", "robust": "robust output"}
    for i, name in enumerate(names):
        for j, r in enumerate(rows):
            assert_printed(e[i, j], numbers(r[columns[name]])[0], scale=1e3,
                           what=f"{name} at payload x{factors[j]}")
    # the claims of the text: the worst case over +/-20 %, and the price at nominal
    within = [j for j, f in enumerate(factors) if 0.8 - 1e-9 <= f <= 1.2 + 1e-9]
    nominal = factors.index(1.0)
    worst = e[:, within].max(axis=1)
    assert worst[1] < worst[0] and e[1, nominal] > e[0, nominal]


def test_margins_of_the_two_outputs(plant):
    """"moves the zero dynamics' largest real part from -2.05 to -2.25 1/s"."""
    from relocate.zero_dynamics import analyze

    text = documents_text()
    claim = re.search(r"largest real part from (-[\d.]+) to (-[\d.]+) 1/s", text)
    for G, printed in zip(_outputs().values(), claim.groups(), strict=True):
        assert_printed(analyze(plant.system, G, plant.rest_outputs()).margin, printed)


@pytest.mark.slow
def test_parallel_payload_table():
    from relocate.sensitivity import sensitivity

    rows = table_after("| payload factor | P4 (w = 1, stable) |")
    factors = [float(r["payload factor"]) for r in rows]
    out = sensitivity(make_plant("parallel", kinematics="linear"), "exact", "stable",
                      ranges={"payload": factors})
    for r, got in zip(rows, out["rows"], strict=True):
        assert_printed_mm(got["max_e_abs_m"], numbers(r["P4 (w = 1, stable)"])[0],
                          what=f"P4 at payload x{got['factor']}")


@pytest.mark.slow
def test_engine_replay_of_the_varied_payload(plant, inverses, tmp_path):
    """The engine (8 ANCF elements, 1e-4 s, the README's settings) replays the nominal
    optimum's feedforward on the spec with the varied payload."""
    _check_engine_validation(plant, inverses["nominal"], "Validation against the engine",
                             tmp_path)


@pytest.mark.slow
def test_engine_replay_of_the_varied_payload_on_the_quadratic_model(tmp_path):
    """The same on the quadratic model (issue 14 B): the feedforward designed on it,
    the varied machines' prediction on it, and the engine; the issue's 20 % holds."""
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


def _weights_block() -> dict:
    text = documents_text()
    start = text.index("The weights of the parallel table")
    block = re.search(r"```json\n(.*?)\n```", text[start:], re.S).group(1)
    return {k: np.array(v, float) for k, v in json.loads(block).items()}


@pytest.mark.slow
def test_parallel_robust_weights_table():
    """The parallel machine's P2 weights and the robust weights (printed, 5 decimals):
    the error of each nominal feedforward with the car PID at payload x0.8, x1.0 and
    x1.2, recomputed by the robust criterion (its nominal member equals LoopPlant.invert +
    simulate to 1e-12, tests/test_robust_weights.py). The members are simulated at
    Radau rtol 1e-6 instead of the command's 1e-8: measured, all six errors agree to
    1e-8 relative between rtol 1e-6 and 1e-7 and give the command's (rtol 1e-8) printed
    4 digits, in two thirds of the time of 1e-7 (63 against 93 s)."""
    from relocate.relocation.robust_weights import RobustWeightsObjective

    W = _weights_block()
    rob = RobustWeightsObjective(make_plant("parallel", kinematics="linear").spec,
                                 ranges={"payload": 0.2}, sim_rtol=1e-6)
    crit = rob.evaluate(np.stack(list(W.values())))
    assert list(crit.reason) == ["ok", "ok"]
    rows = table_after("| payload factor | P2 (swarm) | robust weights |")
    column = {m["payload"]: k for k, m in enumerate(rob.members)}
    for r in rows:
        k = column[float(r["payload factor"])]
        for j, name in enumerate(("P2 (swarm)", "robust weights")):
            assert_printed(crit.extra["members"][j, k], numbers(r[name])[0], scale=1e3,
                           what=f"{name} at x{r['payload factor']}")
