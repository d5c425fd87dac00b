"""Engine tests: Exudyn must be importable under CI (CI=true), else they are skipped."""

from __future__ import annotations

import os

import pytest


def pytest_collection_modifyitems(config, items):
    try:
        import exudyn  # noqa: F401
    except ImportError as exc:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            raise pytest.UsageError(
                f"exudyn is not importable under CI ({exc}): pip install -e '.[test]'"
            ) from exc
        skip = pytest.mark.skip(reason="exudyn not installed (pip install -e '.[verify]')")
        for item in items:
            if "tests/verify" in str(item.fspath).replace(os.sep, "/"):
                item.add_marker(skip)
