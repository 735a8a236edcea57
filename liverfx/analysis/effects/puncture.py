"""``puncture``: the needle must break the tissue (Gokgol 2012's crack advance at a toughness J), not follow a cut.

The base model it extends is a needle that follows a path already cut (``[fracture] precut_mm`` at least the
insertion depth): the tissue opens around the needle and offers no resistance to being cut, which is how a model
that constrains the needle to a prescribed path behaves. A record of intact tissue differs in a way such a model
cannot absorb: the tissue under the tip is pressed in and stores energy until it ruptures, so the force climbs
to a peak and drops (Okamura 2004's puncture, the "rupture" phase :func:`~liverfx.analysis.residuals.
insertion_phases` finds as a drop larger than the noise). The effect cuts nothing in advance and fits J.

A least-squares step cannot find J from a poor start: before the first rupture the force does not depend on J at
all, and the rupture's time moves past the record's samples in jumps. So the start is physical (Griffith's):

1. the intact tissue's stiffness is fitted to the record's deformation phase alone (the model run to the peak,
   with a toughness too high to cut: J plays no part there);
2. J is the energy the first release would free per unit of crack area at the moment the record ruptures, read
   from that run's release trials (:class:`~liverfx.release.ReleaseController`'s ratio of freed energy to J x
   area, times the J it was run with). Those trials are the one-substep estimates the crack loop screens with
   (within 1 % of the full release path on the axisymmetric demo, 30-40 % high on the plane slit), a start;
3. the model that cuts is run at that J times each of :data:`GRIFFITH_SCAN_FACTORS`, and the J whose force
   record is nearest the measured one is kept: the cost is flat in J between the values at which a rupture
   moves to another output step, so the refit never leaves the interval it starts in.

The joint refit of J and the stiffness starts there.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from liverfx.analysis.effects.base import Context, Effect, Signature, regression_gain
from liverfx.analysis.identify import END_TIME_RTOL
from liverfx.analysis.residuals import MIN_PHASE_POINTS

#: The toughness the intact run of the start uses (J/m^2): far above any liver's (Gokgol's are 50-250), so no
#: node is released and the run's release trials only measure the energy a release would free.
PROBE_TOUGHNESS_J_M2 = 1e9
#: The range a start may take (J/m^2).
TOUGHNESS_RANGE_J_M2 = (1e-3, 1e5)
#: The parameter the effect adds.
TOUGHNESS = "fracture.toughness_J_m2"
#: Griffith's start times these factors, a run of the model that cuts each, the nearest to the record kept.
#: Measured on a benchmark record (J = 2.05 J/m^2 hidden, the coarse needle at 16 steps, the truth's C10): J =
#: 2.05 and 2.2 leave the RMSE at 0.89 times the noise, Griffith's 2.43 at 12.8 and 2.7 at 16.6; the fit from
#: 2.43 ended there.
GRIFFITH_SCAN_FACTORS = (0.7, 0.8, 0.9, 1.0, 1.1, 1.25, 1.4)


def rupture_phase(phases):
    """The record's first rupture (a :class:`~liverfx.analysis.residuals.Phase`), or None."""
    return next((p for p in phases if p.name == "rupture"), None)


