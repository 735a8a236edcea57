"""The axisymmetric insertion in its numerical parameters (issue 15): the contact tolerance and the mesh.

    .venv/bin/python benchmarks/axisymmetric_convergence.py [--needles-mm 2 4] [--depth-mm 20]
        [--contact augmented|cutting|held|cohesive] [--steps N] [--tolerance-mm 0.01] [--penalty-scale 4000] [--penalty-length-mm 0.5]
        [--refine-sizes-mm 0.5 0.25 0.125] [--tip-radius-mm 0] [--out benchmarks/results/axisymmetric-convergence-DATE]

For each needle, the main demo's scenario (``liverfx/demos/insertion.toml`` for ``cohesive``, its node-release
twin ``insertion_node_release.toml`` for the others, through the demo's own ``demo_scenario``: animal #1's liver at 3 mm/s, Gokgol's tip angle and Table 2 toughness for the diameter, r0 from
the channel-energy rule, cut to ``--depth-mm`` at the file's 0.5 mm per output step), run through
``liverfx.model.Model`` with one of two contacts:

- ``augmented``: the contact enforced by the augmented Lagrangian to ``--tolerance-mm``, the crack by the energy
  rule alone;
- ``cutting``: the held tissue pushed along the path (``push_held_tissue``) and cut by the tip when its push
  reaches J pi d (``[fracture] tip_cuts``), the penalty ``--penalty-scale`` x the shear modulus over the fixed
  length ``--penalty-length-mm`` (``penalty_length_mm``), the same on every mesh;
- ``held``: the same contact with the held tissue pushed along the path, the crack by the energy rule alone;
- ``cohesive``: the path held by the cohesive law the needle wedges open (the demo's default: ``[fracture]
  model = "cohesive"``), the penalty ``contact_stiffness_ratio`` x the law's initial stiffness (x 4 for the
  tighter contact, whose smoothing, ``contact_smoothing_ratio`` x its penetration at the law's strength, is then a
  quarter as long);

as:

- ``base``: the first of ``--refine-sizes-mm`` along the needle path;
- ``tolerance / 4`` (augmented) or ``penalty x 4`` (cutting, held): the same with the contact 4 times tighter;
- ``mesh h``: every further refine size (the far field as in the file).

Each variant prints how it ended (the depth it reached and why it stopped, when it did not reach the final one),
the peak force (up to the first rupture), the puncture depth (the first release), the force averaged over depth
after the puncture, the crack length, the largest penetration, the energy the releases freed over their cost
(J x the area they cut: below 1 the crack took less energy than its toughness asks, above 1 a release freed more
than it cost), the Newton iterations and the wall time. The table
then gives each figure's change with the tolerance tightened 4x and between the two finest meshes, beside the
issue's goal of less than 5 %. ``--out STEM`` keeps STEM.txt and STEM.json. Every variant runs in this process,
one after the other; run it alone on the machine for the wall times.
"""

from __future__ import annotations

import argparse
import math
import time
import traceback
from pathlib import Path

from _report import Report

import liverfx  # noqa: F401  (the package first: its _compat settles the dolfinx version)
from liverfx.demos.insertion import (NODE_RELEASE_SCENARIO, SCENARIO, demo_scenario, first_release_index,
                                     freed_over_cost, mean_force_after_puncture_N, parse_arguments, peak_row)
from liverfx.fracture import J_M2_TO_N_MM
from liverfx.papers import GOKGOL_TIP_ANGLE_DEG
from liverfx.model import Model
from liverfx.scenario import Scenario

GOAL_RELATIVE_CHANGE = 0.05
FIGURES = ("peak_force_N", "puncture_depth_mm", "mean_force_after_puncture_N")


def cohesive_scenario_for(needle_mm: float, depth_mm: float, stiffness_ratio: float, refine_size_mm: float,
                          steps: int | None = None) -> Scenario:
    """The demo's scenario (the cohesive crack) for the needle, on the path refined to ``refine_size_mm``, the
    contact penalty ``stiffness_ratio`` x the cohesive law's initial stiffness."""
    toml = Scenario.from_toml(SCENARIO)
    steps = steps or max(1, int(round(depth_mm / (toml.loading.value[-1] / toml.loading.steps))))
    base = demo_scenario(parse_arguments(["--scenario", str(SCENARIO), "--depth-mm", repr(depth_mm),
                                          "--steps", str(steps)]), needle_mm)
    return base.with_changes({"geometry.refine_size_mm": refine_size_mm,
                              "fracture.contact_stiffness_ratio": stiffness_ratio})


