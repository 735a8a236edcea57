"""Gokgol's toughness method on the simulation's own double insertion (issue 15): does it give back the J it was given?

    .venv/bin/python benchmarks/double_insertion.py [--needles-mm 2 4] [--depth-mm 20] [--height-mm 30] [--hold-s 0]
        [--node-release [--push-held-tissue] [--tip-cuts [--penalty-length-mm 0.5]]] [--elastic]
        [--out benchmarks/results/double-insertion-DATE]

For each needle, the main demo's scenario (through the demo's own ``demo_scenario``: animal #1's liver, Gokgol's tip
angle and Table 2 toughness for the diameter, r0 from the channel-energy rule, the path held by the cohesive law)
driven 0 -> ``--depth-mm`` -> 0 -> ``--depth-mm`` at 3 mm/s in a block ``--height-mm`` high (the file's 30 mm),
optionally held ``--hold-s`` at the top of each insertion, at the demo's 0.5 mm per output step. ``--node-release``
takes the demo's ``--node-release`` file (Gokgol's own rule); with it ``--push-held-tissue`` sets
``[solver.contact] push_held_tissue``, and ``--tip-cuts`` that and ``[fracture] tip_cuts`` (the tip cuts the held
front at J pi d), with the penalty over ``--penalty-length-mm`` (``penalty_length_mm``). ``--elastic`` takes
the tissue without its Prony series (``[material] viscous = false``): the ledger's rest of the internal work is then
stored energy alone, with no viscous dissipation in it, and what it holds beyond the stored energies is the
ledger's integration error. The crack opened (and the
cohesive damage) or released in the first insertion stays so through the retraction, and the second insertion goes
through it.

The first and second insertions (the rows up to the first top, and from the bottom of the retraction on) go to
``liverfx.analysis.toughness.double_insertion_toughness``:

- once as Gokgol would, finding the rupture as the peak before the first drop larger than 10 x the record's noise
  (a cutting tip's sawtooth is its own noise, and then no drop is large enough: the report says so);
- with the stage the simulation knows, from the peak before its first release to the end of the first insertion,
  and the crack area the simulation reports: pi d times the crack it cut over the stage;
- with that stage and Gokgol's area, pi d times the needle's travel, which assumes the crack grows with the tip;
- from the bottom of the first drop (``stage_start="drop_bottom"``) with the crack cut from there, and with
  Gokgol's area from there;
- over the whole strokes, from rest to the top, with the whole crack: the wedge the tip holds open is in both
  insertions at the top and in neither at rest, so it cancels; what the Prony arms dissipate in the first
  insertion's deformation before the rupture, which the second does not repeat, does not.

Beside them the toughness the simulation dissipated: the energy its releases freed (which its energy ledger
books as fracture), or what the cohesive damage dissipated over the stage, over the area they cut (a cohesive
path's process zone, softened but not yet opened, dissipates too: above J). A release rule that frees less than J
per area (the cutting tip's force rule does) dissipates less than the J it was given, and an energy method measures
what was dissipated.

The issue's goal: the estimate with the simulated area within 10 % of the J given, for the 2 and 4 mm needles.
It is checked from the bottom of the first drop: the method's premise is that both insertions change their strain
energy alike over the stage, and from the peak it cannot hold after an unstable rupture, whose run the energy
stored before the peak pays for (``docs/theory.md`` section 7). From the bottom it holds where the run leaves the
tip in an open crack, as in the second insertion. Beside them, how far the first rupture runs the crack ahead of
the tip: the crack length it adds, in the reference configuration (before it the front is the tissue the tip
pushes). ``--out STEM`` keeps STEM.txt and STEM.json. Run it alone on the machine for the wall times.
"""

from __future__ import annotations

import argparse
import time
import traceback
from pathlib import Path

from _report import Report
from mpi4py import MPI

import liverfx  # noqa: F401  (the package first: its _compat settles the dolfinx version)
import dolfinx.fem
from liverfx.analysis.toughness import double_insertion_toughness
from liverfx.demos.insertion import demo_scenario, parse_arguments, peak_row, rupture_events
from liverfx.forms import compile_form
from liverfx.fracture import J_M2_TO_N_MM
from liverfx.model import Model
from liverfx.papers import GOKGOL_TIP_ANGLE_DEG
from liverfx.scenario import Scenario

