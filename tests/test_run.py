"""The scenario runner (``liverfx run``): every shipped scenario builds; punches, force control, the inclusion, the
crack columns, the files and the command behave as the scenario contract says. Small variants of the shipped
files (through Scenario.from_dict) keep each test to a few seconds."""

import csv
import json
import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import dolfinx
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from liverfx import cli
from liverfx.boundary import constant
from liverfx.drivers.run import (LEADING_COLUMNS, TRAILING_COLUMNS, PreparedRun, RunFailedError, history_columns,
                                 prepare_run, quick_variant, run_scenario)
from liverfx.geometry.shapes import rectangle
from liverfx.geometry.slab import Inclusion, plane_slab
from liverfx.materials.cellwise import INNER_FIELD_PREFIX, CellwiseLaw
from liverfx.materials.fractional import virtual_load
from liverfx.materials.hyperelastic import LinearElastic, NeoHookean
from liverfx.materials.prony import Prony
from liverfx.problem import SolidProblem
from liverfx.scenario import Scenario, ScenarioError
from liverfx.solve.stepper import Stepper

ROOT = Path(__file__).resolve().parents[1]
DEMOS = ROOT / "demos"
DEMO_FILES = sorted(DEMOS.glob("*.toml"))


def demo(name: str, **sections) -> Scenario:
    """A shipped scenario with some keys of its sections replaced."""
    data = tomllib.loads((DEMOS / f"{name}.toml").read_text())
    for section, values in sections.items():
        data.setdefault(section, {}).update(values)
    return Scenario.from_dict(data, source=f"{name}.toml")


def forces(rows):
    return np.array([r["force_N"] for r in rows])


def shared_dir(tmp_path) -> Path:
    """Rank 0's tmp_path on every rank (rank 0 writes the files)."""
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


# --- every shipped file builds ------------------------------------------------------------------------------

EXPECTED_DRIVER = {"needle": "contact", "round_probe": "contact", "flat_punch": "flat_punch",
                   "smooth_punch": "smooth_punch"}


@pytest.mark.parametrize("path", DEMO_FILES, ids=lambda p: p.stem)
def test_every_shipped_scenario_builds(path):
    scenario = Scenario.from_toml(path)
    run = prepare_run(scenario)
    expected = "force_pressure" if scenario.loading.control == "force" else EXPECTED_DRIVER[scenario.tool.kind]
    assert run.driver.kind == expected
    assert run.dofs > 1000
    assert run.columns == history_columns(scenario)
    assert run.probe.displacements_mm().shape == (len(scenario.output.track_points_mm), 2)
    if scenario.has_crack:
        assert run.driver.crack is not None
        assert run.driver.crack.area_per_length_mm == pytest.approx(math.pi * scenario.tool.diameter_mm)
    if scenario.geometry.has_inclusion:
        assert isinstance(run.law, CellwiseLaw) and run.law.inner_cells > 0


# --- punches -----------------------------------------------------------------------------------------------------

def thin_layer(height_mm, mesh_mm, depth_mm, material):
    return Scenario.from_dict({
        "geometry": {"kind": "axisymmetric_block", "radius_mm": 30.0, "height_mm": height_mm, "mesh_size_mm": mesh_mm},
        "material": material, "tool": {"kind": "smooth_punch", "radius_mm": 10.0},
        "loading": {"time_s": [0.0, 1.0], "value": [0.0, depth_mm], "steps": 2}})


@pytest.mark.parametrize("law", ["linear_elastic", "neo_hookean"])
def test_smooth_punch_on_a_thin_layer_matches_the_oedometric_closed_form(law):
    """A layer of height H << w on a fixed base, its top following u_z = -d exp(-(r/w)^2) and free in r: each
    fibre is in uniaxial strain, so F = M d pi w^2 (1 - exp(-R^2/w^2)) / H with the oedometric modulus
    M = E (1 - nu) / ((1 + nu)(1 - 2 nu)); corrections are O((H/w)^2). Measured: -2.2e-4 at H/w = 0.2 (and
    -3.1e-5 at H/w = 0.1), the neo-Hookean law with the same small-strain moduli the same at d = 0.001 H."""
    E_Pa, nu, R, w, H = 3000.0, 0.3, 30.0, 10.0, 2.0
    if law == "linear_elastic":
        material = {"model": "linear_elastic", "E_Pa": E_Pa, "poisson": nu}
    else:
        material = {"model": "neo_hookean", "shear_modulus_Pa": E_Pa / (2 * (1 + nu)),
                    "bulk_modulus_Pa": E_Pa / (3 * (1 - 2 * nu))}
    depth = 1e-3 * H
    rows = prepare_run(thin_layer(H, 1.0, depth, material)).run()
    M_MPa = 1e-6 * E_Pa * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    closed = M_MPa * depth * math.pi * w ** 2 * (1 - math.exp(-(R / w) ** 2)) / H
    assert rows[-1]["force_N"] == pytest.approx(closed, rel=1e-3)
    assert [r["displacement_mm"] for r in rows] == pytest.approx([0.5 * depth, depth], rel=1e-12)
    ratio = rows[0]["force_N"] / rows[-1]["force_N"]
    assert ratio == pytest.approx(0.5, rel=1e-9 if law == "linear_elastic" else 1e-3)


