"""Issue 16, item 1: parameter variations as spec changes, the batched ensemble
simulation against the single verification simulation, and ``relocate sensitivity``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from relocate.cli import main
from relocate.outputs import geometric_gamma
from relocate.plant import TreePlant, make_plant
from relocate.sensitivity import sensitivity
from relocate.simulation.ensemble import Feedforwards, simulate_rows
from relocate.systems import preset
from relocate.systems.variation import parse_range, payload_part, vary_spec


def test_payload_is_the_rigid_part_at_the_end_effector_and_varies_as_data():
    spec = preset("serial")
    assert payload_part(spec) == (1, 2)  # r22, the tip mass of arm 2
    v = vary_spec(spec, "payload", 1.2)
    old, new = spec.bodies[1].parts[2], v.bodies[1].parts[2]
    assert new.mass == pytest.approx(1.2 * old.mass)
    assert new.inertia == pytest.approx(1.2 * old.inertia)
    changed = [(i, j) for i, b in enumerate(spec.bodies) for j, p in enumerate(b.parts)
               if p != v.bodies[i].parts[j]]
    assert changed == [(1, 2)]
    assert vary_spec(spec, "E", 0.9).material.E == pytest.approx(0.9 * spec.material.E)
    assert vary_spec(spec, "damping", 2).material.damping == pytest.approx(2e-3)
    m = vary_spec(spec, "arm1.2", 1.5).bodies[0].parts[2]
    assert (m.mass, m.inertia) == (pytest.approx(1.5), spec.bodies[0].parts[2].inertia)
    assert vary_spec(spec, "0.2", 1.5) == vary_spec(spec, "arm1.2", 1.5)
    assert vary_spec(spec, "payload", 1.0) == spec


@pytest.mark.parametrize("name, factor, message", [
    ("mass", 1.0, "unknown parameter 'mass'"),
    ("arm3.0", 1.0, "unknown body 'arm3'"),
    ("arm1.7", 1.0, "has parts 0..2"),
    ("arm1.1", 1.0, "is elastic"),
    ("E", 0.0, "must be finite and > 0"),
    ("payload", -1.0, "must be finite and >= 0"),
])
def test_bad_parameters_are_refused_by_name(name, factor, message):
    with pytest.raises(ValueError, match=message):
        vary_spec(preset("serial"), name, factor)


@pytest.mark.parametrize("text, message", [
    ("payload", "write NAME=LO:HI:N"), ("payload=1:2", "write NAME=LO:HI:N"),
    ("payload=a:2:3", "must be numbers"), ("payload=2:1:3", "LO 2 > HI 1"),
    ("payload=1:2:0", "N must be at least 1"), ("payload=-1:2:3", ">= 0"),
])
def test_bad_ranges_are_refused(text, message):
    with pytest.raises(ValueError, match=message):
        parse_range(text)
    assert parse_range("payload=0.7:1.3:7")[1] == pytest.approx(np.linspace(0.7, 1.3, 7))


def test_batched_rows_are_the_single_simulations():
    """Factor 1.0 is the nominal verification simulation (Plant.simulate, Radau) and a
    varied row the single simulation of the varied spec, to the integrators' tolerance:
    both run at rtol 1e-8; measured 2e-10 relative, so 1e-7 is a failure, not noise."""
    plant = make_plant("serial-paper")  # the paper's model
    inv = plant.invert("rigid")
    systems = [plant.system, vary_spec(plant.spec, "payload", 0.8).build()]
    res = simulate_rows(systems, Feedforwards.of([inv]), [0, 1], [0, 0], plant.trajectory,
                        record=True)
    nominal = plant.simulate(inv)
    varied = TreePlant(vary_spec(plant.spec, "payload", 0.8),
                       trajectory=plant.trajectory).simulate(inv)
    assert list(res.status) == ["ok", "ok"]
    assert res.max_e_abs[0] == pytest.approx(nominal.max_e_abs, rel=1e-7)
    assert res.max_e_abs[1] == pytest.approx(varied.max_e_abs, rel=1e-7)
    assert np.max(np.abs(res.e_abs[0] - nominal.e_abs)) < 1e-7 * nominal.max_e_abs
    assert abs(res.max_e_abs[1] - res.max_e_abs[0]) > 1e-4  # the payload matters


def test_error_grows_away_from_the_nominal_payload():
    """An accurate output (0.97 x geometric, stable inversion: 1.23 mm on the nominal
    model) loses its accuracy on a lighter or heavier payload (feedforward only)."""
    plant = make_plant("serial-paper")  # the paper's model
    G = 0.97 * geometric_gamma(plant.system)
    out = sensitivity(plant, {"gamma": G.tolist()}, "stable",
                      ranges={"payload": [0.8, 1.0, 1.2]}, feedback=False)
    e = [r["max_e_abs_m"] for r in out["rows"]]
    assert e[1] == pytest.approx(out["nominal_max_e_abs_m"], rel=1e-12)
    assert e[0] > 2 * e[1] and e[2] > 2 * e[1]


@pytest.mark.parametrize("argv, message", [
    (["--vary", "foo=1:2:3"], "unknown parameter 'foo'"),
    (["--vary", "payload=2:1:3"], "LO 2 > HI 1"),
    (["--vary", "payload=1", "--vary", "payload=2"], "given twice"),
    (["--vary", "E=1", "--bandwidth", "-1"], "--bandwidth must be positive"),
])
def test_cli_bad_input_is_one_line(argv, message, capsys):
    assert main(["sensitivity", "serial", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_cli_parallel_has_no_bandwidth(capsys):
    assert main(["sensitivity", "parallel", "--vary", "E=1", "--bandwidth", "5"]) == 2
    assert "car PID of a machine with loops has fixed gains" in capsys.readouterr().err


def test_cli_writes_rows(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["sensitivity", "serial", "--modes", "2", "--reduction", "bare", "--vary",
                 "damping=1:2:2", "--no-feedback",
                 "--json", str(out), "--plot", str(tmp_path / "s.png")]) == 0
    data = json.loads(out.read_text())
    assert [r["factor"] for r in data["rows"]] == [1.0, 2.0]
    assert data["rows"][0]["max_e_abs_m"] == pytest.approx(data["nominal_max_e_abs_m"],
                                                           rel=1e-12)
    assert data["rows"][1]["max_e_abs_m"] != data["rows"][0]["max_e_abs_m"]
    assert (tmp_path / "s.png").stat().st_size > 1000
