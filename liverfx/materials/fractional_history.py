"""Discrete Caputo fractional derivatives of quadrature-point histories (Kobayashi 2009's liver law).

Kobayashi's law E(eps_r) D^k eps = sigma uses the Caputo derivative of order 0 < k < 1 of a history that is
zero at t = 0,

    D^k y(t) = 1/Gamma(1-k) int_0^t (t-s)^{-k} y'(s) ds.

**Scheme (L1).** With y piecewise linear between committed states y_0 = 0, y_1, ..., y_{n-1} at times
0 = t_0 < t_1 < ... < t_{n-1} (the grid may be non-uniform: steps are cut back on divergence) and the unknown
y_n at t_n, y' is the constant (y_j - y_{j-1}) / dt_j on interval j, and

    D^k y(t_n) = 1/Gamma(2-k) sum_{j=1..n} (y_j - y_{j-1})/dt_j [(t_n - t_{j-1})^{1-k} - (t_n - t_j)^{1-k}]
               = c_n (y_n - y_{n-1}) + m_n,

    c_n = dt_n^{-k} / Gamma(2-k),
    m_n = sum_{j=1..n-1} (y_j - y_{j-1})/dt_j * int_{t_{j-1}}^{t_j} (t_n - s)^{-k} / Gamma(1-k) ds.

c_n and the "memory" m_n depend only on committed data and t_n, so a Newton solve at t_n sees D^k y as an affine
function of the unknown y_n. The L1 truncation error is O(dt^{2-k}) for smooth y; for the weakly singular
solutions this law produces (creep eps ~ t^k under a step load) the error at a fixed t > 0 is first order in dt
on uniform grids, while the relative error of the first steps does not shrink with dt (at t_1 = dt under a step
load it is 1 - Gamma(2-k) Gamma(1+k), 8.5 % for k = 0.1). A ramp load converges at about 2 - k. Measured
figures are in tests/test_fractional_history.py.

**Stores.** Both return the same c_n; they differ in how m_n is obtained.

* :class:`FullHistory` keeps the slope of every committed interval: memory (n+1) values per point after n steps,
  O(n) work per coefficients() call, O(n^2) over a run. It is the exact L1 reference.
* :class:`SumOfExponentialsHistory` replaces the kernel tau^{-k} on the window [min_step_s/2, max_time_s] that
  the history part can ever see (tau = t_n - s >= dt_n for s <= t_{n-1}) by sum_l w_l exp(-s_l tau), built from

      tau^{-k} = 1/Gamma(k) int_R exp(k x - e^x tau) dx        (s = e^x)

  with the trapezoidal rule in x (exponentially convergent: step h = pi^2 / ln(4/rel_tolerance)), the upper cut
  from the incomplete gamma function at tau = min_step_s/2, and the infinitely many slow modes below
  s ~ tol^{1/(2+k)} / max_time_s lumped into one mode whose weight and first moment are the exact geometric
  sums (its error is second order in s tau). The resulting modes are checked on a dense tau grid against
  rel_tolerance before use (a few dozen modes for rel_tolerance 1e-6). Each mode carries an accumulator

      A_l(t_{n-1}) = sum_{j<=n-1} (y_j - y_{j-1})/dt_j int_{t_{j-1}}^{t_j} exp(-s_l (t_{n-1} - s)) ds,

  which commit() advances exactly, A_l <- exp(-s_l dt) A_l + (y_n - y_{n-1})/dt (1 - exp(-s_l dt))/s_l, and
  m_n = 1/Gamma(1-k) sum_l w_l exp(-s_l dt_n) A_l(t_{n-1}), the decay over the trial step being applied to a
  copy so that a cut-back retry sees the committed state. The per-interval integral is exact for every mode, so
  the only error against the L1 store is the kernel's relative error rel_tolerance (relative to the memory of a
  monotone history). Memory is (num_modes + 1) values per point and work per step is O(num_modes), both
  independent of the number of steps: this is what makes the store usable over thousands of load steps.

Values are numpy arrays of shape (num_points, *value_shape); num_points may be 0 (an MPI rank without points).
The weighted sums over stored terms are evaluated in a fixed order in chunks (not via BLAS), so that a store
restored from :meth:`FractionalHistory.state` continues bit-identically.

Kobayashi's force-controlled path needs the Riemann-Liouville integral F' = D^{-k} F of a sampled force; see
:func:`fractional_integral_piecewise_linear`.
"""

