"""The cohesive crack path (liverfx.cohesive): the law against its closed form, and a needle wedging open the half
slab's symmetry line: energy, irreversibility through a retraction, ranks, and the scenario's keys."""

import importlib
import math

import numpy as np
import pytest
from mpi4py import MPI
from scipy.integrate import quad

from liverfx.cohesive import (MAX_UPDATE_EXTRAPOLATION, UPDATE_EXTRAPOLATION_SHARE, BilinearCohesiveLaw,
                              CohesiveSpec, dissipated_energy_N_mm, secant_stiffness_N_mm3, stored_energy_N_mm,
                              traction_MPa)
from liverfx.drivers.insertion import ContactInsertion, ContactSettings, InsertionLayout, SolverSettings, ToolPath
from liverfx.geometry.shapes import rectangle
from liverfx.geometry.tools import Needle
from liverfx.materials.hyperelastic import NeoHookean
from liverfx.scenario import Scenario, ScenarioError

LAW = BilinearCohesiveLaw(fracture_energy_N_mm=0.4, critical_opening_mm=0.25)
NUMBERS = (LAW.peak_traction_MPa, LAW.elastic_opening_mm, LAW.critical_opening_mm)


def test_the_law_peaks_at_the_elastic_opening_softens_to_zero_and_unloads_along_the_secant():
    sigma, d0, dc = NUMBERS
    assert sigma == pytest.approx(2 * 0.4 / 0.25) and d0 == pytest.approx(0.025)
    assert traction_MPa(d0, d0, *NUMBERS) == pytest.approx(sigma)
    middle = 0.5 * (d0 + dc)
    assert traction_MPa(middle, middle, *NUMBERS) == pytest.approx(0.5 * sigma)
    assert traction_MPa(dc, dc, *NUMBERS) == 0.0 and traction_MPa(0.3, 0.3, *NUMBERS) == 0.0
    # unloading from the history h: back to the origin along envelope(h) / h
    assert traction_MPa(0.5 * middle, middle, *NUMBERS) == pytest.approx(0.25 * sigma)
    # closing meets the initial stiffness whatever the damage (a cut face's contact)
    assert traction_MPa(-0.01, 0.2, *NUMBERS) == pytest.approx(-0.01 * sigma / d0)
    assert secant_stiffness_N_mm3(0.0, *NUMBERS) == pytest.approx(LAW.initial_stiffness_N_mm3)


@pytest.mark.parametrize("history_mm", [0.01, 0.025, 0.05, 0.1375, 0.2, 0.2499, 0.25, 0.4])
def test_the_dissipated_energy_is_the_work_to_the_history_less_what_the_secant_gives_back(history_mm):
    work, _ = quad(lambda d: traction_MPa(d, d, *NUMBERS), 0.0, history_mm, points=[LAW.elastic_opening_mm],
                   epsabs=1e-13)
    given_back = 0.5 * traction_MPa(history_mm, history_mm, *NUMBERS) * history_mm
    assert dissipated_energy_N_mm(history_mm, *NUMBERS) == pytest.approx(work - given_back, abs=1e-12)
    if history_mm >= LAW.critical_opening_mm:
        assert dissipated_energy_N_mm(history_mm, *NUMBERS) == pytest.approx(LAW.fracture_energy_N_mm)


def test_the_stored_and_dissipated_energies_are_the_tractions_work_along_any_path_of_the_law():
    """Open to 0.15 mm (softening), close to -0.01 mm (the initial stiffness), open again to 0.2 mm: at every
    point of the path the traction's work so far is the stored energy at the opening and history there plus the
    dissipated energy of the history."""
    sigma, d0, dc = NUMBERS
    path = np.concatenate([np.linspace(0.0, 0.15, 3001), np.linspace(0.15, -0.01, 3001)[1:],
                           np.linspace(-0.01, 0.2, 3001)[1:]])
    history = np.maximum.accumulate(np.maximum(path, 0.0))
    traction = np.array([traction_MPa(d, h, *NUMBERS) for d, h in zip(path, history)])
    work = np.concatenate([[0.0], np.cumsum(0.5 * (traction[1:] + traction[:-1]) * np.diff(path))])
    energy = np.array([stored_energy_N_mm(d, h, *NUMBERS) + dissipated_energy_N_mm(h, *NUMBERS)
                       for d, h in zip(path, history)])
    assert np.max(np.abs(work - energy)) < 1e-6 * LAW.fracture_energy_N_mm
    assert stored_energy_N_mm(0.15, 0.15, *NUMBERS) > 0.0 and stored_energy_N_mm(0.3, 0.3, *NUMBERS) == 0.0
    assert stored_energy_N_mm(-0.01, 0.2, *NUMBERS) == pytest.approx(0.5 * sigma / d0 * 1e-4)


