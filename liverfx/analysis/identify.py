"""Inverse FE fits: a prepared model's parameters from measured records, with uncertainties one can trust.

::

    model = liverfx.prepare("demos/mooney_rivlin_smooth_punch.toml")
    record = read_record("indentation.csv")
    result = fit(model, record, ["C10_Pa", "C01_Pa"])
    print(result.report())

The fit is weighted least squares (``scipy.optimize.least_squares``, trust-region reflective, with bounds) of the
model's response at its output steps against the record resampled there (a long record is interpolated, never run
row by row), the response being the force (or, under force control, the displacement). Each record's residual is
divided by its own noise (:meth:`~liverfx.analysis.data.Record.noise`), so records of different quality share a
joint fit fairly. A constant offset of the measured response (the load cell's tare) is a parameter of each record
unless it is given.

Parameters that must be positive (a lower bound >= 0) are fitted as their logarithm, unless they declare that their
bound is a natural value (the contact onset); others are scaled by their start.
The Jacobian is the model's own sensitivities (``Model.evaluate(sensitivities=...)``: direct for punches on
elastic laws, finite differences otherwise); where those are undefined (an insertion whose perturbed runs released
other nodes), a secant over a 1 % change, and the report says from when.

The uncertainties (:class:`Fit`), with Student-t intervals on the residual degrees of freedom: the covariance is
s^2 (J^T J)^-1 from the SVD of the Jacobian with its columns
scaled to the parameters' sizes, singular values below ``svd_cutoff`` x the largest cut (and said so), s^2 the
weighted residual variance. When the residual is autocorrelated (Ljung-Box p < 0.05, statsmodels), which makes
that covariance too optimistic, it is replaced by the Newey-West (HAC) sandwich of the linearised problem
(statsmodels OLS with ``cov_type="HAC"``, small-sample corrected), never smaller than s^2 (J^T J)^-1 in any
direction (:func:`linearised_covariance`), and the report says so. Identifiability warnings name the parameter or
pair when a correlation exceeds 0.95 in magnitude, the collinearity index (Brun et al. 2001) exceeds 20, a
singular value was cut, a relative standard error exceeds 50 %, or a value ends on a bound.

Stop rules: ``least_squares``'s ftol = xtol = gtol = 1e-8 (relative changes of the cost, of the scaled parameters
and of the gradient) or ``max_evaluations`` residual evaluations per start (each a forward run, plus the
finite-difference runs of its Jacobian where the model has no direct sensitivities), whichever comes first; with several
``starts`` the one with the lowest cost is kept. A trial point the model refuses (a value a rule of the scenario
forbids, such as C10 + C01 <= 0, or one with which a step of the load history fails) is a failed trial: the
solver shortens its step, and the report says how many were refused and why; a start the model refuses raises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from scipy.optimize._lsq.common import make_strictly_feasible  # what least_squares(method="trf") does to x0

from liverfx.analysis.data import DataError, Record
from liverfx.scenario import ScenarioError
from liverfx.solve.snes import SolverDivergedError
from liverfx.solve.stepper import StepFailedError

#: Identifiability thresholds (see the module docstring).
MAX_CORRELATION = 0.95
MAX_COLLINEARITY_INDEX = 20.0
MAX_RELATIVE_STDERR = 0.5
#: Significance of the Ljung-Box test above which the residual counts as uncorrelated.
LJUNG_BOX_ALPHA = 0.05
#: Relative change of a parameter for the secant that replaces an undefined sensitivity.
SECANT_STEP = 1e-2
#: Trial steps from the start, each worse than the start, after which a fit stops as stuck (the trust region has
#: shrunk 4^8-fold): a smooth model takes a step long before; an insertion's fit that starts where a release
#: decision changes never does, and would spend its evaluations down to the step tolerance.
STUCK_TRIALS = 8
#: How far past a record's last sample (relative) a model's output step still counts as inside the record: the
#: two end times are the same number reached by different arithmetic.
END_TIME_RTOL = 1e-12
#: The largest log-scaled value a trial takes (exp(700) ~ 1e304, below float overflow).
LOG_CAP = 700.0
#: What a trial point's evaluation may raise for the solver to shorten its step (:meth:`_Problem.trial`): values
#: a rule of the scenario refuses, a step of the load history that fails with them. A stop (SIGTERM) is not one.
REFUSED_TRIALS = (ScenarioError, StepFailedError, SolverDivergedError)


class _NoStepTaken(Exception):
    """Every trial step from the start was worse than the start (:data:`STUCK_TRIALS` of them)."""


@dataclass
class Estimate:
    """One fitted (or held) parameter."""

    name: str
    value: float
    stderr: float
    unit: str
    low: float
    high: float
    vary: bool = True
    log_scaled: bool = False
    at_bound: bool = False
    #: residual degrees of freedom of the fit (data points - fitted parameters): the intervals' Student t
    degrees_of_freedom: int = 1_000_000

    @property
    def relative_stderr(self) -> float:
        return abs(self.stderr / self.value) if self.value != 0 else math.inf

    def interval(self, level: float = 0.95) -> tuple[float, float]:
        """The two-sided ``level`` interval, value -+ t stderr with the fit's residual degrees of freedom (a
        normal quantile would be too narrow for the few output steps an FE fit has)."""
        half = _t_quantile(level, self.degrees_of_freedom) * self.stderr
        return self.value - half, self.value + half


def _t_quantile(level: float, degrees_of_freedom: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.5 + 0.5 * level, degrees_of_freedom))


@dataclass
class RecordFit:
    """What the fit gives for one record: the data and the model at the model's output times."""

    source: str
    response: str
    time_s: np.ndarray
    measured: np.ndarray
    fitted: np.ndarray
    noise: float
    #: half-width of the 95 % band of the fitted curve from the parameters' covariance alone, and with the noise
    confidence_half_width: np.ndarray = field(default_factory=lambda: np.zeros(0))
    prediction_half_width: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: every column of the fitted model's history at those times (``contact_length_mm``, ``crack_length_mm``...)
    model_columns: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def residual(self) -> np.ndarray:
        return self.measured - self.fitted

    @property
    def rmse(self) -> float:
        return float(np.sqrt(np.mean(self.residual ** 2)))


