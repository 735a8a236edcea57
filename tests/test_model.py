"""The forward model as a function (liverfx.model): build once, evaluate many times, sensitivities."""

from pathlib import Path

import numpy as np
import pytest

import liverfx
from liverfx import forms
from liverfx.geometry import gmsh_model
from liverfx.model import Model
from liverfx.scenario import Scenario, ScenarioError

DEMOS = Path(__file__).resolve().parents[1] / "demos"
MOONEY_RIVLIN = ("C10_Pa", "C01_Pa", "C20_Pa", "C11_Pa", "C02_Pa")


def smooth_punch(**changes) -> Scenario:
    """The shipped smooth punch on a coarse mesh, 6 mm in 4 steps (seconds per evaluation)."""
    base = Scenario.from_toml(DEMOS / "mooney_rivlin_smooth_punch.toml")
    return base.with_changes({"geometry.mesh_size_mm": 5.0, "geometry.refine_size_mm": 2.5,
                              "loading.value": [0.0, 6.0], "loading.steps": 4, **changes})


def viscous_ramp_hold() -> Scenario:
    """The smooth punch with animal #1's Prony series: 4 mm in 1 s, then held to 6 s."""
    return smooth_punch(**{"material.viscous": True, "loading.time_s": [0.0, 1.0, 6.0],
                           "loading.value": [0.0, 4.0, 4.0], "loading.steps": 6})


def assert_same(a, b, comm):
    """Bit-identical serially. On several ranks MUMPS's parallel factorisation is not reproducible to the last
    bit (two fresh builds of one scenario in one process differ by up to 2e-14 N), so there 1e-12 relative."""
    if comm.size == 1:
        assert np.array_equal(a, b), (a, b)
    else:
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=0.0)


def counts():
    return dict(forms.compile_counts), gmsh_model.gmsh_builds["count"]


def test_new_parameters_compile_nothing_and_mesh_nothing(comm):
    model = liverfx.prepare(smooth_punch(), comm=comm)
    first = model.evaluate()
    before = counts()
    rng = np.random.default_rng(3)
    forces = []
    for _ in range(9):  # evaluations 2 to 10
        values = {name: model.values[f"material.{name}"] * rng.uniform(0.8, 1.2) for name in MOONEY_RIVLIN}
        values["bulk_modulus_Pa"] = model.values["material.bulk_modulus_Pa"] * rng.uniform(0.8, 1.2)
        forces.append(model.evaluate(values).force_N[-1])
    assert counts() == before
    # the new values did reach the forms: nine different forces, none equal to the first
    assert len(set(forces) | {first.force_N[-1]}) == 10


def test_reset_gives_bit_identical_histories(comm):
    model = liverfx.prepare(viscous_ramp_hold(), comm=comm)
    first = model.evaluate()
    model.evaluate({"alpha[0]": 0.4, "tau_s[1]": 3.0})
    model.set_parameters({"alpha[0]": 0.278, "tau_s[1]": 8.126})
    again = model.evaluate()
    assert_same(first.force_N, again.force_N, comm)
    assert first.force_N[-1] < first.force_N[1]  # it relaxes during the hold: the Prony state is in play


@pytest.mark.parametrize("make", [smooth_punch, viscous_ramp_hold], ids=["elastic", "prony"])
def test_evaluate_after_set_equals_a_fresh_build(comm, make):
    values = {"material.C10_Pa": 520.0, "material.C02_Pa": 400.0}
    if make is viscous_ramp_hold:
        values["material.prony.alpha"] = [0.3, 0.25]
    model = liverfx.prepare(make(), comm=comm)
    model.evaluate()
    changed = model.evaluate(values)
    fresh = liverfx.prepare(make().with_changes(values), comm=comm).evaluate()
    assert_same(changed.force_N, fresh.force_N, comm)
    assert model.scenario == make().with_changes(values)


