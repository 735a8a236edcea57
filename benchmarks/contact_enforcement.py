"""Contact enforcement on the main demo's needle: the pure penalty against the augmented Lagrangian (issue 15).

    .venv/bin/python benchmarks/contact_enforcement.py [--depth-mm 2] [--steps 4]
        [--variant NAME:KEY=VALUE,KEY=VALUE ...] [--out DIR]

Each variant is the main demo's node-release scenario (``liverfx/demos/insertion_node_release.toml``: Gokgol's
2 mm needle into animal #1's liver at 3 mm/s) cut to ``--depth-mm`` in ``--steps`` output steps, with ``[solver.contact]`` keys changed
(``penalty:`` keeps the file's; the default variants are the penalty at scale 1000 and 4000 and the augmented
Lagrangian at tolerance 0.01 mm with penalty scale 1000 and 100). Every variant runs in this process, one after
the other, through ``liverfx.model.Model``. For each output step it prints the depth, the force, the largest
penetration, the energy balance error and the Newton iterations; per variant the wall time (form compilation
apart, from ``liverfx.forms.compile_seconds``), the Newton solves that failed and were cut back, and the
multiplier updates. The figures of the last step are compared across variants as ratios to the first one. With
``--out`` the text goes to ``DIR/contact-enforcement-<date>.txt`` and the figures to a JSON beside it.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

import liverfx  # noqa: F401  (the package first: its _compat settles the dolfinx version)
from liverfx.forms import compile_seconds
from liverfx.io import atomic_write_text
from liverfx.model import Model
from liverfx.scenario import Scenario
from liverfx.solve.snes import SolverDivergedError

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "liverfx" / "demos" / "insertion_node_release.toml"  # the penalty's variants: node release
DEFAULT_VARIANTS = ("penalty:", "penalty x4:penalty_scale=4000",
                    "augmented:augmentations=30,penetration_tolerance_mm=0.01",
                    "augmented, penalty / 10:penalty_scale=100,augmentations=30,penetration_tolerance_mm=0.01,"
                    "penalty_smoothing_mm=0.02")


def parse_variant(text: str) -> tuple[str, dict]:
    name, _, keys = text.partition(":")
    changes = {}
    for item in filter(None, keys.split(",")):
        key, _, value = item.partition("=")
        number = float(value)
        changes[f"solver.contact.{key.strip()}"] = int(number) if key.strip() == "augmentations" else number
    return name, changes


def run_variant(name: str, changes: dict, depth_mm: float, steps: int, say) -> dict:
    base = Scenario.from_toml(SCENARIO)
    rate_mm_s = base.loading.value[-1] / base.loading.time_s[-1]
    scenario = base.with_changes({"loading.time_s": [0.0, depth_mm / rate_mm_s], "loading.value": [0.0, depth_mm],
                                  "loading.steps": steps, **changes})
    compiled_before = compile_seconds["total"]
    start = time.perf_counter()
    model = Model(scenario)
    stepper = model.prepared.driver.stepper
    failures = {"count": 0}
    attempt = stepper.attempt

    def counted(t_s, dt_s):
        try:
            return attempt(t_s, dt_s)
        except SolverDivergedError:
            failures["count"] += 1
            raise

    stepper.attempt = counted
    stated = ", ".join(f"{key.split('.')[-1]} = {value:g}" for key, value in changes.items())
    say(f"\n{name}: {stated or 'the file as it is'}")
    say(f"  {'depth mm':>9} {'force N':>9} {'penetration mm':>15} {'balance':>8} {'Newton':>7}")

    def show(row):
        say(f"  {row['depth_mm']:9.3f} {row['force_N']:9.4f} {row['max_penetration_mm']:15.4f} "
            f"{row['energy_balance_rel_error']:8.4f} {row['newton_iterations']:7d}")

    history = model.evaluate(progress=show)
    wall = time.perf_counter() - start
    compiled = compile_seconds["total"] - compiled_before
    rows = history.rows
    say(f"  wall time {wall:.1f} s (form compilation {compiled:.1f} s), failed solves cut back "
        f"{failures['count']}, multiplier updates {stepper.augmentations_done}")
    return {"name": name, "changes": changes, "wall_time_s": wall, "compile_s": compiled,
            "failed_solves": failures["count"], "augmentations": stepper.augmentations_done,
            "final": {key: rows[-1][key] for key in ("depth_mm", "force_N", "max_penetration_mm",
                                                     "energy_balance_rel_error")}}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--depth-mm", type=float, default=2.0)
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--variant", action="append", help="NAME:KEY=VALUE,... of [solver.contact] (repeatable)")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    lines = []

    def say(text=""):
        print(text, flush=True)
        lines.append(text)

    say(f"Contact enforcement on the main demo's needle, {args.depth_mm:g} mm in {args.steps} steps; "
        f"{platform.node()}, {Path('/etc/debian_version').read_text().strip()}, "
        f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results = [run_variant(*parse_variant(v), args.depth_mm, args.steps, say)
               for v in (args.variant or DEFAULT_VARIANTS)]
    first = results[0]["final"]
    say("\nlast step relative to the first variant:")
    for r in results:
        f = r["final"]
        say(f"  {r['name']:28s} force x{f['force_N'] / first['force_N']:.3f}   penetration "
            f"{f['max_penetration_mm']:.4f} mm   wall time x{r['wall_time_s'] / results[0]['wall_time_s']:.1f}")
    if args.out is not None:
        stamp = datetime.date.today().isoformat()
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out / f"contact-enforcement-{stamp}.txt", "\n".join(lines) + "\n")
        atomic_write_text(args.out / f"contact-enforcement-{stamp}.json", json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