@pytest.mark.parametrize("field, value", [("fracture_energy_N_mm", 0.0), ("critical_opening_mm", -1.0),
                                          ("elastic_opening_fraction", 1.0)])
def test_a_bad_law_names_its_field(field, value):
    numbers = {"fracture_energy_N_mm": 0.4, "critical_opening_mm": 0.25, field: value}
    with pytest.raises(ValueError, match=rf"{field} must"):
        BilinearCohesiveLaw(**numbers)


THICKNESS_MM = 20.0
J_J_M2 = 110.0


def slit(comm, times_s, depths_mm, outputs_s, *, size_mm=1.0, progress=None, smoothing_ratio=None,
         contact=None):
    """The half slab of tests/test_insertion.py, its symmetry line held by the cohesive law (J = 110 J/m^2,
    critical opening 0.25 mm) and the 2 mm needle driven along (times_s, depths_mm); the contact smoothed over
    ``smoothing_ratio`` times its penetration at the law's strength (None: CohesiveSpec's default)."""
    smoothing = {} if smoothing_ratio is None else {"contact_smoothing_ratio": smoothing_ratio}
    width, height = 10.0, 16.0
    tagged = rectangle(0.0, 0.0, width, height, size_mm, comm=comm,
                       structured_cells=(int(width / size_mm), int(height / size_mm)))
    run = ContactInsertion(tagged, NeoHookean(shear_modulus_Pa=20000.0, bulk_modulus_Pa=2.0e6), Needle.gokgol(2.0),
                           InsertionLayout("plane_strain", height, ["top", "left"], [("bottom", 0), ("bottom", 1)],
                                           thickness_mm=THICKNESS_MM, symmetry_factor=2.0),
                           cohesive=CohesiveSpec("left", J_J_M2, THICKNESS_MM, critical_opening_mm=0.25,
                                                 **smoothing),
                           contact=contact if contact is not None else ContactSettings(),
                           solver=SolverSettings({"snes_linesearch_type": "bt"}))
    rows = run.run(ToolPath(tuple(times_s), tuple(depths_mm)), outputs_s,
                   progress=None if progress is None else (lambda row: progress(run, row)))
    return run, rows


@pytest.fixture(scope="module")
def double_insertion():
    """In to 9 mm, out, in again along the cut (36 output steps), the history after every row."""
    histories = []
    run, rows = slit(MPI.COMM_WORLD, (0.0, 9.0, 18.0, 27.0), (0.0, 9.0, 0.0, 9.0), np.linspace(0.0, 27.0, 55)[1:],
                     progress=lambda run, row: histories.append(run.cohesive.max_opening.x.array.copy()))
    return run, rows, histories


def test_the_needle_wedges_the_slit_open_and_the_energy_balance_closes(double_insertion):
    run, rows, _ = double_insertion
    first = rows[:18]
    force = np.array([r["force_N"] for r in first])
    opened = [r["released_nodes"] for r in first]
    rupture = next(i for i, n in enumerate(opened) if n > 0)
    assert rupture > 4 and np.all(np.diff(force[:rupture]) > 0), "the slit first deforms without opening"
    assert force[rupture] < force[rupture - 1], "the first opening drops the force"
    assert first[-1]["crack_length_mm"] > 3.0
    final_work = rows[-1]["tool_work_Nmm"]
    assert max(r["energy_balance_rel_error"] for r in rows if r["tool_work_Nmm"] >= 0.01 * final_work) < 1e-2


def test_the_slit_dissipates_J_per_area_opened(double_insertion):
    run, rows, _ = double_insertion
    cost_per_mm = J_J_M2 * 1e-3 * THICKNESS_MM
    dissipated, opened = rows[-1]["fracture_energy_Nmm"], rows[-1]["crack_length_mm"]
    zone = run.cohesive.process_zone_mm()
    assert dissipated == pytest.approx(run.cohesive.dissipated_Nmm())
    assert cost_per_mm * opened <= dissipated <= cost_per_mm * (opened + zone) * (1 + 1e-9)