def mooney_rivlin(name, mesh_mm, refine_mm, depth_mm=0.1):
    return demo(name, geometry={"mesh_size_mm": mesh_mm, "refine_size_mm": refine_mm},
                loading={"value": [0.0, depth_mm], "steps": 2})


def test_smooth_punch_mooney_rivlin_cylinder_converges_and_is_linear_at_small_depth():
    """The shipped cylinder at 0.05 and 0.1 mm: F(0.1) = 2 F(0.05) within 1 % (measured 0.15 %), and the force
    changes by less than 0.5 % from mesh 4/2 mm to 2/0.5 mm (measured 0.20 %)."""
    coarse = forces(prepare_run(mooney_rivlin("mooney_rivlin_smooth_punch", 4.0, 2.0)).run())
    fine = forces(prepare_run(mooney_rivlin("mooney_rivlin_smooth_punch", 2.0, 0.5)).run())
    assert coarse[1] / coarse[0] == pytest.approx(2.0, rel=1e-2)
    assert fine[1] == pytest.approx(coarse[1], rel=5e-3)
    assert fine[1] > 0


def test_flat_punch_is_stiffer_than_the_smooth_punch_and_than_a_half_space():
    """The bonded flat punch (radius a = 10 mm) on the cylinder (R = 30, H = 40 mm, fixed base) at 0.1 mm:

    - linear in depth at small depth: F(0.1) = 2 F(0.05) within 1 % (measured 0.09 %);
    - above the smooth punch of the same radius (measured 3.2 times);
    - above Boussinesq's rigid punch on a half-space, F = 4 G a d / (1 - nu) (the base at 4 a stiffens; measured
      1.176, 1.162 and 1.155 times for meshes 4/2, 4/1 and 2/0.5 mm) and within 30 % of it;
    - the force falls as the punch edge is refined (the edge singularity converges from above)."""
    run = prepare_run(mooney_rivlin("mooney_rivlin_flat_punch", 4.0, 2.0))
    flat = forces(run.run())
    finer = forces(prepare_run(mooney_rivlin("mooney_rivlin_flat_punch", 4.0, 1.0)).run())
    smooth = forces(prepare_run(mooney_rivlin("mooney_rivlin_smooth_punch", 4.0, 2.0)).run())
    assert flat[1] / flat[0] == pytest.approx(2.0, rel=1e-2)
    assert flat[1] > 2.0 * smooth[1]
    G, K = run.law.shear_modulus_MPa, run.law.bulk_modulus_MPa
    nu = (3 * K - 2 * G) / (2 * (3 * K + G))
    half_space = 4.0 * G * 10.0 * 0.1 / (1.0 - nu)
    assert 1.0 < flat[1] / half_space < 1.3
    assert finer[1] < flat[1]


# --- force control (Kobayashi in vitro) ---------------------------------------------------------------------------

def creep(steps=12, **material):
    return demo("kobayashi_in_vitro_creep", geometry={"mesh_size_mm": 6.0, "refine_size_mm": 0.5,
                                                        "refine_depth_mm": 3.0},
                loading={"steps": steps}, material=material)


def test_force_control_follows_the_ramp_and_the_tissue_creeps_during_the_hold():
    """Kobayashi's in vitro test, coarse, 4 s steps. The force column is the resultant of the applied pressure and
    equals F(t), and the fixed rear wall carries it back (equilibrium, 1e-9); the needle point moves at a falling
    rate per newton during the ramp once the law stiffens, and keeps moving at constant force (measured: +0.70 %
    over the 30 s hold)."""
    scenario = creep()
    run = prepare_run(scenario)
    rows = run.run()
    times = np.array([r["time_s"] for r in rows])
    assert forces(rows) == pytest.approx(scenario.loading.value_at(times), rel=1e-9, abs=1e-12)
    assert -run.problem.reaction_force_N("rear", 1) == pytest.approx(-0.45, rel=1e-9)
    summary = run.driver.summary(rows)
    assert summary["footprint_area_mm2"] == pytest.approx(summary["footprint_exact_area_mm2"], rel=0.1)
    displacement = np.array([r["displacement_mm"] for r in rows])
    ramp = times <= 18.0 + 1e-9
    increments = np.diff(np.concatenate([[0.0], displacement[ramp]]))
    assert np.all(np.diff(increments) < 0), "sub-linear in the force during the ramp"
    end_of_ramp = int(np.flatnonzero(ramp)[-1]) + 1  # 20 s: the first step at the held force
    hold = displacement[end_of_ramp:]
    assert np.all(np.diff(hold) > 0), "creep: the displacement grows at constant force"
    assert hold[-1] / hold[0] - 1 > 3e-3
    # the tracked target moves into the tissue, less than the needle point
    assert 0 < -rows[-1]["point0_uy_mm"] < displacement[-1]


