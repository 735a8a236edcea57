"""Gokgol 2012 double-insertion toughness (eqs. 1-4) and the toughness-diameter line (Fig. 8, Fig. 14)."""

import math

import numpy as np
import pytest

from liverfx.analysis.toughness import double_insertion_toughness, toughness_line
from liverfx.papers import GOKGOL_TABLE4_TOUGHNESS_J_M2, GOKGOL_TOUGHNESS_J_M2

TRUE_J_M2 = 70.63  # Gokgol Table 2, 3 mm needle
DIAMETER_MM = 3.0
RUPTURE_MM = 9.0
NOISE_N = 0.005  # 5 mN Gaussian, on both records


def printed(value: float, digits: str) -> bool:
    """``value`` rounds to the printed ``digits`` (half a unit of the last printed place, either side)."""
    decimals = len(digits.partition(".")[2])
    return abs(value - float(digits)) <= 0.5 * 10.0 ** -decimals * (1 + 1e-9)


def second_force_N(u):
    """The free pass through the cut: friction growing with the inserted length and a little stiffness."""
    return 0.02 * u + 0.002 * u**2


def double_insertion(seed=7):
    """Two records of one spot: the first deforms the tissue up to the rupture at 9 mm, then cuts, adding
    J pi d per mm to the free pass; the second, sampled more coarsely and from 0.1 mm, is the free pass."""
    rng = np.random.default_rng(seed)
    cutting_N = TRUE_J_M2 * 1e-3 * math.pi * DIAMETER_MM  # J in N/mm times the circumference
    u1 = np.linspace(0.0, 20.0, 4001)
    f1 = np.where(u1 <= RUPTURE_MM, 0.2 * u1 + 0.01 * u1**2, second_force_N(u1) + cutting_N)
    u2 = np.linspace(0.1, 20.0, 2857)
    first = {"displacement_mm": u1, "force_N": f1 + rng.normal(0.0, NOISE_N, u1.size)}
    second = {"displacement_mm": u2, "force_N": second_force_N(u2) + rng.normal(0.0, NOISE_N, u2.size)}
    return first, second


def test_a_synthetic_double_insertion_gives_back_its_toughness():
    first, second = double_insertion()
    result = double_insertion_toughness(first, second, diameter_mm=DIAMETER_MM)
    assert result.value("toughness_J_m2") == pytest.approx(TRUE_J_M2, rel=0.03)
    assert result.value("rupture_displacement_mm") == pytest.approx(RUPTURE_MM, abs=0.02)
    assert result.value("crack_area_mm2") == pytest.approx(math.pi * DIAMETER_MM * (20.0 - RUPTURE_MM), rel=1e-3)
    assert "toughness_J_m2" in result.report()


def test_a_known_crack_area_replaces_gokgols_travel_times_circumference():
    """A crack that ran ahead of the tip: the same work over the true (larger) cut area gives a smaller J."""
    first, second = double_insertion()
    gokgol = double_insertion_toughness(first, second, diameter_mm=DIAMETER_MM)
    area = 2.0 * gokgol.value("crack_area_mm2")
    known = double_insertion_toughness(first, second, diameter_mm=DIAMETER_MM, crack_area_mm2=area)
    assert known.value("crack_area_mm2") == area
    assert known.value("fracture_work_N_mm") == gokgol.value("fracture_work_N_mm")
    assert known.value("toughness_J_m2") == pytest.approx(0.5 * gokgol.value("toughness_J_m2"), rel=1e-12)
    with pytest.raises(ValueError, match=r"^double insertion: crack_area_mm2 must be positive, got -1.0$"):
        double_insertion_toughness(first, second, diameter_mm=DIAMETER_MM, crack_area_mm2=-1.0)


