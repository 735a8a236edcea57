"""Benchmark of the main demo (``python -m liverfx.demos.insertion``) on 1 and 2 MPI ranks.

    .venv/bin/python benchmarks/insertion.py [--quick] [--python PY] [--out DIR] [-- DEMO ARGS...]

Runs the demo as child processes: once serially to fill the form cache (its time, and the seconds spent in
form compilation, are reported apart and counted nowhere else), then serially and on 2 ranks with the cache
warm. Prints, per rank count: the wall time of the whole command, the wall time of the insertion loop (the
summary's ``wall_time_s``: no mesh, forms or outputs), Newton iterations per step, dofs, form set-up seconds
and the shares of the loop spent in assembly, in linear solve + Python overhead and in the crack loop; then the
1-rank / 2-rank ratios, issue 13's goal (the default demo under 20 s on 2 ranks, with at most 8 Newton
iterations per output step) and the largest difference between
the two force histories (they must agree to 1e-6 relative to the peak force).

The machine is shared: the load average before each run is printed, since another job on a 2-core machine
halves the 2-rank speed-up. Exits non-zero only when a run fails.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

from _problems import MPI_ENV

RANKS = 2
GOAL_2_RANKS_S = 20.0
GOAL_NEWTON_PER_STEP = 8.0
FORCE_TOLERANCE_REL = 1e-6

# ``python -m liverfx.demos.insertion`` (runpy is what -m runs), then on marked lines the form set-up seconds
# of the slowest rank (the demo's summary does not record them) and a hash of the liverfx sources read at the
# start: liverfx may be edited while the benchmark runs, and runs of different code must not be compared.
RUN_DEMO = """\
import hashlib, json, pathlib, runpy, sys
import liverfx
digest = hashlib.sha1()
for path in sorted(pathlib.Path(liverfx.__file__).parent.rglob("*.py")):
    digest.update(path.read_bytes())
source = digest.hexdigest()[:12]
sys.argv[0] = "liverfx.demos.insertion"
runpy.run_module("liverfx.demos.insertion", run_name="__main__", alter_sys=True)
import liverfx.forms
from mpi4py import MPI
seconds = MPI.COMM_WORLD.allreduce(liverfx.forms.compile_seconds["total"], op=MPI.MAX)
if MPI.COMM_WORLD.rank == 0:
    print("BENCHMARK_COMPILE_SECONDS", json.dumps(seconds), flush=True)
    print("BENCHMARK_SOURCE", source, flush=True)
