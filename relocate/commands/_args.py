"""argparse types shared by the ``relocate`` subcommands."""

from __future__ import annotations

import argparse

__all__ = ["positive_int"]


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1.

    Parameters
    ----------
    text : the command-line word

    Returns
    -------
    int

    Raises
    ------
    argparse.ArgumentTypeError if ``text`` is not an integer >= 1 (argparse then exits
    with code 2 and a usage message).
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value
