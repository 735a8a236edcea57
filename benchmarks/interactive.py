"""Benchmark of the interactive rate: Kobayashi's coarse slab, steps per second (issue 13's figure 5).

    .venv/bin/python benchmarks/interactive.py [--steps 1000] [--repeats 3] [--out benchmarks/results/interactive-DATE]

Problem: ``demos/kobayashi_in_vitro_creep.toml`` on Kobayashi's own mesh (``coarse = true``: 121 nodes, 200
triangles) with P1 displacements, as in the paper: the fractional viscoelastic law under force control (ramp
to 0.45 N over 18 s, then a 30 s hold), in ``--steps`` steps, on one rank. Two Newton variants:

- ``newton``: liverfx's default, a new Jacobian every iteration;
- ``modified``: the Jacobian of each step's first iteration kept through the step (Kobayashi's incremental
  modified Newton-Raphson, eqs 13-16), ``snes_lag_jacobian`` = 100, with up to 100 iterations a step
  (``snes_max_it``; a lagged tangent converges linearly).

A Jacobian kept across steps as well (``snes_lag_jacobian_persists``) was tried: by step 50 a stale tangent no
longer reaches the default tolerances (snes_rtol 1e-10) within 25 iterations, so it is not a variant here.

Each variant is built once (meshing and form compilation apart, reported) and evaluated ``--repeats`` times with
the stiffness E0 varied by up to 1 % (so that every evaluation solves); the rate is steps over the median
evaluation's wall time, the whole evaluation included (history columns, the law's history commit). The tracked
point's final displacement shows that the variants solve the same problem. Goal: at least 100 steps per second.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from _report import Report

from liverfx import forms
from liverfx.model import Model
from liverfx.scenario import Scenario
from liverfx.solve.stepper import StepFailedError

ROOT = Path(__file__).resolve().parents[1]
GOAL_STEPS_PER_S = 100.0
VARIANTS = {
    "newton": {},
    "modified": {"snes_lag_jacobian": 100, "snes_max_it": 100},
}


def slab(steps: int, snes: dict) -> Scenario:
    return Scenario.from_toml(ROOT / "demos/kobayashi_in_vitro_creep.toml").with_changes({
        "geometry.coarse": True, "geometry.mesh_size_mm": None, "geometry.refine_size_mm": None,
        "solver.degree": 1, "loading.steps": steps, "solver.snes": snes})


def measure(steps: int, snes: dict, repeats: int) -> dict:
    start = time.perf_counter()
    compile_before = forms.compile_seconds["total"]
    model = Model(slab(steps, snes))
    build_s = time.perf_counter() - start
    compile_s = forms.compile_seconds["total"] - compile_before
    E0 = float(model.values["material.E0_Pa"])
    walls, final_mm, iterations = [], [], []
    for repeat in range(repeats + 1):  # the first evaluation warms the caches and is not counted
        values = {"material.E0_Pa": E0 * (1.0 + 0.01 * repeat / max(repeats, 1))}
        start = time.perf_counter()
        history = model.evaluate(values)
        wall = time.perf_counter() - start
        if repeat:
            walls.append(wall)
            final_mm.append(float(history.column("displacement_mm")[-1]))
            iterations.append(int(np.sum(history.column("newton_iterations"))))
    wall = statistics.median(walls)
    return {"build_s": build_s, "compile_s": compile_s, "dofs": model.prepared.dofs, "wall_s": wall,
            "steps_per_s": steps / wall,
            "newton_per_step": statistics.median(iterations) / steps, "final_displacement_mm": final_mm[0],
            "walls_s": walls}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, help="write OUT.txt and OUT.json")
    args = parser.parse_args()
    report = Report()
    say = report.say
    say(f"\nKobayashi's coarse slab (121 nodes, P1), force ramp and hold, {args.steps} steps; median of "
        f"{args.repeats} evaluations after a warm-up")
    say(f"{'variant':<20}{'dofs':>6}{'build s':>9}{'compile s':>11}{'wall s':>8}{'steps/s':>9}{'Newton/step':>13}"
        f"{'final disp. mm':>16}")
    results = {}
    for name, snes in VARIANTS.items():
        try:
            r = results[name] = measure(args.steps, snes, args.repeats)
        except StepFailedError as failure:
            results[name] = {"failed": str(failure)}
            say(f"{name:<20} failed: {str(failure)[:150]}")
            continue
        say(f"{name:<20}{r['dofs']:>6}{r['build_s']:>9.2f}{r['compile_s']:>11.2f}{r['wall_s']:>8.2f}"
            f"{r['steps_per_s']:>9.1f}"
            f"{r['newton_per_step']:>13.2f}{r['final_displacement_mm']:>16.6f}")
    solved = {name: r for name, r in results.items() if "failed" not in r}
    if "newton" not in solved:
        raise SystemExit("interactive.py: the default Newton variant failed")
    best = max(r["steps_per_s"] for r in solved.values())
    rate = results["newton"]["steps_per_s"]
    verdict = "met" if rate >= GOAL_STEPS_PER_S else f"missed by {GOAL_STEPS_PER_S / rate:.2f}x"
    say(f"\ngoal: at least {GOAL_STEPS_PER_S:g} steps per second on one core: {rate:.0f} with the default "
        f"Newton ({verdict}); fastest variant {best:.0f}")
    spread = np.ptp([r["final_displacement_mm"] for r in solved.values()])
    say(f"the variants' final displacements differ by {spread:.2e} mm (each converges to the SNES tolerances)")
    report.write(args.out, results)

if __name__ == "__main__":
    main()
