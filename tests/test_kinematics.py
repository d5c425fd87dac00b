"""relocate.kinematics: the rigid inverse kinematics by Newton on the model's end-effector
and loop-closure equations, against the closed forms (Eq. (10): two_link_ik; the
parallel machine: long_arm_ik + rigid_closure) on the presets and on the two examples
with their own lengths, and the interpolated KinematicTrajectory.

Tolerances carry the measured values beside them (Linux x86-64, numpy 2).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from relocate.kinematics import (
    GRID_DT,
    KinematicTrajectory,
    RigidKinematics,
    chain_coordinates,
    long_arm_ik,
    rigid_closure,
    start_configuration,
    two_link_ik,
)
from relocate.systems import load_spec, preset
from relocate.trajectory import StraightLine, WorkspaceError

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


# ----------------------------------------------------------------------- machines
def _serial_oracle(l1, l2):
    """q_r, qd_r, qdd_r of Eq. (10) for a spec whose arm 1 hangs along -y at q = 0 (joint
    1 at the origin, angle -pi/2, joint 2 angle 0, as the preset and two_link.yaml)."""
    def oracle(t, r, rd, rdd):
        return two_link_ik(t, r, rd, rdd, l1, l2)
    return oracle


def _parallel_oracle(l_long, x_loop, l_short):
    """[s1, s2, alpha, beta] of long_arm_ik + rigid_closure, and the rates of [s1, alpha]
    (rigid_closure has none: the rates of s2 and beta are checked by the loop's velocity
    and acceleration levels instead)."""
    def oracle(t, r, rd, rdd):
        y, yd, ydd = long_arm_ik(t, r, rd, rdd, l_long)
        s2, beta = rigid_closure(y[:, 0], y[:, 1], x_loop, l_short)
        return np.stack([y[:, 0], s2, y[:, 1], beta], axis=1), yd, ydd
    return oracle


MACHINES = {
    # name: (spec loader, closed-form oracle with the machine's own lengths)
    "serial": (lambda: preset("serial"), _serial_oracle(0.351, 0.2875)),
    "two_link": (lambda: load_spec(EXAMPLES / "two_link.yaml"), _serial_oracle(0.34, 0.26)),
    "parallel": (lambda: preset("parallel"), _parallel_oracle(1.081, 0.5405, 0.560)),
    "parallel_two_car": (lambda: load_spec(EXAMPLES / "parallel_two_car.yaml"),
                         _parallel_oracle(0.900, 0.400, 0.500)),
}


@dataclasses.dataclass
class Machine:
    name: str
    spec: object
    system: object
    oracle: object
    trajectory: KinematicTrajectory

    @property
    def parallel(self) -> bool:
        return bool(self.spec.loops)


@pytest.fixture(scope="module", params=list(MACHINES))
def machine(request):
    load, oracle = MACHINES[request.param]
    spec = load()
    system = spec.build()
    return Machine(request.param, spec, system, oracle,
                   KinematicTrajectory.from_spec(spec, system))


def _path(spec):
    tr = spec.trajectory
    return StraightLine(tuple(tr.start), tuple(tr.end), tr.t0, tr.tf)


def _closed(machine, t):
    """The oracle's (q, yd, ydd) along the path at times t, and the path there."""
    r, rd, rdd = _path(machine.spec)(t)
    return machine.oracle(t, r, rd, rdd), (r, rd, rdd)


def _peak(x):
    return np.abs(x).max(axis=0)


# -------------------------------------------------------------------- Newton IK
def test_along_equals_the_closed_forms(machine):
    """RigidKinematics.along on the path (1 ms grid) equals the closed forms with the
    machine's own lengths: q to 1e-13 rad or m, and the rates of the output coordinates
    (serial: both angles; parallel: s1 and alpha) relative to their peaks."""
    t = np.linspace(0.0, machine.spec.trajectory.horizon, 1601)
    (Q, Yd, Ydd), (r, rd, rdd) = _closed(machine, t)
    kin = RigidKinematics(machine.system)
    q0 = start_configuration(machine.system, r[0])
    q, qd, qdd = kin.along(t, r, rd, rdd, q0)
    # measured: 6.7e-16 (serial), 4.4e-16 (two_link, parallel, two_car)
    assert np.abs(q - Q).max() < 1e-13
    out = list(chain_coordinates(machine.system))
    # measured (yd, ydd) relative to the peaks: serial 9.6e-16, 7.1e-16; two_link 7.8e-16,
    # 7.0e-16; parallel 7.5e-15, 2.7e-15; two_car 1.6e-15, 1.6e-15
    assert np.all(np.abs(qd[:, out] - Yd).max(axis=0) < 1e-13 * _peak(Yd))
    assert np.all(np.abs(qdd[:, out] - Ydd).max(axis=0) < 1e-13 * _peak(Ydd))