def test_the_faces_stored_energy_is_half_its_traction_times_its_opening(double_insertion):
    """The law is secant-linear on opening and linear on closing, so at any opening and history the face's elastic
    energy is T delta / 2: the assembled energy against the traction form the residual uses, after the slit was
    cut, retracted and cut again (softened, opened and closed points)."""
    import dolfinx.fem

    from liverfx.forms import compile_form

    wall = double_insertion[0].cohesive
    opening = wall.problem.unknown[wall.component]
    half_work = compile_form(0.5 * wall.traction * opening * wall.problem.kinematics.weight * wall.ds)
    expected = wall.symmetry_factor * MPI.COMM_WORLD.allreduce(dolfinx.fem.assemble_scalar(half_work), op=MPI.SUM)
    assert expected > 0.0
    assert wall.stored_energy_Nmm() == pytest.approx(expected, rel=1e-10)


def test_the_crack_to_draw_is_the_opened_vertices_from_the_mouth_down(double_insertion):
    run, rows, _ = double_insertion
    points = run.cohesive.opened_points_mm()
    assert len(points) == rows[-1]["released_nodes"] > 3
    assert np.all(points[:, 0] == 0.0) and points[0, 1] == pytest.approx(16.0)
    assert np.allclose(np.diff(points[:, 1]), -1.0), "the opened vertices are one element apart, none missing"
    assert 16.0 - points[-1, 1] == pytest.approx(rows[-1]["crack_length_mm"], abs=1.0)


def test_the_cut_survives_the_retraction_and_the_second_insertion_needs_less_force(double_insertion):
    run, rows, histories = double_insertion
    for before, after in zip(histories, histories[1:]):
        assert np.all(after >= before - 1e-12), "the damage never heals"
    first, out, second = rows[:18], rows[18:36], rows[36:]
    assert out[-1]["depth_mm"] == pytest.approx(0.0)
    assert abs(out[-1]["force_N"]) < 1e-3 * max(r["force_N"] for r in first)
    assert second[-1]["crack_length_mm"] >= first[-1]["crack_length_mm"]
    peak = max(r["force_N"] for r in first)
    # along the cut the needle meets no cohesive resistance: below the first insertion's peak everywhere
    assert max(r["force_N"] for r in second if r["depth_mm"] < first[-1]["depth_mm"] - 3.0) < 0.5 * peak


def test_two_ranks_open_the_slit_where_one_does():
    comm = MPI.COMM_WORLD
    if comm.size == 1:
        pytest.skip("compares COMM_WORLD with COMM_SELF: run under mpirun -n 2")
    runs = [slit(c, (0.0, 7.0), (0.0, 7.0), np.linspace(0.0, 7.0, 15)[1:]) for c in (comm, MPI.COMM_SELF)]
    parallel, serial = (rows for _, rows in runs)
    assert np.array_equal(runs[0][0].cohesive.opened_points_mm(), runs[1][0].cohesive.opened_points_mm())
    assert parallel[-1]["released_nodes"] >= 2
    assert [r["released_nodes"] for r in parallel] == [r["released_nodes"] for r in serial]
    for key in ("force_N", "crack_length_mm", "fracture_energy_Nmm"):
        assert np.allclose([r[key] for r in parallel], [r[key] for r in serial], rtol=1e-6, atol=1e-9), key


# -- the scenario's keys -------------------------------------------------------------------------------------------

def demo_file():
    """The main demo's insertion with node release (the cohesive tests below change it to the cohesive law)."""
    from liverfx.demos import insertion

    return Scenario.from_toml(insertion.NODE_RELEASE_SCENARIO)


COHESIVE = {"fracture.model": "cohesive", "solver.contact.penalty_scale": None,
            **{f"fracture.{key}": None for key in ("increment_mm", "release_substeps", "release_ratio_step",
                                                   "tip_cuts")}}