from __future__ import annotations

import abc
import math
import operator
from typing import Any, ClassVar

import numpy as np
from scipy import special

__all__ = [
    "FractionalHistory",
    "FullHistory",
    "SumOfExponentialsHistory",
    "power_kernel_exponential_sum",
    "fractional_integral_piecewise_linear",
    "l1_weights_uniform",
    "history_from_state",
]

# Upper bound on the temporary (terms x values) block of a weighted sum, so memory stays O(values per rank).
_CHUNK_ELEMENTS = 1 << 20
# Requested times may overshoot max_time_s by accumulated round-off of t += dt, not by more.
_MAX_TIME_SLACK = 1e-9


def _check_order(order: float) -> float:
    try:
        k = float(order)
    except (TypeError, ValueError):
        raise ValueError(f"fractional order = {order!r} is not a number") from None
    if not (0.0 < k < 1.0):
        raise ValueError(f"fractional order = {order!r} must lie in the open interval (0, 1)")
    return k


def _check_count(count: Any, name: str) -> int:
    try:
        value = operator.index(count)
    except TypeError:
        raise ValueError(f"{name} = {count!r} must be a non-negative integer") from None
    if value < 0 or isinstance(count, bool):
        raise ValueError(f"{name} = {count!r} must be a non-negative integer")
    return value


def _check_finite_time(t_s: Any, name: str) -> float:
    try:
        t = float(t_s)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {t_s!r} is not a number") from None
    if not math.isfinite(t):
        raise ValueError(f"{name} = {t_s!r} must be finite")
    return t


