"""``relocate optimize`` on the command line: a spec file as SYSTEM, the summary it
prints against the result.json it writes, and the error for an unknown system."""

from __future__ import annotations

import json

from relocate.cli import main
from relocate.systems import preset


def test_optimize_a_spec_file(tmp_path, capsys):
    spec = preset("serial").model_dump(mode="json")
    spec["name"] = "serial_from_file"
    path = tmp_path / "arm.json"
    path.write_text(json.dumps(spec))
    out = tmp_path / "run"
    rc = main(["optimize", str(path), "--particles", "2", "--iters", "1", "--seed", "0",
               "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    saved = json.loads((out / "result.json").read_text())
    assert saved["system"] == "serial_from_file"
    shown = json.loads(printed.split("Gamma =")[1].splitlines()[0])
    assert shown == [[round(x, 4) for x in row] for row in saved["gamma"]]


def test_optimize_unknown_system(tmp_path, capsys):
    rc = main(["optimize", "no-such-arm", "--out", str(tmp_path / "run"), "--quiet"])
    assert rc == 2
    assert "unknown preset 'no-such-arm'" in capsys.readouterr().err
