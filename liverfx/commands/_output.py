"""What the analysis subcommands share: printing on rank 0 and writing a result's JSON and picture."""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI


def say(text: str, stream=None) -> None:
    """Print on rank 0 only (every rank runs the command under mpirun)."""
    if MPI.COMM_WORLD.rank == 0:
        print(text, file=stream or sys.stdout, flush=True)


def guarded(command: str, compute, *, failing: str):
    """(``compute()``, None), or (None, exit code) with a one-line message on rank 0: 2 for bad input (a record, a
    scenario, a name or a value), 1 when ``failing`` (what was computed: "the model failed during the fit") did."""
    from liverfx.analysis.data import DataError
    from liverfx.scenario import ScenarioError
    from liverfx.solve.snes import SolverDivergedError
    from liverfx.solve.stepper import StepFailedError

    try:
        return compute(), None
    except (DataError, ScenarioError, KeyError, ValueError) as error:
        say(f"liverfx {command}: {error}".replace("\n", " "), sys.stderr)
        return None, 2
    except (StepFailedError, SolverDivergedError, RuntimeError) as error:
        say(f"liverfx {command}: {failing}: {error}", sys.stderr)
        return None, 1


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


def add_scenario_arguments(parser, *, quick_help: str) -> None:
    """The scenario file, --out and --quick, as ``run`` and ``mesh`` take them."""
    parser.add_argument("scenario", help="the scenario's TOML file")
    parser.add_argument("--out", default=None, help="output folder (default: the file's [output] dir)")
    parser.add_argument("--quick", action="store_true", help=quick_help)


def read_scenario(args):
    """``args.scenario``'s scenario, the smoke-test variant with ``--quick`` (raises ScenarioError)."""
    from liverfx.drivers.run import quick_variant
    from liverfx.scenario import Scenario

    scenario = Scenario.from_toml(args.scenario)
    return quick_variant(scenario) if args.quick else scenario
