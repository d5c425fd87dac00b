"""``relocate optimize`` on the command line: a spec file as SYSTEM, the summary it
prints against the result.json it writes, and the error for an unknown system."""

from __future__ import annotations

import json

import pytest
import yaml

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


def _spec_file_with_nan(tmp_path):
    text = yaml.safe_dump(preset("serial").model_dump(mode="json"))
    assert text.count("angle: -1.5707963267948966") == 1
    path = tmp_path / "nan.yaml"
    path.write_text(text.replace("angle: -1.5707963267948966", "angle: .nan"))
    return path


@pytest.mark.parametrize("command", [
    ["optimize", "--quiet"], ["invert", "--output", "rigid", "--method", "classical"]])
def test_a_spec_with_nan_is_refused_naming_the_field(tmp_path, capsys, command):
    """YAML's .nan (and .inf) read as floats; the spec refuses them at their field."""
    path = _spec_file_with_nan(tmp_path)
    rc = main([command[0], str(path), *command[1:], *(["--out", str(tmp_path / "o")]
                                                      if command[0] == "optimize" else [])])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert f"invalid manipulator spec {path}" in err
    assert "bodies.0.joint.angle: Input should be a finite number" in err
    assert not (tmp_path / "o").exists()


def test_a_checkpoint_of_another_request_is_refused(tmp_path, capsys):
    """--out holds the checkpoint of a run with seed 0; a run with seed 1 into the same
    folder stops with the reason instead of resuming (or silently using) it."""
    out = tmp_path / "run"
    base = ["optimize", "serial", "--particles", "2", "--iters", "1", "--out", str(out),
            "--quiet"]
    assert main([*base, "--seed", "0"]) == 0
    capsys.readouterr()
    assert main([*base, "--seed", "1"]) == 2
    err = capsys.readouterr().err
    assert "belongs to a different problem or options (another request" in err, err
    assert "delete it or use another folder" in err
    assert main([*base, "--seed", "0"]) == 0  # the same request: resumed, nothing left
    assert json.loads((out / "result.json").read_text())["evaluations"] == 0
