"""``/systems``: the built-in presets, and validation of a user's manipulator spec."""

from __future__ import annotations

import functools
import logging
import math
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Request
from pydantic import BaseModel, Field, ValidationError

from relocate.jobs.models import jsonable
from relocate.systems import PRESETS, ManipulatorSpec, SpecError, load_spec, preset

from ..deps import SettingsDep, TokenDep
from ..settings import LimitExceeded
from . import error_responses

__all__ = ["router", "SystemInfo", "SystemValidation", "derived_data"]

log = logging.getLogger("relocate.api")

router = APIRouter(prefix="/systems", tags=["systems"], dependencies=[TokenDep],
                   responses=error_responses(401, 422))


class SystemInfo(BaseModel):
    """A built-in preset: its name, its full spec and the data derived from its model."""

    name: str
    spec: ManipulatorSpec
    derived: dict[str, Any] = Field(description="masses, coordinates, mode frequencies...")


class SystemValidation(BaseModel):
    """A spec that validated: the spec with its defaults filled in, and its derived data."""

    valid: bool = True
    spec: ManipulatorSpec
    derived: dict[str, Any]


def _fallback_description(spec: ManipulatorSpec) -> dict[str, Any]:
    system = spec.build()
    tree = getattr(system, "tree", system)
    return {
        "name": spec.name,
        "bodies": [b.name for b in tree.bodies],
        "total_mass": float(sum(b.integrals.mass for b in tree.bodies)),
        "n_r": int(tree.n_r),
        "n_e": int(tree.n_e),
        "f": int(tree.f),
        "actuated": int(tree.m),
        "loops": len(getattr(system, "loops", [])),
        "mode_frequencies_hz": {
            b.name: [float(w) / (2 * math.pi) for w in getattr(b, "mode_omega", [])]
            for b in tree.bodies},
    }


def derived_data(spec: ManipulatorSpec) -> dict[str, Any]:
    """The data derived from a spec's model: :func:`relocate.describe.describe` when it is
    installed, else total mass, coordinates and mode frequencies computed here."""
    try:
        from relocate.describe import describe
    except ImportError:
        return jsonable(_fallback_description(spec))
    try:
        return jsonable(describe(spec))
    except ValueError as exc:  # e.g. a closed loop, which describe() does not handle
        data = _fallback_description(spec)
        data["note"] = str(exc)
        return jsonable(data)


@functools.cache
def _preset_info(name: str) -> SystemInfo:
    spec = preset(name)
    return SystemInfo(name=name, spec=spec, derived=derived_data(spec))


@router.get("", response_model=list[SystemInfo], summary="List the built-in presets")
def list_systems() -> list[SystemInfo]:
    """The built-in manipulator presets.

    Each preset comes with its full spec (bodies, parts, material, modes, end-effector,
    test trajectory), which can be copied, edited and sent back inline as the ``system``
    of a job, and with the data derived from its model (total mass, numbers of rigid and
    elastic coordinates, mode frequencies).
    """
    return [_preset_info(name) for name in PRESETS]


_SPEC_BODY = Body(
    description="a manipulator spec (the schema ManipulatorSpec, as in GET /systems)",
    openapi_examples={"serial": {"summary": "the serial preset",
                                 "value": preset("serial").model_dump(mode="json")}},
)


@router.post("/validate", response_model=SystemValidation,
             summary="Validate a manipulator spec",
             responses=error_responses(422),
             openapi_extra={"requestBody": {"required": True, "content": {
                 "application/json": {"schema": {"$ref": "#/components/schemas/"
                                                         "ManipulatorSpec"}}}}})
def validate_system(spec: Annotated[dict[str, Any], _SPEC_BODY], settings: SettingsDep,
                    body: Annotated[bytes, Depends(_raw_body)]) -> SystemValidation:
    """Check a user's manipulator spec and build its model.

    A valid spec is answered with 200, the spec with its defaults filled in and the data
    derived from its model. An invalid one is answered with 422 listing each problem as
    a field path (``bodies.0.parts.1.end``) and the reason; a spec beyond the service's
    limits (modes, finite elements, horizon) also gets a 422 naming the limit.
    """
    model = load_spec(spec)
    _strictly(model, body)
    settings.check_spec(model, loc="")
    try:
        derived = derived_data(model)
    except (ValueError, ArithmeticError, LimitExceeded) as exc:
        raise _unbuildable(exc) from exc
    except Exception as exc:  # noqa: BLE001 - a user's numbers must not give a 500
        log.warning("spec %r validated but its model failed to build", model.name,
                    exc_info=True)
        raise _unbuildable(exc) from exc
    return SystemValidation(spec=model, derived=derived)


async def _raw_body(request: Request) -> bytes:
    return await request.body()


def _strictly(model: ManipulatorSpec, body: bytes) -> None:
    """Refuse loosely typed values (``"2"`` for 2, ``1`` for true) that the spec's
    validation converts: a JSON API answers them with 422 (SpecError)."""
    try:
        ManipulatorSpec.model_validate_json(body, strict=True)
    except ValidationError as exc:
        raise SpecError("(request)", [(".".join(str(x) for x in e["loc"]) or "(root)",
                                       e["msg"]) for e in exc.errors()]) from exc


def _unbuildable(exc: Exception):
    return SpecError("(dict)", [("(model)", f"the spec validates but its model cannot be "
                                            f"built: {type(exc).__name__}: {exc}")])
