"""``fractional_creep``: Kobayashi 2009's fractional-derivative law around a linear elastic one.

Kobayashi's law with no stiffening (``a_eps = 0``) is sigma = E0 C_nu : D^k eps, a linear viscoelastic solid
whose relaxation modulus falls as a power of time, t^-k (a straight line in log-log, the paper's reading of its
creep curves). As k -> 0 it is linear elasticity, so the effect extends ``linear_elastic`` exactly, with one
parameter more (k). Since the law is linear and its Poisson's ratio fixed, the response of any loading is the
elastic response to the loading's fractional derivative (the correspondence principle): the force of a
displacement-controlled record follows D^k u(t), the displacement of a force-controlled one D^-k F(t). That
shape is the signature.
"""

from __future__ import annotations

import math

import numpy as np

from liverfx.analysis.effects.base import Context, Effect, Signature, late_halves_of_holds, regression_gain
from liverfx.analysis.residuals import MIN_PHASE_POINTS, UNCUT_LOADING, loading_phases

#: Orders the signature tries (Kobayashi 2009 reads k of about 0.1 off the slopes of his creep curves).
ORDERS = np.linspace(0.02, 0.6, 30)
#: The starting order when the signature suggests none.
ORDER_START = 0.1


def power_law_shape(times_s, table_time_s, table_value, order: float) -> np.ndarray:
    """D^order of the piecewise-linear loading through (table_time_s, table_value), at ``times_s`` (Caputo for
    0 < order < 1, the Riemann-Liouville integral for order < 0); exact, from the loading's slopes:

        D^q L(t) = L(0) t^-q / Gamma(1-q) + sum_j s_j [(t - T_(j-1))_+^(1-q) - (t - T_j)_+^(1-q)] / Gamma(2-q).
    """
    t = np.asarray(times_s, dtype=float)
    table_t, table_v = np.asarray(table_time_s, dtype=float), np.asarray(table_value, dtype=float)
    q = float(order)
    ramp = lambda start: np.where(t > start, np.abs(t - start), 0.0) ** (1.0 - q)  # noqa: E731
    shape = np.zeros_like(t)
    for t0, t1, v0, v1 in zip(table_t[:-1], table_t[1:], table_v[:-1], table_v[1:]):
        shape += (v1 - v0) / (t1 - t0) * (ramp(t0) - ramp(t1))
    shape /= math.gamma(2.0 - q)
    if table_v[0] != 0.0:
        shape += table_v[0] * np.where(t > 0, t, np.inf) ** -q / math.gamma(1.0 - q)
    return shape


class FractionalCreep(Effect):
    name = "fractional_creep"
    description = ("Kobayashi's fractional-derivative law: the response relaxes (or creeps) as a power of time, "
                   "a straight line in log-log")

    def cannot_extend(self, scenario) -> str | None:
        material = scenario.material
        if material.model != "linear_elastic":
            return (f"Kobayashi's law without stiffening nests linear elasticity (k -> 0), not model = "
                    f"{material.model!r}")
        if material.prony is not None:
            return "the model already relaxes through its Prony series"
        return None

    def cannot_show(self, scenario) -> str | None:
        if not any(p.name == "hold" for p in loading_phases(scenario)):
            return "the loading holds nowhere, so a power-law relaxation cannot be told from a stiffness"
        return None

    def _exponent_sign(self, scenario) -> float:
        # the force follows D^k of the displacement; under force control the displacement follows D^-k
        return -1.0 if scenario.loading.control == "force" else 1.0

    def signature(self, context: Context) -> Signature:
        """The residual regressed on the fractional model's shape over the ramps and holds, beside the elastic
        model's (the loading itself) and the tare; the order with the largest gain."""
        loading = context.scenario.loading
        where = tuple(p for p in context.phases if p.name in (*UNCUT_LOADING, "hold")
                      and np.count_nonzero(p.contains(context.time_s)) >= MIN_PHASE_POINTS)
        inside = np.zeros(context.time_s.size, dtype=bool)
        for phase in where:
            inside |= phase.contains(context.time_s)
        if not where:
            return Signature(0.0, 0)
        t, r = context.time_s[inside], context.residual[inside]
        elastic = np.column_stack([np.ones_like(t), np.asarray(loading.value_at(t), dtype=float)])
        sign = self._exponent_sign(context.scenario)
        gains = [(regression_gain(r, elastic, power_law_shape(t, loading.time_s, loading.value, sign * k))[0], k)
                 for k in ORDERS]
        gain, k = max(gains)
        return Signature(gain / context.noise ** 2, 2, where, {"k": float(k)})

    def extend(self, scenario, hints: dict):
        material = scenario.material
        k = float(hints.get("k", ORDER_START))
        # E0 that matches the elastic fit at the end of the first ramp: D^q of a ramp of duration T is the ramp's
        # value times T^-q / Gamma(2 - q). The force is E0 D^k of the displacement (q = k, E0 = E / gain); under
        # force control the displacement is D^-k of the force over E0 (q = -k, E0 = E gain).
        ramps = [p for p in loading_phases(scenario) if p.name == "ramp"]
        duration = ramps[0].t1_s - ramps[0].t0_s if ramps else 1.0
        sign = self._exponent_sign(scenario)
        order = sign * k
        ramp_gain = duration ** -order / math.gamma(2.0 - order)
        E0 = material.parameters["E_Pa"] * ramp_gain ** -sign
        changes = {"material": {"model": "kobayashi_fractional", "E0_Pa": E0, "k": k, "eps0": 0.0, "a_eps": 0.0,
                                "poisson": material.parameters["poisson"]}}
        # E0 is the carried E_Pa, at its new scale; k is the parameter the effect adds
        return scenario.with_changes(changes), {"material.E0_Pa": E0, "material.k": k}

    def carried(self, path: str) -> str:
        return {"material.E_Pa": "material.E0_Pa"}.get(path, path)

    def held_out(self, phases, step_times_s):
        return late_halves_of_holds(phases)
