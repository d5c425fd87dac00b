"""The five-bar of examples/five_bar.yaml, a loop machine built from its spec alone: the
driven and independent coordinates from the actuated joints and the loop, the weighted
output of the closed machine (w = 0 rigid, w = 1 exact), its zero dynamics in both
approaches (servo-constraints and the coordinate transformation agree), the uniform
weights' stability boundary of docs/machines.md, the two-car preset's secant weights as
the same family, describe's constrained frequencies and the refusal of a loop that does
not close at the start."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from readme_tables import numbers, table_after

from relocate.describe import describe
from relocate.inversion.linearization import rest_configurations, servo_zero_dynamics_matrix
from relocate.inversion.loop_output import LoopPointOutput
from relocate.inversion.servo import ServoConstraintInversion
from relocate.plant import make_plant
from relocate.systems import load_spec
from relocate.tasks import validate_request
from relocate.zero_dynamics import analyze, servo_batch_margins, servo_zero_dynamics

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "five_bar.yaml"
DOCS = ROOT / "docs" / "machines.md"


@pytest.fixture(scope="module")
def plant():
    return make_plant(SPEC)


def test_the_coordinates_come_from_the_spec(plant):
    """Driven: all four joints (2 task + 2 loop equations); the minimal form's
    independent joints are the motors, its dependent ones the passive distal joints; one
    weight per elastic coordinate that moves the end-effector (both proximal links')."""
    assert not plant.two_car
    assert plant.family.base.driven == [0, 1, 2, 3]
    assert plant.minimal.dependent == [2, 3] and plant.chain == (0, 1)
    assert plant.n_weights == 4
    assert plant.family.base.output.cols.tolist() == [4, 5, 6, 7]


def test_w_zero_is_the_rigid_and_w_one_the_exact_end_effector(plant):
    """At a deformed consistent state: y(w = 1) is the model's end-effector, y(w = 0)
    the rigid forward kinematics of the motors (the closed machine with q_e = 0), and
    y(w) - y(0) is J_e W q_e to first order."""
    system, tree = plant.system, plant.system.tree
    q = plant.rigid_trajectory.configuration(np.array([0.7]))
    q[0, 4:] = [2e-4, -1e-4, 1.5e-4, 5e-5]
    q = system.solve_positions(q, [2, 3])
    out = plant.family.base.output
    y1 = out.with_weights(1.0).evaluate(tree, q, np.zeros_like(q)).y
    assert np.abs(y1 - tree.point(q).r).max() < 1e-12
    q_rigid = q.copy()
    q_rigid[0, 4:] = 0.0
    q_rigid = system.solve_positions(q_rigid, [2, 3])
    y0 = out.with_weights(0.0).evaluate(tree, q, np.zeros_like(q)).y
    assert np.abs(y0 - tree.point(q_rigid).r).max() < 1e-12
    w = np.array([0.3, 0.9, -0.4, 0.5])
    yw = out.with_weights(w).evaluate(tree, q, np.zeros_like(q)).y
    H = out.with_weights(1.0).jacobian(q_rigid)[0]
    lin = y0 + H[:, 4:] @ (w * q[0, 4:])
    assert np.abs(yw - lin).max() < 1e-3 * np.abs(yw - y0).max()


def test_the_two_approaches_have_the_same_zero_dynamics(plant):
    """Servo-constraints (weights w) and the coordinate transformation (Gamma(w) of
    Eq. (34) in the motors' minimal form): the same margins, w = 0 minimum phase and
    w = 1 not (measured +1413.6 1/s)."""
    for w in (0.0, 0.5, 1.0):
        zs = servo_zero_dynamics(plant.family.base, np.full(4, w))
        zt = analyze(plant.minimal, plant.gamma(np.full(4, w)), plant.rest_outputs())
        assert zs.margin == pytest.approx(zt.margin, rel=1e-8, abs=1e-9)
    assert servo_zero_dynamics(plant.family.base, np.zeros(4)).verdict == "minimum_phase"
    exact = servo_zero_dynamics(plant.family.base, np.ones(4))
    assert exact.verdict == "non_minimum_phase"
    assert exact.margin == pytest.approx(1413.6, abs=0.1)


def test_the_uniform_weights_boundary_of_the_docs(plant):
    """The largest uniform w with minimum-phase zero dynamics, as docs/machines.md
    prints it: bisection of the margin's sign change."""
    (row,) = [r for r in table_after("<!-- five-bar boundary -->", DOCS)
              if r["quantity"].startswith("uniform w")]
    printed = numbers(row["value"])[0]
    lo, hi = 0.95, 0.975
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        m = servo_batch_margins(plant.family.base, np.full((1, 4), mid))[0][0]
        lo, hi = (mid, hi) if m < 0 else (lo, mid)
    assert f"{lo:.4f}" == printed


def test_the_two_car_secant_weights_are_the_closed_machine_s():
    """The preset's secant weights w of Eq. (57) and the closed machine's output with the
    same w on the long arm (the short arm's modes do not move the end-effector of the
    closed machine: beta is passive) have the same zero dynamics at rest."""
    p = make_plant("parallel")
    base = p.family.base
    q0 = rest_configurations(base, [p.trajectory.rest("start")])[0]
    loop = LoopPointOutput.at_start(p.system, q0, 1.0)
    assert loop.cols.tolist() == list(range(4, 10))
    inv = ServoConstraintInversion(p.system, loop, p.trajectory)
    for w in (np.zeros(6), np.linspace(-0.5, 0.8, 6)):
        e1 = np.sort_complex(np.linalg.eigvals(servo_zero_dynamics_matrix(base, w, q0)))
        e2 = np.sort_complex(np.linalg.eigvals(servo_zero_dynamics_matrix(inv, w, q0)))
        assert np.abs(e1 - e2).max() < 1e-10 * np.abs(e1).max()


def test_describe_gives_the_constrained_frequencies(plant):
    d = describe(SPEC)
    assert d["coordinates"] == {"f": 8, "n_r": 4, "n_e": 4, "n_c": 2}
    locked, free = d["frequencies_locked_hz"], d["frequencies_free_hz"]
    assert len(locked) == len(free) == 4
    assert all(a > 0 for a in locked + free)
    assert d["weights"]["n"] == 4


def test_a_loop_that_does_not_close_at_the_start_is_refused():
    """Distal links too short to meet: one ValueError naming the loop's field."""
    data = copy.deepcopy(load_spec(SPEC).model_dump(mode="json"))
    for b in data["bodies"][2:]:
        b["parts"][0]["end"] = 0.10
    data["end_effector"]["x"] = 0.10
    data["loops"][0].update(x_a=0.10, x_b=0.10)
    for kind in ("invert", "optimize"):
        with pytest.raises(ValueError) as err:
            validate_request({"kind": kind, "system": data})
        assert "loops.0" in str(err.value) and "does not close" in str(err.value)


def test_the_texts_name_the_machine_s_own_inputs_and_coordinates(plant):
    """``relocate invert`` labels the five-bar's motor torques T1, T2 (N m), taken from
    its actuated revolute joints, and a badly shaped Gamma's error names the rows by the
    machine's own output coordinates (its motors' angles)."""
    from relocate.commands.invert import format_inversion, input_labels

    assert input_labels(plant.system) == [("T", "N m"), ("T", "N m")]
    summary = {"system": "five_bar", "output": "rigid", "approach": "servo",
               "method": "classical", "verdict": "minimum phase", "margin": -0.2,
               "max_e_inverse_m": 1e-3, "peak_feedforward": [0.5, 0.25],
               "max_constraint_residual_inverse": 1e-13, "inversion": {}}
    text = format_inversion(summary, input_labels(plant.system))
    assert "T1 0.5 N m, T2 0.25 N m" in text and "F1" not in text
    with pytest.raises(ValueError, match=r"y1 = proximal_1\.angle, y2 = proximal_2\.angle"):
        plant.output({"gamma": [[1.0, 2.0]]})
