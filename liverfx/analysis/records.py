"""Measured records as the analyses read them: named columns, their checks, the noise level and the first drop.

A record is anything that gives a column by name (a dict of arrays, a pandas DataFrame, a numpy structured
array). Every check fails with a one-line ValueError that names the record (``label``), the column and the row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import median_abs_deviation

#: Fewer rows than this cannot give a noise level, a drop and a fit.
MIN_ROWS = 10


def read_columns(record, names, *, label: str, min_rows: int = MIN_ROWS) -> list[np.ndarray]:
    """The columns ``names`` of ``record`` as finite 1-D float arrays of one common length >= ``min_rows``."""
    arrays = [_column(record, name, label) for name in names]
    lengths = [a.size for a in arrays]
    if len(set(lengths)) > 1:
        listed = ", ".join(f"{name} has {n}" for name, n in zip(names, lengths))
        raise ValueError(f"{label}: columns of different lengths ({listed} rows)")
    if lengths[0] < min_rows:
        raise ValueError(f"{label}: needs at least {min_rows} rows, got {lengths[0]}")
    return arrays


def has_column(record, name: str) -> bool:
    return _lookup(record, name) is not None


def _lookup(record, name: str):
    try:
        return record[name]
    except (KeyError, IndexError, ValueError, TypeError):
        return None


def _column(record, name: str, label: str) -> np.ndarray:
    raw = _lookup(record, name)
    if raw is None:
        raise ValueError(f"{label}: missing column {name!r}")
    try:
        values = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{label}: column {name!r} is not numeric") from None
    if values.ndim != 1:
        raise ValueError(f"{label}: column {name!r} must be one-dimensional, got shape {values.shape}")
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ValueError(f"{label}: column {name!r} row {bad[0]} is {values[bad[0]]}")
    return values


def require_increasing(values: np.ndarray, name: str, *, label: str) -> None:
    """Fail unless ``values`` increases strictly from row to row."""
    bad = np.flatnonzero(np.diff(values) <= 0)
    if bad.size:
        row = bad[0] + 1
        raise ValueError(f"{label}: {name} must increase from row to row; row {row} has {values[row]:g} "
                         f"after {values[row - 1]:g}")


def noise_std(signal: np.ndarray) -> float:
    """Standard deviation of the sample-to-sample noise, from the record itself.

    The second difference of the signal is dominated by the noise wherever the signal is smooth: it removes a
    local straight line (a ramp's slope, which a first difference keeps and which inflated the estimate by half on
    a record that ramps for a quarter of its samples) and multiplies the variance of white noise by 6. The median
    absolute deviation, scaled to a normal standard deviation, ignores the few large values (ruptures, the kinks
    where a ramp turns into a hold).
    """
    signal = np.asarray(signal, dtype=float)
    if signal.size < 3:
        return 0.0
    return float(median_abs_deviation(np.diff(signal, 2), scale="normal") / np.sqrt(6.0))


#: Degrees of freedom of :func:`noise_std`'s estimate of the variance, per sample of the signal. Measured by Monte
#: Carlo on white normal noise (20,000 signals each; ``tests/test_discrepancy.py`` checks it): 3.7 at 16 samples,
#: 5.7 at 24, 24.0 at 96, 101.5 at 400. The median absolute deviation of the correlated second differences is a
#: quarter as efficient as a sample variance: 96 samples know their noise to 14 %, 16 samples to 36 %.
NOISE_DOF_PER_SAMPLE = 0.25


def noise_dof(samples: int) -> float:
    """The degrees of freedom of :func:`noise_std` on ``samples`` samples: a test of a residual's size against
    that estimate is an F test with these as the denominator's, not a chi-square test against a known noise."""
    return NOISE_DOF_PER_SAMPLE * samples


@dataclass(frozen=True)
class Drop:
    """The first force drop larger than ``threshold_N``: the peak before it and the lowest point after it."""

    peak_index: int
    bottom_index: int
    threshold_N: float


def drop_threshold_N(force_N: np.ndarray, noise_factor: float) -> float:
    """``noise_factor`` times the noise level, and at least 0.1 % of the force range (so that the rounding of a
    noise-free record is not taken for a drop)."""
    return max(noise_factor * noise_std(force_N), 1e-3 * float(np.ptp(force_N)))


def first_drop(force_N: np.ndarray, threshold_N: float) -> Drop | None:
    """The first place where the force falls more than ``threshold_N`` below its running maximum, or None.

    The peak is the running maximum there; the bottom is the lowest force after the peak before the force rises
    again by more than ``threshold_N``.
    """
    fallen = np.flatnonzero(np.maximum.accumulate(force_N) - force_N > threshold_N)
    if not fallen.size:
        return None
    peak = int(np.argmax(force_N[:fallen[0] + 1]))
    after = force_N[peak:]
    rising = np.flatnonzero(after - np.minimum.accumulate(after) > threshold_N)
    stop = rising[0] if rising.size else after.size
    return Drop(peak, peak + int(np.argmin(after[:stop])), threshold_N)