def test_the_main_demo_is_its_node_release_file_with_the_cohesive_law():
    """The two shipped insertions differ in their crack model only: the same tissue, needle, mesh and loading."""
    from liverfx.demos import insertion

    main = Scenario.from_toml(insertion.SCENARIO)
    assert main.has_cohesive_crack and not demo_file().has_cohesive_crack
    assert main == demo_file().with_changes({**COHESIVE, "title": main.title, "output.dir": main.output.dir})


def elastic_withdrawal(smoothing_ratio: float | None = None):
    """The main demo's tissue without its Prony series, a cut of 8 mm opened by the cohesive law's precut, the
    needle driven 8 mm in along it and out again (coarse: refine 1 mm, 32 output steps), the contact smoothed over
    ``smoothing_ratio`` times its penetration at the law's strength (None: the default; 0: the plain penalty)."""
    from liverfx.demos import insertion
    from liverfx.model import Model

    changes = {"material.viscous": False, "material.prony": None, "fracture.precut_mm": 8.0,
               "geometry.refine_size_mm": 1.0, "geometry.refine_depth_mm": 10.0,
               "loading.time_s": [0.0, 8.0 / 3.0, 16.0 / 3.0], "loading.value": [0.0, 8.0, 0.0], "loading.steps": 32}
    if smoothing_ratio is not None:
        changes["fracture.contact_smoothing_ratio"] = smoothing_ratio
    return Model(Scenario.from_toml(insertion.SCENARIO).with_changes(changes)).evaluate().rows


def test_an_elastic_tissue_closes_onto_the_withdrawn_cone_in_few_newton_iterations():
    """Withdrawn, an elastic tissue closes onto the receding cone with every cut face node just touching it: on
    the plain penalty's kink there this retraction took 19937 Newton iterations (124 s), with the default smoothing
    1059 (8 s). The tissue returns to rest, giving back the tool's work, and the energy balance closes."""
    rows = elastic_withdrawal()
    assert rows[-1]["depth_mm"] == pytest.approx(0.0)
    assert sum(r["newton_iterations"] for r in rows) < 3000
    peak = max(abs(r["force_N"]) for r in rows)
    assert abs(rows[-1]["force_N"]) < 1e-3 * peak
    # the balance against the most work the tool did: withdrawn, the tool takes most of it back
    top_work = max(r["tool_work_Nmm"] for r in rows)
    assert rows[-1]["tool_work_Nmm"] < 0.1 * top_work
    assert max(abs(r["balance_error_Nmm"]) for r in rows) < 0.02 * top_work


def test_a_cohesive_scenario_reads_back_from_its_own_file():
    scenario = demo_file().with_changes(COHESIVE)
    assert scenario.fracture.model == "cohesive" and scenario.fracture.critical_opening_mm == 0.25
    again = Scenario.from_dict(scenario.to_dict(), source="resolved")
    assert again.fracture == scenario.fracture and again.solver.contact == scenario.solver.contact
    assert "push_held_tissue" not in scenario.to_dict()["solver"].get("contact", {})
    assert "increment_mm" not in scenario.to_dict()["fracture"]


@pytest.mark.parametrize("changes, where", [
    ({"fracture.increment_mm": 0.5}, "[fracture] increment_mm has no effect with model = \"cohesive\""),
    ({"solver.contact.penalty_scale": 1000.0}, "[solver.contact] penalty_scale has no effect with [fracture] model"),
    ({"solver.contact.augmentations": 30}, "[solver.contact] augmentations has no effect with [fracture] model"),
    ({"solver.contact.push_held_tissue": True}, "[solver.contact] push_held_tissue has no effect"),
    ({"solver.contact.penalty_smoothing_mm": 0.002}, "[solver.contact] penalty_smoothing_mm has no effect with "
                                                     "[fracture] model = \"cohesive\": the penalty is [fracture] "
                                                     "contact_stiffness_ratio x the cohesive law's initial stiffness, "
                                                     "smoothed over [fracture] contact_smoothing_ratio"),
    ({"fracture.contact_smoothing_ratio": -1.0}, "[fracture] contact_smoothing_ratio must be"),
    ({"fracture.model": "glue"}, "[fracture] model must be one of node_release, cohesive"),
])
def test_a_cohesive_scenario_refuses_the_node_release_keys(changes, where):
    with pytest.raises(ScenarioError, match=re_escape(where)):
        demo_file().with_changes({**COHESIVE, **changes})


