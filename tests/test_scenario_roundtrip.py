"""Scenario.to_dict / from_dict / with_changes: every key survives a round trip (generated scenarios too)."""

import dataclasses
import json
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from liverfx.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]

#: Every section and key of a needle scenario set to a value that is not its default.
EVERY_KEY = {
    "title": "every key", "description": "each key away from its default",
    "geometry": {"kind": "axisymmetric_block", "mode": "axisymmetric", "radius_mm": 15.0, "height_mm": 25.0,
                 "mesh_size_mm": 3.0, "refine_size_mm": 0.6, "refine_depth_mm": 12.0, "refine_band_mm": 1.5,
                 "side_condition": "roller"},
    "material": {"preset": "gokgol2012.animal2", "viscous": True, "C10_Pa": 400.0, "bulk_modulus_Pa": 2e5,
                 "prony": {"alpha": [0.2, 0.3], "tau_s": [1.5, 9.0]}, "options": {"volumetric": "quadratic"}},
    "tool": {"kind": "needle", "diameter_mm": 2.5, "tip_angle_deg": 15.0, "tip_radius_mm": 0.2,
             "friction_coefficient": 0.3},
    "fracture": {"enabled": True, "toughness_J_m2": 90.0, "increment_mm": 0.5, "release_substeps": 8,
                 "release_ratio_step": 0.05, "channel_energy_fraction": 0.08, "precut_mm": 1.5,
                 "tip_cuts": True},
    "loading": {"control": "displacement", "time_s": [0.0, 2.0, 3.0], "value": [0.0, 6.0, 6.0], "steps": 30,
                "max_step_s": 0.05},
    "output": {"dir": "results/every-key", "track_points_mm": [[5.0, 20.0]]},
    "solver": {"formulation": "displacement", "degree": 1, "quadrature_degree": 4, "max_cutbacks": 3,
               "snes": {"snes_rtol": 1e-9}, "contact": {"penalty_scale": 300.0, "augmentations": 0,
                                                         "penetration_tolerance_mm": 0.02,
                                                         "friction_slip_mm": 0.005, "penalty_smoothing_mm": 0.01,
                                                         "push_held_tissue": True, "penalty_length_mm": 0.4}},
}


def round_trips(scenario: Scenario) -> None:
    data = scenario.to_dict()
    assert json.loads(json.dumps(data)) == data  # plain JSON data (summary.json)
    assert Scenario.from_dict(data, source=scenario.source) == scenario
    with tempfile.TemporaryDirectory() as folder:  # and as the TOML file a run keeps beside its results
        path = Path(folder) / "scenario.toml"
        path.write_text(scenario.to_toml())
        assert Scenario.from_toml(path) == scenario


def test_a_file_with_every_key_set_round_trips():
    scenario = Scenario.from_dict(EVERY_KEY, source="every-key.toml")
    round_trips(scenario)
    s = scenario
    assert (s.fracture.increment_mm, s.fracture.channel_energy_fraction, s.solver.contact.penalty_smoothing_mm,
            s.loading.max_step_s, s.solver.quadrature_degree, dict(s.material.options)) == \
        (0.5, 0.08, 0.01, 0.05, 4, {"volumetric": "quadratic"})
    assert (s.geometry.side_condition, s.tool.tip_radius_mm, s.fracture.release_substeps,
            s.fracture.release_ratio_step) == ("roller", 0.2, 8, 0.05)


needle_changes = st.fixed_dictionaries({
    "material.C10_Pa": st.floats(100.0, 2000.0), "material.C02_Pa": st.floats(-200.0, 2000.0),
    "material.prony.alpha": st.tuples(st.floats(0.01, 0.45), st.floats(0.01, 0.45)).map(list),
    "material.prony.tau_s": st.tuples(st.floats(0.1, 50.0), st.floats(0.1, 50.0)).map(list),
    "tool.friction_coefficient": st.floats(0.0, 1.0),
    "fracture.toughness_J_m2": st.floats(20.0, 300.0), "fracture.increment_mm": st.floats(0.1, 3.0),
    "fracture.release_substeps": st.integers(1, 32), "fracture.release_ratio_step": st.floats(1e-3, 0.1),
    "fracture.precut_mm": st.floats(0.0, 20.0),
    "tool.tip_radius_mm": st.floats(0.0, 0.9), "geometry.side_condition": st.sampled_from(["free", "roller"]),
    "loading.steps": st.integers(1, 200), "solver.contact.penalty_scale": st.floats(1.0, 1e4),
    "solver.contact.friction_slip_mm": st.floats(1e-4, 0.1), "solver.max_cutbacks": st.integers(0, 10),
})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(changes=needle_changes)
def test_generated_needle_scenarios_round_trip(changes):
    scenario = Scenario.from_toml(ROOT / "demos" / "gokgol_needle_2mm.toml").with_changes(changes)
    for path, value in changes.items():
        section, *keys = path.split(".")
        data = scenario.to_dict()[section]
        for key in keys:
            data = data[key]
        assert data == value, path
    round_trips(scenario)


slab_changes = st.fixed_dictionaries({
    "geometry.mesh_size_mm": st.floats(1.0, 10.0), "geometry.thickness_mm": st.floats(1.0, 40.0),
    "material.E0_Pa": st.floats(100.0, 1e5), "material.k": st.floats(0.01, 0.99),
    "material.poisson": st.floats(0.0, 0.49), "loading.value": st.floats(0.01, 2.0).map(lambda f: [0.0, f, f]),
}, optional={"geometry.mode": st.sampled_from(["plane_stress", "plane_strain"])})


