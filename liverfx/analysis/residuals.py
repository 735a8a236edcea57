"""Where a fitted model and a record disagree: the record's phases and, in each, whether the residual is noise.

A record is split into phases from its scenario's loading, the piecewise-linear table of the controlled value
against time: a segment whose value rises is ``ramp``, one that stays is ``hold``, one that falls is
``unloading``; neighbouring segments of one kind are one phase. An insertion (a tool that cuts a crack) splits
its advance at the record's first rupture, the first force drop larger than the noise (Okamura 2004's phases, the
names :mod:`liverfx.viz` shades): ``deformation`` up to the peak, ``rupture`` down to the bottom of the drop,
``penetration`` after it, while the tool advances; without a drop the whole advance is ``deformation``.

In each phase the residual (measured minus fitted, at the fit's times) is tested against the noise the record
itself shows (:meth:`~liverfx.analysis.data.Record.noise`): its bias and RMSE, the Ljung-Box test of
autocorrelation, the Wald-Wolfowitz runs test of its signs (statsmodels), and the test of its size against that
noise: an F test, the noise being an estimate from the record with about a quarter of its rows as degrees of
freedom (:func:`~liverfx.analysis.records.noise_dof`; a chi-square test that took the estimate for the truth
flagged a model that was right wherever the estimate came out low: at 96 samples it scatters by 14 %; the F test
is conservative, the estimate coming from the same record, the phase's rows included). A phase is *systematic*
when any of these three rejects at ``ALPHA / PHASE_TESTS`` (Bonferroni): the model misses something there, and a
phase of noise is flagged in at most ``ALPHA`` of records (per phase: a record of k phases in up to k ALPHA). The
Durbin-Watson statistic is reported beside them (near 2 for noise) but not tested: it has no p-value without a
regression design, and Ljung-Box already tests the lag-one autocorrelation it measures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Significance of a phase's verdict: the chance that a phase of noise is called systematic. Each of its
#: ``PHASE_TESTS`` tests rejects at ALPHA / PHASE_TESTS. Measured on 2,000 hold phases of 19 points of white noise,
#: their size judged against the noise of their 96-sample record: 0.4 % flagged (2.1 % with each test at ALPHA,
#: which left a right model unnamed wherever the noise alone failed a test of the phase it had to explain).
ALPHA = 0.01
PHASE_TESTS = 3
#: Fewest fitted points a phase needs for its tests to mean anything.
MIN_PHASE_POINTS = 5


@dataclass(frozen=True)
class Phase:
    name: str
    t0_s: float
    t1_s: float
    #: which record of a diagnosis of several (from 0; None in a diagnosis of one)
    record: int | None = None

    @property
    def label(self) -> str:
        """The name, and in a diagnosis of several records which one (counted from 1)."""
        return self.name if self.record is None else f"{self.name} (record {self.record + 1})"

    def contains(self, times_s) -> np.ndarray:
        times = np.asarray(times_s, dtype=float)
        return (times >= self.t0_s) & (times <= self.t1_s)

    def as_dict(self) -> dict:
        return {"phase": self.name, "t0_s": self.t0_s, "t1_s": self.t1_s, "record": self.record}


def phases_of(phases, index: int) -> list[Phase]:
    """The phases of record ``index`` (0 for the only one) among a diagnosis's."""
    return [p for p in phases if (p.record or 0) == index]


#: The phases in which the tool loads tissue that it has not cut: a ramp, or an insertion's deformation.
UNCUT_LOADING = ("ramp", "deformation")
#: A force drop counts as the rupture when it is larger than this many noise standard deviations (the toughness
#: analysis's rule).
RUPTURE_NOISE_FACTOR = 10.0


def loading_phases(scenario, record=None) -> list[Phase]:
    """The phases of ``scenario``'s loading table, in time order: ramp, hold and unloading, and for an insertion
    with ``record`` (a :class:`~liverfx.analysis.data.Record` of it) deformation, rupture and penetration in
    place of its ramps."""
    phases = _table_phases(scenario)
    from liverfx.drivers.run import cuts_a_shaft_channel

    if record is None or not cuts_a_shaft_channel(scenario):
        return phases
    return insertion_phases(phases, record.time_s, record.force_N)


