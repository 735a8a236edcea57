"""Scenario.to_dict / from_dict / with_changes: every key survives a round trip (generated scenarios too)."""

import json
from pathlib import Path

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
                 "release_ratio_step": 0.05, "channel_energy_fraction": 0.08},
    "loading": {"control": "displacement", "time_s": [0.0, 2.0, 3.0], "value": [0.0, 6.0, 6.0], "steps": 30,
                "max_step_s": 0.05},
    "output": {"dir": "results/every-key", "track_points_mm": [[5.0, 20.0]]},
    "solver": {"formulation": "displacement", "degree": 1, "quadrature_degree": 4, "max_cutbacks": 3,
               "snes": {"snes_rtol": 1e-9}, "contact": {"penalty_scale": 300.0, "augmentations": 0,
                                                         "penetration_tolerance_mm": 0.02,
                                                         "friction_slip_mm": 0.005, "penalty_smoothing_mm": 0.01}},
}


def round_trips(scenario: Scenario) -> None:
    data = scenario.to_dict()
    assert json.loads(json.dumps(data)) == data  # plain JSON data (summary.json)
    assert Scenario.from_dict(data, source=scenario.source) == scenario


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
