"""# liverfx main demo: needle insertion into liver (Gokgol 2012)

Run with ``python -m liverfx.demos.insertion [options]`` serially or under ``mpirun -n 2``.

What it illustrates: Gokgol's axisymmetric model of a needle pushed 20 mm into bovine liver at 3 mm/s. The
tissue is the 5-term Mooney-Rivlin + 2-term Prony law of animal #1 (Table 3), the needle a rigid shaft with a
sharp conical tip (Fig. 4, Table 2) in penalty contact with the tissue surface and the crack faces, and the crack
runs along the axis: its path is held by a cohesive law that the cone wedges open, which dissipates J x (pi d)
per mm of path opened, with J from Table 2 for the needle's diameter. Its figures converge in the mesh and the
contact penalty (``benchmarks/axisymmetric_convergence.py --contact cohesive``). ``--node-release`` runs
Gokgol's own rule instead: nodes on the axis held until the energy their release frees pays for J x (pi d) x
(the length they add), whose peak moves with the penalty.

The axis needs a regularisation: a material point on it cannot move off it without an infinite hoop strain.
liverfx uses a thin pre-cut channel of radius r0 whose wall is the crack path, with the needle's tip on the wall
(:class:`~liverfx.geometry.tools.ChannelNeedle`). Opening the channel from r0 to the needle radius R stores an
energy per mm, :func:`~liverfx.fracture.channel_opening_energy_N`, that the real tissue does not store (its crack
is cut, not stretched open) and that grows like (R/r0)^2 with Gokgol's quadratic terms. r0 is therefore chosen
by what it costs: by default the r0 at which that energy is 5 % of the fracture energy J pi d per mm
(``--channel-energy-fraction``; 0.29 mm for the 2 mm needle, 1.5 mm for the 5 mm one). The alternative, ANSYS's
implicit one (nodes on the axis, the element size as the regularisation), changes the model with every mesh
refinement, so no mesh study could converge. summary.json reports r0 and the channel energy, and
``--regularisation-study`` the changes with r0 halved, the mesh halved and the contact stiffness quadrupled.

Outputs in ``--out``: insertion.csv, summary.json (with the versions, git commit and command line),
scenario.toml (the scenario as run, every default filled in), force_depth.png, fields.xdmf (+ fields.h5) for
ParaView and deformed.png (pyvista, off-screen, coloured by von Mises stress, crack marked) when an off-screen renderer exists.
With ``--all-needles`` each needle has its folder (needle_2mm, ...) and ``--out`` holds needles.png, the four
force-depth curves over one another, and needles.csv, a row per needle of peak force, puncture depth and the force
after puncture.
"""

# %% [markdown]
# ## Set-up
#
# The demo is a scenario file, ``liverfx/demos/insertion.toml`` (``--scenario`` reads another); its options
# change that file's values through ``Scenario.with_changes``, which checks them as a file is checked, and the
# model is built the way ``liverfx run`` builds any scenario (``liverfx.model.Model``).

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from liverfx.analysis.records import drop_threshold_N, first_drop
from liverfx.analysis.toughness import DROP_NOISE_FACTOR
from liverfx.forms import compile_seconds
from liverfx.fracture import J_M2_TO_N_MM, channel_opening_energy_N
from liverfx.io import atomic_write_text, write_csv, write_json
from liverfx.drivers.run import FIELDS_FILE, STRESS_PICTURE_FILE, render_stress_picture, write_fields
from liverfx.model import Model
from liverfx.papers import GOKGOL_TABLE1_CRACK_AREA_MM2, GOKGOL_TIP_ANGLE_DEG, by_diameter
from liverfx.progress import StepProgress
from liverfx.provenance import provenance
from liverfx.release import COARSE_RELEASE_SUBSTEPS
from liverfx.scenario import Scenario