def insertion_phases(phases: list[Phase], time_s, force_N) -> list[Phase]:
    """``phases`` with every ``ramp`` renamed for an insertion whose force is ``force_N`` at ``time_s``: the ramps
    before the first rupture are ``deformation``, the one where the force first drops (while the tool advances:
    a relaxing hold is no rupture) is split at the peak and the bottom of the drop, the ramps after it are
    ``penetration``."""
    from liverfx.analysis.records import drop_threshold_N, first_drop

    time_s, force_N = np.asarray(time_s, dtype=float), np.asarray(force_N, dtype=float)
    threshold = drop_threshold_N(force_N, RUPTURE_NOISE_FACTOR)
    renamed: list[Phase] = []
    ruptured = False
    for phase in phases:
        if phase.name != "ramp":
            renamed.append(phase)
            continue
        if ruptured:
            renamed.append(Phase("penetration", phase.t0_s, phase.t1_s))
            continue
        inside = np.flatnonzero(phase.contains(time_s))
        drop = first_drop(force_N[inside], threshold) if inside.size else None
        if drop is None:
            renamed.append(Phase("deformation", phase.t0_s, phase.t1_s))
            continue
        ruptured = True
        peak_s, bottom_s = float(time_s[inside[drop.peak_index]]), float(time_s[inside[drop.bottom_index]])
        pieces = [("deformation", phase.t0_s, peak_s), ("rupture", peak_s, bottom_s),
                  ("penetration", bottom_s, phase.t1_s)]
        renamed.extend(Phase(name, t0, t1) for name, t0, t1 in pieces if t1 > t0)
    return renamed


def _table_phases(scenario) -> list[Phase]:
    times, values = scenario.loading.time_s, scenario.loading.value
    scale = max(abs(v) for v in values) or 1.0
    phases: list[Phase] = []
    for t0, t1, v0, v1 in zip(times[:-1], times[1:], values[:-1], values[1:]):
        change = (v1 - v0) / scale
        name = "hold" if abs(change) < 1e-12 else ("ramp" if change > 0 else "unloading")
        if phases and phases[-1].name == name:
            phases[-1] = Phase(name, phases[-1].t0_s, float(t1))
        else:
            phases.append(Phase(name, float(t0), float(t1)))
    return phases


@dataclass(frozen=True)
class PhaseResidual:
    """The residual statistics of one phase (units of the response: N, or mm under force control)."""

    phase: Phase
    points: int
    bias: float
    rmse: float
    noise: float
    ljung_box_p: float
    runs_p: float
    durbin_watson: float
    size_p: float

    @property
    def systematic(self) -> bool:
        if self.points < MIN_PHASE_POINTS:
            return False
        return min(self.ljung_box_p, self.runs_p, self.size_p) < ALPHA / PHASE_TESTS

    def as_dict(self, unit: str) -> dict:
        return {**self.phase.as_dict(), "points": self.points,
                f"bias_{unit}": self.bias, f"rmse_{unit}": self.rmse, "ljung_box_p": self.ljung_box_p,
                "runs_p": self.runs_p, "durbin_watson": self.durbin_watson, "size_p": self.size_p,
                "systematic": self.systematic}


def phase_residual(phase: Phase, times_s, residual, noise: float, noise_dof: float = math.inf) -> PhaseResidual:
    """The statistics of ``residual`` at ``times_s`` inside ``phase``, against the sample ``noise``, an estimate
    with ``noise_dof`` degrees of freedom (infinite: the noise is known)."""
    from scipy.stats import chi2, f
    from statsmodels.sandbox.stats.runs import runstest_1samp
    from statsmodels.stats.diagnostic import acorr_ljungbox
    from statsmodels.stats.stattools import durbin_watson

    inside = phase.contains(times_s)
    r = np.asarray(residual, dtype=float)[inside]
    n = int(r.size)
    if n == 0:
        return PhaseResidual(phase, 0, math.nan, math.nan, noise, 1.0, 1.0, math.nan, 1.0)
    bias, rmse = float(r.mean()), float(np.sqrt(np.mean(r ** 2)))
    if n < MIN_PHASE_POINTS:
        return PhaseResidual(phase, n, bias, rmse, noise, 1.0, 1.0, math.nan, 1.0)
    centred = r - bias
    if np.allclose(centred, 0.0, atol=1e-300):
        ljung, runs = 1.0, 1.0
    else:
        lags = max(1, min(10, n // 5))
        ljung = float(np.asarray(acorr_ljungbox(r, lags=[lags], return_df=True)["lb_pvalue"])[0])
        runs = float(runstest_1samp(r, cutoff=0.0)[1]) if np.any(r > 0) and np.any(r < 0) else 0.0
    if not noise > 0:
        size_p = 0.0
    elif math.isinf(noise_dof):
        size_p = float(chi2.sf(float(np.sum(r ** 2)) / noise ** 2, n))
    else:
        size_p = float(f.sf(float(np.mean(r ** 2)) / noise ** 2, n, noise_dof))
    return PhaseResidual(phase, n, bias, rmse, noise, ljung, runs, float(durbin_watson(r)), size_p)


def phase_residuals(phases, times_s, residual, noise: float, noise_dof: float = math.inf) -> list[PhaseResidual]:
    return [phase_residual(phase, times_s, residual, noise, noise_dof) for phase in phases]