def scenario_for(needle_mm: float, depth_mm: float, tolerance_mm: float, penalty_scale: float,
                 refine_size_mm: float, tip_radius_mm: float, penalty_length_mm: float | None = None,
                 tip_cuts: bool = True) -> Scenario:
    """The study's scenario: the augmented contact to ``tolerance_mm``, or with ``penalty_length_mm`` the held
    tissue pushed along the path (``tolerance_mm`` unused), cut by the tip at J pi d with ``tip_cuts``."""
    toml = Scenario.from_toml(NODE_RELEASE_SCENARIO)
    steps = max(1, int(round(depth_mm / (toml.loading.value[-1] / toml.loading.steps))))  # the file's mm per step
    # the demo's own scenario for the needle: Gokgol's tip angle and Table 2's J for the diameter, r0 from the
    # channel-energy rule for that J, the path refined to 2 mm past the depth
    # the cutting tip as the demo's --tip-cuts sets it (its penalty length then replaced by the study's)
    cuts = ["--tip-cuts"] if penalty_length_mm is not None and tip_cuts else []
    base = demo_scenario(parse_arguments(["--scenario", str(NODE_RELEASE_SCENARIO), "--depth-mm", repr(depth_mm),
                                          "--steps", str(steps), *cuts]), needle_mm)
    changes = {
        "tool.tip_radius_mm": tip_radius_mm,
        "geometry.refine_size_mm": refine_size_mm,
        "solver.contact.penalty_scale": penalty_scale}
    if penalty_length_mm is None:
        changes.update({"solver.contact.augmentations": 30, "solver.contact.penetration_tolerance_mm": tolerance_mm})
    else:
        changes.update({"solver.contact.push_held_tissue": True, "solver.contact.penalty_length_mm": penalty_length_mm})
    return base.with_changes(changes)


def run_variant(name: str, scenario: Scenario, say) -> dict:
    rows = []
    start = time.perf_counter()
    status, error = "completed", None
    try:
        model = Model(scenario)
        dofs = model.prepared.dofs
        model.evaluate(progress=rows.append)
    except Exception as failure:  # a failed step: the rows before it are the variant's result
        status, error = "failed", f"{type(failure).__name__}: {failure}"
        dofs = locals().get("dofs")
        if not rows:
            traceback.print_exc()
    wall = time.perf_counter() - start
    first = first_release_index(rows) if rows else None
    result = {
        "name": name, "status": status, "error": error, "dofs": dofs, "wall_time_s": wall,
        "reached_depth_mm": rows[-1]["depth_mm"] if rows else 0.0,
        "peak_force_N": peak_row(rows)["force_N"] if rows else None,
        "puncture_depth_mm": rows[first]["depth_mm"] if first is not None else None,
        "mean_force_after_puncture_N": mean_force_after_puncture_N(rows) if rows else None,
        "crack_length_mm": rows[-1]["crack_length_mm"] if rows else None,
        "max_penetration_mm": max((r["max_penetration_mm"] for r in rows), default=None),
        "freed_over_cost": freed_over_cost(rows) if rows else None,
        "newton_iterations": sum(r["newton_iterations"] for r in rows)}
    f = scenario.fracture
    if f.model == "cohesive":  # what the damage dissipated over J x the area opened (above 1: the process zone's)
        opened_mm2 = math.pi * scenario.tool.diameter_mm * (rows[-1]["crack_length_mm"] if rows else 0.0)
        result["freed_over_cost"] = (rows[-1]["fracture_energy_Nmm"] / (f.toughness_J_m2 * J_M2_TO_N_MM * opened_mm2)
                                     if opened_mm2 > 0 else None)
    say(f"  {name:16s} {status:9s} to {result['reached_depth_mm']:6.2f} mm  dofs {dofs}  peak "
        f"{_cell(result['peak_force_N'], '.4f')} N  puncture {_cell(result['puncture_depth_mm'], '.2f')} mm  after "
        f"{_cell(result['mean_force_after_puncture_N'], '.4f')} N  crack {_cell(result['crack_length_mm'], '.2f')} mm"
        f"  penetration {_cell(result['max_penetration_mm'], '.4f')} mm  freed/cost "
        f"{_cell(result['freed_over_cost'], '.3f')}  {result['newton_iterations']} Newton its"
        f"  {wall:.0f} s")
    if error:
        say(f"    stopped: {error}")
    return result


