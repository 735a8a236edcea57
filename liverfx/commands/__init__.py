"""The ``liverfx`` subcommands, one module each: ``NAME``, ``HELP``, ``EXAMPLE``, ``add_arguments(parser)`` and
``handle(args) -> exit code`` (0 ok, 1 the computation failed, 2 bad input). :mod:`liverfx.cli` assembles them."""

from liverfx.commands import diagnose, fit, friction, mesh, presets, run, toughness, verify, version

COMMANDS = (run, fit, friction, toughness, diagnose, presets, mesh, verify, version)

#: Exit codes of every subcommand.
OK, FAILED, BAD_INPUT = 0, 1, 2
