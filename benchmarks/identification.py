"""Calibration of the identification (liverfx.analysis.identify): do the reported 95 % intervals cover the truth?

    .venv/bin/python benchmarks/identification.py [--replicates 100] [--steps 24] [--truth-steps N] [--quick]
    mpirun -n 2 .venv/bin/python benchmarks/identification.py ...   (replicates shared over the ranks)

The problem: the coarse smooth punch of ``demos/mooney_rivlin_smooth_punch.toml`` (mesh 5 mm, refined 2.5 mm) with
Gokgol's animal #1 Mooney-Rivlin + Prony law, a ramp to 4 mm in 1 s held to 6 s, fitted on ``--steps`` output
steps. The truth is the preset; each replicate is the model's force at the truth's steps (``--truth-steps``, the
fitted model's by default) plus Gaussian noise (1 mN, a fixed seed per replicate) and a 10 mN tare. Each replicate
is fitted from a start 25 % off (C10_Pa, the first Prony arm's alpha and tau, the tare) with one prepared model
(built once, evaluated many times). The replicates are independent tasks: on several ranks each rank fits its
share with models of its own (``MPI.COMM_SELF``) and the figures are the same as on one.

Coverage is a property of the statistics when the model family holds the truth, so by default the record comes
from the fitted model's own time grid. A finer ``--truth-steps`` adds the time-discretisation error of the fitted
model (0.75 mN, at the ramp's end, for 12 steps against 48) to the noise: a model error, which no interval can
be expected to cover as the noise falls. Measured at the default 24 steps against a 48-step truth (dolfinx 0.9, 60
replicates): coverage 95-98 % still, that error being well inside the 1 mN noise.

Printed, and kept in benchmarks/results/identification-DATE-dolfinxVERSION[-truthN].{txt,json}: for each parameter
how often the 95 % interval covers the truth (goal 90-98 %) with the binomial 95 % interval of that fraction, the
median relative error and relative standard error, the RMS of (error / standard error); the median fit time and
forward runs per fit; how often each covariance method was used.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

import liverfx
from liverfx.provenance import git_commit
from liverfx.analysis.data import Record
from liverfx.analysis.identify import fit
from liverfx.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
PARAMETERS = ("material.C10_Pa", "material.prony.alpha[0]", "material.prony.tau_s[0]")
NOISE_N, TARE_N, OFF = 1e-3, 0.01, 1.25


def scenario(steps: int) -> Scenario:
    return Scenario.from_toml(ROOT / "demos/mooney_rivlin_smooth_punch.toml").with_changes({
        "geometry.mesh_size_mm": 5.0, "geometry.refine_size_mm": 2.5, "material.viscous": True,
        "loading.time_s": [0.0, 1.0, 6.0], "loading.value": [0.0, 4.0, 4.0], "loading.steps": steps})


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--replicates", type=int, default=100, help="noise replicates (default 100)")
    parser.add_argument("--steps", type=int, default=24, help="output steps of the fitted model (default 24)")
    parser.add_argument("--truth-steps", type=int, help="output steps of the record's truth (default --steps)")
    parser.add_argument("--quick", action="store_true", help="3 replicates (a smoke test of the script)")
    args = parser.parse_args()
    replicates = 3 if args.quick else args.replicates
    truth_steps = args.truth_steps or args.steps
    world = MPI.COMM_WORLD
    root = world.rank == 0
    commit = git_commit() or "unknown"  # None without git (the Docker image)
    lines = [f"benchmarks/identification.py --replicates {replicates} --steps {args.steps} --truth-steps "
             f"{truth_steps}, commit {commit}",
             f"machine: {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} at the start, "
             f"dolfinx {__import__('dolfinx').__version__}, replicates shared over {world.size} rank(s)",
             f"problem: coarse smooth punch, animal #1 Mooney-Rivlin + Prony, ramp 4 mm in 1 s, hold to 6 s; "
             f"noise {NOISE_N * 1e3:g} mN, tare {TARE_N * 1e3:g} mN, start x{OFF} off; fitted: "
             f"{', '.join(PARAMETERS)}, tare"]
    if root:
        print("\n".join(lines), flush=True)

    model = liverfx.prepare(scenario(args.steps), comm=MPI.COMM_SELF)
    truth = {path: model.values[path] for path in PARAMETERS}
    truth_history = (model if truth_steps == args.steps
                     else liverfx.prepare(scenario(truth_steps), comm=MPI.COMM_SELF)).evaluate()
    time_s = np.concatenate([[0.0], truth_history.time_s])
    clean = np.concatenate([[0.0], truth_history.force_N])
    displacement = np.concatenate([[0.0], truth_history.displacement_mm])
    true_values = {**truth, "tare_N": TARE_N}

    outcomes = []
    for replicate in range(world.rank, replicates, world.size):
        rng = np.random.default_rng(1000 + replicate)
        record = Record(f"replicate-{replicate}", time_s, displacement,
                        clean + TARE_N + rng.normal(0.0, NOISE_N, clean.size))
        model.set_parameters({path: value * OFF for path, value in truth.items()})
        start = time.perf_counter()
        result = fit(model, record, list(PARAMETERS))
        seconds = time.perf_counter() - start
        row = {"replicate": replicate, "seconds": seconds, "forward_runs": result.forward_runs,
               "method": result.covariance_method.split(":")[0], "success": result.success}
        for name, value in true_values.items():
            e = result.estimates[name]
            low, high = e.interval()
            row[name] = {"value": e.value, "stderr": e.stderr, "covered": bool(low <= value <= high),
                         "relative_error": abs(e.value - value) / abs(value), "z": (e.value - value) / e.stderr}
        outcomes.append(row)
        covered = " ".join("y" if row[n]["covered"] else "n" for n in true_values)
        print(f"  replicate {replicate:3d} (rank {world.rank}): {seconds:6.1f} s, {result.forward_runs:3d} forward "
              f"runs, covered {covered}", flush=True)
    gathered = world.gather(outcomes)
    if not root:
        return
    outcomes = sorted((row for part in gathered for row in part), key=lambda row: row["replicate"])

    from scipy.stats import binomtest

    summary = [f"{'parameter':<28}{'coverage':>10}  {'binomial 95 %':<16}{'median rel. error':>19}"
               f"{'median rel. stderr':>20}{'RMS error/stderr':>18}"]
    for name in [*PARAMETERS, "tare_N"]:
        hits = sum(row[name]["covered"] for row in outcomes)
        ci = binomtest(hits, len(outcomes)).proportion_ci(0.95)
        errors = [row[name]["relative_error"] for row in outcomes]
        stderrs = [row[name]["stderr"] / abs(row[name]["value"]) for row in outcomes]
        summary.append(f"{name:<28}{100 * hits / len(outcomes):>9.1f}%  [{100 * ci.low:5.1f}, {100 * ci.high:5.1f}] %"
                       f"{statistics.median(errors):>19.3g}{statistics.median(stderrs):>20.3g}"
                       f"{np.sqrt(np.mean([row[name]['z'] ** 2 for row in outcomes])):>18.3g}")
    methods = {}
    for row in outcomes:
        methods[row["method"]] = methods.get(row["method"], 0) + 1
    summary.append(f"median fit {statistics.median(r['seconds'] for r in outcomes):.1f} s, median "
                   f"{statistics.median(r['forward_runs'] for r in outcomes):.0f} forward runs per fit; "
                   f"covariance: " + ", ".join(f"{k} x{v}" for k, v in methods.items()) +
                   f"; {sum(not r['success'] for r in outcomes)} fit(s) stopped without convergence")
    print("\n".join(summary), flush=True)
    results = ROOT / "benchmarks" / "results"
    stem = (f"identification-{time.strftime('%Y-%m-%d')}-dolfinx{__import__('dolfinx').__version__}"
            + (f"-truth{truth_steps}" if truth_steps != args.steps else ""))
    (results / f"{stem}.txt").write_text("\n".join(lines + summary) + "\n")
    (results / f"{stem}.json").write_text(json.dumps({"header": lines, "replicates": outcomes}, indent=1))


if __name__ == "__main__":
    main()