SCENARIO = Path(__file__).with_name("insertion.toml")
#: --node-release (and --tip-cuts): Gokgol's own crack model, the axis released node by node
NODE_RELEASE_SCENARIO = Path(__file__).with_name("insertion_node_release.toml")
COLUMNS = ["time_s", "displacement_mm", "force_N", "crack_length_mm", "released_nodes", "newton_iterations",
           "max_penetration_mm", "tool_work_Nmm", "internal_work_Nmm", "penalty_energy_Nmm", "friction_work_Nmm",
           "fracture_energy_Nmm", "energy_balance_rel_error"]
#: --quick: 6 mm at most, in 12 steps, on a coarser path (1 mm elements)
QUICK = {"depth_mm": 6.0, "refine_size_mm": 1.0, "steps": 12}


def parse_arguments(argv=None):
    parser = argparse.ArgumentParser(prog="python -m liverfx.demos.insertion",
                                     description="Needle insertion into liver (Gokgol 2012, animal #1). Options "
                                     "without a value given keep the scenario file's.")
    parser.add_argument("--scenario", type=Path, default=None,
                        help=f"scenario file (default {SCENARIO.name}, or {NODE_RELEASE_SCENARIO.name} with "
                        "--node-release or --tip-cuts)")
    parser.add_argument("--needle-diameter-mm", type=float, default=None,
                        help="2, 3, 4 or 5 (Gokgol's needles, with his tip angles; default 2)")
    parser.add_argument("--depth-mm", type=float, default=None, help="insertion depth (default 20)")
    parser.add_argument("--rate-mm-s", type=float, default=None, help="insertion speed (default 3)")
    parser.add_argument("--toughness-J-m2", type=float, default=None, help="default: Gokgol Table 2")
    parser.add_argument("--mesh-size-mm", type=float, default=None,
                        help="element size away from the needle path (default 4)")
    parser.add_argument("--refine-size-mm", type=float, default=None,
                        help="element size along the needle path, the crack path (default 0.5)")
    parser.add_argument("--channel-radius-mm", type=float, default=None,
                        help="axis regularisation r0 (default: from --channel-energy-fraction)")
    parser.add_argument("--channel-energy-fraction", type=float, default=None,
                        help="choose r0 so that opening the channel stores this share of the fracture energy "
                        "(default 0.05)")
    parser.add_argument("--crack-increment-mm", type=float, default=None,
                        help="crack advance per release (a physical length: the decision is then mesh-independent)")
    parser.add_argument("--friction", type=float, default=None,
                        help="Coulomb coefficient on the crack faces (Gokgol: 0.8; default 0)")
    parser.add_argument("--penalty-factor", type=float, default=None,
                        help="contact stiffness in units of (shear modulus / element size) (default 1000)")
    parser.add_argument("--penalty-smoothing-mm", type=float, default=None,
                        help="with node release: penetration over which the contact pressure is C1-smoothed "
                        "(default 0: plain penalty)")
    parser.add_argument("--node-release", action="store_true",
                        help=f"Gokgol's crack model instead of the cohesive law: the axis held and released node by "
                        f"node ({NODE_RELEASE_SCENARIO.name}; its peak is not converged in the contact penalty)")
    parser.add_argument("--tip-cuts", action="store_true",
                        help="with node release: the tip cuts the held front when its push reaches J pi d "
                        "([fracture] tip_cuts, with [solver.contact] push_held_tissue), the penalty over the file's "
                        "refine size on every mesh (penalty_length_mm)")
    parser.add_argument("--critical-opening-mm", type=float, default=None,
                        help="the cohesive face's opening at which it is cut (default: the file's, 0.25 mm)")
    parser.add_argument("--contact-stiffness-ratio", type=float, default=None,
                        help="the cohesive crack's contact penalty over the law's initial stiffness (default 10)")
    parser.add_argument("--contact-smoothing-ratio", type=float, default=None,
                        help="the cohesive crack's contact smoothing length over the penetration at which the "
                        "contact presses with the cohesive strength (default 2; 0: the plain penalty)")
    parser.add_argument("--steps", type=int, default=None, help="output steps (default 40)")
    parser.add_argument("--all-needles", action="store_true", help="run the four needles one after another")
    parser.add_argument("--regularisation-study", action="store_true",
                        help="also run with r0 halved, the mesh halved and the contact stiffness quadrupled; "
                        "report the changes in summary.json")
    parser.add_argument("--out", type=Path, default=Path("results/insertion"))
    parser.add_argument("--quick", action="store_true", help="coarse and short (for tests)")
    args = parser.parse_args(argv)
    for key in ("depth_mm", "rate_mm_s", "mesh_size_mm", "refine_size_mm", "channel_radius_mm", "crack_increment_mm",
                "penalty_factor", "channel_energy_fraction", "toughness_J_m2", "steps", "critical_opening_mm",
                "contact_stiffness_ratio"):
        value = getattr(args, key)
        if value is not None and not value > 0:
            parser.error(f"--{key.replace('_', '-')} must be positive, got {value}")
    for key in ("friction", "penalty_smoothing_mm", "contact_smoothing_ratio"):
        value = getattr(args, key)
        if value is not None and not value >= 0:
            parser.error(f"--{key.replace('_', '-')} must be >= 0, got {value}")
    if args.channel_energy_fraction is not None and not args.channel_energy_fraction < 1:
        parser.error(f"--channel-energy-fraction must be below 1, got {args.channel_energy_fraction}")
    if args.channel_energy_fraction is not None and args.channel_radius_mm is not None:
        parser.error("--channel-radius-mm and --channel-energy-fraction are both given: give one")
    if args.scenario is not None and args.node_release:
        parser.error("--scenario and --node-release both choose the scenario file: give one")
    if args.scenario is None:
        args.scenario = NODE_RELEASE_SCENARIO if args.node_release or args.tip_cuts else SCENARIO
    if args.needle_diameter_mm is not None and args.needle_diameter_mm not in GOKGOL_TIP_ANGLE_DEG:
        parser.error(f"--needle-diameter-mm must be one of {sorted(GOKGOL_TIP_ANGLE_DEG)}, "
                     f"got {args.needle_diameter_mm}")
    diameters = sorted(GOKGOL_TIP_ANGLE_DEG) if args.all_needles else [args.needle_diameter_mm]
    try:  # the options against the file and each other, before any mesh: a scenario is cheap to build
        for diameter in diameters:
            demo_scenario(args, diameter)
    except ValueError as refusal:  # ScenarioError names the file and key
        parser.error(str(refusal))
    return args


