"""Parameter variations of a manipulator spec: a varied machine is a changed spec (data),
validated again like any other spec.

Named parameters (``vary_spec``), each scaled by a factor of its nominal value:

- ``payload``: the mass and the inertia of the rigid part that carries the end-effector
  (the rigid part of the end-effector's body that contains the end-effector point, or
  the body's last rigid part);
- ``E``: Young's modulus of the material and of every part that overrides it;
- ``damping``: the Kelvin-Voigt damping factor of the material and of every override;
- ``BODY.PART``: the mass of one rigid part, the body by name or index and the part by
  its index in the body (``arm1.2`` or ``0.2``).

A range on the command line is ``NAME=LO:HI:N`` (``parse_range``): N factors from LO to
HI.
"""

from __future__ import annotations

import itertools

import numpy as np

from .schema import ManipulatorSpec

__all__ = ["NAMED", "vary_spec", "vary_many", "check_name", "payload_part", "parse_range",
           "factor_grid"]

#: the parameter names besides ``BODY.PART``
NAMED = ("payload", "E", "damping")


def payload_part(spec: ManipulatorSpec) -> tuple[int, int]:
    """(body index, part index) of the rigid part carrying the end-effector: the rigid part
    of the end-effector's body whose span contains the end-effector point, else the
    body's last rigid part. ValueError if that body has no rigid part."""
    names = [b.name for b in spec.bodies]
    bi = names.index(spec.end_effector.body)
    body = spec.bodies[bi]
    x = body.length if spec.end_effector.x is None else spec.end_effector.x
    rigid = [j for j, p in enumerate(body.parts) if p.kind == "rigid"]
    if not rigid:
        raise ValueError(f"payload: the end-effector's body {body.name!r} has no rigid part")
    for j in rigid:
        if body.parts[j].start - 1e-9 <= x <= body.parts[j].end + 1e-9:
            return bi, j
    return bi, rigid[-1]


def _part_of(spec: ManipulatorSpec, name: str) -> tuple[int, int]:
    """(body, part) indices of a ``BODY.PART`` name; ValueError naming the problem."""
    body, _, part = name.rpartition(".")
    names = [b.name for b in spec.bodies]
    if body in names:
        bi = names.index(body)
    elif body.isdigit() and int(body) < len(names):
        bi = int(body)
    else:
        raise ValueError(f"parameter {name!r}: unknown body {body!r} (bodies: "
                         f"{', '.join(names)}, or their index 0..{len(names) - 1})")
    parts = spec.bodies[bi].parts
    if not part.isdigit() or int(part) >= len(parts):
        raise ValueError(f"parameter {name!r}: body {names[bi]!r} has parts "
                         f"0..{len(parts) - 1}, not {part!r}")
    if parts[int(part)].kind != "rigid":
        raise ValueError(f"parameter {name!r}: part {part} of {names[bi]!r} is elastic; "
                         "only a rigid part's mass can be varied by BODY.PART")
    return bi, int(part)


def check_name(spec: ManipulatorSpec, name: str) -> str:
    """``name`` if it is a parameter of ``spec`` (see the module docstring), else
    ValueError listing the names."""
    if name in NAMED:
        if name == "payload":
            payload_part(spec)
        return name
    if "." in name:
        _part_of(spec, name)
        return name
    raise ValueError(f"unknown parameter {name!r}: use {', '.join(NAMED)} or BODY.PART "
                     "(a rigid part's mass, e.g. arm2.2)")


def vary_spec(spec: ManipulatorSpec, name: str, factor: float) -> ManipulatorSpec:
    """A copy of ``spec`` with parameter ``name`` scaled by ``factor`` (> 0 for ``E``,
    >= 0 otherwise), validated again. ValueError for an unknown name or a bad factor."""
    check_name(spec, name)
    factor = float(factor)
    if not np.isfinite(factor) or factor < 0 or (name == "E" and factor == 0):
        raise ValueError(f"parameter {name!r}: factor {factor} must be finite and "
                         f"{'> 0' if name == 'E' else '>= 0'}")
    data = spec.model_dump()
    if name in ("E", "damping"):
        data["material"][name] *= factor
        for b in data["bodies"]:
            for p in b["parts"]:
                if p["kind"] == "elastic" and p.get(name) is not None:
                    p[name] *= factor
    else:
        bi, j = payload_part(spec) if name == "payload" else _part_of(spec, name)
        part = data["bodies"][bi]["parts"][j]
        part["mass"] *= factor
        if name == "payload":
            part["inertia"] *= factor
    return ManipulatorSpec.model_validate(data)


def vary_many(spec: ManipulatorSpec, factors: dict) -> ManipulatorSpec:
    """``spec`` with every parameter of ``factors`` (name -> factor) scaled."""
    for name, f in factors.items():
        spec = vary_spec(spec, name, f)
    return spec


def parse_range(text: str) -> tuple[str, np.ndarray]:
    """``NAME=LO:HI:N`` -> (NAME, N factors from LO to HI); ``NAME=F`` is one factor.
    ValueError for a malformed range (not numbers, N < 1, LO > HI, a negative factor)."""
    name, eq, rng = text.partition("=")
    name = name.strip()
    if not eq or not name:
        raise ValueError(f"--vary {text!r}: write NAME=LO:HI:N (e.g. payload=0.7:1.3:7)")
    parts = rng.split(":")
    try:
        if len(parts) == 1:
            values = np.array([float(parts[0])])
        elif len(parts) == 3:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1:
                raise ValueError(f"--vary {text!r}: N must be at least 1")
            if lo > hi:
                raise ValueError(f"--vary {text!r}: LO {lo:g} > HI {hi:g}")
            values = np.linspace(lo, hi, n) if n > 1 else np.array([lo])
        else:
            raise ValueError(f"--vary {text!r}: write NAME=LO:HI:N (e.g. payload=0.7:1.3:7)")
    except ValueError as exc:
        if str(exc).startswith("--vary"):
            raise
        raise ValueError(f"--vary {text!r}: LO and HI must be numbers and N an integer") \
            from None
    if not np.all(np.isfinite(values)) or np.any(values < 0):
        raise ValueError(f"--vary {text!r}: factors must be finite and >= 0")
    return name, values


def factor_grid(ranges: dict) -> list[dict]:
    """Every combination of the factor ranges (name -> factors), in order, as dicts."""
    names = list(ranges)
    return [dict(zip(names, (float(v) for v in combo), strict=True))
            for combo in itertools.product(*(ranges[n] for n in names))]
