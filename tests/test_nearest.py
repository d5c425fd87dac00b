"""The nearest invertible output (relocate.plant.nearest; issue 14, part A): the search
itself on synthetic lines and a stand-in plant whose invertibility is known, and the
README's subsection "S2: the nearest invertible output" pinned on the paper's reduction
(2 bare modes per arm).

``PAPER_SYSTEM`` names the system with the paper's reduction, the preset ``serial-paper``
(``RELOCATE_PAPER_SYSTEM`` overrides it); the fixture checks that it really is 2 bare
modes, so pointing it elsewhere fails loudly.

Tolerances. The search is deterministic (same inversions, same bits); what the README
prints of it is checked where it can fail independently of the search's path: the found
output is invertible and the bracket's other end, one resolution away, is not (two
inversions each). Its distance and error are compared at their printed digits: the
inverse model's max e moves by 0.03 mm per 1e-3 of s and by 0.02 mm per 1e-3 of the move
of Gamma_11 (measured, 2026-12-15), so a found point one resolution off would show in the
printed digits, and the printed digits of the bracket are those of the resolution.
"""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest
from readme_tables import (
    assert_nearest_row,
    assert_printed,
    nearest_row_gammas,
    numbers,
    table_after,
)

from relocate.cli import main
from relocate.plant import make_plant
from relocate.plant.nearest import Line, nearest_invertible, search_lines
from relocate.plant.screen import quasi_static_screen

PAPER_SYSTEM = os.environ.get("RELOCATE_PAPER_SYSTEM", "serial-paper")
SECTION = "# S2: the nearest invertible output"


# ------------------------------------------------------------ the search on known lines
def _known(thresholds):
    """``invertible(line, t)``: True for t >= thresholds[line.name]; records the calls."""
    calls = []

    def invertible(line, t):
        calls.append((line.name, t))
        return t >= thresholds[line.name], t

    return invertible, calls


def _line(name, per_t, step=0.01, t_max=0.05):
    return Line("entry", name, np.zeros(1), step, t_max, per_t)


def test_search_finds_the_nearest_threshold_to_the_resolution():
    lines = [_line("a", 1.0), _line("b", 0.1, t_max=0.5), _line("c", 0.5)]
    invertible, calls = _known({"a": 0.0137, "b": 0.3141, "c": 1.0})
    best, n, exhausted = search_lines(lines, invertible, resolution=1e-3)
    line, t, t_fail, payload = best
    # a's 0.0137 is distance 0.0137; b's 0.3141 x 0.1 = 0.03141: a is the nearest
    assert line.name == "a" and not exhausted and n == len(calls)
    assert t_fail < 0.0137 <= t and t - t_fail <= 1e-3 and payload == t
    # best first: the other lines are walked up to the distance of a's first invertible
    # grid point (0.02), and after its bisection no further
    per_t = {"a": 1.0, "b": 0.1, "c": 0.5}
    assert max(tt * per_t[ln] for ln, tt in calls) <= 0.02 + 1e-12
    assert ("b", 0.19) in calls and ("b", 0.2) not in calls and ("c", 0.04) not in calls


def test_search_misses_a_window_narrower_than_the_grid_and_stops_at_the_limit():
    """The stated limitation: the grid is walked, a window between two grid points is
    not seen; and max_trials ends the search with ``exhausted``."""
    line = _line("w", 1.0)

    def window(ln, t):
        return 0.0212 <= t <= 0.0288, t

    best, n, exhausted = search_lines([line], window, resolution=1e-3)
    assert best is None and n == 5 and not exhausted
    invertible, _ = _known({"w": 0.045})
    best, n, exhausted = search_lines([line], invertible, max_trials=3)
    assert best is None and n == 3 and exhausted
    with pytest.raises(ValueError, match="resolution"):
        search_lines([line], invertible, resolution=0.0)


class _StandIn:
    """A plant whose output {"gamma": G} is invertible when G[0, 0] <= 0.95 G0[0, 0] or
    G[1, 1] >= 1.02 G0[1, 1] (stable: a stalled continuation otherwise)."""

    G0 = np.array([[20.0, 0.0], [5.0, 50.0]])

    def __init__(self):
        self.calls = 0

    def output(self, choice):
        if choice == "geometric":
            choice = {"gamma": self.G0}
        return {"gamma": np.asarray(choice["gamma"], float).tolist()}, "gamma", None

    def invert(self, desc, method, approach, tol=None, grid_dt=None):
        self.calls += 1
        G = np.asarray(desc["gamma"])
        ok = G[0, 0] <= 0.95 * self.G0[0, 0] + 1e-12 or G[1, 1] >= 1.02 * self.G0[1, 1] - 1e-12
        return SimpleNamespace(ok=ok, status="ok" if ok else "singular_decoupling",
                               message="" if ok else "stalled", info={"lambda_reached":
                               1.0 if ok else 0.5}, max_error=1e-3 if ok else np.inf,
                               zero_dynamics=SimpleNamespace(verdict="non_minimum_phase"))