def test_direct_sensitivities_agree_with_central_differences(comm):
    model = liverfx.prepare(smooth_punch(), comm=comm)
    history = model.evaluate(sensitivities=MOONEY_RIVLIN)
    assert history.sensitivity_method == "direct"
    for name in MOONEY_RIVLIN:
        value = model.values[f"material.{name}"]
        step = 1e-4 * abs(value)
        plus = model.evaluate({name: value + step}).force_N
        minus = model.evaluate({name: value - step}).force_N
        model.set_parameters({name: value})
        central = (plus - minus) / (2 * step)
        direct = history.sensitivity(name)
        assert np.all(np.abs(central) > 0)
        np.testing.assert_allclose(direct, central, rtol=1e-6, atol=1e-9 * np.abs(central).max())


def taylor_remainders(model, history, direction: dict, sizes):
    """|F(p + h dp) - F(p) - h dF/dp . dp| at the last step, for each h."""
    base = {path: model.values[path] for path in direction}
    slope = sum(history.sensitivity(path)[-1] * dp for path, dp in direction.items())
    remainders = []
    for h in sizes:
        shifted = model.evaluate({path: base[path] + h * dp for path, dp in direction.items()}).force_N[-1]
        remainders.append(abs(shifted - history.force_N[-1] - h * slope))
    model.set_parameters(base)
    return np.array(remainders)


@pytest.mark.parametrize("make, method", [(smooth_punch, "direct"), (viscous_ramp_hold, "central differences")],
                         ids=["elastic", "prony"])
def test_taylor_remainder_converges_at_second_order(comm, make, method):
    model = liverfx.prepare(make(), comm=comm)
    direction = {"material.C10_Pa": 40.0, "material.C20_Pa": -30.0}
    if make is viscous_ramp_hold:
        direction["material.prony.alpha[1]"] = 0.02
    history = model.evaluate(sensitivities=list(direction))
    assert history.sensitivity_method == method
    sizes = np.array([1.0, 0.5, 0.25])
    remainders = taylor_remainders(model, history, direction, sizes)
    rates = np.log(remainders[:-1] / remainders[1:]) / np.log(2.0)
    assert np.all(rates >= 1.9), (remainders, rates)


def test_forward_differences_take_one_run_a_parameter_and_agree_with_central_ones(comm):
    model = liverfx.prepare(viscous_ramp_hold(), comm=comm)
    paths = ["material.C10_Pa", "material.prony.tau_s[0]"]
    runs = model.forward_runs
    central = model.evaluate(sensitivities=paths)
    central_runs, runs = model.forward_runs - runs, model.forward_runs
    forward = model.evaluate(sensitivities=paths, differences="forward")
    assert (central_runs, model.forward_runs - runs) == (5, 3)
    assert forward.sensitivity_method == "forward differences"
    for path in paths:
        # the step is 1e-4 of the value: the forward difference's error is of that order
        np.testing.assert_allclose(forward.sensitivity(path), central.sensitivity(path), rtol=2e-3,
                                   atol=1e-6 * np.abs(central.sensitivity(path)).max())
        assert not np.allclose(forward.sensitivity(path), central.sensitivity(path), rtol=1e-12, atol=0.0)
    with pytest.raises(ValueError, match="differences must be 'central' or 'forward', got 'backward'"):
        model.evaluate(sensitivities=paths, differences="backward")