def test_the_node_release_model_refuses_the_cohesive_keys():
    with pytest.raises(ScenarioError, match=re_escape("[fracture] critical_opening_mm has no effect with model = "
                                                      "\"node_release\"")):
        demo_file().with_changes({"fracture.critical_opening_mm": 0.2})


def test_an_opening_the_needle_cannot_reach_is_refused_when_the_model_is_built():
    from liverfx.model import Model

    scenario = demo_file().with_changes({**COHESIVE, "fracture.critical_opening_mm": 0.9})
    reach = 1.0 - scenario.geometry.channel_radius_mm
    with pytest.raises(ScenarioError, match=re_escape(f"[fracture] critical_opening_mm must be below the needle radius "
                                                      f"minus the channel radius ({reach:g} mm)")):
        Model(scenario)


def re_escape(text):
    import re

    return re.escape(text)


def test_the_face_area_per_length_is_the_channel_walls_circumference():
    """On the axisymmetric block the modelled face is the channel wall: 2 pi r0 of face per mm, so the law's G is
    J x pi d / (2 pi r0) and a fully opened mm dissipates J pi d."""
    from liverfx.model import Model

    scenario = demo_file().with_changes({**COHESIVE, "geometry.refine_size_mm": 1.0, "geometry.mesh_size_mm": 6.0})
    wall = Model(scenario).prepared.driver.insertion.cohesive
    r0 = scenario.geometry.channel_radius_mm
    assert wall.face_area_per_length_mm == pytest.approx(2 * math.pi * r0, rel=1e-9)
    assert wall.law.fracture_energy_N_mm == pytest.approx(scenario.fracture.toughness_J_m2 * 1e-3 * 2.0 / (2 * r0))


def test_an_update_whose_solve_failed_is_taken_again_shorter_and_grows_back():
    from liverfx.cohesive import MIN_UPDATE_STEP_FRACTION, UPDATE_STEP_FRACTION

    run, _ = slit(MPI.COMM_WORLD, (0.0, 0.5), (0.0, 0.5), [0.5])
    wall = run.cohesive
    fractions = [wall._step_fraction]
    while wall.shorten_update():
        fractions.append(wall._step_fraction)
    assert fractions[0] == UPDATE_STEP_FRACTION and fractions[-1] == MIN_UPDATE_STEP_FRACTION
    assert all(b == pytest.approx(max(a / 4, MIN_UPDATE_STEP_FRACTION)) for a, b in zip(fractions, fractions[1:]))
    wall.update_converged()
    assert wall._step_fraction == pytest.approx(2 * MIN_UPDATE_STEP_FRACTION)
    wall.rollback()  # a failed attempt starts the next with whole updates
    assert wall._step_fraction == UPDATE_STEP_FRACTION
    # the next update moves a softening history by at most that share of delta_c
    h = wall.max_opening.x.array[wall._path_dofs].copy()
    wall.problem.unknown.x.array[wall._parent[wall._path_dofs]] = 0.2  # every face opened 0.2 mm
    wall.augment()
    moved = wall.max_opening.x.array[wall._path_dofs] - np.maximum(h, wall.law.elastic_opening_mm)
    assert moved.max() <= UPDATE_STEP_FRACTION * wall.law.critical_opening_mm * (1 + 1e-12)


def slit_to_6mm(monkeypatch, **module_values):
    """The slit driven to 6 mm in 12 rows with the module constants ``{module.NAME: value}`` changed, and
    whether each row ended with no opening past its history. On the plain penalty, where the update loop's
    constants were measured: with the default smoothing the extrapolated updates end 0.20 % below the reference
    at 2 mm (0.02 % on the plain penalty), where the plain ones to 3e-4 of delta_c end 0.02 % above it."""
    with monkeypatch.context() as patch:
        for name, value in module_values.items():
            module, constant = name.rsplit(".", 1)
            patch.setattr(importlib.import_module(module), constant, value)
        ended = []
        rows = slit(MPI.COMM_WORLD, (0.0, 6.0), (0.0, 6.0), np.linspace(0.0, 6.0, 13)[1:], smoothing_ratio=0.0,
                    progress=lambda run, row: ended.append(run.cohesive.augmentation_needed() is None))[1]
    return rows, ended


