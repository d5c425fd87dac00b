"""The result tables of the README and of docs/ as data, for the tests that pin every
number in them.

A number printed in the README is checked at the precision it is printed with: half a
unit of its last digit (``printed_tolerance``), unless a test states a wider tolerance
from a measured spread. So a README edited by hand, or a result that moved, fails a test.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: the user documents whose numbers the tests pin: the README, the results, the
#: verification, then the other docs/*.md (a sentence a test looks for is found in the
#: first document that has it)
_FIRST = ("results.md", "verification.md")
DOCUMENTS = (README, *(ROOT / "docs" / name for name in _FIRST),
             *sorted(p for p in (ROOT / "docs").glob("*.md") if p.name not in _FIRST))


def documents_text() -> str:
    """The text of every user document (README first, then docs/), one after the other."""
    return "\n\n".join(path.read_text() for path in DOCUMENTS)

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", re.IGNORECASE)


def table_after(marker: str, readme: Path | None = None) -> list[dict[str, str]]:
    """The first markdown table after the first line containing ``marker`` (in
    ``readme``, or in the first of DOCUMENTS that has it): a list of rows, each a dict
    from the header's cells to the row's cells (stripped)."""
    for path in (DOCUMENTS if readme is None else (readme,)):
        lines = path.read_text().splitlines()
        start = next((i for i, line in enumerate(lines) if marker in line), None)
        if start is not None:
            break
    else:
        raise AssertionError(f"no document has a line with {marker!r}")
    i = next(j for j in range(start, len(lines)) if lines[j].lstrip().startswith("|"))
    rows = []
    while i < len(lines) and lines[i].lstrip().startswith("|"):
        rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
        i += 1
    head, body = rows[0], rows[2:]  # rows[1] is the |---| separator
    return [dict(zip(head, r, strict=True)) for r in body]


def numbers(cell: str) -> list[str]:
    """The numbers written in a cell, as printed (``"1.70, 7.77"`` -> ``["1.70", "7.77"]``)."""
    return _NUMBER.findall(cell)


def printed_tolerance(text: str) -> float:
    """Half a unit of the last printed digit of a number (``"116.3"`` -> 0.05,
    ``"2.9e-8"`` -> 0.05e-8)."""
    mant, _, exp = text.lower().partition("e")
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return 0.5 * 10.0 ** (-decimals) * 10.0 ** (int(exp) if exp else 0)


#: Below a nanometre an end-effector error is the servo solver's noise (case P4, the
#: exact output; measured 2.86e-8 mm with OpenBLAS's default threads and 3.70e-8 mm with
#: one thread, as the test workers run): such a printed value is pinned to
#: SOLVER_NOISE_REL of itself instead of its printed digits.
NOISE_FLOOR_MM = 1e-6
SOLVER_NOISE_REL = 0.35


def assert_printed_mm(value_m: float, text: str, what: str = "") -> None:
    """An end-effector error ``value_m`` (m) equals the printed millimetres ``text`` to its
    printed precision, or to SOLVER_NOISE_REL below NOISE_FLOOR_MM."""
    rel = SOLVER_NOISE_REL if abs(float(text)) < NOISE_FLOOR_MM else 0.0
    assert_printed(value_m, text, scale=1e3, rel=rel, what=what)


def assert_printed(value: float, text: str, *, scale: float = 1.0, rel: float = 0.0,
                   what: str = "") -> None:
    """``value * scale`` equals the printed number ``text`` to its printed precision
    (or to ``rel`` relative, if that is wider)."""
    printed = float(text)
    tol = max(printed_tolerance(text), rel * abs(printed)) * (1 + 1e-9)
    got = value * scale
    assert abs(got - printed) <= tol, f"{what}: computed {got!r}, README {text} (+/- {tol:g})"


#: verdict cells of the README's case tables -> the summaries' verdicts
VERDICTS = {"minimum phase": "minimum_phase", "non-minimum phase": "non_minimum_phase"}


def assert_parallel_case_table(printed: list[dict], runs: dict, residual: float) -> None:
    """A README table of cases P1-P4 (``relocate cases parallel``) against the case runs
    (name -> relocate.cases.CaseRun): status, verdict, max e_abs (assert_printed_mm),
    peak forces at their printed digits, and the largest constraint residual below
    ``residual`` (m) and within a factor 10 of what is printed (it is rounding or a
    Newton tolerance, not a figure with digits)."""
    rows = {row["case"]: row for row in printed}
    assert list(rows) == ["P1", "P2", "P3", "P4"]
    for name, row in rows.items():
        s = runs[name].summary
        assert s["status"] == "ok", (name, s["message"])
        assert s["verdict"] == VERDICTS[row["verdict"]], name
        assert_printed_mm(s["max_e_abs_m"], numbers(row["max e_abs (simulation)"])[0],
                          what=f"{name} e_abs (mm)")
        for v, text in zip(s["peak_input"], numbers(row["peak F1, F2 (N)"]), strict=True):
            assert_printed(v, text, what=f"{name} peak force")
        res = float(numbers(row["max constraint residual"])[0])
        assert s["max_constraint_residual"] < min(residual, 10 * res), name


def nearest_row_gammas(G: np.ndarray, row: dict[str, str]) -> tuple[np.ndarray, np.ndarray]:
    """The output a row of the README's nearest-invertible table names, from the
    geometric Gamma ``G``: scale s x G, or one entry moved by m %; and the other end of
    its bracket."""
    found, fail = numbers(row["found"]), numbers(row["not invertible at"])
    if row["family"] == "scale":
        return G * float(found[0]), G * float(fail[0])
    i, j = (int(c) - 1 for c in found[0])
    moved = []
    for text in (found[1], fail[0]):
        X = G.copy()
        X[i, j] *= 1 + float(text) / 100
        moved.append(X)
    return moved[0], moved[1]


def assert_nearest_row(plant, row: dict[str, str]):
    """A row of the README's nearest-invertible table on ``plant`` (a serial plant): the
    found output inverts (stable) along the whole path with the printed distance,
    inverse-model error and verification-simulation error, and the other end of the
    bracket has no bounded inverse (singular decoupling). Returns (found Gamma, its
    inverse, its simulation)."""
    G = plant.gamma("geometric")
    G_found, G_fail = nearest_row_gammas(G, row)
    what = f"{row['reduction']} {row['family']}"
    found = plant.invert({"gamma": G_found}, "stable")
    assert found.ok, found.message
    assert_printed(np.linalg.norm(G_found - G) / np.linalg.norm(G), row["distance"],
                   what=f"{what} distance")
    assert_printed(found.max_error, numbers(row["inverse model max e"])[0], scale=1e3,
                   what=f"{what} max e (mm)")
    sim = plant.simulate(found)
    assert sim.ok, sim.message
    assert_printed(sim.max_e_abs, numbers(row["simulation max e_abs"])[0], scale=1e3,
                   what=f"{what} simulation (mm)")
    fail = plant.invert({"gamma": G_fail}, "stable")
    assert fail.status == "singular_decoupling", (fail.status, fail.message)
    return G_found, found, sim


def reference_result(entry: str) -> dict:
    """The stored values of a ``relocate cases --check`` entry (relocate/cases/reference/)
    as the nested result of its run (dotted keys unfolded): what the nightly check pins at
    full size, for the tests that compare it with the printed tables."""
    from relocate.cases.check import load_reference

    out: dict = {}
    for key, value in load_reference(entry)["values"].items():
        *parents, last = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return out