GOAL_RELATIVE_ERROR = 0.10
#: the energy ledger's columns kept with each row (the rows' own names), and the stored energies beside them
#: (:class:`StoredEnergies`)
LEDGER_COLUMNS = ("tool_work_Nmm", "internal_work_Nmm", "friction_work_Nmm", "penalty_energy_Nmm",
                  "fracture_energy_Nmm", "equilibrium_energy_Nmm", "face_stored_energy_Nmm")


class StoredEnergies:
    """At a row, the whole body's stored energies that the ledger's internal work holds beside the damage: the
    bulk's equilibrium branch (the law's strain energy; with a Prony series alpha_inf times its base law's, whose
    stress alpha_inf S0 is that energy's derivative) and the cohesive face's elastic energy. What the internal work
    holds beyond them and the damage is the Prony arms' work (their stored energy and their dissipation), with the
    ledger's integration error: its trapezoids, and the face's work booked along the update loop's solves."""

    def __init__(self, model):
        self.model, self._form = model, None

    def __call__(self) -> dict:
        insertion = self.model.prepared.driver.insertion
        problem = insertion.problem
        if self._form is None:
            law = problem.law
            # alpha_inf from the arms' symbols, as the Prony state takes them: the law's Constants once it has them
            base, share = (law.base, 1.0 - sum(alpha for alpha, _ in law.arm_symbols(problem.H))) \
                if hasattr(law, "arm_symbols") else (law, 1.0)
            self._form = compile_form(share * base.strain_energy(problem.H) * problem.kinematics.weight * problem.dx,
                                      label="equilibrium_energy")
        bulk = problem.mesh.comm.allreduce(dolfinx.fem.assemble_scalar(self._form), op=MPI.SUM)
        face = insertion.cohesive.stored_energy_Nmm() if insertion.cohesive is not None else 0.0
        return {"equilibrium_energy_Nmm": insertion.ledger.symmetry_factor * bulk, "face_stored_energy_Nmm": face}


def double_insertion_scenario(needle_mm: float, depth_mm: float, hold_s: float,
                              push_held_tissue: bool = False, penalty_length_mm: float | None = None,
                              node_release: bool = False, height_mm: float | None = None,
                              elastic: bool = False) -> Scenario:
    """The double insertion, the path held by the cohesive law or with ``node_release`` released node by node;
    with ``penalty_length_mm`` the tip cuts the held front (and pushes it); ``height_mm`` the block's height (the
    demo's if None); ``elastic``: the tissue without its Prony series (no viscous dissipation)."""
    cuts = penalty_length_mm is not None
    if not node_release and (cuts or push_held_tissue):
        raise ValueError("double insertion: the cohesive path has no held line to push or cut: add --node-release")
    # the cutting tip as the demo's --tip-cuts sets it, its penalty length the study's
    base = demo_scenario(parse_arguments(["--tip-cuts"] if cuts else ["--node-release"] if node_release else []),
                         needle_mm)
    if node_release:
        changes = {"solver.contact.push_held_tissue": push_held_tissue or cuts}
        if cuts:
            changes["solver.contact.penalty_length_mm"] = penalty_length_mm
        base = base.with_changes(changes)
    if height_mm is not None:
        base = base.with_changes({"geometry.height_mm": height_mm})
    if elastic:
        base = base.with_changes({"material.viscous": False, "material.prony": None})
    if depth_mm + 4.0 > base.geometry.height_mm:  # the refined path 2 mm past the top, 2 mm above the base
        raise ValueError(f"double insertion: --depth-mm {depth_mm:g} needs a block at least 4 mm higher, "
                         f"--height-mm is {base.geometry.height_mm:g}")
    rate_mm_s = base.loading.value[-1] / base.loading.time_s[-1]
    step_mm = base.loading.value[-1] / base.loading.steps
    travel_s = depth_mm / rate_mm_s
    times, values = [0.0, travel_s], [0.0, depth_mm]
    for target in (0.0, depth_mm):
        if hold_s > 0:
            times.append(times[-1] + hold_s)
            values.append(values[-1])
        times.append(times[-1] + travel_s)
        values.append(target)
    steps = int(round(times[-1] / (step_mm / rate_mm_s)))  # the demo's 0.5 mm per output step, holds included
    return base.with_changes({"loading.time_s": times, "loading.value": values, "loading.steps": steps,
                              "geometry.refine_depth_mm": depth_mm + 2.0})