class Puncture(Effect):
    name = "puncture"
    description = ("crack advance through intact tissue at a toughness (Gokgol 2012): the force climbs to a "
                   "peak and drops when the tissue ruptures")

    def cannot_extend(self, scenario) -> str | None:
        tool, fracture = scenario.tool, scenario.fracture
        if tool.kind != "needle":
            return f"a puncture is a needle's, not a {tool.kind}'s"
        if fracture is None or not fracture.enabled:
            return ("the needle cuts nothing ([fracture] enabled = false): such a model cannot follow a record "
                    "past its puncture (the tissue passes around the tip); give the base model a cut path "
                    "([fracture] precut_mm at least the insertion depth)")
        depth = max(scenario.loading.value) - scenario.loading.onset_mm
        if fracture.precut_mm < depth:
            return (f"the model already punctures: beyond its pre-cut {fracture.precut_mm:g} mm the needle cuts "
                    f"the tissue at a toughness (the insertion reaches {depth:g} mm)")
        return None

    def cannot_show(self, scenario) -> str | None:
        if scenario.loading.control != "displacement":
            return "a puncture shows as a force drop, under displacement control"
        return None

    def signature(self, context: Context) -> Signature:
        """The residual regressed on a missing drop: the deformation phase's load (the intact tissue's extra
        resistance grows with depth) and a step at the end of the rupture, beside the tare. Only a record with
        a rupture can show it; a significant signature also runs the start (the module docstring)."""
        rupture = rupture_phase(context.phases)
        if rupture is None:
            return Signature(0.0, 0)
        t = context.time_s
        before = t <= rupture.t0_s
        if np.count_nonzero(before) < MIN_PHASE_POINTS:
            return Signature(0.0, 0)
        shape = np.column_stack([np.where(before, context.load, 0.0), (t >= rupture.t1_s).astype(float)])
        gain, _ = regression_gain(context.residual, np.ones((t.size, 1)), shape)
        where = tuple(p for p in context.phases if p.name in ("deformation", "rupture", "penetration"))
        signature = Signature(gain / context.noise ** 2, 2, where)
        if not signature.significant:
            return signature
        try:
            hints, runs = intact_start(context, rupture)
        except Exception:  # the intact model does not reach the peak: the refit starts from the scenario's values
            return signature
        return replace(signature, hints=hints, forward_runs=runs)

    def extend(self, scenario, hints: dict):
        toughness = float(hints.get(TOUGHNESS, scenario.fracture.toughness_J_m2))
        extended = scenario.with_changes({"fracture.precut_mm": 0.0, TOUGHNESS: toughness})
        return extended, {TOUGHNESS: toughness}

    def base_starts(self, hints: dict) -> dict:
        """The intact tissue's stiffness the start fitted: the base fit's stood in for the missing puncture."""
        return {path: value for path, value in hints.items() if path != TOUGHNESS}

    def held_out(self, phases, step_times_s):
        """Everything after the first of the model's output steps past the first rupture: what the tissue does
        once cut, which a fit of the deformation and the drop has to predict. The fit must see that step: the
        fit sees the record at the output steps only, and a drop between two of them shows in none, so a fit
        without the step after it takes any J too high to cut as well as the right one (measured on a benchmark
        record: the validation fit, started at the full fit's J = 2.18 J/m^2, ended at 37,000 and predicted the
        penetration no better than the model that follows a cut path)."""
        rupture = rupture_phase(phases)
        if rupture is None:
            return []
        end = max(p.t1_s for p in phases)
        times = np.asarray(step_times_s, dtype=float)
        # the record's last step may lie a rounding past its phases' end
        after = times[(times >= rupture.t1_s) & (times <= end * (1 + END_TIME_RTOL))]
        if after.size < 2:  # no step left to predict
            return []
        # from halfway to the next step, so the window cannot catch the seen step at a rounding of the times
        return [(float(0.5 * (after[0] + after[1])), float(max(end, after[-1])))]


