"""``liverfx run``: one simulation described by a scenario file."""

from __future__ import annotations

import sys
import traceback

from liverfx.commands._output import add_scenario_arguments, read_scenario, say
from liverfx.progress import StepProgress

NAME = "run"
HELP = "run a scenario file (see demos/README.md)"
EXAMPLE = "liverfx run demos/gokgol_needle_2mm.toml --out results/needle --quick"


def add_arguments(parser) -> None:
    from liverfx.drivers.run import CHECKPOINT_DIR, CHECKPOINT_EVERY_STEPS

    add_scenario_arguments(parser, quick_help="smoke test: coarser mesh, the first quarter of the load history, at "
                                              "most 8 steps")
    parser.add_argument("--checkpoint-every", type=int, default=CHECKPOINT_EVERY_STEPS, metavar="STEPS",
                        help=f"save the state in OUT/{CHECKPOINT_DIR} every STEPS output steps and on SIGTERM "
                        f"(default {CHECKPOINT_EVERY_STEPS}; 0: only on SIGTERM)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the interrupted run in --out (the same scenario file, as many ranks)")


def handle(args) -> int:
    from mpi4py import MPI

    from liverfx.checkpoint import CheckpointError
    from liverfx.scenario import ScenarioError

    comm = MPI.COMM_WORLD
    if args.checkpoint_every < 0:
        say(f"liverfx run: --checkpoint-every must be >= 0, got {args.checkpoint_every}", sys.stderr)
        return 2
    if args.resume and args.out is None:
        say("liverfx run: --resume needs --out, the folder of the interrupted run", sys.stderr)
        return 2
    try:
        from liverfx.drivers.run import RunFailedError, run_scenario

        scenario = read_scenario(args)
        say(f"{scenario.title or scenario.name} ({args.scenario}{', quick' if args.quick else ''})")
        with StepProgress(scenario.loading.end_time_s, description=scenario.name, comm=comm) as bar:
            bar.line(f"{'t (s)':>9}{'disp. mm':>11}{'force N':>12}{'crack mm':>10}{'Newton':>8}")

            def progress(row):
                bar.line(f"{row['time_s']:9.4g}{row['displacement_mm']:11.4f}{row['force_N']:12.5g}"
                         f"{row['crack_length_mm']:10.3f}{row['newton_iterations']:8d}")
                bar.advance(row["time_s"])

            result = run_scenario(scenario, out_dir=args.out, comm=comm, progress=progress,
                                  checkpoint_every=args.checkpoint_every, resume=args.resume)
    except (ScenarioError, CheckpointError, ValueError) as error:
        say(f"liverfx run: {error}", sys.stderr)
        return 2
    except RunFailedError as failure:
        if failure.unexpected and comm.rank == 0:
            traceback.print_exception(failure.cause)
        say(f"liverfx run: {failure}; partial results in {failure.result.out_dir}", sys.stderr)
        return 1
    s = result.summary
    say(f"peak force {s['peak_force_N']:.5g} N, final displacement {s['final_displacement_mm']:.4g} mm, "
        f"{s['steps']} steps, {s['newton_iterations']} Newton iterations, {s['wall_time_s']:.1f} s, "
        f"{s['dofs']} dofs, {s['ranks']} rank(s) -> {result.out_dir}")
    return 0

