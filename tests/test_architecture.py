"""The package's layers (docs/architecture.md): parsed from the sources with ast, every
import of a project module must go to the same layer or a lower one, and the imports
must not form a cycle. Module and function sizes are bounded, so that the tree stays
readable (a compiled kernel may be longer if its docstring says why)."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the layers, lowest first: (name, module prefixes). A module belongs to the layer of its
#: longest matching prefix.
LAYERS = [
    ("numerics and data", ["relocate", "relocate.model", "relocate.systems", "relocate.integrate",
                           "relocate.report", "relocate.defaults"]),
    ("outputs, trajectory, kinematics", ["relocate.outputs", "relocate.trajectory",
                                         "relocate.kinematics"]),
    ("inversion", ["relocate.inversion"]),
    ("zero dynamics, criterion, simulation", ["relocate.zero_dynamics",
                                              "relocate.relocation.criterion",
                                              "relocate.relocation.weights",
                                              "relocate.simulation", "relocate.describe",
                                              "relocate.fidelity", "relocate.verify"]),
    ("plant", ["relocate.plant"]),
    ("relocation", ["relocate.relocation", "relocate.sensitivity"]),
    ("cases", ["relocate.cases"]),
    ("baselines", ["relocate.baselines"]),
    ("tasks", ["relocate.tasks"]),
    ("jobs, api, cli", ["relocate.jobs", "relocate.client", "relocate.nightly",
                        "relocate.cli", "relocate.commands", "api"]),
]

MAX_MODULE_LINES = 420
MAX_FUNCTION_LINES = 110


def _modules():
    for pkg in ("relocate", "api"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            yield name, path


def _layer(module: str) -> int:
    best, level = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, level = len(p), i
    assert level is not None, f"{module} is in no layer of LAYERS"
    return level


def _imports(name: str, path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
                names = [f"{mod}.{a.name}" for a in node.names]
            else:
                mod = node.module or ""
                names = [f"{mod}.{a.name}" for a in node.names]
            candidates = [mod, *names]
        elif isinstance(node, ast.Import):
            candidates = [a.name for a in node.names]
        else:
            continue
        for c in candidates:
            if c.split(".")[0] in ("relocate", "api"):
                out.add(c)
    return out


MODULES = dict(_modules())


def _resolve(target: str) -> str | None:
    """The project module an imported name lives in (``relocate.x.y`` may be the name
    ``y`` of module ``relocate.x``)."""
    while target and target not in MODULES:
        target = target.rpartition(".")[0]
    return target or None


def _graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports. A module's own ancestor packages are
    left out: Python imports them before the module anyway (``from . import x`` names
    the package but loads ``x``)."""
    return {name: {m for t in _imports(name, path) if (m := _resolve(t)) and m != name
                   and not name.startswith(m + ".")}
            for name, path in MODULES.items()}


def test_every_module_is_in_a_layer():
    for name in MODULES:
        _layer(name)


def test_no_import_goes_up_the_layers():
    bad = []
    for name, deps in _graph().items():
        for d in deps:
            if _layer(d) > _layer(name):
                bad.append(f"{name} ({LAYERS[_layer(name)][0]}) imports {d} "
                           f"({LAYERS[_layer(d)][0]})")
    assert not bad, "\n".join(sorted(bad))


def test_no_import_cycle():
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(graph[n]):
            if state.get(d) == 1:
                cycle = stack[stack.index(d):] + [d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_modules_and_functions_are_small():
    long_modules, long_functions = [], []
    for name, path in MODULES.items():
        text = path.read_text()
        if len(text.splitlines()) > MAX_MODULE_LINES:
            long_modules.append(f"{name}: {len(text.splitlines())} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                doc = ast.get_docstring(node) or ""
                compiled = any("njit" in ast.unparse(d) for d in node.decorator_list)
                if n > MAX_FUNCTION_LINES and not (compiled and "longer" in doc):
                    long_functions.append(f"{name}.{node.name}: {n} lines")
    assert not long_modules, long_modules
    assert not long_functions, long_functions


def _equations(cell: str) -> set[int]:
    """The equation numbers of a table cell: ``(5), (6)`` and ranges ``(11)-(16)``."""
    out = set()
    for a, b in re.findall(r"\((\d+)[a-c]?\)(?:-\((\d+)[a-c]?\))?", cell):
        out.update(range(int(a), int(b or a) + 1))
    return out


def test_equation_table_names_functions_that_cite_it():
    """Every row of docs/architecture.md's equation table names a function (or class)
    that exists and whose own docstring cites at least one of the row's equations; the
    rows cover every equation from (1) to (57) that the code uses."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    rows = [line.split("|")[1:-1] for line in text.splitlines()
            if line.startswith("| (")]
    assert len(rows) > 20
    covered, bad = set(), []
    for eq_cell, _, fn_cell in rows:
        target = fn_cell.strip().strip("`")
        module, _, attr = target.rpartition(".")
        obj_path = []
        while module not in MODULES:  # relocate.x.Class.method
            module, _, head = module.rpartition(".")
            obj_path.insert(0, head)
        obj = importlib.import_module(module)
        for name in [*obj_path, attr]:
            obj = getattr(obj, name)
        eqs = _equations(eq_cell)
        cited = _equations(" ".join(re.findall(r"Eqs?\. ([\d(), \-and]+)",
                                               obj.__doc__ or "")))
        if not eqs & cited:
            bad.append(f"{target} cites none of {sorted(eqs)} (cites {sorted(cited)})")
        covered |= eqs
    assert not bad, "\n".join(bad)
    missing = set(range(1, 58)) - covered - {23, 39, 40}
    assert not missing, f"equations without a row: {sorted(missing)}"