@settings(max_examples=40, deadline=None)
@given(changes=slab_changes)
def test_generated_kobayashi_scenarios_round_trip(changes):
    base = Scenario.from_toml(ROOT / "demos" / "kobayashi_in_vitro_creep.toml")
    changes = {**changes, "geometry.refine_size_mm": min(0.5, changes["geometry.mesh_size_mm"])}
    round_trips(base.with_changes(changes))


# --- the serialiser is generic: each spec field is written under its own name unless its metadata says ---------

#: The spec fields a file gives under another key, or leaves out, and why; every other field of every spec is
#: written under its own name whenever it is not None.
NOT_UNDER_THEIR_OWN_NAMES = {
    "GeometrySpec.mesh_size_mm": "coarse = true derives it from the width",
    "GeometrySpec.channel_radius_mm": "a block's only, and [fracture] channel_energy_fraction derives it",
    "GeometrySpec.structured": "plane_slab only", "GeometrySpec.coarse": "plane_slab only",
    "GeometrySpec.half": "plane_slab only",
    "MaterialSpec.parameters": "its items are keys of [material]",
    "MaterialSpec.preset": "written with viscous, the switch of the preset's Prony series",
    "MaterialSpec.options": "left out when empty",
    "MaterialSpec.inclusion_stiffness_ratio": "only with an inclusion",
    "ToolSpec.radius_mm": "diameter_mm for needles and probes",
    "ToolSpec.tip_radius_mm": "needles only",
    "ToolSpec.shaft_friction": "its preset joins the table",
    "ToolSpec.shaft_friction_preset": "[tool.shaft_friction] preset",
    "FractureSpec.increment_mm": "only with a crack", "FractureSpec.release_substeps": "only with a crack",
    "FractureSpec.release_ratio_step": "only with a crack", "FractureSpec.precut_mm": "only with a crack",
    "FractureSpec.tip_cuts": "only with a node-release crack", "FractureSpec.model": "only with a crack",
    "FractureSpec.critical_opening_mm": "only with a cohesive crack",
    "FractureSpec.elastic_opening_fraction": "only with a cohesive crack",
    "FractureSpec.contact_stiffness_ratio": "only with a cohesive crack",
    "FractureSpec.contact_smoothing_ratio": "only with a cohesive crack",
    **{f"ContactSpec.{key}": "not with a cohesive crack (its penalty follows the cohesive law)" for key in (
        "penalty_scale", "augmentations", "penetration_tolerance_mm", "push_held_tissue", "penalty_length_mm",
        "penalty_smoothing_mm")},
    "Scenario.title": "left out when empty", "Scenario.description": "left out when empty",
}
SHAFT_AND_INCLUSION = {"tool.friction_coefficient": 0.0, "tool.shaft_friction": {"preset": "okamura2004.bovine_liver"},
                       "geometry.inclusion_center_mm": [5.0, 4.0], "geometry.inclusion_semi_axes_mm": [2.0, 2.0],
                       "material.inclusion_stiffness_ratio": 0.01}


def _specs(spec, table, path=""):
    """(spec, its written table, its path) for a spec and the specs inside it."""
    yield spec, table, path
    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        if dataclasses.is_dataclass(value):
            yield from _specs(value, table[f.name], f"{path}.{f.name}".lstrip("."))


def test_every_field_of_every_spec_is_written_or_documented():
    every = Scenario.from_dict(EVERY_KEY, source="every-key.toml")
    for scenario in (every, every.with_changes(SHAFT_AND_INCLUSION)):
        for spec, table, path in _specs(scenario, scenario.to_dict()):
            for f in dataclasses.fields(spec):
                name = f"{type(spec).__name__}.{f.name}"
                if not f.compare:
                    continue  # bookkeeping (the source file), not content
                if set(f.metadata) & {"stated_when", "written_as", "inline"}:
                    assert name in NOT_UNDER_THEIR_OWN_NAMES, f"{name}: document why it is not under its own name"
                elif getattr(spec, f.name) is not None:
                    assert f.name in table, f"[{path}] {f.name} is not written"
    assert every.to_dict()["tool"]["diameter_mm"] == 2.5
    written = every.with_changes(SHAFT_AND_INCLUSION).to_dict()
    assert written["tool"]["shaft_friction"]["preset"] == "okamura2004.bovine_liver"
    assert written["material"]["inclusion_stiffness_ratio"] == 0.01
    assert "channel_radius_mm" not in written["geometry"]  # derived from channel_energy_fraction when read


@pytest.mark.parametrize("path", ["geometry", "solver.contact"])
def test_a_field_added_to_a_spec_is_written_without_touching_to_dict(path):
    scenario = Scenario.from_dict(EVERY_KEY, source="every-key.toml")
    *outer, last = path.split(".")
    parents = [scenario]
    for name in outer:
        parents.append(getattr(parents[-1], name))
    spec = getattr(parents[-1], last)
    extended = dataclasses.make_dataclass(f"Extended{type(spec).__name__}",
                                          [("new_length_mm", float, dataclasses.field(default=0.5))],
                                          bases=(type(spec),), frozen=True)
    value = extended(**{f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)})
    for parent, name in zip(reversed(parents), reversed(path.split("."))):
        value = dataclasses.replace(parent, **{name: value})
    table = value.to_dict()
    for name in path.split("."):
        table = table[name]
    assert table["new_length_mm"] == 0.5