def test_force_control_in_the_linear_regime_is_kobayashis_virtual_load_solution():
    """Without stiffening (a_eps = 0) the fractional law's force-controlled solution is the elastic one under the
    virtual load F' = D^-k F (Kobayashi eq. 12): displacement / F'(t) is constant over the whole history. Measured
    with 2 s steps: within 0.4 % (the L1 scheme's first steps)."""
    scenario = creep(steps=24, a_eps=0.0)
    rows = prepare_run(scenario).run()
    ld = scenario.loading
    compliance = np.array([r["displacement_mm"] / virtual_load(ld.time_s, ld.value, 0.1, r["time_s"]) for r in rows])
    assert compliance.max() / compliance.min() - 1 < 1e-2


# --- the inclusion (Kobayashi in vivo) ------------------------------------------------------------------------------

def test_vena_cava_lowers_the_force_at_the_same_depth():
    """Kobayashi Fig. 11: the in vivo slab with the vena cava at 1/1000 of the stiffness against the same mesh with
    the tissue's stiffness there (ratio 1), the probe 0.6 mm in: measured 0.01936 N against 0.02150 N (-10 %),
    and the top of the vessel moves 1.8 times as far."""
    results = {}
    for ratio in (1.0, 1e-3):
        scenario = demo("kobayashi_in_vivo_vena_cava",
                        geometry={"mesh_size_mm": 12.0, "refine_size_mm": 0.5, "refine_depth_mm": 2.0},
                        material={"inclusion_stiffness_ratio": ratio},
                        loading={"time_s": [0.0, 0.12], "value": [0.0, 0.6], "steps": 1})
        results[ratio] = prepare_run(scenario).run()[-1]
    soft, stiff = results[1e-3], results[1.0]
    assert soft["displacement_mm"] == stiff["displacement_mm"] == pytest.approx(0.6)
    assert 0 < soft["force_N"] < 0.95 * stiff["force_N"]
    assert -soft["point0_uy_mm"] > 1.3 * -stiff["point0_uy_mm"] > 0


def test_a_soft_spheroid_under_the_punch_lowers_the_block_force():
    """The axisymmetric block with a spheroidal vessel (8 x 5 mm semi-axes, 15 mm under the top) at 1/1000 of the
    stiffness against the same mesh with the tissue's stiffness there: 2 mm of smooth punch."""
    results = {}
    for ratio in (1.0, 1e-3):
        scenario = demo("mooney_rivlin_smooth_punch",
                        geometry={"mesh_size_mm": 4.0, "refine_size_mm": 2.0, "refine_depth_mm": 10.0,
                                  "inclusion_center_mm": [0.0, 20.0], "inclusion_semi_axes_mm": [8.0, 5.0]},
                        material={"inclusion_stiffness_ratio": ratio},
                        loading={"value": [0.0, 2.0], "steps": 2})
        prepared = prepare_run(scenario)
        assert prepared.summary(status="completed", wall_time_s=0.0)["inclusion_cells"] > 0
        results[ratio] = prepared.run()[-1]["force_N"]
    assert 0 < results[1e-3] < 0.97 * results[1.0]


@pytest.mark.parametrize("geometry, message", [
    ({"inclusion_center_mm": [3.0, 20.0], "inclusion_semi_axes_mm": [4.0, 3.0]},
     r"must be centred on the axis \(x = 0: a spheroid\) or lie in x - a > channel_radius_mm"),
    ({"inclusion_center_mm": [0.0, 35.0], "inclusion_semi_axes_mm": [4.0, 3.0], "refine_depth_mm": 10.0},
     "reaches the refined needle path"),
    ({"inclusion_center_mm": [28.0, 20.0], "inclusion_semi_axes_mm": [4.0, 3.0]}, r"outside the block r in \[0, 30\]"),
])
def test_a_block_inclusion_the_mesh_cannot_take_is_refused_when_read(geometry, message):
    with pytest.raises(ScenarioError, match=message):
        demo("mooney_rivlin_smooth_punch", geometry=geometry)


def slab_with_inclusion(comm=MPI.COMM_WORLD):
    return plane_slab(20.0, 20.0, 2.0, structured=True, inclusion=Inclusion((0.0, 10.0), (5.0, 4.0)), comm=comm)


class SplitProblem(SolidProblem):
    """Reference: the internal virtual work written as two integrals over the two cell groups."""

    def __init__(self, tagged, laws, **kwargs):
        self.laws = laws
        super().__init__(tagged, "plane_strain", laws["tissue"], **kwargs)

    def residual_internal_only(self):
        grad_v = self.gradient(self.test_displacement)
        w = self.kinematics.weight
        return sum(ufl.inner(law.stress(self.H), grad_v) * w * self.dx(self.tagged.cell_names[name])
                   for name, law in self.laws.items())


