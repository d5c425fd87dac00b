"""argparse types shared by the ``relocate`` subcommands."""

from __future__ import annotations

import argparse

__all__ = ["positive_int", "add_kinematics", "add_model", "with_kinematics", "KINEMATICS_HELP"]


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


#: the help text of ``--kinematics`` (relocate.model.quadratic)
KINEMATICS_HELP = ("deformation kinematics of the project's model: linear (p = p0 + S q_e, "
                   "the paper's) or quadratic (adds the foreshortening of bent parts and its "
                   "geometric stiffening; the swarms' compiled criteria run on both, the "
                   "quadratic one 1.4-2x slower per candidate); default: the spec's "
                   "(quadratic for the presets serial, serial-1.27 and parallel, linear for "
                   "serial-paper and for a spec that does not say)")


def add_kinematics(parser, multiple: bool = False) -> None:
    """Add ``--kinematics linear|quadratic`` to ``parser`` (``multiple``: one or more
    values, each compared).

    Parameters
    ----------
    parser : an argparse parser
    multiple : whether the option takes several values (``nargs="+"``)
    """
    parser.add_argument("--kinematics", choices=("linear", "quadratic"), default=None,
                        nargs="+" if multiple else None, help=KINEMATICS_HELP)


def add_model(parser) -> None:
    """Add the model's options ``--modes``, ``--reduction`` and ``--kinematics`` (each
    defaulting to the spec's) to ``parser``.

    Parameters
    ----------
    parser : an argparse parser
    """
    parser.add_argument("--modes", type=positive_int, default=None,
                        help="shape functions per elastic part (default: the spec's)")
    parser.add_argument("--reduction", choices=("bare", "arm"), default=None,
                        help="modal reduction (default: the spec's)")
    add_kinematics(parser)


def with_kinematics(system, kinematics: str | None):
    """``system`` (preset name, spec file, dict or ManipulatorSpec) unchanged when
    ``kinematics`` is None, else its spec with that deformation kinematics.

    Parameters
    ----------
    system : what the subcommand's SYSTEM argument names
    kinematics : ``linear``, ``quadratic`` or None

    Returns
    -------
    ``system`` or a ManipulatorSpec
    """
    if kinematics is None:
        return system
    from ..systems import resolve

    return resolve(system).with_options(kinematics=kinematics)
