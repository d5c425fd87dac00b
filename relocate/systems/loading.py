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
           "split_cross_ref"]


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
    try:
        return ManipulatorSpec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(name, format_validation_error(exc)) from exc