def test_nearest_invertible_reports_each_family_and_the_nearest():
    plant = _StandIn()
    res = nearest_invertible(plant, "geometric", resolution=1e-3)
    s = res.summary()
    assert s["requested"]["status"] == "singular_decoupling"
    assert s["requested"]["lambda_reached"] == 0.5
    scale, entry = s["families"]["scale"], s["families"]["entry"]
    norm = np.linalg.norm(_StandIn.G0)
    # the scale s: G[0, 0] <= 0.95 G0[0, 0] <=> s <= 0.95 (G[1, 1] falls with s)
    assert 0.95 - 1e-3 <= scale["scale"] <= 0.95 and scale["bracket"][1] > 0.95
    assert scale["distance"] == pytest.approx(1 - scale["scale"])
    # single entries: Gamma_11 -5 % (distance 1/norm) or Gamma_22 +2 % (1/norm): a tie
    # broken by the order of the lines; both are at 1 / ||G0||
    assert entry["distance"] == pytest.approx(1.0 / norm, abs=1e-3 * 50 / norm)
    assert entry["line"] in ("Gamma_11 -", "Gamma_22 +")
    assert s["found"] == entry and s["found"]["distance"] < scale["distance"]
    np.testing.assert_allclose(np.asarray(s["found"]["value"]) - _StandIn.G0,
                               res.value(res.best) - _StandIn.G0)
    assert plant.calls == 1 + len(s["trials"]) == 1 + scale["trials"] + entry["trials"]
    # an invertible request is its own answer, without a search
    plant = _StandIn()
    res = nearest_invertible(plant, {"gamma": 0.9 * _StandIn.G0})
    assert res.found is res.requested and plant.calls == 1
    assert res.summary()["found"]["distance"] == 0.0
    # bad options are one-line ValueErrors
    for kw, text in (({"families": ("shear",)}, "families"), ({"resolution": -1}, "resolution"),
                     ({"entries": ["12"]}, "not non-zero entries"),
                     ({"max_move": 0.005}, "move_step <= max_move")):
        with pytest.raises(ValueError, match=text):
            nearest_invertible(_StandIn(), "geometric", **kw)
    with pytest.raises(ValueError, match="rigid output"):
        nearest_invertible(_StandIn(), {"gamma": np.zeros((2, 2))})


# ------------------------------------------------------------ the README, paper's reduction
@pytest.fixture(scope="module")
def paper():
    plant = make_plant(PAPER_SYSTEM)
    assert (plant.spec.reduction, plant.spec.modes) == ("bare", 2), (
        f"{PAPER_SYSTEM!r} is not the paper's reduction (2 bare modes per arm): set "
        "RELOCATE_PAPER_SYSTEM")
    return plant


def _plant(reduction: str, paper_plant):
    if reduction.startswith("bare 2"):
        return paper_plant
    if reduction == "arm 3 (quadratic)":  # the default model
        return make_plant("serial", kinematics="quadratic")
    assert reduction == "arm 3 (linear)", reduction
    return make_plant(PAPER_SYSTEM, modes=3, reduction="arm", kinematics="linear")


def _rows():
    return {(r["reduction"], r["family"]): r for r in table_after(SECTION)}


@pytest.mark.parametrize("reduction, family", [
    ("bare 2 (paper)", "scale"), ("bare 2 (paper)", "entry"),
    pytest.param("arm 3 (linear)", "scale", marks=pytest.mark.slow),
    pytest.param("arm 3 (quadratic)", "scale", marks=pytest.mark.slow)])
