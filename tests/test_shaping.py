"""Input shapers (relocate.baselines.shaping): the impulses, and what they do to a single
mode, checked by integrating the mode itself (an oscillator driven by the shaped
rest-to-rest motion), independently of the shapers' own vibration formula."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from relocate.baselines.shaping import (
    EI_TOLERANCE,
    SHAPERS,
    ShapedLine,
    Shaper,
    design_modes,
    ei,
    make_shaper,
    residual_vibration,
    zv,
    zvd,
)
from relocate.trajectory import StraightLine

#: a short rest-to-rest motion (unit length along x) that leaves a 2 Hz mode vibrating
BASE = StraightLine((0.0, 0.0), (1.0, 0.0), t0=0.1, tf=0.4)
F0 = 2.0


def residual_amplitude(shaper: Shaper | None, f_hz: float, zeta: float = 0.0) -> float:
    """The vibration amplitude left after the motion of x'' = w^2 (r - x) + 2 zeta w
    (r' - x') (a mode driven by the motion r(t), at rest at the start), integrated by
    DOP853 at rtol 1e-12, relative to the unshaped motion's."""
    def amplitude(path):
        w = 2 * np.pi * f_hz

        def rhs(t, x):
            r, v, _ = path(np.array([t]))
            return [x[1], w**2 * (r[0, 0] - x[0]) + 2 * zeta * w * (v[0, 0] - x[1])]

        t_end = path.tf + 0.05
        sol = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0], method="DOP853", rtol=1e-12,
                        atol=1e-14)
        x, xd = sol.y[:, -1]
        # at rest on the path's end the mode's state is its free vibration about 1
        return float(np.hypot(x - 1.0, xd / w))

    shaped = BASE if shaper is None else ShapedLine(BASE, shaper)
    return amplitude(shaped) / amplitude(BASE)


@pytest.mark.parametrize("name", sorted(SHAPERS))
@pytest.mark.parametrize("zeta", [0.0, 0.005, 0.05])
def test_impulses_sum_to_one_and_start_at_zero(name, zeta):
    s = SHAPERS[name](F0, zeta)
    assert sum(s.amplitudes) == pytest.approx(1.0, abs=1e-14)
    assert all(a > 0 for a in s.amplitudes)
    assert s.times[0] == 0.0 and np.all(np.diff(s.times) > 0)
    two = make_shaper(name, [(F0, zeta), (3.7 * F0, 2 * zeta)])
    assert sum(two.amplitudes) == pytest.approx(1.0, abs=1e-14)
    assert two.duration == pytest.approx(s.duration + SHAPERS[name](3.7 * F0,
                                                                     2 * zeta).duration)


def test_zv_leaves_no_residual_vibration_at_its_design_frequency():
    # the unshaped motion leaves the undamped mode vibrating; the ZV-shaped one not
    assert residual_amplitude(None, F0) == 1.0
    assert residual_amplitude(zv(F0), F0) < 1e-7
    # and off the design frequency it does (first order in the error)
    assert residual_amplitude(zv(F0), 1.1 * F0) > 1e-2


def test_zvd_is_insensitive_to_frequency_error_to_first_order():
    """Residual vibration at (1 +/- e) times the design frequency: ZV's grows as e, ZVD's
    as e^2 (halving e divides it by 2 and by 4)."""
    for shaper, order in ((zv(F0), 1), (zvd(F0), 2)):
        for sign in (1, -1):
            a10 = residual_amplitude(shaper, (1 + sign * 0.10) * F0)
            a05 = residual_amplitude(shaper, (1 + sign * 0.05) * F0)
            assert a10 / a05 == pytest.approx(2.0**order, rel=0.06), (shaper.name, sign)
    # at +/- 10 %: ZVD leaves a tenth of what ZV leaves
    assert residual_amplitude(zvd(F0), 1.1 * F0) < 0.2 * residual_amplitude(zv(F0), 1.1 * F0)


def test_damped_shapers_cancel_the_damped_mode():
    for name in ("zv", "zvd"):
        assert residual_amplitude(SHAPERS[name](F0, 0.05), F0, 0.05) < 1e-6


def test_ei_keeps_the_vibration_below_its_tolerance_around_the_design_frequency():
    s = ei(F0, 0.005)
    f = np.linspace(0.85, 1.15, 61) * F0
    v = residual_vibration(s, f, 0.005)
    assert v.max() <= 1.02 * EI_TOLERANCE
    assert v[30] == pytest.approx(EI_TOLERANCE, rel=0.03)  # the local maximum at f0
    # the oscillator agrees with the formula where the shaper leaves most
    assert residual_amplitude(s, F0, 0.005) == pytest.approx(v[30], rel=0.05)


