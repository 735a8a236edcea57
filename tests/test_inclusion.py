"""The soft inclusion on a fixed mesh ([material.soft_inclusion], liverfx.materials.inclusion): closed forms,
moved without a new mesh or compilation, its parameters' sensitivities, and the scenario's checks."""

import numpy as np
import pytest

import liverfx
from liverfx.scenario import ScenarioError
from test_model import assert_same, counts, smooth_punch, viscous_ramp_hold

REGION = {"y_mm": 25.0, "radius_mm": 8.0, "stiffness_ratio": 0.1}


def with_region(scenario, **region):
    return scenario.with_changes({"material.soft_inclusion": {**REGION, **region}})


@pytest.mark.parametrize("make", [smooth_punch, viscous_ramp_hold], ids=["elastic", "prony"])
def test_a_region_over_the_whole_body_scales_the_force_and_a_ratio_of_one_changes_nothing(comm, make):
    """Every modulus times q is the stress times q: under displacement control the same displacements, and the
    force times q, for an elastic and a viscous (Prony) tissue alike."""
    base = liverfx.prepare(make(), comm=comm).evaluate().force_N
    everywhere = with_region(make(), radius_mm=1000.0, transition_mm=1e-3, stiffness_ratio=0.3)
    np.testing.assert_allclose(liverfx.prepare(everywhere, comm=comm).evaluate().force_N, 0.3 * base, rtol=1e-10)
    assert_same(liverfx.prepare(with_region(make(), stiffness_ratio=1.0), comm=comm).evaluate().force_N, base, comm)
    softer = liverfx.prepare(with_region(make()), comm=comm).evaluate().force_N
    assert np.all(softer[1:] < 0.99 * base[1:])


def test_moving_the_region_needs_no_mesh_and_no_compilation_and_equals_a_fresh_build(comm):
    model = liverfx.prepare(with_region(smooth_punch()), comm=comm)
    first = model.evaluate().force_N
    before = counts()
    moved = {"material.soft_inclusion.y_mm": 30.0, "material.soft_inclusion.radius_mm": 6.0, "stiffness_ratio": 0.2}
    again = model.evaluate(moved).force_N
    assert counts() == before
    assert not np.allclose(again, first)
    fresh = liverfx.prepare(with_region(smooth_punch(), y_mm=30.0, radius_mm=6.0, stiffness_ratio=0.2), comm=comm)
    assert_same(again, fresh.evaluate().force_N, comm)
    # the default edge: half the mesh size, whatever the radius
    assert model.values["material.soft_inclusion.transition_mm"] == pytest.approx(2.5)


def test_the_regions_sensitivities_are_direct_and_agree_with_finite_differences(comm):
    model = liverfx.prepare(with_region(smooth_punch()), comm=comm)
    paths = ["material.soft_inclusion.y_mm", "material.soft_inclusion.radius_mm",
             "material.soft_inclusion.stiffness_ratio", "material.C10_Pa"]
    direct = model.evaluate(sensitivities=paths)
    assert direct.sensitivity_method == "direct"
    for path in paths[:3]:
        value = model.values[path]
        step = 1e-4 * value
        plus = model.evaluate({path: value + step}).force_N
        minus = model.evaluate({path: value - step}).force_N
        model.set_parameters({path: value})
        np.testing.assert_allclose(direct.sensitivity(path), (plus - minus) / (2 * step), rtol=1e-5,
                                   atol=1e-9, err_msg=path)
    # moving the region up, closer to the punch, softens the response; a stiffer region stiffens it
    assert direct.sensitivity("y_mm")[-1] < 0 and direct.sensitivity("stiffness_ratio")[-1] > 0


def test_the_scenario_checks_the_region():
    with pytest.raises(ScenarioError, match=r"\[material.soft_inclusion\] radius_mm is required"):
        smooth_punch().with_changes({"material.soft_inclusion": {"y_mm": 25.0, "stiffness_ratio": 0.1}})
    with pytest.raises(ScenarioError, match=r"\[material.soft_inclusion\] stiffness_ratio must be > 0, got 0"):
        with_region(smooth_punch(), stiffness_ratio=0.0)
    with pytest.raises(ScenarioError, match=r"\[material.soft_inclusion\] centre \(0, 45\) mm lies outside the "
                                            r"geometry \(x in \[0, 30\], y in \[0, 40\]\)"):
        with_region(smooth_punch(), y_mm=45.0)
    with pytest.raises(ScenarioError, match=r"\[material.soft_inclusion\] x is not a known key; known keys: x_mm"):
        with_region(smooth_punch(), x_mm=0.0).with_changes({"material.soft_inclusion.x": 1.0})
    meshed = smooth_punch(**{"geometry.inclusion_center_mm": [0.0, 20.0], "geometry.inclusion_semi_axes_mm": [5.0, 3.0],
                             "geometry.refine_depth_mm": 10.0})
    with pytest.raises(ScenarioError, match=r"two inclusions: give one"):
        with_region(meshed)
    written = with_region(smooth_punch()).to_dict()["material"]["soft_inclusion"]
    assert written == {**REGION, "x_mm": 0.0}  # the edge left out: it follows the mesh


def test_a_fit_keeps_the_regions_centre_inside_the_geometry(comm):
    """The scenario refuses a centre outside the body, so the model's bounds keep a fit's trial values inside, and
    a position is not log-scaled (the axis, x = 0, is a natural value)."""
    model = liverfx.prepare(with_region(smooth_punch()), comm=comm)
    declared = {p.name: p for p in model.parameters if p.path.startswith("material.soft_inclusion.")}
    geometry = model.scenario.geometry
    assert (declared["y_mm"].low, declared["y_mm"].high) == (0.0, geometry.height_mm)
    assert (declared["x_mm"].low, declared["x_mm"].high) == geometry.x_range_mm
    assert not declared["y_mm"].log_scalable and declared["radius_mm"].log_scalable
    assert declared["radius_mm"].low == 0.0