def largest_force_difference(rows, reference):
    return max(abs(r["force_N"] - q["force_N"]) / abs(q["force_N"]) for r, q in zip(rows, reference))


def test_the_update_extrapolation_follows_the_change_ratio_and_an_overshoot_comes_back():
    run, _ = slit(MPI.COMM_WORLD, (0.0, 0.5), (0.0, 0.5), [0.5])
    wall = run.cohesive
    law = wall.law
    assert wall.update_extrapolation(1e-3) == 1.0, "no earlier update in the attempt"
    wall._last_change_mm = 2e-3
    assert wall.update_extrapolation(1e-3) == pytest.approx(1.0 + UPDATE_EXTRAPOLATION_SHARE * 0.5 / 0.5)
    assert wall.update_extrapolation(1.999e-3) == MAX_UPDATE_EXTRAPOLATION, "capped as the ratio nears one"
    assert wall.update_extrapolation(3e-3) == 1.0, "a growing change (a run) is not extrapolated"
    wall.rollback()
    assert wall.update_extrapolation(1e-3) == 1.0, "a new attempt starts without a ratio"
    assert law.elastic_opening_mm < 0.05 < law.critical_opening_mm
    # every face opened 0.1 mm, its history at 0.15 (an update went past), committed at 0.05: back to 0.1
    openings = wall.problem.unknown.x.array[wall._parent[wall._path_dofs]]
    openings[:] = 0.1
    wall.problem.unknown.x.array[wall._parent[wall._path_dofs]] = openings
    wall._set_history(np.full(len(wall._path_dofs), 0.05))
    wall._committed = wall.max_opening.x.array.copy()
    wall._set_history(np.full(len(wall._path_dofs), 0.15))
    assert "0.05 mm from its opening" in wall.augmentation_needed()
    wall.augment()
    assert np.allclose(wall.max_opening.x.array[wall._path_dofs], 0.1)
    assert wall.augmentation_needed() is None
    wall.problem.unknown.x.array[wall._parent[wall._path_dofs]] = 0.0  # closed again: back to the committed
    wall.augment()
    assert np.allclose(wall.max_opening.x.array[wall._path_dofs], 0.05)


def test_the_extrapolated_updates_end_at_the_converged_fixed_point_in_fewer_iterations(monkeypatch):
    """Against plain updates to 1e-5 of delta_c: the shipped extrapolation and tolerance keep every row's force
    within 0.1 % and the dissipation within 0.5 %, in fewer iterations than plain updates to 3e-4 (0.3 %)."""
    reference, _ = slit_to_6mm(monkeypatch, **{"liverfx.cohesive.UPDATE_EXTRAPOLATION_SHARE": 0.0,
                                               "liverfx.cohesive.UPDATE_TOLERANCE": 1e-5})
    shipped, ended = slit_to_6mm(monkeypatch)
    plain, _ = slit_to_6mm(monkeypatch, **{"liverfx.cohesive.UPDATE_EXTRAPOLATION_SHARE": 0.0,
                                           "liverfx.cohesive.UPDATE_TOLERANCE": 3e-4})
    assert all(ended) and reference[-1]["released_nodes"] >= 2
    assert [r["released_nodes"] for r in shipped] == [r["released_nodes"] for r in reference]
    assert largest_force_difference(shipped, reference) < 1e-3
    assert largest_force_difference(plain, reference) < 3e-3
    assert shipped[-1]["fracture_energy_Nmm"] == pytest.approx(reference[-1]["fracture_energy_Nmm"], rel=5e-3)
    assert sum(r["newton_iterations"] for r in shipped) < 0.8 * sum(r["newton_iterations"] for r in plain)


def test_the_updates_loosely_solved_end_where_exactly_solved_ones_do(monkeypatch):
    """Between two damage updates a solve stops at INEXACT_UPDATE_RTOL of the step's residual; the attempt ends
    with an exact solve, where no opening passes its history: with plain updates (the extrapolation follows the
    iterates' path) the rows are those of exact solves throughout."""
    plain = {"liverfx.cohesive.UPDATE_EXTRAPOLATION_SHARE": 0.0}
    loose, ended = slit_to_6mm(monkeypatch, **plain)
    exact, _ = slit_to_6mm(monkeypatch, **plain, **{"liverfx.solve.stepper.INEXACT_UPDATE_RTOL": 0.0})
    assert all(ended) and exact[-1]["released_nodes"] >= 2
    assert [r["released_nodes"] for r in loose] == [r["released_nodes"] for r in exact]
    for key in ("force_N", "fracture_energy_Nmm"):
        assert np.allclose([r[key] for r in loose], [r[key] for r in exact], rtol=1e-5, atol=1e-9), key
    assert sum(r["newton_iterations"] for r in loose) < sum(r["newton_iterations"] for r in exact)