@dataclass
class Fit:
    estimates: dict[str, Estimate]
    correlation: np.ndarray
    covariance: np.ndarray
    records: list[RecordFit]
    rmse: float
    r2: float
    aic: float
    bic: float
    durbin_watson: float
    ljung_box_p: float
    covariance_method: str
    singular_values: np.ndarray
    cut_singular_values: int
    collinearity_index: float
    warnings: list[str]
    forward_runs: int
    starts: int
    success: bool
    message: str
    #: what the models held while the parameters moved (:attr:`liverfx.model.Model.held`), as sentences
    held: list[str] = field(default_factory=list)
    #: the optimiser accepted no step from its start (every trial was worse): the start may sit where a release
    #: decision of an insertion changes, a kink no least-squares step gets past
    stuck: bool = False

    @property
    def names(self) -> list[str]:
        return list(self.estimates)

    def value(self, name: str) -> float:
        return self.estimates[name].value

    def report(self) -> str:
        """A table a person reads: values, standard errors, 95 % intervals, statistics, warnings."""
        width = max(len(n) for n in self.estimates) + 2
        lines = [f"{'parameter':<{width}}{'value':>14}{'stderr':>12}{'rel':>8}  {'95 % interval':<27} unit"]
        for name, e in self.estimates.items():
            low, high = e.interval()
            flag = "" if e.vary else "  (held)"
            flag += "  (at a bound)" if e.at_bound else ""
            lines.append(f"{name:<{width}}{e.value:>14.6g}{e.stderr:>12.3g}{100 * e.relative_stderr:>7.1f}%  "
                         f"[{low:<11.5g}, {high:<11.5g}]  {e.unit}{flag}")
        free = [n for n, e in self.estimates.items() if e.vary]
        if len(free) > 1:
            lines.append("correlations: " + ", ".join(
                f"{a}/{b} {self.correlation[i, j]:+.3f}" for i, a in enumerate(free) for j, b in enumerate(free)
                if j > i))
        lines.append(f"RMSE {self.rmse:.4g}, R2 {self.r2:.5f}, AIC {self.aic:.2f}, BIC {self.bic:.2f}, "
                     f"Durbin-Watson {self.durbin_watson:.2f}, Ljung-Box p {self.ljung_box_p:.3g}")
        dof = next(iter(self.estimates.values())).degrees_of_freedom
        lines.append(f"intervals: Student t with {dof} residual degrees of freedom")
        lines.append(f"covariance: {self.covariance_method}; singular values cut: {self.cut_singular_values}; "
                     f"collinearity index {self.collinearity_index:.3g}; {self.forward_runs} forward runs over "
                     f"{self.starts} start(s); {self.message}")
        lines.extend(f"held: {h}" for h in self.held)
        lines.extend(f"warning: {w}" for w in self.warnings)
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"parameters": {n: {"value": e.value, "stderr": e.stderr, "unit": e.unit, "vary": e.vary,
                                   "low": e.low, "high": e.high} for n, e in self.estimates.items()},
                "correlation": self.correlation.tolist(), "rmse": self.rmse, "r2": self.r2, "aic": self.aic,
                "bic": self.bic, "durbin_watson": self.durbin_watson, "ljung_box_p": self.ljung_box_p,
                "covariance_method": self.covariance_method, "collinearity_index": self.collinearity_index,
                "cut_singular_values": self.cut_singular_values, "warnings": list(self.warnings),
                "forward_runs": self.forward_runs, "success": self.success, "message": self.message,
                "held": list(self.held)}


