"""Robustness matrix of needle insertions: how many runs reach their final depth.

    .venv/bin/python benchmarks/robustness.py [--diameters-mm 2 3 4 5] [--toughness-J-m2 20 60 150 300]
        [--geometries block slab] [--friction 0 0.3] [--depth-mm 30] [--rate-mm-s 3] [--mesh-factor 1]
        [--out DIR] [--continue-from JSON [JSON ...] [--keep-commit COMMIT] [--run-again-if-cut-back]]

Every combination of needle diameter, toughness, geometry and Coulomb friction on the crack faces is one
``liverfx run`` of the shipped Gokgol needle scenario (``demos/gokgol_needle_<d>mm.toml``: the axisymmetric
block, 40 x 50 mm, and its meshes) or of its plane counterpart (the half slab x in [0, 40] mm, 50 mm high,
20 mm thick, plane strain, the same mesh sizes), pushed ``--depth-mm`` at ``--rate-mm-s`` in 0.25 mm steps. Each
run is a child process (a failure cannot take the others down). Prints one line per run (reached depth, status,
crack length, failed releases, cut-backs, substeps the fallback line search solved, solves accepted at their
round-off floor, the largest penetration of the tissue into the tool, Newton iterations, wall time) and the count of runs that reached their final depth (goal: all); with ``--out`` the text and a JSON beside
it, rewritten after every run. ``--continue-from`` earlier JSONs keeps their runs that reached the final depth
(a later file's run replacing an earlier one's) and runs the rest; each run records the commit it ran, and
``--keep-commit C`` keeps only the runs made at C, so that the rest runs again on the code now;
``--run-again-if-cut-back`` runs the kept runs that cut a step back again too (a change to how a failed step is
retried changes only them).
``--mesh-factor 2`` coarsens both element sizes (a quick look, not the matrix the goal is stated for). Not a test: the full matrix is 64 runs, hours on 2 cores.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from liverfx.io import atomic_write_text
from liverfx.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]

#: The plane counterpart of the shipped block: the half slab as wide as the block's radius.
SLAB_THICKNESS_MM = 20.0
STEP_MM = 0.25


def scenario_for(diameter_mm: float, toughness: float, geometry: str, friction: float, depth_mm: float,
                 rate_mm_s: float, mesh_factor: float) -> Scenario:
    base = Scenario.from_toml(ROOT / "demos" / f"gokgol_needle_{diameter_mm:g}mm.toml")
    g = base.geometry
    changes = {"fracture.toughness_J_m2": toughness, "tool.friction_coefficient": friction,
               "loading.time_s": [0.0, depth_mm / rate_mm_s], "loading.value": [0.0, depth_mm],
               "loading.steps": int(round(depth_mm / STEP_MM)),
               "geometry.mesh_size_mm": g.mesh_size_mm * mesh_factor,
               "geometry.refine_size_mm": g.refine_size_mm * mesh_factor}
    if geometry == "slab":
        changes["geometry"] = {"kind": "plane_slab", "mode": "plane_strain", "half": True,
                               "width_mm": 2.0 * g.radius_mm, "height_mm": g.height_mm,
                               "thickness_mm": SLAB_THICKNESS_MM, "mesh_size_mm": g.mesh_size_mm * mesh_factor,
                               "refine_size_mm": g.refine_size_mm * mesh_factor}
        changes["fracture.channel_energy_fraction"] = None  # the plane slit needs no channel
    return base.with_changes(changes)


def one_run(scenario: Scenario, folder: Path) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    source = folder / "scenario.toml"
    source.write_text(scenario.to_toml())
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "liverfx", "run", str(source), "--out", str(folder / "out"),
                           "--checkpoint-every", "0"], capture_output=True, text=True,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    wall = time.perf_counter() - start
    summary_file = folder / "out" / "summary.json"
    if not summary_file.exists():
        return {"status": f"no summary (exit {done.returncode}): {done.stderr.strip().splitlines()[-1:]}",
                "wall_s": wall}
    s = json.loads(summary_file.read_text())
    return {"status": s["status"], "reached_mm": s["final_displacement_mm"], "error": s.get("error"),
            "crack_mm": s["final_crack_length_mm"], "failed_releases": s["failed_releases"],
            "cutbacks": s["cutbacks"], "converged_at_roundoff": s["solves_converged_at_roundoff"],
            "line_search_fallbacks": s.get("line_search_fallbacks"), "max_penetration_mm": s.get("max_penetration_mm"),
            "newton_iterations": s["newton_iterations"], "steps": s["steps"],
            "commit": s["provenance"]["git_commit"], "wall_s": wall}


def previous_runs(paths: list[Path], args: argparse.Namespace) -> dict:
    """The runs of earlier matrices' JSONs that reached the final depth, by (diameter, toughness, geometry,
    friction), a later file's run replacing an earlier one's; with ``args.keep_commit`` only those made at a
    commit that starts with it. Refuses a file made with another depth, rate or mesh factor (its runs are not the
    runs asked for)."""
    done = {}
    for path in paths:
        for key, run in _completed_runs(path, args).items():
            if args.keep_commit is not None and not (run.get("commit") or "").startswith(args.keep_commit):
                continue
            if args.run_again_if_cut_back and run.get("cutbacks"):
                continue
            done[key] = {**run, "kept_from": str(path)}
    return done


def _completed_runs(path: Path, args: argparse.Namespace) -> dict:
    try:
        data = json.loads(path.read_text())
        arguments, runs = data["arguments"], data["runs"]
        for key in ("depth_mm", "rate_mm_s", "mesh_factor"):
            if arguments[key] != getattr(args, key):
                raise SystemExit(f"{path}: made with --{key.replace('_', '-')} {arguments[key]:g}, not "
                                 f"{getattr(args, key):g}")
        return {(r["diameter_mm"], r["toughness_J_m2"], r["geometry"], r["friction"]): r for r in runs
                if r.get("reached_mm") is not None and r["reached_mm"] >= args.depth_mm - 1e-6}
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise SystemExit(f"{path}: not a robustness matrix's JSON ({type(error).__name__}: {error})") from None


def _mm(value) -> str:
    return "not recorded" if value is None else f"{value:.3f} mm"


def not_yet_visited(done: dict, results: list[dict]) -> list[dict]:
    """The kept runs not in ``results`` yet: written with them, so that a matrix continued into its own file loses
    none (they are its last runs until the loop reaches them)."""
    visited = {(r["diameter_mm"], r["toughness_J_m2"], r["geometry"], r["friction"]) for r in results}
    return [run for key, run in done.items() if key not in visited]


def write_results(stem: Path, lines: list[str], results: list[dict], args: argparse.Namespace) -> None:
    stem.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(stem.with_suffix(".txt"), "\n".join(lines) + "\n")
    def plain(value):
        if isinstance(value, Path):
            return str(value)
        return [plain(item) for item in value] if isinstance(value, list) else value

    arguments = {key: plain(value) for key, value in vars(args).items()}
    atomic_write_text(stem.with_suffix(".json"), json.dumps({"arguments": arguments, "runs": results}, indent=1) + "\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--diameters-mm", type=float, nargs="+", default=[2.0, 3.0, 4.0, 5.0])
    parser.add_argument("--toughness-J-m2", type=float, nargs="+", default=[20.0, 60.0, 150.0, 300.0])
    parser.add_argument("--geometries", nargs="+", choices=("block", "slab"), default=["block", "slab"])
    parser.add_argument("--friction", type=float, nargs="+", default=[0.0, 0.3])
    parser.add_argument("--depth-mm", type=float, default=30.0)
    parser.add_argument("--rate-mm-s", type=float, default=3.0)
    parser.add_argument("--mesh-factor", type=float, default=1.0)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--continue-from", type=Path, nargs="+", metavar="JSON",
                        help="earlier matrices' JSONs: their runs that reached the final depth (same depth, rate "
                             "and mesh factor; a later file's run wins) are kept, not run again; the others run "
                             "again")
    parser.add_argument("--keep-commit", metavar="COMMIT",
                        help="with --continue-from: keep only the runs made at a commit that starts with this (to "
                             "run the rest again on the code now)")
    parser.add_argument("--run-again-if-cut-back", action="store_true",
                        help="with --continue-from: run the kept runs that cut a step back again")
    args = parser.parse_args(argv)
    for option in ("keep_commit", "run_again_if_cut_back"):
        if getattr(args, option) not in (None, False) and args.continue_from is None:
            parser.error(f"--{option.replace('_', '-')} needs --continue-from")
    done = {} if args.continue_from is None else previous_runs(args.continue_from, args)

    lines = [f"benchmarks/robustness.py {' '.join(argv if argv is not None else sys.argv[1:])}",
             f"machine: {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}"]
    print("\n".join(lines), flush=True)
    results = []
    stem = None if args.out is None else args.out / f"robustness-{time.strftime('%Y-%m-%d')}"
    with tempfile.TemporaryDirectory(prefix="liverfx-robustness-") as scratch:
        for d, j, geometry, mu in itertools.product(args.diameters_mm, args.toughness_J_m2, args.geometries,
                                                    args.friction):
            result = done.get((d, j, geometry, mu))
            if result is None:
                scenario = scenario_for(d, j, geometry, mu, args.depth_mm, args.rate_mm_s, args.mesh_factor)
                result = one_run(scenario, Path(scratch) / f"d{d:g}-J{j:g}-{geometry}-mu{mu:g}")
                result.update(diameter_mm=d, toughness_J_m2=j, geometry=geometry, friction=mu)
            results.append(result)
            reached = result.get("reached_mm")
            line = (f"{d:g} mm  J {j:>5g}  {geometry:<5}  mu {mu:g}: {result['status']:<11} "
                    f"reached {reached if reached is None else f'{reached:.2f}'} mm, crack "
                    f"{result.get('crack_mm')} mm, failed releases {result.get('failed_releases')}, cut-backs "
                    f"{result.get('cutbacks')}, line-search fallbacks {result.get('line_search_fallbacks', 'n/a')}, "
                    f"at round-off {result.get('converged_at_roundoff')}, penetration "
                    f"{_mm(result.get('max_penetration_mm'))}, "
                    f"{result.get('newton_iterations')} Newton its, "
                    f"{result['wall_s']:.0f} s")
            if (d, j, geometry, mu) in done:
                line += f"  (from {result['kept_from']}, commit {(result.get('commit') or 'not recorded')[:12]})"
            if result.get("error"):
                line += f"\n    {result['error']}"
            print(line, flush=True)
            lines.append(line)
            if stem is not None:  # after every run: an interrupted matrix keeps the runs it finished
                write_results(stem, lines, results + not_yet_visited(done, results), args)
    complete = [r for r in results if r.get("reached_mm") is not None and r["reached_mm"] >= args.depth_mm - 1e-6]
    summary = (f"{len(complete)} of {len(results)} runs reached {args.depth_mm:g} mm (goal: all); "
               f"{sum(r.get('failed_releases') or 0 for r in results)} failed releases; "
               f"{sum(r['wall_s'] for r in results):.0f} s in all")
    print(summary)
    lines.append(summary)
    if stem is not None:  # with the kept runs outside this selection
        write_results(stem, lines, results + not_yet_visited(done, results), args)
    return 0 if len(complete) == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