def compressed(problem_of, depth_mm=0.1):
    problem = problem_of()
    problem.fix("rear", 0)
    problem.fix("rear", 1)
    problem.fix("front", 1, constant(problem.mesh, -depth_mm))
    Stepper(problem).step_to(1.0)
    return problem.reaction_force_N("front", 1)


def test_cellwise_law_is_the_sum_of_the_two_laws_over_their_cells():
    tagged = slab_with_inclusion()
    tissue, vessel = LinearElastic(E_Pa=5000.0, poisson=0.45), LinearElastic(E_Pa=5.0, poisson=0.3)
    law = CellwiseLaw(tagged, "vena_cava", vessel, tissue)
    assert law.inner_cells == tagged.info["vena_cava_cells"]
    cellwise = compressed(lambda: SolidProblem(tagged, "plane_strain", law))
    split = compressed(lambda: SplitProblem(tagged, {"tissue": tissue, "vena_cava": vessel}))
    homogeneous = compressed(lambda: SolidProblem(tagged, "plane_strain", tissue))
    assert cellwise == pytest.approx(split, rel=1e-10)
    assert abs(cellwise) < 0.99 * abs(homogeneous)
    assert law.shear_modulus_MPa == pytest.approx(tissue.shear_modulus_MPa)
    with pytest.raises(ValueError, match="same strain measure"):
        CellwiseLaw(tagged, "vena_cava", NeoHookean(shear_modulus_Pa=1.0, bulk_modulus_Pa=10.0), tissue)


def test_cellwise_law_carries_each_parts_viscous_state():
    """All cells inner: the cellwise law with two Prony parts must relax exactly like the inner law alone (its state
    is prepared, committed and rolled back through the wrapper), and the inner fields are renamed."""
    tagged = rectangle(0.0, 0.0, 4.0, 4.0, 1.0, structured_cells=(4, 4))
    inner = Prony(LinearElastic(E_Pa=200.0, poisson=0.3), [0.4], [1.0])
    outer = Prony(LinearElastic(E_Pa=2000.0, poisson=0.3), [0.2], [3.0])

    def history(law):
        problem = SolidProblem(tagged, "plane_strain", law)
        problem.fix("bottom", 0)
        problem.fix("bottom", 1)
        top = constant(problem.mesh, 0.0)
        problem.fix("top", 1, top)
        stepper = Stepper(problem, update_loads=lambda t: setattr(top, "value", -0.01 * min(t, 1.0)))
        values = []
        for t in (0.5, 1.0, 2.0, 4.0):
            stepper.step_to(t)
            values.append(problem.reaction_force_N("top", 1))
        return problem, np.array(values)

    problem, cellwise = history(CellwiseLaw(tagged, "tissue", inner, outer))
    _, alone = history(inner)
    assert cellwise == pytest.approx(alone, rel=1e-10)
    assert abs(cellwise[-1]) < 0.8 * abs(cellwise[1])  # it relaxes
    names = [f.name for f in problem.store.fields]
    assert len(names) == len(set(names))
    assert any(name.startswith(INNER_FIELD_PREFIX + "prony_") for name in names)
    state = problem.state.state()
    assert state["kind"] == "cellwise" and set(state) == {"kind", "inner", "outer"}


# --- the crack columns ------------------------------------------------------------------------------------------------

HALF_SLAB_NEEDLE = {
    "geometry": {"kind": "plane_slab", "mode": "plane_strain", "width_mm": 20.0, "height_mm": 16.0,
                 "thickness_mm": 20.0, "mesh_size_mm": 1.0, "structured": True, "half": True},
    "material": {"model": "neo_hookean", "shear_modulus_Pa": 20000.0, "bulk_modulus_Pa": 2.0e6},
    "tool": {"kind": "needle", "diameter_mm": 2.0}, "fracture": {"toughness_J_m2": 20.0},
    "solver": {"contact": {"penalty_scale": 1000.0}},
    "loading": {"time_s": [0.0, 2.0], "value": [0.0, 2.0], "steps": 4}}


def test_needle_in_a_half_slab_fills_the_crack_columns():
    """A half slab (the plane crack model): the symmetry line is the crack path, forces are for the whole slab;
    with a low toughness the needle ruptures within 2 mm and the crack columns report the released nodes (one per
    mm on this 1 mm grid)."""
    run = prepare_run(Scenario.from_dict(HALF_SLAB_NEEDLE))
    rows = run.run()
    assert run.layout.symmetry_factor == 2.0
    assert run.driver.crack.group == "symmetry" and run.driver.crack.area_per_length_mm == 20.0
    last = rows[-1]
    assert last["displacement_mm"] == pytest.approx(2.0)
    assert last["released_nodes"] >= 1
    assert last["crack_length_mm"] == pytest.approx(1.0 * last["released_nodes"])
    assert rows[0]["released_nodes"] == 0 and rows[0]["force_N"] > 0


