"""Needle insertion into a half slab with node-release crack advance: phases, energy, trends, ranks."""

import re
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from liverfx import _compat
from liverfx.drivers.insertion import (ContactInsertion, ContactSettings, CrackSpec, InsertionLayout, SolverSettings,
                                       ToolPath)
from liverfx.geometry.shapes import rectangle
from liverfx.geometry.tools import Needle
from liverfx.materials.hyperelastic import NeoHookean
from liverfx.release import ReleaseSettings

THICKNESS_MM = 20.0
# Stiffer than liver so that rupture comes within a few mm on a coarse mesh (the physics is the same).
LAW = dict(shear_modulus_Pa=20000.0, bulk_modulus_Pa=2.0e6)


def insertion(comm, toughness_J_m2, depth_mm=9.0, steps=18, needle_mm=2.0, size_mm=1.0, contact=None,
              tip_cuts=False, progress=None, **release_options):
    width, height = 10.0, 16.0
    tagged = rectangle(0.0, 0.0, width, height, size_mm, comm=comm,
                       structured_cells=(int(width / size_mm), int(height / size_mm)))
    run = ContactInsertion(tagged, NeoHookean(**LAW), Needle.gokgol(needle_mm),
                           InsertionLayout("plane_strain", height, ["top", "left"], [("bottom", 0), ("bottom", 1)],
                                           thickness_mm=THICKNESS_MM, symmetry_factor=2.0),
                           crack=CrackSpec("left", toughness_J_m2, THICKNESS_MM, tip_cuts=tip_cuts),
                           contact=contact or ContactSettings(penalty_factor=1000.0),
                           solver=SolverSettings({"snes_linesearch_type": "bt"}),
                           release=ReleaseSettings(**release_options))
    rows = run.run(ToolPath((0.0, depth_mm), (0.0, depth_mm)), np.linspace(0.0, depth_mm, steps + 1)[1:],
                   progress=None if progress is None else (lambda row: progress(run, row)))
    return run, rows


@pytest.mark.parametrize("settings, field, value", [
    (lambda v: ContactSettings(penalty_factor=v), "penalty_factor", 0.0),
    (lambda v: ContactSettings(friction_coefficient=v), "friction_coefficient", -0.1),
    (lambda v: ContactSettings(slip_regularisation_mm=v), "slip_regularisation_mm", 0.0),
    (lambda v: ContactSettings(friction_groups=v), "friction_groups", "left"),
    (lambda v: SolverSettings(petsc_options=v), "petsc_options", {"-snes_rtol": 1e-8}),
    (lambda v: SolverSettings(max_cutbacks=v), "max_cutbacks", 1.5),
    (lambda v: InsertionLayout(v, 16.0, ["top"], []), "mode", "3d"),
    (lambda v: InsertionLayout("plane_strain", 16.0, ["top"], v), "fixed", [("bottom", 2)]),
    (lambda v: InsertionLayout("plane_strain", 16.0, ["top"], [], thickness_mm=v), "thickness_mm", -1.0),
])
def test_settings_name_the_field_and_the_value(settings, field, value):
    with pytest.raises(ValueError, match=rf": {field} must be .*, got {re.escape(repr(value))}"):
        settings(value)


@pytest.fixture(scope="module")
def runs():
    return {J: insertion(MPI.COMM_WORLD, J) for J in (110.0, 160.0)}


#: The tests of the ``runs`` fixture run on one rank (a minute and a half on two): the 2-rank run of the same
#: insertion, through its first releases, is test_two_ranks_give_the_serial_force_history.
ONE_RANK_RUNS = pytest.mark.serial


@ONE_RANK_RUNS
@pytest.mark.slow
def test_force_depth_shows_deformation_rupture_and_penetration(runs):
    run, rows = runs[110.0]
    force = np.array([r["force_N"] for r in rows])
    released = np.array([r["released_nodes"] for r in rows])
    first = int(np.argmax(released > 0))
    assert first > 2, "the tissue must first deform without cutting"
    assert np.all(np.diff(force[:first]) > 0), "force rises monotonically during deformation"
    peak = force[first - 1]
    assert force[first] < 0.8 * peak, "rupture comes with a force drop"
    assert released[-1] > released[first], "the crack keeps advancing during penetration"
    for row in rows:
        assert row["max_penetration_mm"] < 0.1 * 1.0  # well below the needle radius