def test_readme_brackets_of_the_nearest_invertible_output(paper, reduction, family):
    """Each row: the found output is invertible along the whole path, with the printed
    distance, inverse-model error and verification-simulation error (joint PID); the
    printed other end of the bracket (one resolution nearer) is not invertible. The arm-3
    entry rows are S2* of the default model and of its linear kinematics, checked so by
    tests/test_readme_numbers.py beside the case tables that print them. (The
    arm-3 rows' failing ends take 10-30 s each, hence slow; their trial counts come from
    the README's runs of the whole search, 14.5 min on the linear kinematics and 2.5 min
    on the quadratic, which no test repeats.) The failure screen (relocate.plant.screen)
    does not reject the found output (a rejected invertible output would change the
    search's answer; a failing end it lets through is inverted in full)."""
    plant, row = _plant(reduction, paper), _rows()[(reduction, family)]
    assert_nearest_row(plant, row)
    G_found, _ = nearest_row_gammas(plant.gamma("geometric"), row)
    assert not _screen(plant, G_found).singular


def _screen(plant, G):
    verdict = quasi_static_screen(plant.system, G, plant.trajectory)
    assert verdict is not None
    return verdict


def test_readme_scale_family_search(paper):
    """The scale family's search (7 inversions) ends where the README says, in full
    (every trial a stable inversion) and with the failure screen (relocate.plant.screen):
    the screen rejects no trial that inverts (a trial it lets through is inverted in full,
    so a failure it misses costs time, never a different answer), and both searches take
    the same trials to the same bits."""
    res = nearest_invertible(paper, "geometric", families=("scale",), screen=False)
    X = paper.gamma("geometric")
    for trial in res.trials:
        singular = _screen(paper, X + trial.t * -X).singular  # the scale line
        assert not (singular and trial.ok), (trial.parameter, trial.status)
    screened = nearest_invertible(paper, "geometric", families=("scale",))
    assert screened.options["screen"] and any(t.screened for t in screened.trials)
    f = res.summary()["families"]["scale"]
    assert screened.summary()["families"]["scale"] == f
    assert np.array_equal(screened.found.u, res.found.u)
    row = _rows()[("bare 2 (paper)", "scale")]
    assert f["found"]
    assert_printed(f["scale"], numbers(row["found"])[0], what="s*")
    assert_printed(f["bracket"][1], numbers(row["not invertible at"])[0], what="s fail")
    assert f["bracket"][1] - f["scale"] <= 1e-3
    assert f["trials"] == int(row["inversions"])


def test_readme_entry_family_search_and_s2_star(s2_star_paper):
    """The search of case S2* (both families, about 30 inversions, 1-2 min; rerun at full
    size and pinned by the nightly ``relocate cases --check``, entry S2*-serial-paper,
    whose reference gives its outcome here): the nearest is the README's, and its
    verification simulation's error (recomputed) is printed; S2* is below S3's printed
    error (the paper's ordering S2 < S3, README)."""
    s = s2_star_paper
    assert s["status"] == "ok", s["message"]
    n = s["nearest"]
    rows = _rows()
    for fam in ("scale", "entry"):
        f, row = n["families"][fam], rows[("bare 2 (paper)", fam)]
        assert f["found"] and f["trials"] == int(row["inversions"]), fam
        assert_printed(f["distance"], row["distance"], what=f"{fam} distance")
    row = rows[("bare 2 (paper)", "entry")]
    assert n["found"]["family"] == "entry" and n["found"]["line"].startswith(
        "Gamma_" + numbers(row["found"])[0].lstrip("_"))
    assert_printed(s["max_e_abs_m"], numbers(row["simulation max e_abs"])[0], scale=1e3,
                   what="S2* simulation (mm)")
    s3 = next(r for r in table_after("On the paper's model (`relocate cases")
              if r["case"] == "S3")
    assert s["max_e_abs_m"] * 1e3 < float(numbers(s3["max e_abs (simulation)"])[0])


