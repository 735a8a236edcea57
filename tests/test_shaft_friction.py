"""Okamura's modified Karnopp shaft friction ([tool.shaft_friction]) wired into the needle runs."""

from pathlib import Path

import numpy as np
import pytest

from liverfx.contact import KarnoppShaftFriction
from liverfx.demos.discrepancy import NEEDLE_RAMP_END_S, NEEDLE_SPEED_MM_S, needle_experiment
from liverfx.model import Model
from liverfx.papers import OKAMURA_KARNOPP_BOVINE_LIVER, OKAMURA_KARNOPP_TABLE1
from liverfx.scenario import Scenario, ScenarioError

DEMOS = Path(__file__).resolve().parents[1] / "demos"
OKAMURA = {"preset": "okamura2004.bovine_liver"}


SPEED_MM_S, RAMP_END_S = NEEDLE_SPEED_MM_S, NEEDLE_RAMP_END_S


def needle(**changes) -> Scenario:
    """The needle effects' experiment on a finer mesh with 8 steps: the crack first advances at 5 mm."""
    return needle_experiment(**{"geometry.mesh_size_mm": 2.0, "geometry.refine_size_mm": 0.5,
                                "geometry.refine_depth_mm": 8.0, "loading.steps": 8, **changes})


def test_the_preset_is_table_one_in_liverfx_units():
    spec = needle(**{"tool.shaft_friction": OKAMURA}).tool.shaft_friction
    assert spec["C_p_N_mm"] == OKAMURA_KARNOPP_TABLE1["C_p"][0] / 1000.0  # 10.57 N/m
    assert spec["b_n_Ns_mm2"] == OKAMURA_KARNOPP_TABLE1["b_n"][0] / 1e6  # -293.08 N s/m^2
    assert dict(spec) == OKAMURA_KARNOPP_BOVINE_LIVER


@pytest.mark.parametrize("changes, message", [
    ({"tool.friction_coefficient": 0.8, "tool.shaft_friction": OKAMURA},
     r"\[tool\] friction_coefficient must be 0 with \[tool.shaft_friction\]"),
    ({"tool.shaft_friction": {"C_p_N_mm": 0.01}}, r"\[tool.shaft_friction\] D_p_N_mm is required without a preset"),
    ({"tool.shaft_friction": {**OKAMURA, "C_n_N_mm": 0.01}}, r"\[tool.shaft_friction\] C_n_N_mm must be <= 0"),
    ({"tool.shaft_friction": {**OKAMURA, "half_band_mm_s": 0.0}}, r"half_band_mm_s must be > 0"),
    ({"tool.shaft_friction": {"preset": "okamura"}}, r"preset must be one of okamura2004.bovine_liver"),
    ({"tool.shaft_friction": {**OKAMURA, "C_p": 0.01}}, r"\[tool.shaft_friction\] C_p is not a known key"),
    ({"tool.shaft_friction": OKAMURA, "fracture.enabled": False, "fracture.toughness_J_m2": None,
      "fracture.increment_mm": None, "fracture.release_substeps": None, "fracture.release_ratio_step": None,
      "fracture.precut_mm": None, "fracture.tip_cuts": None, "fracture.model": None},
     r"\[tool.shaft_friction\] acts along the opened crack faces"),
])
def test_what_the_shaft_friction_cannot_take_is_refused_when_read(changes, message):
    with pytest.raises(ScenarioError, match=message):
        needle(**changes)


def test_a_scenario_with_shaft_friction_round_trips():
    scenario = needle(**{"tool.shaft_friction": {**OKAMURA, "C_p_N_mm": 0.02}})
    data = scenario.to_dict()
    assert data["tool"]["shaft_friction"]["C_p_N_mm"] == 0.02
    assert Scenario.from_dict(data, source=scenario.source) == scenario


@pytest.fixture(scope="module")
def histories():
    """The same insertion without and with Okamura's shaft friction, and with a larger dynamic friction."""
    without = Model(needle()).evaluate()
    model = Model(needle(**{"tool.shaft_friction": OKAMURA}))
    with_friction = model.evaluate()
    stronger = model.evaluate({"tool.shaft_friction.C_p_N_mm": 0.05})
    assert model.forward_runs == 1  # the friction acts after the solve: the second evaluation reused the first
    slope = model.evaluate(sensitivities=["C_p_N_mm"], differences="forward").sensitivity("C_p_N_mm")
    assert model.forward_runs == 1
    return without, with_friction, stronger, slope


def test_shaft_friction_is_karnopps_law_times_the_contact_length(histories):
    without, history, *_ = histories
    friction = history.column("shaft_friction_N")
    length = history.column("contact_length_mm")
    released = history.column("released_nodes") > 0
    assert released.any() and not released.all()
    # no opened crack face before the first release: no shaft in contact, no friction
    assert np.all(length[~released] == 0.0) and np.all(friction[~released] == 0.0)
    assert np.all(length[released] > 0.0)
    assert np.all(length <= history.crack_length_mm + 1e-12)  # only the opened faces carry it
    law = KarnoppShaftFriction(**OKAMURA_KARNOPP_BOVINE_LIVER)
    speed = np.where(history.time_s <= RAMP_END_S + 1e-9, SPEED_MM_S, 0.0)
    np.testing.assert_allclose(friction, law.force_N(speed, length), rtol=1e-14, atol=0.0)
    ramp = released & (history.time_s <= RAMP_END_S)
    assert ramp.any() and (released & (history.time_s > RAMP_END_S)).any()
    np.testing.assert_allclose(friction[ramp], (0.01057 + 0.00021231 * SPEED_MM_S) * length[ramp], rtol=1e-12)
    # the shaft friction is a force on the tool: the tissue's own response is the run without it, which reports
    # the same contact length (what a friction fitted to it would act on)
    np.testing.assert_allclose(history.force_N - friction, without.force_N, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(without.column("contact_length_mm"), length)
    assert "shaft_friction_N" not in without.columns


def test_a_new_dynamic_friction_reaches_the_force_without_a_new_model(histories):
    _, history, stronger, slope = histories
    advancing = history.time_s <= RAMP_END_S + 1e-9
    expected = history.force_N + (0.05 - 0.01057) * history.column("contact_length_mm") * advancing
    np.testing.assert_allclose(stronger.force_N, expected, rtol=1e-12, atol=1e-14)
    # the force is linear in C_p: its slope is the contact length while the needle advances
    np.testing.assert_allclose(slope, history.column("contact_length_mm") * advancing, rtol=1e-6, atol=1e-12)