@ONE_RANK_RUNS
@pytest.mark.slow
def test_energy_is_accounted_for_and_fracture_energy_is_J_times_area(runs):
    run, rows = runs[110.0]
    last = rows[-1]
    assert last["fracture_energy_Nmm"] == pytest.approx(110.0e-3 * THICKNESS_MM * last["crack_length_mm"],
                                                        rel=1e-12)
    # Released energy pays for fracture (with a non-negative surplus carried on).
    assert -last["constraint_work_Nmm"] >= last["fracture_energy_Nmm"] * (1 - 1e-12)
    assert run.crack.surplus_Nmm >= 0
    before = [r for r in rows if r["released_nodes"] == 0]
    for row in before[2:]:  # the trapezoidal tool work is first-order accurate in the very first steps
        assert row["energy_balance_rel_error"] < 0.01


@ONE_RANK_RUNS
@pytest.mark.slow
def test_the_crack_loop_shortcuts_change_no_decision(runs):
    """The calibrated one-substep prescreen and the 4-substep paths only save work: without them (every trial
    solved as a full 16-substep path) the same nodes are released at the same steps and the forces agree."""
    from liverfx.release import COARSE_RELEASE_SUBSTEPS, RELEASE_PATH_TOLERANCE

    run, rows = runs[110.0]
    plain, plain_rows = insertion(MPI.COMM_WORLD, 110.0, release_prescreen=0.0)

    def at_output_times(rows):
        # The runs split different intervals near rupture (their ratios differ); an accepted release advances
        # the time by release_fraction x dt, so an output row is within a few 1e-3 s of its 0.5 s mark.
        return [r for r in rows if abs(r["time_s"] * 2 - round(r["time_s"] * 2)) < 0.02]

    rows, plain_rows = at_output_times(rows), at_output_times(plain_rows)
    assert len(rows) == len(plain_rows) == 18
    assert [r["released_nodes"] for r in rows] == [r["released_nodes"] for r in plain_rows]
    assert np.allclose([r["force_N"] for r in rows], [r["force_N"] for r in plain_rows], rtol=1e-5, atol=1e-8)
    trials = run.release_controller.trial_log
    solved = [t for t in trials if t.freed_Nmm is not None]
    assert len(solved) < len(trials), "the prescreen skipped some paths"
    for trial in solved:  # a coarse path was kept only when it agreed with one trapezoid over it
        if trial.substeps == COARSE_RELEASE_SUBSTEPS:
            assert abs(trial.freed_Nmm - trial.one_trapezoid_Nmm) <= 15 * RELEASE_PATH_TOLERANCE * trial.cost_Nmm
    # which the estimate approximates: a one-substep solve to the same end
    estimated = [t for t in solved if t.estimated]
    assert estimated and all(abs(t.estimate_Nmm - t.one_trapezoid_Nmm) <= 1e-6 * t.cost_Nmm for t in estimated)


@ONE_RANK_RUNS
@pytest.mark.slow
def test_the_rows_count_every_newton_iteration_of_the_run(runs):
    # trial releases undone, failed solves and cut-backs included (test_stepper makes a step fail and cut back)
    run, rows = runs[110.0]
    assert sum(r["newton_iterations"] for r in rows) == run.stepper.solver.timings.newton_iterations


@ONE_RANK_RUNS
@pytest.mark.slow
def test_larger_toughness_delays_rupture_and_raises_the_peak(runs):
    def rupture(rows):
        released = np.array([r["released_nodes"] for r in rows])
        first = int(np.argmax(released > 0))
        return rows[first]["depth_mm"], max(r["force_N"] for r in rows[:first + 1])

    depth_low, peak_low = rupture(runs[110.0][1])
    depth_high, peak_high = rupture(runs[160.0][1])
    assert depth_high > depth_low
    assert peak_high > peak_low


def test_a_diverging_release_estimate_is_halved_fewer_times_than_a_path(monkeypatch):
    """A failed one-substep estimate ends the step's trials as a failed path does, so it is halved only
    MAX_ESTIMATE_HALVINGS times, a path's substeps MAX_RELEASE_HALVINGS times. Every release solve is made to
    diverge here."""
    from liverfx.drivers import insertion as driver
    from liverfx.solve.snes import SolverDivergedError
    from liverfx.solve.stepper import Stepper

    failed_attempts = []
    attempt = Stepper.attempt

    def diverging_release(self, t_start, dt):
        if self.solver._extra_load_on:
            failed_attempts.append(t_start)
            raise SolverDivergedError("release", -5, 2, 1.0)
        return attempt(self, t_start, dt)

    monkeypatch.setattr(Stepper, "attempt", diverging_release)
    run, rows = insertion(MPI.COMM_WORLD, 60.0, depth_mm=4.0, steps=8)
    assert run.release_failures and rows[-1]["released_nodes"] == 0
    assert driver.MAX_ESTIMATE_HALVINGS < driver.MAX_RELEASE_HALVINGS
    assert len(failed_attempts) == len(run.release_failures) * (driver.MAX_ESTIMATE_HALVINGS + 1)

    failed_attempts.clear()
    run, rows = insertion(MPI.COMM_WORLD, 60.0, depth_mm=4.0, steps=8, release_prescreen=0.0)  # paths only
    assert run.release_failures
    assert len(failed_attempts) == len(run.release_failures) * (driver.MAX_RELEASE_HALVINGS + 1)


