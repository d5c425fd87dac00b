"""``relocate --help`` stays light: building the parser imports no model, no case and
no compiled kernel (numba, scipy), so the help answers at once. Checked on the modules a
fresh interpreter has loaded, not timed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

HEAVY = ("numpy", "numba", "scipy", "matplotlib", "pydantic", "relocate.cases", "relocate.model",
         "relocate.plant", "relocate.baselines")

PROBE = """
import contextlib, io, json, sys
from relocate.cli import main
with contextlib.redirect_stdout(io.StringIO()) as out:
    try:
        main(sys.argv[1:])
    except SystemExit:
        pass
print(json.dumps({"help": out.getvalue(), "modules": sorted(sys.modules)}))
"""


def _loaded(*argv):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True,
                         text=True, env=env, check=True)
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_help_imports_no_heavy_module():
    got = _loaded("--help")
    assert "optimize" in got["help"] and "cases" in got["help"]
    heavy = [m for m in got["modules"] if m.split(".")[0] in HEAVY
             or any(m == h or m.startswith(h + ".") for h in HEAVY)]
    assert heavy == []


def test_subcommand_help_imports_no_heavy_module():
    for command in ("invert", "cases", "compare", "optimize"):
        got = _loaded(command, "--help")
        assert "usage: relocate " + command in got["help"], command
        assert not {"numba", "scipy", "relocate.cases", "relocate.model"} & set(
            got["modules"]), command


def test_help_shows_the_library_defaults():
    # the library reads these numbers from relocate.defaults too (no copy to drift)
    from relocate import defaults as d

    text = _loaded("invert", "--help")["help"]
    assert f"default {d.STABLE_TOL:g}" in text and f"default {d.PID_BANDWIDTH_HZ:g}" in text
    assert f"default {d.NEAREST_RESOLUTION:g}" in text and ",".join(d.FAMILIES) in text
    assert ", ".join(d.TABLE_KEYS) in " ".join(_loaded("cases", "--help")["help"].split())
    compare = " ".join(_loaded("compare", "--help")["help"].split())
    assert " ".join(d.COMPARE_METHODS) in compare and f"default {d.OCP_DT:g}" in compare