"""


class RunFailed(RuntimeError):
    pass


def parse_arguments(argv):
    if "--" in argv:
        cut = argv.index("--")
        argv, extra = argv[:cut], argv[cut + 1:]
    else:
        extra = []
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     epilog="Arguments after -- go to the demo unchanged.")
    parser.add_argument("--quick", action="store_true", help="pass --quick to the demo (a fast smoke run)")
    parser.add_argument("--python", default=sys.executable, help="interpreter that runs the demo "
                        "(default: this one)")
    parser.add_argument("--out", type=Path, default=None, help="folder for the runs (default: a new temporary "
                        "folder, kept)")
    args = parser.parse_args(argv)
    if "--all-needles" in extra:
        parser.error("--all-needles writes one summary per needle; benchmark one needle at a time")
    if any(a == "--out" or a.startswith("--out=") for a in extra):
        parser.error("give --out to the benchmark, not after --: each run needs its own folder")
    args.demo_args = (["--quick"] if args.quick else []) + extra
    return args


def run_demo(label, args, out: Path, ranks: int) -> dict:
    """One demo run in a child process; its summary plus the command's wall time and form set-up seconds."""
    command = [args.python, "-c", RUN_DEMO, "--out", str(out), *args.demo_args]
    if ranks > 1:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            raise RunFailed(f"{label}: mpirun is not on PATH")
        command = [mpirun, "-n", str(ranks), "--oversubscribe", *command]
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("summary.json", "insertion.csv"):  # a reused --out must not hand back an earlier run's files
        (out / stale).unlink(missing_ok=True)
    log = out / "demo.log"
    load = os.getloadavg()[0]
    print(f"  {label}: {ranks} rank(s), load average {load:.2f} ... ", end="", flush=True)
    cpu_before = _children_cpu_s()
    start = time.perf_counter()
    with open(log, "w") as stream:
        completed = subprocess.run(command, stdout=stream, stderr=subprocess.STDOUT, env={**os.environ, **MPI_ENV})
    wall = time.perf_counter() - start
    cpu = _children_cpu_s() - cpu_before
    print(f"{wall:.1f} s", flush=True)
    text = log.read_text(errors="replace")
    if completed.returncode != 0:
        tail = "\n".join(text.splitlines()[-30:])
        raise RunFailed(f"{label}: the demo exited with {completed.returncode} after {wall:.1f} s "
                        f"(log {log}):\n{tail}")
    summary_path = out / "summary.json"
    if not summary_path.exists():
        raise RunFailed(f"{label}: the demo exited cleanly but wrote no {summary_path} (log {log})")
    summary = json.loads(summary_path.read_text())
    marked = dict(line.split(maxsplit=1) for line in text.splitlines() if line.startswith("BENCHMARK_"))
    compile_s = json.loads(marked["BENCHMARK_COMPILE_SECONDS"]) if "BENCHMARK_COMPILE_SECONDS" in marked \
        else float("nan")
    if summary.get("ranks", ranks) != ranks:
        raise RunFailed(f"{label}: asked for {ranks} rank(s), the summary says {summary['ranks']}")
    return {"summary": summary, "source": marked.get("BENCHMARK_SOURCE", "?"), "command_s": wall, "cpu_s": cpu,
            "compile_s": compile_s, "load": load,
            "forces": read_forces(out / "insertion.csv", label)}


