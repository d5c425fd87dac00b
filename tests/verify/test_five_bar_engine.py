"""The five-bar (examples/five_bar.yaml) in the independent engine: the feedforward of
the rigid output (w = 0) and of the uniform w = 0.95 (the coordinate transformation of
Eq. (34) in the motors' minimal form) replayed open loop in Exudyn, as docs/machines.md's
five-bar table prints it (about 10 minutes per row on one core)."""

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


@pytest.mark.parametrize("output,label", [
    ("rigid", "rigid (w = 0)"), ({"weights": [0.95] * 4}, "uniform w = 0.95")])
def test_the_feedforward_replays_as_the_docs_print(output, label, tmp_path):
    """Each row of the docs' five-bar results: the inverse model's and the engine's
    largest open-loop end-effector error to the printed digits (measured 4.593 / 4.589 mm
    rigid, 0.1767 / 0.1917 mm for w = 0.95), the loop joint closed."""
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