def test_shaped_line_stays_on_the_path_and_ends_later():
    s = zvd(F0)
    p = ShapedLine(BASE, s)
    t = np.linspace(0.0, p.tf + 0.1, 2001)
    r, v, a = p(t)
    assert p.tf == pytest.approx(BASE.tf + s.duration)
    assert np.allclose(r[:, 1], 0.0) and r[:, 0].min() >= 0.0 and r[:, 0].max() <= 1.0
    assert r[0, 0] == 0.0 and r[-1, 0] == pytest.approx(1.0, abs=1e-15)
    dt = t[1] - t[0]
    assert np.allclose(np.gradient(r[:, 0], dt)[5:-5], v[5:-5, 0], atol=2e-3 * v[:, 0].max())
    assert np.allclose(np.gradient(v[:, 0], dt)[5:-5], a[5:-5, 0], atol=2e-3 * np.abs(a).max())


def test_design_modes_are_the_locked_joint_modes_of_the_serial_arm():
    """The collocated output's zero dynamics (what the rigid computed torque leaves
    vibrating) are the arms with the joints held: the same frequencies as the
    generalized eigenproblem K_ee x = w^2 M_ee x at the start configuration."""
    from scipy.linalg import eigh

    from relocate.plant import make_plant

    plant = make_plant("serial")
    dm = design_modes(plant, 2)
    s = plant.system
    q0 = plant.trajectory.configuration(np.array([plant.trajectory.t0]))
    M = s.mass_matrix(q0)[0][s.n_r:, s.n_r:]
    w2 = eigh(s.stiffness[s.n_r:, s.n_r:], M, eigvals_only=True)
    f_locked = np.sqrt(w2[:2]) / (2 * np.pi)
    f_start = [m[0] for m in dm["modes"][0]]
    assert np.allclose(f_start, f_locked, rtol=1e-4)
    assert dm["design"] == dm["modes"][1] and len(dm["where"]) == 3
    # damping ratio of stiffness-proportional damping: beta_d w / 2
    zeta = [m[1] for m in dm["modes"][0]]
    assert np.allclose(zeta, 1e-3 * np.sqrt(w2[:2]) / 2, rtol=1e-2)


def test_the_parallel_machines_shapers_add_half_periods_of_its_two_modes():
    """The time the shapers add on the parallel machine (docs/compare.md's table: ZV
    0.181 s, ZVD and EI 0.362 s) is half a damped period of each of its two design modes
    for ZV (3.395 and 14.84 Hz), a whole one for ZVD."""
    from relocate.plant import make_plant

    dm = design_modes(make_plant("parallel"), 2)
    (f1, z1), (f2, z2) = dm["design"]
    assert (f1, f2) == (pytest.approx(3.395, abs=5e-4), pytest.approx(14.84, abs=5e-3))
    half = sum(0.5 / (f * np.sqrt(1 - z**2)) for f, z in dm["design"])
    assert make_shaper("zv", dm["design"]).duration == pytest.approx(half, rel=1e-12)
    assert make_shaper("zv", dm["design"]).duration == pytest.approx(0.181, abs=5e-4)
    assert make_shaper("zvd", dm["design"]).duration == pytest.approx(0.362, abs=5e-4)


def _example(name):
    from pathlib import Path

    from relocate.plant import make_plant

    return make_plant(str(Path(__file__).resolve().parents[1] / "examples" / name))


def test_shaping_keeps_a_joint_task_and_refuses_a_curved_path():
    """examples/single_link.yaml (task: joints) is shaped in its joint coordinates: the
    shaped reference is the same joint motion, later, its trajectory keeps the task; a
    path that is not a straight line (examples/two_link_arc.yaml) is refused, saying
    why."""
    from relocate.baselines.shaping import NotShapeable, shaped_plant

    plant = _example("single_link.yaml")
    s = make_shaper("zv", design_modes(plant, 1)["design"])
    shaped = shaped_plant(plant, s)
    assert shaped.trajectory.task == "joints" and plant.trajectory.task == "joints"
    tr0, tr1 = plant.trajectory, shaped.trajectory
    assert tr1.horizon == pytest.approx(tr0.horizon + s.duration)
    t = np.array([0.0, tr0.t0, tr0.tf + s.duration + 0.05])
    assert np.allclose(tr1(t)[0], tr0(np.array([0.0, tr0.t0, tr0.tf]))[0], atol=1e-12)
    arc = _example("two_link_arc.yaml")
    with pytest.raises(NotShapeable, match="straight-line path.*this one is Arc"):
        shaped_plant(arc, s)
