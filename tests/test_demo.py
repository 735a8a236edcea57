"""The main demo runs end to end (quick) and writes every promised output."""

import csv
import json
import math

import numpy as np
import pytest
from mpi4py import MPI

from liverfx.demos import insertion
from liverfx.papers import GOKGOL_TIP_ANGLE_DEG, GOKGOL_TOUGHNESS_J_M2
from liverfx.scenario import Scenario


@pytest.mark.serial
def test_quick_demo_writes_its_outputs(tmp_path):
    summary = insertion.main(["--quick", "--out", str(tmp_path)])
    for name in ("insertion.csv", "summary.json", "force_depth.png", "fields.xdmf", "fields.h5", "scenario.toml"):
        assert (tmp_path / name).stat().st_size > 0, name
    if MPI.COMM_WORLD.rank == 0:  # nothing half-written or hidden is left, and the .xdmf names the final .h5
        assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".") or "partial" in p.name]
        assert 'fields.h5:/' in (tmp_path / "fields.xdmf").read_text()
    written = json.loads((tmp_path / "summary.json").read_text())
    assert Scenario.from_toml(tmp_path / "scenario.toml").to_dict() == written["scenario"]
    assert set(written["provenance"]["versions"]) >= {"liverfx", "dolfinx", "petsc", "gmsh", "numpy"}
    assert written["provenance"]["command"] and "git_commit" in written["provenance"]
    for key in ("peak_force_N", "puncture_depth_mm", "force_at_max_depth_N", "mean_force_after_puncture_N",
                "crack_length_mm",
                "energy_balance_max_rel_error", "steps", "newton_iterations", "wall_time_s", "dofs", "ranks",
                "release_failures", "form_compile_s"):
        assert key in written, key
    assert written["ranks"] == MPI.COMM_WORLD.size
    with open(tmp_path / "insertion.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == summary["steps"] >= 12  # extra rows where steps are split near rupture
    assert float(rows[-1]["displacement_mm"]) == pytest.approx(6.0)
    assert float(rows[-1]["force_N"]) > 0
    assert summary["energy_balance_max_rel_error"] < 0.05


def _needle_rows(peak_N, puncture_mm):
    """An idealised force-depth record: linear to the peak at the puncture, a drop to a third, then flat."""
    depth = [0.0, 0.5 * puncture_mm, puncture_mm - 0.1, puncture_mm, puncture_mm + 1.0, puncture_mm + 3.0]
    force = [0.0, 0.5 * peak_N, peak_N, peak_N / 3, peak_N / 3, peak_N / 3]
    released = [0, 0, 0, 2, 3, 5]
    return [{"depth_mm": d, "force_N": f, "released_nodes": n} for d, f, n in zip(depth, force, released)]


def test_the_needle_comparison_overlays_the_curves_and_tabulates_each_needle(tmp_path):
    """--all-needles' overlay and table, from each needle's rows and summary (the runs themselves are the quick
    demo's); the post-puncture force is averaged over depth, not over rows."""
    out = MPI.COMM_WORLD.bcast(tmp_path, root=0)
    rows = _needle_rows(2.0, 5.0)
    rows[-1]["force_N"] = 1.0  # the last 2 mm of the 3 after puncture rise linearly from 2/3 N to 1 N
    assert insertion.mean_force_after_puncture_N(rows) == pytest.approx((2 / 3 + 2 * (2 / 3 + 1.0) / 2) / 3)
    assert insertion.mean_force_after_puncture_N([{**r, "released_nodes": 0} for r in rows]) is None
    results = {}
    for diameter, peak, puncture in ((2.0, 2.0, 5.0), (4.0, 3.0, 7.0)):
        needle_rows = _needle_rows(peak, puncture)
        summary = {"needle_diameter_mm": diameter, "tip_angle_deg": 6.0 * diameter, "toughness_J_m2": 100.0,
                   "channel_radius_mm": 0.1 * diameter, "peak_force_N": peak, "puncture_depth_mm": puncture,
                   "mean_force_after_puncture_N": insertion.mean_force_after_puncture_N(needle_rows),
                   "force_at_max_depth_N": peak / 3, "crack_length_mm": 4.0,
                   "first_drop_crack_area_mm2": 12.5 * diameter, "first_drop_bottom_depth_mm": None,
                   "freed_energy_over_fracture_cost": 1.25 if diameter == 2.0 else None}
        results[diameter] = {"rows": needle_rows, "summary": summary}
    printed = []
    insertion.write_needle_comparison(results, out, MPI.COMM_WORLD, printed.append)
    with open(out / "needles.csv") as handle:
        table = list(csv.DictReader(handle))
    assert list(table[0]) == list(insertion.NEEDLE_COLUMNS)
    assert [float(r["needle_diameter_mm"]) for r in table] == [2.0, 4.0]
    assert [float(r["mean_force_after_puncture_N"]) for r in table] == pytest.approx([2 / 3, 1.0])
    assert [float(r["puncture_depth_mm"]) for r in table] == [5.0, 7.0]
    # the crack the first drop opens, beside Gokgol's Table 1 (three animals) for that needle
    assert [float(r["first_drop_crack_area_mm2"]) for r in table] == [25.0, 50.0]
    assert [(float(r["gokgol_table1_dA_min_mm2"]), float(r["gokgol_table1_dA_max_mm2"])) for r in table] == \
        [(8.07, 11.42), (54.39, 78.74)]
    assert all(math.isnan(float(r["first_drop_bottom_depth_mm"])) for r in table)
    assert float(table[0]["freed_energy_over_fracture_cost"]) == 1.25
    assert math.isnan(float(table[1]["freed_energy_over_fracture_cost"]))
    assert (out / "needles.png").stat().st_size > 10_000
    if MPI.COMM_WORLD.rank == 0:
        assert any("needle mm" in line for line in printed) and any("   3.0000" in line for line in printed)


def test_freed_over_cost_is_the_last_rows_freed_energy_over_the_cracks_cost():
    rows = [{"release_energy_Nmm": 0.0, "fracture_energy_Nmm": 0.0},
            {"release_energy_Nmm": 0.3, "fracture_energy_Nmm": 0.6}]
    assert insertion.freed_over_cost(rows) == 0.5
    assert insertion.freed_over_cost(rows[:1]) is None


def test_the_first_drops_crack_is_what_opens_from_its_peak_to_its_bottom_however_finely_sampled():
    """A peak at 5 mm, the force falling to a third by 6.5 mm while the crack opens 1 mm at once and runs on to
    5 mm, then the needle cutting on: the drop's crack is 5 mm on a coarse and on a fine sampling of the same
    curve, where the first row that opens any crack holds the less of it the finer the sampling."""
    def curve(depth):
        force = depth / 5.0 if depth <= 5.0 else max(1.0 - (depth - 5.0) / 1.5 * (2.0 / 3.0), 1.0 / 3.0) + \
            0.05 * max(depth - 6.5, 0.0)
        crack = 1.0 + 4.0 * min(max((depth - 5.0) / 1.5, 0.0), 1.0) + max(depth - 6.5, 0.0) if depth > 5.0 else 0.0
        return {"depth_mm": depth, "force_N": force, "crack_length_mm": crack, "released_nodes": int(crack)}

    for step in (0.25, 0.0625):
        rows = [curve(d) for d in np.arange(step, 10.0 + 1e-9, step)]
        drop = insertion.first_drop_crack(rows)
        assert drop["peak_depth_mm"] == pytest.approx(5.0) and drop["bottom_depth_mm"] == pytest.approx(6.5)
        assert drop["crack_mm"] == pytest.approx(5.0)
    assert insertion.first_drop_crack([curve(d) for d in (1.0, 2.0, 3.0)]) is None


def test_rupture_events_are_the_rows_where_the_crack_grew():
    rows = [{"depth_mm": d, "released_nodes": n, "crack_length_mm": c}
            for d, n, c in ((1.0, 0, 2.0), (2.0, 0, 2.0), (3.0, 4, 6.0), (4.0, 4, 6.0), (5.0, 6, 8.0))]
    events = insertion.rupture_events(rows, start_crack_mm=2.0)
    assert events == [{"depth_mm": 3.0, "crack_before_mm": 2.0, "crack_after_mm": 6.0},
                      {"depth_mm": 5.0, "crack_before_mm": 6.0, "crack_after_mm": 8.0}]
    assert insertion.rupture_events(rows[:2], start_crack_mm=2.0) == []
    assert insertion.gokgol_crack_area_range_mm2(5.0) == (33.21, 38.94)
    assert insertion.gokgol_crack_area_range_mm2(2.5) is None


def _rows(folder):
    with open(folder / "insertion.csv") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


@pytest.mark.serial
@pytest.mark.slow
def test_default_demo_shows_deformation_rupture_and_penetration(tmp_path):
    """The main job at its defaults (Gokgol animal #1 + Prony, 2 mm needle, 20 mm at 3 mm/s, axisymmetric, r0 from
    the 5 % channel-energy rule, the path held by the cohesive law). Measured: peak 1.86 N at 16 mm, the crack
    running 3.1 mm at 16.5 mm and the force falling to 1.34 N, then cutting on at 1.22-1.31 N to 8.9 mm."""
    summary = insertion.main(["--out", str(tmp_path)])
    rows = _rows(tmp_path)
    force = [r["force_N"] for r in rows]
    first = next(i for i, r in enumerate(rows) if r["released_nodes"] > 0)
    assert summary["fracture_model"] == "cohesive"
    # deformation: the force grows with depth until the face first opens
    assert all(b > a for a, b in zip(force[1:first], force[2:first]))
    assert summary["puncture_depth_mm"] == pytest.approx(rows[first]["displacement_mm"])
    assert rows[first]["displacement_mm"] < 20.0
    assert summary["peak_force_N"] == pytest.approx(max(force), rel=1e-9)
    # rupture: the force falls by more than a fifth and the crack runs ahead of the tip
    assert force[first] < 0.8 * summary["peak_force_N"]
    assert rows[first]["crack_length_mm"] >= 2.0
    # penetration: the crack grows with the needle and the force stays near the cutting force
    after = rows[first:]
    assert len(after) >= 6 and all(b["crack_length_mm"] > a["crack_length_mm"] for a, b in zip(after, after[1:]))
    assert all(0.5 * summary["peak_force_N"] < r["force_N"] < 0.8 * summary["peak_force_N"] for r in after)
    assert summary["energy_balance_max_rel_error"] < 0.01
    assert summary["channel_opening_energy_over_fracture_energy"] == pytest.approx(0.05, rel=1e-6)
    assert summary["channel_radius_mm"] == pytest.approx(0.2858, abs=1e-4)
    assert summary["contact_stiffness_ratio"] == 10.0 and summary["penalty_factor"] is None


@pytest.mark.serial
@pytest.mark.slow
def test_the_node_release_demo_ruptures_by_gokgols_rule(tmp_path):
    """``--node-release``: the axis released node by node (Gokgol's W_f > W_v). Measured: peak 2.10 N at 19.36 mm,
    drop to 0.73 N, then rising to 0.85 N."""
    summary = insertion.main(["--node-release", "--out", str(tmp_path)])
    rows = _rows(tmp_path)
    force = [r["force_N"] for r in rows]
    first = next(i for i, r in enumerate(rows) if r["released_nodes"] > 0)
    assert summary["fracture_model"] == "node_release" and summary["scenario_file"].endswith(
        "insertion_node_release.toml")
    assert all(b > a for a, b in zip(force[1:first], force[2:first]))
    assert summary["puncture_depth_mm"] == pytest.approx(rows[first]["displacement_mm"])
    assert rows[first]["displacement_mm"] < 20.0
    # rupture: a drop of more than half the peak, and a crack that runs ahead of the tip
    assert force[first] < 0.5 * summary["peak_force_N"]
    assert rows[first]["crack_length_mm"] >= 2.0
    # penetration: the needle goes on into the crack and the force rises again
    assert len(rows) - first >= 3 and all(b > a for a, b in zip(force[first:], force[first + 1:]))
    assert summary["energy_balance_max_rel_error"] < 0.01
    assert summary["release_failures"] <= 2
    trials = summary["release_trials"]  # the shortcuts were used: most trials are estimates, most paths coarse
    assert trials["paths_4_substeps"] + trials["paths_16_substeps"] < trials["estimates"]
    assert trials["paths_4_substeps"] > trials["paths_16_substeps"]


@pytest.mark.serial
@pytest.mark.parametrize("crack", [[], ["--node-release"]], ids=["cohesive", "node-release"])
def test_regularisation_study_reports_each_variant(tmp_path, crack):
    """The stiffer contact is the cohesive crack's contact stiffness ratio x 4, or node release's penalty x 4."""
    args = insertion.parse_arguments(["--quick", "--depth-mm", "3", "--steps", "4", *crack])
    base = insertion.insert(args, 2.0, MPI.COMM_WORLD, lambda *a, **k: None)["summary"]
    study = insertion.regularisation_study(args, 2.0, base, MPI.COMM_WORLD, lambda *a, **k: None)
    assert set(study) == {"base", "channel_radius_halved", "mesh_halved", "penalty_quadrupled"}
    assert study["mesh_halved"]["dofs"] > 2 * study["base"]["dofs"]
    assert study["penalty_quadrupled"]["max_penetration_mm"] < study["base"]["max_penetration_mm"]
    for label in ("channel_radius_halved", "mesh_halved", "penalty_quadrupled"):
        change = study[label]["relative_change"]["force_at_max_depth_N"]
        assert change is not None and abs(change) > 1e-6, label  # each variant is a different model


def test_a_new_depth_keeps_the_files_rate_and_a_new_diameter_takes_gokgols_tip_and_toughness():
    base = Scenario.from_toml(insertion.SCENARIO)
    file_rate = base.loading.value[-1] / base.loading.end_time_s
    shallow = insertion.demo_scenario(insertion.parse_arguments(["--depth-mm", "10"]))
    assert shallow.loading.value[-1] == 10.0 and shallow.loading.end_time_s == pytest.approx(10.0 / file_rate)
    assert shallow.geometry.refine_depth_mm == 12.0
    slower = insertion.demo_scenario(insertion.parse_arguments(["--depth-mm", "10", "--rate-mm-s", "1"]))
    assert slower.loading.end_time_s == pytest.approx(10.0)
    wide = insertion.demo_scenario(insertion.parse_arguments([]), 4.0)
    assert (wide.tool.diameter_mm, wide.tool.tip_angle_deg, wide.fracture.toughness_J_m2) == (
        4.0, GOKGOL_TIP_ANGLE_DEG[4.0], GOKGOL_TOUGHNESS_J_M2[4.0])


def test_tip_cuts_cut_the_held_front_with_the_files_penalty_on_every_mesh():
    base = Scenario.from_toml(insertion.NODE_RELEASE_SCENARIO)
    cutting = insertion.demo_scenario(insertion.parse_arguments(["--tip-cuts", "--refine-size-mm", "0.25"]))
    assert cutting.fracture.tip_cuts and cutting.solver.contact.push_held_tissue
    assert cutting.solver.contact.penalty_length_mm == base.geometry.refine_size_mm
    assert cutting.geometry.refine_size_mm == 0.25
    assert not cutting.has_cohesive_crack  # --tip-cuts takes the node-release file
    plain = insertion.demo_scenario(insertion.parse_arguments(["--node-release"]))
    assert not plain.fracture.tip_cuts and plain.solver.contact.penalty_length_mm is None


def test_the_crack_model_options_go_with_their_model(capsys):
    """The default is the cohesive file; --node-release the other; each model's options are refused with the
    other, naming the option."""
    cohesive = insertion.demo_scenario(insertion.parse_arguments(["--critical-opening-mm", "0.2",
                                                                  "--contact-stiffness-ratio", "40",
                                                                  "--contact-smoothing-ratio", "0.4"]))
    assert cohesive.has_cohesive_crack
    assert (cohesive.fracture.critical_opening_mm, cohesive.fracture.contact_stiffness_ratio,
            cohesive.fracture.contact_smoothing_ratio) == (0.2, 40.0, 0.4)
    released = insertion.demo_scenario(insertion.parse_arguments(["--node-release", "--crack-increment-mm", "0.5"]))
    assert not released.has_cohesive_crack and released.fracture.increment_mm == 0.5
    for options, named in ((["--penalty-factor", "100"], "--penalty-factor"),
                           (["--crack-increment-mm", "0.5"], "--crack-increment-mm"),
                           (["--penalty-smoothing-mm", "0.002"], "--penalty-smoothing-mm"),
                           (["--node-release", "--contact-smoothing-ratio", "0.2"], "--contact-smoothing-ratio"),
                           (["--node-release", "--critical-opening-mm", "0.2"], "--critical-opening-mm"),
                           (["--node-release", "--contact-stiffness-ratio", "4"], "--contact-stiffness-ratio")):
        with pytest.raises(SystemExit):
            insertion.parse_arguments(options)
        assert f"error: {named} is the " in capsys.readouterr().err
        args = insertion.parse_arguments([])  # and demo_scenario itself refuses it, as the benchmarks call it
        args.scenario = insertion.NODE_RELEASE_SCENARIO if "--node-release" in options else insertion.SCENARIO
        setattr(args, named.lstrip("-").replace("-", "_"), float(options[-1]))
        with pytest.raises(ValueError, match=f"^{named} is the "):
            insertion.demo_scenario(args)


def test_channel_radius_must_be_inside_the_needle(capsys):
    with pytest.raises(SystemExit):
        insertion.parse_arguments(["--quick", "--channel-radius-mm", "1.0"])
    assert "--channel-radius-mm = 1 must be below the needle radius 1 mm" in capsys.readouterr().err
    args = insertion.parse_arguments(["--quick", "--channel-radius-mm", "1.2", "--needle-diameter-mm", "3"])
    with pytest.raises(ValueError, match="channel-radius-mm"):  # the check stands in demo_scenario too
        insertion.insert(args, 2.0, MPI.COMM_WORLD, lambda *a, **k: None)


@pytest.mark.parametrize("option", ["--channel-energy-fraction=1.5", "--penalty-factor=0", "--channel-radius-mm=-1",
                                    "--critical-opening-mm=0", "--node-release --scenario=x.toml"])
def test_bad_demo_options_name_the_option(option, capsys):
    with pytest.raises(SystemExit):
        insertion.parse_arguments(option.split())
    error = capsys.readouterr().err.strip().splitlines()[-1]  # the usage line above it names every option
    assert "error: " in error and option.split()[-1].split("=")[0] in error.partition("error: ")[2]
