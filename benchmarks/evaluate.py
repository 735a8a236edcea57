"""Benchmark of the forward model as a function (liverfx.model): what a fitting loop pays per evaluation.

    .venv/bin/python benchmarks/evaluate.py [--quick] [--repeats N]

Problems: the smooth punch of ``demos/mooney_rivlin_smooth_punch.toml`` (width 5 mm, 12 increments to 6 mm),
the Gokgol indentation (``demos/gokgol_indentation.toml``) and the quick insertion (``liverfx run --quick`` of
``demos/gokgol_needle_2mm.toml``). For each, prints:

- the first evaluation split into preparing (meshing and building: gmsh seconds apart), form compilation (a JIT
  cache hit when the forms were compiled before; delete ~/.cache/fenics for the cold figure) and solving;
- the median of evaluations 2..N with new parameter values (each Mooney-Rivlin coefficient times a random
  factor in [0.9, 1.1]) and the forms compiled / meshes built during them (goal: 0 and 0; time goal: at most
  the first evaluation's solve time plus 5 %);
- since new values change the physics and so the Newton iteration count (an insertion's release path most of
  all), what reuse itself costs, measured two ways: each new evaluation against a fresh build's solve of the same
  values (``--against-fresh``, on by default; the same iterations, so the ratio is the reuse overhead alone), and
  the first values evaluated again against the first solve;
- for the punch, the cost of the five Mooney-Rivlin sensitivities (direct method) against one evaluation
  (goal: at most 2x).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from _problems import smooth_punch
from mpi4py import MPI

from liverfx import forms
from liverfx.drivers.run import quick_variant
from liverfx.geometry import gmsh_model
from liverfx.model import Model
from liverfx.provenance import git_commit
from liverfx.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
MOONEY_RIVLIN = ("C10_Pa", "C01_Pa", "C20_Pa", "C11_Pa", "C02_Pa")


def problems(quick: bool):
    punch = smooth_punch()
    indentation = Scenario.from_toml(ROOT / "demos/gokgol_indentation.toml")
    insertion = quick_variant(Scenario.from_toml(ROOT / "demos/gokgol_needle_2mm.toml"))
    if quick:
        punch = punch.with_changes({"loading.steps": 4})
        indentation = quick_variant(indentation)
        insertion = quick_variant(insertion, time_fraction=0.5, max_steps=4)
    return [("smooth punch", punch, True), ("Gokgol indentation", indentation, False),
            ("quick insertion", insertion, False)]


def timed(function):
    start = time.perf_counter()
    result = function()
    return result, time.perf_counter() - start


def fresh_solve_seconds(scenario, values):
    """The solve time of a model built afresh for ``values`` (compilation, a JIT cache hit, taken out), with its
    history."""
    model = Model(scenario.with_changes(values))
    compile_before = forms.compile_seconds["total"]
    history, seconds = timed(model.evaluate)
    return history, seconds - (forms.compile_seconds["total"] - compile_before)


def measure(name, scenario, with_sensitivities, repeats, rng, against_fresh=True):
    compile_before = forms.compile_seconds["total"]
    gmsh_before = gmsh_model.gmsh_builds["count"]
    model, prepare_s = timed(lambda: Model(scenario))
    compile_prepare = forms.compile_seconds["total"] - compile_before
    gmsh_prepare = gmsh_model.gmsh_builds["count"] - gmsh_before
    compile_before = forms.compile_seconds["total"]
    first, first_s = timed(model.evaluate)
    compile_first = forms.compile_seconds["total"] - compile_before
    solve_s = first_s - compile_first
    base = model.values
    iterations = lambda history: sum(r["newton_iterations"] for r in history.rows)  # noqa: E731
    first_per_iteration = solve_s / max(iterations(first), 1)
    times, per_iteration, over_fresh, same_iterations = [], [], [], True
    compiled = meshed = 0
    for _ in range(repeats - 1):
        values = {f"material.{p}": base[f"material.{p}"] * rng.uniform(0.9, 1.1) for p in MOONEY_RIVLIN}
        forms_before = forms.compile_counts["forms"] + forms.compile_counts["expressions"]
        gmsh_before_eval = gmsh_model.gmsh_builds["count"]
        history, seconds = timed(lambda: model.evaluate(values))
        compiled += forms.compile_counts["forms"] + forms.compile_counts["expressions"] - forms_before
        meshed += gmsh_model.gmsh_builds["count"] - gmsh_before_eval
        times.append(seconds)
        per_iteration.append(seconds / max(iterations(history), 1))
        if against_fresh:
            # model.scenario, not scenario: the model holds what it derived at its build (an insertion's channel
            # radius from the energy fraction), and a fresh build of the same values must hold the same
            fresh, fresh_s = fresh_solve_seconds(model.scenario, values)
            over_fresh.append(seconds / fresh_s)
            same_iterations &= iterations(fresh) == iterations(history)
    again, again_s = timed(lambda: model.evaluate(base))
    median = statistics.median(times)
    lines = [f"{name}: {model.prepared.dofs} dofs, {len(first.rows)} output steps, "
             f"{sum(r['newton_iterations'] for r in first.rows)} Newton iterations",
             f"  first evaluation: prepare {prepare_s:.2f} s (of it compilation {compile_prepare:.2f} s; gmsh builds "
             f"{gmsh_prepare}), evaluate {first_s:.2f} s = compilation "
             f"{compile_first:.2f} s + solve {solve_s:.2f} s",
             f"  evaluations 2..{repeats} with new values: median {median:.2f} s (min {min(times):.2f}, max "
             f"{max(times):.2f}); forms compiled {compiled}, meshes built {meshed}; median / first solve = "
             f"{median / solve_s:.3f} (goal <= 1.05: {'met' if median <= 1.05 * solve_s else 'MISSED'})",
             f"  per Newton iteration (new values change the iteration count): first {1e3 * first_per_iteration:.1f} "
             f"ms, evaluations 2..{repeats} median {1e3 * statistics.median(per_iteration):.1f} ms, ratio "
             f"{statistics.median(per_iteration) / first_per_iteration:.3f}",
             f"  the first values again: {again_s:.2f} s, {iterations(again)} Newton iterations (first "
             f"{iterations(first)}) = {again_s / solve_s:.3f} x the first solve"]
    if against_fresh:
        ratio = statistics.median(over_fresh)
        lines.append(f"  against a fresh build of the same values: median {ratio:.3f} (min {min(over_fresh):.3f}, max "
                     f"{max(over_fresh):.3f}); the same Newton iterations: {'yes' if same_iterations else 'NO'} "
                     f"(goal <= 1.05: {'met' if ratio <= 1.05 else 'MISSED'})")
    if with_sensitivities:
        model.set_parameters(base)
        compile_before = forms.compile_seconds["total"]
        model.evaluate(sensitivities=MOONEY_RIVLIN)  # compiles the sensitivity forms once
        compile_sens = forms.compile_seconds["total"] - compile_before
        runs = [timed(lambda: model.evaluate(sensitivities=MOONEY_RIVLIN))[1] for _ in range(3)]
        sens = statistics.median(runs)
        lines.append(f"  five Mooney-Rivlin sensitivities (direct): {sens:.2f} s (median of 3, after a first run "
                     f"that compiled {compile_sens:.2f} s) = {sens / median:.2f} x one evaluation (goal <= 2: "
                     f"{'met' if sens <= 2.0 * median else 'MISSED'})")
    return lines


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="small versions (a smoke test of the script)")
    parser.add_argument("--repeats", type=int, default=10, help="evaluations per problem (default 10)")
    parser.add_argument("--against-fresh", action=argparse.BooleanOptionalAction, default=True,
                        help="time a fresh build of each new value set as well (default on; doubles the run time)")
    parser.add_argument("--problems", nargs="+", choices=("punch", "indentation", "insertion"),
                        default=("punch", "indentation", "insertion"), help="which problems (default all)")
    args = parser.parse_args()
    if args.repeats < 2:
        parser.error(f"--repeats must be at least 2, got {args.repeats}")
    rng = np.random.default_rng(1)
    commit = git_commit() or "unknown"  # None without git (the Docker image)
    header = [f"benchmarks/evaluate.py{' --quick' if args.quick else ''}"
              f"{'' if args.against_fresh else ' --no-against-fresh'} --repeats {args.repeats} --problems "
              f"{' '.join(args.problems)}, commit {commit}",
              f"machine: {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, "
              f"dolfinx {__import__('dolfinx').__version__}, {MPI.COMM_WORLD.size} rank(s)"]
    if MPI.COMM_WORLD.rank == 0:
        print("\n".join(header), flush=True)
    for key, (name, scenario, sensitivities) in zip(("punch", "indentation", "insertion"), problems(args.quick)):
        if key not in args.problems:
            continue
        lines = measure(name, scenario, sensitivities, args.repeats, rng, args.against_fresh)
        if MPI.COMM_WORLD.rank == 0:
            print("\n".join(lines), flush=True)


if __name__ == "__main__":
    main()
