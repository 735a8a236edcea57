"""``strain_stiffening``: the second-order Mooney-Rivlin term C20 (I1b - 3)^2 (Gokgol 2012's 5-term law)."""

from __future__ import annotations

import numpy as np

from liverfx.analysis.effects.base import Context, Effect, Signature, deepest_parts_of_ramps, regression_gain
from liverfx.analysis.residuals import MIN_PHASE_POINTS, UNCUT_LOADING, loading_phases

#: The starting C20 as a fraction of the fitted C10 (Gokgol's animals: C20 / C10 between 0.5 and 1.5).
C20_START_FRACTION = 0.5
_HIGHER_TERMS = ("C20_Pa", "C11_Pa", "C02_Pa")


class StrainStiffening(Effect):
    name = "strain_stiffening"
    description = "a second-order Mooney-Rivlin term: the response stiffens faster with depth than the model's"

    def cannot_extend(self, scenario) -> str | None:
        material = scenario.material
        if material.model != "mooney_rivlin_5":
            return f"the stiffening term C20 belongs to model 'mooney_rivlin_5', not {material.model!r}"
        if any(material.parameters[name] != 0.0 for name in _HIGHER_TERMS):
            return "the model already has second-order terms"
        return None

    def cannot_show(self, scenario) -> str | None:
        if not any(p.name == "ramp" for p in loading_phases(scenario)):
            return "the loading never ramps"
        return None

    def signature(self, context: Context) -> Signature:
        """A residual convex in the load over each ramp or insertion's deformation (it grows with depth squared
        beyond a straight line); a concave one is softening, which this effect does not describe, and scores 0."""
        total, where = 0.0, []
        for phase in context.phases:
            inside = phase.contains(context.time_s)
            if phase.name not in UNCUT_LOADING or np.count_nonzero(inside) < MIN_PHASE_POINTS:
                continue
            load = context.load[inside]
            span = float(np.ptp(load)) or 1.0
            u = (load - load.min()) / span
            gain, coefficients = regression_gain(context.residual[inside], np.column_stack([np.ones_like(u), u]),
                                                 u ** 2)
            if coefficients[2] > 0:
                total += gain / context.noise ** 2
                where.append(phase)
        return Signature(total, len(where), tuple(where))

    def extend(self, scenario, hints: dict):
        start = C20_START_FRACTION * abs(scenario.material.parameters["C10_Pa"])
        return scenario.with_changes({"material.C20_Pa": start}), {"material.C20_Pa": start}

    def held_out(self, phases, step_times_s):
        return deepest_parts_of_ramps(phases)