def test_a_known_rupture_starts_the_stage_where_no_drop_shows_it():
    """A first insertion whose indentation rises straight into the cutting force, without a drop (a tip that
    cuts from its first contact with the held front): Gokgol's peak-before-a-drop finds nothing, the rupture
    given gives back J."""
    first, second = double_insertion()
    u1 = first["displacement_mm"]
    cutting_N = TRUE_J_M2 * 1e-3 * math.pi * DIAMETER_MM
    at_rupture = second_force_N(RUPTURE_MM) + cutting_N
    smooth = np.where(u1 <= RUPTURE_MM, at_rupture * (u1 / RUPTURE_MM) ** 2, second_force_N(u1) + cutting_N)
    no_drop = {**first, "force_N": smooth}
    with pytest.raises(ValueError, match=r"^first insertion: no rupture found"):
        double_insertion_toughness(no_drop, second, diameter_mm=DIAMETER_MM)
    given = double_insertion_toughness(no_drop, second, diameter_mm=DIAMETER_MM, rupture_displacement_mm=RUPTURE_MM)
    assert given.value("toughness_J_m2") == pytest.approx(TRUE_J_M2, rel=0.01)
    assert given.value("rupture_displacement_mm") == RUPTURE_MM
    assert given.value("rupture_force_N") == pytest.approx(at_rupture, rel=1e-6)
    # on the record with its drop, the rupture given where Gokgol's rule finds it gives the same J
    found = double_insertion_toughness(first, second, diameter_mm=DIAMETER_MM)
    again = double_insertion_toughness(first, second, diameter_mm=DIAMETER_MM,
                                       rupture_displacement_mm=found.value("rupture_displacement_mm"))
    assert again.value("toughness_J_m2") == found.value("toughness_J_m2")
    for outside in (20.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match=r"^double insertion: rupture_displacement_mm must lie in the first "
                                             r"insertion's 0\.\.20 mm, got "):
            double_insertion_toughness(first, second, diameter_mm=DIAMETER_MM, rupture_displacement_mm=outside)


def test_the_stage_from_the_bottom_of_an_unstable_drop_leaves_out_the_run():
    """A rupture whose force falls over 1 mm (the crack running ahead of the tip, paid by the energy the
    indentation stored): from the peak the fall's work difference counts as cutting and J comes out high; from
    the bottom of the drop, where the tip sits in the open crack as in the second insertion, J comes back."""
    first, second = double_insertion()
    u1 = first["displacement_mm"]
    cutting_N = TRUE_J_M2 * 1e-3 * math.pi * DIAMETER_MM
    bottom_mm = RUPTURE_MM + 1.0
    peak_N, after_N = 0.2 * RUPTURE_MM + 0.01 * RUPTURE_MM**2, second_force_N(bottom_mm) + cutting_N
    falling = peak_N + (after_N - peak_N) * (u1 - RUPTURE_MM) / (bottom_mm - RUPTURE_MM)
    clean = np.where(u1 <= RUPTURE_MM, 0.2 * u1 + 0.01 * u1**2,
                     np.where(u1 <= bottom_mm, falling, second_force_N(u1) + cutting_N))
    noise = first["force_N"] - np.where(u1 <= RUPTURE_MM, 0.2 * u1 + 0.01 * u1**2, second_force_N(u1) + cutting_N)
    running = {**first, "force_N": clean + noise}
    from_peak = double_insertion_toughness(running, second, diameter_mm=DIAMETER_MM)
    from_bottom = double_insertion_toughness(running, second, diameter_mm=DIAMETER_MM, stage_start="drop_bottom")
    assert from_peak.value("toughness_J_m2") > 1.1 * TRUE_J_M2
    assert from_bottom.value("toughness_J_m2") == pytest.approx(TRUE_J_M2, rel=0.03)
    assert from_bottom.value("rupture_displacement_mm") == pytest.approx(RUPTURE_MM, abs=0.02)
    assert from_bottom.value("stage_start_mm") == pytest.approx(bottom_mm, abs=0.3)
    assert from_peak.value("stage_start_mm") == from_peak.value("rupture_displacement_mm")
    assert from_bottom.value("crack_area_mm2") == pytest.approx(
        math.pi * DIAMETER_MM * (20.0 - from_bottom.value("stage_start_mm")), rel=1e-9)
    with pytest.raises(ValueError, match=r"^double insertion: stage_start must be one of rupture, drop_bottom, "
                                         r"got 'bottom'$"):
        double_insertion_toughness(running, second, diameter_mm=DIAMETER_MM, stage_start="bottom")
    with pytest.raises(ValueError, match=r"^double insertion: rupture_displacement_mm starts the stage where it "
                                         r"is given; stage_start='drop_bottom' starts it at the first drop"):
        double_insertion_toughness(running, second, diameter_mm=DIAMETER_MM, stage_start="drop_bottom",
                                   rupture_displacement_mm=RUPTURE_MM)
    ends_falling = {"displacement_mm": u1[u1 <= bottom_mm], "force_N": (clean + noise)[u1 <= bottom_mm]}
    with pytest.raises(ValueError, match=r"^first insertion: its first drop ends at its last row \(10 mm\)"):
        double_insertion_toughness(ends_falling, second, diameter_mm=DIAMETER_MM, stage_start="drop_bottom")


