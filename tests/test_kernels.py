"""The one compiled frame recursion (relocate.model.frames) and the one compiled integrator
loop (relocate.integrate.dp_members) with its bounded evaluation.

- The second-order terms are an optional input of the recursion: on the quadratic
  model's own arrays, a zero Q and an empty Q give the same bits, and the quadratic
  model's points agree with its array reference (the linear and quadratic dynamics and
  the servo kernels are compared with their array references in test_model.py,
  test_model_quadratic.py and test_weights_compiled.py, and the Jacobians with finite
  differences there).
- Bounded evaluation is exact: a swarm with it and one without end in the same
  positions, velocities, personal and global bests (the checkpoints' states, bit for
  bit), on both machines, at reduced size (20 particles, 6 iterations: several
  personal bests improve and many candidates are bounded).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from relocate.model.frames import frames_workspace, point_state
from relocate.relocation.criterion import SerialObjective
from relocate.relocation.swarm import SwarmOptions, particle_swarm
from relocate.relocation.weights import WeightsObjective
from relocate.systems import preset


def _positions(data, q, body, p0, S, Q):
    """point_state over the states q (B, f) with the attachments' Q of ``data``."""
    a = data.arrays()
    ws = frames_workspace(a[0].shape[0], q.shape[1])
    out = np.zeros((q.shape[0], 2))
    for b in range(q.shape[0]):
        point_state(np.ascontiguousarray(q[b]), *a[:10], int(body), float(p0[0]),
                    float(p0[1]), S, Q, ws, out[b])
    return out


def test_second_order_terms_are_an_optional_input(make_states, rng):
    system = preset("serial").build()  # the default: quadratic kinematics
    assert system.kinematics == "quadratic"
    data, body, p0, S, Q = system.quadratic_kernel_data("end_effector")
    q, _ = make_states(system, 12, rng, qe_scale=5e-2)
    got = _positions(data, q, body, p0, S, Q)
    np.testing.assert_allclose(got, system.point_position(q), rtol=0, atol=1e-13)
    # no second-order terms: zero ones and empty ones run to the same bits
    a = data.arrays()
    zero = type(data)(*[np.zeros_like(x) if i == 7 else x for i, x in enumerate(a)])
    empty = type(data)(*[np.zeros(x.shape[:2] + (0, 0)) if i == 7 else x
                         for i, x in enumerate(a)])
    z = _positions(zero, q, body, p0, S, np.zeros_like(Q))
    e = _positions(empty, q, body, p0, S, np.zeros((2, 0, 0)))
    assert np.array_equal(z, e)
    assert not np.array_equal(z, got)  # the second-order terms do enter


def _state(path):
    s = json.loads(path.read_text())["state"]
    return {k: s[k] for k in ("position", "velocity", "pbest_pos", "pbest_cost", "best_pos",
                              "best_cost", "rng")}


@pytest.mark.parametrize("machine", ["serial", "parallel"])
def test_bounded_evaluation_changes_no_bit_of_the_swarm(machine, tmp_path):
    spec = preset(machine)
    obj = SerialObjective(spec) if machine == "serial" else WeightsObjective(spec)
    lo, hi = obj.bounds
    opts = SwarmOptions(particles=20, iterations=6, seed=1)
    runs = {}
    for bounded in (False, True):
        ck = tmp_path / f"{bounded}.json"
        runs[bounded] = particle_swarm(obj, lo, hi, opts, checkpoint=ck, bounded=bounded)
        runs[bounded].state = _state(ck)
    a, b = runs[False], runs[True]
    assert a.state == b.state
    assert a.best_cost == b.best_cost
    assert np.array_equal(a.best_parameters, b.best_parameters)
    bounded = sum(h["reasons"].get("bounded", 0) for h in b.history)
    assert bounded > 0 and not any("bounded" in h["reasons"] for h in a.history)
    # a bounded candidate is one the unbounded run found feasible or failing later,
    # never one that fails step 1
    for ha, hb in zip(a.history, b.history, strict=True):
        assert ha["reasons"].get("unstable_zero_dynamics") == \
            hb["reasons"].get("unstable_zero_dynamics")


@pytest.mark.parametrize("kinematics", ["linear", "quadratic"])
def test_compiled_loop_closure_equals_the_array_newton(kinematics):
    """relocate.model.closure against ConstrainedSystem.solve_positions (array Newton):
    the same solutions to rounding from the same start, and a warm start from the
    solution converges at once."""
    from relocate.inversion.servo_setup import closed_form_start, parallel_servo
    from relocate.kinematics import desired_trajectories
    from relocate.model.closure import closure_data, solve_closure

    spec = preset("parallel").with_options(kinematics=kinematics)
    system = spec.build()
    _, traj = desired_trajectories(spec, system)
    out = parallel_servo(system, traj, 0.0).output
    dep = [1, 3]  # s2 and beta of the machine [s1, s2, alpha, beta, q_e]: closed by the loop
    rng = np.random.default_rng(4)
    q0 = np.zeros((6, system.f))
    q0[:, system.n_r:] = 2e-3 * rng.standard_normal((6, system.n_e))
    r = traj.end_effector(np.linspace(traj.t0, traj.horizon, 6))
    q0[:, :system.n_r] = closed_form_start(system, traj)(out)(q0, r)
    q0[:, dep] += rng.uniform(-1e-3, 1e-3, (6, 2))  # a start off the closure
    want = system.solve_positions(q0, dep)
    data = closure_data(system)
    got, res, ok = solve_closure(data, q0, dep)
    assert ok.all() and np.all(res <= 1e-12)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.array_equal(got[:, [0, 2]], q0[:, [0, 2]])
    again, res2, ok2 = solve_closure(data, got, dep)
    assert ok2.all() and np.array_equal(again, got)  # already closed: no step taken
    assert np.abs(system.residual(got)).max() <= 1e-12
