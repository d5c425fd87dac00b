"""Issue 14 B: the open-loop gap between the project's model and the engine under S1's
torques (rigid output, classical inversion on the default ``serial`` preset), for linear
and for second-order (quadratic) deformation kinematics; and the ``--kinematics`` option
of the subcommands."""

from __future__ import annotations

import pytest

from relocate.cli import build_parser, main


@pytest.fixture(scope="module")
def s1_csv(tmp_path_factory):
    """S1's feedforward on the default model (linear kinematics, as case S1), 10 s."""
    path = tmp_path_factory.mktemp("s1") / "s1.csv"
    assert main(["invert", "serial", "--output", "rigid", "--method", "classical",
                 "--csv", str(path)]) == 0
    return path


def test_quadratic_kinematics_closes_the_gap_of_s1s_torques(s1_csv, capsys):
    """Measured (8 ANCF elements, 1e-4 s; Radau rtol 1e-8): the largest distance of the
    end-effectors under S1's torques is 16.3 mm for the linear model and 0.174 mm for the
    quadratic one (engine's max e_abs 121.4 mm). The issue's goal is 3 mm; the linear
    model misses it by a factor five, so the test can fail."""
    from relocate.systems import resolve
    from relocate.verify.engine import start_configuration
    from relocate.verify.feedforward import read_feedforward
    from relocate.verify.fidelity import engine_fidelity

    spec = resolve("serial")
    ff = read_feedforward(s1_csv, spec)
    out = engine_fidelity(spec, start_configuration(spec), [("S1", ff)], [("arm", 3)],
                          kinematics=("linear", "quadratic"))
    gap = {r["kinematics"]: r["responses"]["S1"]["max_diff_m"] for r in out["rows"]}
    own = {r["kinematics"]: r["responses"]["S1"]["max_e_abs_m"] for r in out["rows"]}
    # the README's table (issue 14 B) prints these, to its printed precision
    from readme_tables import assert_printed, numbers, table_after

    table = {r["model"]: r for r in table_after("#### Second-order deformation kinematics")}
    assert_printed(out["engine"]["responses"]["S1"]["max_e_abs_m"],
                   numbers(table["engine"]["S1: max e_abs"])[0], scale=1e3, what="engine")
    for kin in ("linear", "quadratic"):
        row = table[f"`arm` x 3 (default), {kin}"]
        assert_printed(own[kin], numbers(row["S1: max e_abs"])[0], scale=1e3, what=kin)
        assert_printed(gap[kin], numbers(row["S1: distance from the engine"])[0], scale=1e3,
                       what=kin)
    assert gap["quadratic"] <= 3e-3  # the goal
    assert gap["linear"] > 10e-3  # the gap the quadratic kinematics removes
    assert gap["linear"] / gap["quadratic"] > 50  # measured 94
    # the frequencies about the rest state do not depend on the kinematics
    lin, quad = out["rows"]
    assert lin["locked_hz"] == pytest.approx(quad["locked_hz"], rel=1e-12)
    assert lin["free_hz"] == pytest.approx(quad["free_hz"], rel=1e-12)


@pytest.mark.parametrize("command", [
    ["invert", "serial", "--output", "rigid", "--method", "classical"],
    ["optimize", "serial"],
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

    q_csv = tmp_path / "s1q.csv"
    assert main(["invert", "serial", "--output", "rigid", "--method", "classical",
                 "--kinematics", "quadratic", "--csv", str(q_csv)]) == 0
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


def test_optimize_refuses_quadratic_kinematics_on_a_machine_with_loops(capsys):
    """The weights swarm of the parallel machine runs compiled kernels of the linear
    model only: refused with a one-line error (exit code 2), not a traceback."""
    assert main(["optimize", "parallel", "--parameters", "weights", "--kinematics",
                 "quadratic", "--particles", "2", "--iters", "1"]) == 2
    assert "takes the linear kinematics only" in capsys.readouterr().err