def test_push_held_tissue_is_a_scenario_key_that_needs_a_crack():
    """[solver.contact] push_held_tissue builds the contact with the crack path's held line (the tip pushes held
    tissue along the path), changes the force before any rupture, and is refused without a crack or as a
    non-boolean; a prepared model cannot switch it without new forms (and is left as it was)."""
    from liverfx.drivers.run import RebuildNeeded
    from liverfx.model import Model
    from liverfx.scenario import ScenarioError

    plain = Scenario.from_dict(HALF_SLAB_NEEDLE)
    pushed = plain.with_changes({"solver.contact.push_held_tissue": True, "fracture.toughness_J_m2": 1e6})
    assert pushed.solver.contact.push_held_tissue and not plain.solver.contact.push_held_tissue
    assert Scenario.from_dict(pushed.to_dict()) == pushed
    forces = {}
    for scenario in (plain.with_changes({"fracture.toughness_J_m2": 1e6}), pushed):
        run = prepare_run(scenario)
        assert (run.driver.insertion.contact.held_line is not None) == scenario.solver.contact.push_held_tissue
        forces[scenario.solver.contact.push_held_tissue] = run.run()[-1]["force_N"]
    assert abs(forces[True] / forces[False] - 1.0) > 0.01, forces
    with pytest.raises(ScenarioError, match=r"\[solver.contact\] push_held_tissue must be true or false, got "
                                            r"'yes'"):
        plain.with_changes({"solver.contact.push_held_tissue": "yes"})
    with pytest.raises(ScenarioError, match=r"\[solver.contact\] push_held_tissue pushes the tissue held on a "
                                            r"crack path: it needs \[fracture\] enabled = true"):
        Scenario.from_dict({**HALF_SLAB_NEEDLE, "fracture": {"enabled": False},
                            "solver": {"contact": {"penalty_scale": 1000.0, "push_held_tissue": True}}})
    model = Model(plain)
    contact = model.prepared.driver.insertion.contact
    with pytest.raises(RebuildNeeded, match="push_held_tissue True: the contact forms were built without"):
        model.prepared.driver.update(plain.with_changes({"solver.contact.push_held_tissue": True}),
                                     model.prepared.layout)
    assert model.prepared.driver.insertion.contact is contact and contact.held_line is None


def test_tip_cuts_and_penalty_length_are_scenario_keys():
    """[fracture] tip_cuts reaches the insertion (and needs push_held_tissue); [solver.contact] penalty_length_mm
    sets the penalty's length in place of the smallest cell, and a prepared model takes a new one without new
    forms. Bad values name the key."""
    from liverfx.model import Model
    from liverfx.scenario import ScenarioError

    pushed = Scenario.from_dict(HALF_SLAB_NEEDLE).with_changes({"solver.contact.push_held_tissue": True})
    cutting = pushed.with_changes({"fracture.tip_cuts": True, "solver.contact.penalty_length_mm": 2.0})
    assert Scenario.from_dict(cutting.to_dict()) == cutting
    model = Model(cutting)
    insertion = model.prepared.driver.insertion
    assert insertion.tip_cuts and insertion.penalty_length_mm == 2.0
    shear = insertion.law.shear_modulus_MPa
    assert insertion.penalty_N_mm3 == pytest.approx(cutting.solver.contact.penalty_scale * shear / 2.0)
    assert insertion.penalty_length_mm != insertion.cell_size_mm
    model.prepared.driver.update(cutting.with_changes({"solver.contact.penalty_length_mm": 4.0}),
                                 model.prepared.layout)
    assert insertion.contact.penalty.value == pytest.approx(cutting.solver.contact.penalty_scale * shear / 4.0)
    model.prepared.driver.update(pushed, model.prepared.layout)
    assert not insertion.tip_cuts and insertion.penalty_length_mm == insertion.cell_size_mm
    with pytest.raises(ScenarioError, match=r"\[fracture\] tip_cuts cuts the held front .* needs \[solver.contact\] "
                                            r"push_held_tissue = true"):
        Scenario.from_dict(HALF_SLAB_NEEDLE).with_changes({"fracture.tip_cuts": True})
    with pytest.raises(ScenarioError, match=r"\[fracture\] tip_cuts must be true or false, got 'yes'"):
        pushed.with_changes({"fracture.tip_cuts": "yes"})
    with pytest.raises(ScenarioError, match=r"\[solver.contact\] penalty_length_mm must be .*, got -1"):
        pushed.with_changes({"solver.contact.penalty_length_mm": -1.0})


