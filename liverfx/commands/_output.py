"""What the analysis subcommands share: printing on rank 0 and writing a result's JSON and picture."""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI


def say(text: str, stream=None) -> None:
    """Print on rank 0 only (every rank runs the command under mpirun)."""
    if MPI.COMM_WORLD.rank == 0:
        print(text, file=stream or sys.stdout, flush=True)


def write_result(args, data: dict, picture=None) -> None:
    """``--json FILE``: the numbers; ``--out DIR``: result.json and, with ``picture(path)``, fit.png."""
    from liverfx.io import write_json

    if args.json is not None:
        write_json(Path(args.json), data)
        say(f"numbers -> {args.json}")
    if args.out is not None:
        out = Path(args.out)
        write_json(out / "result.json", data)
        if picture is not None:
            picture(out / "fit.png")
        say(f"results -> {out}")


def add_output_arguments(parser) -> None:
    parser.add_argument("--json", default=None, metavar="FILE", help="write the numbers as JSON to FILE")
    parser.add_argument("--out", default=None, metavar="DIR", help="write result.json and the picture fit.png to DIR")
