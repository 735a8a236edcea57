"""Okamura 2004 identification: Karnopp shaft friction (eqs. 4-10), capsule stiffness (eq. 3), puncture, cutting."""

import json

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from liverfx.analysis.needle_force import fit_insertion, fit_karnopp_friction
from liverfx.contact import KarnoppShaftFriction
from liverfx.papers import OKAMURA_KARNOPP_BOVINE_LIVER

TABLE_I = KarnoppShaftFriction(**OKAMURA_KARNOPP_BOVINE_LIVER)
RATE_HZ = 500.0
NOISE_N = 0.005  # 5 mN Gaussian on the force
LOBE_MM = 31.0  # Okamura Fig. 5: a 3.1 cm thick lobe, all of it in contact with the needle
NEEDLE_KG = 0.087  # Okamura section III-C
CREEP_MM_S = 0.002  # inside the dead band of 0.005 mm/s


def sinusoidal_velocity_mm_s(t, hold_s):
    """Okamura's run: 0.2 Hz, 20 mm/s amplitude; after each stroke the needle creeps for ``hold_s``."""
    stroke_s = 2.5
    phase = np.mod(t, 2 * (stroke_s + hold_s))
    back = phase - stroke_s - hold_s
    return np.select([phase < stroke_s, back < 0, back < stroke_s],
                     [20.0 * np.sin(np.pi * phase / stroke_s), CREEP_MM_S,
                      -20.0 * np.sin(np.pi * np.clip(back, 0, None) / stroke_s)], -CREEP_MM_S)


def friction_run(*, hold_s=0.5, needle_kg=NEEDLE_KG, seed=3):
    """10 cycles at 500 Hz through a 31 mm lobe: Table I's friction (during the creep the tissue pulls harder
    than static friction holds, so the force sits at D_p or D_n), the needle's inertia, 5 mN noise."""
    fine = np.arange(0.0, 10 * (5.0 + 2 * hold_s), 0.1 / RATE_HZ)
    v_fine = sinusoidal_velocity_mm_s(fine, hold_s)
    position = cumulative_trapezoid(v_fine, fine, initial=0.0)[::10]
    acceleration = np.gradient(v_fine, fine)[::10]
    t, v = fine[::10], v_fine[::10]
    force = (TABLE_I.force_N(v, LOBE_MM, applied_N_mm=np.sign(v)) + needle_kg * acceleration * 1e-3
             + np.random.default_rng(seed).normal(0.0, NOISE_N, t.size))
    return {"time_s": t, "displacement_mm": position, "force_N": force}


def test_table_one_is_recovered_from_a_sinusoidal_run():
    fit = fit_karnopp_friction(friction_run(), needle_mass_kg=NEEDLE_KG, contact_length_mm=LOBE_MM)
    for name, true in OKAMURA_KARNOPP_BOVINE_LIVER.items():
        if name == "half_band_mm_s":
            continue
        p = fit.parameters[name]
        assert p.value == pytest.approx(true, rel=0.05), name
        assert 0 < p.stderr < 0.01 * abs(true), name
    assert fit.value("residual_rms_N") == pytest.approx(NOISE_N, rel=0.1)


def test_a_contact_length_column_is_the_same_as_the_number():
    run = friction_run()
    column = fit_karnopp_friction({**run, "contact_length_mm": np.full(run["time_s"].size, LOBE_MM)},
                                  needle_mass_kg=NEEDLE_KG)
    number = fit_karnopp_friction(run, needle_mass_kg=NEEDLE_KG, contact_length_mm=LOBE_MM)
    assert column.value("C_n_N_mm") == pytest.approx(number.value("C_n_N_mm"), rel=1e-9)
    with pytest.raises(ValueError, match=r"^friction run: give contact_length_mm or a 'contact_length_mm' "
                                         r"column, not both$"):
        fit_karnopp_friction({**run, "contact_length_mm": run["time_s"]}, needle_mass_kg=1.0, contact_length_mm=1.0)


def test_the_inertia_is_taken_off():
    """A 2 kg carriage (50 mN of inertia) leaves noise-sized residuals only when its mass is given."""
    run = friction_run(hold_s=0.0, needle_kg=2.0)
    with_mass = fit_karnopp_friction(run, needle_mass_kg=2.0, contact_length_mm=LOBE_MM)
    without = fit_karnopp_friction(run, needle_mass_kg=0.0, contact_length_mm=LOBE_MM)
    assert with_mass.value("residual_rms_N") < 1.2 * NOISE_N < 4 * NOISE_N < without.value("residual_rms_N")


def test_without_holds_the_static_friction_is_not_determined():
    fit = fit_karnopp_friction(friction_run(hold_s=0.0), needle_mass_kg=NEEDLE_KG, contact_length_mm=LOBE_MM)
    assert np.isnan(fit.value("D_p_N_mm")) and np.isnan(fit.value("D_n_N_mm"))
    assert fit.as_dict()["parameters"]["D_p_N_mm"] == {"value": None, "stderr": None, "unit": "N/mm"}
    assert "static friction is not determined" in fit.report()
    with pytest.raises(ValueError, match=r"D_n_N_mm was not determined by the run; pass D_n_N_mm$"):
        fit.friction()
    law = fit.friction(D_n_N_mm=-0.018, D_p_N_mm=0.018)
    assert law.force_N(10.0, LOBE_MM) == pytest.approx(TABLE_I.force_N(10.0, LOBE_MM), rel=0.01)


A1_N_MM, A2_N_MM2 = 0.0480, 0.0052  # Okamura Liver 1
PUNCTURE_MM, CUTTING_N, SPEED_MM_S = 16.65, 0.94, 3.0


