"""``shaft_friction``: Okamura 2004's Karnopp friction on the needle shaft, a force per length of shaft in the cut."""

from __future__ import annotations

import numpy as np

from liverfx.analysis.effects.base import Context, Effect, Signature, regression_gain
from liverfx.analysis.residuals import MIN_PHASE_POINTS
from liverfx.scenario import SHAFT_FRICTION_PRESETS

#: The law the effect adds, and the one value it fits: the dynamic friction per length C_p. A record at one
#: insertion speed cannot tell C_p from the viscous term b_p v, so b_p, the stick band and the withdrawal
#: branch keep Okamura's bovine-liver values (Table I).
PRESET = "okamura2004.bovine_liver"
FITTED = "C_p_N_mm"
#: The start when the residual suggests none, and the range of suggestions (N/mm; Okamura's C_p is 0.0106).
C_P_START, C_P_RANGE = 0.005, (1e-5, 1.0)
#: The deepest fraction of each advance with the shaft in the cut that the validation fit does not see: the
#: friction grows with the length of shaft in the cut, so a model without it fitted to the shallower part falls
#: short there.
HELD_OUT_FRACTION = 0.4


class ShaftFriction(Effect):
    name = "shaft_friction"
    description = ("Karnopp friction on the needle shaft (Okamura 2004): while the needle advances, the force grows "
                   "with the length of shaft in the cut (after the puncture, or from the start along a cut path)")

    def cannot_extend(self, scenario) -> str | None:
        from liverfx.drivers.run import cuts_a_shaft_channel

        tool = scenario.tool
        if tool.kind != "needle":
            return f"shaft friction acts on a needle's shaft, not on a {tool.kind}"
        if not cuts_a_shaft_channel(scenario):
            return "the needle cuts no crack ([fracture] enabled = false): no shaft slides in the tissue"
        if tool.shaft_friction is not None:
            return "the model already has shaft friction"
        if tool.friction_coefficient > 0:
            return (f"the model already has Coulomb friction on the shaft (friction_coefficient "
                    f"{tool.friction_coefficient:g}); the Karnopp law replaces it, it does not add to it")
        return None

    def _sliding(self, context: Context) -> tuple[np.ndarray, np.ndarray] | None:
        """(the contact length (mm) at the fit's times where the needle advances with its shaft in the cut, 0
        elsewhere; the needle's speed (mm/s)), or None when the fitted model did not report the length."""
        length = context.columns.get("contact_length_mm")
        if length is None:
            return None
        speed = np.array([context.scenario.loading.rate_at(t) for t in context.time_s])
        return np.where(speed >= SHAFT_FRICTION_PRESETS[PRESET]["half_band_mm_s"], length, 0.0), speed

    def signature(self, context: Context) -> Signature:
        """The residual regressed on the length of shaft in the cut while the needle advances, beside the tare: a
        positive coefficient is a friction per length (N/mm). It acts where the needle slides (penetration)."""
        sliding = self._sliding(context)
        if sliding is None:
            return Signature(0.0, 0)
        length, speed = sliding
        if np.count_nonzero(length) < MIN_PHASE_POINTS:
            return Signature(0.0, 0)
        gain, coefficients = regression_gain(context.residual, np.ones((length.size, 1)), length)
        if not coefficients[1] > 0:
            return Signature(0.0, 1)  # the record is weaker than the model where it slides: not a friction
        b_p = SHAFT_FRICTION_PRESETS[PRESET]["b_p_Ns_mm2"]
        mean_speed = float(np.mean(speed[length > 0]))
        start = float(np.clip(coefficients[1] - b_p * mean_speed, *C_P_RANGE))
        # the phases where it acts at most of the fit's times (a hold's first point ends the ramp before it)
        where = tuple(p for p in context.phases
                      if np.count_nonzero(length[p.contains(context.time_s)] > 0)
                      > 0.5 * np.count_nonzero(p.contains(context.time_s)))
        return Signature(gain / context.noise ** 2, 1, where, {FITTED: start})

    def extend(self, scenario, hints: dict):
        start = float(hints.get(FITTED, C_P_START))
        changes = {"tool.shaft_friction": {"preset": PRESET, FITTED: start}}
        return scenario.with_changes(changes), {f"tool.shaft_friction.{FITTED}": start}

    def held_out(self, phases, step_times_s):
        """The deepest part of each penetration phase; of a record without a rupture (a needle that follows a cut
        path, as in Okamura's second insertion), of each advance, where its shaft slides from the start."""
        ruptured = any(p.name == "rupture" for p in phases)
        sliding = [p for p in phases if p.name == ("penetration" if ruptured else "deformation")]
        return [(p.t1_s - HELD_OUT_FRACTION * (p.t1_s - p.t0_s), p.t1_s) for p in sliding]