def test_held_tissue_pushed_along_the_path_makes_the_force_before_rupture_independent_of_the_penalty():
    """The sharp tip meets the held symmetry line on its apex. Through the tool's own distance the held nodes
    above the apex are pushed sideways, into the constraint, and only the penalty keeps the tip from passing:
    4 times the penalty raises the force at 4 mm by about 11 %. Pushed along the path (exact contact's
    direction), 0.5 % (measured; J is too large for any rupture)."""
    ratios = {}
    for push in (False, True):
        forces = [insertion(MPI.COMM_WORLD, 1e6, depth_mm=4.0, steps=8,
                            contact=ContactSettings(penalty_factor=factor, push_held_tissue=push))[1][-1]["force_N"]
                  for factor in (1000.0, 4000.0)]
        ratios[push] = forces[1] / forces[0]
    assert abs(ratios[True] - 1.0) < 0.02
    assert ratios[False] > 1.05
    with pytest.raises(ValueError, match="push_held_tissue"):
        ContactSettings(push_held_tissue="yes")


def test_a_station_let_go_under_the_held_line_starts_its_release_path_in_equilibrium():
    """Pushed along the path, the held front carries the tip's push in its free (axial) component, not in the
    held one. A release lets the station go: the load relaxed along its path must be the whole force that held
    it, or the path starts with the push missing and the energy that push stored is never counted as freed.
    Friction that starts on the freed faces is not part of that load, and stays out of the path's reference too
    (its work is friction's); a path undone leaves the books as they were."""
    for friction in (0.0, 0.3):
        run, _ = insertion(MPI.COMM_WORLD, 1e6, depth_mm=1.5, steps=3,
                           contact=ContactSettings(penalty_factor=1000.0, push_held_tissue=True,
                                                   friction_coefficient=friction))
        solver, ledger = run.stepper.solver, run.ledger
        state = _compat.petsc_vec(run.stepper.problem.unknown).copy()
        residual = state.duplicate()

        def residual_norm():
            solver._assemble_residual(None, state, residual)
            return residual.norm()

        converged = residual_norm()
        reference = ledger._previous[1].array.copy()
        penalty_before = run.contact.penalty_energy_Nmm()
        push_before = run.contact.normal_forces_N()
        token, snapshot, load = run._begin_release()
        change = run.contact.normal_forces_N() - push_before
        unbalanced = residual_norm()
        solver.set_extra_load(load, scale=1.0)
        balanced = residual_norm()
        solver.clear_extra_load()
        # the push on the freed stations is gone from the contact, and booked as the path's constraint work
        lost = penalty_before - run.contact.penalty_energy_Nmm()
        booked = -ledger._pending["sum"]["constraint_work_Nmm"]
        assert np.array_equal(ledger._previous[1].array, reference + change)
        run._undo_release(token, snapshot)
        assert np.array_equal(ledger._previous[1].array, reference)
        assert residual_norm() == pytest.approx(converged, rel=1e-6, abs=1e-12)
        assert lost > 0 and booked == pytest.approx(lost, rel=1e-12)
        assert unbalanced > 1e3 * max(converged, 1e-12)
        if friction == 0.0:
            assert balanced < 1e-6 * unbalanced
        else:  # what is left is the friction that starts on the freed faces
            assert 1e-6 * unbalanced < balanced < unbalanced


