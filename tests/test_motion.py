"""The spec's task and trajectory kinds (relocate.systems.motion, relocate.kinematics.paths):
the task rule with its counts, every path's rest-to-rest continuity against finite
differences, the samples' interpolation (exact on the ninth-order polynomial) and their
refusals, the rigid inverse kinematics of the pose and joints tasks, and the path check
before any integration (a point out of reach or a singular pose named with its time)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from relocate.kinematics import KinematicTrajectory, RigidKinematics, start_configuration
from relocate.kinematics.paths import Arc, SampledPath, Waypoints, make_path
from relocate.systems import SpecError, load_spec
from relocate.trajectory import StraightLine, WorkspaceError, rest_to_rest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def spec_dict(name):
    return load_spec(EXAMPLES / f"{name}.yaml").model_dump(mode="json")


def d_dt(fun, t, h=1e-5):
    """Fourth-order central differences of the (p, pd, pdd) of a path at t."""
    vals = [fun(t + k * h) for k in (-2, -1, 1, 2)]
    return [(a - 8 * b + 8 * c - d) / (12 * h) for a, b, c, d in zip(*vals, strict=True)]


# ------------------------------------------------------------------ the task rule
@pytest.mark.parametrize("task, bodies, words", [
    ("end_effector", 1, ["2 coordinates for 1 actuated joints", "n_r = 1"]),
    ("pose", 2, ["3 coordinates for 2 actuated joints", "n_r = 2"]),
    ("end_effector", 3, ["2 coordinates for 3 actuated joints", "n_r = 3"]),
])
def test_a_non_square_task_is_refused_with_its_counts(task, bodies, words):
    data = spec_dict("three_link_pose")
    data["bodies"] = data["bodies"][:bodies]
    data["end_effector"] = {"body": data["bodies"][-1]["name"]}
    data["task"] = task
    data["trajectory"] = {"start": [0.1, -0.4], "end": [0.2, -0.4]}
    with pytest.raises(SpecError) as err:
        load_spec(data)
    (loc, msg), = err.value.errors
    assert loc == "task"
    for w in words:
        assert w in msg


def test_the_trajectory_has_the_task_s_dimension():
    data = spec_dict("three_link_pose")
    data["trajectory"]["start"] = [0.15, -0.45]
    with pytest.raises(SpecError, match=r"trajectory.start: 2 values, the task 'pose' has 3"):
        load_spec(data)
    data = spec_dict("single_link")
    data["trajectory"] = {"kind": "arc", "centre": [0, 0], "radius": 0.5, "start_angle": 0,
                          "end_angle": 1}
    with pytest.raises(SpecError, match="joints task takes line, joint"):
        load_spec(data)


def test_existing_specs_are_lines_of_the_end_effector_task():
    """A trajectory without ``kind`` is a line, a spec without ``task`` the end-effector
    point; a spec without a trajectory takes any tree (no task rule)."""
    spec = load_spec(EXAMPLES / "two_link.yaml")
    assert spec.task == "end_effector" and spec.trajectory.kind == "line"
    data = spec_dict("three_link_pose")
    data["task"], data["trajectory"] = "end_effector", None
    assert load_spec(data).trajectory is None


def test_samples_from_a_csv_file_and_no_paths_in_inline_specs(tmp_path):
    spec = load_spec(EXAMPLES / "two_link_samples.yaml")
    assert spec.trajectory.kind == "samples" and len(spec.trajectory.t) == 51
    data = spec.model_dump(mode="json")
    data["trajectory"]["csv"] = "two_link_samples.csv"  # inline (the API's) specs are data
    with pytest.raises(SpecError, match="csv"):
        load_spec(data)
    bad = tmp_path / "bad.yaml"
    bad.write_text((EXAMPLES / "two_link_samples.yaml").read_text())
    with pytest.raises(SpecError, match=r"trajectory.csv: cannot read the samples"):
        load_spec(bad)


# ------------------------------------------------------------------ the paths
PATHS = {
    "waypoints-rest": Waypoints(((0.1, -0.4), (0.2, -0.3), (0.3, -0.4)), (0.2, 0.7, 1.3)),
    "waypoints-smooth": Waypoints(((0.1, -0.4), (0.2, -0.3), (0.3, -0.4)), (0.2, 0.7, 1.3),
                                  "smooth"),
    "arc": Arc((0.2, -0.4), 0.1, -math.pi / 2, 0.0, 0.2, 1.2, (0.0, 0.5)),
}


@pytest.mark.parametrize("name", list(PATHS))
def test_paths_are_at_rest_outside_and_their_rates_are_derivatives(name):
    path = PATHS[name]
    t = np.linspace(path.t0 + 0.01, path.tf - 0.01, 37)
    p, pd, pdd = path(t)
    fd = d_dt(lambda x: path(x), t)
    np.testing.assert_allclose(pd, fd[0], atol=1e-7 * np.abs(pd).max())
    np.testing.assert_allclose(pdd, fd[1], atol=1e-6 * np.abs(pdd).max())
    outside = np.array([0.0, path.t0, path.tf, path.tf + 0.3])
    q, qd, qdd = path(outside)
    np.testing.assert_allclose(q[:2], [path.start] * 2, atol=1e-15)
    np.testing.assert_allclose(q[2:], [path.end] * 2, atol=1e-12)
    assert np.abs(qd).max() == 0 and np.abs(qdd).max() == 0


def test_waypoints_rest_at_every_point_smooth_only_at_the_ends():
    rest, smooth = PATHS["waypoints-rest"], PATHS["waypoints-smooth"]
    for path in (rest, smooth):
        p = path(np.asarray(path.times))[0]
        np.testing.assert_allclose(p, path.points, atol=1e-12)
    eps = 1e-3
    # 1 ms from the stop: s' = 630 tau^4 (tau = 0.002 of a 0.5 s segment) times 0.2 m/s
    assert np.abs(rest(np.array([0.7 - eps, 0.7 + eps]))[1]).max() < 1e-8
    assert np.abs(smooth(np.array([0.7]))[1]).max() > 0.1  # it passes without stopping
    # C^4 at the rests: the first four derivatives vanish at the smooth path's ends
    for k in range(1, 5):
        assert np.abs(smooth._spline(np.array([0.2, 1.3]), k)).max() < 1e-9 * 10 ** k


def test_arc_stays_on_its_circle():
    arc = PATHS["arc"]
    p = arc(np.linspace(0, 1.6, 50))[0]
    np.testing.assert_allclose(np.hypot(p[:, 0] - 0.2, p[:, 1] + 0.4), 0.1, atol=1e-15)
    np.testing.assert_allclose(arc.start, (0.2, -0.5, 0.0), atol=1e-15)


def test_samples_of_the_ninth_order_polynomial_are_reproduced_exactly():
    """The degree-9 spline with four zero derivatives at both ends contains the ninth-order
    rest-to-rest polynomial: sampled at 11 points, it comes back to rounding."""
    t = np.linspace(0.2, 1.2, 11)
    s = rest_to_rest((t - 0.2) / 1.0)[0]
    path = SampledPath(tuple(t), tuple(zip(0.1 + 0.2 * s, -0.4 + 0.05 * s, strict=True)))
    line = StraightLine((0.1, -0.4), (0.3, -0.35), 0.2, 1.2)
    tt = np.linspace(0.0, 1.6, 101)
    for a, b in zip(path(tt), line(tt), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-11)


def test_rough_or_moving_samples_are_refused_with_the_reason(rng):
    t = np.linspace(0.2, 1.2, 101)
    s = rest_to_rest(t - 0.2)[0]
    P = np.stack([0.1 + 0.2 * s, -0.4 + 0.0 * s], 1)
    SampledPath(tuple(t), tuple(map(tuple, P)))  # smooth and at rest: accepted
    noisy = P + 1e-4 * rng.standard_normal(P.shape)
    with pytest.raises(ValueError, match=r"trajectory.points: the samples are too rough"):
        SampledPath(tuple(t), tuple(map(tuple, noisy)))
    moving = P[30:]  # starts in the middle of the motion
    with pytest.raises(ValueError, match=r"not at rest at their start"):
        SampledPath(tuple(t[30:]), tuple(map(tuple, moving)))


# ------------------------------------------------------------------ kinematics per task
def test_pose_inverse_kinematics_round_trip_and_rates():
    spec = load_spec(EXAMPLES / "three_link_pose.yaml")
    system = spec.build()
    traj = KinematicTrajectory.from_spec(spec, system)
    kin = RigidKinematics(system, "pose")
    t = np.linspace(0.0, 1.6, 23)
    q_r, qd_r, qdd_r = traj.joints(t)
    T, _, J, a = kin.evaluate(q_r, qd_r)
    p, pd, pdd = traj.path(t)
    np.testing.assert_allclose(T, p, atol=1e-12)
    np.testing.assert_allclose(np.einsum("tij,tj->ti", J, qd_r), pd, atol=1e-8)
    np.testing.assert_allclose(np.einsum("tij,tj->ti", J, qdd_r) + a, pdd, atol=1e-5)
    # the desired end-effector is the pose's point, its angle the hand's axis
    np.testing.assert_allclose(traj.end_effector(t), p[:, :2], atol=0)
    np.testing.assert_allclose(traj.pose(t), p, atol=0)


def test_joint_paths_need_no_newton_and_give_the_rigid_end_effector():
    spec = load_spec(EXAMPLES / "single_link.yaml")
    system = spec.build()
    traj = KinematicTrajectory.from_spec(spec, system)
    assert traj.task == "joints"
    t = np.array([0.0, 0.7, 2.0])
    q = traj.joints(t)[0][:, 0]
    np.testing.assert_allclose(q, make_path(spec.trajectory)(t)[0][:, 0], atol=1e-14)
    L = 0.68
    np.testing.assert_allclose(traj.end_effector(t), np.stack([L * np.cos(q),
                                                               L * np.sin(q)], 1),
                               atol=1e-14)


def test_a_waypoint_out_of_reach_is_refused_with_its_time_and_point():
    data = spec_dict("pick_and_place")
    data["trajectory"]["points"][1] = [0.21, 0.30]  # 0.37 m from the 0.6 m arm's base
    data["trajectory"]["points"][1] = [0.55, -0.30]  # beyond the reach of 0.6 m
    spec = load_spec(data)
    with pytest.raises(WorkspaceError) as err:
        KinematicTrajectory.from_spec(spec)
    assert 0.2 < err.value.t < 0.8 and "outside the workspace" in str(err.value)
    assert f"t = {err.value.t:.6g} s" in str(err.value)
    assert np.hypot(*err.value.point) > 0.6


def test_a_path_from_a_singular_pose_is_refused():
    """The three-link arm stretched along -y is singular for the pose (the point cannot
    move along the links): a path from there is refused with its time, never a garbage
    configuration."""
    data = spec_dict("three_link_pose")
    data["trajectory"]["start"] = [0.0, -0.74, -math.pi / 2]  # every link along -y
    data["trajectory"]["guess"] = [0.0, 0.0, 0.0]
    spec = load_spec(data)
    with pytest.raises(WorkspaceError, match=r"pose \(x, y, phi\) \(0, -0.74, -1.5708\) at "
                       r"t = 0.2 s .*singular"):
        KinematicTrajectory.from_spec(spec)


def test_start_configuration_by_homotopy_where_newton_from_the_guess_fails():
    """Newton straight from the spec's guess to a far pose fails; the homotopy from the
    guess's own pose reaches it on the guess's branch."""
    spec = load_spec(EXAMPLES / "three_link_pose.yaml")
    system = spec.build()
    kin = RigidKinematics(system, "pose")
    guess = np.array(spec.trajectory.guess)
    # the pose of q_r = [2.6104, 1.8951, -2.9836]: the arm folded up above its base
    target = kin.evaluate([2.61043454, 1.89512132, -2.983569])[0][0]
    with pytest.raises(WorkspaceError):
        kin.solve(target, guess, t=[0.0])
    q = start_configuration(system, target, guess=guess, task="pose")
    np.testing.assert_allclose(kin.evaluate(q[:3])[0][0], target, atol=1e-12)
