"""L1 Caputo-derivative stores (liverfx.materials.fractional_history): accuracy, convergence, cost, restarts.

Pure numpy/scipy. Figures quoted in comments were measured with numpy 1.24 / scipy 1.10.
"""

from __future__ import annotations

import io
import math
import re

import numpy as np
import pytest
from scipy import integrate

from liverfx.materials import fractional_history as fh
from liverfx.materials.fractional_history import (FractionalHistory, FullHistory, SumOfExponentialsHistory,
                                                  fractional_integral_piecewise_linear, history_from_state,
                                                  l1_weights_uniform, power_kernel_exponential_sum)

ORDER = 0.1
MODULUS = 1200.0
STRESS = 100.0
CHECK_TIMES_S = (1.0, 10.0, 30.0)


def _make_store(kind: str, num_points: int = 1, value_shape: tuple[int, ...] = (), *, min_step_s: float = 0.0125,
                max_time_s: float = 50.0, rel_tolerance: float = 1e-6) -> FractionalHistory:
    if kind == "full":
        return FullHistory(ORDER, num_points, value_shape)
    return SumOfExponentialsHistory(ORDER, num_points, value_shape, min_step_s=min_step_s, max_time_s=max_time_s,
                                    rel_tolerance=rel_tolerance)


def _creep(store: FractionalHistory, step_s: float, end_s: float, stress) -> dict[float, float]:
    """Solve MODULUS * D^k eps = stress(t) step by step: eps_n = (stress/E - m_n)/c_n + eps_{n-1}."""
    strain = 0.0
    out = {}
    for i in range(1, int(round(end_s / step_s)) + 1):
        t = i * step_s
        c, m = store.coefficients(t)
        strain = (stress(t) / MODULUS - float(m[0])) / c + strain
        store.commit(t, np.array([strain]))
        out[round(t, 9)] = strain
    return out


def _relative_errors(kind: str, step_s: float, stress, exact, rel_tolerance: float) -> np.ndarray:
    store = _make_store(kind, min_step_s=step_s, max_time_s=max(CHECK_TIMES_S), rel_tolerance=rel_tolerance)
    strain = _creep(store, step_s, max(CHECK_TIMES_S), stress)
    return np.array([abs(strain[t] / exact(t) - 1.0) for t in CHECK_TIMES_S])


# The SOE store gets rel_tolerance 1e-10 here so that the measured order is the L1 scheme's, not the kernel's
# error floor; the default tolerance is checked against the full store in test_sum_of_exponentials_matches_full.
@pytest.mark.parametrize("kind", ["full", "soe"])
def test_step_load_creep_matches_closed_form_at_first_order(kind):
    def exact(t):
        return STRESS * t ** ORDER / (MODULUS * math.gamma(1.0 + ORDER))

    errors = np.array([_relative_errors(kind, dt, lambda t: STRESS, exact, 1e-10) for dt in (0.1, 0.05, 0.025)])
    # Measured at t = 1, 10, 30 s: 5.2e-3, 5.0e-4, 1.7e-4 (dt = 0.1 s), both stores.
    assert np.all(errors[0] <= 1e-2), errors
    orders = np.log2(errors[:-1] / errors[1:])
    # Measured 1.03, 1.004, 1.001 (first halving) and 1.016, 1.002, 1.001 (second): first order at fixed t > 0,
    # the t^k start-up singularity costing accuracy only in the first steps.
    assert np.all(orders >= 0.95), orders
    assert np.all(orders <= 1.2), orders
    default = _relative_errors("soe", 0.1, lambda t: STRESS, exact, 1e-6)
    assert np.all(default <= 1e-2), default


@pytest.mark.parametrize("kind", ["full", "soe"])
def test_ramp_load_creep_matches_closed_form_at_order_two_minus_k(kind):
    rate = 2.0

    def exact(t):
        return rate * t ** (1.0 + ORDER) / (MODULUS * math.gamma(2.0 + ORDER))

    errors = np.array([_relative_errors(kind, dt, lambda t: rate * t, exact, 1e-10) for dt in (0.1, 0.05, 0.025)])
    # Measured at t = 1, 10, 30 s: 1.2e-4, 2.0e-6, 2.7e-7 (dt = 0.1 s).
    assert np.all(errors[0] <= 1e-2), errors
    orders = np.log2(errors[:-1] / errors[1:])
    # Measured 1.76, 1.81, 1.83 then 1.78, 1.82, 1.84: approaching 2 - k = 1.9 from below.
    assert np.all(orders >= 1.7), orders
    assert np.all(orders <= 2.0), orders
    default = _relative_errors("soe", 0.1, lambda t: rate * t, exact, 1e-6)
    assert np.all(default <= 1e-2), default