def test_difference_runs_shared_over_ranks_match_one_rank_and_a_failure_raises_everywhere(comm, monkeypatch):
    """Each rank a COMM_SELF model: the perturbed runs shared over ``comm`` give every rank the columns one rank
    computes alone; a run failing on one rank raises on every rank (none waits forever) and restores the values."""
    from mpi4py import MPI

    model = liverfx.prepare(viscous_ramp_hold(), comm=MPI.COMM_SELF)
    paths = ["material.C10_Pa", "material.prony.tau_s[0]"]
    before = model.forward_runs
    shared = model.evaluate(sensitivities=paths, tasks_comm=comm)
    # the base run here, and this rank's share of the four perturbed runs
    assert model.forward_runs - before == 1 + len(range(comm.rank, 4, comm.size))
    alone = model.evaluate(sensitivities=paths)
    for path in paths:
        assert np.array_equal(shared.sensitivity(path), alone.sensitivity(path))
    if comm.size > 1:  # a model spread over the ranks cannot also share its runs over them
        with pytest.raises(ValueError, match="prepare it with comm=MPI.COMM_SELF"):
            liverfx.prepare(viscous_ramp_hold(), comm=comm).evaluate(sensitivities=paths, tasks_comm=comm)

    values = dict(model.values)
    original, calls = model._run, []

    def failing(*callbacks, **options):
        calls.append(1)
        if comm.rank == comm.size - 1 and len(calls) > 1:
            raise RuntimeError("Newton diverged")
        return original(*callbacks, **options)

    monkeypatch.setattr(model, "_run", failing)
    expected = "a finite-difference run failed" if comm.size > 1 else "Newton diverged"
    with pytest.raises(RuntimeError, match=expected):
        model.evaluate(sensitivities=paths, tasks_comm=comm)
    assert model.values == values


def test_differences_take_a_history_at_the_same_values_as_their_unperturbed_run(comm):
    model = liverfx.prepare(viscous_ramp_hold(), comm=comm)
    paths = ["material.prony.tau_s[0]"]
    assert not model.direct_sensitivities(paths) and liverfx.prepare(smooth_punch(), comm=comm).direct_sensitivities(
        ["C10_Pa"])
    plain = model.evaluate()
    runs = model.forward_runs
    reused = model.evaluate(sensitivities=paths, base=plain)
    assert model.forward_runs - runs == 2  # the two perturbed runs only
    repeated = model.evaluate(sensitivities=paths)
    if comm.size == 1:
        assert np.array_equal(reused.sensitivity(paths[0]), repeated.sensitivity(paths[0]))
    else:  # MUMPS's parallel round-off (assert_same) over the difference step; seen once in a loaded 2-rank run
        np.testing.assert_allclose(reused.sensitivity(paths[0]), repeated.sensitivity(paths[0]), rtol=1e-6)
    assert_same(reused.force_N, repeated.force_N, comm)
    runs = model.forward_runs
    model.evaluate({"tau_s[0]": 1.1 * model.values[paths[0]]}, sensitivities=paths, base=plain)
    assert model.forward_runs - runs == 3, "a history at other values is not the unperturbed run"


def test_parameters_have_units_bounds_and_the_rebuild_flag(comm):
    model = liverfx.prepare(viscous_ramp_hold(), comm=comm)
    by_path = {p.path: p for p in model.parameters}
    c10 = by_path["material.C10_Pa"]
    assert (c10.unit, c10.low, c10.high, c10.source, c10.needs_rebuild) == \
        ("Pa", -1e6, 1e6, "preset gokgol2012.animal1", False)
    assert by_path["material.prony.tau_s[1]"].unit == "s"
    assert by_path["material.prony.alpha[0]"].value == 0.278
    assert by_path["geometry.mesh_size_mm"].needs_rebuild and by_path["geometry.mesh_size_mm"].unit == "mm"


def test_bad_values_raise_and_change_nothing(comm):
    model = liverfx.prepare(viscous_ramp_hold(), comm=comm)
    before = model.values
    with pytest.raises(ScenarioError, match=r"\[material.prony\].*sum\(alpha\)"):
        model.set_parameters({"alpha[0]": 0.8})
    with pytest.raises(ScenarioError, match=r"\[material\] C10_Pa must lie in"):
        model.set_parameters({"C10_Pa": 5e6})
    with pytest.raises(KeyError, match="'C10' is not a parameter of this model"):
        model.set_parameters({"C10": 400.0})
    with pytest.raises(ValueError, match="shape the mesh"):
        model.evaluate(sensitivities=["geometry.mesh_size_mm"])
    assert model.values == before