def record_step_times(model, record) -> np.ndarray:
    """The model's output times inside ``record``'s time span: where a fit compares the two."""
    times = model.scenario.loading.step_times_s()
    return times[(times >= record.time_s[0]) & (times <= record.time_s[-1] * (1 + END_TIME_RTOL))]


def windows_label(windows) -> str:
    """Time windows ``(t0_s, t1_s)`` for a message: listed when few, else counted with the span they cover."""
    windows = list(windows)
    if len(windows) <= 3:
        return str(windows)
    return f"({len(windows)} windows from {min(t0 for t0, _ in windows):g} to {max(t1 for _, t1 in windows):g} s)"


class _Problem:
    """The weighted residual of all records as a function of the scaled parameter vector x."""

    def __init__(self, pairs, paths, tares, exclude_s_by_record, differences="central"):
        self.differences = differences
        self.pairs, self.paths = pairs, paths
        first = pairs[0][0]
        self.parameters = [first._parameters[p] for p in paths]
        for model, _ in pairs[1:]:
            missing = [p for p in paths if p not in model._parameters]
            if missing:
                raise KeyError(f"{model.scenario.source}: no parameter {', '.join(missing)} for the joint fit")
        self.start = np.array([first.values[p] for p in paths])
        self.log = np.array([p.log_scalable and p.low >= 0.0 and v > 0.0
                             for p, v in zip(self.parameters, self.start)])
        self.scale = np.where(self.start != 0.0, np.abs(self.start), 1.0)
        self.data = []
        for (model, record), exclude_s in zip(pairs, exclude_s_by_record):
            response = model.response
            times = record_step_times(model, record)
            if times.size < 2:
                raise DataError(f"{record.source} and {model.scenario.source}: fewer than two of the model's output "
                                "steps fall inside the record's time span")
            for t0, t1 in exclude_s:
                times = times[(times < t0) | (times > t1)]
            if times.size < 2:
                raise DataError(f"{record.source} and {model.scenario.source}: fewer than two of the model's output "
                                f"steps are left outside the excluded windows {windows_label(exclude_s)}")
            measured = record.at(times, response)
            noise = record.noise(response)
            floor = 1e-6 * max(float(np.ptp(measured)), 1e-300)
            self.data.append({"times": times, "measured": measured, "noise": max(noise, floor),
                              "response": response})
        self.tare_fixed = list(tares)
        self.tare_free = [i for i, t in enumerate(tares) if t is None]
        points, unknowns = sum(d["times"].size for d in self.data), len(paths) + len(self.tare_free)
        if points <= unknowns:
            raise DataError(f"{', '.join(record.source for _, record in pairs)}: {points} output steps left to fit "
                            f"{unknowns} unknowns ({len(paths)} parameters and {len(self.tare_free)} tares): a fit "
                            "needs more steps than unknowns")
        self._runs_before = [model.forward_runs for model, _ in pairs]
        self._cache = None
        #: the start's point and cost and the trials worse than it, while no trial has been better
        self._watch = None
        #: where the finite-difference runs of a Jacobian are shared out (:func:`fit`'s ``tasks_comm``)
        self.tasks_comm = None
        #: path -> first time (s) from which its Jacobian column was a secant (undefined sensitivities)
        self.secants: dict[str, float] = {}
        #: why each trial point the model refused was refused (:meth:`trial`)
        self.refused: list[str] = []

    @property
    def forward_runs(self) -> int:
        """Forward solves of the load history during the fit (finite-difference runs included)."""
        return sum(model.forward_runs - before for (model, _), before in zip(self.pairs, self._runs_before))

    # -- the variable vector: scaled model parameters, then the free tares ---------------------------------------
    def to_values(self, x) -> np.ndarray:
        n = len(self.paths)
        values = x[:n] * self.scale
        # only the log-scaled entries are exponentiated (np.where would take exp of every entry), and a trial step
        # of a parameter without an upper bound is capped below float overflow: the model refuses such a value
        values[self.log] = np.exp(np.minimum(x[:n][self.log], LOG_CAP))
        return values

    def x_start(self, values) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        scaled = np.where(self.log, np.log(np.where(self.log, values, 1.0)), values / self.scale)
        return np.concatenate([scaled, np.zeros(len(self.tare_free))])

    def bounds(self):
        low, high = [], []
        for p, log, s in zip(self.parameters, self.log, self.scale):
            if log:
                low.append(math.log(p.low) if p.low > 0 else -np.inf)
                high.append(math.log(p.high) if math.isfinite(p.high) else np.inf)
            else:
                low.append(p.low / s)
                high.append(p.high / s)
        return (np.array(low + [-np.inf] * len(self.tare_free)), np.array(high + [np.inf] * len(self.tare_free)))

    def tares(self, x) -> list[float]:
        tares = list(self.tare_fixed)
        for k, i in enumerate(self.tare_free):
            tares[i] = float(x[len(self.paths) + k])
        return tares

    # -- evaluation -------------------------------------------------------------------------------------------
    def dp_dx(self, x) -> np.ndarray:
        """d(parameters, tares)/dx: the chain rule of the scaling."""
        return np.concatenate([np.where(self.log, self.to_values(x), self.scale), np.ones(len(self.tare_free))])

    def evaluate(self, x, with_jacobian: bool):
        """(weighted residual, its Jacobian in the parameters and tares or None, model curves, the models'
        histories) at x; the last one is cached. A model with direct sensitivities gives them with every
        residual (half a run more, instead of a second run when the Jacobian is asked for at the same point);
        finite differences take the residual's run at that point as their unperturbed one."""
        point = tuple(np.asarray(x, dtype=float))
        cached = self._cache if self._cache is not None and self._cache[0] == point else None
        if cached is not None and (cached[1][1] is not None or not with_jacobian):
            return cached[1]
        values = self.to_values(x)
        tares = self.tares(x)
        residuals, jacobians, curves, histories = [], [], [], []
        for index, ((model, _), data, tare) in enumerate(zip(self.pairs, self.data, tares)):
            slopes = self.paths if with_jacobian or model.direct_sensitivities(self.paths) else ()
            history = model.evaluate(dict(zip(self.paths, values)), sensitivities=slopes,
                                     differences=self.differences, tasks_comm=self.tasks_comm,
                                     base=cached[1][3][index] if cached is not None else None)
            histories.append(history)
            times = history.time_s
            curve = np.interp(data["times"], times, history.column(data["response"]))
            curves.append(curve)
            residuals.append(_weighted_residual(curve, tare, data))
            if slopes:
                columns = [self._column(model, history, path, value, data)
                           for path, value in zip(self.paths, values)]
                jacobians.append(np.column_stack(columns) / data["noise"])
        residual = np.concatenate(residuals)
        jacobian = None
        if len(jacobians) == len(self.pairs):
            model_part = np.vstack(jacobians)
            tare_part = np.zeros((residual.size, len(self.tare_free)))
            offset = 0
            for i, data in enumerate(self.data):
                n = data["times"].size
                if i in self.tare_free:
                    tare_part[offset:offset + n, self.tare_free.index(i)] = 1.0 / data["noise"]
                offset += n
            jacobian = np.hstack([model_part, tare_part])
        result = (residual, jacobian, curves, histories)
        self._cache = (point, result)
        self._judge_trial(point, 0.5 * float(residual @ residual))
        return result

    def trial(self, x) -> np.ndarray:
        """The weighted residual at a point the least-squares solver tries, NaN where the model refuses the values
        (a rule of the scenario's, such as C10 + C01 > 0) or cannot follow the load history with them: scipy's
        trust-region reflective method then shortens its step instead of the fit ending. The start itself is
        evaluated outside this, so a start the model refuses still raises."""
        try:
            return self.evaluate(x, False)[0]
        except REFUSED_TRIALS as refusal:
            self.refused.append(str(refusal))
            self._judge_trial(tuple(np.asarray(x, dtype=float)), math.inf)
            return np.full(sum(d["times"].size for d in self.data), np.nan)

    def with_best_tares(self, x) -> np.ndarray:
        """``x`` with each free tare at the record's mean offset from the model there (the best constant for
        those model values, as the linear part of the problem), so that a good start of the model's parameters
        is a good start of the fit; the model's run at ``x`` is kept for the new point."""
        if not self.tare_free:
            return np.asarray(x, dtype=float)
        residual, jacobian, curves, histories = self.evaluate(x, False)
        x = np.array(x, dtype=float)
        tares = self.tares(x)
        for k, i in enumerate(self.tare_free):
            x[len(self.paths) + k] = tares[i] = float(np.mean(self.data[i]["measured"] - curves[i]))
        residual = np.concatenate([_weighted_residual(curve, tare, data)
                                   for curve, tare, data in zip(curves, tares, self.data)])
        self._cache = (tuple(x), (residual, jacobian, curves, histories))
        return x

    def new_start(self) -> None:
        """Forget the last start's refused trials and stuck watch (the next start's tares and first run are its
        own)."""
        self.refused, self._watch = [], None

    def watch_start(self, x0) -> None:
        """Count the trial steps from ``x0`` that are worse than it, until one is better (:data:`STUCK_TRIALS`)."""
        point = tuple(np.asarray(x0, dtype=float))
        self._watch = {"point": point, "cost": None, "worse": 0}
        if self._cache is not None and self._cache[0] == point:  # a cached point is not judged again
            residual = self._cache[1][0]
            self._watch["cost"] = 0.5 * float(residual @ residual)

    def _judge_trial(self, point, cost: float) -> None:
        watch = self._watch
        if watch is None:
            return
        if point == watch["point"]:
            watch["cost"] = cost
        elif watch["cost"] is not None and cost >= watch["cost"]:
            watch["worse"] += 1
            if watch["worse"] >= STUCK_TRIALS:
                self._watch = None
                raise _NoStepTaken(watch["cost"])
        else:
            self._watch = None  # a step was taken

    def _column(self, model, history, path: str, value: float, data) -> np.ndarray:
        """d(response)/dp at the record's times; where the model's sensitivity is undefined (a release decision
        changed between its perturbed runs) the secant over a SECANT_STEP change of p, which spans the jump."""
        column = np.interp(data["times"], history.time_s, history.sensitivity(path))
        undefined = ~np.isfinite(column)
        if undefined.any():
            step = SECANT_STEP * (abs(value) if value != 0 else 1.0)
            parameter = model._parameters[path]
            sign = 1.0 if value + step <= parameter.high else -1.0
            shifted = model.evaluate({path: value + sign * step})
            secant = (np.interp(data["times"], shifted.time_s, shifted.column(data["response"])) -
                      np.interp(data["times"], history.time_s, history.column(data["response"]))) / (sign * step)
            column = np.where(undefined, secant, column)
            self.secants[path] = min(self.secants.get(path, np.inf), float(data["times"][undefined][0]))
            model.set_parameters({path: value})
        return column