def _cell(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def change(a: dict, b: dict, key: str) -> float | None:
    """The relative change of ``key`` from variant ``a`` to ``b``: None when either lacks it or stopped before
    the final depth (a peak up to where a run stopped is not the run's peak)."""
    if a["status"] != "completed" or b["status"] != "completed":
        return None
    if a[key] is None or b[key] is None or a[key] == 0:
        return None
    return b[key] / a[key] - 1.0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--needles-mm", type=float, nargs="+", default=[2.0, 4.0])
    parser.add_argument("--depth-mm", type=float, default=20.0)
    parser.add_argument("--contact", choices=("augmented", "cutting", "held", "cohesive"), default="augmented")
    parser.add_argument("--steps", type=int, default=None,
                        help="cohesive: output steps over the depth (default: the file's 0.5 mm per step)")
    parser.add_argument("--stiffness-ratio", type=float, default=10.0,
                        help="cohesive: the contact penalty over the cohesive law's initial stiffness")
    parser.add_argument("--tolerance-mm", type=float, default=0.01)
    parser.add_argument("--penalty-scale", type=float, default=None,
                        help="default: 4000 (augmented), 1000 (cutting and held, the demo's)")
    parser.add_argument("--penalty-length-mm", type=float, default=0.5, help="cutting, held: the penalty's length")
    parser.add_argument("--refine-sizes-mm", type=float, nargs="+", default=[0.5, 0.25, 0.125])
    parser.add_argument("--tip-radius-mm", type=float, default=0.0)
    parser.add_argument("--out", type=Path, help="STEM: keeps STEM.txt and STEM.json")
    args = parser.parse_args(argv)
    for needle in args.needles_mm:
        if needle not in GOKGOL_TIP_ANGLE_DEG:
            parser.error(f"--needles-mm: {needle:g} is not one of Gokgol's needles {sorted(GOKGOL_TIP_ANGLE_DEG)}")
    cutting = args.contact in ("cutting", "held")  # a fixed penalty over penalty_length_mm, the held tissue pushed
    if args.penalty_scale is None:
        args.penalty_scale = 1000.0 if cutting else 4000.0
    report = Report()
    say = report.say
    if args.contact == "cohesive":
        say(f"crack: the cohesive path (critical opening {Scenario.from_toml(SCENARIO).fracture.critical_opening_mm:g} "
            f"mm), contact penalty {args.stiffness_ratio:g} x the cohesive law's initial stiffness (x 4 for the "
            f"tighter contact, its smoothing then a quarter as long); depth "
            f"{args.depth_mm:g} mm, " + (f"{args.steps} steps" if args.steps else "the file's 0.5 mm per step"))
    elif args.contact == "held":
        say(f"contact: the held tissue pushed along the path (push_held_tissue), the crack by the energy rule, "
            f"penalty scale {args.penalty_scale:g} x shear modulus / {args.penalty_length_mm:g} mm on every mesh; "
            f"tip radius {args.tip_radius_mm:g} mm; depth {args.depth_mm:g} mm")
    elif cutting:
        say(f"contact: the tip cuts the held front at J pi d (push_held_tissue, tip_cuts), penalty scale "
            f"{args.penalty_scale:g} x shear modulus / {args.penalty_length_mm:g} mm on every mesh; "
            f"tip radius {args.tip_radius_mm:g} mm; depth {args.depth_mm:g} mm")
    else:
        say(f"contact: augmented Lagrangian, penalty scale {args.penalty_scale:g}, tolerance {args.tolerance_mm:g} "
            f"mm; tip radius {args.tip_radius_mm:g} mm; depth {args.depth_mm:g} mm")
    figures = {"arguments": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
               "needles": {}}
    for needle in args.needles_mm:
        probe = scenario_for(needle, args.depth_mm, args.tolerance_mm, args.penalty_scale, args.refine_sizes_mm[0],
                             args.tip_radius_mm)
        say(f"\nneedle {needle:g} mm (tip {probe.tool.tip_angle_deg:g} deg, J {probe.fracture.toughness_J_m2:g} J/m^2)")

        def variant(name, refine_mm, tighter=1.0):
            if args.contact == "cohesive":
                return run_variant(name, cohesive_scenario_for(needle, args.depth_mm, args.stiffness_ratio * tighter,
                                                               refine_mm, args.steps), say)
            return run_variant(name, scenario_for(
                needle, args.depth_mm, args.tolerance_mm / tighter, args.penalty_scale * (tighter if cutting else 1.0),
                refine_mm, args.tip_radius_mm, args.penalty_length_mm if cutting else None,
                tip_cuts=args.contact == "cutting"), say)

        coarse = args.refine_sizes_mm[0]
        tight_name = "penalty x 4" if cutting or args.contact == "cohesive" else "tolerance / 4"
        base = variant("base", coarse)
        tight = variant(tight_name, coarse, tighter=4.0)
        meshes = [base] + [variant(f"mesh h {h:g}", h) for h in args.refine_sizes_mm[1:]]
        comparisons = {tight_name: (base, tight)}
        if len(meshes) >= 2:
            comparisons[f"mesh {args.refine_sizes_mm[-2]:g} -> {args.refine_sizes_mm[-1]:g}"] = tuple(meshes[-2:])
        say(f"  {'change':24s}" + "".join(f"{key:>30s}" for key in FIGURES))
        table = {}
        for label, (a, b) in comparisons.items():
            changes = {key: change(a, b, key) for key in FIGURES}
            table[label] = changes
            stopped = [v["name"] for v in (a, b) if v["status"] != "completed"]
            say(f"  {label:24s}" + "".join(
                f"{'-' if c is None else f'{100 * c:+.1f} %':>22s}"
                f"{'' if c is None else (' met' if abs(c) < GOAL_RELATIVE_CHANGE else ' MISSED'):>8s}"
                for c in changes.values())
                + (f"   (not compared: {', '.join(stopped)} stopped early)" if stopped else ""))
        complete = all(v["status"] == "completed" for v in [base, tight, *meshes[1:]])
        say(f"  every variant reached {args.depth_mm:g} mm: {'yes' if complete else 'NO'}; goal: each change "
            f"under {100 * GOAL_RELATIVE_CHANGE:g} %")
        figures["needles"][f"{needle:g}"] = {"variants": [base, tight, *meshes[1:]], "changes": table,
                                             "complete": complete}
    report.write(args.out, figures, dated_name="axisymmetric-convergence")


if __name__ == "__main__":
    main()
