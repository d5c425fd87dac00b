"""Presets and the user-spec schema (relocate.systems): building, options and the error
messages of bad specs (each names the field path and the reason)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
import yaml

from relocate.model import ElasticPart
from relocate.systems import PRESETS, SpecError, load_spec, preset, resolve

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "two_link.yaml"


def test_presets_exist_with_both_thicknesses():
    assert {"serial", "serial-1.27"} <= set(PRESETS)
    t = {name: preset(name).bodies[0].parts[1].thickness for name in ("serial", "serial-1.27")}
    assert t == {"serial": 0.9e-3, "serial-1.27": 1.27e-3}
    with pytest.raises(KeyError, match="unknown preset"):
        preset("nope")


def test_the_default_serial_model_and_the_papers():
    """``serial`` is the machine on 3 ``arm`` modes per elastic part and the quadratic
    kinematics (the README's choices by the engine verification), ``serial-paper`` the
    same machine on the paper's 2 bare modes per arm and linear kinematics: nothing else
    differs. A spec that leaves the kinematics out is linear, the paper's."""
    default, paper = preset("serial"), preset("serial-paper")
    assert (default.reduction, default.modes, default.kinematics) == ("arm", 3, "quadratic")
    assert (paper.reduction, paper.modes, paper.kinematics) == ("bare", 2, "linear")
    assert default.model_copy(update={"name": "x", "reduction": "bare", "modes": 2,
                                      "kinematics": "linear"}) == \
        paper.model_copy(update={"name": "x"})
    assert default.build().n_e == 6 and paper.build().n_e == 4
    data = default.model_dump(mode="json")
    del data["kinematics"]
    assert load_spec(data).kinematics == "linear"
    assert preset("parallel").kinematics == preset("serial-1.27").kinematics == "quadratic"


def test_serial_preset_builds_the_paper_machine(serial, serial_spec):
    assert (serial.n_r, serial.n_e, serial.f) == (2, 4, 6)
    assert [b.name for b in serial.bodies] == ["arm1", "arm2"]
    assert serial.joints[1].at[0] == pytest.approx(0.351)
    assert serial.points["end_effector"].x == pytest.approx(0.2875)
    assert [b.length for b in serial.bodies] == pytest.approx([0.351, 0.2875])
    e1, e2 = (b.elastic_parts[0] for b in serial.bodies)
    assert (e1.length, e1.height, e2.length, e2.height) == pytest.approx(
        (0.209, 0.0762, 0.210, 0.0381))
    assert e1.E == 2.1e11 and e1.rho == 7850.0 and e1.damping == 1e-3
    assert serial_spec.trajectory.start == (0.15, -0.45)


def test_with_options_changes_modes_reduction_elements(serial_spec):
    spec = serial_spec.with_options(modes=3, reduction="arm", elements=8)
    system = spec.build()
    assert system.n_e == 6 and system.bodies[0].reduction == "arm"
    assert all(p.elements == 8 for b in system.bodies for p in b.parts
               if isinstance(p, ElasticPart))
    full = serial_spec.with_options(reduction="full", elements=4).build()
    # every independent FE DOF: 4 elements x 3 DOFs per arm
    assert full.n_e == 2 * 4 * 3


def _edit(data, path, value):
    """Set ``data[path]`` for a dotted path (integers index lists); None deletes."""
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    node = data
    for k in keys[:-1]:
        node = node[k]
    if value is None:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


BAD_SPECS = {
    # case: (edits, expected field path in the error, expected reason)
    "negative length (rigid)": ([("bodies.0.parts.0.start", 0.07), ("bodies.0.parts.0.end", 0.06)],
                                "bodies.0.parts.0", "negative length"),
    "negative length (elastic)": ([("bodies.1.parts.1.end", 0.05)], "bodies.1.parts.1",
                                  "negative or zero length"),
    "negative coordinate": ([("bodies.0.parts.0.end", -0.1)], "bodies.0.parts.0.rigid.end",
                            "greater than or equal to 0"),
    "overlapping parts": ([("bodies.0.parts.0.end", 0.07)], "bodies.0.parts",
                          "parts overlap"),
    "gap": ([("bodies.1.parts.2.start", 0.28)], "bodies.1.parts", "gap between parts"),
    "first part not at 0": ([("bodies.0.parts.0.start", 0.01)], "bodies.0.parts",
                            "must start at 0"),
    "zero modes": ([("modes", 0)], "modes", "greater than or equal to 1"),
    "zero modes of a body": ([("bodies.1.modes", 0)], "bodies.1.modes",
                             "greater than or equal to 1"),
    "unknown key (top)": ([("colour", "red")], "colour", "Extra inputs are not permitted"),
    "unknown key (part)": ([("bodies.0.parts.1.colour", "red")], "bodies.0.parts.1.elastic.colour",
                           "Extra inputs are not permitted"),
    "unknown part kind": ([("bodies.0.parts.1.kind", "plastic")], "bodies.0.parts.1",
                          "does not match any of the expected tags"),
    "zero thickness": ([("bodies.0.parts.1.thickness", 0.0)],
                       "bodies.0.parts.1.elastic.thickness", "greater than 0"),
    "unknown reduction": ([("reduction", "pod")], "reduction", "Input should be"),
    "missing end-effector": ([("end_effector", None)], "end_effector", "Field required"),
}


@pytest.mark.parametrize("case", list(BAD_SPECS))
def test_bad_spec_error_names_field_and_reason(serial_dict, case):
    edits, loc, reason = BAD_SPECS[case]
    data = copy.deepcopy(serial_dict)
    for path, value in edits:
        _edit(data, path, value)
    with pytest.raises(SpecError) as info:
        load_spec(data)
    errors = info.value.errors
    assert any(l.startswith(loc) and reason in msg for l, msg in errors), errors
    # the message shown to users carries both too
    assert loc in str(info.value) and reason in str(info.value)


@pytest.mark.parametrize("where, value, path, reason", [
    ("bodies.1.joint.parent", "arm3", "bodies.1.joint.parent", "is not a body listed before"),
    ("end_effector.body", "arm3", "end_effector.body", "unknown body"),
    ("bodies.1.joint.at", 0.5, "bodies.1.joint.at", "outside"),
])
def test_bad_references_name_the_field(serial_dict, where, value, path, reason):
    """Cross-field checks report the field as the error's location, like field errors."""
    data = copy.deepcopy(serial_dict)
    _edit(data, where, value)
    with pytest.raises(SpecError) as info:
        load_spec(data)
    assert any(loc == path and reason in msg for loc, msg in info.value.errors), \
        info.value.errors
    assert path in str(info.value) and reason in str(info.value)


def test_spec_files_json_and_yaml_round_trip(tmp_path, serial_spec, serial_dict):
    pj = tmp_path / "s.json"
    pj.write_text(json.dumps(serial_dict))
    py = tmp_path / "s.yaml"
    py.write_text(yaml.safe_dump(serial_dict))
    assert load_spec(pj) == serial_spec
    assert load_spec(py) == serial_spec
    assert resolve(str(py), modes=3).modes == 3
    assert resolve("serial-paper") == serial_spec


def test_unreadable_spec_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("bodies: [unclosed\n")
    with pytest.raises(SpecError) as info:
        load_spec(bad)
    assert info.value.errors[0][0] == "(file)"
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("42\n")
    with pytest.raises(SpecError, match="must be a mapping"):
        load_spec(scalar)
    with pytest.raises(KeyError, match="unknown preset"):
        resolve("no-such-robot")


def test_example_spec_loads_and_builds():
    spec = load_spec(EXAMPLE)
    system = spec.build()
    assert system.n_r == 2 and system.n_e == 2 * spec.modes
    assert spec.trajectory is not None


def test_default_ground_joint_builds():
    spec = load_spec({
        "bodies": [{"name": "arm", "parts": [
            {"kind": "elastic", "start": 0.0, "end": 0.3, "thickness": 1e-3,
             "height": 0.03}]}],
        "end_effector": {"body": "arm"},
    })
    assert spec.build().joints[0].at == (0.0, 0.0)


def test_heavy_tip_example_is_the_parallel_preset_but_for_the_end_effector():
    """examples/parallel_heavy_tip.yaml, compared in the README with the preset on the
    linear kinematics (the example leaves the kinematics out), differs from it only in
    rigid C's mass and inertia (both doubled)."""
    heavy = load_spec(EXAMPLE.parent / "parallel_heavy_tip.yaml").model_dump(mode="json")
    base = preset("parallel").with_options(kinematics="linear").model_dump(mode="json")
    tip_h, tip_b = heavy["bodies"][2]["parts"].pop(), base["bodies"][2]["parts"].pop()
    assert (tip_h["mass"], tip_h["inertia"]) == (2 * tip_b["mass"], 2 * tip_b["inertia"])
    assert {k: v for k, v in tip_h.items() if k not in ("mass", "inertia")} == \
        {k: v for k, v in tip_b.items() if k not in ("mass", "inertia")}
    for d in (heavy, base):
        d.pop("name")
    th, tb = heavy.pop("trajectory"), base.pop("trajectory")
    for key in ("start", "end"):  # the file writes the preset's points to 1e-16
        assert th.pop(key) == pytest.approx(tb.pop(key), abs=1e-15)
    assert th == tb
    assert heavy == base