def demo_scenario(args, diameter_mm: float | None = None) -> Scenario:
    """The scenario file with the options' values (``diameter_mm`` overrides --needle-diameter-mm)."""
    base = Scenario.from_toml(args.scenario)
    if base.tool.kind != "needle" or base.geometry.kind != "axisymmetric_block" or not base.has_crack:
        raise ValueError(f"{args.scenario}: the insertion demo needs a needle with a crack in an axisymmetric_block")
    depth = args.depth_mm if args.depth_mm is not None else base.loading.value[-1]
    rate = args.rate_mm_s if args.rate_mm_s is not None else base.loading.value[-1] / base.loading.end_time_s
    refine, steps = args.refine_size_mm, args.steps
    if args.quick:
        depth = min(depth, QUICK["depth_mm"])
        refine = refine if refine is not None else QUICK["refine_size_mm"]
        steps = steps if steps is not None else QUICK["steps"]
    changes: dict = {"loading.time_s": [0.0, depth / rate], "loading.value": [0.0, depth],
                     # the refined path reaches 2 mm past the tip's final depth (and stops 2 mm above the base)
                     "geometry.refine_depth_mm": min(base.geometry.height_mm - 2.0, depth + 2.0)}
    diameter = diameter_mm if diameter_mm is not None else args.needle_diameter_mm
    radius = 0.5 * diameter if diameter is not None else base.tool.radius_mm
    if args.channel_radius_mm is not None and not args.channel_radius_mm < radius:
        raise ValueError(f"--channel-radius-mm = {args.channel_radius_mm:g} must be below the needle radius "
                         f"{radius:g} mm")
    if diameter is not None:  # Gokgol's tip angle and Table 2's toughness follow the diameter
        changes.update({"tool.diameter_mm": diameter, "tool.tip_angle_deg": None, "fracture.toughness_J_m2": None})
    options = {"geometry.mesh_size_mm": args.mesh_size_mm, "geometry.refine_size_mm": refine,
               "loading.steps": steps, "fracture.toughness_J_m2": args.toughness_J_m2,
               "fracture.increment_mm": args.crack_increment_mm, "tool.friction_coefficient": args.friction,
               "solver.contact.penalty_scale": args.penalty_factor,
               "solver.contact.penalty_smoothing_mm": args.penalty_smoothing_mm}
    changes.update({key: value for key, value in options.items() if value is not None})
    if base.has_cohesive_crack:
        for given, option in ((args.tip_cuts, "--tip-cuts"), (args.crack_increment_mm, "--crack-increment-mm"),
                              (args.penalty_factor, "--penalty-factor"),
                              (args.penalty_smoothing_mm is not None, "--penalty-smoothing-mm")):
            if given:
                raise ValueError(f"{option} is the node-release crack's, and {args.scenario} holds the path by a "
                                 f"cohesive law (its penalty and smoothing follow the law): add --node-release, or give a "
                                 f"node-release --scenario")
        for value, key in ((args.critical_opening_mm, "critical_opening_mm"),
                           (args.contact_stiffness_ratio, "contact_stiffness_ratio"),
                           (args.contact_smoothing_ratio, "contact_smoothing_ratio")):
            if value is not None:
                changes[f"fracture.{key}"] = value
    else:
        for value, option in ((args.critical_opening_mm, "--critical-opening-mm"),
                              (args.contact_stiffness_ratio, "--contact-stiffness-ratio"),
                              (args.contact_smoothing_ratio, "--contact-smoothing-ratio")):
            if value is not None:
                raise ValueError(f"{option} is the cohesive crack's, and {args.scenario} releases nodes")
    if args.tip_cuts:
        # the penalty the file's own mesh has (scale x shear modulus / its refine size), kept on every mesh: the
        # sharp tip's push on the held path is a ring load that a penalty stiffening with the mesh concentrates
        changes.update({"fracture.tip_cuts": True, "solver.contact.push_held_tissue": True,
                        "solver.contact.penalty_length_mm": base.geometry.refine_size_mm})
    if args.channel_radius_mm is not None:
        changes.update({"fracture.channel_energy_fraction": None, "geometry.channel_radius_mm": args.channel_radius_mm})
    elif args.channel_energy_fraction is not None:
        changes.update({"geometry.channel_radius_mm": None,
                        "fracture.channel_energy_fraction": args.channel_energy_fraction})
    return base.with_changes(changes)