def _weighted_residual(curve, tare, data) -> np.ndarray:
    """The model's curve plus the tare, less the record, in units of the record's noise."""
    return (curve + tare - data["measured"]) / data["noise"]


def _starts(problem: _Problem, starts: int, seed: int) -> list[np.ndarray]:
    """The model's current values first, then values drawn around them (a factor of up to 2 either way for
    log-scaled parameters, +-50 % of the start otherwise), inside the bounds; the tares are set per start
    (:meth:`_Problem.with_best_tares`)."""
    rng = np.random.default_rng(seed)
    low, high = problem.bounds()
    points = [problem.x_start(problem.start)]
    n = len(problem.paths)
    for _ in range(starts - 1):
        x = points[0].copy()
        x[:n] = np.where(problem.log, x[:n] + rng.uniform(-math.log(2), math.log(2), n),
                         x[:n] * rng.uniform(0.5, 1.5, n))
        # strictly inside the finite bounds (an infinite one, a tare's or log(0), stays as it is: inf - inf is NaN)
        margin_low = 1e-9 * np.abs(np.where(np.isfinite(low), low, 0.0))
        margin_high = 1e-9 * np.abs(np.where(np.isfinite(high), high, 0.0))
        points.append(np.clip(x, low + margin_low, high - margin_high))
    return points