def _children_cpu_s() -> float:
    """User + system seconds of the waited-for descendants (the ranks count through mpirun)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def read_forces(path: Path, label: str) -> list[tuple[float, float]]:
    if not path.exists():
        raise RunFailed(f"{label}: no force history {path}")
    with open(path, newline="") as stream:
        return [(float(row["displacement_mm"]), float(row["force_N"])) for row in csv.DictReader(stream)]


def compare_forces(serial, parallel) -> tuple[float, float, float]:
    """Largest |force difference| (N), the same over the largest |force| of the serial run, and its depth."""
    if len(serial) != len(parallel):
        return float("inf"), float("inf"), float("nan")
    if any(abs(a[0] - b[0]) > 1e-9 for a, b in zip(serial, parallel)):
        return float("inf"), float("inf"), float("nan")
    differences = [abs(a[1] - b[1]) for a, b in zip(serial, parallel)]
    worst = max(range(len(differences)), key=differences.__getitem__)
    scale = max(abs(f) for _, f in serial)
    return differences[worst], differences[worst] / scale if scale > 0 else float("inf"), serial[worst][0]


def mpi_version() -> str:
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        return "no mpirun"
    try:
        text = subprocess.run([mpirun, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as error:
        return f"mpirun --version failed: {error}"
    return text.strip().splitlines()[0] if text.strip() else "unknown MPI"


def main(argv=None) -> int:
    args = parse_arguments(sys.argv[1:] if argv is None else argv)
    out = args.out if args.out is not None else Path(tempfile.mkdtemp(prefix="liverfx-bench-insertion-"))
    demo = f"{args.python} -m liverfx.demos.insertion {' '.join(args.demo_args)}".rstrip()
    print(f"benchmark of `{demo}` on {date.today().isoformat()}")
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, {mpi_version()}; runs in {out}")
    try:
        warm = run_demo("first run (fills the form cache)", args, out / "first", 1)
        runs = {1: run_demo("warm", args, out / "ranks1", 1),
                RANKS: run_demo("warm", args, out / f"ranks{RANKS}", RANKS)}
    except RunFailed as failure:
        print(f"\nFAILED: {failure}")
        return 1
    s1 = runs[1]["summary"]
    sources = [warm["source"], *(r["source"] for r in runs.values())]
    if len(set(sources)) > 1:
        print(f"WARNING: the liverfx sources changed between the runs (hashes {', '.join(sources)}): the "
              "figures below compare different code; run again")
    print(f"dolfinx {s1['provenance']['versions']['dolfinx']}, liverfx sources {runs[1]['source']}, {s1['dofs']} dofs, "
          f"{s1['steps']} steps, needle "
          f"{s1.get('needle_diameter_mm', '?')} mm, mesh {s1.get('mesh_size_mm', '?')} mm")
    print(f"\nfirst run: {warm['command_s']:.1f} s for the command, of which {warm['compile_s']:.1f} s in form "
          f"compilation (a cache hit costs the warm runs' form set-up below; delete ~/.cache/fenics for the "
          f"cold figure); not counted below")

    print(f"\n{'ranks':>5}{'command s':>11}{'cpu s':>8}{'loop s':>9}{'its/step':>10}{'dofs':>8}{'forms s':>9}"
          f"{'assembly':>10}{'solve+py':>10}{'crack loop':>12}{'load':>6}")
    for ranks, r in runs.items():
        s, shares = r["summary"], r["summary"]["time_shares"]
        print(f"{ranks:>5}{r['command_s']:>11.1f}{r['cpu_s']:>8.1f}{s['wall_time_s']:>9.1f}"
              f"{s['newton_iterations'] / max(s['steps'], 1):>10.2f}{s['dofs']:>8}{r['compile_s']:>9.1f}"
              f"{shares['assembly']:>10.1%}{shares['linear_solve_and_overhead']:>10.1%}"
              f"{shares['crack_loop']:>12.1%}{r['load']:>6.2f}")
    print("  shares are of the loop time; the crack loop's own solves are in assembly and solve+py too, so the "
          "shares overlap")
    print("  cpu s: user + system seconds of all ranks (Open MPI polls while it waits); command s over cpu s "
          "per rank well above 1 means other jobs took the cores")
    print("  its/step: all Newton iterations (substeps where contact starts, release trials, failed solves) over "
          "the history's rows: the output steps and the substeps near rupture (issue 13 counted 21 per step so)")

    rp = runs[RANKS]
    sp = rp["summary"]
    print(f"\nratio 1 rank / {RANKS} ranks: command {runs[1]['command_s'] / rp['command_s']:.2f}, "
          f"loop {s1['wall_time_s'] / sp['wall_time_s']:.2f}")
    if s1["newton_iterations"] != sp["newton_iterations"]:
        print(f"  Newton iterations differ: {s1['newton_iterations']} on 1 rank, {sp['newton_iterations']} on "
              f"{RANKS}")
    default = not args.demo_args
    output_steps = sp["scenario"]["loading"]["steps"]
    per_step = sp["newton_iterations"] / max(output_steps, 1)  # the goal's measure: the substeps' rows count too
    print(f"  {sp['steps']} rows for {output_steps} output steps: {per_step:.2f} Newton iterations per output step")
    met = rp["command_s"] < GOAL_2_RANKS_S and per_step <= GOAL_NEWTON_PER_STEP
    print(f"goal: the default demo under {GOAL_2_RANKS_S:.0f} s on {RANKS} ranks (whole command, warm cache) with "
          f"at most {GOAL_NEWTON_PER_STEP:g} Newton iterations per output step: {'met' if met else 'NOT met'} "
          f"({rp['command_s']:.1f} s, {per_step:.2f} per output step)" + ("" if default else
                                                                  f" -- but this run is not the default demo ({demo})"))

    difference_N, relative, depth = compare_forces(runs[1]["forces"], rp["forces"])
    agree = "agree" if relative <= FORCE_TOLERANCE_REL else "DISAGREE"
    where = (" (identical)" if difference_N == 0 else f" at depth {depth:.3f} mm" if depth == depth else
             " (different steps or depths)")
    print(f"force histories, 1 vs {RANKS} ranks: largest difference {difference_N:.3e} N{where}, "
          f"{relative:.2e} of the peak |force| -> {agree} (tolerance {FORCE_TOLERANCE_REL:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
