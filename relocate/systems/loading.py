"""Reading a manipulator spec from JSON, YAML or a dict, and the errors a bad one gives:
one line per problem, each naming the field by its path in the input
(``bodies.0.parts.1.thickness``)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from .schema import ManipulatorSpec

__all__ = ["load_spec", "SpecError", "format_validation_error", "input_path",
           "split_cross_ref", "read_samples_csv"]


class SpecError(ValueError):
    """A manipulator spec that does not validate; ``errors`` lists (field path, reason)."""

    def __init__(self, source: str, errors: list[tuple[str, str]]):
        self.errors = errors
        lines = "\n".join(f"  {loc}: {msg}" for loc, msg in errors)
        super().__init__(f"invalid manipulator spec {source}:\n{lines}")


#: error types whose last loc segment is a key absent from (or foreign to) the input
_KEY_ERRORS = frozenset({"missing", "extra_forbidden"})


def input_path(loc: tuple | list, data: Any = None, error_type: str | None = None) -> str:
    """The dotted path of a pydantic error's ``loc`` in the input document ``data``.

    pydantic puts the members of a union (``function-after[...]``, a tag such as
    ``rigid``) into ``loc``; a segment that is not a key or an index of the input at
    that point is such a member and is left out, so ``bodies.0.parts.0.rigid.mass``
    reads ``bodies.0.parts.0.mass``. The last segment of a ``missing`` or
    ``extra_forbidden`` error (``error_type``) stays: it names the key. Without ``data``
    the loc is joined as it is."""
    parts = list(loc)
    if data is None:
        return ".".join(str(p) for p in parts)
    out, node = [], data
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, dict) and isinstance(p, str) and p in node:
            out.append(p)
            node = node[p]
        elif isinstance(node, list | tuple) and isinstance(p, int) and 0 <= p < len(node):
            out.append(str(p))
            node = node[p]
        elif last and error_type in _KEY_ERRORS:
            out.append(str(p))
    return ".".join(out)


def split_cross_ref(loc: str, msg: str) -> tuple[str, str]:
    """A model-level check names its field in its message (``Value error,
    bodies[2].joint.at: ...``): move that field into the path."""
    m = _CROSS_REF.match(msg)
    if not m:
        return loc, msg
    field = m.group(1).replace("[", ".").replace("]", "")
    return (f"{loc}.{field}" if loc and loc != "(root)" else field), m.group(2)


def format_validation_error(exc: ValidationError, data: Any = None) -> list[tuple[str, str]]:
    """(field path, reason) pairs of a pydantic ValidationError.

    Without ``data`` the paths are pydantic's (a part's kind in them:
    ``bodies.0.parts.0.rigid.mass``), as load_spec reports them; with the input ``data``
    they are those of the input (``bodies.0.parts.0.mass``, see input_path), as the
    REST API reports them. A model-level check that names its field moves it into the
    path (split_cross_ref)."""
    out = []
    for e in exc.errors():
        if data is None:
            loc, msg = ".".join(str(x) for x in e["loc"]), e["msg"]
            if not loc:
                loc, msg = split_cross_ref(loc, msg)
        else:
            loc, msg = split_cross_ref(input_path(e["loc"], data, e["type"]), e["msg"])
        out.append((loc or "(root)", msg))
    return out


_CROSS_REF = re.compile(r"^Value error, ([A-Za-z_][\w\[\]\.]*): (.*)$", re.S)


def load_spec(source: str | Path | dict) -> ManipulatorSpec:
    """A validated ManipulatorSpec from a dict or a JSON / YAML file.

    Raises SpecError naming each bad field and the reason.
    """
    if isinstance(source, dict):
        data, name = source, "(dict)"
    else:
        path = Path(source)
        name = str(path)
        text = path.read_text()
        try:
            data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
        except (json.JSONDecodeError, yaml.YAMLError) as exc:
            kind = path.suffix or "YAML"
            raise SpecError(name, [("(file)", f"not valid {kind}: {exc}")]) from exc
        if not isinstance(data, dict):
            raise SpecError(name, [("(root)", "the spec must be a mapping")])
        data = _inline_samples(data, path, name)
    try:
        return ManipulatorSpec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(name, format_validation_error(exc)) from exc


def read_samples_csv(path) -> tuple[list[float], list[list[float]]]:
    """The samples of a CSV file: a header row, then rows of the time t (s) and the task
    coordinates (the first column is t, the others the coordinates in order). Returns
    ``(t, points)``; ValueError with a one-line reason for a file that is not such a
    table."""
    import csv

    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = [r for r in csv.reader(fh) if r]
    except OSError as exc:
        raise ValueError(f"cannot read the samples {path}: {exc.strerror}") from None
    if len(rows) < 3 or len(rows[0]) < 2:
        raise ValueError(f"{path}: need a header row (t, coordinates...) and at least two "
                         "rows of samples")
    try:
        data = [[float(x) for x in r] for r in rows[1:]]
    except ValueError as exc:
        raise ValueError(f"{path}: not a table of numbers below the header ({exc})") from None
    if any(len(r) != len(rows[0]) for r in data):
        raise ValueError(f"{path}: every row needs {len(rows[0])} values (t and the "
                         "coordinates)")
    return [r[0] for r in data], [r[1:] for r in data]


def _inline_samples(data: dict, path: Path, name: str) -> dict:
    """A spec file's ``trajectory: {kind: samples, csv: FILE}`` with the CSV's samples
    read into ``t`` and ``points`` (FILE relative to the spec's folder): files are read
    here, in the loader of files, never by the schema (the API's specs are data)."""
    tr = data.get("trajectory")
    if not (isinstance(tr, dict) and tr.get("kind") == "samples" and "csv" in tr):
        return data
    try:
        t, points = read_samples_csv(path.parent / str(tr["csv"]))
    except ValueError as exc:
        raise SpecError(name, [("trajectory.csv", str(exc))]) from None
    rest = {k: v for k, v in tr.items() if k != "csv"}
    return {**data, "trajectory": {**rest, "t": t, "points": points}}