def test_along_rates_satisfy_the_velocity_and_acceleration_levels(machine):
    """The model's end-effector velocity and acceleration at (q, qd, qdd) are the path's,
    and the loops hold on the velocity and acceleration levels (Eq. (27)): the rates of
    s2 and beta, which rigid_closure does not give, are right."""
    t = np.linspace(0.0, 1.6, 401)
    _, (r, rd, rdd) = _closed(machine, t)
    kin = RigidKinematics(machine.system)
    q_r, qd_r, qdd_r = kin.along(t, r, rd, rdd, start_configuration(machine.system, r[0]))
    f = machine.system.f
    q, qd, qdd = (np.pad(x, ((0, 0), (0, f - x.shape[1]))) for x in (q_r, qd_r, qdd_r))
    ee = machine.system.point(q, qd)
    # measured: |v - rd| <= 1.7e-16 m/s, |H qdd + a - rdd| <= 5.6e-16 m/s^2
    assert np.abs(ee.v - rd).max() < 1e-14
    assert np.abs(np.einsum("bif,bf->bi", ee.H, qdd) + ee.a - rdd).max() < 1e-14
    if machine.parallel:
        ck = machine.system.constraints(q, qd)
        # measured: |c| 1.7e-16 m, |C qd| 1.1e-16 m/s, |C qdd + c''| 4.6e-16 m/s^2
        assert np.abs(ck.c).max() < 1e-12
        assert np.abs(ck.cd).max() < 1e-14
        assert np.abs(np.einsum("bcf,bf->bc", ck.C, qdd) + ck.local).max() < 1e-14


def test_continuation_blocks_do_not_change_the_solution(machine):
    """Blocks of 64 times from the Taylor prediction give the same solution as the
    previous time's solution as the guess (block = 1)."""
    t = np.linspace(0.15, 1.25, 111)
    _, (r, rd, rdd) = _closed(machine, t)
    kin = RigidKinematics(machine.system)
    q0 = start_configuration(machine.system, r[0])
    one = kin.along(t, r, rd, rdd, q0, block=1)
    many = kin.along(t, r, rd, rdd, q0, block=64)
    for a, b in zip(one, many, strict=True):
        # measured: <= 8e-16 (the same roots; only the rounding of the last step differs)
        assert np.abs(a - b).max() < 1e-14 * max(1.0, np.abs(a).max())


def test_start_configuration_is_a_closed_loop_at_the_start(machine):
    """The rigid start configuration puts the end-effector at the path's start, closes
    the loop (< 1e-12 m) and lies on the branch of the closed forms (for the parallel
    machines beta in 90-180 deg, alpha in -90-90 deg)."""
    start = machine.spec.trajectory.start
    q = start_configuration(machine.spec, start)
    assert q.shape == (machine.system.f,)
    assert np.all(q[machine.system.n_r:] == 0.0)
    # measured: 0 to 2.8e-17 m
    assert np.abs(machine.system.point(q).r - start).max() < 1e-13
    Q, _, _ = machine.oracle(np.zeros(1), np.atleast_2d(start), np.zeros((1, 2)),
                             np.zeros((1, 2)))
    # measured: <= 1.1e-16
    assert np.abs(q[: machine.system.n_r] - Q[0]).max() < 1e-13
    if machine.parallel:
        assert np.abs(machine.system.residual(q)).max() < 1e-12  # measured: 1.1e-16 m
        assert math.pi / 2 < q[3] < math.pi and abs(q[2]) < math.pi / 2


def test_two_car_example_has_its_own_geometry():
    """examples/parallel_two_car.yaml: 6 long-arm and 3 short-arm shape functions with
    the arm reduction (as the preset), the loop at 0.40 m of a 0.90 m arm, and its start
    is alpha = 55 deg, s1 = 0 (the closed forms with its lengths)."""
    spec = load_spec(EXAMPLES / "parallel_two_car.yaml")
    system = spec.build()
    assert [b.n_modes for b in system.bodies] == [0, 0, 6, 3]
    assert system.points["end_effector"].x == 0.9
    assert {(p.body, p.x) for p in system.loop_points} == {(3, 0.5), (2, 0.4)}
    q = start_configuration(system, spec.trajectory.start)
    assert q[0] == pytest.approx(0.0, abs=1e-14)
    assert q[2] == pytest.approx(math.radians(55.0), abs=1e-14)
    # the end of the path is reachable, away from the singular poses
    qf = start_configuration(system, spec.trajectory.end)
    assert math.degrees(qf[2]) == pytest.approx(40.73, abs=0.01)
    assert math.degrees(qf[3]) == pytest.approx(148.53, abs=0.01)