# %% [markdown]
# ## One insertion

def insert(args, diameter_mm: float | None, comm, say) -> dict:
    scenario = demo_scenario(args, diameter_mm)
    g, tool, fracture = scenario.geometry, scenario.tool, scenario.fracture
    r0 = g.channel_radius_mm
    model = Model(scenario, comm=comm)
    run = model.prepared.driver.insertion
    law = model.prepared.law
    channel_energy_N = channel_opening_energy_N(law, r0, tool.radius_mm)
    path = run.crack_path  # node release, or a cohesive law
    crack_area_per_mm = path.area_per_length_mm  # pi d
    say(f"\nneedle {tool.diameter_mm:g} mm ({tool.tip_angle_deg:g} deg tip), J = {fracture.toughness_J_m2:g} J/m^2, "
        f"r0 = {r0:g} mm, {scenario.loading.value[-1]:g} mm at "
        f"{scenario.loading.value[-1] / scenario.loading.end_time_s:g} mm/s ({scenario.source})")
    with StepProgress(scenario.loading.end_time_s, description=f"needle {tool.diameter_mm:g} mm", comm=comm) as bar:
        bar.line(f"{'t (s)':>7}{'depth mm':>10}{'force N':>10}{'crack mm':>10}{'nodes':>7}{'Newton':>8}"
                 f"{'balance':>10}")

        def progress(row):
            bar.line(f"{row['time_s']:7.3f}{row['depth_mm']:10.3f}{row['force_N']:10.4f}"
                     f"{row['crack_length_mm']:10.2f}{row['released_nodes']:7d}{row['newton_iterations']:8d}"
                     f"{row['energy_balance_rel_error']:10.2e}")
            bar.advance(row["time_s"])

        start = time.perf_counter()
        rows = model.evaluate(progress=progress).rows
        wall = time.perf_counter() - start
    first = first_release_index(rows)
    drop = first_drop_crack(rows)
    solver = run.stepper.solver.timings
    release = run.release_controller
    trials = release.trial_log
    summary = {
        "scenario": scenario.to_dict(), "scenario_file": str(args.scenario),
        "needle_diameter_mm": tool.diameter_mm, "tip_angle_deg": tool.tip_angle_deg,
        "toughness_J_m2": fracture.toughness_J_m2, "channel_radius_mm": r0, "mesh_size_mm": g.mesh_size_mm,
        "refine_size_mm": g.refine_size_mm,
        "crack_increment_mm": fracture.increment_mm if run.crack is not None else None,
        "peak_force_N": peak_row(rows)["force_N"],
        "puncture_depth_mm": rows[first]["depth_mm"] if first is not None else None,
        "force_at_max_depth_N": float(rows[-1]["force_N"]),
        "mean_force_after_puncture_N": mean_force_after_puncture_N(rows),
        "crack_length_mm": rows[-1]["crack_length_mm"],
        # The crack the first rupture opens, beside Gokgol's dA (Table 1), over the first force drop: the rows
        # where the crack first grew depend on the output step, the drop does not (first_drop_crack).
        "first_drop_crack_area_mm2": None if drop is None else drop["crack_mm"] * crack_area_per_mm,
        "first_drop_bottom_depth_mm": None if drop is None else drop["bottom_depth_mm"],
        "freed_energy_over_fracture_cost": freed_over_cost(rows) if run.crack is not None else None,
        "fracture_model": fracture.model,
        # Over the steps where the tool has done at least 1 % of its final work: at first contact the work is
        # a few nano-joules and any ratio to it is noise.
        "energy_balance_max_rel_error": float(max(r["energy_balance_rel_error"] for r in rows
                                                  if r["tool_work_Nmm"] >= 0.01 * rows[-1]["tool_work_Nmm"])),
        "max_penetration_mm": float(max(r["max_penetration_mm"] for r in rows)),
        "steps": len(rows), "newton_iterations": int(sum(r["newton_iterations"] for r in rows)),
        "wall_time_s": wall, "dofs": model.prepared.dofs, "ranks": comm.size,
        "time_shares": {"assembly": (solver.residual_assembly + solver.jacobian_assembly) / wall,
                        "linear_solve_and_overhead": solver.linear_solve_and_overhead / wall,
                        "crack_loop": run.timings["crack_loop_s"] / wall},
        "penalty_N_mm3": run.penalty_N_mm3,
        "penalty_factor": scenario.solver.contact.penalty_scale if run.crack is not None else None,
        "contact_stiffness_ratio": fracture.contact_stiffness_ratio if run.crack is None else None,
        # The model's own artefact: the energy per mm stored by opening the channel from r0 to R (closed form),
        # against the fracture energy per mm J pi d that the crack pays.
        "channel_opening_energy_N": channel_energy_N,
        "channel_opening_energy_over_fracture_energy": channel_energy_N / (fracture.toughness_J_m2 * J_M2_TO_N_MM
                                                                          * crack_area_per_mm),
        # Release paths that did not converge are skipped (the crack then waits a step): say how many.
        "release_failures": len(run.release_failures),
        # The crack loop's work: one-substep estimates, and the paths solved with 4 and with 16 substeps.
        "release_trials": {"estimates": len(trials),
                           **{f"paths_{n}_substeps": sum(t.substeps == n for t in trials)
                              for n in (COARSE_RELEASE_SUBSTEPS, release.settings.release_substeps)}},
        "form_compile_s": float(compile_seconds["total"]),  # in this process so far (0 with a warm cache)
        "ruptured": first is not None,
    }
    summary["provenance"] = provenance(comm)
    return {"rows": rows, "summary": summary, "run": run, "scenario": scenario, "model": model}