def intact_start(context: Context, rupture) -> tuple[dict, int]:
    """({parameter path: start} for the context's fitted stiffness parameters and the toughness, forward runs
    spent): the intact model (nothing pre-cut, J = :data:`PROBE_TOUGHNESS_J_M2`) run to the record's peak and
    fitted there, and J from its release trials at the middle of the rupture phase."""
    from liverfx.analysis.data import Record
    from liverfx.analysis.identify import fit
    from liverfx.model import prepare

    scenario, loading = context.scenario, context.scenario.loading
    t_peak, t_rupture = rupture.t0_s, 0.5 * (rupture.t0_s + rupture.t1_s)
    before = context.time_s <= t_peak
    breakpoints = [t for t in loading.time_s if t < t_peak] + [t_peak]
    intact = scenario.with_changes({
        "fracture.precut_mm": 0.0, "fracture.toughness_J_m2": PROBE_TOUGHNESS_J_M2,
        "loading.time_s": breakpoints, "loading.value": [float(loading.value_at(t)) for t in breakpoints],
        "loading.steps": int(np.count_nonzero(before & (context.time_s > 0)))})
    model = prepare(intact, **({} if context.comm is None else {"comm": context.comm}))
    measured = context.measured
    deformation = Record(f"{scenario.source} (the deformation phase)", context.time_s[before],
                         context.load[before], measured[before])
    # J plays no part before the rupture, and must stay the probe's for the trials' ratio to measure it
    stiffness = [path for path in context.parameters if path in model.values and not path.startswith("fracture.")]
    result = fit(model, deformation, stiffness, tare=context.held_tare, differences="forward")
    history = model.evaluate()
    depth, ratio = history.displacement_mm, history.column("trial_release_ratio")
    tried = np.nonzero((ratio > 0) & (np.diff(ratio, prepend=0.0) != 0.0))[0]  # rows of a new trial
    toughness = (float(scenario.fracture.toughness_J_m2) if tried.size == 0 else
                 _freed_per_area(depth[tried], ratio[tried] * PROBE_TOUGHNESS_J_M2,
                                 float(loading.tool_depth_mm_at(t_rupture))))
    starts = {path: result.estimates[path].value for path in stiffness}
    starts[TOUGHNESS], scan_runs = _nearest_toughness(context, starts, float(np.clip(toughness,
                                                                                     *TOUGHNESS_RANGE_J_M2)))
    return starts, result.forward_runs + 1 + scan_runs


def _nearest_toughness(context: Context, stiffness: dict, griffith_J_m2: float) -> tuple[float, int]:
    """(the J of :data:`GRIFFITH_SCAN_FACTORS` x ``griffith_J_m2`` whose run of the model that cuts, at the
    ``stiffness`` start, is nearest the record in least squares with the tare fitted or held; runs spent)."""
    from liverfx.analysis.identify import REFUSED_TRIALS
    from liverfx.model import prepare

    cutting = context.scenario.with_changes({"fracture.precut_mm": 0.0, TOUGHNESS: griffith_J_m2})
    model = prepare(cutting, **({} if context.comm is None else {"comm": context.comm}))
    measured = context.measured
    best, runs = (math.inf, griffith_J_m2), 0
    # near the range's ends several factors clip to one value: each is run once
    for toughness in dict.fromkeys(float(np.clip(f * griffith_J_m2, *TOUGHNESS_RANGE_J_M2))
                                   for f in GRIFFITH_SCAN_FACTORS):
        runs += 1
        try:
            history = model.evaluate({**stiffness, TOUGHNESS: toughness})
        except REFUSED_TRIALS:  # a J at which a step fails is no start
            continue
        gap = measured - np.interp(context.time_s, history.time_s, history.column(model.response))
        gap = gap - (gap.mean() if context.held_tare is None else context.held_tare)
        best = min(best, (float(gap @ gap), toughness))
    return best[1], runs


def _freed_per_area(depth_mm, freed_J_m2, at_depth_mm: float) -> float:
    """The energy a release frees per area at ``at_depth_mm``, from the trials' values: a power of the depth
    through the last two trials (it grows as the tip presses in), the last trial's value with one."""
    if depth_mm.size < 2 or not (depth_mm[-1] > depth_mm[-2] > 0 and freed_J_m2[-1] > freed_J_m2[-2] > 0):
        return float(freed_J_m2[-1])
    power = np.log(freed_J_m2[-1] / freed_J_m2[-2]) / np.log(depth_mm[-1] / depth_mm[-2])
    return float(freed_J_m2[-1] * (at_depth_mm / depth_mm[-1]) ** power)
