"""The ``liverfx`` command: one subcommand per module of :mod:`liverfx.commands`."""

from __future__ import annotations

import argparse
import sys


def parser() -> argparse.ArgumentParser:
    from liverfx.commands import COMMANDS

    top = argparse.ArgumentParser(prog="liverfx", description="needle insertion into liver tissue (dolfinx)")
    commands = top.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        sub = commands.add_parser(command.NAME, help=command.HELP, description=command.HELP,
                                  epilog=f"example: {command.EXAMPLE}",
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
        command.add_arguments(sub)
        sub.set_defaults(handler=command.handle)
    return top


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
