"""Subcommands of the ``relocate`` CLI, one module each (see relocate.cli)."""
