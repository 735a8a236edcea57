"""Okamura et al. (2004, Table II): a larger needle raises the slope of the penetration force.

Two needles with the same 12 degree wedge tip, 2 and 4 mm wide, are pushed 20 mm into the frictional plane crack
half slab (liverfx.verification.needle_size_penetration_slope). Measured on this machine (dolfinx 0.5.2, 1 rank):
slopes 0.296 and 0.632 N/mm (ratio 2.1), rupture at 8.0 mm for both, energy balance within 2.2 % of the tool
work at every step (1.4 % over the fitted rows), no failed release path, about 70 s for both runs.
"""

import pytest


@pytest.fixture(scope="module")
def slopes():
    from liverfx.verification import needle_size_penetration_slope

    return {d: needle_size_penetration_slope(d) for d in (2.0, 4.0)}


@pytest.mark.serial
@pytest.mark.slow
def test_larger_needle_raises_the_penetration_force_slope(slopes):
    small, large = slopes[2.0], slopes[4.0]
    for result in (small, large):
        assert result["release_failures"] == []
        # >= 8 mm of penetration in the fit, which starts 2 mm after the first release
        assert result["fit_depths_mm"][1] - result["fit_depths_mm"][0] >= 8.0
        assert result["penetration_slope_N_per_mm"] > 0.1  # measured 0.296 (2 mm) and 0.632 (4 mm)
    # Same tip up to the 2 mm needle's shoulder, so the same deformation and rupture (measured 8.0 mm, 9.73 N):
    # the difference in slope is the width's alone.
    assert large["rupture_depth_mm"] == pytest.approx(small["rupture_depth_mm"], abs=0.5)
    # Measured ratio 2.1; the 2 mm slope moved between 0.23 and 0.30 N/mm with the step count, the release
    # substeps, the penalty and its smoothing (the sawtooth of the 1 mm crack increments), hence the margin.
    assert large["penetration_slope_N_per_mm"] > 1.5 * small["penetration_slope_N_per_mm"]


@pytest.mark.serial
@pytest.mark.slow
def test_frictional_insertion_energy_balance_closes(slopes):
    for result in slopes.values():
        # Measured 2.2 % (at 2 mm depth, before rupture: 1 mm steps on the stiffening contact) and 1.4 % over the
        # fitted rows (8 release substeps; 16 give about 0.1 %).
        assert result["energy_balance_max_rel_error"] < 0.03
        assert result["energy_balance_fit_max_rel_error"] < 0.02
        assert result["friction_work_Nmm"] > 0


@pytest.mark.serial
@pytest.mark.slow
def test_needle_size_penetration_slope_keeps_its_stored_figures(slopes, stored_figures):
    for diameter, result in slopes.items():
        stored_figures("needle_size_penetration_slope", str(diameter), result)