def test_two_ranks_give_the_serial_force_history():
    comm = MPI.COMM_WORLD
    if comm.size == 1:
        pytest.skip("compares COMM_WORLD with COMM_SELF: run under mpirun -n 2")
    # a lower J than the fixture's, so that the crack advances by 4 mm (first at 3.4 mm)
    _, parallel = insertion(comm, 60.0, depth_mm=4.0, steps=8)
    _, serial = insertion(MPI.COMM_SELF, 60.0, depth_mm=4.0, steps=8)
    f_par = np.array([r["force_N"] for r in parallel])
    f_ser = np.array([r["force_N"] for r in serial])
    assert parallel[-1]["released_nodes"] > 1
    assert [r["released_nodes"] for r in parallel] == [r["released_nodes"] for r in serial]
    assert np.allclose(f_par, f_ser, rtol=1e-6, atol=1e-9)


def test_two_ranks_cut_where_one_does():
    """The cutting tip's push is summed over ranks, and the cut substeps placed from it: the same rows."""
    comm = MPI.COMM_WORLD
    if comm.size == 1:
        pytest.skip("compares COMM_WORLD with COMM_SELF: run under mpirun -n 2")
    contact = ContactSettings(penalty_factor=1000.0, push_held_tissue=True)
    histories = [insertion(c, 100.0, depth_mm=4.0, steps=8, tip_cuts=True, contact=contact)[1]
                 for c in (comm, MPI.COMM_SELF)]
    parallel, serial = histories
    assert parallel[-1]["released_nodes"] >= 2
    for key in ("depth_mm", "released_nodes"):
        assert np.allclose([r[key] for r in parallel], [r[key] for r in serial], rtol=1e-9)
    assert np.allclose([r["force_N"] for r in parallel], [r["force_N"] for r in serial], rtol=1e-6, atol=1e-9)


@pytest.fixture(scope="module")
def plane_crack():
    from liverfx.verification import plane_crack_penetration

    return plane_crack_penetration(1.0)


@pytest.mark.serial
def test_steady_frictionless_penetration_costs_J_times_thickness(plane_crack):
    assert plane_crack["mean_penetration_force_N"] == pytest.approx(plane_crack["fracture_force_N"], rel=0.10)
    assert plane_crack["energy_balance_max_rel_error"] < 0.01


@pytest.mark.serial
def test_plane_crack_penetration_keeps_its_stored_figures(plane_crack, stored_figures):
    stored_figures("plane_crack_penetration", "1.0", plane_crack)


def test_a_round_probe_on_a_coarse_mesh_pushes_the_tissue_instead_of_passing_through_it():
    """On this mesh the third 1 mm step used to converge with the surface slipped around the probe: 2.9 mm of it
    inside the 3 mm probe, the force falling to 0 and staying there. That state is now refused and cut back."""
    from pathlib import Path

    import liverfx
    from liverfx.drivers.insertion import PASS_THROUGH_FRACTION
    from liverfx.scenario import Scenario

    demos = Path(__file__).resolve().parents[1] / "demos"
    scenario = Scenario.from_toml(demos / "gokgol_indentation.toml").with_changes({
        "geometry.mesh_size_mm": 8.0, "geometry.refine_size_mm": 2.0, "tool.friction_coefficient": 0.0,
        "loading.time_s": [0.0, 20.0], "loading.value": [0.0, 5.0], "loading.steps": 5})
    model = liverfx.prepare(scenario)
    force = model.evaluate().force_N
    assert np.all(np.diff(force) > 0), force
    assert max(r["max_penetration_mm"] for r in model.prepared.rows) < PASS_THROUGH_FRACTION * 3.0


# -- the augmented Lagrangian through a scenario -----------------------------------------------------------------
NEEDLE_PRESSING_A_SLAB = {
    "title": "needle pressing a half slab, no crack",
    "geometry": {"kind": "plane_slab", "mode": "plane_strain", "width_mm": 20.0, "height_mm": 16.0,
                 "thickness_mm": 20.0, "mesh_size_mm": 1.0, "structured": True, "half": True},
    "material": {"model": "neo_hookean", "shear_modulus_Pa": 20000.0, "bulk_modulus_Pa": 2.0e6},
    "tool": {"kind": "needle", "diameter_mm": 2.0},
    "fracture": {"enabled": False},
    "loading": {"time_s": [0.0, 1.5], "value": [0.0, 1.5], "steps": 3},
}


def pressing(contact: dict, folder, **options):
    from liverfx.drivers.run import run_scenario
    from liverfx.scenario import Scenario

    spec = {**NEEDLE_PRESSING_A_SLAB, "solver": {"contact": contact}}
    name = "-".join(f"{key}={value}" for key, value in contact.items())
    return run_scenario(Scenario.from_dict(spec, source="pressing.toml"), out_dir=folder / name,
                        **{"checkpoint_every": 0, **options})