def first_release_index(rows) -> int | None:
    """The row of the first rupture (the first with a released node), or None."""
    return next((i for i, r in enumerate(rows) if r["released_nodes"] > 0), None)


def first_drop_crack(rows) -> dict | None:
    """The first force drop by Gokgol's rule (:func:`liverfx.analysis.records.first_drop`, larger than
    ``DROP_NOISE_FACTOR`` times the record's noise): its peak's and bottom's depths and the crack length it opens
    from the one to the other (mm), or None without a drop. The first row that opens any crack holds less of the
    drop the finer the output step; the drop's crack does not depend on it (README, the axisymmetric section)."""
    force = np.array([r["force_N"] for r in rows])
    drop = first_drop(force, drop_threshold_N(force, DROP_NOISE_FACTOR))
    if drop is None:
        return None
    peak, bottom = rows[drop.peak_index], rows[drop.bottom_index]
    return {"peak_depth_mm": peak["depth_mm"], "bottom_depth_mm": bottom["depth_mm"],
            "crack_mm": bottom["crack_length_mm"] - peak["crack_length_mm"]}


def rupture_events(rows, start_crack_mm: float = 0.0) -> list[dict]:
    """The rows at which the crack grew (a rupture: one or more releases in a step), in order, each with the tip's
    depth and the crack length before and after (mm); the crack starts ``start_crack_mm`` long (its pre-cut,
    ended on a station)."""
    events, released, length = [], 0, float(start_crack_mm)
    for row in rows:
        if row["released_nodes"] > released:
            events.append({"depth_mm": row["depth_mm"], "crack_before_mm": length,
                           "crack_after_mm": row["crack_length_mm"]})
        released, length = row["released_nodes"], row["crack_length_mm"]
    return events