@pytest.mark.parametrize("history", ["fast", "full"])
def test_kobayashis_law_ruptures_under_a_needle_with_either_history(history):
    """A release path is a step of a thousandth of the load step, split in substeps: the fast history's kernel
    is fitted down to the shortest step the run can take (liverfx.drivers.run.smallest_step_s), so both histories
    go through the rupture and agree."""
    data = dict(HALF_SLAB_NEEDLE, material={"preset": "kobayashi2009.table1b", "options": {"history": history}},
                fracture={"toughness_J_m2": 0.5})
    rows = prepare_run(Scenario.from_dict(data)).run()
    assert [r["released_nodes"] for r in rows] == [0, 0, 1, 1]
    # measured (fast and full alike): 0.0074, 0.0184, 0.0012 (just after the release), 0.0246 N
    np.testing.assert_allclose([r["force_N"] for r in rows], [0.0074, 0.0184, 0.0012, 0.0246], rtol=0.02)


def test_the_stress_picture_of_a_needle_in_a_half_slab_shows_the_crack_and_the_needle(tmp_path):
    """deformed.png of a run with a crack and a contact tool: the crack's stations from its mouth to its front,
    the needle's outline where the needle is, and a close-up panel (1600 px wide) of the tip."""
    from test_viz import png_pixels

    from liverfx import viz
    from liverfx.drivers.run import render_stress_picture

    run = prepare_run(Scenario.from_dict(HALF_SLAB_NEEDLE))
    rows = run.run()
    crack = run.driver.insertion.crack.opened_points_mm()
    assert len(crack) == rows[-1]["released_nodes"] + 1 and np.all(crack[:, 0] == 0.0)
    assert crack[0, 1] == pytest.approx(run.scenario.geometry.height_mm) and np.all(np.diff(crack[:, 1]) < 0)
    needle = np.concatenate(run.driver.insertion.contact.tool_outline_mm((0.0, 4.0), 30.0))
    tip_y = run.scenario.geometry.height_mm - rows[-1]["displacement_mm"]
    assert needle[:, 1].min() == pytest.approx(tip_y, abs=0.1) and needle[:, 0].min() >= 0.0
    if not viz.render_available():
        pytest.skip(viz.render_unavailable_reason())
    folder = shared_dir(tmp_path)
    path = render_stress_picture(run, folder / "deformed.png", title="half slab")
    width, height, pixels = png_pixels(path)
    assert (width, height) == (1600, 900)
    red = (pixels[:, :, 0] > 200) & (pixels[:, :, 1] < 60) & (pixels[:, :, 2] < 60)
    assert red[:, :800].sum() > 20 and red[:, 800:].sum() > 20, "the crack is not drawn in both panels"


def test_tip_radius_side_roller_and_release_numerics_reach_the_contact_driver():
    data = {**HALF_SLAB_NEEDLE, "geometry": {**HALF_SLAB_NEEDLE["geometry"], "side_condition": "roller"},
            "tool": {**HALF_SLAB_NEEDLE["tool"], "tip_radius_mm": 0.1},
            "fracture": {**HALF_SLAB_NEEDLE["fracture"], "release_substeps": 8, "release_ratio_step": 0.05},
            "solver": {**HALF_SLAB_NEEDLE.get("solver", {}), "fallback_line_search": "none"}}
    run = prepare_run(Scenario.from_dict(data))
    insertion = run.driver.insertion
    settings = insertion.release_controller.settings
    assert (settings.release_substeps, settings.ratio_step, run.driver.tool.tip_radius_mm) == (8, 0.05, 0.1)
    assert run.layout.fixed == [("rear", 0), ("rear", 1), ("side", 0)]
    assert insertion.stepper.fallback_line_search is None
    default = prepare_run(Scenario.from_dict(HALF_SLAB_NEEDLE))
    settings = default.driver.insertion.release_controller.settings
    assert (settings.release_substeps, settings.ratio_step, default.driver.tool.tip_radius_mm) == (16, 0.01, 0.0)
    assert default.driver.insertion.stepper.fallback_line_search == "cp"
    default.update(default.scenario.with_changes({"solver.fallback_line_search": "l2", "solver.max_cutbacks": 3}))
    assert (default.driver.insertion.stepper.fallback_line_search, default.driver.insertion.stepper.max_cutbacks) \
        == ("l2", 3)


# --- files, ranks and the command ----------------------------------------------------------------------------------

SMALL_PUNCH = {
    "title": "small smooth punch",
    "geometry": {"kind": "axisymmetric_block", "radius_mm": 10.0, "height_mm": 10.0, "mesh_size_mm": 2.0},
    "material": {"preset": "gokgol2012.animal1", "viscous": False},
    "tool": {"kind": "smooth_punch", "radius_mm": 4.0},
    "loading": {"time_s": [0.0, 1.0], "value": [0.0, 1.0], "steps": 3},
    "output": {"track_points_mm": [[0.0, 10.0], [5.0, 5.0]]},
}


def write_toml(path: Path, data: dict) -> Path:
    def value(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{section}]")
            lines += [f"{k} = {value(v)}" for k, v in table.items()]
    if MPI.COMM_WORLD.rank == 0:
        path.write_text("\n".join(lines) + "\n")
    MPI.COMM_WORLD.barrier()
    return path