def fit(model, record: Record | None = None, parameters: Sequence[str] = (), *, tare=None, starts: int = 1,
        seed: int = 0, max_evaluations: int = 100, svd_cutoff: float = 1e-10, tasks_comm=None,
        exclude_s: Sequence[tuple[float, float]] = (), differences: str = "central",
        exclude_s_by_record: Sequence[Sequence[tuple[float, float]]] | None = None) -> Fit:
    """Fit ``parameters`` (paths or unique bare names of ``model.parameters``) to ``record``.

    ``model`` may instead be a list of (model, record) pairs for a joint fit of several records (each model
    prepared from its own experiment's scenario; they share the parameters by path). ``tare``: None fits each
    record's constant offset of the response; a number (or a list, one per record) holds it. The models are left
    at the fitted values.

    ``tasks_comm``: a communicator over which independent forward runs are shared out as tasks, each rank with
    models of its own (prepared on ``MPI.COMM_SELF``): with several ``starts`` the starts (rank r runs starts r,
    r + size, ...; the best is chosen from all of them), with one start the finite-difference runs of each
    Jacobian (:meth:`Model.evaluate`'s ``tasks_comm``). Either way the answer is the one a single rank doing
    everything gives, and ``forward_runs`` counts the runs of all ranks.

    ``exclude_s``: time windows ``(t0_s, t1_s)`` (inclusive) whose output steps the fit does not see, the held-out
    data of a validation (:func:`predict` gives the fitted model there), in every record; ``exclude_s_by_record``
    instead: one list of windows per record of a joint fit. ``differences``: where the model's
    sensitivities are finite differences, ``"forward"`` halves their runs (:meth:`Model.evaluate`)."""
    from scipy.optimize import least_squares

    pairs = list(model) if record is None else [(model, record)]
    if not pairs:
        raise ValueError("fit: no records")
    if not parameters:
        raise ValueError("fit: name at least one parameter to fit")
    first = pairs[0][0]
    paths = [first.resolve(name) for name in parameters]
    if len(set(paths)) != len(paths):
        raise ValueError(f"fit: a parameter is named twice in {list(parameters)}")
    rebuilds = [p for p in paths if first._parameters[p].needs_rebuild]
    if rebuilds:
        raise ValueError(f"fit: {', '.join(rebuilds)} shape the mesh; fit them by a study over rebuilt models")
    tares = list(tare) if isinstance(tare, (list, tuple)) else [tare] * len(pairs)
    if len(tares) != len(pairs):
        raise ValueError(f"fit: {len(tares)} tares for {len(pairs)} records")
    if exclude_s_by_record is None:
        exclude_s_by_record = [exclude_s] * len(pairs)
    elif exclude_s:
        raise ValueError("fit: give exclude_s or exclude_s_by_record, not both")
    elif len(exclude_s_by_record) != len(pairs):
        raise ValueError(f"fit: {len(exclude_s_by_record)} lists of excluded windows for {len(pairs)} records")
    windows = []
    for given in exclude_s_by_record:
        windows.append([(float(t0), float(t1)) for t0, t1 in given])
        if any(not t0 <= t1 for t0, t1 in windows[-1]):
            raise ValueError(f"fit: an excluded window must be (t0_s, t1_s) with t0_s <= t1_s, got {list(given)}")
    problem = _Problem(pairs, paths, tares, windows, differences)
    low, high = problem.bounds()

    if tasks_comm is not None and tasks_comm.size > 1:
        if any(m.comm.size != 1 for m, _ in pairs):
            raise ValueError("fit: runs shared over ranks need models of their own on each rank (prepare them "
                             "with comm=MPI.COMM_SELF)")
        shared_starts = starts > 1
        rank, size = (tasks_comm.rank, tasks_comm.size) if shared_starts else (0, 1)
        problem.tasks_comm = None if shared_starts else tasks_comm
    else:
        tasks_comm, shared_starts, rank, size = None, False, 0, 1

    outcomes, last_error = [], None
    for index, x0 in enumerate(_starts(problem, starts, seed)):
        if index % size != rank:
            continue
        problem.new_start()
        try:
            # where least_squares' trust-region reflective method starts: strictly inside the bounds
            x0 = make_strictly_feasible(problem.with_best_tares(np.clip(x0, low, high)), low, high)
            problem.evaluate(x0, False)  # a start the model refuses raises here, with the model's reason
            problem.watch_start(x0)
            solution = least_squares(problem.trial, x0,
                                     jac=lambda x: problem.evaluate(x, True)[1] * problem.dp_dx(x),
                                     bounds=(low, high), method="trf",
                                     x_scale="jac", ftol=1e-8, xtol=1e-8, gtol=1e-8, max_nfev=max_evaluations)
        except _NoStepTaken as stuck:
            outcomes.append((float(stuck.args[0]), index, x0, False,
                             f"{STUCK_TRIALS} trial steps from the start were all worse than it", True,
                             problem.refused))
            continue
        except Exception as error:  # a start whose model does not converge: the next start may
            if starts == 1:
                raise
            last_error = f"{type(error).__name__}: {error}"
            continue
        outcomes.append((float(solution.cost), index, solution.x, bool(solution.success), str(solution.message),
                         # trials were made (not the gradient test at the start) and none was taken
                         bool(np.array_equal(solution.x, x0) and solution.nfev > 1 and solution.status != 1),
                         problem.refused))
    if shared_starts:
        outcomes = [o for part in tasks_comm.allgather(outcomes) for o in part]
        errors = [e for e in tasks_comm.allgather(last_error) if e is not None]
        last_error = errors[0] if errors else None
        # each rank summarises the best start alone: its cache may hold that point while another rank's does not,
        # so a shared (collective) evaluation there could wait forever
    if not outcomes:
        raise RuntimeError(f"fit: no start converged: {last_error}")
    cost, index, x, success, message, stuck, refused = min(outcomes, key=lambda o: (o[0], o[1]))
    runs = problem.forward_runs
    if tasks_comm is not None:
        runs = tasks_comm.allreduce(runs)
    return _summarise(problem, x, success, message, svd_cutoff, starts, runs, stuck, refused)