def test_a_mesh_parameter_rebuilds_the_model(comm):
    model = liverfx.prepare(smooth_punch(), comm=comm)
    cells = model.prepared.summary(status="completed", wall_time_s=0.0)["cells"]
    builds = gmsh_model.gmsh_builds["count"]
    model.set_parameters({"geometry.mesh_size_mm": 4.0})
    assert gmsh_model.gmsh_builds["count"] == builds + 1
    assert model.scenario.geometry.mesh_size_mm == 4.0
    assert model.prepared.summary(status="completed", wall_time_s=0.0)["cells"] > cells


def small_insertion() -> Scenario:
    """The 2 mm needle in a 10 x 12 mm block, 5 mm deep at 4 mm/s, a low J so that the crack runs within
    seconds (about 8 s an evaluation: a crack's steps are the costly ones, so it advances in the last only)."""
    return Scenario.from_toml(DEMOS / "gokgol_needle_2mm.toml").with_changes({
        "geometry.radius_mm": 10.0, "geometry.height_mm": 12.0, "geometry.mesh_size_mm": 2.0,
        "geometry.refine_size_mm": 0.5, "geometry.refine_depth_mm": 8.0,
        "loading.time_s": [0.0, 1.25], "loading.value": [0.0, 5.0], "loading.steps": 5,
        "fracture.toughness_J_m2": 3.0, "fracture.channel_energy_fraction": None,
        "geometry.channel_radius_mm": 0.286})


def test_insertion_reset_and_set_are_bit_identical(comm):
    """A needle with a crack: the crack, the ledger and the release bookkeeping are reset too."""
    scenario = small_insertion()
    model = Model(scenario, comm=comm)
    first = model.evaluate()
    assert first.column("released_nodes")[-1] > 0  # the crack advanced: there is crack state to reset
    values = {"fracture.toughness_J_m2": 3.2, "tool.friction_coefficient": 0.2, "material.C10_Pa": 450.0}
    original = {path: model.values[path] for path in values}
    changed = model.evaluate(values)
    assert changed.column("released_nodes")[-1] > 0
    fresh = Model(scenario.with_changes(values), comm=comm).evaluate()
    for column in ("force_N", "crack_length_mm", "tool_work_Nmm", "energy_balance_rel_error"):
        assert_same(changed.column(column), fresh.column(column), comm)
    model.set_parameters(original)
    assert_same(model.evaluate().force_N, first.force_N, comm)


def test_insertion_sensitivities_are_one_sided_at_a_bound_and_undefined_after_a_changed_release(comm):
    model = Model(small_insertion().with_changes({"tool.friction_coefficient": 0.0}), comm=comm)
    history = model.evaluate(sensitivities=["tool.friction_coefficient", "fracture.toughness_J_m2"])
    assert history.sensitivity_method == "central differences and one-sided differences"
    first = int(np.argmax(history.column("released_nodes") > 0))
    assert first > 0
    for path in ("tool.friction_coefficient", "fracture.toughness_J_m2"):
        slope = history.sensitivity(path)
        # friction acts on released crack faces only and J only decides releases: no effect before the first
        if comm.size == 1:
            assert np.all(slope[:first] == 0.0), path
        else:  # MUMPS's parallel round-off, ~1e-14 N, over the difference step
            np.testing.assert_allclose(slope[:first], 0.0, atol=1e-8 * np.max(np.abs(history.force_N)))
        undefined = history.sensitivity_undefined_from_s.get(path)
        if undefined is not None:  # NaN exactly from the step where a perturbed run released other nodes
            assert np.all(np.isnan(slope[history.time_s >= undefined]))
            assert not np.any(np.isnan(slope[history.time_s < undefined]))
        else:
            assert not np.any(np.isnan(slope))
    assert model.values["tool.friction_coefficient"] == 0.0  # the model is back at its values


