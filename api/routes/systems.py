"""``/systems``: the built-in presets, and validation of a user's manipulator spec."""

from __future__ import annotations

import functools
import math
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Request
from pydantic import BaseModel, Field, ValidationError

from relocate.describe import describe
from relocate.report import to_jsonable
from relocate.systems import PRESETS, ManipulatorSpec, SpecError, preset
from relocate.systems.loading import format_validation_error

from ..deps import SettingsDep, TokenDep
from . import error_responses

__all__ = ["router", "SystemInfo", "SystemValidation", "derived_data"]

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


def _loop_description(spec: ManipulatorSpec, note: str) -> dict[str, Any]:
    """What can be derived of a spec with kinematic loops, which
    :func:`relocate.describe.describe` does not handle: masses, coordinates and the
    frequencies of each body's shape functions (of the cut tree)."""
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
        "note": note,
    }


def derived_data(spec: ManipulatorSpec) -> dict[str, Any]:
    """The data derived from a spec's model: :func:`relocate.describe.describe`, or for a
    spec with kinematic loops (which describe() refuses) masses, coordinates and mode
    frequencies of its cut tree."""
    try:
        return to_jsonable(describe(spec))
    except ValueError as exc:
        if not spec.loops:
            raise
        return to_jsonable(_loop_description(spec, str(exc)))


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
    try:  # load_spec's checks, with the error paths of the input (no union tags)
        model = ManipulatorSpec.model_validate(spec)
    except ValidationError as exc:
        raise SpecError("(dict)", format_validation_error(exc, spec)) from exc
    _strictly(spec, body)
    settings.check_spec(model, loc="")
    try:
        derived = derived_data(model)
    except ValueError as exc:  # the spec's numbers give no model (LinAlgError too)
        raise _unbuildable(exc) from exc
    # anything else is a bug of ours: a 500 with an error id (api.app)
    return SystemValidation(spec=model, derived=derived)


async def _raw_body(request: Request) -> bytes:
    return await request.body()


def _strictly(data: dict[str, Any], body: bytes) -> None:
    """Refuse loosely typed values (``"2"`` for 2, ``1`` for true) that the spec's
    validation converts: a JSON API answers them with 422 (SpecError)."""
    try:
        ManipulatorSpec.model_validate_json(body, strict=True)
    except ValidationError as exc:
        raise SpecError("(request)", format_validation_error(exc, data)) from exc


def _unbuildable(exc: Exception):
    return SpecError("(dict)", [("(model)", f"the spec validates but its model cannot be "
                                            f"built: {type(exc).__name__}: {exc}")])