def _cut_back_times(rng: np.random.Generator, num_steps: int, step_s: float) -> np.ndarray:
    steps = rng.choice([step_s, step_s / 2, step_s / 4], size=num_steps, p=[0.6, 0.25, 0.15])
    return np.cumsum(steps)


def _smooth_history(rng: np.random.Generator, num_points: int, value_shape: tuple[int, ...]):
    shape = (3, num_points, *value_shape)
    amplitude = 1e-2 * rng.uniform(0.5, 1.5, shape)
    frequency = rng.uniform(0.2, 3.0, shape)
    phase = rng.uniform(0.0, 2.0 * np.pi, shape)
    trend = rng.uniform(-0.02, 0.02, (num_points, *value_shape))

    def value(t):
        # Zero at t = 0 like the strain the law is written for; sign changes included.
        return trend * t + (amplitude * (np.sin(frequency * t + phase) - np.sin(phase))).sum(axis=0)

    return value


def test_sum_of_exponentials_matches_full_history_on_cut_back_grid():
    rng = np.random.default_rng(2009)
    num_points, value_shape = 64, (4,)
    times = _cut_back_times(rng, 1200, 0.05)
    assert times[-1] <= 50.0
    history = _smooth_history(rng, num_points, value_shape)
    full = FullHistory(ORDER, num_points, value_shape)
    fast = SumOfExponentialsHistory(ORDER, num_points, value_shape, min_step_s=0.0125, max_time_s=50.0)
    worst = 0.0
    for t in times:
        value = history(t)
        exact, approx = full.derivative(t, value), fast.derivative(t, value)
        c_full, _ = full.coefficients(t)
        c_fast, _ = fast.coefficients(t)
        assert c_fast == c_full
        worst = max(worst, float(np.max(np.abs(approx - exact)) / np.max(np.abs(exact))))
        full.commit(t, value)
        fast.commit(t, value)
    # Measured 4.3e-8 (max over 1200 steps of |dD|_inf / |D|_inf) with the default rel_tolerance 1e-6.
    assert worst <= 1e-6, worst


def test_sum_of_exponentials_work_and_memory_do_not_grow(monkeypatch):
    terms_per_call: dict[str, list[int]] = {"full": [], "soe": [], "construction": []}
    original = fh._weighted_sum
    current = {"kind": "construction"}

    def counting(weights, terms):
        terms_per_call[current["kind"]].append(int(weights.shape[0]))
        return original(weights, terms)

    monkeypatch.setattr(fh, "_weighted_sum", counting)
    rng = np.random.default_rng(7)
    times = _cut_back_times(rng, 2000, 0.05)
    stores = {"full": FullHistory(ORDER, 3, (2,)),
              "soe": SumOfExponentialsHistory(ORDER, 3, (2,), min_step_s=0.0125, max_time_s=times[-1])}
    num_modes = stores["soe"].num_modes
    soe_bytes = stores["soe"].memory_bytes_per_point
    for n, t in enumerate(times):
        value = np.full((3, 2), math.sin(t))
        for kind, store in stores.items():
            current["kind"] = kind
            store.coefficients(t)
            store.commit(t, value)
        assert stores["soe"].num_terms == num_modes
        assert stores["soe"].memory_bytes_per_point == soe_bytes
        assert stores["full"].num_terms == n + 1
    assert stores["soe"].state()["accumulators"].shape == (num_modes, 3, 2)
    # One weighted sum per coefficients() call: constant length for SOE, the step count for the full store.
    assert terms_per_call["soe"] == [num_modes] * len(times)
    assert terms_per_call["full"] == list(range(1, len(times)))
    assert stores["full"].memory_bytes_per_point == (len(times) + 1) * 2 * 8
    assert soe_bytes == (num_modes + 1) * 2 * 8
    assert soe_bytes < stores["full"].memory_bytes_per_point / 20


def test_kernel_exponential_sum_accuracy_and_size():
    rates, weights, error = power_kernel_exponential_sum(ORDER, 0.0125 / 2, 50.0, 1e-6)
    # 28 modes, measured error 1.3e-7.
    assert 20 <= rates.size <= 40
    assert error <= 1e-6
    assert np.all(rates > 0.0) and np.all(weights > 0.0)
    # Independent check between the 4000 points the construction used.
    tau = np.geomspace(0.0125 / 2, 50.0, 7919)
    approx = np.exp(-np.outer(tau, rates)) @ weights
    assert np.max(np.abs(approx * tau ** ORDER - 1.0)) <= 1e-6
    for order in (0.02, 0.5, 0.95):
        for tol in (1e-3, 1e-9):
            _, _, err = power_kernel_exponential_sum(order, 1e-4, 1e3, tol)
            assert err <= tol
    store = SumOfExponentialsHistory(ORDER, 1, min_step_s=0.0125, max_time_s=50.0)
    assert store.num_modes == rates.size and store.kernel_rel_error <= 1e-6


