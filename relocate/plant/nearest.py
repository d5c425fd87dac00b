"""The nearest invertible output (REFERENCE.md section 3, case S2; issue 14, part A).

On the serial model the geometric Gamma of Eq. (13)-(16) has no bounded inverse along the
whole path: the decoupling matrix H M^-1 B of Eq. (4) turns singular along the bounded
solution of the internal dynamics, and the stable inversion's continuation in trajectory
amplitude stalls (relocate.inversion.stable). The paper met the same failure with bvp5c
and moved Gamma_21 and Gamma_22 "slightly" until it solved. Here the program does that
search, along stated one-parameter families of outputs, for any plant (a tree or a
machine with loops) and any inversion method:

``scale``
    the elastic part scaled, X(s) = s X with s in (0, 1] (X = Gamma, or the weights w of
    Eq. (57)); relative Frobenius distance 1 - s;
``entry``
    one non-zero entry moved by a relative amount m, X_ij -> (1 + m) X_ij with
    |m| <= ``max_move`` (a few per cent, as the paper did); distance |m X_ij| / ||X||_F.

"Invertible" means what the plant's inversion says: ``Plant.invert(output, method)`` is
``ok``. For ``stable`` that is a bounded solution of the two-point BVP along the whole
path. For ``classical`` the output must also be minimum phase (paper Sec. 2.2: forward
integration gives a bounded inverse only then). A forward integration of unstable
internal dynamics can finish the horizon without diverging and still be useless: all six
weights of the parallel machine at 0.715 (largest Re +8.6 1/s) integrate to the end with
peak car forces of 750 N, a hundred times P1's. Such a trial is reported as
``non_minimum_phase``.

The search. Each family is searched on its own, on a grid of its parameter
(``scan_step`` in s, ``move_step`` in m), its grid points (of every entry and sign, for
the entry family) in the order of their distance from the requested output, nearest
first. Once an invertible grid point is found, the interval between it and the previous
grid point of its line (not invertible) is bisected to ``resolution`` in the family's
parameter, and only grid points nearer than the best found so far are tried after that.
The answer is the nearest of the families' finds: the nearest invertible output on the
grid of the stated families, refined to the resolution. It is the nearest in the sense of
that search only: the bisection assumes that invertibility changes once inside the last
grid interval (a window narrower than the grid step can be missed), and outputs off
these families are not looked at. Every trial (its parameter, distance, status, the
amplitude the continuation reached and the error) is returned with the result, so the
search can be checked.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..defaults import FAMILIES, MAX_MOVE, MOVE_STEP, NEAREST_RESOLUTION, SCAN_STEP
from .base import INVERSE_DT, Inverse, Plant
from .screen import quasi_static_screen, screens

__all__ = ["nearest_invertible", "NearestResult", "FamilyOutcome", "Trial", "Line",
           "search_lines",
           "NEAREST_RESOLUTION", "SCAN_STEP", "MAX_MOVE", "MOVE_STEP", "FAMILIES"]

# the search's defaults live in relocate.defaults, which the CLI's help reads


@dataclass
class Line:
    """One line of outputs X(t) = X0 + t D, t > 0 (t = 0 is the requested output), walked on
    the grid ``step, 2 step, ...`` up to ``t_max``: ``family`` (``scale`` or ``entry``),
    ``name`` (``scale``, ``Gamma_21 +`` ...), ``distance_per_t`` (relative Frobenius
    distance of a unit t) and ``parameter(t)`` (what is reported: s = 1 - t, or the
    signed relative move m)."""

    family: str
    name: str
    direction: np.ndarray
    step: float
    t_max: float
    distance_per_t: float
    sign: float = 1.0
    entry: tuple | None = None

    def parameter(self, t: float) -> float:
        """The reported parameter of ``t``: the scale s = 1 - t, or the move m = +/- t."""
        return 1.0 - t if self.family == "scale" else self.sign * t

    def grid(self) -> list[float]:
        """The grid points of t (excluding 0), rounded against drift."""
        n = int(np.floor(self.t_max / self.step + 1e-9))
        return [round(k * self.step, 12) for k in range(1, n + 1)]


@dataclass
class Trial:
    """One inversion of the search: the line, its ``t``, the reported ``parameter``, the
    relative Frobenius ``distance``, ``status`` and ``message`` of the inversion, the
    amplitude the continuation reached (stable inversion), the inverse model's max error
    (Eq. (20), m; None unless ok), ``seconds`` and whether the failure screen rejected it
    without an inversion (``screened``, relocate.plant.screen)."""

    line: str
    t: float
    parameter: float
    distance: float
    status: str
    message: str
    lambda_reached: float | None
    max_error_m: float | None
    seconds: float
    screened: bool = False

    @property
    def ok(self) -> bool:
        """Whether the inversion of this trial succeeded."""
        return self.status == "ok"

    def as_dict(self) -> dict:
        """The trial as JSON-able data."""
        return dict(self.__dict__)


def _trial(line: Line, t: float, inv: Inverse, seconds: float) -> Trial:
    lam = inv.info.get("lambda_reached") if isinstance(inv.info, dict) else None
    return Trial(line.name, float(t), float(line.parameter(t)),
                 float(t * line.distance_per_t), inv.status, inv.message,
                 None if lam is None else float(lam),
                 float(inv.max_error) if inv.ok else None, seconds)


def search_lines(lines, invertible, resolution: float = NEAREST_RESOLUTION,
                 max_trials: int = 200):
    """The nearest invertible point on ``lines`` (see the module docstring).

    Parameters
    ----------
    lines : Line objects, all from the same requested output (not invertible)
    invertible : ``invertible(line, t) -> (ok, payload)``; ``payload`` is kept with the
        best point (an Inverse for the plant's search)
    resolution : bisection stops when the bracket in t is at most this wide
    max_trials : limit on calls of ``invertible``

    Returns
    -------
    ``(best, calls, exhausted)``: ``best`` is None or ``(line, t, t_fail, payload)``: the
    nearest invertible point found at ``t`` and the largest t below it on its line known
    not to be invertible (the bracket of the bisection); ``calls`` the number of calls of
    ``invertible``; ``exhausted`` True when ``max_trials`` stopped the search early.
    """
    if not resolution > 0:
        raise ValueError("the resolution must be positive")
    queue = sorted(((t * ln.distance_per_t, i, t) for i, ln in enumerate(lines)
                    for t in ln.grid()), key=lambda x: (x[0], x[1]))
    calls, best, best_d = 0, None, np.inf
    for d, i, t in queue:
        if d >= best_d:
            break
        if calls >= max_trials:
            return best, calls, True
        line = lines[i]
        ok, payload = invertible(line, t)
        calls += 1
        if not ok:
            continue
        lo, hi = max(t - line.step, 0.0), t
        while hi - lo > resolution * (1 + 1e-9):
            if calls >= max_trials:
                return _better(best, best_d, line, hi, lo, payload), calls, True
            mid = 0.5 * (lo + hi)
            ok, p = invertible(line, mid)
            calls += 1
            if ok:
                hi, payload = mid, p
            else:
                lo = mid
        best = _better(best, best_d, line, hi, lo, payload)
        best_d = best[1] * best[0].distance_per_t
    return best, calls, False


def _better(best, best_d, line, t, lo, payload):
    return (line, t, lo, payload) if t * line.distance_per_t < best_d else best


def _elastic_part(plant: Plant, output) -> tuple[dict, str, np.ndarray]:
    desc, _, _ = plant.output(output)
    key = "gamma" if "gamma" in desc else "weights"
    return desc, key, np.asarray(desc[key], float)


def _lines(X: np.ndarray, key: str, families, scan_step: float, max_move: float,
           move_step: float, entries=None) -> dict[str, list[Line]]:
    """The lines of every family around the elastic part X (Gamma or the weights)."""
    norm = float(np.linalg.norm(X))
    if not norm > 0:
        raise ValueError("the requested output's elastic part is zero (the rigid output): "
                         "no family of scaled or moved outputs around it")
    out = {}
    if "scale" in families:
        out["scale"] = [Line("scale", "scale", -X, scan_step, 1.0 - scan_step / 2, 1.0)]
    if "entry" in families:
        symbol = "Gamma" if key == "gamma" else "w"
        lines, seen = [], set()
        for idx in zip(*np.nonzero(X), strict=True):
            idx = tuple(int(i) for i in idx)
            label = "".join(str(i + 1) for i in idx)
            seen.add(label)
            if entries is not None and label not in entries:
                continue
            for sign in (1.0, -1.0):
                D = np.zeros_like(X)
                D[idx] = sign * X[idx]
                lines.append(Line("entry", f"{symbol}_{label} {'+' if sign > 0 else '-'}",
                                  D, move_step, max_move, abs(X[idx]) / norm, sign, idx))
        unknown = sorted(set(entries or ()) - seen)
        if unknown:
            raise ValueError(f"entries {unknown} are not non-zero entries of the output "
                             f"({symbol}_{'ij' if X.ndim == 2 else 'i'}, 1-based; non-zero: "
                             f"{', '.join(sorted(seen))})")
        out["entry"] = lines
    return out


@dataclass
class FamilyOutcome:
    """The search along one family: the nearest invertible point found (``line``, ``t``,
    ``t_fail`` the bracket's other end, ``inverse``) or None, the inversions it took
    (``trials``) and whether ``max_trials`` stopped it (``exhausted``)."""

    family: str
    line: Line | None
    t: float | None
    t_fail: float | None
    inverse: Inverse | None
    trials: int
    exhausted: bool

    def describe(self, X: np.ndarray) -> dict:
        """JSON-able fields: ``family``, ``found``, and when found ``line``, ``value``
        (the output's elastic part), ``scale`` (s) or ``entry`` ([i, j] 1-based) and
        ``move`` (m), ``distance`` (relative Frobenius ||X* - X|| / ||X||), ``bracket``
        (the family parameter of the found point and of the nearest point known not to
        be invertible), ``verdict``, ``max_e_inverse_m``; always ``trials``,
        ``exhausted``."""
        out = {"family": self.family, "found": self.line is not None,
               "trials": self.trials, "exhausted": self.exhausted}
        if self.line is None:
            return out
        ln = self.line
        value = X + self.t * ln.direction
        out.update(line=ln.name, value=value.tolist(),
                   scale=ln.parameter(self.t) if ln.family == "scale" else None,
                   entry=None if ln.entry is None else [i + 1 for i in ln.entry],
                   move=ln.parameter(self.t) if ln.family == "entry" else None,
                   distance=float(np.linalg.norm(value - X) / np.linalg.norm(X)),
                   bracket=[ln.parameter(self.t), ln.parameter(self.t_fail)],
                   verdict=self.inverse.zero_dynamics.verdict,
                   max_e_inverse_m=float(self.inverse.max_error))
        return out


@dataclass
class NearestResult:
    """The result of nearest_invertible: ``key`` (``gamma`` or ``weights``), the
    requested elastic part and its Inverse, the outcome of every family, the nearest of
    them (``best``, None if none was found or the requested output is invertible),
    every trial, the options and ``seconds``."""

    key: str
    requested_value: np.ndarray
    requested: Inverse
    families: dict
    trials: list = field(default_factory=list)
    options: dict = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def best(self) -> FamilyOutcome | None:
        """The family outcome with the smallest distance (None if none found)."""
        found = [f for f in self.families.values() if f.line is not None]
        return min(found, key=lambda f: f.t * f.line.distance_per_t, default=None)

    @property
    def found(self) -> Inverse | None:
        """The nearest invertible output's Inverse: the requested one when it is
        invertible, else the best family's (None if none was found)."""
        if self.requested.ok:
            return self.requested
        return None if self.best is None else self.best.inverse

    def value(self, outcome: FamilyOutcome) -> np.ndarray:
        """The elastic part (Gamma or w) of a family's found output."""
        return self.requested_value + outcome.t * outcome.line.direction

    def summary(self) -> dict:
        """JSON-able fields: ``key``; ``requested`` (``value``, ``status``,
        ``message``, ``verdict``, ``lambda_reached``: the amplitude a stalled
        continuation reached, ``max_e_inverse_m`` if it is invertible); ``families``
        (FamilyOutcome.describe of each); ``found`` (the nearest of them, or the
        requested output itself with distance 0 when it is invertible; None when none
        was found); ``trials`` (Trial.as_dict of every inversion); ``options``;
        ``seconds``."""
        req, X = self.requested, self.requested_value
        out = {"key": self.key,
               "requested": {"value": X.tolist(), "status": req.status,
                             "message": req.message, "verdict": req.zero_dynamics.verdict,
                             "lambda_reached": req.info.get("lambda_reached"),
                             "max_e_inverse_m": req.max_error if req.ok else None},
               "families": {k: f.describe(X) for k, f in self.families.items()},
               "found": None, "trials": [t.as_dict() for t in self.trials],
               "options": self.options, "seconds": self.seconds}
        if req.ok:
            out["found"] = {"family": None, "line": None, "value": X.tolist(),
                            "distance": 0.0, "verdict": req.zero_dynamics.verdict,
                            "max_e_inverse_m": req.max_error}
        elif self.best is not None:
            out["found"] = out["families"][self.best.family]
        return out


def nearest_invertible(plant: Plant, output, method: str = "stable",
                       approach: str | None = None, *, families=FAMILIES,
                       resolution: float = NEAREST_RESOLUTION, scan_step: float = SCAN_STEP,
                       max_move: float = MAX_MOVE, move_step: float = MOVE_STEP,
                       entries=None, max_trials: int = 100, tol: float | None = None,
                       grid_dt: float = INVERSE_DT, screen: bool = True,
                       progress=None) -> NearestResult:
    """The output nearest to ``output`` whose inverse model by ``method`` exists along the
    whole path, searched along stated families (module docstring).

    Parameters
    ----------
    plant : a TreePlant or LoopPlant (relocate.plant)
    output : the requested output (a choice of ``plant.output``: ``geometric``,
        ``{"gamma": ...}``, ``{"weights": ...}``, ...)
    method, approach, tol, grid_dt : the inversion (Plant.invert)
    families : a subset of FAMILIES, each searched on its own: ``scale`` (s X, s in
        (0, 1]) and ``entry`` (one non-zero entry moved by m, |m| <= ``max_move``)
    resolution : width of the final bisection bracket in s or m (default 1e-3)
    scan_step, move_step : grid steps of s and of m (defaults 0.005, 0.01)
    entries : restrict the entry family to these entries (``"21"``: Gamma_21, 1-based;
        ``"3"``: w_3); None for every non-zero entry
    max_trials : limit on the inversions of each family's search
    screen : reject a trial whose decoupling matrix turns singular along the quasi-static
        path before any BVP is solved (relocate.plant.screen; the stable inversion of a
        tree without gravity); the requested output is always inverted in full
    progress : optional callback ``progress(trial)`` after every inversion

    Returns
    -------
    NearestResult. When the requested output is itself invertible it is the answer
    (distance 0, no search).

    Raises
    ------
    ValueError for an output, family, entry or step the plant does not have.
    """
    t0 = time.perf_counter()
    families = tuple(dict.fromkeys(families))
    if set(families) - set(FAMILIES) or not families:
        raise ValueError(f"families must be a non-empty subset of {FAMILIES}, not "
                         f"{families}")
    for name, v in (("resolution", resolution), ("scan_step", scan_step),
                    ("move_step", move_step), ("max_move", max_move)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be positive, not {v}")
    if not (scan_step < 1 and move_step <= max_move < 1 and resolution < 1):
        raise ValueError("need scan_step < 1, resolution < 1 and move_step <= max_move < 1")
    if int(max_trials) < 1:
        raise ValueError("max_trials must be at least 1")
    desc, key, X = _elastic_part(plant, output)
    lines = _lines(X, key, families, scan_step, max_move, move_step, entries)
    options = {"method": method, "approach": approach, "families": list(families),
               "resolution": resolution, "scan_step": scan_step, "max_move": max_move,
               "move_step": move_step, "entries": None if entries is None else
               list(entries), "max_trials": int(max_trials)}
    screened = screen and screens(plant, method)
    options["screen"] = screened

    def invert(value) -> Inverse:
        inv = plant.invert({**desc, key: value.tolist()}, method, approach, tol=tol,
                           grid_dt=grid_dt)
        zd = inv.zero_dynamics
        if method == "classical" and inv.ok and zd.verdict != "minimum_phase":
            inv.status = "non_minimum_phase"
            inv.message = (f"the forward integration ran to the end, but the zero dynamics "
                           f"are {zd.verdict} (largest Re {zd.margin:.4g} 1/s): the internal "
                           "dynamics grow, and a classical inverse is bounded only for a "
                           "minimum-phase output")
        return inv

    requested = invert(X)
    trials: list[Trial] = []
    outcomes = {}
    if not requested.ok:
        def invertible(line, t):
            ts = time.perf_counter()
            value = X + t * line.direction
            verdict = (quasi_static_screen(plant.system, value, plant.trajectory)
                       if screened else None)
            if verdict is not None and verdict.singular:
                trials.append(Trial(line.name, float(t), float(line.parameter(t)),
                                    float(t * line.distance_per_t), "singular_decoupling",
                                    verdict.message, None, None, time.perf_counter() - ts,
                                    screened=True))
                if progress is not None:
                    progress(trials[-1])
                return False, None
            inv = invert(value)
            trials.append(_trial(line, t, inv, time.perf_counter() - ts))
            if progress is not None:
                progress(trials[-1])
            return inv.ok, inv

        for fam, fam_lines in lines.items():
            best, calls, exhausted = search_lines(fam_lines, invertible, resolution,
                                                  int(max_trials))
            line, t, t_fail, inv = best if best is not None else (None,) * 4
            outcomes[fam] = FamilyOutcome(fam, line, t, t_fail, inv, calls, exhausted)
    return NearestResult(key, X, requested, outcomes, trials, options,
                         time.perf_counter() - t0)
