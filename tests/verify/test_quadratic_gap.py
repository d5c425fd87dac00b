"""Issue 14 B: a feedforward designed on the quadratic model is verified in the engine as
predicted, and the ``--kinematics`` option of the subcommands. (The README's table of
the open-loop gaps under S1's and S3's torques, linear and quadratic, is pinned in
tests/test_readme_engine.py beside the verification table whose CSVs it uses.)"""

from __future__ import annotations

import pytest

from relocate.cli import build_parser, main


@pytest.fixture(scope="module")
def s1_csv(tmp_path_factory):
    """S1's feedforward on the default reduction with linear kinematics, 10 s."""
    path = tmp_path_factory.mktemp("s1") / "s1.csv"
    assert main(["invert", "serial", "--output", "rigid", "--method", "classical",
                 "--kinematics", "linear", "--csv", str(path)]) == 0
    return path


@pytest.mark.parametrize("command", [
    ["invert", "serial", "--output", "rigid", "--method", "classical"],
    ["optimize", "serial"],
    ["cases", "serial"],
    ["fidelity", "serial"],
    ["verify", "serial", "--feedforward", "s1.csv"],
])
def test_the_subcommands_take_kinematics(command):
    parser = build_parser()
    assert parser.parse_args(command).kinematics is None  # the spec's
    args = parser.parse_args(command + ["--kinematics", "quadratic"])
    assert args.kinematics in ("quadratic", ["quadratic"])
    with pytest.raises(SystemExit):
        parser.parse_args(command + ["--kinematics", "cubic"])


def test_a_feedforward_designed_on_the_quadratic_model_is_verified_as_predicted(
        s1_csv, tmp_path):
    """S1 designed on each model, replayed open loop in the engine: the prediction of the
    quadratic model is off by 0.013 mm (124.565 against 124.552 mm), that of the linear
    model by 6.8 mm (128.2 against 121.4 mm)."""
    import json

    q_csv = tmp_path / "s1q.csv"  # the default model's (quadratic kinematics)
    assert main(["invert", "serial", "--output", "rigid", "--method", "classical",
                 "--csv", str(q_csv)]) == 0
    off, gaps = {}, {}
    for name, csv in (("linear", s1_csv), ("quadratic", q_csv)):
        out = tmp_path / f"{name}.json"
        assert main(["verify", "serial", "--feedforward", str(csv), "--no-feedback",
                     "--json", str(out), "--kinematics", name]) == 0
        v = json.loads(out.read_text())
        off[name] = abs(v["predicted"]["max_e_abs_m"] - v["open_loop"]["max_e_abs_m"])
        # the model it was designed on, driven open loop, against the engine: measured
        # 16.3 mm (linear) and 0.147 mm (quadratic, under its own S1's torques)
        gaps[name] = v["kinematics_gaps"][name]["max_diff_m"]
    assert off["quadratic"] < 0.1e-3
    assert off["linear"] > 5e-3
    assert gaps["quadratic"] <= 3e-3 < 10e-3 < gaps["linear"]  # the goal: 3 mm


def test_optimize_runs_the_weights_swarm_on_the_quadratic_kinematics(tmp_path, capsys):
    """The weights swarm of the parallel machine runs on the quadratic model (the
    compiled servo engine implements both kinematics), and its result says so."""
    import json

    out = tmp_path / "opt"
    assert main(["optimize", "parallel", "--parameters", "weights", "--kinematics",
                 "quadratic", "--particles", "2", "--iters", "1", "--seed", "1",
                 "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["fidelity"]["kinematics"] == "quadratic"


def test_cases_runs_the_kinematics_it_is_given(capsys):
    """``relocate cases serial --kinematics linear`` runs the linear model, without the
    option the preset's quadratic one: case S1 misses by 128.2 and 124.6 mm (the
    README's two serial case tables)."""
    import json

    e = {}
    for kin in ("linear", None):
        argv = ["cases", "serial", "--case", "S1", "--json"]
        assert main(argv + (["--kinematics", kin] if kin else [])) == 0
        e[kin] = json.loads(capsys.readouterr().out)[0]["max_e_abs_m"]
    assert round(1e3 * e["linear"], 1) == 128.2 and round(1e3 * e[None], 1) == 124.6