def freed_over_cost(rows) -> float | None:
    """What the releases freed (the fracture's share of the ledger) over J x the area they cut, to the last row:
    at least 1 by the energy rule, about half for the cutting tip's cuts (docs/theory.md section 5); None before
    any release."""
    last = rows[-1]
    return last["release_energy_Nmm"] / last["fracture_energy_Nmm"] if last["fracture_energy_Nmm"] > 0 else None


def peak_row(rows) -> dict:
    """The row of the peak force: the largest up to the first rupture (or of the whole run without one)."""
    first = first_release_index(rows)
    return max(rows if first is None else rows[:first + 1], key=lambda r: r["force_N"])


def mean_force_after_puncture_N(rows) -> float | None:
    """The force averaged over depth from the first rupture to the last row (the penetration phase, whose rows
    are not evenly spaced: the steps are split near rupture); None without a rupture or with no depth after it."""
    from scipy.integrate import trapezoid

    first = first_release_index(rows)
    if first is None:
        return None
    after = rows[first:]
    depth = np.array([r["depth_mm"] for r in after])
    if depth[-1] - depth[0] <= 0.0:
        return None
    return float(trapezoid([r["force_N"] for r in after], depth) / (depth[-1] - depth[0]))


# %% [markdown]
# ## Outputs

