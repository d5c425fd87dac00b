"""Manipulator specs: built-in presets and the schema for user-defined systems."""

from pathlib import Path

from .loading import SpecError, load_spec
from .presets import PRESETS, preset, serial_spec
from .schema import ManipulatorSpec

__all__ = ["PRESETS", "preset", "serial_spec", "ManipulatorSpec", "SpecError", "load_spec",
           "resolve"]


def resolve(name_or_path, modes=None, reduction=None, elements=None,
            kinematics=None) -> ManipulatorSpec:
    """A spec from a preset name, a JSON/YAML path or a dict, with optional overrides
    (shape functions, reduction, element count, deformation kinematics)."""
    if isinstance(name_or_path, ManipulatorSpec):
        spec = name_or_path
    elif isinstance(name_or_path, dict):
        spec = load_spec(name_or_path)
    elif str(name_or_path) in PRESETS:
        spec = preset(str(name_or_path))
    elif Path(str(name_or_path)).suffix in (".json", ".yaml", ".yml"):
        spec = load_spec(name_or_path)
    else:
        raise KeyError(f"unknown preset {name_or_path!r}; presets: {', '.join(PRESETS)}, "
                       "or give a .json/.yaml file")
    if any(v is not None for v in (modes, reduction, elements, kinematics)):
        spec = spec.with_options(modes=modes, reduction=reduction, elements=elements,
                                 kinematics=kinematics)
    return spec