def test_closed_form_guess_follows_the_spec_frame():
    """A two-link arm with its base off the origin and joint angles other than the
    preset's: the Newton solution is Eq. (10) of the point relative to the base, with the
    joint angles' offsets (q1 = y1 - pi/2 - angle1, q2 = y2 - angle2). A guess selects
    the branch: near the closed form's it is the same root; from q_r = 0 (the spec's
    joint angles) Newton reaches another one (the other elbow, measured), also exact."""
    spec = load_spec(EXAMPLES / "two_link.yaml").model_dump()
    spec["bodies"][0]["joint"].update(at=(0.05, 0.02), angle=0.3)
    spec["bodies"][1]["joint"]["angle"] = 0.2
    system = load_spec(spec).build()
    point = np.array([0.25, -0.33])
    y, _, _ = two_link_ik(np.zeros(1), point[None] - [0.05, 0.02], np.zeros((1, 2)),
                          np.zeros((1, 2)), 0.34, 0.26)
    expect = [y[0, 0] - math.pi / 2 - 0.3, y[0, 1] - 0.2]
    q = start_configuration(system, point)
    assert np.abs(q[:2] - expect).max() < 1e-13  # measured 1e-16
    q_near = start_configuration(system, point, guess=np.add(expect, 0.2))
    assert np.abs(q_near[:2] - expect).max() < 1e-13
    q_zero = start_configuration(system, point, guess=np.zeros(2))
    assert np.abs(q_zero[:2] - expect).max() > 0.1
    assert np.abs(system.point(q_zero).r - point).max() < 1e-13


# -------------------------------------------------------------------- errors
def test_point_out_of_reach_names_the_time():
    """A serial path beyond the arms' reach (0.6385 m) raises WorkspaceError naming the
    time at which the path leaves the workspace; up to shortly before, the IK works."""
    spec = preset("serial")
    system = spec.build()
    kin = RigidKinematics(system)
    path = StraightLine((0.15, -0.45), (0.70, -0.45), 0.2, 1.2)
    t = np.linspace(0.0, 1.6, 1601)
    r, rd, rdd = path(t)
    q0 = start_configuration(system, r[0])
    with pytest.raises(WorkspaceError) as err:
        kin.along(t, r, rd, rdd, q0)
    e = err.value
    assert 0.2 < e.t < 1.2 and f"t = {e.t:.6g} s" in str(e)
    reach = np.hypot(*e.point)
    # measured: t = 0.721 s, the first node of the 1 ms grid beyond the reach (0.27 mm
    # beyond it), where Newton stops converging (residual 2e-4 m after 30 iterations)
    assert reach == pytest.approx(0.351 + 0.2875, abs=2e-3) and reach > 0.351 + 0.2875
    ok = t < e.t - 0.02
    kin.along(t[ok], r[ok], rd[ok], rdd[ok], q0)


def test_parallel_point_out_of_reach():
    """The parallel preset's end-effector lifted above the long arm's reach (1.081 m):
    WorkspaceError with the time, from the continuation and from the start."""
    spec = preset("parallel")
    system = spec.build()
    kin = RigidKinematics(system)
    start = spec.trajectory.start
    path = StraightLine(tuple(start), (start[0], 1.2), 0.2, 1.2)
    t = np.linspace(0.0, 1.6, 801)
    r, rd, rdd = path(t)
    with pytest.raises(WorkspaceError) as err:
        kin.along(t, r, rd, rdd, start_configuration(system, start))
    assert 0.2 < err.value.t < 1.2
    # measured: t = 0.72 s, y = 1.08104 m, the first node beyond the reach
    assert err.value.point[1] == pytest.approx(1.081, abs=5e-3) and err.value.point[1] > 1.081
    with pytest.raises(WorkspaceError, match="outside the workspace"):
        start_configuration(system, (start[0], 1.2))


def test_singular_jacobian_is_an_error_not_garbage():
    """At the stretched serial arm the Jacobian is singular: Newton started there stops
    with WorkspaceError naming the condition number, never a result."""
    system = preset("serial").build()
    kin = RigidKinematics(system)
    point = np.array([0.0, -(0.351 + 0.2875)])
    with pytest.raises(WorkspaceError, match="singular"):
        kin.solve(point, np.zeros(2), t=[0.5])
    # a batch names its row when no time is given
    with pytest.raises(WorkspaceError, match="point 1 of the batch"):
        kin.solve(np.stack([[0.2, -0.4], point]), np.array([[0.3, 1.0], [0.0, 0.0]]))


