"""``viscoelastic_relaxation``: a Prony arm around an elastic law (Gokgol 2012's model of the hold)."""

from __future__ import annotations

import numpy as np

from liverfx.analysis.effects.base import Context, Effect, Signature, alternate_steps, regression_gain
from liverfx.analysis.residuals import MIN_PHASE_POINTS, loading_phases

#: Time constants the signature tries, as fractions of the hold's duration (an arm much faster than the output
#: step or much slower than the hold shows as an offset, not as a decay).
TAU_FRACTIONS = np.geomspace(0.02, 2.0, 25)
#: The starting relative modulus when the residual's decay does not suggest one, and the range of suggestions.
ALPHA_START, ALPHA_RANGE = 0.2, (0.02, 0.8)


class ViscoelasticRelaxation(Effect):
    name = "viscoelastic_relaxation"
    description = "a Prony arm: the response relaxes exponentially while the load is held"

    def cannot_extend(self, scenario) -> str | None:
        from liverfx.materials.hyperelastic import ElasticLaw
        from liverfx.materials.presets import MODELS

        material = scenario.material
        if not issubclass(MODELS[material.model], ElasticLaw):
            return f"a Prony series wraps the elastic laws, not model = {material.model!r}"
        if material.prony is not None:
            return "the model already relaxes through its Prony series"
        return None

    def cannot_show(self, scenario) -> str | None:
        if not any(p.name == "hold" for p in loading_phases(scenario)):
            return "the loading holds nowhere, so a relaxation cannot be told from a stiffness"
        return None

    def _holds(self, context: Context):
        for phase in context.phases:
            inside = phase.contains(context.time_s)
            if phase.name == "hold" and np.count_nonzero(inside) >= MIN_PHASE_POINTS:
                yield phase, inside

    def signature(self, context: Context) -> Signature:
        total, where, hints, best = 0.0, [], {}, 0.0
        for phase, inside in self._holds(context):
            t = context.time_s[inside] - phase.t0_s
            r = context.residual[inside]
            duration = phase.t1_s - phase.t0_s
            gains = []
            for tau in TAU_FRACTIONS * duration:
                gain, coefficients = regression_gain(r, np.ones((t.size, 1)), np.exp(-t / tau))
                gains.append((gain, tau, coefficients[1]))
            gain, tau, amplitude = max(gains, key=lambda g: g[0])
            total += gain / context.noise ** 2
            where.append(phase)
            if gain > best:
                best = gain
                level = abs(float(np.interp(phase.t0_s, context.time_s, context.fitted))) or 1.0
                hints = {"tau_s": float(tau),
                         "alpha": float(np.clip(abs(amplitude) / level, *ALPHA_RANGE))}
        return Signature(total, 2 * len(where), tuple(where), hints)

    def extend(self, scenario, hints: dict):
        alpha, tau_s = hints.get("alpha", ALPHA_START), hints.get("tau_s")
        if tau_s is None:
            holds = [p for p in loading_phases(scenario) if p.name == "hold"]
            # a record without a hold, in a joint diagnosis whose other records showed the effect: its loading
            span = holds[0].t1_s - holds[0].t0_s if holds else scenario.loading.end_time_s
            tau_s = 0.2 * span
        changes = {"material.prony.alpha": [alpha], "material.prony.tau_s": [tau_s]}
        if "viscous" in scenario.to_dict()["material"]:
            changes["material.viscous"] = None  # a preset's switch: the arm given here is the series
        return scenario.with_changes(changes), {"material.prony.alpha[0]": alpha, "material.prony.tau_s[0]": tau_s}

    def held_out(self, phases, step_times_s):
        """Every second output step of the loading: a Prony arm acts while the load changes and while it is
        held. Not the second half of each hold, where a fractional law's creep shows: a decay faster than half
        the hold is over by then, and there an elastic model predicts as well as a relaxing one (two benchmark
        records with tau = 0.6 and 0.86 s in a 6 s hold; the arm fitted without that half took tau = 2.3 s and
        predicted it worse). Nor every second step of the holds alone: a fast decay leaves most of them flat,
        and the held-out RMSE of a record with tau = 0.77 s fell by 15 % (over the whole loading: by 51 %)."""
        return alternate_steps(phases, step_times_s)