def test_full_history_reproduces_uniform_l1_weights():
    rng = np.random.default_rng(3)
    step_s, n = 0.2, 25
    values = np.concatenate([[0.0], np.cumsum(rng.normal(size=n))])
    store = FullHistory(ORDER, 1)
    for i in range(1, n):
        store.commit(i * step_s, np.array([values[i]]))
    weights = l1_weights_uniform(n, ORDER)
    expected = step_s ** (-ORDER) / math.gamma(2.0 - ORDER) * np.sum(weights[::-1] * np.diff(values))
    got = store.derivative(n * step_s, np.array([values[n]]))[0]
    assert got == pytest.approx(expected, rel=1e-12)
    assert weights[0] == 1.0 and np.all(np.diff(weights) < 0.0)


def test_fractional_integral_of_step_and_ramp_is_exact():
    k = 0.1
    times = np.concatenate([[0.0], np.sort(np.random.default_rng(5).uniform(0.0, 20.0, 40)), [30.0]])
    step = fractional_integral_piecewise_linear(times, np.full(times.shape, 3.0), k)
    np.testing.assert_allclose(step, 3.0 * times ** k / math.gamma(1.0 + k), rtol=1e-13, atol=0.0)
    ramp = fractional_integral_piecewise_linear(times, 2.0 * times, k)
    np.testing.assert_allclose(ramp, 2.0 * times ** (1.0 + k) / math.gamma(2.0 + k), rtol=1e-12, atol=0.0)
    assert step[0] == 0.0 and ramp[0] == 0.0


def test_fractional_integral_of_piecewise_linear_matches_quadrature():
    k = 0.3
    times = np.array([0.0, 0.3, 0.7, 1.5, 2.0, 3.1, 3.15])
    values = np.stack([[1.0, -0.5, 2.0, 2.0, 0.3, -1.0, 4.0], [0.0, 1.0, 0.0, -2.0, 5.0, 1.0, 1.0]], axis=1)
    got = fractional_integral_piecewise_linear(times, values, k)
    assert got.shape == values.shape
    for column in range(values.shape[1]):
        def f(s, column=column):
            return np.interp(s, times, values[:, column])

        for i, t in enumerate(times):
            total = 0.0
            for a, b in zip(times[:i], times[1:i + 1]):
                if b == t:
                    # (t - s)^{k-1} singular at the end: quad's algebraic weight (s-a)^0 (b-s)^{k-1}.
                    part, _ = integrate.quad(f, a, b, weight="alg", wvar=(0.0, k - 1.0), epsabs=1e-14,
                                             epsrel=1e-13)
                else:
                    part, _ = integrate.quad(lambda s: (t - s) ** (k - 1.0) * f(s), a, b, epsabs=1e-14,
                                             epsrel=1e-13)
                total += part
            assert got[i, column] == pytest.approx(total / math.gamma(k), rel=1e-10, abs=1e-13)
    one_column = fractional_integral_piecewise_linear(times, values[:, 1], k)
    # the same sum; an optimised BLAS (OpenBLAS) takes other kernels for one column than for several, so the
    # last bit may differ
    np.testing.assert_allclose(one_column, got[:, 1], rtol=4 * np.finfo(float).eps, atol=4 * np.finfo(float).eps)


def _drive(store: FractionalHistory, times: np.ndarray, history) -> list[tuple[float, np.ndarray, np.ndarray]]:
    out = []
    for t in times:
        value = history(t)
        c, m = store.coefficients(t)
        out.append((c, m, store.derivative(t, value)))
        store.commit(t, value)
    return out


@pytest.mark.parametrize("kind", ["full", "soe"])
def test_state_round_trip_continues_bit_identically(kind):
    rng = np.random.default_rng(11)
    times = _cut_back_times(rng, 120, 0.05)
    history = _smooth_history(rng, 7, (4,))
    original = _make_store(kind, 7, (4,))
    _drive(original, times[:60], history)
    buffer = io.BytesIO()
    np.savez(buffer, **original.state())
    buffer.seek(0)
    with np.load(buffer) as saved:
        state = dict(saved)
    restored = history_from_state(state)
    assert type(restored) is type(original)
    in_place = _make_store(kind, 7, (4,))
    in_place.load_state(original.state())
    kept = original.state()  # must be a snapshot, not a view of arrays the store keeps updating
    continued = _drive(original, times[60:], history)
    for other in (restored, in_place, history_from_state(kept)):
        assert other.time_s == times[59]
        for (c0, m0, d0), (c1, m1, d1) in zip(continued, _drive(other, times[60:], history)):
            assert c0 == c1
            np.testing.assert_array_equal(m0, m1)
            np.testing.assert_array_equal(d0, d1)
    other_kind = SumOfExponentialsHistory if kind == "full" else FullHistory
    with pytest.raises(ValueError, match="is not a"):
        other_kind.from_state(state)
    with pytest.raises(ValueError, match=re.escape("does not match (7, 3)")):
        _make_store(kind, 7, (3,)).load_state(state)