def test_the_augmented_contact_holds_its_tolerance_and_the_force_does_not_depend_on_the_penalty(tmp_path):
    """The needle's sharp tip meets the surface at the node on the symmetry line: the augmented contact, integrated
    at the nodes, pushes that node down with the tip, whatever the penalty. (The pure penalty, integrated at Gauss
    points, lets the tip slip in between them: no force at 0.5 and 1 mm here.)"""
    folder = Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))
    tolerance = 0.002
    forces = {}
    for scale in (100.0, 1000.0):
        result = pressing({"penalty_scale": scale, "augmentations": 30, "penetration_tolerance_mm": tolerance},
                          folder)
        assert result.summary["status"] == "completed"
        assert all(r["max_penetration_mm"] <= tolerance for r in result.rows)
        assert result.summary["penetration_within_tolerance"]
        assert result.summary["energy_balance_max_rel_error"] < 0.01
        forces[scale] = np.array([r["force_N"] for r in result.rows])
    assert np.all(forces[1000.0] > 0.2)
    assert np.allclose(forces[100.0], forces[1000.0], rtol=0.02)  # the penetrations differ by up to the tolerance


def test_an_augmented_insertion_killed_midway_resumes_to_the_uninterrupted_history(tmp_path):
    from test_resume import Killed, assert_same_history

    folder = Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))
    contact = {"penalty_scale": 1000.0, "augmentations": 30, "penetration_tolerance_mm": 0.002}
    whole = pressing(contact, folder / "whole").rows

    def die_after_the_second_step(row):
        if row["time_s"] > 1.01:
            raise Killed

    with pytest.raises(Killed):
        pressing(contact, folder / "killed", checkpoint_every=1, progress=die_after_the_second_step)
    resumed = pressing(contact, folder / "killed", checkpoint_every=1, resume=True)
    assert resumed.summary["resumed"]
    assert_same_history(resumed.rows, whole)


def test_the_tip_cuts_the_held_front_where_its_push_reaches_the_cutting_force_whatever_the_step():
    """With tip_cuts the tip cuts the held front when its push along the path reaches J x the crack area per mm
    (2 N here, a toughness at which no release pays by its freed energy alone): each cut at that push to 1e-3,
    the push below it after every step's crack loop, and the steps split so that the cuts and the peaks before
    them do not move with the step (12 or 24 steps: measured 5e-4 mm and 0.14 %). The energy balance closes."""
    toughness = 100.0
    contact = ContactSettings(penalty_factor=1000.0, push_held_tissue=True)
    results = {}
    for steps in (12, 24):
        pushes = []
        run, rows = insertion(MPI.COMM_WORLD, toughness, depth_mm=6.0, steps=steps, tip_cuts=True, contact=contact,
                              progress=lambda run, row: pushes.append(run.held_push_N()))
        cut_force = run.cut_force_N()
        assert cut_force == pytest.approx(toughness * 1e-3 * THICKNESS_MM)
        cuts = run.crack.releases
        assert len(cuts) >= 3 and not run.release_failures
        for cut in cuts:
            assert cut["cut_push_N"] == pytest.approx(cut_force, rel=1e-3)
            # the freed energy goes into the ledger: integrated over the full path, not a decision's coarse one
            assert cut["path_substeps"] == run.release_controller.settings.release_substeps
            assert cut["freed_Nmm"] < cut["cost_Nmm"]  # the energy rule alone would not have released it
        assert max(pushes) < cut_force
        # the row before each cut holds the peak: its push within 1 % below the cutting force
        for before, after in zip(rows, rows[1:]):
            if after["released_nodes"] > before["released_nodes"]:
                assert pushes[rows.index(before)] > 0.99 * cut_force
        final_work = rows[-1]["tool_work_Nmm"]
        assert max(r["energy_balance_rel_error"] for r in rows if r["tool_work_Nmm"] > 0.01 * final_work) < 0.01
        results[steps] = ([c["depth_mm"] for c in cuts], max(r["force_N"] for r in rows))
    (depths_12, peak_12), (depths_24, peak_24) = results[12], results[24]
    assert len(depths_12) == len(depths_24)
    assert np.allclose(depths_12, depths_24, atol=0.01)
    assert peak_24 == pytest.approx(peak_12, rel=0.01)


def test_the_tip_cuts_only_with_the_held_line_it_pushes():
    with pytest.raises(ValueError, match="tip_cuts .* needs contact.push_held_tissue"):
        insertion(MPI.COMM_WORLD, 100.0, depth_mm=0.5, steps=1, tip_cuts=True)