def insertion(*, jitter_s=0.0, seed=5):
    """From 2 mm above the surface to 30 mm deep at 3 mm/s: the capsule stiffness up to the puncture, then the
    cutting force plus Table I's friction along the inserted depth; 5 mN noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 32.0 / SPEED_MM_S, 1.0 / RATE_HZ)
    t = t + rng.uniform(-jitter_s, jitter_s, t.size) * (np.arange(t.size) % (t.size - 1) > 0)
    z = -2.0 + SPEED_MM_S * t
    force = np.where(z < 0, 0.0, np.where(z <= PUNCTURE_MM, A1_N_MM * z + A2_N_MM2 * z**2,
                                          CUTTING_N + TABLE_I.force_N(SPEED_MM_S, z)))
    return {"time_s": t, "displacement_mm": z, "force_N": force + rng.normal(0.0, NOISE_N, t.size)}


@pytest.mark.parametrize("jitter_s", [0.0, 0.4 / RATE_HZ])
def test_stiffness_puncture_and_cutting_are_recovered_from_an_insertion(jitter_s):
    fit = fit_insertion(insertion(jitter_s=jitter_s), friction=TABLE_I)
    for name, true in (("a1_N_mm", A1_N_MM), ("a2_N_mm2", A2_N_MM2), ("cutting_force_N", CUTTING_N)):
        p = fit.parameters[name]
        assert p.value == pytest.approx(true, rel=0.02) and abs(p.value - true) < 4 * p.stderr, name
    true_peak_N = A1_N_MM * PUNCTURE_MM + A2_N_MM2 * PUNCTURE_MM**2
    assert fit.value("puncture_force_N") == pytest.approx(true_peak_N, abs=4 * NOISE_N)
    assert fit.value("puncture_depth_mm") == pytest.approx(PUNCTURE_MM, abs=0.05)
    after_N = CUTTING_N + TABLE_I.force_N(SPEED_MM_S, PUNCTURE_MM)
    assert fit.value("force_after_puncture_N") == pytest.approx(after_N, abs=4 * NOISE_N)
    table = json.loads(json.dumps(fit.as_dict()))
    assert table["parameters"]["a2_N_mm2"]["unit"] == "N/mm^2"
    assert "cutting_force_N" in fit.report()


def test_without_friction_only_the_stiffness_is_fitted():
    fit = fit_insertion(insertion())
    assert set(fit.parameters) == {"a1_N_mm", "a2_N_mm2"}


def spoiled(column, row, value):
    record = insertion()
    record[column] = record[column].copy()
    record[column][row] = value
    return record


@pytest.mark.parametrize("record, message", [
    ({"time_s": [], "displacement_mm": [], "force_N": []}, r"^insertion: needs at least 10 rows, got 0$"),
    ({"time_s": [0.0], "displacement_mm": [0.0], "force_N": [0.0]}, r"^insertion: needs at least 10 rows, got 1$"),
    (spoiled("time_s", 7, 0.0), r"^insertion: time_s must increase from row to row; row 7 has 0 after 0.012$"),
    (spoiled("force_N", 12, np.nan), r"^insertion: column 'force_N' row 12 is nan$"),
    (spoiled("displacement_mm", 3, np.inf), r"^insertion: column 'displacement_mm' row 3 is inf$"),
    ({"time_s": np.arange(20.0), "force_N": np.zeros(20)}, r"^insertion: missing column 'displacement_mm'$"),
    ({"time_s": np.arange(20.0), "displacement_mm": np.arange(19.0), "force_N": np.zeros(20)},
     r"^insertion: columns of different lengths \(time_s has 20, displacement_mm has 19, force_N has 20 rows\)$"),
    ({"time_s": np.arange(2000.0), "displacement_mm": np.arange(2000.0), "force_N": np.arange(2000.0)},
     r"^insertion: no puncture found \(no force drop larger than 2 N, 10 x its noise\)$"),
])
def test_bad_insertion_records_are_refused(record, message):
    with pytest.raises(ValueError, match=message):
        fit_insertion(record)


@pytest.mark.parametrize("changes, message", [
    ({"time_s": [0.0, 1.0]}, r"^friction run: columns of different lengths"),
    ({"force_N": "abc"}, r"^friction run: column 'force_N' is not numeric$"),
])
def test_bad_friction_runs_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        fit_karnopp_friction({**friction_run(hold_s=0.0), **changes}, needle_mass_kg=NEEDLE_KG,
                             contact_length_mm=LOBE_MM)


def test_a_friction_run_that_never_withdraws_is_refused():
    run = friction_run(hold_s=0.0)
    run["displacement_mm"] = 0.01 * run["time_s"] ** 2
    with pytest.raises(ValueError, match=r"^friction run: 0 rows move backward faster than 0.005 mm/s; "
                                         r"the dynamic friction needs at least 10$"):
        fit_karnopp_friction(run, needle_mass_kg=NEEDLE_KG, contact_length_mm=LOBE_MM)


def test_a_non_positive_contact_length_is_refused():
    run = friction_run(hold_s=0.0)
    with pytest.raises(ValueError, match=r"^friction run: contact_length_mm must be positive, got 0.0$"):
        fit_karnopp_friction(run, needle_mass_kg=NEEDLE_KG, contact_length_mm=0.0)
    lengths = np.full(run["time_s"].size, LOBE_MM)
    lengths[40] = -1.0
    with pytest.raises(ValueError, match=r"^friction run: column 'contact_length_mm' must be positive; "
                                         r"row 40 is -1$"):
        fit_karnopp_friction({**run, "contact_length_mm": lengths}, needle_mass_kg=NEEDLE_KG)
