"""The REST API of relocate (FastAPI): ``api.app.create_app()``; routes in
``api.routes``, dependencies in ``api.deps``, settings in ``api.settings``."""

from .app import create_app

__all__ = ["create_app"]
