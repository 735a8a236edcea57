"""Fracture toughness from double insertions and its dependence on the needle diameter (Gokgol et al. 2012).

Energy balance (Gokgol eqs. 1-3): the first insertion into fresh tissue does F1 du = J dA + dU + P du (fracture,
strain energy, friction); the second insertion through the same cut does F2 du = dU + P du, so
(F1 - F2) du = J dA, and over the penetration stage (eq. 4)

    J = int (F1 - F2) du / A,    A = pi d (u_end - u_rupture)

the crack area being the needle circumference times the length cut (the total crack area is pi d times the
current depth, section 2.1). The penetration stage starts at the first rupture of the first insertion (the peak
before its first force drop larger than the noise), or at the bottom of that drop when the rupture runs ahead of
the tip, and ends where the shorter of the two records ends.

Gokgol fits J linearly against the needle diameter and takes the intercept as the diameter-free toughness
(section 3, Fig. 8; Table 4 and Fig. 14 for the silicone sample): :func:`toughness_line`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import trapezoid

from liverfx.analysis.records import drop_threshold_N, first_drop, read_columns, require_increasing
from liverfx.analysis.results import FitResult, Parameter
from liverfx.fracture import J_M2_TO_N_MM

#: A drop counts as the rupture when it is larger than this many noise standard deviations.
DROP_NOISE_FACTOR = 10.0


def _insertion(record, label: str) -> tuple[np.ndarray, np.ndarray]:
    """displacement_mm and force_N up to the largest displacement (relaxation and retraction after it dropped)."""
    u, f = read_columns(record, ("displacement_mm", "force_N"), label=label)
    end = int(np.argmax(u)) + 1
    require_increasing(u[:end], "displacement_mm", label=label)
    return u[:end], f[:end]


#: Where the penetration stage starts: Gokgol's rupture (the peak before the first drop), or the bottom of that
#: drop, after an unstable first rupture has spent the energy stored before it.
STAGE_STARTS = ("rupture", "drop_bottom")


def double_insertion_toughness(first, second, *, diameter_mm: float,
                               drop_noise_factor: float = DROP_NOISE_FACTOR,
                               crack_area_mm2: float | None = None,
                               rupture_displacement_mm: float | None = None,
                               stage_start: str = "rupture") -> FitResult:
    """J (J/m^2, Gokgol eq. 4) from the first and second insertion of a needle of ``diameter_mm`` into one spot.

    ``first`` and ``second`` have columns ``displacement_mm`` (from the same origin) and ``force_N``; their
    sampling may differ: both are interpolated linearly onto one grid over the penetration stage, as fine as
    the finer record, and the force difference is integrated by the trapezoidal rule. ``crack_area_mm2``: the
    crack area cut over the penetration stage when it is known (a simulation's), instead of Gokgol's pi d times
    the needle's travel, which assumes the crack grows with the tip. ``rupture_displacement_mm``: where the
    penetration stage starts when it is known (a simulation's first release), instead of the peak before the
    first insertion's first drop larger than ``drop_noise_factor`` times its noise; a record whose cuts make a
    sawtooth has a noise estimate as large as its drops.

    ``stage_start="drop_bottom"`` starts the stage at the lowest force of that first drop instead. The method's
    premise is that both insertions change their strain energy alike over the stage. When the first rupture runs
    (the crack opens ahead of the tip faster than it moves), the energy the first insertion stored before the
    peak pays for that run, and the work difference from the peak misses it; from the bottom of the drop the
    tip sits in an open crack in both insertions (``docs/theory.md`` section 7). Give then the crack area cut
    from the bottom on.
    """
    if stage_start not in STAGE_STARTS:
        raise ValueError(f"double insertion: stage_start must be one of {', '.join(STAGE_STARTS)}, "
                         f"got {stage_start!r}")
    if stage_start != "rupture" and rupture_displacement_mm is not None:
        raise ValueError("double insertion: rupture_displacement_mm starts the stage where it is given; "
                         f"stage_start={stage_start!r} starts it at the first drop: give one of them")
    if not (math.isfinite(diameter_mm) and diameter_mm > 0):
        raise ValueError(f"double insertion: diameter_mm must be positive, got {diameter_mm}")
    if crack_area_mm2 is not None and not (math.isfinite(crack_area_mm2) and crack_area_mm2 > 0):
        raise ValueError(f"double insertion: crack_area_mm2 must be positive, got {crack_area_mm2}")
    u1, f1 = _insertion(first, "first insertion")
    u2, f2 = _insertion(second, "second insertion")
    threshold = drop_threshold_N(f1, drop_noise_factor)
    if rupture_displacement_mm is None:
        drop = first_drop(f1, threshold)
        if drop is None:
            raise ValueError(f"first insertion: no rupture found (no force drop larger than {threshold:.3g} N, "
                             f"{drop_noise_factor:g} x its noise)")
        rupture = float(u1[drop.peak_index])
        start = rupture if stage_start == "rupture" else float(u1[drop.bottom_index])
        if start >= u1[-1]:
            raise ValueError(f"first insertion: its first drop ends at its last row ({start:g} mm): no stage "
                             f"after the drop")
    else:
        if not (math.isfinite(rupture_displacement_mm) and u1[0] <= rupture_displacement_mm < u1[-1]):
            raise ValueError(f"double insertion: rupture_displacement_mm must lie in the first insertion's "
                             f"{u1[0]:g}..{u1[-1]:g} mm, got {rupture_displacement_mm}")
        start = rupture = float(rupture_displacement_mm)
    end = min(u1[-1], u2[-1])
    if not (end > start and u2[0] <= start):
        raise ValueError(f"second insertion: covers {u2[0]:g}..{u2[-1]:g} mm, not the penetration stage "
                         f"{start:g}..{u1[-1]:g} mm of the first")
    step = min(np.median(np.diff(u1)), np.median(np.diff(u2)))
    grid = np.linspace(start, end, int(np.ceil((end - start) / step)) + 1)
    work_N_mm = float(trapezoid(np.interp(grid, u1, f1) - np.interp(grid, u2, f2), grid))
    area_mm2 = math.pi * diameter_mm * (end - start) if crack_area_mm2 is None else float(crack_area_mm2)
    toughness_J_m2 = work_N_mm / area_mm2 / J_M2_TO_N_MM
    return FitResult(
        title=f"Double-insertion toughness (Gokgol 2012 eq. 4), needle {diameter_mm:g} mm",
        parameters={},
        measured={"toughness_J_m2": (toughness_J_m2, "J/m^2"),
                  "fracture_work_N_mm": (work_N_mm, "N mm"),
                  "crack_area_mm2": (area_mm2, "mm^2"),
                  "rupture_displacement_mm": (rupture, "mm"),
                  "rupture_force_N": (float(np.interp(rupture, u1, f1)), "N"),
                  "stage_start_mm": (start, "mm"),
                  "stage_end_mm": (float(end), "mm"),
                  "drop_threshold_N": (threshold, "N")},
        notes=("J is the integral of the records over the penetration stage, not a fit: no standard error",
               "crack area: pi d x the needle's travel over the stage (Gokgol)" if crack_area_mm2 is None else
               "crack area: as given (the crack cut over the stage)",
               "rupture: the first insertion's peak before its first drop larger than the threshold"
               if rupture_displacement_mm is None else "rupture: as given",
               "stage: from the rupture" if stage_start == "rupture" else
               "stage: from the bottom of the first drop (after the rupture's run)"))


def toughness_line(diameter_mm, toughness_J_m2) -> FitResult:
    """Ordinary least squares J = intercept + slope d over needle diameters (Gokgol section 3, Figs. 8 and 14).

    The intercept is the toughness extrapolated to a needle of zero diameter, Gokgol's diameter-free value.
    Repeated diameters (single tests, Gokgol Table 1) are allowed.
    """
    d = np.asarray(diameter_mm, dtype=float)
    J = np.asarray(toughness_J_m2, dtype=float)
    if d.ndim != 1 or d.shape != J.shape:
        raise ValueError(f"toughness line: diameter_mm and toughness_J_m2 must be two lists of one length, "
                         f"got shapes {d.shape} and {J.shape}")
    for name, values in (("diameter_mm", d), ("toughness_J_m2", J)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"toughness line: {name} row {bad[0]} is {values[bad[0]]}")
    if np.unique(d).size < 3:
        raise ValueError(f"toughness line: needs at least 3 different diameters for a line with standard "
                         f"errors, got {np.unique(d).tolist()}")
    import statsmodels.api as sm  # here: importing it takes 1.7 s, which the main demo does not need

    fit = sm.OLS(J, sm.add_constant(d)).fit()
    (intercept, slope), (intercept_se, slope_se) = fit.params, fit.bse
    return FitResult(
        title="Toughness against needle diameter (Gokgol 2012 section 3), ordinary least squares",
        parameters={"intercept_J_m2": Parameter(float(intercept), float(intercept_se), "J/m^2"),
                    "slope_J_m2_per_mm": Parameter(float(slope), float(slope_se), "J/m^2/mm")},
        measured={"r_squared": (float(fit.rsquared), "1"), "points": (float(d.size), "1")})