def write_outputs(result, out: Path, comm, say) -> None:
    from liverfx import viz

    rows, summary, run = result["rows"], result["summary"], result["run"]
    atomic_write_text(out / "scenario.toml", result["scenario"].to_toml(), comm)
    write_csv(out / "insertion.csv", COLUMNS, [[r[c] for c in COLUMNS] for r in rows], comm)
    viz.plot_force_depth(rows, out / "force_depth.png",
                         title=f"Needle {summary['needle_diameter_mm']:g} mm into liver (Gokgol animal #1)",
                         comm=comm)
    write_fields(run.problem, out / FIELDS_FILE)
    try:
        render_stress_picture(result["model"].prepared, out / STRESS_PICTURE_FILE,
                              title=f"needle {summary['needle_diameter_mm']:g} mm at {rows[-1]['depth_mm']:.1f} mm "
                              "(crack in red)")
        summary["picture"] = STRESS_PICTURE_FILE
    except viz.RenderUnavailable as missing:
        summary["picture"] = f"not rendered: {missing}"
        say(f"(no picture: {missing})")


#: The per-needle comparison of --all-needles (needles.csv), from each needle's summary.
NEEDLE_COLUMNS = ("needle_diameter_mm", "tip_angle_deg", "toughness_J_m2", "channel_radius_mm", "peak_force_N",
                  "puncture_depth_mm", "mean_force_after_puncture_N", "force_at_max_depth_N", "crack_length_mm",
                  "first_drop_crack_area_mm2", "first_drop_bottom_depth_mm", "gokgol_table1_dA_min_mm2",
                  "gokgol_table1_dA_max_mm2", "freed_energy_over_fracture_cost")


def gokgol_crack_area_range_mm2(diameter_mm: float) -> tuple[float, float] | None:
    """The smallest and largest of Gokgol's Table 1 crack areas (three animals) for a needle of ``diameter_mm``,
    or None for a diameter Gokgol did not test."""
    areas = by_diameter(GOKGOL_TABLE1_CRACK_AREA_MM2, diameter_mm)
    return None if areas is None else (min(areas), max(areas))


def write_needle_comparison(results: dict, out: Path, comm, say) -> None:
    """For --all-needles: the four force-depth curves over one another (needles.png) and a row per needle of
    peak, puncture depth and post-puncture force (needles.csv, printed), the comparison of Gokgol's Fig. 12."""
    from liverfx import viz

    summaries = []
    for d in sorted(results):
        gokgol = gokgol_crack_area_range_mm2(results[d]["summary"]["needle_diameter_mm"])
        summaries.append({**results[d]["summary"], "gokgol_table1_dA_min_mm2": gokgol and gokgol[0],
                          "gokgol_table1_dA_max_mm2": gokgol and gokgol[1]})
    table = [[s[c] if s[c] is not None else float("nan") for c in NEEDLE_COLUMNS] for s in summaries]
    write_csv(out / "needles.csv", list(NEEDLE_COLUMNS), table, comm)
    markers = {}
    for diameter in sorted(results):
        rows, summary = results[diameter]["rows"], results[diameter]["summary"]
        if summary["puncture_depth_mm"] is not None:
            peak = peak_row(rows)
            markers[f"{summary['needle_diameter_mm']:g} mm peak"] = (peak["depth_mm"], peak["force_N"])
    viz.plot_force_depth({f"{results[d]['summary']['needle_diameter_mm']:g} mm needle": results[d]["rows"]
                          for d in sorted(results)}, out / "needles.png",
                         title="Needles of 2-5 mm into liver (Gokgol animal #1, Fig. 12)", markers=markers,
                         legend_location="upper left", comm=comm)

    def cell(value, spec):
        return f"{value:{spec}}" if value is not None else f"{'none':>{spec.split('.')[0]}}"

    say(f"\n{'needle mm':>10}{'tip deg':>9}{'J J/m^2':>9}{'peak N':>9}{'puncture mm':>13}{'after N':>9}"
        f"{'dA mm^2':>9}{'bottom mm':>11}{'Gokgol dA':>13}{'freed/cost':>12}")
    for s in summaries:
        gokgol = (f"{s['gokgol_table1_dA_min_mm2']:.1f}-{s['gokgol_table1_dA_max_mm2']:.1f}"
                  if s["gokgol_table1_dA_min_mm2"] is not None else "-")
        say(f"{s['needle_diameter_mm']:10g}{s['tip_angle_deg']:9g}{s['toughness_J_m2']:9g}"
            f"{s['peak_force_N']:9.4f}{cell(s['puncture_depth_mm'], '13.2f')}"
            f"{cell(s['mean_force_after_puncture_N'], '9.4f')}{cell(s['first_drop_crack_area_mm2'], '9.1f')}"
            f"{cell(s['first_drop_bottom_depth_mm'], '11.2f')}{gokgol:>13}"
            f"{cell(s['freed_energy_over_fracture_cost'], '12.3f')}")
    say(f"(after: the force averaged over depth after the puncture; dA: the crack area opened over the first "
        f"force drop, from its peak to its bottom (bottom: its depth), beside Gokgol's Table 1 over three animals; "
        f"freed/cost: the energy the releases freed over J x the area they cut) -> "
        f"{out / 'needles.csv'}, {out / 'needles.png'}")


