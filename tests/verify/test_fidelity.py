"""``relocate fidelity --engine exudyn``: the project's reductions against the engine."""

from __future__ import annotations

import json

from relocate.cli import main


def test_engine_fidelity_ranks_the_reductions(capsys):
    # measured against the engine (8 elements), four lowest locked and free frequencies:
    # bare x 2 (the paper's) 40 % off (third free frequency 57.0 against 40.6 Hz),
    # arm x 3 0.04 %, the unreduced FE model with 16 elements 0.003 %
    assert main(["fidelity", "serial-paper", "--modes", "3", "--reference-elements", "8", "16",
                 "--engine", "exudyn", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    eng = out["engine"]
    assert len(eng["engine"]["locked_hz"]) == 4 and len(eng["engine"]["free_hz"]) == 4
    rows = {(r["reduction"], r["modes"]): r for r in eng["rows"]}
    assert rows[("bare", 2)]["max_rel_err"] > 0.3
    assert abs(rows[("bare", 2)]["free_hz"][2] / eng["engine"]["free_hz"][2] - 1.404) < 0.01
    assert rows[("arm", 3)]["max_rel_err"] < 1e-3
    assert rows[("full", None)]["max_rel_err"] < 1e-4
    assert eng["smallest_within_1pct"] == {"reduction": "arm", "modes": 3}