def test_readme_no_single_move_of_the_other_entries_solves(paper):
    """README: the entry family restricted to Gamma_12, 21, 22, 23, 24 (the 1 % grid up
    to +/-5 %, 50 inversions, 79 s) finds nothing; every trial stalls, within the
    printed range of the path. The search's lines and grid give the 50 inversions; of
    them the 10 at the +/-5 % ends are run here (the whole search is the README's
    command): they hold both ends of the printed range in the full run (measured: the
    smallest stall 0.2 % at Gamma_24 -5 %, the largest 87.5 % at Gamma_12 -5 %), and all
    stall at a singular decoupling matrix."""
    import re

    from readme_tables import documents_text

    from relocate.plant.nearest import MAX_MOVE, MOVE_STEP, SCAN_STEP, _lines

    text = " ".join(documents_text().split())
    m = re.search(r"--entries 12,21,22,23,24`: the 1 % grid up to \+/-5 %, (\d+) inversions,"
                  r" .*? all stall, at ([\d.]+) to ([\d.]+) % of the path", text)
    assert m, "the README's sentence on the other entries"
    X = paper.gamma("geometric")
    lines = _lines(X, "gamma", ("entry",), SCAN_STEP, MAX_MOVE, MOVE_STEP,
                   ["12", "21", "22", "23", "24"])["entry"]
    assert sum(len(ln.grid()) for ln in lines) == int(m[1])
    lams = []
    for ln in lines:
        t = ln.grid()[-1]
        assert t == pytest.approx(0.05)
        inv = paper.invert({"gamma": (X + t * ln.direction).tolist()}, "stable")
        assert inv.status == "singular_decoupling", (ln.name, inv.message)
        assert _screen(paper, X + t * ln.direction).singular, ln.name
        lams.append(100 * inv.info["lambda_reached"])
    assert_printed(min(lams), m[2], what="smallest stall (%)")
    assert_printed(max(lams), m[3], what="largest stall (%)")


def test_readme_paper_variation_stalls_where_the_readme_says(paper):
    """The paper's own variation (Gamma_21 13.500 -> 13.375, Gamma_22 88.897 -> 92.5,
    as relative moves of this model's geometric Gamma) has no bounded inverse either: the
    continuation stalls at the printed share of the path."""
    import re

    from readme_tables import documents_text

    text = " ".join(documents_text().split())
    head = text.index(SECTION)
    m = re.search(r"paper's own variation[^.]*?stalls at ([\d.]+) % of the path", text[head:])
    assert m, "the README's sentence on the paper's variation"
    G = paper.gamma("geometric")
    G[1, 0] *= 13.375 / 13.500
    G[1, 1] *= 92.5 / 88.897
    inv = paper.invert({"gamma": G}, "stable")
    assert inv.status == "singular_decoupling"
    assert _screen(paper, G).singular
    assert_printed(100 * inv.info["lambda_reached"], m.group(1), what="stall (%)")


# ------------------------------------------------------------ the command
def test_cli_nearest_invertible_bad_input_is_one_line(capsys):
    for argv, text in (
            (["--families", "shear"], "families"),
            (["--resolution", "0"], "resolution"),
            (["--entries", "13"], "not non-zero entries")):
        # on the paper's model Gamma_13 is zero (2 shape functions per arm)
        rc = main(["invert", PAPER_SYSTEM, "--output", "geometric", "--method", "stable",
                   "--nearest-invertible", *argv])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and "Traceback" not in err and len(err.splitlines()) == 1, err
        assert err.startswith("relocate: error:") and text in err, err


def test_cli_nearest_invertible_json(tmp_path, capsys):
    """An invertible request (0.97 x geometric) is its own nearest: one inversion, the
    JSON's ``nearest`` says so."""
    import json

    from relocate.outputs import geometric_gamma

    plant = make_plant("serial")
    f = tmp_path / "g.json"
    f.write_text(json.dumps({"gamma": (0.97 * geometric_gamma(plant.system)).tolist()}))
    out = tmp_path / "n.json"
    rc = main(["invert", "serial", "--output", str(f), "--method", "stable",
               "--nearest-invertible", "--json", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0 and "its own nearest invertible output" in printed
    n = json.loads(out.read_text())["nearest"]
    assert n["found"]["distance"] == 0.0 and n["trials"] == []
    assert n["requested"]["status"] == "ok"


# ------------------------------------------------------------ the parallel machine
@pytest.fixture(scope="module")
def parallel():
    """The parallel preset on the linear kinematics, on which the README's search of the
    weights was made."""
    return make_plant("parallel", kinematics="linear")


def test_parallel_weights_lines_and_an_invertible_request(parallel):
    """The same search on the weights of Eq. (57): the entry family's lines are named
    w_i, and the exact output w = 1 (P4, stable) is its own nearest invertible output
    after one inversion."""
    res = nearest_invertible(parallel, "exact", "stable", families=("scale",))
    assert res.key == "weights" and res.requested.ok and res.found is res.requested
    assert res.trials == [] and res.summary()["found"]["distance"] == 0.0
    with pytest.raises(ValueError, match=r"not non-zero entries .*w_i, 1-based; non-zero: 1, 2"):
        nearest_invertible(parallel, "exact", "stable", entries=["7"])