def test_run_command_writes_the_contract_files(tmp_path, capsys):
    folder = shared_dir(tmp_path)
    source = write_toml(folder / "punch.toml", SMALL_PUNCH)
    out = folder / "out"
    assert cli.main(["run", str(source), "--out", str(out)]) == 0
    with open(out / "history.csv") as stream:
        table = list(csv.reader(stream))
    header = table[0]
    assert header == (LEADING_COLUMNS + ["point0_ux_mm", "point0_uy_mm", "point1_ux_mm", "point1_uy_mm"]
                      + TRAILING_COLUMNS)
    values = np.array(table[1:], dtype=float)
    assert values.shape == (3, len(header))
    assert values[:, 1] == pytest.approx([1 / 3, 2 / 3, 1.0])
    assert np.all(np.diff(values[:, 2]) > 0)
    # the top of the axis follows the punch; it stays on the axis; the inner point moves down and outwards
    assert values[:, 4] == pytest.approx(-values[:, 1], rel=1e-9)
    assert values[:, 3] == pytest.approx(0.0, abs=1e-12)
    assert np.all(values[:, 6] < 0) and np.all(values[:, 5] > 0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["peak_force_N"] == pytest.approx(values[:, 2].max(), rel=1e-9)
    assert summary["final_displacement_mm"] == pytest.approx(1.0)
    assert summary["steps"] == 3 and summary["ranks"] == MPI.COMM_WORLD.size
    assert summary["newton_iterations"] == int(values[:, -1].sum())
    for key in ("wall_time_s", "dofs"):
        assert key in summary
    assert Scenario.from_dict(summary["scenario"], source=str(source)) == Scenario.from_toml(source)
    assert Scenario.from_toml(out / "scenario.toml") == Scenario.from_toml(source)
    assert summary["provenance"]["versions"]["dolfinx"] == dolfinx.__version__ and "dolfinx_version" not in summary
    assert summary["out_dir"] == str(out)
    assert (out / "force_depth.png").stat().st_size > 1000
    # the last step's displacement for ParaView, under its final names (no .partial left)
    assert summary["fields"] == "fields.xdmf" and (out / "fields.h5").stat().st_size > 1000
    fields = (out / "fields.xdmf").read_text()
    assert "fields.h5:/" in fields and 'Name="displacement_mm"' in fields and 'Time Value="1"' in fields
    assert not list(out.glob("*partial*"))
    from liverfx import viz
    if viz.render_available():
        assert summary["picture"] == "deformed.png" and (out / "deformed.png").stat().st_size > 10_000
    else:
        assert summary["picture"].startswith("not rendered: ")
    if MPI.COMM_WORLD.rank == 0:
        assert "peak force" in capsys.readouterr().out


def test_run_command_names_the_file_and_key_of_a_mistake(tmp_path, capsys):
    folder = shared_dir(tmp_path)
    bad = dict(SMALL_PUNCH, geometry=dict(SMALL_PUNCH["geometry"], mesh_sise_mm=2.0))
    source = write_toml(folder / "bad.toml", bad)
    assert cli.main(["run", str(source)]) == 2
    assert cli.main(["run", str(folder / "missing.toml")]) == 2
    if MPI.COMM_WORLD.rank == 0:
        err = capsys.readouterr().err
        assert f"{source}: [geometry] mesh_sise_mm" in err and "mesh_size_mm" in err
        assert "missing.toml" in err and "Traceback" not in err


@pytest.mark.serial
def test_run_command_exit_code_from_the_shell(tmp_path):
    bad = dict(SMALL_PUNCH, loading={"time_s": [0.0, 2.0, 1.0], "value": [0.0, 1.0, 1.0]})
    source = write_toml(tmp_path / "bad.toml", bad)
    done = subprocess.run([sys.executable, "-m", "liverfx.cli", "run", str(source)], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert done.returncode == 2
    assert f"{source}: [loading] time_s must increase" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_failed_run_writes_what_it_computed(tmp_path):
    """A step that cannot converge (five Newton iterations for 6 mm at once, no cut-back) leaves status "failed", the error
    and the steps done in the files, and raises RunFailedError."""
    data = dict(SMALL_PUNCH, loading={"time_s": [0.0, 1.0, 2.0], "value": [0.0, 0.01, 6.0], "steps": 2},
                solver={"max_cutbacks": 0, "snes": {"snes_max_it": 5}})
    out = shared_dir(tmp_path) / "failed"
    with pytest.raises(RunFailedError) as failure:
        run_scenario(Scenario.from_dict(data, source="failing.toml"), out_dir=out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "step 2" in summary["error"]
    assert summary["steps"] == len(failure.value.result.rows) == 1
    with open(out / "history.csv") as stream:
        assert len(list(csv.reader(stream))) == 2


def test_a_fault_inside_the_run_still_writes_what_it_computed(tmp_path):
    """Not a step failure but an exception of another kind (here from the progress callback after the first
    step): the step done is written, the summary names the exception's type, and the error says it is unexpected
    (the command line then prints its traceback)."""
    def progress(row):
        if row["time_s"] > 0.6:
            raise RuntimeError("the callback broke")

    data = dict(SMALL_PUNCH, loading={"time_s": [0.0, 1.0, 2.0], "value": [0.0, 0.5, 1.0], "steps": 2})
    out = shared_dir(tmp_path) / "fault"
    with pytest.raises(RunFailedError) as failure:
        run_scenario(Scenario.from_dict(data, source="fault.toml"), out_dir=out, progress=progress)
    assert failure.value.unexpected and isinstance(failure.value.cause, RuntimeError)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["error"] == "RuntimeError: the callback broke"
    with open(out / "history.csv") as stream:
        assert len(list(csv.reader(stream))) == 2  # the header and the step before the fault


@pytest.mark.parametrize("change, where", [
    ({"loading": {"control": "force", "time_s": [0.0, 1.0], "value": [0.0, 0.1]}}, "[loading] control = 'force'"),
    ({"geometry": {"kind": "plane_slab", "width_mm": 20.0, "height_mm": 10.0, "thickness_mm": 5.0},
      "tool": {"kind": "flat_punch", "radius_mm": 4.0}}, "[tool] kind = 'flat_punch'"),
    ({"geometry": {"kind": "plane_slab", "width_mm": 20.0, "height_mm": 10.0, "thickness_mm": 5.0},
      "tool": {"kind": "needle", "diameter_mm": 2.0}}, "[fracture] enabled"),
    ({"solver": {"contact": {"augmentations": 2}}}, "[solver.contact] augmentations"),
    ({"geometry": {"kind": "axisymmetric_block", "radius_mm": 10.0, "height_mm": 10.0, "channel_radius_mm": 0.5},
      "tool": {"kind": "needle", "diameter_mm": 2.0}, "solver": {"degree": 3, "contact": {"augmentations": 2}}},
     "[solver] degree"),
    ({"geometry": {"kind": "axisymmetric_block", "radius_mm": 10.0, "height_mm": 10.0, "channel_radius_mm": 0.5},
      "tool": {"kind": "needle", "diameter_mm": 2.0, "tip_radius_mm": 0.6}}, "[tool] tip_radius_mm"),
    ({"output": {"track_points_mm": [[10.0, 10.0]]}}, None),
])
def test_what_the_runner_cannot_model_is_a_scenario_error(change, where):
    data = {**SMALL_PUNCH, "output": {}, **change}
    if where is None:  # a point on the block's corner is inside: the runner finds its cell
        assert prepare_run(Scenario.from_dict(data, source="x.toml")).probe.displacements_mm().shape == (1, 2)
        return
    with pytest.raises(ScenarioError, match=re.escape(f"x.toml: {where}")):
        prepare_run(Scenario.from_dict(data, source="x.toml"))


def test_a_roller_side_holds_the_outer_face_in_x():
    """side_condition = "roller": the block's outer face keeps u_r = 0, where the punch pushes a free one out."""
    radial = {}
    for side in ("free", "roller"):
        data = {**SMALL_PUNCH, "geometry": {**SMALL_PUNCH["geometry"], "side_condition": side},
                "output": {"track_points_mm": [[10.0, 5.0]]}}
        radial[side] = prepare_run(Scenario.from_dict(data)).run()[-1]["point0_ux_mm"]
    assert radial["free"] > 1e-3 and abs(radial["roller"]) < 1e-12


def test_quick_variant_is_a_short_coarse_version():
    scenario = Scenario.from_toml(DEMOS / "gokgol_needle_2mm.toml")
    quick = quick_variant(scenario)
    assert quick.geometry.mesh_size_mm == 2 * scenario.geometry.mesh_size_mm
    assert quick.geometry.refine_size_mm == scenario.geometry.refine_size_mm  # the needle stays resolved
    assert quick.loading.end_time_s == pytest.approx(scenario.loading.end_time_s / 4)
    assert quick.loading.value[-1] == pytest.approx(5.0) and quick.loading.num_steps == 8
    assert quick.tool == scenario.tool and quick.material == scenario.material


def test_two_ranks_give_the_serial_history():
    comm = MPI.COMM_WORLD
    if comm.size == 1:
        pytest.skip("compares COMM_WORLD with COMM_SELF: run under mpirun -n 2")
    scenario = Scenario.from_dict(SMALL_PUNCH)
    parallel = PreparedRun(scenario, comm).run()
    serial = PreparedRun(scenario, MPI.COMM_SELF).run()
    for a, b in zip(parallel, serial):
        for column in history_columns(scenario):
            assert a[column] == pytest.approx(b[column], rel=1e-6, abs=1e-12), column
