"""The ``liverfx`` command."""

from __future__ import annotations

import argparse
import json
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="liverfx", description="needle insertion into liver tissue (dolfinx)")
    commands = parser.add_subparsers(dest="command", required=True)
    verify = commands.add_parser("verify", help="run the verified problem (Lame thick cylinder) and print errors")
    verify.add_argument("--mesh-size-mm", type=float, default=1.0)
    commands.add_parser("version", help="print liverfx and dolfinx versions")
    run = commands.add_parser("run", help="run a scenario file (see demos/README.md); exit code 2 for a bad file, "
                              "1 for a failed run")
    run.add_argument("scenario", help="the scenario's TOML file")
    run.add_argument("--out", default=None, help="output folder (default: the file's [output] dir)")
    run.add_argument("--quick", action="store_true",
                     help="smoke test: coarser mesh, the first quarter of the load history, at most 8 steps")
    args = parser.parse_args(argv)

    if args.command == "run":
        return _run(args)

    if args.command == "version":
        import liverfx
        from liverfx import _compat
        print(f"liverfx {liverfx.__version__}, dolfinx {_compat.DOLFINX_VERSION}")
        return 0
    # args.command == "verify" (the subcommands are required)
    from mpi4py import MPI

    from liverfx.verification import thick_cylinder
    results = [thick_cylinder(mode, mesh_size_mm=args.mesh_size_mm).as_dict()
               for mode in ("plane_strain", "axisymmetric")]
    if MPI.COMM_WORLD.rank == 0:
        json.dump(results, sys.stdout, indent=2)
        print()
    return 0


def _run(args) -> int:
    from mpi4py import MPI

    from liverfx.scenario import Scenario, ScenarioError

    comm = MPI.COMM_WORLD
    root = comm.rank == 0

    def say(text: str, stream=sys.stdout) -> None:
        if root:
            print(text, file=stream, flush=True)

    try:
        from liverfx.drivers.run import RunFailedError, quick_variant, run_scenario

        scenario = Scenario.from_toml(args.scenario)
        if args.quick:
            scenario = quick_variant(scenario)
        say(f"{scenario.title or scenario.name} ({args.scenario}{', quick' if args.quick else ''})")
        say(f"{'t (s)':>9}{'disp. mm':>11}{'force N':>12}{'crack mm':>10}{'Newton':>8}")

        def progress(row):
            say(f"{row['time_s']:9.4g}{row['displacement_mm']:11.4f}{row['force_N']:12.5g}"
                f"{row['crack_length_mm']:10.3f}{row['newton_iterations']:8d}")

        result = run_scenario(scenario, out_dir=args.out, comm=comm, progress=progress)
    except ScenarioError as error:
        say(f"liverfx run: {error}", sys.stderr)
        return 2
    except RunFailedError as failure:
        say(f"liverfx run: {failure}; partial results in {failure.result.out_dir}", sys.stderr)
        return 1
    s = result.summary
    say(f"peak force {s['peak_force_N']:.5g} N, final displacement {s['final_displacement_mm']:.4g} mm, "
        f"{s['steps']} steps, {s['newton_iterations']} Newton iterations, {s['wall_time_s']:.1f} s, "
        f"{s['dofs']} dofs, {s['ranks']} rank(s) -> {result.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