def test_a_perturbed_run_with_another_substep_gives_a_slope_undefined_from_that_row(comm, monkeypatch):
    """Near an insertion's first rupture the substeps follow the release ratio, so a perturbed run may take one
    more: it is compared at the base run's times, and the slope is undefined (NaN) from the first row that
    differs, where the fit takes a secant, instead of the evaluation failing."""
    model = Model(viscous_ramp_hold(), comm=comm)
    path = "material.C10_Pa"
    plain = model.evaluate(sensitivities=[path], differences="forward")
    real = model._perturbed_runs

    def with_extra_row(plans, tasks_comm):
        runs = real(plans, tasks_comm)
        times, response, released = runs[path, 1.0]
        extra = 0.5 * (times[2] + times[3])
        runs[path, 1.0] = (np.insert(times, 3, extra), np.insert(response, 3, 0.5 * (response[2] + response[3])),
                           np.insert(released, 3, released[2]))
        return runs

    monkeypatch.setattr(model, "_perturbed_runs", with_extra_row)
    history = model.evaluate(sensitivities=[path], differences="forward")
    slope = history.sensitivity(path)
    # on several ranks MUMPS's round-off (1e-14 N) over the difference step: 1e-9 relative
    np.testing.assert_allclose(slope[:3], plain.sensitivity(path)[:3], rtol=1e-12 if comm.size == 1 else 1e-7)
    assert np.all(np.isnan(slope[3:]))
    assert history.sensitivity_undefined_from_s[path] == history.time_s[3]


@pytest.mark.parametrize("make, columns", [(viscous_ramp_hold, ("force_N",)),
                                           (small_insertion, ("force_N", "released_nodes"))])
def test_a_record_that_starts_in_the_air_is_the_same_history_later(comm, make, columns):
    """An onset of one step's travel: the first step is in the air (no force), and every later step is the
    onset-free history's step before it (the same depths at the same speed: a viscous law and a crack too)."""
    scenario = make().with_changes({"loading.time_s": [0.0, 1.0], "loading.value": [0.0, 4.0],
                                    "loading.steps": 4})
    model = Model(scenario, comm=comm)
    assert model._parameters["loading.onset_mm"].high == 4.0
    free = model.evaluate()
    late = model.evaluate({"onset_mm": 1.0})
    np.testing.assert_allclose(late.displacement_mm, free.displacement_mm - 1.0, rtol=0, atol=1e-12)
    assert abs(late.force_N[0]) < 1e-12
    for column in columns:
        np.testing.assert_allclose(late.column(column)[1:], free.column(column)[:-1], rtol=1e-9,
                                   atol=1e-12 * np.abs(free.column(column)).max())
    with pytest.raises(ScenarioError, match=r"\[loading\] onset_mm.*below the largest value 4 mm"):
        model.set_parameters({"onset_mm": 4.0})
    assert model.values["loading.onset_mm"] == 1.0


def test_an_onset_under_force_control_is_refused():
    with pytest.raises(ScenarioError, match=r"\[loading\] onset_mm.*applies to control = 'displacement'"):
        kobayashi_creep().with_changes({"loading.onset_mm": 0.5})
    assert "loading.onset_mm" not in liverfx.prepare(kobayashi_creep()).values