def test_bad_input_raises_value_error_naming_the_value():
    for order in (0.0, 1.0, -0.2, 1.5, float("nan")):
        with pytest.raises(ValueError, match=re.escape(f"order = {order!r}")):
            FullHistory(order, 3)
    with pytest.raises(ValueError, match="num_points = -1"):
        FullHistory(ORDER, -1)
    store = FullHistory(ORDER, 3, (2,))
    store.commit(0.5, np.zeros((3, 2)))
    for t in (0.5, 0.2, float("nan")):
        with pytest.raises(ValueError, match=re.escape(f"t_s = {t!r}")):
            store.commit(t, np.zeros((3, 2)))
        with pytest.raises(ValueError, match=re.escape(f"t_next_s = {t!r}")):
            store.coefficients(t)
    with pytest.raises(ValueError, match=re.escape("shape (3, 3), expected (num_points, *value_shape) = (3, 2)")):
        store.commit(1.0, np.zeros((3, 3)))
    with pytest.raises(ValueError, match=re.escape("shape (2,)")):
        store.derivative(1.0, np.zeros(2))
    with pytest.raises(ValueError, match="non-finite"):
        store.commit(1.0, np.full((3, 2), np.inf))
    assert store.num_steps == 1 and store.time_s == 0.5
    soe = SumOfExponentialsHistory(ORDER, 1, min_step_s=0.01, max_time_s=10.0)
    with pytest.raises(ValueError, match=re.escape("step 0.004 s")):
        soe.coefficients(0.004)
    soe.coefficients(0.005)
    with pytest.raises(ValueError, match=re.escape("time 10.1 s is beyond max_time_s = 10.0 s")):
        soe.coefficients(10.1)
    with pytest.raises(ValueError, match="min_step_s = 0.0"):
        SumOfExponentialsHistory(ORDER, 1, min_step_s=0.0, max_time_s=10.0)
    with pytest.raises(ValueError, match=re.escape("rel_tolerance = 2.0")):
        SumOfExponentialsHistory(ORDER, 1, min_step_s=0.01, max_time_s=10.0, rel_tolerance=2.0)
    with pytest.raises(ValueError, match=re.escape("times_s[0] = 0.5")):
        fractional_integral_piecewise_linear(np.array([0.5, 1.0]), np.zeros(2), 0.1)
    with pytest.raises(ValueError, match="strictly increasing"):
        fractional_integral_piecewise_linear(np.array([0.0, 1.0, 1.0]), np.zeros(3), 0.1)
    with pytest.raises(ValueError, match=re.escape("values has shape (2,)")):
        fractional_integral_piecewise_linear(np.array([0.0, 1.0, 2.0]), np.zeros(2), 0.1)


def _states_equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[key], b[key]) for key in a)


@pytest.mark.parametrize("kind", ["full", "soe"])
def test_coefficients_do_not_mutate_state(kind):
    rng = np.random.default_rng(13)
    history = _smooth_history(rng, 5, (4,))
    probed, reference = _make_store(kind, 5, (4,)), _make_store(kind, 5, (4,))
    for t in (0.05, 0.1, 0.125):
        probed.commit(t, history(t))
        reference.commit(t, history(t))
    before = probed.state()
    c_long, m_long = probed.coefficients(0.175)
    c_short, m_short = probed.coefficients(0.1375)  # cut-back retry
    assert _states_equal(before, probed.state())
    assert c_short > c_long and not np.array_equal(m_short, m_long)
    m_short += 1.0  # the returned memory must not alias the store
    assert _states_equal(before, probed.state())
    value = history(0.1375)
    probed.commit(0.1375, value)
    value += 1.0  # commit must copy
    reference.commit(0.1375, history(0.1375))
    assert _states_equal(probed.state(), reference.state())
    np.testing.assert_array_equal(probed.coefficients(0.2)[1], reference.coefficients(0.2)[1])


@pytest.mark.parametrize("kind", ["full", "soe"])
def test_rank_without_points(kind):
    store = _make_store(kind, 0, (4,))
    for t in (0.1, 0.2):
        c, m = store.coefficients(t)
        assert m.shape == (0, 4) and c > 0.0
        store.commit(t, np.zeros((0, 4)))
    assert history_from_state(store.state()).num_steps == 2
