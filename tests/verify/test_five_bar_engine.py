"""The five-bar (examples/five_bar.yaml) in the independent engine: the feedforward of
the rigid output (w = 0, the coordinate transformation of Eq. (34) in the motors'
minimal form) replayed open loop in Exudyn closes its loop joint and reproduces the
project's prediction, as docs/machines.md's five-bar table prints it."""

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


def test_the_rigid_output_s_feedforward_replays_as_the_docs_print(tmp_path):
    plant = make_plant(ROOT / "examples" / "five_bar.yaml")
    path = tmp_path / "five_bar.csv"
    summary = plant.invert_with_artifacts("rigid", "classical", approach="transform",
                                          csv_path=path)
    assert summary["status"] == "ok"
    (row,) = [r for r in table_after("<!-- five-bar results -->", DOCS)
              if r["output"].startswith("rigid")]
    assert f"{1e3 * summary['max_e_inverse_m']:.3f}" == numbers(row["inverse model"])[0]
    out = replay(plant.spec, read_feedforward(path, plant.spec))
    assert out["status"] == "ok"
    assert out["max_loop_residual_m"] < 1e-9
    assert f"{1e3 * out['max_e_abs_m']:.3f}" == numbers(row["engine, open loop"])[0]
