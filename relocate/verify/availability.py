"""Whether the independent engine (Exudyn, the optional extra ``verify``) is installed:
``import_exudyn`` imports it or says how to install it."""

from __future__ import annotations

__all__ = ["EngineUnavailable", "import_exudyn"]


class EngineUnavailable(ImportError):
    """Exudyn is not installed (``pip install "relocate[verify]"``)."""


def import_exudyn():
    """Import Exudyn, or raise EngineUnavailable with the install command.

    Returns
    -------
    module
        the ``exudyn`` module.
    """
    try:
        import exudyn  # noqa: F401
        import exudyn.itemInterface  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise EngineUnavailable(
            "the engine 'exudyn' is not installed: pip install 'relocate[verify]' "
            "(or pip install 'exudyn>=1.9,<2')") from exc
    return exudyn
