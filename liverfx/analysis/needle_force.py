"""Needle forces identified from measured records after Okamura, Simone and O'Leary 2004.

The measured force is stiffness + friction + cutting (eq. 1): stiffness before the capsule puncture, friction
and cutting after it.

- :func:`fit_insertion`: the capsule stiffness f(z) = a1 z + a2 z^2 (eq. 3) by least squares on the
  pre-puncture segment; the puncture (Okamura found it by hand) is the force peak before the first drop larger
  than the record's noise; given a shaft friction, the cutting force (section III-D) is what remains of the force
  after the puncture once the friction along the inserted length (and the needle's inertia) is taken off.
- :func:`fit_karnopp_friction`: the modified Karnopp friction per unit contact length (eq. 4) from a run that
  moves the needle back and forth through tissue it has already cut (eqs. 5-10): the position is smoothed and
  differentiated (Savitzky-Golay) for the velocity v and the acceleration a; the inertia m a is taken off the
  force (eq. 7); velocities within the dead band |v| < Delta v / 2 count as zero; the dynamic friction and
  damping come from linear least squares on the moving rows (eqs. 8-10) and the static friction from the mean of
  the positive and of the negative force per length on the rows in the dead band (section III-C). Okamura kept
  only rows whose relative velocity the CT images showed; here rows within half a smoothing window of a change
  between moving forward, dead band and moving backward are left out, their smoothed velocity being a blend.

Sign convention, that of :class:`liverfx.contact.KarnoppShaftFriction` (which serves as the forward model):
position and force are positive in the direction of insertion, the force being the one that drives the needle
(what the load cell between robot and needle reads), so that friction opposing the motion is positive while
inserting and negative while withdrawing:

    f / l = C_p + b_p v      for v >= Delta v / 2
    f / l = C_n + b_n |v|    for v <= -Delta v / 2

with C_n, b_n <= 0. Eq. (4) as printed reads C_n sgn(v) + b_n v, which with Table I's negative C_n and b_n
would pull the needle out faster the faster it is withdrawn; Table I's signs fit the reading above.
Units: mm, s, N, kg; C and D in N/mm, b in N s/mm^2 (Table I's N/m and N s/m^2 divided by 10^3 and 10^6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d
from scipy.signal import savgol_filter
from scipy.stats import sem

from liverfx.analysis.records import (MIN_ROWS, drop_threshold_N, first_drop, has_column, read_columns,
                                      require_increasing)
from liverfx.analysis.results import FitResult, Parameter
from liverfx.contact import KarnoppShaftFriction
from liverfx.papers import OKAMURA_KARNOPP_HALF_BAND_MM_S

#: kg times mm/s^2 in N.
KG_MM_S2_TO_N = 1e-3
#: Savitzky-Golay window for velocity and acceleration (s): 51 rows at Okamura's 500 Hz.
SMOOTHING_WINDOW_S = 0.1
#: A drop counts as the puncture when it is larger than this many noise standard deviations.
DROP_NOISE_FACTOR = 10.0
_DYNAMIC = (("C_p_N_mm", "N/mm"), ("b_p_Ns_mm2", "N s/mm^2"), ("C_n_N_mm", "N/mm"), ("b_n_Ns_mm2", "N s/mm^2"))


@dataclass(frozen=True)
class _Motion:
    """A record resampled onto uniform time steps, with the smoothed velocity and acceleration of its position."""

    columns: dict[str, np.ndarray]
    velocity_mm_s: np.ndarray
    acceleration_mm_s2: np.ndarray
    window_rows: int

    @property
    def inner(self) -> np.ndarray:
        """Rows at least half a window from either end (the filter's boundary rows are left out, as Okamura
        left out 100 points at the ends)."""
        rows = np.arange(self.velocity_mm_s.size)
        half = self.window_rows // 2
        return (rows >= half) & (rows < rows.size - half)


def _motion(record, position: str, names: tuple[str, ...], window_s: float, label: str,
            positive: tuple[str, ...] = ()) -> _Motion:
    """``record`` on uniform time steps (as many as it has rows), with the Savitzky-Golay (cubic) velocity and
    acceleration of its ``position`` column; the columns named in ``positive`` must be > 0 in every row."""
    t, *values = read_columns(record, ("time_s", position, *names), label=label)
    require_increasing(t, "time_s", label=label)
    for name, column in zip(names, values[1:]):
        if name in positive and np.any(column <= 0):
            row = int(np.argmax(column <= 0))
            raise ValueError(f"{label}: column {name!r} must be positive; row {row} is {column[row]:g}")
    uniform = np.linspace(t[0], t[-1], t.size)
    columns = dict(zip((position, *names), (np.interp(uniform, t, v) for v in values)))
    step_s = uniform[1] - uniform[0]
    window = max(5, int(round(window_s / step_s)) | 1)
    if window >= t.size:
        raise ValueError(f"{label}: {t.size} rows are fewer than the smoothing window of {window_s:g} s "
                         f"({window} rows)")
    z = columns[position]
    return _Motion(columns, savgol_filter(z, window, 3, deriv=1, delta=step_s),
                   savgol_filter(z, window, 3, deriv=2, delta=step_s), window)


def _contact_names(record, contact_length_mm: float | None, label: str) -> tuple[str, ...]:
    """("contact_length_mm",) if the record has that column and no number is given."""
    if not has_column(record, "contact_length_mm"):
        return ()
    if contact_length_mm is not None:
        raise ValueError(f"{label}: give contact_length_mm or a 'contact_length_mm' column, not both")
    return ("contact_length_mm",)


class KarnoppFit(FitResult):
    """The identified friction (:func:`fit_karnopp_friction`); :meth:`friction` gives it as a forward model."""

    def friction(self, *, D_n_N_mm: float | None = None, D_p_N_mm: float | None = None) -> KarnoppShaftFriction:
        """The fitted law; the static friction may be given where the run could not determine it."""
        values = {name: p.value for name, p in self.parameters.items()}
        for name, given in (("D_n_N_mm", D_n_N_mm), ("D_p_N_mm", D_p_N_mm)):
            if given is not None:
                values[name] = given
            elif np.isnan(values[name]):
                raise ValueError(f"{self.title}: {name} was not determined by the run; pass {name}")
        return KarnoppShaftFriction(**values, half_band_mm_s=self.value("half_band_mm_s"))


def fit_karnopp_friction(record, *, needle_mass_kg: float, contact_length_mm: float | None = None,
                         half_band_mm_s: float = OKAMURA_KARNOPP_HALF_BAND_MM_S,
                         smoothing_window_s: float = SMOOTHING_WINDOW_S) -> KarnoppFit:
    """Okamura's modified Karnopp friction per unit contact length (eqs. 4-10) from a back-and-forth run.

    ``record`` has columns ``time_s``, ``displacement_mm`` and ``force_N``, and ``contact_length_mm`` unless the
    contact length is given as a number (Okamura: the thickness of the lobe the needle passes through). The
    time may be unevenly sampled (the record is interpolated onto uniform steps). The static friction D_p, D_n
    needs rows within the dead band (the needle held or creeping); without them it is NaN, with a note.
    """
    label = "friction run"
    if not (np.isfinite(needle_mass_kg) and needle_mass_kg >= 0):
        raise ValueError(f"{label}: needle_mass_kg must be >= 0, got {needle_mass_kg}")
    if not half_band_mm_s > 0:
        raise ValueError(f"{label}: half_band_mm_s must be positive, got {half_band_mm_s}")
    contact = _contact_names(record, contact_length_mm, label)
    if not contact and contact_length_mm is None:
        raise ValueError(f"{label}: give contact_length_mm or a 'contact_length_mm' column")
    motion = _motion(record, "displacement_mm", ("force_N", *contact), smoothing_window_s, label, positive=contact)
    if contact:
        length = motion.columns["contact_length_mm"]
    elif contact_length_mm > 0:
        length = np.full_like(motion.velocity_mm_s, float(contact_length_mm))
    else:
        raise ValueError(f"{label}: contact_length_mm must be positive, got {contact_length_mm}")
    state = np.sign(motion.velocity_mm_s) * (np.abs(motion.velocity_mm_s) >= half_band_mm_s)
    # a row whose smoothing window spans a change of state has a velocity mixed from both sides
    window = motion.window_rows
    settled = motion.inner & (minimum_filter1d(state, window) == maximum_filter1d(state, window))
    v, l = motion.velocity_mm_s[settled], length[settled]
    friction_N = (motion.columns["force_N"] - needle_mass_kg * motion.acceleration_mm_s2 * KG_MM_S2_TO_N)[settled]
    forward, backward = v >= half_band_mm_s, v <= -half_band_mm_s
    for direction, rows in (("forward", forward), ("backward", backward)):
        if rows.sum() < MIN_ROWS:
            raise ValueError(f"{label}: {rows.sum()} rows move {direction} faster than {half_band_mm_s:g} mm/s; "
                             f"the dynamic friction needs at least {MIN_ROWS}")
    speed = np.abs(v)
    design = l[:, None] * np.column_stack([forward, forward * speed, backward, backward * speed])
    moving = forward | backward
    import statsmodels.api as sm  # here: importing it takes 1.7 s, which the main demo does not need

    ols = sm.OLS(friction_N[moving], design[moving]).fit()  # eqs. (8)-(10)
    parameters = {name: Parameter(float(x), float(se), unit) for (name, unit), x, se
                  in zip(_DYNAMIC, ols.params, ols.bse)}
    static, notes = _static_friction(friction_N[~moving] / l[~moving])
    return KarnoppFit(
        title="Modified Karnopp shaft friction per unit contact length (Okamura 2004 eqs. 4-10)",
        parameters={**parameters, **static},
        measured={"half_band_mm_s": (half_band_mm_s, "mm/s"), "needle_mass_kg": (needle_mass_kg, "kg"),
                  "rows_forward": (float(forward.sum()), "1"), "rows_backward": (float(backward.sum()), "1"),
                  "rows_dead_band": (float((~moving).sum()), "1"),
                  "residual_rms_N": (float(np.sqrt(ols.mse_resid)), "N")},
        notes=tuple(notes))


def _static_friction(per_length_N_mm: np.ndarray) -> tuple[dict[str, Parameter], list[str]]:
    """D_p and D_n: the means of the positive and of the negative friction per length in the dead band."""
    parameters, notes = {}, []
    for name, values in (("D_p_N_mm", per_length_N_mm[per_length_N_mm > 0]),
                         ("D_n_N_mm", per_length_N_mm[per_length_N_mm < 0])):
        if values.size >= 2:
            parameters[name] = Parameter(float(np.mean(values)), float(sem(values)), "N/mm")
        else:
            parameters[name] = Parameter(float("nan"), float("nan"), "N/mm")
            notes.append(f"{name}: {values.size} rows of that sign within the dead band; the run never holds "
                         f"the needle still, so the static friction is not determined")
    return parameters, notes


def fit_insertion(record, *, friction: KarnoppShaftFriction | None = None, needle_mass_kg: float = 0.0,
                  drop_noise_factor: float = DROP_NOISE_FACTOR,
                  smoothing_window_s: float = SMOOTHING_WINDOW_S) -> FitResult:
    """Capsule stiffness (eq. 3), puncture and, given the shaft ``friction``, the cutting force (section III-D).

    ``record`` has columns ``time_s``, ``displacement_mm`` (of the needle tip below the undeformed surface, z - z_1 of
    eq. 2: rows with negative depth are before contact) and ``force_N``; optionally ``contact_length_mm``, else
    the contact length after the puncture is taken as the depth. The cutting force is the mean over the rows
    after the drop while the needle moves in, with a standard error robust to the autocorrelation of the rows
    (Newey-West); the friction parameters' own uncertainty is not included.
    """
    label = "insertion"
    contact = _contact_names(record, None, label)
    motion = _motion(record, "displacement_mm", ("force_N", *contact), smoothing_window_s, label)
    z, f = motion.columns["displacement_mm"], motion.columns["force_N"]
    threshold = drop_threshold_N(f, drop_noise_factor)
    drop = first_drop(f, threshold)
    if drop is None:
        raise ValueError(f"{label}: no puncture found (no force drop larger than {threshold:.3g} N, "
                         f"{drop_noise_factor:g} x its noise)")
    rows = np.arange(z.size)
    before = (rows <= drop.peak_index) & (z >= 0)
    if before.sum() < MIN_ROWS:
        raise ValueError(f"{label}: {before.sum()} rows between contact (displacement_mm >= 0) and the puncture at row "
                         f"{drop.peak_index}; the stiffness fit needs at least {MIN_ROWS}")
    import statsmodels.api as sm

    ols = sm.OLS(f[before], np.column_stack([z, z**2])[before]).fit()
    parameters = {"a1_N_mm": Parameter(float(ols.params[0]), float(ols.bse[0]), "N/mm"),
                  "a2_N_mm2": Parameter(float(ols.params[1]), float(ols.bse[1]), "N/mm^2")}
    measured = {"stiffness_r_squared": (float(1.0 - ols.ssr / ols.centered_tss), "1"),
                "puncture_force_N": (float(f[drop.peak_index]), "N"),
                "puncture_depth_mm": (float(z[drop.peak_index]), "mm"),
                "force_after_puncture_N": (float(f[drop.bottom_index]), "N"),
                "drop_threshold_N": (threshold, "N")}
    if friction is not None:
        v = motion.velocity_mm_s
        cutting = (rows > drop.bottom_index) & (v >= friction.half_band) & motion.inner
        if cutting.sum() < MIN_ROWS:
            raise ValueError(f"{label}: {cutting.sum()} rows move in after the puncture; the cutting force needs "
                             f"at least {MIN_ROWS}")
        length = motion.columns["contact_length_mm"] if contact else z
        force = f - needle_mass_kg * motion.acceleration_mm_s2 * KG_MM_S2_TO_N - friction.force_N(v, length)
        mean = sm.OLS(force[cutting], np.ones(cutting.sum())).fit(
            cov_type="HAC", cov_kwds={"maxlags": motion.window_rows})
        parameters["cutting_force_N"] = Parameter(float(mean.params[0]), float(mean.bse[0]), "N")
        measured["cutting_rows"] = (float(cutting.sum()), "1")
    return FitResult(title="Needle insertion: capsule stiffness (Okamura 2004 eq. 3), puncture, cutting force",
                     parameters=parameters, measured=measured)
