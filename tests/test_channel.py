"""The axisymmetric crack's regularisation: the needle in a pre-cut channel, and the energy the channel stores."""

import math

import numpy as np
import pytest
from scipy.integrate import trapezoid

from liverfx.fracture import channel_opening_energy_N, channel_radius_for_energy_fraction_mm
from liverfx.geometry.tools import NUMPY_OPS, ChannelNeedle, Needle
from liverfx.materials.hyperelastic import MooneyRivlin5, NeoHookean
from liverfx.materials.presets import preset


def _sdf(tool, x, y):
    return np.broadcast_arrays(*tool.signed_distance(np.asarray(x, float), np.asarray(y, float), 0.0, NUMPY_OPS))


def test_channel_needle_is_the_shifted_cone_on_the_tissue_side_and_continues_from_the_wall_inside_the_channel():
    needle, r0 = Needle.gokgol(2.0), 0.25
    tool = ChannelNeedle(needle, r0)
    core = Needle(2.0 - 2 * r0, needle.tip_angle_deg)
    x, y = np.meshgrid(np.linspace(0.0, 3.0, 31), np.linspace(-1.0, 12.0, 27))
    got, expected = _sdf(tool, x, y), _sdf(core, x, y)
    assert np.allclose(got, expected, atol=1e-14)
    # inside the channel (x < 0 relative to the wall) the distance goes on from the wall with the wall's normal,
    # not mirrored: beside the cone a point is that much deeper inside, below the tip no nearer to it
    inside, axis = _sdf(tool, -0.2 + 0 * y, y), _sdf(core, 0 * y, y)
    assert np.allclose(inside[0], axis[0] - 0.2 * axis[1], atol=1e-14)
    assert np.allclose(inside[1:], axis[1:], atol=1e-14)
    below_tip = y[:, 0] < 0.0
    assert np.allclose(inside[0][below_tip], -y[below_tip], atol=1e-14)
    mirrored = _sdf(core, -0.2 + 0 * y, y)
    assert not np.allclose(mirrored[0], inside[0])  # what a plain shifted needle would do
    # the shaft radius, tip angle and the crack area per mm are the real needle's
    assert tool.diameter_mm == 2.0 and tool.tip_angle_deg == needle.tip_angle_deg
    assert tool.shaft_radius_mm == 1.0
    assert tool.crack_area_per_advance_mm2("axisymmetric") == pytest.approx(math.pi * 2.0)
    assert tool.tip_length_mm == pytest.approx((1.0 - r0) / math.tan(math.radians(needle.tip_angle_deg / 2)))


@pytest.mark.parametrize("r0", [-0.1, 1.0, float("nan"), "0.2"])
def test_channel_needle_rejects_a_channel_radius_outside_the_needle(r0):
    with pytest.raises(ValueError, match="channel_radius_mm"):
        ChannelNeedle(Needle.gokgol(2.0), r0)


def test_opening_energy_is_logarithmic_for_neo_hookean():
    """Far from the channel the closed form is mu pi R^2 ln(R / r0) + const: each decade of r0 adds mu pi R^2 ln 10."""
    mu_MPa, R = 1e-3, 1.0
    law = NeoHookean(shear_modulus_Pa=1e3 * mu_MPa * 1e3, bulk_modulus_Pa=1e8)
    energies = [channel_opening_energy_N(law, r0, R) for r0 in (1e-3, 1e-4, 1e-5)]
    per_decade = mu_MPa * math.pi * R ** 2 * math.log(10.0)
    assert np.diff(energies) == pytest.approx([per_decade, per_decade], rel=1e-4)


def test_opening_energy_grows_like_the_square_of_R_over_r0_for_quadratic_mooney_rivlin_terms():
    law = MooneyRivlin5(C10_Pa=0.0, C01_Pa=1e-9, C20_Pa=400.0, bulk_modulus_Pa=1e6)
    ratio = channel_opening_energy_N(law, 1e-3, 1.0) / channel_opening_energy_N(law, 2e-3, 1.0)
    assert ratio == pytest.approx(4.0, rel=2e-3)


def test_opening_energy_against_a_direct_quadrature_for_gokgol_animal_1():
    law = preset("gokgol2012.animal1", viscous=True)
    c = dict(law.base.values)
    r0, R = 0.25, 1.0
    rho = np.geomspace(r0, 1e4, 400001)
    stretch2 = 1.0 + (R * R - r0 * r0) / rho ** 2
    x = stretch2 + 1.0 / stretch2 - 2.0
    W_MPa = 1e-6 * ((c["C10_Pa"] + c["C01_Pa"]) * x + (c["C20_Pa"] + c["C11_Pa"] + c["C02_Pa"]) * x * x)
    direct = trapezoid(W_MPa * 2 * np.pi * rho, rho)  # numpy 2 deprecates np.trapz
    assert channel_opening_energy_N(law, r0, R) == pytest.approx(direct, rel=1e-6)
    # the default demo's channel: 7 % of J pi d for the 2 mm needle (J = 110.83 J/m^2)
    assert channel_opening_energy_N(law, r0, R) / (110.83e-3 * math.pi * 2.0) == pytest.approx(0.0711, abs=5e-4)


def test_channel_radius_for_an_energy_fraction_inverts_the_opening_energy():
    law = preset("gokgol2012.animal1", viscous=True)
    r0 = channel_radius_for_energy_fraction_mm(law, 2.0, 110.83, fraction=0.1)
    assert channel_opening_energy_N(law, r0, 1.0) == pytest.approx(0.1 * 110.83e-3 * math.pi * 2.0, rel=1e-7)
    assert channel_radius_for_energy_fraction_mm(law, 2.0, 110.83, fraction=0.05) > r0
    with pytest.raises(ValueError, match="fraction"):
        channel_radius_for_energy_fraction_mm(law, 2.0, 110.83, fraction=1.5)
    with pytest.raises(ValueError, match="channel_radius_mm"):
        channel_opening_energy_N(law, 0.0, 1.0)


@pytest.mark.parametrize("diameter_mm", [2, 3, 4, 5])
def test_shipped_needle_scenarios_use_the_five_percent_channel(diameter_mm):
    from pathlib import Path

    from liverfx.papers import GOKGOL_TOUGHNESS_J_M2
    from liverfx.scenario import Scenario

    path = Path(__file__).parents[1] / "demos" / f"gokgol_needle_{diameter_mm}mm.toml"
    scenario = Scenario.from_toml(path)
    assert scenario.fracture.channel_energy_fraction == 0.05
    law = preset(scenario.material.preset, viscous=True)
    expected = channel_radius_for_energy_fraction_mm(law, diameter_mm, GOKGOL_TOUGHNESS_J_M2[diameter_mm], 0.05)
    assert scenario.geometry.channel_radius_mm == pytest.approx(expected, rel=1e-9), path.name
    # the radius follows the toughness (a file with a hard-coded r0 went stale when J changed)
    softer = scenario.with_changes({"fracture.toughness_J_m2": 0.5 * GOKGOL_TOUGHNESS_J_M2[diameter_mm]})
    assert softer.geometry.channel_radius_mm > scenario.geometry.channel_radius_mm