def _weighted_sum(weights: np.ndarray, terms: np.ndarray) -> np.ndarray:
    """sum_i weights[i] * terms[i] in a fixed order, independent of BLAS and memory alignment."""
    out = np.zeros(terms.shape[1:])
    count = weights.shape[0]
    if count == 0 or out.size == 0:
        return out
    flat = terms.reshape(count, -1)
    result = out.reshape(-1)
    rows = max(1, _CHUNK_ELEMENTS // flat.shape[1])
    for start in range(0, count, rows):
        stop = min(count, start + rows)
        result += (weights[start:stop, None] * flat[start:stop]).sum(axis=0)
    return out


def _power_difference(tau_far: np.ndarray, tau_near: np.ndarray, exponent: float) -> np.ndarray:
    """tau_far^p - tau_near^p for 0 <= tau_near < tau_far, without the cancellation of the direct difference.

    Written as -tau_far^p expm1(p log1p(-(tau_far - tau_near)/tau_far)), which keeps full relative accuracy when
    an interval is short compared with its distance to the evaluation time (t = 50 s against dt = 0.01 s).
    """
    with np.errstate(divide="ignore"):
        log_ratio = np.log1p(-(tau_far - tau_near) / tau_far)
    return -(tau_far ** exponent) * np.expm1(exponent * log_ratio)


class FractionalHistory(abc.ABC):
    """History of a quadrature-point field y(t), y(0) = 0, giving the L1 Caputo derivative c (y - y_last) + m.

    Usage per time step: ``c, m = h.coefficients(t_next_s)`` (any number of times, state unchanged, e.g. again
    after a cut-back with a smaller t_next_s), solve with D^k y = c (y - h.last_value) + m, then
    ``h.commit(t_next_s, y)`` once the step has converged.
    """

    kind: ClassVar[str] = ""
    _registry: ClassVar[dict[str, type[FractionalHistory]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.kind:
            FractionalHistory._registry[cls.kind] = cls

    def __init__(self, order: float, num_points: int, value_shape: tuple[int, ...] = ()):
        self.order: float = _check_order(order)
        self.num_points: int = _check_count(num_points, "num_points")
        try:
            self.value_shape: tuple[int, ...] = tuple(_check_count(d, "value_shape entry") for d in value_shape)
        except (TypeError, ValueError):
            raise ValueError(f"value_shape = {value_shape!r} must be a tuple of non-negative integers") from None
        self.time_s: float = 0.0
        self.last_value: np.ndarray = np.zeros(self.shape)
        self.num_steps: int = 0
        self._inv_gamma_2mk = 1.0 / math.gamma(2.0 - self.order)

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of one value: (num_points, *value_shape)."""
        return (self.num_points, *self.value_shape)

    @property
    def _values_per_point(self) -> int:
        return math.prod(self.value_shape)

    # -- validation ---------------------------------------------------------------------------------------------
    def _check_step(self, t_s: Any, name: str) -> tuple[float, float]:
        t = _check_finite_time(t_s, name)
        if not t > self.time_s:
            raise ValueError(f"{name} = {t!r} s must be later than the last committed time time_s = "
                             f"{self.time_s!r} s")
        return t, t - self.time_s

    def _check_value(self, value: Any) -> np.ndarray:
        v = np.asarray(value, dtype=float)
        if v.shape != self.shape:
            raise ValueError(f"value has shape {v.shape}, expected (num_points, *value_shape) = {self.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("value contains non-finite entries (nan or inf)")
        return v

    # -- the scheme ---------------------------------------------------------------------------------------------
    def coefficients(self, t_next_s: float) -> tuple[float, np.ndarray]:
        """(c_n, m_n) of D^k y(t_next_s) = c_n (y - last_value) + m_n for a step ending at t_next_s > time_s.

        Does not change the state, so it may be called again after a cut-back. m_n is a new array.
        """
        t_next, step_s = self._check_step(t_next_s, "t_next_s")
        self._check_trial_step(t_next, step_s)
        c = step_s ** (-self.order) * self._inv_gamma_2mk
        return c, self._memory(t_next, step_s)

    def derivative(self, t_next_s: float, value: np.ndarray) -> np.ndarray:
        """D^k y(t_next_s) for y(t_next_s) = value: c (value - last_value) + m (state unchanged)."""
        v = self._check_value(value)
        c, m = self.coefficients(t_next_s)
        return c * (v - self.last_value) + m

    def commit(self, t_s: float, value: np.ndarray) -> None:
        """Record the converged state y(t_s) = value (copied); t_s must be later than time_s."""
        t, step_s = self._check_step(t_s, "t_s")
        self._check_commit_time(t)
        v = self._check_value(value)
        rate = (v - self.last_value) / step_s
        self._record(t, step_s, rate)
        self.time_s = t
        self.last_value = v.copy()
        self.num_steps += 1

    def _check_trial_step(self, t_next_s: float, step_s: float) -> None:
        """Hook: stores whose approximation has a validity window reject steps outside it."""

    def _check_commit_time(self, t_s: float) -> None:
        """Hook: see _check_trial_step."""

    @abc.abstractmethod
    def _memory(self, t_next_s: float, step_s: float) -> np.ndarray:
        """m_n for a step of length step_s ending at t_next_s (must not mutate state)."""

    @abc.abstractmethod
    def _record(self, t_s: float, step_s: float, rate: np.ndarray) -> None:
        """Append the committed interval (time_s, t_s] on which y' = rate."""

    # -- cost ---------------------------------------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def num_terms(self) -> int:
        """Number of stored arrays of shape (num_points, *value_shape) combined by each coefficients() call."""

    @property
    def memory_bytes_per_point(self) -> float:
        """Bytes of per-point history held (stored terms plus last_value), excluding per-step scalars."""
        return float((self.num_terms + 1) * self._values_per_point * np.dtype(float).itemsize)

    # -- checkpointing ------------------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """Copies of everything needed to continue exactly: str, floats, ints and numpy arrays (np.savez-able)."""
        state: dict[str, Any] = {
            "kind": self.kind,
            "order": self.order,
            "num_points": self.num_points,
            "value_shape": np.array(self.value_shape, dtype=np.int64),
            "time_s": self.time_s,
            "num_steps": self.num_steps,
            "last_value": self.last_value.copy(),
        }
        state.update(self._extra_state())
        return state

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore a state() dict (also as read back by np.load) into this store, replacing its history.

        The store's order, num_points and value_shape must match the state's (a checkpoint from another
        partition or material is refused); everything else, including any approximation data, comes from state.
        """
        kind = str(np.asarray(state["kind"]))
        if kind != self.kind:
            raise ValueError(f"state kind = {kind!r} does not match this store's kind {self.kind!r}")
        order = float(np.asarray(state["order"]))
        if order != self.order:
            raise ValueError(f"state order = {order!r} does not match this store's order {self.order!r}")
        shape = (int(np.asarray(state["num_points"])),
                 *(int(d) for d in np.asarray(state["value_shape"]).reshape(-1)))
        if shape != self.shape:
            raise ValueError(f"state shape (num_points, *value_shape) = {shape} does not match {self.shape}")
        last_value = np.array(state["last_value"], dtype=float)
        if last_value.shape != self.shape:
            raise ValueError(f"state last_value has shape {last_value.shape}, expected {self.shape}")
        num_steps = int(np.asarray(state["num_steps"]))
        if num_steps < 0:
            raise ValueError(f"state num_steps = {num_steps} must be non-negative")
        self._load_extra_state(state, num_steps)
        self.time_s = float(np.asarray(state["time_s"]))
        self.num_steps = num_steps
        self.last_value = last_value

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> FractionalHistory:
        """A new store of the state's kind, restored from state() (call on the base class to dispatch)."""
        kind = str(np.asarray(state["kind"]))
        target = FractionalHistory._registry.get(kind)
        if target is None:
            raise ValueError(f"state kind = {kind!r} is not one of {sorted(FractionalHistory._registry)}")
        if not issubclass(target, cls):
            raise ValueError(f"state kind = {kind!r} is not a {cls.__name__}")
        store = target._construct_for_state(state)
        store.load_state(state)
        return store

    @classmethod
    def _construct_for_state(cls, state: dict[str, Any]) -> FractionalHistory:
        return cls(float(np.asarray(state["order"])), int(np.asarray(state["num_points"])),
                   tuple(int(d) for d in np.asarray(state["value_shape"]).reshape(-1)))

    @abc.abstractmethod
    def _extra_state(self) -> dict[str, Any]:
        """Store-specific part of state()."""

    @abc.abstractmethod
    def _load_extra_state(self, state: dict[str, Any], num_steps: int) -> None:
        """Validate and restore the store-specific part of state (num_steps committed intervals)."""


class FullHistory(FractionalHistory):
    """Exact L1 store: keeps the slope of every committed interval (O(n) memory and work per step)."""

    kind = "full"

    def __init__(self, order: float, num_points: int, value_shape: tuple[int, ...] = ()):
        super().__init__(order, num_points, value_shape)
        # Capacity-doubling buffers keep commit() O(1) amortised; only the first num_steps rows are live.
        self._times_s = np.zeros(1)
        self._rates = np.zeros((0, *self.shape))

    @property
    def num_terms(self) -> int:
        return self.num_steps

    @property
    def times_s(self) -> np.ndarray:
        """Committed times t_0 = 0, ..., t_{n-1} (a copy)."""
        return self._times_s[: self.num_steps + 1].copy()

    def _memory(self, t_next_s: float, step_s: float) -> np.ndarray:
        n = self.num_steps
        if n == 0:
            return np.zeros(self.shape)
        times = self._times_s[: n + 1]
        weights = _power_difference(t_next_s - times[:-1], t_next_s - times[1:], 1.0 - self.order)
        return _weighted_sum(weights * self._inv_gamma_2mk, self._rates[:n])

    def _record(self, t_s: float, step_s: float, rate: np.ndarray) -> None:
        n = self.num_steps
        if n + 1 > self._rates.shape[0]:
            capacity = max(8, 2 * self._rates.shape[0])
            rates = np.empty((capacity, *self.shape))
            rates[:n] = self._rates[:n]
            times = np.empty(capacity + 1)
            times[: n + 1] = self._times_s[: n + 1]
            self._rates, self._times_s = rates, times
        self._rates[n] = rate
        self._times_s[n + 1] = t_s

    def _extra_state(self) -> dict[str, Any]:
        n = self.num_steps
        return {"times_s": self._times_s[: n + 1].copy(), "rates": self._rates[:n].copy()}

    def _load_extra_state(self, state: dict[str, Any], num_steps: int) -> None:
        times = np.array(state["times_s"], dtype=float).reshape(-1)
        rates = np.array(state["rates"], dtype=float)
        if times.shape != (num_steps + 1,) or rates.shape != (num_steps, *self.shape):
            raise ValueError(f"state times_s {times.shape} / rates {rates.shape} inconsistent with num_steps = "
                             f"{num_steps} and shape {self.shape}")
        if times[0] != 0.0 or np.any(np.diff(times) <= 0.0):
            raise ValueError("state times_s must start at 0 and increase strictly")
        self._times_s = times
        self._rates = rates


def power_kernel_exponential_sum(order: float, tau_min_s: float, tau_max_s: float,
                                 rel_tolerance: float = 1e-6) -> tuple[np.ndarray, np.ndarray, float]:
    """Rates s_l (1/s) and weights w_l with |sum_l w_l exp(-s_l tau) / tau^{-order} - 1| <= rel_tolerance.

    Valid for tau in [tau_min_s, tau_max_s]; returns (rates_per_s, weights, measured max relative error), the
    error measured on 4000 log-spaced points (the trapezoidal error oscillates in log tau with period ~h, so this
    resolves it). Construction: see the module docstring.
    """
    k = _check_order(order)
    tau_min, tau_max = float(tau_min_s), float(tau_max_s)
    if not (0.0 < tau_min < tau_max and math.isfinite(tau_max)):
        raise ValueError(f"need 0 < tau_min_s = {tau_min_s!r} < tau_max_s = {tau_max_s!r} (finite)")
    tol = float(rel_tolerance)
    if not (1e-13 <= tol <= 0.1):
        raise ValueError(f"rel_tolerance = {rel_tolerance!r} must lie in [1e-13, 0.1]")
    gamma_k = math.gamma(k)
    tau_check = np.geomspace(tau_min, tau_max, 4000)
    exact = tau_check ** (-k)
    # The three error sources (trapezoidal step, upper cut, lumped slow modes) each get a quarter of tol; if the
    # check still fails (it has not in practice), refine all three and retry.
    step = math.pi ** 2 / math.log(4.0 / tol)
    x_top = math.log(special.gammainccinv(k, tol / 4.0) / tau_min)
    x_lump = math.log((tol / 2.0 * (k + 2.0) * gamma_k) ** (1.0 / (2.0 + k)) / tau_max)
    for _ in range(8):
        x = x_top - step * np.arange(int(math.ceil((x_top - x_lump) / step)) + 1)
        rates = np.exp(x)
        weights = step * np.exp(k * x) / gamma_k
        # Nodes x_top - i*step below the last kept one: geometric sums for the weight and first moment.
        x_below = x[-1] - step
        lump_weight = step * math.exp(k * x_below) / (-math.expm1(-k * step)) / gamma_k
        lump_moment = step * math.exp((k + 1.0) * x_below) / (-math.expm1(-(k + 1.0) * step)) / gamma_k
        rates = np.append(rates, lump_moment / lump_weight)
        weights = np.append(weights, lump_weight)
        approx = _weighted_sum(weights, np.exp(-np.outer(rates, tau_check)))
        error = float(np.max(np.abs(approx / exact - 1.0)))
        if error <= tol:
            return rates, weights, error
        step *= 0.8
        x_top += 1.0
        x_lump -= 1.0
    raise RuntimeError(f"sum-of-exponentials kernel for order {k} on [{tau_min}, {tau_max}] s did not reach "
                       f"rel_tolerance {tol} (best {error:.3g})")


class SumOfExponentialsHistory(FractionalHistory):
    """Bounded-memory L1 store: history kernel as a sum of exponentials with exact per-mode recursions.

    Valid for trial steps of at least min_step_s/2 and times up to max_time_s; coefficients() raises ValueError
    outside (the kernel approximation is not controlled there). Committed steps may be shorter: the recursion is
    exact for any step, only the kernel evaluated at the next trial step matters.
    """

    kind = "soe"

    def __init__(self, order: float, num_points: int, value_shape: tuple[int, ...] = (), *,
                 min_step_s: float, max_time_s: float, rel_tolerance: float = 1e-6):
        super().__init__(order, num_points, value_shape)
        min_step = _check_finite_time(min_step_s, "min_step_s")
        max_time = _check_finite_time(max_time_s, "max_time_s")
        if not (0.0 < min_step < max_time):
            raise ValueError(f"need 0 < min_step_s = {min_step_s!r} < max_time_s = {max_time_s!r}")
        self.min_step_s: float = min_step
        self.max_time_s: float = max_time
        self.rel_tolerance: float = float(rel_tolerance)
        rates, weights, error = power_kernel_exponential_sum(
            self.order, 0.5 * min_step, max_time * (1.0 + _MAX_TIME_SLACK), self.rel_tolerance)
        self._set_modes(rates, weights)
        self.kernel_rel_error: float = error
        self._accumulators = np.zeros((self.num_modes, *self.shape))

    def _set_modes(self, rates: np.ndarray, weights: np.ndarray) -> None:
        self.rates_per_s: np.ndarray = rates
        self.weights: np.ndarray = weights
        self._memory_weights = weights / math.gamma(1.0 - self.order)

    @property
    def num_modes(self) -> int:
        return int(self.rates_per_s.shape[0])

    @property
    def num_terms(self) -> int:
        return self.num_modes

    def _check_trial_step(self, t_next_s: float, step_s: float) -> None:
        if step_s < 0.5 * self.min_step_s:
            raise ValueError(f"step {step_s!r} s (to t_next_s = {t_next_s!r} s) is shorter than min_step_s/2 = "
                             f"{0.5 * self.min_step_s!r} s, below the kernel approximation's range; "
                             "build the store with a smaller min_step_s")
        self._check_commit_time(t_next_s)

    def _check_commit_time(self, t_s: float) -> None:
        if t_s > self.max_time_s * (1.0 + _MAX_TIME_SLACK):
            raise ValueError(f"time {t_s!r} s is beyond max_time_s = {self.max_time_s!r} s, the kernel "
                             "approximation's range; build the store with a larger max_time_s")

    def _memory(self, t_next_s: float, step_s: float) -> np.ndarray:
        decay = np.exp(-self.rates_per_s * step_s)
        return _weighted_sum(self._memory_weights * decay, self._accumulators)

    def _record(self, t_s: float, step_s: float, rate: np.ndarray) -> None:
        decay = np.exp(-self.rates_per_s * step_s)
        # int over the new interval of exp(-s (t_s - u)) du; expm1 keeps the slow modes (s dt << 1) accurate.
        gain = -np.expm1(-self.rates_per_s * step_s) / self.rates_per_s
        for mode in range(self.num_modes):
            accumulator = self._accumulators[mode]
            accumulator *= decay[mode]
            accumulator += gain[mode] * rate

    def _extra_state(self) -> dict[str, Any]:
        return {
            "min_step_s": self.min_step_s,
            "max_time_s": self.max_time_s,
            "rel_tolerance": self.rel_tolerance,
            "kernel_rel_error": self.kernel_rel_error,
            "rates_per_s": self.rates_per_s.copy(),
            "weights": self.weights.copy(),
            "accumulators": self._accumulators.copy(),
        }

    @classmethod
    def _construct_for_state(cls, state: dict[str, Any]) -> FractionalHistory:
        return cls(float(np.asarray(state["order"])), int(np.asarray(state["num_points"])),
                   tuple(int(d) for d in np.asarray(state["value_shape"]).reshape(-1)),
                   min_step_s=float(np.asarray(state["min_step_s"])),
                   max_time_s=float(np.asarray(state["max_time_s"])),
                   rel_tolerance=float(np.asarray(state["rel_tolerance"])))

    def _load_extra_state(self, state: dict[str, Any], num_steps: int) -> None:
        rates = np.array(state["rates_per_s"], dtype=float).reshape(-1)
        weights = np.array(state["weights"], dtype=float).reshape(-1)
        accumulators = np.array(state["accumulators"], dtype=float)
        if weights.shape != rates.shape or accumulators.shape != (rates.shape[0], *self.shape):
            raise ValueError(f"state rates_per_s {rates.shape} / weights {weights.shape} / accumulators "
                             f"{accumulators.shape} are inconsistent with shape {self.shape}")
        if np.any(rates <= 0.0):
            raise ValueError("state rates_per_s must be positive")
        min_step = float(np.asarray(state["min_step_s"]))
        max_time = float(np.asarray(state["max_time_s"]))
        if not (0.0 < min_step < max_time):
            raise ValueError(f"state needs 0 < min_step_s = {min_step!r} < max_time_s = {max_time!r}")
        # Modes come from the checkpoint, not a rebuild, so a restart is bit-identical even if the construction
        # changes between versions.
        self.min_step_s, self.max_time_s = min_step, max_time
        self.rel_tolerance = float(np.asarray(state["rel_tolerance"]))
        self.kernel_rel_error = float(np.asarray(state["kernel_rel_error"]))
        self._set_modes(rates, weights)
        self._accumulators = accumulators


def history_from_state(state: dict[str, Any]) -> FractionalHistory:
    """The store (of whichever kind) saved by FractionalHistory.state()."""
    return FractionalHistory.from_state(state)


def fractional_integral_piecewise_linear(times_s: np.ndarray, values: np.ndarray, order: float) -> np.ndarray:
    """Riemann-Liouville integral D^{-k} f at each time in times_s, exact for f piecewise linear between samples.

        D^{-k} f(t) = 1/Gamma(k) int_0^t (t-s)^{k-1} f(s) ds
                    = f(0) t^k / Gamma(1+k)
                      + sum_{j: t_j <= t} (df_j/dt_j) [(t - t_{j-1})^{1+k} - (t - t_j)^{1+k}] / Gamma(2+k),

    from f = f(0) + sum_j (df_j/dt_j) [(s - t_{j-1})_+ - (s - t_j)_+]. times_s must start at 0 and increase
    strictly; values has shape (n,) or (n, ...) (one row per time); order k > 0 (the formula holds for any k > 0,
    the liver law uses 0 < k < 1). The result has the shape of values. O(n^2) work, O(n) memory per row block.
    """
    try:
        k = float(order)
    except (TypeError, ValueError):
        raise ValueError(f"order = {order!r} is not a number") from None
    if not (k > 0.0 and math.isfinite(k)):
        raise ValueError(f"order = {order!r} must be positive and finite")
    times = np.asarray(times_s, dtype=float)
    f = np.asarray(values, dtype=float)
    if times.ndim != 1 or times.shape[0] == 0:
        raise ValueError(f"times_s has shape {times.shape}, expected a non-empty 1-D array")
    if f.ndim == 0 or f.shape[0] != times.shape[0]:
        raise ValueError(f"values has shape {f.shape}, expected ({times.shape[0]}, ...) to match times_s")
    if times[0] != 0.0:
        raise ValueError(f"times_s[0] = {float(times[0])!r} must be 0")
    if np.any(np.diff(times) <= 0.0) or not np.all(np.isfinite(times)):
        raise ValueError("times_s must be finite and strictly increasing")
    if not np.all(np.isfinite(f)):
        raise ValueError("values contains non-finite entries (nan or inf)")
    n = times.shape[0]
    flat = f.reshape(n, -1)
    result = (times ** k / math.gamma(1.0 + k))[:, None] * flat[0][None, :]
    if n > 1:
        slopes = np.diff(flat, axis=0) / np.diff(times)[:, None]
        inv_gamma = 1.0 / math.gamma(2.0 + k)
        rows = max(1, _CHUNK_ELEMENTS // n)
        for start in range(1, n, rows):
            stop = min(n, start + rows)
            tau_far = times[start:stop, None] - times[None, :-1]
            tau_near = times[start:stop, None] - times[None, 1:]
            # Intervals not yet begun (t_{j-1} >= t) contribute nothing.
            live = tau_far > 0.0
            weights = np.where(live, _power_difference(np.where(live, tau_far, 1.0),
                                                       np.where(live, tau_near, 1.0), 1.0 + k), 0.0)
            result[start:stop] += inv_gamma * (weights @ slopes)
    return result.reshape(f.shape)


def l1_weights_uniform(n: int, order: float) -> np.ndarray:
    """b_m = (m+1)^{1-k} - m^{1-k}, m = 0..n-1: on a uniform grid D^k y(t_n) = dt^{-k}/Gamma(2-k) sum_j b_{n-j} dy_j."""
    k = _check_order(order)
    m = np.arange(_check_count(n, "n"), dtype=float)
    return (m + 1.0) ** (1.0 - k) - m ** (1.0 - k)