def test_the_channel_radius_is_evaluated_once_and_held(comm):
    """r0 from channel_energy_fraction shapes the mesh: the model holds it when J or the law change."""
    scenario = Scenario.from_toml(DEMOS / "gokgol_needle_2mm.toml").with_changes({
        "geometry.radius_mm": 10.0, "geometry.height_mm": 12.0, "geometry.mesh_size_mm": 4.0,
        "geometry.refine_size_mm": 1.0, "loading.value": [0.0, 2.0], "loading.steps": 2})
    model = Model(scenario, comm=comm)
    r0 = scenario.geometry.channel_radius_mm
    builds = gmsh_model.gmsh_builds["count"]
    model.set_parameters({"fracture.toughness_J_m2": 50.0, "material.C10_Pa": 300.0})
    assert gmsh_model.gmsh_builds["count"] == builds
    assert model.scenario.geometry.channel_radius_mm == r0 and model.scenario.fracture.channel_energy_fraction is None
    assert scenario.with_changes({"fracture.toughness_J_m2": 50.0}).geometry.channel_radius_mm != r0
    assert "fracture.channel_energy_fraction" in model.held["geometry.channel_radius_mm"]
    model.set_parameters({"geometry.channel_radius_mm": 0.3})  # a rebuild: now a value of its own
    assert model.held == {} and model.scenario.geometry.channel_radius_mm == 0.3


def test_with_changes_is_checked_like_a_file_and_keeps_every_key():
    scenario = Scenario.from_toml(DEMOS / "gokgol_needle_2mm.toml")
    changed = scenario.with_changes({"fracture.increment_mm": 0.5, "material.prony.alpha": [0.3, 0.2]})
    assert changed.fracture.increment_mm == 0.5
    assert tuple(changed.material.prony["alpha"]) == (0.3, 0.2)
    assert Scenario.from_dict(changed.to_dict()) == changed
    with pytest.raises(ScenarioError, match=r"\[tool\] friction_coefficient must be >= 0"):
        scenario.with_changes({"tool.friction_coefficient": -1.0})
    with pytest.raises(ScenarioError, match="is not a \\[section\\] key path"):
        scenario.with_changes({"C10_Pa": 1.0})


def kobayashi_creep() -> Scenario:
    """Kobayashi's in vitro slab under force control, coarse and short: 0.2 N in 4 s, held to 8 s."""
    return Scenario.from_toml(DEMOS / "kobayashi_in_vitro_creep.toml").with_changes({
        "geometry.mesh_size_mm": 10.0, "geometry.refine_size_mm": 2.0,
        "loading.time_s": [0.0, 4.0, 8.0], "loading.value": [0.0, 0.2, 0.2], "loading.steps": 8})


def test_a_new_fractional_order_refits_the_history_kernel(comm):
    """k shapes the fractional history's kernel: after set_parameters the model equals a fresh build with it, and
    under force control the response (and its sensitivity) is the displacement."""
    model = liverfx.prepare(kobayashi_creep(), comm=comm)
    assert model.response == "displacement_mm"
    base = model.evaluate()
    changed = model.evaluate({"material.k": 0.2})
    fresh = liverfx.prepare(kobayashi_creep().with_changes({"material.k": 0.2}), comm=comm).evaluate()
    assert_same(changed.displacement_mm, fresh.displacement_mm, comm)
    assert not np.allclose(changed.displacement_mm, base.displacement_mm, rtol=1e-3)
    slopes = model.evaluate(sensitivities=["E0_Pa"])
    assert slopes.sensitivity_method == "central differences"
    assert np.all(slopes.sensitivity("E0_Pa")[1:] < 0)  # a stiffer slab moves less under the same force


def test_every_shipped_scenario_round_trips():
    for path in sorted(DEMOS.glob("*.toml")):
        scenario = Scenario.from_toml(path)
        assert Scenario.from_dict(scenario.to_dict(), source=str(path)) == scenario, path.name


def test_an_inclusion_takes_the_differences_not_the_direct_method(comm):
    """The inclusion's law holds C10 scaled in Constants of its own: the direct method would miss that part."""
    scenario = smooth_punch(**{
        "geometry.kind": "plane_slab", "geometry.mode": "plane_strain", "geometry.radius_mm": None,
        "geometry.channel_radius_mm": None, "geometry.width_mm": 40.0, "geometry.thickness_mm": 10.0,
        "geometry.inclusion_center_mm": [0.0, 25.0], "geometry.inclusion_semi_axes_mm": [6.0, 4.0],
        "material.inclusion_stiffness_ratio": 0.5, "loading.value": [0.0, 3.0], "loading.steps": 3})
    model = liverfx.prepare(scenario, comm=comm)
    history = model.evaluate(sensitivities=["C10_Pa"])
    assert history.sensitivity_method == "central differences"
    assert np.all(history.sensitivity("C10_Pa") > 0)