def _summarise(problem: _Problem, x, success: bool, message: str, svd_cutoff: float, starts: int,
               forward_runs: int, stuck: bool = False, refused: Sequence[str] = ()) -> Fit:
    from statsmodels.stats.stattools import durbin_watson

    residual, jacobian, curves, histories = problem.evaluate(x, True)
    values = problem.to_values(x)
    tares = problem.tares(x)
    n_params = len(problem.paths)
    # columns scaled to the parameters' sizes for the SVD and its cut-off
    size = np.concatenate([np.where(values != 0.0, np.abs(values), problem.scale),
                           [d["noise"] for i, d in enumerate(problem.data) if i in problem.tare_free]])
    scaled = jacobian * size
    n, k = scaled.shape
    dof = max(n - k, 1)
    s2 = float(residual @ residual) / dof
    covariance_scaled, method, singular, keep, ljung = linearised_covariance(residual, scaled, svd_cutoff)
    covariance = covariance_scaled * np.outer(size, size)
    stderr = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = covariance / np.outer(stderr, stderr)
    correlation[~np.isfinite(correlation)] = 0.0

    low, high = problem.bounds()
    estimates: dict[str, Estimate] = {}
    for i, (path, parameter) in enumerate(zip(problem.paths, problem.parameters)):
        at_bound = bool(np.isclose(x[i], low[i], rtol=1e-6, atol=1e-9) or
                        np.isclose(x[i], high[i], rtol=1e-6, atol=1e-9))
        estimates[path] = Estimate(path, float(values[i]), float(stderr[i]), parameter.unit, parameter.low,
                                   parameter.high, True, bool(problem.log[i]), at_bound, dof)
    for j, i in enumerate(problem.tare_free):
        data = problem.data[i]
        unit = "N" if data["response"] == "force_N" else "mm"
        name = f"tare[{i}]" if len(problem.data) > 1 else "tare"
        estimates[f"{name}_{unit}"] = Estimate(f"{name}_{unit}", tares[i], float(stderr[n_params + j]), unit,
                                               -math.inf, math.inf, degrees_of_freedom=dof)

    # the band of each fitted curve: J_p C J_p^T (parameters) and plus the noise (a new measurement)
    t95 = _t_quantile(0.95, dof)
    records, offset = [], 0
    measured_all, fitted_all = [], []
    for (model, record), data, curve, tare, history in zip(problem.pairs, problem.data, curves, tares, histories):
        m = data["times"].size
        rows = jacobian[offset:offset + m] * data["noise"]
        variance = np.einsum("ij,jk,ik->i", rows, covariance, rows)
        fitted = curve + tare
        noise_variance = s2 * data["noise"] ** 2
        records.append(RecordFit(record.source, data["response"], data["times"], data["measured"], fitted,
                                 data["noise"], t95 * np.sqrt(variance), t95 * np.sqrt(variance + noise_variance),
                                 {name: np.interp(data["times"], history.time_s, history.column(name))
                                  for name in history.columns if name != "time_s"}))
        measured_all.append(data["measured"])
        fitted_all.append(fitted)
        offset += m
    measured_all, fitted_all = np.concatenate(measured_all), np.concatenate(fitted_all)
    unweighted = measured_all - fitted_all
    rmse = float(np.sqrt(np.mean(unweighted ** 2)))
    total = float(np.sum((measured_all - measured_all.mean()) ** 2))
    r2 = 1.0 - float(unweighted @ unweighted) / total if total > 0 else math.nan
    weighted_ss = float(residual @ residual)
    aic = n * math.log(weighted_ss / n) + 2 * k if weighted_ss > 0 else -math.inf
    bic = n * math.log(weighted_ss / n) + k * math.log(n) if weighted_ss > 0 else -math.inf

    # collinearity index of the free model parameters (columns normalised to unit length)
    model_columns = scaled[:, :n_params]
    norms = np.linalg.norm(model_columns, axis=0)
    normalised = model_columns / np.where(norms > 0, norms, 1.0)
    smallest = np.linalg.svd(normalised, compute_uv=False)[-1] if n_params > 0 else 1.0
    collinearity = 1.0 / smallest if smallest > 0 else math.inf

    warnings = []
    names = list(estimates)
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(correlation[i, j]) > MAX_CORRELATION:
                warnings.append(f"{names[i]} and {names[j]} are correlated ({correlation[i, j]:+.3f}): the data "
                                "determine a combination of them, not each")
    if n_params > 1 and collinearity > MAX_COLLINEARITY_INDEX:
        _, _, directions = np.linalg.svd(normalised, full_matrices=False)
        direction = directions[-1]
        leading = ", ".join(f"{direction[i]:+.2f} {problem.paths[i]}" for i in np.argsort(-np.abs(direction))[:3])
        warnings.append(f"collinearity index {collinearity:.3g} > {MAX_COLLINEARITY_INDEX:g}: the response hardly "
                        f"changes along {leading}")
    if stuck and len(x):
        warnings.append("no step from the start was accepted (every trial was worse): the values are the start's; "
                        "if the model is an insertion, the start may sit where a release decision changes, which "
                        "no least-squares step gets past: start elsewhere (starts > 1)")
    if refused:  # the kept start's
        warnings.append(f"{len(refused)} trial step(s) went where the model refuses its values or cannot follow the "
                        f"load history, and the solver shortened them; the first: {refused[0]}")
    for path, since in problem.secants.items():
        warnings.append(f"{path}: from {since:g} s a release decision changed between the perturbed runs; its "
                        f"Jacobian there is a secant over {100 * SECANT_STEP:g} % of its value")
    cut = int(np.count_nonzero(~keep))
    if cut:
        warnings.append(f"{cut} singular value(s) below {svd_cutoff:g} x the largest were cut: the covariance "
                        "ignores the directions the data do not see")
    for name, e in estimates.items():
        if e.vary and e.relative_stderr > MAX_RELATIVE_STDERR and name in problem.paths:
            warnings.append(f"{name}: relative standard error {100 * e.relative_stderr:.0f} % > "
                            f"{100 * MAX_RELATIVE_STDERR:.0f} %: not determined by these data")
        if e.at_bound:
            warnings.append(f"{name} ended on a bound of its range [{e.low:g}, {e.high:g}]: its standard error "
                            "does not describe it")
    held = list(dict.fromkeys(f"{path} = {why}" for model, _ in problem.pairs
                              for path, why in model.held.items()))
    return Fit(estimates, correlation, covariance, records, rmse, r2, aic, bic, float(durbin_watson(residual)),
               ljung, method, singular, cut, collinearity, warnings, forward_runs, starts, success, message, held,
               stuck)


