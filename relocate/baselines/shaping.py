"""Input shaping of the reference (Singer and Seering 1990; Singhose et al. 1994): the
desired end-effector motion convolved with a sequence of impulses, so that the lightly
damped modes excited by the motion cancel, then the rigid computed torque of the shaped
motion (the collocated inverse model, Gamma = 0 or w = 0, as the rigid baseline).

Shapers for one mode of natural frequency w (rad/s) and damping ratio zeta, with
K = exp(-zeta pi / sqrt(1 - zeta^2)) and the damped half period T/2 = pi / w_d:

- ZV (zero vibration): impulses [1, K] / (1 + K) at [0, T/2];
- ZVD (zero vibration and derivative): [1, 2K, K^2] / (1 + K)^2 at [0, T/2, T], also
  zero slope of the residual vibration with respect to the frequency;
- EI (extra insensitive, tolerance V = 5 %): three impulses at [0, t2, T] whose
  residual vibration is V at the design frequency, a local maximum there, and zero at one
  frequency below and one above it (the damped fit of Singhose, Seering and Singer; at
  zeta = 0 the closed form [(1 + V)/4, (1 - V)/2, (1 + V)/4] at [0, T/2, T]).

Two modes: the shapers of both convolved. The modes are those that the rigid computed
torque leaves vibrating: the zero dynamics of the collocated output (the arms with the
output held on its path; for the serial arm the locked-joint modes), their lowest one or
two frequencies and damping ratios evaluated at rest at the start, the middle and the end
of the path, and the shaper designed at the middle (``design_modes``). The shaped path is
the same straight line; its time law is the convolution, longer by the shaper's duration
(the time it adds), and the horizon grows by as much.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..relocation.weights import ServoFamily
from ..trajectory import StraightLine, rest_to_rest
from ..zero_dynamics import analyze, servo_zero_dynamics

__all__ = ["NotShapeable", "Shaper", "zv", "zvd", "ei", "SHAPERS", "EI_TOLERANCE",
           "residual_vibration", "design_modes", "make_shaper", "ShapedLine", "shaped_plant"]

#: the residual vibration that the EI shaper tolerates at its design frequency
EI_TOLERANCE = 0.05


@dataclass(frozen=True)
class Shaper:
    """Impulses ``amplitudes`` (sum 1) at ``times`` (s, the first 0); ``name``."""

    name: str
    amplitudes: tuple
    times: tuple

    @property
    def duration(self) -> float:
        """The time the shaper adds to a motion (s)."""
        return float(self.times[-1])

    def convolve(self, other: Shaper) -> Shaper:
        """The shaper of both in sequence (the convolution of their impulse trains)."""
        a = np.outer(self.amplitudes, other.amplitudes).ravel()
        t = np.add.outer(self.times, other.times).ravel()
        order = np.argsort(t, kind="stable")
        return Shaper(f"{self.name}*{other.name}", tuple(a[order]), tuple(t[order]))


def _damped(freq_hz: float, zeta: float):
    if not 0 < freq_hz or not 0 <= zeta < 1:
        raise ValueError("a shaper needs a positive frequency and a damping ratio in [0, 1)")
    wd = 2 * math.pi * freq_hz * math.sqrt(1 - zeta**2)
    return math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), math.pi / wd


def zv(freq_hz: float, zeta: float = 0.0) -> Shaper:
    """The zero-vibration shaper of a mode (module docstring)."""
    K, half = _damped(freq_hz, zeta)
    return Shaper("ZV", (1 / (1 + K), K / (1 + K)), (0.0, half))


def zvd(freq_hz: float, zeta: float = 0.0) -> Shaper:
    """The zero-vibration-and-derivative shaper of a mode (module docstring)."""
    K, half = _damped(freq_hz, zeta)
    s = (1 + K) ** 2
    return Shaper("ZVD", (1 / s, 2 * K / s, K**2 / s), (0.0, half, 2 * half))


def residual_vibration(shaper: Shaper, freq_hz, zeta: float = 0.0):
    """The residual vibration of a mode after the impulses, relative to one unit impulse:
    V = exp(-zeta w t_n) |sum A_i exp(zeta w t_i) exp(i w_d t_i)| (Singer and Seering),
    at one or several frequencies (Hz)."""
    w = 2 * np.pi * np.asarray(freq_hz, float)
    wd = w * np.sqrt(1 - zeta**2)
    A, t = np.asarray(shaper.amplitudes), np.asarray(shaper.times)
    z = np.sum(A * np.exp(zeta * w[..., None] * (t - t[-1])) *
               np.exp(1j * wd[..., None] * t), axis=-1)
    return np.abs(z)


def ei(freq_hz: float, zeta: float = 0.0, tolerance: float = EI_TOLERANCE) -> Shaper:
    """The extra-insensitive shaper of a mode (module docstring): three impulses at
    0, t2 and the damped period T, with the damped fit of Singhose, Seering and Singer
    (amplitudes and t2 as polynomials in the tolerance V and zeta; at zeta = 0 the
    closed form [(1 + V)/4, (1 - V)/2, (1 + V)/4] at [0, T/2, T])."""
    _, half = _damped(freq_hz, zeta)
    V, z = tolerance, zeta
    a1 = 0.24968 + 0.24961 * V + 0.80008 * z + 1.23328 * V * z + 0.49599 * z**2 \
        + 3.17316 * V * z**2
    a3 = 0.25149 + 0.21474 * V - 0.83249 * z + 1.41498 * V * z + 0.85181 * z**2 \
        - 4.90094 * V * z**2
    t2 = (0.49990 + 0.46159 * V * z + 4.26169 * V * z**2 + 1.75601 * V**3 * z
          + 8.57843 * V**3 * z**2) * 2 * half
    return Shaper("EI", (a1, 1.0 - a1 - a3, a3), (0.0, t2, 2 * half))


#: the shapers by method name
SHAPERS = {"zv": zv, "zvd": zvd, "ei": ei}


def _modes(eigenvalues, n):
    """The lowest n oscillatory modes (Hz, damping ratio) of one configuration's
    eigenvalues."""
    ev = np.asarray(eigenvalues)
    ev = ev[ev.imag > 1e-9]
    w = np.abs(ev)
    order = np.argsort(w)[:n]
    return [(float(w[i] / (2 * np.pi)), float(-ev[i].real / w[i])) for i in order]


def design_modes(plant, n_modes: int = 2) -> dict:
    """The modes the shapers are tuned to: the zero dynamics of the plant's collocated
    output (Gamma = 0 of a tree, w = 0 of a machine with loops), linearized at rest at
    the start, the middle (in time) and the end of the motion.

    Parameters
    ----------
    plant : relocate.plant.Plant
    n_modes : how many of the lowest modes (1 or 2)

    Returns
    -------
    dict: ``where`` (the times, s), ``modes`` (per place, [(f Hz, zeta), ...]) and
    ``design`` (the middle's, which the shapers use).
    """
    if n_modes not in (1, 2):
        raise ValueError("shape one or two modes")
    tr = plant.trajectory
    times = np.array([tr.t0, 0.5 * (tr.t0 + tr.tf), tr.tf])
    if plant.kind == "loops":
        inv = plant.family.inverse(np.zeros(plant.n_weights))
        zd = servo_zero_dynamics(inv, outputs=tr.end_effector(times))
    else:
        G = np.zeros((plant.system.n_r, plant.system.n_e))
        zd = analyze(plant.system, G, tr(times)[0])
    modes = [_modes(ev, n_modes) for ev in zd.eigenvalues]
    return {"where": times.tolist(), "modes": modes, "design": modes[1],
            "output": "collocated (Gamma = 0)" if plant.kind != "loops" else "rigid (w = 0)"}


def make_shaper(name: str, modes) -> Shaper:
    """The shaper ``name`` (zv, zvd, ei) for each of ``modes`` [(f Hz, zeta), ...],
    convolved."""
    if name not in SHAPERS:
        raise ValueError(f"unknown shaper {name!r}; shapers: {', '.join(SHAPERS)}")
    out = None
    for f_hz, zeta in modes:
        s = SHAPERS[name](f_hz, zeta)
        out = s if out is None else out.convolve(s)
    return Shaper(name.upper(), out.amplitudes, out.times)


@dataclass(frozen=True)
class ShapedLine:
    """The straight path of a StraightLine ``base`` with its rest-to-rest time law
    convolved with ``shaper``: s(t) = sum A_i s_base(t - t_i). Same interface as
    StraightLine (``start``, ``end``, ``t0``, ``tf``, ``length``, ``direction``,
    ``__call__``); ``tf`` is the base's plus the shaper's duration."""

    base: object
    shaper: Shaper

    @property
    def start(self):
        return self.base.start

    @property
    def end(self):
        return self.base.end

    @property
    def t0(self) -> float:
        return self.base.t0

    @property
    def tf(self) -> float:
        return self.base.tf + self.shaper.duration

    @property
    def length(self) -> float:
        return self.base.length

    @property
    def direction(self) -> np.ndarray:
        return self.base.direction

    def __call__(self, t):
        """Position, velocity and acceleration (t.shape + (2,)) at times t."""
        t = np.asarray(t, float)
        T = self.base.tf - self.base.t0
        s = sd = sdd = 0.0
        for a, ti in zip(self.shaper.amplitudes, self.shaper.times, strict=True):
            tau = (t - ti - self.base.t0) / T
            late = tau > 0.5  # s(tau) = 1 - s(1 - tau): no rounding near tau = 1
            p, pd, pdd = rest_to_rest(np.where(late, 1.0 - tau, tau))
            s = s + a * np.where(late, 1.0 - p, p)
            sd = sd + a * pd
            sdd = sdd + a * np.where(late, -pdd, pdd)
        d = np.subtract(self.end, self.start)
        r = np.asarray(self.start, float) + np.asarray(s)[..., None] * d
        return r, (np.asarray(sd) / T)[..., None] * d, (np.asarray(sdd) / T**2)[..., None] * d


class NotShapeable(ValueError):
    """The plant's path is not a straight line: its reference cannot be shaped."""


def shaped_plant(plant, shaper: Shaper):
    """A copy of ``plant`` whose desired motion is its path with the shaped time law
    (ShapedLine), on a horizon longer by the shaper's duration (the same post-actuation
    time after the motion). The path may be in any task's coordinates (the end-effector
    point, the pose, the joints: the trajectory keeps its task, branch and grid); it
    must be a straight line (NotShapeable otherwise: shaping convolves a straight line's
    rest-to-rest time law, and the convolution of a curved path's points leaves it)."""
    if type(plant.path) is not StraightLine:
        raise NotShapeable(f"input shaping needs a straight-line path (kind line or joint), "
                         f"this one is {type(plant.path).__name__}: it convolves the line's "
                         "rest-to-rest time law, and convolving a curved path's points "
                         "would leave the path")
    path = ShapedLine(plant.path, shaper)
    horizon = float(plant.trajectory.horizon) + shaper.duration
    out = copy.copy(plant)
    if plant.kind == "loops":
        out.rigid_trajectory = dataclasses.replace(plant.rigid_trajectory, path=path,
                                                   horizon=horizon)
        out.trajectory = dataclasses.replace(plant.trajectory, path=path, horizon=horizon)
        out.family = ServoFamily(plant.system, out.trajectory, plant.frame)
    else:
        out.trajectory = dataclasses.replace(plant.trajectory, path=path, horizon=horizon)
    return out
