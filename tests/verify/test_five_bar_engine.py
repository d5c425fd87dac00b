"""The five-bar (examples/five_bar.yaml) in the independent engine: the feedforward of
the rigid output (w = 0) and of the uniform w = 0.95 (the coordinate transformation of
Eq. (34) in the motors' minimal form) replayed open loop in Exudyn, as docs/machines.md's
five-bar table prints it (about 10 minutes per row on one core), and the swarm's weights,
whose engine error must be at least ten times below the rigid output's (issue 24)."""

from __future__ import annotations

from pathlib import Path

import pytest
from readme_tables import numbers, table_after

from relocate.plant import make_plant
from relocate.verify.feedforward import read_feedforward
from relocate.verify.replay import replay

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs" / "machines.md"


def _same(value_mm, cell):
    """The value rounded as the cell prints its first number."""
    printed = numbers(cell)[0]
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    assert f"{value_mm:.{decimals}f}" == printed, (value_mm, cell)


#: the swarm's weights of docs/machines.md (30 x 10, seed 1; the nightly job
#: five-bar-weights reruns the swarm)
SWARM_W = [0.7900146204354046, 0.49478193472604204, 0.9735988415369495, 0.912384632965304]


@pytest.mark.parametrize("output,label", [
    ("rigid", "rigid (w = 0)"), ({"weights": [0.95] * 4}, "uniform w = 0.95"),
    ({"weights": SWARM_W}, "swarm's w (30 x 10, seed 1)")])
def test_the_feedforward_replays_as_the_docs_print(output, label, tmp_path):
    """Each row of the docs' five-bar results: the inverse model's and the engine's
    largest open-loop end-effector error to the printed digits (measured 4.593 / 4.589 mm
    rigid, 0.1767 / 0.1917 mm for w = 0.95, 0.1524 / 0.1608 mm for the swarm's w), the
    loop joint closed."""
    plant = make_plant(ROOT / "examples" / "five_bar.yaml")
    path = tmp_path / "five_bar.csv"
    summary = plant.invert_with_artifacts(output, "classical", approach="transform",
                                          csv_path=path)
    assert summary["status"] == "ok"
    (row,) = [r for r in table_after("<!-- five-bar results -->", DOCS)
              if r["output"] == label]
    _same(1e3 * summary["max_e_inverse_m"], row["inverse model"])
    out = replay(plant.spec, read_feedforward(path, plant.spec))
    assert out["status"] == "ok"
    assert out["max_loop_residual_m"] < 1e-9
    _same(1e3 * out["max_e_abs_m"], row["engine, open loop"])


def test_the_swarm_s_output_is_tenfold_better_in_the_engine():
    """The docs' engine column: the swarm's w at least ten times below the rigid output
    (measured 28.5 times)."""
    rows = {r["output"]: r for r in table_after("<!-- five-bar results -->", DOCS)}
    rigid = float(numbers(rows["rigid (w = 0)"]["engine, open loop"])[0])
    swarm = float(numbers(rows["swarm's w (30 x 10, seed 1)"]["engine, open loop"])[0])
    assert swarm < rigid / 10