def regularisation_study(args, diameter_mm: float | None, base: dict, comm, say) -> dict:
    """Peak force, force at the final depth and puncture depth with r0 halved, with the mesh halved (both element
    sizes) and with the contact stiffness quadrupled (the node-release penalty's factor, or the cohesive crack's
    contact stiffness ratio: with node release the sharp tip on the channel's rim carries a concentrated load, so
    the penalty is a regularisation of its own)."""
    keys = ("peak_force_N", "force_at_max_depth_N", "puncture_depth_mm", "crack_length_mm", "dofs",
            "max_penetration_mm")
    study = {"base": {k: base[k] for k in keys}}
    variants = (("channel_radius_halved", {"channel_radius_mm": base["channel_radius_mm"] / 2,
                                           "channel_energy_fraction": None}),
                ("mesh_halved", {"mesh_size_mm": base["mesh_size_mm"] / 2, "refine_size_mm": base["refine_size_mm"] / 2}),
                ("penalty_quadrupled", {"penalty_factor": base["penalty_factor"] * 4}
                 if base["penalty_factor"] is not None else
                 {"contact_stiffness_ratio": base["contact_stiffness_ratio"] * 4}))
    for label, change in variants:
        variant = argparse.Namespace(**{**vars(args), **change})
        say(f"\nregularisation study: {label} ({change})")
        summary = insert(variant, diameter_mm, comm, say)["summary"]
        study[label] = {k: summary[k] for k in keys}
        study[label]["relative_change"] = {
            k: (summary[k] / base[k] - 1.0) if base[k] not in (None, 0) and summary[k] is not None else None
            for k in ("peak_force_N", "force_at_max_depth_N")}
    return study


def main(argv=None) -> dict:
    args = parse_arguments(argv)
    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    say(__doc__.split("\n")[0].lstrip("# "))
    diameters = sorted(GOKGOL_TIP_ANGLE_DEG) if args.all_needles else [args.needle_diameter_mm]
    results = {}
    for diameter in diameters:
        out = args.out / f"needle_{diameter:g}mm" if args.all_needles else args.out  # diameter None: the file's
        result = insert(args, diameter, comm, say)
        if args.regularisation_study:
            result["summary"]["regularisation"] = regularisation_study(args, diameter, result["summary"], comm, say)
        write_outputs(result, out, comm, say)
        write_json(out / "summary.json", result["summary"], comm)
        results[diameter] = result
        s = result["summary"]
        puncture = "no puncture" if s["puncture_depth_mm"] is None else f"puncture at {s['puncture_depth_mm']:.2f} mm"
        say(f"peak {s['peak_force_N']:.4f} N, {puncture}, force at max depth "
            f"{s['force_at_max_depth_N']:.4f} N, crack {s['crack_length_mm']:.2f} mm, energy balance "
            f"{s['energy_balance_max_rel_error']:.2e}, {s['wall_time_s']:.1f} s, {s['dofs']} dofs, "
            f"{s['ranks']} rank(s) -> {out}")
    if args.all_needles:
        write_needle_comparison(results, args.out, comm, say)
        return {d: r["summary"] for d, r in results.items()}
    return results[diameters[0]]["summary"]


if __name__ == "__main__":
    main()
