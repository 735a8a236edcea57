"""Benchmark of one Newton iteration at growing size, and on 2 ranks (issue 13's figures 1 and 3).

    .venv/bin/python benchmarks/newton.py [--mesh-factors 0.62 0.255 0.122] [--parallel-factors 0.255 0.122]
                                          [--steps 4] [--out benchmarks/results/newton-DATE]

Problem: the smooth punch of ``demos/mooney_rivlin_smooth_punch.toml`` (Gokgol's animal #1 cylinder, radius
30 mm, height 40 mm) with its Prony series (``viscous = true``), width 5 mm, 6 mm deep in ``--steps`` steps, P2.
The mesh sizes (``mesh_size_mm``, ``refine_size_mm``) are the shipped scenario's (2 and 1 mm) times a factor;
the default factors give about 10k, 50k and 200k dofs (10,242, 49,850 and 201,226 on 2026-12-21; the count is
printed). Give the factors coarse to fine: the growth exponent is taken from the first to the last.

Each size runs in a child process (``mpirun -n 2`` for the parallel ones): the model is built and evaluated
once (meshing, compilation and the first factorisation's analysis apart), then evaluated again with C10 changed
by 1 %, and that evaluation is timed. Per Newton iteration of it: residual assembly, Jacobian assembly (liverfx's
solver timings), the linear solve (PETSc's PCSetUp, the factorisation, plus KSPSolve; slowest rank), and
everything else (the evaluation's wall time less those: SNES, boundary conditions, the Prony commit, the
outputs, Python). Printed: the split, the everything-else share (goal at most 10 % at 50k dofs), the growth
exponent of the time per iteration between the smallest and largest size (goal at most 1.2), and the parallel
efficiency T1 / (2 T2) per iteration (goal at least 75 % at 200k dofs).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from _problems import run_child, smooth_punch

GOALS = {"other_share_at_50k": 0.10, "growth_exponent": 1.2, "efficiency_at_200k": 0.75}


def child(factor: float, steps: int) -> None:
    from mpi4py import MPI
    from petsc4py import PETSc

    PETSc.Log.begin()
    from liverfx.model import Model

    comm = MPI.COMM_WORLD
    start = time.perf_counter()
    model = Model(smooth_punch(mesh_factor=factor, steps=steps, viscous=True))
    model.evaluate()
    warm_s = time.perf_counter() - start
    solver = model.prepared.driver.stepper.solver
    events = ("PCSetUp", "KSPSolve")

    def linear_s():
        return sum(PETSc.Log.Event(name).getPerfInfo()["time"] for name in events)

    before = (solver.timings.residual_assembly, solver.timings.jacobian_assembly, linear_s(),
              solver.timings.newton_iterations)
    comm.barrier()
    start = time.perf_counter()
    model.evaluate({"material.C10_Pa": 1.01 * float(model.values["material.C10_Pa"])})
    comm.barrier()
    wall = time.perf_counter() - start
    after = (solver.timings.residual_assembly, solver.timings.jacobian_assembly, linear_s(),
             solver.timings.newton_iterations)
    residual, jacobian, linear = (comm.allreduce(b - a, op=MPI.MAX) for a, b in zip(before[:3], after[:3]))
    iterations = after[3] - before[3]
    if comm.rank == 0:
        print(json.dumps({"mesh_factor": factor, "dofs": model.prepared.dofs, "ranks": comm.size,
                          "build_and_first_s": warm_s, "wall_s": wall, "newton_iterations": iterations,
                          "residual_ms": 1e3 * residual / iterations, "jacobian_ms": 1e3 * jacobian / iterations,
                          "linear_ms": 1e3 * linear / iterations,
                          "other_ms": 1e3 * (wall - residual - jacobian - linear) / iterations,
                          "total_ms": 1e3 * wall / iterations}), flush=True)


def measure(factor: float, steps: int, ranks: int) -> dict:
    command = [sys.executable, __file__, "--child", str(factor), "--steps", str(steps)]
    if ranks > 1:
        command = ["mpirun", "-n", str(ranks), "--oversubscribe", *command]
    return run_child(command, f"newton.py: mesh factor {factor} on {ranks} rank(s)")[-1]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--mesh-factors", type=float, nargs="+", default=[0.62, 0.255, 0.122])
    parser.add_argument("--parallel-factors", type=float, nargs="*", default=[0.255, 0.122])
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--out", type=Path, help="write OUT.txt and OUT.json")
    parser.add_argument("--child", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.steps)
        return

    from _report import Report

    report = Report()
    say = report.say
    serial = [measure(f, args.steps, 1) for f in args.mesh_factors]
    parallel = [measure(f, args.steps, 2) for f in args.parallel_factors]
    say(f"\nsmooth punch, Mooney-Rivlin 5 + Prony, axisymmetric P2, {args.steps} steps to 6 mm; ms per Newton "
        f"iteration of the second evaluation (linear solve: factorisation + solve, MUMPS)")
    say(f"{'dofs':>8}{'ranks':>6}{'its':>5}{'residual':>10}{'Jacobian':>10}{'linear':>9}{'other':>8}{'total':>9}"
        f"{'other %':>9}")
    for r in serial + parallel:
        say(f"{r['dofs']:>8}{r['ranks']:>6}{r['newton_iterations']:>5}{r['residual_ms']:>10.1f}"
            f"{r['jacobian_ms']:>10.1f}{r['linear_ms']:>9.1f}{r['other_ms']:>8.1f}{r['total_ms']:>9.1f}"
            f"{100 * r['other_ms'] / r['total_ms']:>8.1f}%")

    def verdict(value, goal, at_most=True):
        met = value <= goal if at_most else value >= goal
        return "met" if met else f"missed by {value / goal if at_most else goal / value:.2f}x"

    figures = {"serial": serial, "parallel": parallel}
    near_50k = min(serial, key=lambda r: abs(math.log(r["dofs"] / 50000)))
    share = near_50k["other_ms"] / near_50k["total_ms"]
    say(f"\neverything else at {near_50k['dofs']} dofs: {100 * share:.1f} % of an iteration (goal at most "
        f"{100 * GOALS['other_share_at_50k']:.0f} %): {verdict(share, GOALS['other_share_at_50k'])}")
    if len(serial) > 1:
        small, large = serial[0], serial[-1]
        exponent = math.log(large["total_ms"] / small["total_ms"]) / math.log(large["dofs"] / small["dofs"])
        linear_exponent = math.log(large["linear_ms"] / small["linear_ms"]) / math.log(large["dofs"] / small["dofs"])
        figures["growth_exponent"] = exponent
        say(f"growth exponent of an iteration, {small['dofs']} -> {large['dofs']} dofs: {exponent:.2f} (goal at "
            f"most {GOALS['growth_exponent']}): {verdict(exponent, GOALS['growth_exponent'])}; the linear solve "
            f"alone {linear_exponent:.2f}")
    for p in parallel:
        one = next((r for r in serial if r["mesh_factor"] == p["mesh_factor"]), None)
        if one is None:
            continue
        efficiency = one["total_ms"] / (p["ranks"] * p["total_ms"])
        p["efficiency"] = efficiency
        goal = "" if abs(math.log(p["dofs"] / 200000)) > 0.5 else (
            f" (goal at least {100 * GOALS['efficiency_at_200k']:.0f} %): "
            f"{verdict(efficiency, GOALS['efficiency_at_200k'], at_most=False)}")
        say(f"parallel efficiency on {p['ranks']} ranks at {p['dofs']} dofs: {100 * efficiency:.0f} %{goal}")
    report.write(args.out, figures)


if __name__ == "__main__":
    main()