def test_non_square_system_is_rejected():
    """One arm has one joint for two end-effector equations: not square."""
    spec = load_spec(EXAMPLES / "two_link.yaml").model_dump()
    spec["bodies"] = spec["bodies"][:1]
    spec["end_effector"] = {"body": spec["bodies"][0]["name"]}
    with pytest.raises(ValueError, match="n_r = 1"):
        RigidKinematics(load_spec(spec).build())


# ---------------------------------------------------------- KinematicTrajectory
def test_trajectory_equals_the_closed_forms_at_random_times(machine):
    """The quintic Hermite interpolation of the nodes (GRID_DT = 1 ms) against the
    closed forms at 4000 random times: y to < 1e-12 rad or m, yd and ydd relative to
    their peaks (the goals: 1e-11 in y, 1e-8 in yd and ydd)."""
    assert GRID_DT == 1e-3
    tr = machine.trajectory
    t = np.random.default_rng(7).uniform(0.0, 1.6, 4000)
    (Q, Yd, Ydd), _ = _closed(machine, t)
    out = list(tr.coordinates)
    y, yd, ydd = tr(t)
    assert y.shape == yd.shape == ydd.shape == (t.size, 2)
    # measured y: serial 5.3e-14, two_link 4.1e-14, parallel 1.2e-14, two_car 1.3e-14
    # (the closed forms' own rounding of the path near tf: StraightLine's s has 7e-14)
    assert np.abs(y - Q[:, out]).max() < 1e-12
    # measured yd: 1.3e-12, 1.4e-12, 1.5e-11, 6.5e-12 of the peaks
    assert np.all(np.abs(yd - Yd).max(axis=0) < 1e-10 * _peak(Yd))
    # measured ydd: 9.4e-10, 1.0e-9, 4.6e-9, 3.2e-9 of the peaks (the nodes' rounding,
    # amplified by about 60 / h^2; the truncation is below it at h = 1 ms)
    assert np.all(np.abs(ydd - Ydd).max(axis=0) < 1e-8 * _peak(Ydd))
    # every joint coordinate, s2 and beta included (measured as y)
    q = tr.joints(t)[0]
    assert np.abs(q - Q).max() < 1e-12


def test_trajectory_outputs_and_rest(machine):
    """The output coordinates are the chain to the end-effector ([alpha, beta] serial,
    [s1, alpha] parallel: Eq. (34)); at rest outside [t0, tf] the output is held and its
    rates vanish; the configurations at random times close the loop (< 1e-12 m)."""
    tr = machine.trajectory
    assert tr.coordinates == ((0, 2) if machine.parallel else (0, 1))
    assert tr.t0 == 0.2 and tr.tf == 1.2 and tr.horizon == 1.6
    before, after = tr(np.array([0.0, 0.1, 0.2])), tr(np.array([1.2, 1.5, 1.6]))
    for (y, yd, ydd), where in ((before, "start"), (after, "end")):
        assert np.all(y == tr.rest(where)) and np.all(yd == 0.0) and np.all(ydd == 0.0)
    q0 = start_configuration(machine.system, machine.spec.trajectory.start)
    assert np.abs(tr.rest("start") - q0[list(tr.coordinates)]).max() < 1e-13
    np.testing.assert_allclose(tr.end_effector(0.7), _path(machine.spec)(np.array([0.7]))[0])
    t = np.random.default_rng(3).uniform(0.0, 1.6, 500)
    q = tr.configuration(t)
    if machine.parallel:
        assert np.abs(machine.system.residual(q)).max() < 1e-12  # measured 6.1e-16 m
    # measured 1.3e-14 m (the path's rounding)
    assert np.abs(machine.system.point(q).r - tr.end_effector(t)).max() < 1e-12


def test_trajectory_replace_solves_again(machine):
    """dataclasses.replace with another path (the first 30 % of the test path, as
    relocate.cases.scaled_path does) solves the IK again along it."""
    p = machine.trajectory.path
    end = np.add(p.start, 0.3 * np.subtract(p.end, p.start))
    short = dataclasses.replace(machine.trajectory,
                                path=StraightLine(p.start, tuple(end), p.t0, p.tf))
    t = np.linspace(0.0, 1.6, 97)
    r, rd, rdd = short.path(t)
    Q, Yd, _ = machine.oracle(t, r, rd, rdd)
    y, yd, _ = short(t)
    assert np.abs(y - Q[:, list(short.coordinates)]).max() < 1e-12
    assert np.abs(yd - Yd).max() < 1e-10 * np.abs(Yd).max()
    assert np.abs(short.rest("end") - machine.trajectory.rest("end")).max() > 1e-3