def test_a_shifted_second_record_changes_the_toughness():
    """The difference of the two records is what counts: a second insertion 10 % stronger lowers J."""
    first, second = double_insertion()
    stronger = {**second, "force_N": 1.1 * second["force_N"]}
    J = double_insertion_toughness(first, stronger, diameter_mm=DIAMETER_MM).value("toughness_J_m2")
    assert J < 0.9 * TRUE_J_M2


@pytest.mark.parametrize("table, slope_digits, intercept_digits, stderr_digits, r2_digits", [
    (GOKGOL_TOUGHNESS_J_M2, "-29.03", "164.0", "10.4", "0.981"),  # Table 2, bovine liver
    (GOKGOL_TABLE4_TOUGHNESS_J_M2, "-37.09", "209.5", "19.0", "0.963"),  # Table 4, silicone
])
def test_gokgol_toughness_lines(table, slope_digits, intercept_digits, stderr_digits, r2_digits):
    line = toughness_line(list(table), list(table.values()))
    slope, intercept = line.parameters["slope_J_m2_per_mm"], line.parameters["intercept_J_m2"]
    assert printed(slope.value, slope_digits) and printed(intercept.value, intercept_digits)
    assert printed(intercept.stderr, stderr_digits) and printed(line.value("r_squared"), r2_digits)
    assert line.as_dict()["parameters"]["intercept_J_m2"]["unit"] == "J/m^2"


def bad(records, key, value):
    first, second = records
    return {**first, key: value}, second


@pytest.mark.parametrize("change, message", [
    (lambda r: bad(r, "force_N", r[0]["force_N"][:-1]),
     r"^first insertion: columns of different lengths \(displacement_mm has 4001, force_N has 4000 rows\)$"),
    (lambda r: ({"displacement_mm": [0.0, 1.0, 2.0], "force_N": [0.0, 1.0, 0.5]}, r[1]),
     r"^first insertion: needs at least 10 rows, got 3$"),
    (lambda r: bad(r, "force_N", second_force_N(r[0]["displacement_mm"])),
     r"^first insertion: no rupture found \(no force drop larger than .* N, 10 x its noise\)$"),
    (lambda r: ({"displacement_mm": r[0]["displacement_mm"]}, r[1]), r"^first insertion: missing column 'force_N'$"),
    (lambda r: (r[0], {**r[1], "force_N": np.where(np.arange(2857) == 5, np.nan, r[1]["force_N"])}),
     r"^second insertion: column 'force_N' row 5 is nan$"),
    (lambda r: bad(r, "displacement_mm", np.r_[0.0, 0.0, r[0]["displacement_mm"][2:]]),
     r"^first insertion: displacement_mm must increase from row to row; row 1 has 0 after 0$"),
    (lambda r: (r[0], {k: v[v > 10.0] if k == "displacement_mm" else v[r[1]["displacement_mm"] > 10.0]
                       for k, v in r[1].items()}),
     r"^second insertion: covers 10.* mm, not the penetration stage 9.* mm of the first$"),
])
def test_malformed_double_insertions_are_refused(change, message):
    first, second = change(double_insertion())
    with pytest.raises(ValueError, match=message):
        double_insertion_toughness(first, second, diameter_mm=DIAMETER_MM)


@pytest.mark.parametrize("d, J, message", [
    ([2.0, 3.0], [1.0, 2.0], r"needs at least 3 different diameters"),
    ([2.0, 3.0, 4.0], [1.0, 2.0], r"two lists of one length"),
    ([2.0, 3.0, 4.0], [1.0, float("nan"), 2.0], r"toughness_J_m2 row 1 is nan"),
])
def test_malformed_toughness_lines_are_refused(d, J, message):
    with pytest.raises(ValueError, match=message):
        toughness_line(d, J)


def test_a_non_positive_diameter_is_refused():
    with pytest.raises(ValueError, match=r"^double insertion: diameter_mm must be positive, got 0.0$"):
        double_insertion_toughness(*double_insertion(), diameter_mm=0.0)
