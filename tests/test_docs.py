"""The user documents themselves: the README stays a page for users (at most 300 lines,
its commands parse, its spec example is the example file the tests run), no user
document names an issue, and the README's table of results at a glance repeats the
numbers of the documents' tables that the other tests pin (tests/readme_tables.py), so
that it is pinned through them."""

from __future__ import annotations

import re
import shlex

import pytest
from readme_tables import (
    DOCUMENTS,
    NOISE_FLOOR_MM,
    README,
    ROOT,
    SOLVER_NOISE_REL,
    numbers,
    table_after,
)

from relocate.cli import build_parser

MAX_README_LINES = 300
GLANCE = "<!-- results at a glance -->"


def test_the_readme_is_at_most_300_lines():
    assert len(README.read_text().splitlines()) <= MAX_README_LINES


@pytest.mark.parametrize("path", DOCUMENTS, ids=lambda p: p.name)
def test_no_user_document_names_an_issue(path):
    """History lives in git: a user document says what is, not which ticket made it."""
    found = [line for line in path.read_text().splitlines()
             if re.search(r"\bissues?\b|#\d+\b", line, re.IGNORECASE)]
    assert not found, found


def _readme_commands() -> list[list[str]]:
    text = README.read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    out = []
    for block in blocks:
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            for part in line.split("&&"):
                words = shlex.split(part)
                if words and words[0] == "relocate":
                    out.append(words[1:])
    return out


def test_every_relocate_command_of_the_readme_parses():
    """Each ``relocate ...`` line of the README's shell blocks is accepted by the CLI's
    parser as printed (running them is the tour; the tests run each command's code)."""
    commands = _readme_commands()
    assert {c[0] for c in commands} >= {"optimize", "describe", "fidelity", "invert", "cases",
                                        "verify", "serve", "nightly"}
    parser = build_parser()
    for argv in commands:
        parser.parse_args(argv)


def test_the_readme_spec_is_the_example_file():
    """The spec of "Your own machine" is examples/two_link.yaml as it is, which
    tests/test_examples.py runs through the cases."""
    text = README.read_text()
    block = re.search(r"```yaml\n(.*?)```", text, re.S).group(1)
    assert block == (ROOT / "examples" / "two_link.yaml").read_text()


def _same(glance: str, printed: str) -> bool:
    """The numbers of two cells are the same, to the servo solver's noise below a
    nanometre (readme_tables.SOLVER_NOISE_REL)."""
    a, b = ([float(x) for x in numbers(c)] for c in (glance, printed))
    return len(a) == len(b) and all(
        x == y or (abs(y) < NOISE_FLOOR_MM and abs(x - y) <= SOLVER_NOISE_REL * abs(y))
        for x, y in zip(a, b, strict=True))


def _cell(marker: str, key: str, value: str, column: str, doc=None) -> str:
    row = next(r for r in table_after(marker, doc) if r[key] == value)
    return row[column]


def test_the_results_at_a_glance_are_the_pinned_tables():
    """Every number of the glance table is the number of the pinned table it names: the
    default model's case tables (tests/test_readme_numbers.py,
    tests/test_parallel_default.py), the default model's engine table
    (tests/test_readme_engine.py) and the methods' table (docs/compare.md, pinned by
    tests/test_compare.py and the nightly's compare job)."""
    glance = {r["case"]: r for r in table_after(GLANCE, README)}
    serial = "On the default model (3 `arm` modes per elastic part"
    parallel = "On the default model (6 + 3 `arm` modes, quadratic kinematics)"
    engine = "<!-- engine table, default model -->"
    for case in ("S1", "S2*", "S3"):
        assert _same(glance[case]["relocate, default model"],
                     _cell(serial, "case", case, "max e_abs (simulation)")), case
    for case in ("P1", "P2", "P3", "P4"):
        assert _same(glance[case]["relocate, default model"],
                     _cell(parallel, "case", case, "max e_abs (simulation)")), case
    for case in ("S1", "S2*", "S3", "P1", "P4"):
        printed = _cell(engine, "case", case, "engine, open loop: max e_abs (e_ip, e_op)")
        assert _same(glance[case]["engine, open loop"], numbers(printed)[0]), case
        predicted = _cell(engine, "case", case, "project's prediction (its simulation, PID)")
        assert _same(glance[case]["relocate, default model"], predicted), case
    compare = ROOT / "docs" / "compare.md"
    other = glance["serial, other methods"]
    for column, key in (("relocate, default model", "simulation + PID"),
                        ("engine, open loop", "engine, open loop")):
        assert _same(other[column], ", ".join(
            numbers(_cell("## The serial manipulator", "method", m, key, compare))[0]
            for m in ("zvd", "ei", "ocp"))), column