def test_a_cohesive_path_refuses_a_smoothing_of_its_own_for_the_contact():
    """The law sets the contact's smoothing: one given in ContactSettings as well is refused, not ignored."""
    with pytest.raises(ValueError, match=r"with a cohesive path the contact's smoothing is "
                                         r"CohesiveSpec.contact_smoothing_ratio x .*: leave "
                                         r"ContactSettings.penalty_smoothing_mm at 0 \(got 0.01\)"):
        slit(MPI.COMM_WORLD, (0.0, 1.0), (0.0, 1.0), [1.0], contact=ContactSettings(penalty_smoothing_mm=0.01))


def test_a_new_toughness_or_opening_reaches_the_built_law_and_its_penalty():
    """A fit changes J or the opening: the Constants of the prepared forms follow, nothing is built again. A
    scenario written without the contact's keys gets its smoothing from the law as well."""
    from liverfx.drivers.run import RebuildNeeded
    from liverfx.model import Model

    model = Model(demo_file().with_changes({**COHESIVE, "geometry.refine_size_mm": 1.0, "geometry.mesh_size_mm": 6.0}))
    insertion = model.prepared.driver.insertion
    wall, forms = insertion.cohesive, insertion.stepper.solver
    # the default ratio 2 x the penetration at the law's strength, delta_0 / the stiffness ratio 10
    assert float(insertion.contact.penalty_smoothing_mm.value) == pytest.approx(2.0 * 0.1 * 0.25 / 10.0)
    assert {"fracture.critical_opening_mm", "fracture.contact_stiffness_ratio"} <= set(model.values)
    assert "solver.contact.penalty_scale" not in model.values  # unused: the penalty follows the cohesive law
    model.set_parameters({"fracture.toughness_J_m2": 90.0, "fracture.critical_opening_mm": 0.2})
    assert model.prepared.driver.insertion is insertion and insertion.stepper.solver is forms
    r0 = model.scenario.geometry.channel_radius_mm
    assert wall.law.fracture_energy_N_mm == pytest.approx(90.0 * 1e-3 * 1.0 / r0)
    assert wall.law.critical_opening_mm == 0.2
    assert float(insertion.contact.penalty.value) == pytest.approx(10.0 * wall.law.initial_stiffness_N_mm3)
    assert float(insertion.contact.penalty_smoothing_mm.value) == pytest.approx(2.0 * 0.1 * 0.2 / 10.0)
    model.set_parameters({"fracture.contact_stiffness_ratio": 40.0})  # a tighter contact, in both
    assert float(insertion.contact.penalty.value) == pytest.approx(40.0 * wall.law.initial_stiffness_N_mm3)
    assert float(insertion.contact.penalty_smoothing_mm.value) == pytest.approx(2.0 * 0.1 * 0.2 / 40.0)
    with pytest.raises(RebuildNeeded, match="contact_smoothing_ratio 0: the contact forms were built with a "
                                            "smoothing"):
        model.prepared.driver.update(model.scenario.with_changes({"fracture.contact_smoothing_ratio": 0.0}),
                                     model.prepared.layout)


def test_a_rounded_tip_in_the_channel_is_refused_with_the_cohesive_crack():
    """The channel model rounds the shifted cone's apex on the wall: there it presses the face along the path
    (measured with 0.05 mm on the main demo: 22906 Newton iterations, the tissue 7.6 mm inside the tool at
    2.5 mm, the balance open by 13 %), while the real needle's rounded apex lies inside the channel."""
    from liverfx.model import Model

    scenario = demo_file().with_changes({**COHESIVE, "tool.tip_radius_mm": 0.05})
    with pytest.raises(ScenarioError, match=re_escape("[tool] tip_radius_mm must be 0 with the cohesive crack in a "
                                                      "channel")):
        Model(scenario)