def split_insertions(rows: list[dict], depth_mm: float) -> tuple[list[dict], list[dict]]:
    """The first insertion (up to its first arrival at the top) and the second (from the bottom of the
    retraction on, up to the top again)."""
    # the first top is the last row before the depth falls (a release in the last step ends its row a little
    # before the top: the release path's time)
    top = next((i for i in range(len(rows) - 1) if rows[i + 1]["depth_mm"] < rows[i]["depth_mm"]), len(rows) - 1)
    if rows[top]["depth_mm"] < depth_mm - 0.01:
        raise ValueError(f"double insertion: the first insertion turned at {rows[top]['depth_mm']:g} mm, "
                         f"not at {depth_mm:g}")
    bottom = min(range(top, len(rows)), key=lambda i: rows[i]["depth_mm"])
    return rows[:top + 1], rows[bottom:]


def record(rows: list[dict]) -> dict:
    return {"displacement_mm": [r["depth_mm"] for r in rows], "force_N": [r["force_N"] for r in rows]}


def analyse(needle_mm: float, scenario: Scenario, crack, rows: list[dict], depth_mm: float) -> dict:
    """The toughness estimates of one double insertion beside the energy the simulation's releases dissipated;
    ``crack`` is the run's CrackPath or CohesiveWall (its area per mm and its starting length)."""
    first, second = split_insertions(rows, depth_mm)
    given = scenario.fracture.toughness_J_m2
    ruptures = rupture_events(first, crack.start_length_mm)
    if not ruptures:
        raise ValueError("double insertion: the first insertion released no node")
    # the penetration stage as the simulation knows it: from the peak before its first release (the demo's peak)
    start_mm = peak_row(first)["depth_mm"]
    cut_mm = first[-1]["crack_length_mm"] - ruptures[0]["crack_before_mm"]
    area_mm2 = cut_mm * crack.area_per_length_mm
    try:  # Gokgol's own rule: the peak before the first drop larger than 10 x the record's noise
        found = double_insertion_toughness(record(first), record(second), diameter_mm=needle_mm)
        gokgol_rule = {"found": True, "rupture_mm": found.value("rupture_displacement_mm"),
                       "J_J_m2": found.value("toughness_J_m2"), "drop_threshold_N": found.value("drop_threshold_N")}
    except ValueError as refusal:
        gokgol_rule = {"found": False, "reason": str(refusal)}
    simulated = double_insertion_toughness(record(first), record(second), diameter_mm=needle_mm,
                                           rupture_displacement_mm=start_mm, crack_area_mm2=area_mm2)
    travel = double_insertion_toughness(record(first), record(second), diameter_mm=needle_mm,
                                        rupture_displacement_mm=start_mm)
    # what the releases freed is what the fracture took out of the model's energy (the ledger books it); the cost
    # J x area is what the release rules compare it with
    peak = next(i for i, r in enumerate(first) if r["depth_mm"] == start_mm)
    cohesive = scenario.fracture.model == "cohesive"
    # the fracture's column of the ledger: what the cohesive damage dissipated, or what the releases freed
    ledger = "fracture_energy_Nmm" if cohesive else "release_energy_Nmm"
    freed_N_mm = first[-1][ledger] - first[peak if cohesive else 0][ledger]  # the damage's over the stage
    dissipated = freed_N_mm / area_mm2 / J_M2_TO_N_MM
    result = {
        "needle_mm": needle_mm, "given_J_m2": given, "rupture_mm": start_mm,
        "rupture_force_N": simulated.value("rupture_force_N"),
        "gokgol_rule": gokgol_rule,
        "fracture_work_N_mm": simulated.value("fracture_work_N_mm"),
        "crack_cut_over_stage_mm": cut_mm,
        "freed_by_releases_N_mm": freed_N_mm,
        "cost_of_releases_N_mm": first[-1]["fracture_energy_Nmm"] - first[0]["fracture_energy_Nmm"],
        "dissipated_J_m2": dissipated,
        "J_with_simulated_area_J_m2": simulated.value("toughness_J_m2"),
        "simulated_area_mm2": area_mm2,
        "J_with_gokgol_area_J_m2": travel.value("toughness_J_m2"),
        "gokgol_area_mm2": travel.value("crack_area_mm2"),
        "first_rupture_run_ahead_mm": ruptures[0]["crack_after_mm"] - ruptures[0]["crack_before_mm"],
        "second_insertion_released_nodes": second[-1]["released_nodes"] - second[0]["released_nodes"]}
    # the stage from the bottom of the first drop (Gokgol's drop rule), where the first run has spent what the
    # dimple stored and the tip sits in an open crack as in the second insertion, with the crack cut from there:
    # the method's premise holds over it
    result["error_after_run"] = None
    try:
        bottom = double_insertion_toughness(record(first), record(second), diameter_mm=needle_mm,
                                            stage_start="drop_bottom")
    except ValueError as refusal:  # no drop found, or the drop ends at the top
        result["after_run_refusal"] = str(refusal)
    else:
        after = min(range(len(first)), key=lambda i: abs(first[i]["depth_mm"] - bottom.value("stage_start_mm")))
        cut_after_mm = first[-1]["crack_length_mm"] - first[after]["crack_length_mm"]
        result.update({"after_run_mm": first[after]["depth_mm"], "crack_cut_after_run_mm": cut_after_mm,
                       "J_after_run_gokgol_area_J_m2": bottom.value("toughness_J_m2")})
        # the ledger over the same stage, the first insertion's change less the second's: which energy the force
        # difference holds beside the damage
        start_second = min(range(len(second)), key=lambda i: abs(second[i]["depth_mm"] - first[after]["depth_mm"]))
        result["ledger_difference_after_run_Nmm"] = {
            key: (first[-1][key] - first[after][key]) - (second[-1][key] - second[start_second][key])
            for key in LEDGER_COLUMNS}
        if cut_after_mm > 0:
            after_run = double_insertion_toughness(record(first), record(second), diameter_mm=needle_mm,
                                                   stage_start="drop_bottom",
                                                   crack_area_mm2=cut_after_mm * crack.area_per_length_mm)
            result.update({"J_after_run_J_m2": after_run.value("toughness_J_m2"),
                           "fracture_work_after_run_N_mm": after_run.value("fracture_work_N_mm"),
                           "dissipated_after_run_J_m2": (first[-1][ledger] - first[after][ledger])
                           / (cut_after_mm * crack.area_per_length_mm) / J_M2_TO_N_MM})
            result["error_after_run"] = result["J_after_run_J_m2"] / given - 1.0
    # over the whole strokes: both insertions start at rest and end at the top in about the same crack, so the
    # energy the tip holds open there cancels, while the Prony arms' dissipation in the first insertion's
    # deformation before the rupture stays in (the first record starts at rest, depth 0, force 0). The area is
    # the crack the first cut less what the second cuts further: its work pays for that.
    from_rest = {"displacement_mm": [0.0] + record(first)["displacement_mm"],
                 "force_N": [0.0] + record(first)["force_N"]}
    whole_mm = (first[-1]["crack_length_mm"] - crack.start_length_mm) - (second[-1]["crack_length_mm"]
                                                                         - second[0]["crack_length_mm"])
    whole = double_insertion_toughness(from_rest, record(second), diameter_mm=needle_mm, rupture_displacement_mm=0.0,
                                       crack_area_mm2=whole_mm * crack.area_per_length_mm)
    result.update({"whole_stroke_work_N_mm": whole.value("fracture_work_N_mm"), "whole_crack_mm": whole_mm,
                   "J_whole_stroke_J_m2": whole.value("toughness_J_m2"),
                   "error_whole_stroke": whole.value("toughness_J_m2") / given - 1.0})
    result["error_with_simulated_area"] = result["J_with_simulated_area_J_m2"] / given - 1.0
    result["error_with_gokgol_area"] = result["J_with_gokgol_area_J_m2"] / given - 1.0
    result["simulated_area_against_dissipated"] = result["J_with_simulated_area_J_m2"] / dissipated - 1.0
    return result


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--needles-mm", type=float, nargs="+", default=[2.0, 4.0])
    parser.add_argument("--depth-mm", type=float, default=20.0)
    parser.add_argument("--height-mm", type=float, default=None,
                        help="the block's height (the demo's 30 mm when not given); at least --depth-mm + 4")
    parser.add_argument("--hold-s", type=float, default=0.0, help="hold at the top of each insertion (s)")
    parser.add_argument("--push-held-tissue", action="store_true",
                        help="[solver.contact] push_held_tissue = true: the tip pushes held tissue along the path")
    parser.add_argument("--tip-cuts", action="store_true",
                        help="[fracture] tip_cuts = true (and push_held_tissue): the tip cuts the held front at J pi d")
    parser.add_argument("--penalty-length-mm", type=float, default=0.5,
                        help="with --tip-cuts: [solver.contact] penalty_length_mm")
    parser.add_argument("--node-release", action="store_true",
                        help="the demo's --node-release: the axis released node by node (Gokgol's rule)")
    parser.add_argument("--elastic", action="store_true",
                        help="the tissue without its Prony series: what the viscous dissipation adds to the work")
    parser.add_argument("--out", type=Path, help="STEM: keeps STEM.txt and STEM.json")
    args = parser.parse_args(argv)
    if not args.node_release and (args.tip_cuts or args.push_held_tissue):
        parser.error("--tip-cuts and --push-held-tissue act on the held line of --node-release: add it")
    for needle in args.needles_mm:
        if needle not in GOKGOL_TIP_ANGLE_DEG:
            parser.error(f"--needles-mm: {needle:g} is not one of Gokgol's needles {sorted(GOKGOL_TIP_ANGLE_DEG)}")
    if not args.depth_mm > 0 or args.hold_s < 0:
        parser.error("--depth-mm must be positive and --hold-s at least 0")
    world = MPI.COMM_WORLD
    report = Report(ranks=world.size) if world.rank == 0 else None  # one process prints and writes
    say = report.say if report is not None else (lambda text="": None)
    try:
        scenarios = {needle: double_insertion_scenario(needle, args.depth_mm, args.hold_s, args.push_held_tissue,
                                                       args.penalty_length_mm if args.tip_cuts else None,
                                                       args.node_release, args.height_mm, args.elastic)
                     for needle in args.needles_mm}
    except ValueError as refusal:
        parser.error(str(refusal))
    loading = scenarios[args.needles_mm[0]].loading
    rate_mm_s = loading.value[1] / loading.time_s[1]
    say(f"double insertion 0 -> {args.depth_mm:g} -> 0 -> {args.depth_mm:g} mm at {rate_mm_s:g} mm/s, hold "
        f"{args.hold_s:g} s, held tissue pushed along the path: "
        f"{'yes' if args.push_held_tissue or args.tip_cuts else 'no'}, the tip cuts it: "
        f"{f'yes (penalty length {args.penalty_length_mm:g} mm)' if args.tip_cuts else 'no'}"
        + (f"; block {scenarios[args.needles_mm[0]].geometry.height_mm:g} mm high; the path "
           + ("released node by node" if args.node_release else "held by the cohesive law"))
        + ("; the tissue elastic (no Prony series)" if args.elastic else ""))
    figures = {"arguments": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
               "needles": {}}
    for needle, scenario in scenarios.items():
        rows, start = [], time.perf_counter()
        try:
            model = Model(scenario)
            stored = StoredEnergies(model)
            model.evaluate(progress=lambda row: rows.append({**row, **stored()}))
            insertion = model.prepared.driver.insertion
            result = analyse(needle, scenario, insertion.crack_path, rows, args.depth_mm)
            result["status"] = "completed"
        except Exception as failure:  # a failed step or a record without a rupture: say so, keep the others
            traceback.print_exc()
            result = {"needle_mm": needle, "status": "failed", "error": f"{type(failure).__name__}: {failure}",
                      "reached_time_s": rows[-1]["time_s"] if rows else 0.0}
        result["wall_time_s"] = time.perf_counter() - start
        result["rows"] = [{k: r[k] for k in ("time_s", "depth_mm", "force_N", "crack_length_mm", "released_nodes",
                                             "release_energy_Nmm", *LEDGER_COLUMNS)} for r in rows]
        figures["needles"][f"{needle:g}"] = result
        if result["status"] != "completed":
            say(f"needle {needle:g} mm: failed at t = {result['reached_time_s']:.3f} s: {result['error']}")
            continue

        def percent(error):
            return f"{100 * error:+.1f} %"

        after_run = result["error_after_run"]
        met = after_run is not None and abs(after_run) < GOAL_RELATIVE_ERROR
        simulated = result["J_with_simulated_area_J_m2"]
        rule = result["gokgol_rule"]
        say(f"needle {needle:g} mm: J given {result['given_J_m2']:g} J/m^2; first release after the peak at "
            f"{result['rupture_mm']:.2f} mm ({result['rupture_force_N']:.4f} N); Gokgol's drop rule: "
            + (f"rupture at {rule['rupture_mm']:.2f} mm, J = {rule['J_J_m2']:.2f} J/m^2" if rule["found"]
               else rule["reason"]))
        freed = ("the cohesive damage dissipated over the stage" if scenario.fracture.model == "cohesive"
                 else "the releases freed")
        say(f"  {freed} {result['freed_by_releases_N_mm']:.4f} N mm for the "
            f"{result['simulated_area_mm2']:.1f} mm^2 they cut (J x area "
            f"{scenario.fracture.toughness_J_m2 * J_M2_TO_N_MM * result['simulated_area_mm2']:.4f} N mm): "
            f"{result['dissipated_J_m2']:.2f} J/m^2 dissipated, "
            f"{result['dissipated_J_m2'] / result['given_J_m2']:.2f} of the J given")
        say(f"  over the stage from the peak, work {result['fracture_work_N_mm']:.4f} N mm; with the simulation's "
            f"crack area ({result['crack_cut_over_stage_mm']:.2f} mm cut): J = {simulated:.2f} J/m^2 "
            f"({percent(result['error_with_simulated_area'])} of the J given; "
            f"{percent(result['simulated_area_against_dissipated'])} of the J dissipated)")
        goal = f"goal within {100 * GOAL_RELATIVE_ERROR:g} %: {'met' if met else 'MISSED'}"
        if "after_run_refusal" in result:
            say(f"  from the bottom of the first drop: {result['after_run_refusal']}; {goal}")
        elif after_run is None:
            say(f"  from the bottom of the first drop at {result['after_run_mm']:.2f} mm the crack grows no more "
                f"before the top: no stage where the method's premise holds (a deeper insertion: --depth-mm, "
                f"--height-mm); {goal}")
        else:
            say(f"  from the bottom of the first drop at {result['after_run_mm']:.2f} mm (the first run over), "
                f"work {result['fracture_work_after_run_N_mm']:.4f} N mm "
                f"over the {result['crack_cut_after_run_mm']:.2f} mm cut: J = {result['J_after_run_J_m2']:.2f} "
                f"J/m^2 ({percent(after_run)} of the J given, {goal}; "
                f"{result['dissipated_after_run_J_m2']:.2f} J/m^2 dissipated there); with Gokgol's area from there "
                f"{result['J_after_run_gokgol_area_J_m2']:.2f} J/m^2 "
                f"({percent(result['J_after_run_gokgol_area_J_m2'] / result['given_J_m2'] - 1.0)})")
        if "ledger_difference_after_run_Nmm" in result:
            change = result["ledger_difference_after_run_Nmm"]
            say(f"  the ledger over that stage, the first insertion's change less the second's: tool work "
                f"{change['tool_work_Nmm']:.4f} N mm, of it the damage {change['fracture_energy_Nmm']:.4f}, the "
                f"rest of the internal work (stored and viscous) "
                f"{change['internal_work_Nmm'] - change['fracture_energy_Nmm']:.4f}, friction "
                f"{change['friction_work_Nmm']:.4f}, the penalty's energy {change['penalty_energy_Nmm']:.4f}")
            arms = (change["internal_work_Nmm"] - change["fracture_energy_Nmm"] - change["equilibrium_energy_Nmm"]
                    - change["face_stored_energy_Nmm"])
            left = ("no Prony arms: the ledger's integration error" if args.elastic else
                    "the Prony arms' stored energy and dissipation, with the ledger's integration error")
            say(f"  the rest of the internal work: the bulk's equilibrium energy {change['equilibrium_energy_Nmm']:.4f}"
                f" N mm, the face's elastic energy {change['face_stored_energy_Nmm']:.4f}, what is left {arms:.4f} "
                f"({left})")
        say(f"  over the whole strokes (0 to the top), work {result['whole_stroke_work_N_mm']:.4f} N mm over the "
            f"{result['whole_crack_mm']:.2f} mm the first cuts beyond the second: J = "
            f"{result['J_whole_stroke_J_m2']:.2f} J/m^2 "
            f"({percent(result['error_whole_stroke'])}; the tip's open wedge cancels, the Prony arms' work before "
            f"the rupture does not)")
        say(f"  with Gokgol's area ({result['gokgol_area_mm2']:.1f} mm^2, pi d x travel): J = "
            f"{result['J_with_gokgol_area_J_m2']:.2f} J/m^2 ({percent(result['error_with_gokgol_area'])})")
        say(f"  the first rupture runs the crack {result['first_rupture_run_ahead_mm']:.2f} mm ahead of the tip; "
            f"the stage (peak to top) is {args.depth_mm - result['rupture_mm']:.2f} mm of travel; releases in the "
            f"second insertion: {result['second_insertion_released_nodes']}; {result['wall_time_s']:.0f} s")
    if report is not None:
        report.write(args.out, figures, dated_name="double-insertion")


if __name__ == "__main__":
    main()
