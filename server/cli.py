"""The ``svbrdf`` command line: a thin main that collects every verb.

The verbs come from two places: each registered method's ``command.py``
(:attr:`server.methods.Method.command`, generated from its ``options.py``),
and the entry-point group :data:`COMMAND_GROUP` of the installed
distributions (the general verbs of :mod:`server.commands`, the service,
the descriptor and texture-synthesis tools). What they share (argument
checks, one-line errors, the generated method verbs) is in
:mod:`server.command_line`.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from server import __version__
from server.command_line import EXIT_BAD_INPUT, register_commands, run_command
from server.methods import METHODS

COMMAND_GROUP = "svbrdf.commands"
"""Entry-point group of the ``svbrdf`` subcommands beyond this module's own
(``[project.entry-points."svbrdf.commands"]`` in pyproject.toml; see
:func:`register_commands`)."""


def build_parser():
    """The argument parser of the ``svbrdf`` command."""
    parser = argparse.ArgumentParser(
        prog="svbrdf",
        description="Capture real-world materials: photographs of a flat surface in, "
                    "SVBRDF texture maps (diffuse, specular, roughness, anisotropy, normals) out.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for spec in METHODS.values():
        if spec.command is not None:
            importlib.import_module(spec.command).register(sub)
    register_commands(sub, COMMAND_GROUP)
    return parser


def main(argv=None):
    """Entry point of the ``svbrdf`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    return run_command(args.run, args, name=f"svbrdf {args.command}")


if __name__ == "__main__":
    sys.exit(main())
