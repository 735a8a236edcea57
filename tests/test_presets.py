import pytest

from liverfx.materials.fractional import KobayashiFractional
from liverfx.materials.hyperelastic import MooneyRivlin5
from liverfx.materials.presets import PRESETS, make_material, preset
from liverfx.materials.prony import Prony


def test_every_preset_builds_a_valid_law():
    for name in PRESETS:
        assert preset(name) is not None


def test_gokgol_animal1_reading_in_pascal():
    law = preset("gokgol2012.animal1")
    assert isinstance(law, Prony) and isinstance(law.base, MooneyRivlin5)
    assert law.base.shear_modulus_MPa * 1e6 == pytest.approx(2 * (417.31 + 417.09))  # about 1.7 kPa
    assert law.alpha == [0.278, 0.296] and law.tau_s == [1.162, 8.126]
    assert isinstance(preset("gokgol2012.animal1", viscous=False), MooneyRivlin5)


def test_kobayashi_table1_rows():
    law = preset("kobayashi2009.table1c")
    assert isinstance(law, KobayashiFractional)
    assert (law.E0_Pa, law.eps0, law.a_eps, law.k) == (5000.0, 0.1, 300000.0, 0.1)


def test_registry_errors_name_the_bad_key():
    with pytest.raises(KeyError, match="unknown material preset 'gokgol2012.animal4'"):
        preset("gokgol2012.animal4")
    with pytest.raises(ValueError, match="unknown material model 'ogden'"):
        make_material("ogden", {})
    with pytest.raises(ValueError, match=r"material.prony: unknown key\(s\) \['tau'\]"):
        make_material("linear_elastic", {"E_Pa": 1.0, "poisson": 0.3}, {"alpha": [0.1], "tau": [1.0]})