def assert_set_equals_fresh(scenario, values, comm, columns=("force_N", "displacement_mm")):
    """Evaluating after set_parameters(values) compiles and meshes nothing and equals a fresh build."""
    model = Model(scenario, comm=comm)
    first = model.evaluate()
    before = counts()
    changed = model.evaluate(values)
    assert counts() == before
    fresh = Model(scenario.with_changes(values), comm=comm).evaluate()
    for column in columns:
        assert_same(changed.column(column), fresh.column(column), comm)
    assert not np.array_equal(changed.column(columns[0]), first.column(columns[0]))  # the values took effect
    return model


def test_the_punch_width_is_a_value_not_a_rebuild(comm):
    model = assert_set_equals_fresh(smooth_punch(), {"tool.radius_mm": 6.5}, comm)
    assert not {p.path: p for p in model.parameters}["tool.radius_mm"].needs_rebuild


def test_the_needle_size_and_angle_are_constants_of_the_contact_forms(comm):
    """A 2.5 mm needle with a 15 degree tip in the channel of the 2 mm one (r0 held): no new form, no new mesh."""
    values = {"tool.diameter_mm": 2.5, "tool.tip_angle_deg": 15.0}
    assert_set_equals_fresh(small_insertion(), values, comm, columns=("force_N", "crack_length_mm", "tool_work_Nmm"))


def test_the_thickness_and_the_footprint_are_constants_under_force_control(comm):
    """Kobayashi's force-controlled probe on a plane slab: the thickness and the probe's footprint radius."""
    scenario = Scenario.from_toml(DEMOS / "kobayashi_in_vitro_creep.toml").with_changes({
        "geometry.mesh_size_mm": 10.0, "geometry.refine_size_mm": 2.0, "loading.time_s": [0.0, 4.0, 6.0],
        "loading.value": [0.0, 0.1, 0.1], "loading.steps": 3})
    assert_set_equals_fresh(scenario, {"geometry.thickness_mm": 15.0, "tool.diameter_mm": 2.0}, comm,
                            columns=("displacement_mm", "force_N"))


def test_a_channel_too_wide_for_the_new_needle_is_refused_and_changes_nothing(comm):
    model = Model(small_insertion(), comm=comm)
    before = model.values
    with pytest.raises(ScenarioError, match=r"\[tool\].*channel_radius_mm"):
        model.set_parameters({"tool.diameter_mm": 0.5})  # its radius 0.25 mm < r0 = 0.286 mm
    assert model.values == before


def test_a_footprint_the_mesh_cannot_carry_is_refused_and_changes_nothing(comm):
    """The force driver measures the new footprint; when no quadrature point falls into it the model is put back
    as it was (Model.set_parameters re-applies the previous scenario)."""
    scenario = Scenario.from_toml(DEMOS / "kobayashi_in_vitro_creep.toml").with_changes({
        "geometry.mesh_size_mm": 10.0, "geometry.refine_size_mm": 2.0, "loading.time_s": [0.0, 4.0],
        "loading.value": [0.0, 0.1], "loading.steps": 2})
    model = Model(scenario, comm=comm)
    before = model.evaluate()
    with pytest.raises(ScenarioError, match="no quadrature point"):
        model.set_parameters({"tool.diameter_mm": 1e-4})
    assert model.scenario.tool.diameter_mm == scenario.tool.diameter_mm
    assert_same(model.evaluate().displacement_mm, before.displacement_mm, comm)