def linearised_covariance(residual: np.ndarray, jacobian: np.ndarray, svd_cutoff: float = 1e-10):
    """The covariance of a least-squares fit linearised at its solution: (covariance, method, singular values,
    kept singular values, Ljung-Box p).

    ``residual`` (n) is in time order, ``jacobian`` (n x k) its derivative with respect to the parameters (columns
    scaled to the parameters' sizes). The covariance is s^2 (J^T J)^-1 by the SVD, singular values below
    ``svd_cutoff`` x the largest cut, s^2 the residual variance on n - k degrees of freedom. When the residual is
    autocorrelated (Ljung-Box p < ``LJUNG_BOX_ALPHA``) that covariance is too optimistic, and the Newey-West (HAC)
    sandwich replaces it, with its small-sample factor n / (n - k). On the few points of an FE fit the sandwich can
    itself come out smaller than s^2 (J^T J)^-1 (measured: of 50 calibration fits on 12 points, the four that took
    the sandwich left a parameter 4-8 standard errors off, three of them over 6), so the covariance is the smallest one at least as large as both, in the
    sense that every linear combination of the parameters gets the larger of the two variances or more:
    C = C_iid + (C_HAC - C_iid)+, the positive part by eigendecomposition."""
    import statsmodels.api as sm
    from statsmodels.stats.diagnostic import acorr_ljungbox

    n, k = jacobian.shape
    s2 = float(residual @ residual) / max(n - k, 1)
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    keep = singular > svd_cutoff * singular[0]
    inverse = np.where(keep, 1.0 / np.where(keep, singular, 1.0) ** 2, 0.0)
    covariance = s2 * (vt.T * inverse) @ vt
    lags = max(1, min(10, n // 5))
    ljung = float(np.asarray(acorr_ljungbox(residual, lags=[lags], return_df=True)["lb_pvalue"])[0])
    if not ljung < LJUNG_BOX_ALPHA:
        return covariance, "s^2 (J^T J)^-1 by SVD", singular, keep, ljung
    maxlags = int(math.floor(4 * (n / 100.0) ** (2.0 / 9.0))) or 1
    hac = np.asarray(sm.OLS(residual, jacobian).fit(
        cov_type="HAC", cov_kwds={"maxlags": maxlags, "use_correction": True}).cov_params())
    excess, directions = np.linalg.eigh(0.5 * (hac - covariance + (hac - covariance).T))
    covariance = covariance + (directions * np.clip(excess, 0.0, None)) @ directions.T
    method = (f"Newey-West HAC sandwich ({maxlags} lags, x n/(n-k)), never below s^2 (J^T J)^-1: the residual is "
              f"autocorrelated (Ljung-Box p = {ljung:.3g} < {LJUNG_BOX_ALPHA})")
    return covariance, method, singular, keep, ljung


def predict(model, times_s, response: str | None = None, tare: float = 0.0) -> np.ndarray:
    """The model's response (``model.response`` unless named) at its current values at ``times_s``, plus a tare:
    what a fit predicts where it did not look (``fit(..., exclude_s=...)``)."""
    history = model.evaluate()
    return np.interp(np.asarray(times_s, dtype=float), history.time_s,
                     history.column(response or model.response)) + tare
