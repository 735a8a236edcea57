"""The model-discrepancy workflow (liverfx.analysis.discrepancy) on records where an effect is hidden.

The records are the coarse smooth punch (Gokgol's animal #1 Mooney-Rivlin cylinder) with the effect, sampled at
96 times, plus a tare and Gaussian noise of 1 % of the peak force; the workflow starts from the model without
the effect and must name that effect and no other.
"""

import json
import subprocess
from dataclasses import replace
import sys
from pathlib import Path

import numpy as np
import pytest

import liverfx
from liverfx.analysis.data import synthetic_record, write_record
from liverfx.analysis.discrepancy import RIVAL_WEIGHT, CannotJoin, Candidate, Step, diagnose, extend_together
from liverfx.analysis.effects import CATALOGUE, Context
from liverfx.analysis.records import noise_dof, noise_std
from liverfx.analysis.residuals import ALPHA, Phase, loading_phases, phase_residual
from liverfx.analysis.effects.fractional import power_law_shape
from liverfx.demos.discrepancy import (CUT_THROUGH, LINEAR_ELASTIC, NO_HIGHER_TERMS, experiment, fractional,
                                       needle_experiment)
from liverfx.scenario import Scenario

DEMOS = Path(__file__).resolve().parents[1] / "demos"


def punch(ramp_s: float, depth_mm: float, **changes) -> Scenario:
    """The demo's coarse smooth punch (640 dofs, 24 steps; 0.6 s an evaluation with both effects): a ramp to
    ``depth_mm`` in ``ramp_s``, held to 8 s."""
    return experiment(ramp_s, depth_mm, **changes)


def synthetic(scenario: Scenario, *, seed: int, noise_fraction: float = 0.01, samples: int = 96):
    """(record, noise in N): the model at ``samples`` times plus a tare of 2 mN and Gaussian noise."""
    return synthetic_record(scenario, noise_fraction=noise_fraction, seed=seed, samples=samples, tare=2e-3)


def stiffened_punch():
    """(base scenario, record, noise in N): the punch at 16 steps without Mooney-Rivlin's higher terms, and a
    record of it with C20 = 2000 Pa hidden (the stand-in effects' tests)."""
    base = punch(6.0, 10.0, **NO_HIGHER_TERMS, **{"loading.steps": 16})
    return (base, *synthetic(base.with_changes({"material.C20_Pa": 2000.0}), seed=5))


# -- phases and residual tests: numbers only ----------------------------------------------------------------------
def test_phases_come_from_the_loading_table():
    scenario = punch(2.0, 5.0).with_changes({"loading.time_s": [0.0, 1.0, 2.0, 4.0, 5.0, 6.0],
                                             "loading.value": [0.0, 2.0, 5.0, 5.0, 1.0, 1.0]})
    assert loading_phases(scenario) == [Phase("ramp", 0.0, 2.0), Phase("hold", 2.0, 4.0),
                                        Phase("unloading", 4.0, 5.0), Phase("hold", 5.0, 6.0)]


#: A needle that cuts nothing: [fracture] off, with the keys that only a crack reads.
UNCUT = {"fracture.enabled": False, **{f"fracture.{key}": None for key in (
    "toughness_J_m2", "increment_mm", "release_substeps", "release_ratio_step", "channel_energy_fraction",
    "precut_mm", "tip_cuts", "model")}}


def test_an_insertion_splits_its_advance_at_the_first_rupture():
    """Deformation up to the peak before the first force drop, rupture down to its bottom, penetration while the
    needle goes on; a force that relaxes in a hold is no rupture, and without a drop the advance is deformation."""
    from liverfx.analysis.data import Record
    from liverfx.analysis.residuals import insertion_phases

    times = np.linspace(0.0, 3.0, 61)
    rising = 0.05 * times ** 2
    peak = 24  # 1.2 s
    force = np.where(times <= times[peak], rising, np.where(times <= 2.0, rising - 0.06,
                                                             rising[40] - 0.06 - 0.01 * (times - 2)))
    table = [Phase("ramp", 0.0, 2.0), Phase("hold", 2.0, 3.0)]
    assert insertion_phases(table, times, force) == [
        Phase("deformation", 0.0, times[peak]), Phase("rupture", times[peak], times[peak + 1]),
        Phase("penetration", times[peak + 1], 2.0), Phase("hold", 2.0, 3.0)]
    relaxing = np.where(times <= 2.0, rising, rising[40] * np.exp(-(times - 2.0)))
    assert insertion_phases(table, times, relaxing) == [Phase("deformation", 0.0, 2.0), Phase("hold", 2.0, 3.0)]
    # a second ramp after the rupture is penetration too
    twice = [Phase("ramp", 0.0, 2.0), Phase("hold", 2.0, 2.5), Phase("ramp", 2.5, 3.0)]
    assert [p.name for p in insertion_phases(twice, times, force)] == ["deformation", "rupture", "penetration",
                                                                       "hold", "penetration"]
    # read from the record for a tool that cuts; a punch keeps its ramp
    needle = Scenario.from_toml(DEMOS / "gokgol_needle_2mm.toml").with_changes(
        {"loading.time_s": [0.0, 2.0, 3.0], "loading.value": [0.0, 6.0, 6.0]})
    record = Record("needle.csv", times, np.interp(times, [0, 2, 3], [0, 6, 6]), force)
    assert loading_phases(needle, record)[1] == Phase("rupture", times[peak], times[peak + 1])
    assert loading_phases(needle.with_changes(UNCUT), record) == table


def test_a_phase_of_noise_passes_and_a_structured_one_fails():
    rng = np.random.default_rng(4)
    times = np.linspace(0.0, 10.0, 40)
    phase = Phase("hold", 0.0, 10.0)
    white = phase_residual(phase, times, rng.normal(0.0, 1.0, times.size), noise=1.0)
    assert not white.systematic and white.rmse == pytest.approx(1.0, rel=0.3)
    # a slow decay from 2 noise levels: few samples alone are outside the noise, together they are not noise
    decaying = phase_residual(phase, times, 2.0 * np.exp(-times / 5.0) + rng.normal(0.0, 1.0, times.size), 1.0)
    assert decaying.systematic
    # too few points to judge: never systematic
    assert not phase_residual(phase, times[:4], np.full(4, 10.0), 1.0).systematic


def test_the_noise_estimate_knows_its_own_scatter_and_the_size_test_allows_for_it():
    """noise_std's variance estimate has noise_dof degrees of freedom (checked by Monte Carlo here), and a right
    model's residual, judged against the noise its own record shows, is flagged by the size test no more often
    than ALPHA says (taken for the true noise, the estimate flags it several times as often), and the phase's
    verdict over its three tests no more often than ALPHA."""
    rng = np.random.default_rng(11)
    variances = np.array([noise_std(rng.normal(0.0, 1.0, 96)) ** 2 for _ in range(4000)])
    measured_dof = 2.0 / (variances.var() / variances.mean() ** 2)
    assert measured_dof == pytest.approx(noise_dof(96), rel=0.15)
    times = np.linspace(0.0, 8.0, 96)
    hold, fitted = Phase("hold", 2.0, 8.0), slice(0, 96, 4)  # the model's 24 output steps
    flagged = {"estimate's dof": 0, "noise taken as known": 0, "phase": 0}
    trials = 1000
    for _ in range(trials):
        record = rng.normal(0.0, 1.0, times.size)
        noise = noise_std(record)
        judged = phase_residual(hold, times[fitted], record[fitted], noise, noise_dof(times.size))
        flagged["estimate's dof"] += judged.size_p < ALPHA
        flagged["phase"] += judged.systematic
        flagged["noise taken as known"] += phase_residual(hold, times[fitted], record[fitted], noise).size_p < ALPHA
    assert flagged["estimate's dof"] / trials <= 1.5 * ALPHA
    assert flagged["noise taken as known"] / trials > 2.0 * ALPHA
    assert flagged["phase"] / trials <= ALPHA


def test_a_relaxation_is_held_out_at_every_second_step_of_the_loading():
    from liverfx.analysis.effects.base import alternate_steps

    steps = np.arange(0.5, 8.5, 0.5)  # a ramp to 2 s, a hold to 6 s, an unloading to 8 s
    phases = [Phase("ramp", 0.0, 2.0), Phase("hold", 2.0, 6.0), Phase("unloading", 6.0, 8.0)]
    windows = CATALOGUE["viscoelastic_relaxation"].held_out(phases, steps)
    centres = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    assert windows == [(t - 0.125, t + 0.125) for t in centres]
    # each window holds its step alone, so the validation fit sees the steps between
    assert [int(np.count_nonzero((steps >= t0) & (steps <= t1))) for t0, t1 in windows] == [1] * len(centres)
    assert alternate_steps(phases, steps, names=("hold",)) == [(t - 0.125, t + 0.125) for t in (3.0, 4.0, 5.0, 6.0)]
    assert alternate_steps([Phase("deformation", 0.0, 8.0)], steps) == []


def _context(times, residual, load, phases):
    return Context(None, tuple(phases), times, load, residual, np.ones_like(times), 0.01)


def test_signatures_tell_a_decay_in_the_hold_from_a_convex_ramp():
    rng = np.random.default_rng(2)
    times = np.linspace(0.25, 8.0, 32)
    load = np.minimum(times / 4.0, 1.0) * 10.0
    phases = [Phase("ramp", 0.0, 4.0), Phase("hold", 4.0, 8.0)]
    noise = rng.normal(0.0, 0.01, times.size)
    ramp = times <= 4.0
    decay = np.where(times < 4.0, 0.0, 0.05 * np.exp(-(times - 4.0) / 1.0))
    u = load / 10.0
    convex = np.where(ramp, 0.2 * (u ** 2 - u), 0.0)  # 5 noise levels below the chord at mid-ramp
    relaxation, stiffening = CATALOGUE["viscoelastic_relaxation"], CATALOGUE["strain_stiffening"]
    on_decay = _context(times, decay + noise, load, phases)
    on_convex = _context(times, convex + noise, load, phases)
    on_noise = _context(times, noise, load, phases)
    assert relaxation.signature(on_decay).score > 10 * relaxation.signature(on_convex).score
    assert relaxation.signature(on_decay).hints["tau_s"] == pytest.approx(1.0, rel=0.5)
    assert stiffening.signature(on_convex).score > 10 * stiffening.signature(on_decay).score
    assert relaxation.signature(on_noise).score < 15 and stiffening.signature(on_noise).score < 10
    # a concave ramp is softening, not stiffening
    assert stiffening.signature(_context(times, -convex + noise, load, phases)).score == 0.0


def test_the_friction_signature_is_the_residual_per_length_of_shaft_in_the_cut():
    """A residual c L while the needle advances (L the model's contact length) is a friction c per mm: the start
    of C_p is c less Okamura's viscous term b_p v; noise, or a record weaker than the model there, shows none."""
    from liverfx.scenario import SHAFT_FRICTION_PRESETS

    needle = Scenario.from_toml(DEMOS / "gokgol_needle_2mm.toml").with_changes(
        {"tool.friction_coefficient": 0.0, "loading.time_s": [0.0, 4.0, 5.0], "loading.value": [0.0, 12.0, 12.0]})
    times = np.linspace(0.125, 5.0, 40)
    length = np.clip(3.0 * (times - 2.0), 0.0, 6.0)  # the cut opens at 2 s; 6 mm of shaft in it at 4 s
    phases = [Phase("deformation", 0.0, 2.0), Phase("rupture", 2.0, 2.1), Phase("penetration", 2.1, 4.0),
              Phase("hold", 4.0, 5.0)]
    noise = np.random.default_rng(6).normal(0.0, 0.001, times.size)
    friction = np.where(times <= 4.0, 0.004 * length, 0.0)  # at rest the stick band carries no force

    def context(residual):
        return Context(needle, tuple(phases), times, needle.loading.value_at(times), residual, np.ones_like(times),
                       0.001, {"contact_length_mm": length})

    effect = CATALOGUE["shaft_friction"]
    shown = effect.signature(context(friction + noise))
    assert shown.score > 1000 and shown.dof == 1
    b_p = SHAFT_FRICTION_PRESETS["okamura2004.bovine_liver"]["b_p_Ns_mm2"]
    assert shown.hints["C_p_N_mm"] == pytest.approx(0.004 - 3.0 * b_p, rel=0.05)
    assert [p.name for p in shown.where] == ["penetration"]
    assert effect.signature(context(noise)).score < 10
    assert effect.signature(context(noise - friction)).score == 0.0
    # a model that reports no contact length (no cut) shows nothing
    assert effect.signature(Context(needle, tuple(phases), times, times, friction, times, 0.001)).dof == 0
    extended, start = effect.extend(needle, shown.hints)
    spec = extended.tool.shaft_friction
    assert start == {"tool.shaft_friction.C_p_N_mm": shown.hints["C_p_N_mm"]}
    assert spec["C_p_N_mm"] == shown.hints["C_p_N_mm"] and spec["b_p_Ns_mm2"] == b_p
    assert effect.held_out(phases, times) == [(pytest.approx(4.0 - 0.4 * 1.9), 4.0)]
    # a record without a rupture (a needle along a cut path): the shaft slides from the start of the advance
    assert effect.held_out([Phase("deformation", 0.0, 4.0), Phase("hold", 4.0, 5.0)], times) == [(pytest.approx(2.4),
                                                                                            4.0)]
    # a rupture at the end of the advance leaves no penetration: before it no shaft is in a cut
    assert effect.held_out([Phase("deformation", 0.0, 3.9), Phase("rupture", 3.9, 4.0), Phase("hold", 4.0, 5.0)],
                           times) == []


def test_the_puncture_signature_is_a_missing_drop_and_needs_a_rupture_in_the_record(monkeypatch):
    """A residual that grows with depth up to the record's rupture and steps after it scores far above chance
    (numbers only: the start's model runs are the end-to-end test's); noise, or a record without a rupture,
    does not."""
    import liverfx.analysis.effects.puncture as puncture

    monkeypatch.setattr(puncture, "intact_start", lambda context, rupture: ({"started": 1}, 5))
    effect = puncture.Puncture()
    times = np.linspace(0.0, 2.0, 41)
    load = np.minimum(4.0 * times, 6.0)
    phases = (Phase("deformation", 0.0, 1.1), Phase("rupture", 1.1, 1.15), Phase("penetration", 1.15, 1.5),
              Phase("hold", 1.5, 2.0))
    noise = 1e-3
    rng = np.random.default_rng(2)
    missing = np.where(times <= 1.1, 0.01 * load, 0.002) + rng.normal(0.0, noise, times.size)
    context = Context(None, phases, times, load, missing, np.zeros_like(times), noise)
    signature = effect.signature(context)
    assert signature.dof == 2 and signature.score > 1000
    assert signature.hints == {"started": 1} and signature.forward_runs == 5
    assert [p.name for p in signature.where] == ["deformation", "rupture", "penetration"]
    quiet = effect.signature(replace(context, residual=rng.normal(0.0, noise, times.size)))
    assert quiet.score < 20 and quiet.hints == {} and quiet.forward_runs == 0
    unbroken = (Phase("deformation", 0.0, 1.5), Phase("hold", 1.5, 2.0))
    assert effect.signature(replace(context, phases=unbroken)).dof == 0
    # a start that fails leaves the signature without hints: the refit starts from the scenario's values
    def failing(context, rupture):
        raise RuntimeError("the tissue passed around the tool")

    monkeypatch.setattr(puncture, "intact_start", failing)
    fallback = effect.signature(context)
    assert fallback.significant and fallback.hints == {} and fallback.forward_runs == 0
    # its held-out data: everything after the first output step past the rupture, which the fit must see (as a
    # benchmark record: steps of 0.125 s, a drop inside one of them)
    steps = 0.125 * np.arange(1, 17)
    between = (Phase("deformation", 0.0, 1.0234), Phase("rupture", 1.0234, 1.0313),
               Phase("penetration", 1.0313, 1.5), Phase("hold", 1.5, 2.0))
    assert effect.held_out(between, steps) == [(1.1875, 2.0)] and effect.held_out(unbroken, steps) == []
    late = (Phase("deformation", 0.0, 1.8), Phase("rupture", 1.8, 1.81), Phase("penetration", 1.81, 2.0))
    assert effect.held_out(late, steps) == [(1.9375, 2.0)]
    last = (Phase("deformation", 0.0, 1.93), Phase("rupture", 1.93, 1.94), Phase("penetration", 1.94, 2.0))
    assert effect.held_out(last, steps) == []  # the step past the drop is the last: nothing left to predict


def test_the_toughness_start_is_the_scanned_value_nearest_the_record(monkeypatch):
    """The force is flat in J between the values at which a rupture moves to another output step (here every
    0.25 J/m^2): from Griffith's 2.43 the scan finds the step interval of the record's J = 2.05, skips a J the
    model refuses, and reports its runs."""
    from types import SimpleNamespace

    import liverfx.model
    from liverfx.analysis.effects import puncture
    from liverfx.scenario import ScenarioError

    times = np.linspace(0.125, 2.0, 16)

    def force(toughness):
        rupture = int(toughness / 0.25)  # the output step at which the tissue ruptures
        return np.where(np.arange(times.size) < rupture, 0.01 * times, 0.002)

    class StandIn:
        response = "force_N"

        def evaluate(self, values):
            toughness = values[puncture.TOUGHNESS]
            if toughness < 1.8:
                raise ScenarioError("stand-in: a step fails below 1.8 J/m^2")
            assert values["material.C10_Pa"] == 400.0
            return SimpleNamespace(time_s=times, column=lambda name: force(toughness))

    monkeypatch.setattr(liverfx.model, "prepare", lambda scenario, **kw: StandIn())
    scenario = punch(2.0, 5.0)  # only its with_changes is used
    monkeypatch.setattr(type(scenario), "with_changes", lambda self, changes: self)
    measured = force(2.05) + 0.003  # a tare of 3 mN
    for held_tare in (None, 0.003):
        context = Context(scenario, (), times, times, measured - force(2.43), force(2.43), 1e-4,
                          held_tare=held_tare)
        toughness, runs = puncture._nearest_toughness(context, {"material.C10_Pa": 400.0}, 2.43)
        assert int(toughness / 0.25) == int(2.05 / 0.25) and toughness == pytest.approx(0.9 * 2.43)
        assert runs == len(puncture.GRIFFITH_SCAN_FACTORS)
    # at the range's end the factors above 1 clip to one value, run once
    high = puncture.TOUGHNESS_RANGE_J_M2[1] / 1.05
    _, runs = puncture._nearest_toughness(context, {"material.C10_Pa": 400.0}, high)
    assert runs == sum(f * high < puncture.TOUGHNESS_RANGE_J_M2[1] for f in puncture.GRIFFITH_SCAN_FACTORS) + 1


def test_a_rival_that_paid_nearly_as_well_is_reported_beside_the_named_effect():
    from types import SimpleNamespace

    def candidate(name, weight, bic, failed=()):
        return Candidate((name,), 1.0, (), SimpleNamespace(bic=bic), failed=list(failed), weight=weight)

    named = candidate("fractional_creep", 0.56, -0.7)
    close = candidate("viscoelastic_relaxation", 0.43, -0.2)
    far = candidate("strain_stiffening", 0.5 * RIVAL_WEIGHT, 5.0)
    failed = candidate("shaft_friction", 0.3, 0.0, failed=["its held-out RMSE falls by less than 30 %"])
    step = Step(("fractional_creep",), (), None, None, [], [], [named, close, far, failed], [])
    assert step.weight == 0.56
    assert step.rivals == [close]


def test_a_pair_is_named_only_when_it_beats_each_of_its_members_alone():
    """Measured on a benchmark record of a hidden puncture: puncture alone reached BIC -22.4 (its held-out data
    failed), puncture + shaft_friction 26.3 with the friction coefficient at 0; the pair paid its other counts and
    was named. Each effect must pay for its parameters in the other's company."""
    from types import SimpleNamespace

    from liverfx.analysis.discrepancy import _judge_against_members

    def candidate(effects, bic):
        return Candidate(effects, 1.0, (), None if bic is None else SimpleNamespace(bic=bic))

    puncture, friction = candidate(("puncture",), -22.4), candidate(("shaft_friction",), 69.3)
    pair = candidate(("puncture", "shaft_friction"), 26.3)
    assert _judge_against_members(pair, [puncture, friction]) and not pair.pays and len(pair.failed) == 1
    assert pair.failed[0].startswith("shaft_friction adds nothing puncture alone does not: BIC 26.3 together "
                                     "against -22.4 for puncture alone")
    # interacting effects: each alone far above the pair; a member whose fit failed sets no bar
    for members in ([candidate(("a",), 0.0), candidate(("b",), -5.0)], [candidate(("a",), None),
                                                                         candidate(("b",), -5.0)]):
        pair = candidate(("a", "b"), -15.1)
        assert not _judge_against_members(pair, members) and pair.pays, pair.failed
    pair = candidate(("a", "b"), -14.9)
    assert _judge_against_members(pair, [candidate(("a",), 0.0), candidate(("b",), -5.0)])
    assert pair.failed == ["a adds nothing b alone does not: BIC -14.9 together against -5.0 for b alone, not more "
                           "than 10 below (held-out data not tried)"]


@pytest.mark.parametrize("control", ["displacement", "force"])
def test_fractional_creep_starts_at_the_modulus_that_matches_the_elastic_fit_at_the_ramps_end(control):
    """D^q of a ramp of duration T is its value times T^-q / Gamma(2 - q): the force is E0 D^k of the displacement,
    under force control the displacement D^-k of the force over E0."""
    import math

    from liverfx.analysis.effects.fractional import FractionalCreep

    base = kobayashi_slab_creep() if control == "force" else punch(2.0, 5.0, **LINEAR_ELASTIC)
    T, k, E = 2.0, 0.2, base.material.parameters["E_Pa"]
    extended, start = FractionalCreep().extend(base, {"k": k})
    expected = E * T ** k * (math.gamma(2.0 - k) if control == "displacement" else 1.0 / math.gamma(2.0 + k))
    assert start["material.E0_Pa"] == pytest.approx(expected, rel=1e-12)
    assert extended.material.model == "kobayashi_fractional" and extended.material.parameters["k"] == k


def test_effects_that_cannot_be_added_together_are_refused_with_the_reason():
    from liverfx.analysis.effects import Signature

    fractional, relaxation = CATALOGUE["fractional_creep"], CATALOGUE["viscoelastic_relaxation"]
    base = punch(2.0, 5.0, **LINEAR_ELASTIC)
    hints = Signature(1.0, 1, (), {"k": 0.2})
    with pytest.raises(CannotJoin, match="viscoelastic_relaxation cannot join the others: a Prony series wraps "
                                         "the elastic laws, not model = 'kobayashi_fractional'"):
        extend_together(base, [(hints, fractional), (Signature(1.0, 1), relaxation)], ["material.E_Pa"])
    with pytest.raises(CannotJoin, match="fractional_creep cannot join the others: the model already relaxes"):
        extend_together(base, [(Signature(1.0, 1), relaxation), (hints, fractional)], ["material.E_Pa"])
    extended, added, carried = extend_together(base, [(hints, fractional)], ["material.E_Pa"])
    assert carried == {"material.E_Pa": "material.E0_Pa"} and set(added) == {"material.E0_Pa", "material.k"}


def test_effects_say_which_models_they_cannot_extend():
    relaxation, stiffening = CATALOGUE["viscoelastic_relaxation"], CATALOGUE["strain_stiffening"]
    viscous = punch(2.0, 5.0, **{"material.viscous": None, "material.prony.alpha": [0.3],
                                 "material.prony.tau_s": [1.0]})
    assert "already relaxes" in relaxation.cannot_extend(viscous)
    ramp_only = punch(2.0, 5.0).with_changes({"loading.time_s": [0.0, 1.0], "loading.value": [0.0, 5.0]})
    assert "holds nowhere" in relaxation.cannot_show(ramp_only) and relaxation.cannot_extend(ramp_only) is None
    assert relaxation.cannot_show(punch(2.0, 5.0)) is None
    assert "already has second-order terms" in stiffening.cannot_extend(punch(2.0, 5.0))
    assert stiffening.cannot_extend(punch(2.0, 5.0, **NO_HIGHER_TERMS)) is None
    assert relaxation.cannot_extend(punch(2.0, 5.0)) is None
    friction = CATALOGUE["shaft_friction"]
    assert "not on a smooth_punch" in friction.cannot_extend(punch(2.0, 5.0))
    needle = Scenario.from_toml(DEMOS / "gokgol_needle_2mm.toml")
    assert "already has Coulomb friction on the shaft (friction_coefficient 0.8)" in friction.cannot_extend(needle)
    sliding = needle.with_changes({"tool.friction_coefficient": 0.0})
    assert friction.cannot_extend(sliding) is None
    assert "cuts no crack" in friction.cannot_extend(sliding.with_changes(UNCUT))
    assert "already has shaft friction" in friction.cannot_extend(sliding.with_changes(
        {"tool.shaft_friction": {"preset": "okamura2004.bovine_liver"}}))
    puncture = CATALOGUE["puncture"]
    assert "not a smooth_punch's" in puncture.cannot_extend(punch(2.0, 5.0))
    assert "cuts nothing" in puncture.cannot_extend(needle.with_changes(UNCUT))
    assert "already punctures: beyond its pre-cut 5 mm" in puncture.cannot_extend(
        needle.with_changes({"fracture.precut_mm": 5.0}))
    assert puncture.cannot_extend(needle.with_changes({"fracture.precut_mm": 40.0})) is None
    creep = CATALOGUE["fractional_creep"]
    assert "not model = 'mooney_rivlin_5'" in creep.cannot_extend(punch(2.0, 5.0))
    assert creep.cannot_extend(punch(2.0, 5.0, **LINEAR_ELASTIC)) is None
    assert "already relaxes" in creep.cannot_extend(punch(2.0, 5.0, **LINEAR_ELASTIC).with_changes(
        {"material.prony.alpha": [0.3], "material.prony.tau_s": [1.0]}))


def test_the_fractional_signature_is_the_fe_response_of_kobayashis_law():
    """Kobayashi's law without stiffening is linear viscoelastic with one kernel, so the punch's force is the
    elastic force per mm times D^k of the depth history (the correspondence principle): exactly so for the FE
    model too, since the L1 scheme is exact for strains linear between steps. The signature's shape is that."""
    elastic = punch(2.0, 5.0, **LINEAR_ELASTIC)
    stiffness_N_mm = liverfx.prepare(elastic).evaluate().force_N[-1] / 5.0
    loading = elastic.loading
    for order, history in ((0.1, "full"), (0.3, "full"), (0.3, "fast")):
        law = fractional(order)
        law["material"]["options"] = {"history": history}
        h = liverfx.prepare(elastic.with_changes(law)).evaluate()
        shape = stiffness_N_mm * power_law_shape(h.time_s, loading.time_s, loading.value, order)
        tolerance = 1e-12 if history == "full" else 1e-7  # "fast": the sum of exponentials' tolerance
        assert np.max(np.abs(h.force_N - shape)) < tolerance * np.max(shape), (order, history)
    # a negative order is the Riemann-Liouville integral (the creep shape under force control)
    from liverfx.materials.fractional_history import fractional_integral_piecewise_linear

    times = np.array([0.0, 0.5, 1.0, 2.0, 3.5, 8.0])
    assert power_law_shape(times, [0, 2, 8], [0, 5, 5], -0.3) == pytest.approx(
        fractional_integral_piecewise_linear(times, np.interp(times, [0, 2, 8], [0, 5, 5]), 0.3), rel=1e-12)


# -- the workflow on hidden effects -------------------------------------------------------------------------------
@pytest.mark.serial  # about a minute and a half; the workflow on 2 ranks is the negative control's
@pytest.mark.slow
def test_hidden_relaxation_is_named_alone_and_closes_the_gap_in_the_demo(tmp_path):
    """The demo (python -m liverfx.demos.discrepancy) is this case: a Prony arm alpha = 0.3, tau = 1.5 s hidden
    in the punch's ramp (5 mm in 2 s) and hold (to 8 s), 1 % noise, diagnosed from the elastic model."""
    from liverfx.demos.discrepancy import HIDDEN_ARM, SCENARIO, run

    assert Scenario.from_toml(SCENARIO).to_dict()["loading"] == punch(2.0, 5.0).to_dict()["loading"]
    diagnosis = run(tmp_path)
    _, noise = synthetic(Scenario.from_toml(SCENARIO).with_changes(HIDDEN_ARM), seed=3, samples=8)
    assert diagnosis.missing_effects == ["viscoelastic_relaxation"], diagnosis.story()
    assert "hold" in [s.phase.name for s in diagnosis.base_phases if s.systematic]
    assert diagnosis.final_fit.rmse < 1.5 * noise
    assert not any(s.systematic for s in diagnosis.final_phases)
    step = diagnosis.steps[0]
    assert step.after.bic < step.before.bic - 10 and step.weight > 0.95
    # tau fitted 1.30 +- 0.135 s (truth 1.5): the model's 1/3 s steps integrate the arm less exactly than the record's
    tau = step.after.estimates["material.prony.tau_s[0]"]
    assert abs(tau.value - 1.5) < 3 * tau.stderr + 0.3, step.after.report()
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["missing_effects"] == ["viscoelastic_relaxation"]
    assert report["steps"][0]["rmse_after_N"] < report["steps"][0]["rmse_before_N"] / 3
    assert {"phase", "t0_s", "t1_s"} <= set(report["steps"][0]["where"][0])
    assert (tmp_path / "report.png").stat().st_size > 10_000
    assert "viscoelastic_relaxation" in (tmp_path / "report.md").read_text()
    assert (tmp_path / "record.csv").read_text().startswith("time_s,displacement_mm,force_N")


@pytest.mark.serial
def test_hidden_fractional_creep_is_named_alone_and_closes_the_gap():
    """Kobayashi's power-law relaxation (k = 0.2) hidden in a linear elastic punch: a Prony arm pays too (its
    BIC falls by more than 10) but less, so fractional creep is named, and nothing after it."""
    base = punch(2.0, 5.0, **LINEAR_ELASTIC)
    record, noise = synthetic(base.with_changes(fractional(0.2)), seed=5)
    diagnosis = diagnose(base, record)
    assert diagnosis.missing_effects == ["fractional_creep"], diagnosis.story()
    assert diagnosis.final_fit.rmse < 1.5 * noise
    assert not any(s.systematic for s in diagnosis.final_phases)
    k = diagnosis.final_fit.estimates["material.k"]
    assert abs(k.value - 0.2) < 3 * k.stderr + 0.01, diagnosis.final_fit.report()
    assert diagnosis.final_fit.estimates["material.E0_Pa"].value == pytest.approx(2400.0, rel=0.05)


#: The shipped smooth punch's own mesh (4,610 dofs against the coarse 640): a record made on it is not the
#: workflow's forward model.
SHIPPED_MESH = {"geometry.mesh_size_mm": 2.0, "geometry.refine_size_mm": 1.0}


@pytest.mark.serial
@pytest.mark.slow
def test_hidden_stiffening_in_a_record_from_another_mesh_is_named_alone_and_closes_the_gap():
    """The record is computed on the shipped mesh, the workflow runs on the coarse one. Their difference is a
    stiffness scale (absorbed by C10) plus a remainder shown here to be far below the noise."""
    truth = punch(6.0, 10.0, **{**NO_HIGHER_TERMS, "material.C20_Pa": 2000.0})
    record, noise = synthetic(truth.with_changes(SHIPPED_MESH), seed=5)
    fine, coarse = (liverfx.prepare(truth.with_changes({**mesh, "loading.steps": 96})).evaluate().force_N
                    for mesh in (SHIPPED_MESH, {}))
    scale = float(coarse @ fine / (coarse @ coarse))  # the coarse mesh is stiffer
    assert abs(scale - 1.0) < 0.02
    discretisation = fine - scale * coarse
    assert np.abs(discretisation).max() < 0.3 * noise, (np.abs(discretisation).max(), noise)
    diagnosis = diagnose(punch(6.0, 10.0, **NO_HIGHER_TERMS), record)
    assert diagnosis.missing_effects == ["strain_stiffening"], diagnosis.story()
    assert diagnosis.final_fit.rmse < 1.5 * noise
    c20 = diagnosis.final_fit.estimates["material.C20_Pa"]
    assert abs(c20.value - 2000.0) < 3 * c20.stderr + 200.0, diagnosis.final_fit.report()


@pytest.mark.serial
@pytest.mark.slow
def test_relaxation_and_stiffening_hidden_together_are_both_named(monkeypatch):
    """Neither alone pays here (a Prony arm bends the ramp too, and stiffening cannot relax the hold), so the
    pair is refitted together, judged against each of its effects alone, and named as one step."""
    from liverfx.analysis import discrepancy

    judged, real = [], discrepancy._judge_against_members
    monkeypatch.setattr(discrepancy, "_judge_against_members",
                        lambda pair, members: judged.append((pair, members)) or real(pair, members))
    # 16 steps (8 in each phase) instead of 24: this diagnosis refits three candidates, the suite's costliest
    coarse = {"loading.steps": 16}
    truth = punch(4.0, 10.0, **{**NO_HIGHER_TERMS, "material.C20_Pa": 2000.0, "material.viscous": None,
                                "material.prony.alpha": [0.3], "material.prony.tau_s": [1.5]})
    record, noise = synthetic(truth, seed=9)
    diagnosis = diagnose(punch(4.0, 10.0, **NO_HIGHER_TERMS, **coarse), record)
    assert sorted(diagnosis.missing_effects) == ["strain_stiffening", "viscoelastic_relaxation"], diagnosis.story()
    assert diagnosis.final_fit.rmse < 1.5 * noise
    assert not any(s.systematic for s in diagnosis.final_phases)
    step = diagnosis.steps[-1]
    assert len(step.effects) == 2 and step.weight > 0.95
    singles = [c for c in step.candidates if len(c.effects) == 1]
    assert len(singles) == 2 and not any(c.pays for c in singles)
    named = next(c for c in step.candidates if c.effects == step.effects)
    (members,) = [members for pair, members in judged if pair is named]
    assert sorted(m.effects for m in members) == sorted(c.effects for c in singles)
    assert all(m.fit.bic - named.fit.bic > discrepancy.BIC_GAIN for m in members)


def kobayashi_slab_creep(**changes) -> Scenario:
    """Kobayashi's in vitro slab under force control (the load spread over the probe's footprint), coarse (3,128
    dofs, 0.3 s an evaluation), its ramp shortened to 2 s to 0.045 N and held to 8 s, with a linear elastic tissue
    of his E0 and nu (3.7 mm at the probe)."""
    return Scenario.from_toml(DEMOS / "kobayashi_in_vitro_creep.toml").with_changes({
        "geometry.mesh_size_mm": 10.0, "geometry.refine_size_mm": 4.0, "loading.steps": 24,
        "loading.time_s": [0.0, 2.0, 8.0], "loading.value": [0.0, 0.045, 0.045],
        "material": {"model": "linear_elastic", "E_Pa": 2600.0, "poisson": 0.49}, **changes})


@pytest.mark.serial
@pytest.mark.slow
def test_hidden_relaxation_under_force_control_is_named_from_the_displacement():
    """A force-controlled record: the response is the probe's displacement, the residual and noise in mm, the
    tare a displacement offset, and the arm shows as creep in the hold."""
    base = kobayashi_slab_creep()
    truth = {"material.prony.alpha": [0.3], "material.prony.tau_s": [1.5]}
    record, noise = synthetic_record(base.with_changes(truth), noise_fraction=0.01, seed=5, samples=96,
                                     tare=0.01)
    diagnosis = diagnose(base, record)
    assert diagnosis.response == "displacement_mm" and diagnosis.unit == "mm"
    assert diagnosis.missing_effects == ["viscoelastic_relaxation"], diagnosis.story()
    assert diagnosis.steps[0].weight > 0.99, diagnosis.story()
    assert diagnosis.final_fit.rmse < 1.5 * noise
    assert not any(s.systematic for s in diagnosis.final_phases)
    alpha = diagnosis.final_fit.estimates["material.prony.alpha[0]"]
    assert abs(alpha.value - 0.3) < 3 * alpha.stderr, diagnosis.final_fit.report()
    assert "tare_mm" in diagnosis.final_fit.estimates


@pytest.mark.serial
@pytest.mark.slow
def test_a_refit_that_takes_no_step_is_repeated_from_the_scenarios_values(monkeypatch):
    """An insertion's base fit can end where a release decision changes, and the candidate's refit from there then
    takes no step (Fit.stuck): the workflow refits it from the scenario's own values and keeps the better. Here
    the first refit is declared stuck; the second starts from the scenario's C10 with the effect's own start."""
    from liverfx.analysis import discrepancy

    real, starts = discrepancy._Fitter.fit, []

    def fit(self, model, paths, start, exclude_s=None):
        result = real(self, model, paths, start, exclude_s)
        starts.append((dict(start), tuple(exclude_s or ())))
        if "material.C20_Pa" in paths and len(starts) == 2:
            result.stuck = True
        return result

    monkeypatch.setattr(discrepancy._Fitter, "fit", fit)
    base, record, noise = stiffened_punch()
    diagnosis = diagnose(base, record)
    (given, _), (first, _), (again, _) = starts[:3]
    assert set(first) == {"material.C10_Pa", "material.C20_Pa"}
    assert first["material.C10_Pa"] != given["material.C10_Pa"]  # the base fit moved it
    assert again == {"material.C10_Pa": given["material.C10_Pa"], "material.C20_Pa": first["material.C20_Pa"]}
    assert diagnosis.missing_effects == ["strain_stiffening"], diagnosis.story()
    assert diagnosis.final_fit.rmse < 1.5 * noise


@pytest.mark.serial
@pytest.mark.slow
def test_an_effect_with_nothing_to_hold_out_is_not_named_and_says_why(monkeypatch):
    """A candidate whose held-out windows are empty here (a needle effect on a record without its phase) fails
    that count with the reason, and no validation fit is spent on it."""
    from liverfx.analysis import discrepancy
    from liverfx.analysis.effects.stiffening import StrainStiffening

    class NowhereToHoldOut(StrainStiffening):
        def held_out(self, phases, step_times_s):
            return []

    fits = []
    real = discrepancy._Fitter.fit
    monkeypatch.setattr(discrepancy._Fitter, "fit", lambda self, *a, **k: fits.append(a) or real(self, *a, **k))
    base, record, _ = stiffened_punch()
    diagnosis = diagnose(base, record, catalogue={"strain_stiffening": NowhereToHoldOut()})
    assert diagnosis.missing_effects == [], diagnosis.story()
    (candidate,) = diagnosis.rejected
    assert candidate.failed == ["strain_stiffening has no held-out data here: no record has a part where it "
                                "acts that its fit can do without"], candidate.failed
    assert candidate.fit is not None and len(fits) == 2  # the base fit and the candidate's, no validation fit


@pytest.mark.serial
@pytest.mark.slow
def test_a_validation_fit_that_cannot_be_made_is_a_reason_not_to_name_not_the_end_of_the_diagnosis():
    """Held-out windows that leave the validation fit one output step (of 16): the candidate fails that count
    with the fit's own reason, and the diagnosis goes on to its end."""
    from liverfx.analysis.effects.stiffening import StrainStiffening

    class AlmostAllHeldOut(StrainStiffening):
        def held_out(self, phases, step_times_s):
            return [(0.0, 7.9)]

    base, record, _ = stiffened_punch()
    diagnosis = diagnose(base, record, catalogue={"strain_stiffening": AlmostAllHeldOut()})
    assert diagnosis.missing_effects == [], diagnosis.story()
    (candidate,) = diagnosis.rejected
    assert candidate.failed == ["strain_stiffening's validation fit failed: DataError: synthetic-5.csv and "
                                f"{base.source}: fewer than two of the model's output steps are left outside the "
                                "excluded windows [(0.0, 7.9)]"], candidate.failed


def test_the_inclusion_signature_is_the_spread_of_the_records_moduli():
    """Records that want different moduli (one residual along its fitted curve, the other against it) score; a
    residual that one modulus for all removes, or a single record, does not."""
    times = np.linspace(0.0, 6.0, 40)
    fitted = 0.01 * times ** 1.5
    rng = np.random.default_rng(1)
    scenario = punch(6.0, 10.0)
    phases = (Phase("ramp", 0.0, 6.0),)
    effect = CATALOGUE["soft_inclusion"]

    def contexts(scale_a, scale_b):
        return [Context(scenario, phases, times, times, scale * fitted + 1e-3 * rng.standard_normal(times.size),
                        fitted, 1e-3) for scale in (scale_a, scale_b)]

    spread = effect.joint_signature(contexts(0.1, -0.1))
    assert spread.dof == 1 and spread.score > 100
    assert spread.hints == {"y_mm": 40.0 - 10.0, "radius_mm": 5.0}  # the widest tool's radius below the top
    assert effect.joint_signature(contexts(0.1, 0.1)).score < 10  # one modulus for all: no inclusion
    assert effect.joint_signature(contexts(0.1, -0.1)[:1]).dof == 0
    assert effect.cannot_extend(scenario) is None
    assert "already has a soft inclusion" in effect.cannot_extend(scenario.with_changes(
        {"material.soft_inclusion": {"y_mm": 30.0, "radius_mm": 5.0, "stiffness_ratio": 0.5}}))


def two_widths(truth_changes: dict, seed: int = 3):
    """(the pairs (scenario, record) of the coarse punch at 3 and 10 mm radius, ramped to 10 mm in 6 s and held
    to 8 s, from the elastic base model; the records' noises), the records made with ``truth_changes``."""
    pairs, noises = [], []
    for index, radius in enumerate((3.0, 10.0)):
        base = punch(6.0, 10.0, **NO_HIGHER_TERMS, **{"tool.radius_mm": radius})
        record, noise = synthetic(base.with_changes(truth_changes), seed=seed + index)
        pairs.append((base, record))
        noises.append(noise)
    return pairs, noises


@pytest.mark.serial
@pytest.mark.slow
def test_a_hidden_soft_region_is_named_from_two_punch_widths_and_closes_the_gap(tmp_path):
    """A region at a third of the tissue's stiffness (radius 8 mm, centre 10 mm under the top) in both records:
    the joint fit of one C10 cannot serve the narrow and the wide punch, the inclusion with a vessel's stiffness
    (position and size fitted) can, and each record's residual ends at its noise (measured: 59 s, 90 runs)."""
    pairs, noises = two_widths({"material.soft_inclusion": {"y_mm": 30.0, "radius_mm": 8.0,
                                                            "stiffness_ratio": 0.3}})
    diagnosis = diagnose(pairs)
    assert diagnosis.missing_effects == ["soft_inclusion"], diagnosis.story()
    assert diagnosis.steps[0].weight > 0.99
    for band, noise in zip(diagnosis.final_fit.records, noises):
        assert band.rmse < 1.5 * noise
    assert not any(s.systematic for s in diagnosis.final_phases)
    assert {p.record for p in diagnosis.phases} == {0, 1}
    assert diagnosis.phases[0].label == "ramp (record 1)"
    depth = diagnosis.final_fit.estimates["material.soft_inclusion.y_mm"]
    assert 25.0 < depth.value < 38.0 and depth.stderr < 2.0, diagnosis.final_fit.report()
    diagnosis.write(tmp_path)  # every record in the report, one column each in the picture
    report = json.loads((tmp_path / "report.json").read_text())
    assert [r["record"] for r in report["records"]] == [record.source for _, record in pairs]
    assert {p["record"] for p in report["phases"]} == {0, 1} and report["missing_effects"] == ["soft_inclusion"]
    assert "ramp (record 2)" in (tmp_path / "report.md").read_text()
    assert (tmp_path / "report.png").stat().st_size > 0


@pytest.mark.serial
@pytest.mark.slow
def test_two_punch_widths_of_the_base_model_name_nothing():
    pairs, noises = two_widths({}, seed=11)
    diagnosis = diagnose(pairs)
    assert diagnosis.missing_effects == [], diagnosis.story()
    assert diagnosis.noises == pytest.approx(noises, rel=0.3)




@pytest.mark.serial  # about 8 minutes (118 forward runs); the workflow on 2 ranks is the negative control's
@pytest.mark.slow
def test_a_hidden_puncture_is_named_alone_from_a_needle_that_follows_a_cut_path():
    truth = needle_experiment(**{"material.C10_Pa": 350.0})
    record, noise = synthetic(truth, seed=3, samples=16)
    # the base model's own values are not the truth's: the refit from them is a second start, not the answer
    base = truth.with_changes({**CUT_THROUGH, "fracture.toughness_J_m2": 10.0, "material.C10_Pa": 417.31})
    diagnosis = diagnose(base, record)
    assert diagnosis.missing_effects == ["puncture"], diagnosis.story()
    assert [p.name for p in diagnosis.phases][:3] == ["deformation", "rupture", "penetration"]
    assert diagnosis.final_fit.rmse < 1.5 * noise
    assert diagnosis.final_fit.value("fracture.toughness_J_m2") == pytest.approx(3.0, rel=0.2)
    assert diagnosis.final_fit.value("material.C10_Pa") == pytest.approx(350.0, rel=0.15)


@pytest.mark.serial  # the friction model on 2 ranks is test_shaft_friction's
@pytest.mark.slow
def test_hidden_shaft_friction_is_named_alone_from_a_needle_reinserted_along_its_cut_path():
    """Okamura's second insertion: along a path already cut, the force is the tissue's stiffness and the friction
    on the shaft."""
    record, noise = synthetic(needle_experiment(**CUT_THROUGH, **{
        "material.C10_Pa": 350.0, "tool.shaft_friction": {"preset": "okamura2004.bovine_liver", "C_p_N_mm": 0.003}}), seed=3, samples=16)
    diagnosis = diagnose(needle_experiment(**CUT_THROUGH, **{"material.C10_Pa": 417.31}), record)
    assert diagnosis.missing_effects == ["shaft_friction"], diagnosis.story()
    assert "rupture" not in [p.name for p in diagnosis.phases]
    assert diagnosis.final_fit.rmse < 1.5 * noise
    assert diagnosis.final_fit.value("tool.shaft_friction.C_p_N_mm") == pytest.approx(0.003, rel=0.1)
    assert diagnosis.final_fit.value("material.C10_Pa") == pytest.approx(350.0, rel=0.15)


@pytest.mark.slow
def test_a_needle_record_of_the_cut_path_model_names_nothing():
    base = needle_experiment(**CUT_THROUGH)
    record, noise = synthetic(base, seed=5, samples=16)
    diagnosis = diagnose(base, record)
    assert diagnosis.missing_effects == [], diagnosis.story()
    assert "rupture" not in [p.name for p in diagnosis.phases]


def test_a_record_of_the_base_model_names_nothing():
    scenario = punch(6.0, 10.0, **NO_HIGHER_TERMS)
    record, noise = synthetic(scenario, seed=7)
    diagnosis = diagnose(scenario, record)
    assert diagnosis.missing_effects == [], diagnosis.story()
    assert diagnosis.warnings == []
    assert diagnosis.final_fit.rmse < 1.5 * noise
    assert diagnosis.noise == pytest.approx(noise, rel=0.3)  # estimated from the record alone


def test_a_phase_too_short_to_judge_at_the_models_output_steps_is_warned_of():
    """8 output steps over a 6 s ramp and a 2 s hold leave the hold 3 of them: its tests need 5, so a relaxation
    there could not be found, and the diagnosis says so."""
    scenario = punch(6.0, 10.0, **NO_HIGHER_TERMS, **{"loading.steps": 8})
    record, _ = synthetic(scenario, seed=7)
    diagnosis = diagnose(scenario, record)
    assert len(diagnosis.warnings) == 1, diagnosis.warnings
    assert diagnosis.warnings[0].startswith("the hold phase (6-8 s) holds 3 of the model's output steps, fewer "
                                            "than the 5 its tests need"), diagnosis.warnings
    assert f"warning: {diagnosis.warnings[0]}" in diagnosis.story()
    assert diagnosis.as_dict()["warnings"] == diagnosis.warnings
    assert f"- warning: {diagnosis.warnings[0]}" in diagnosis.markdown()


@pytest.mark.serial
def test_the_command_writes_the_report_and_refuses_bad_input(tmp_path):
    toml = tmp_path / "scenario.toml"
    toml.write_text((DEMOS / "mooney_rivlin_smooth_punch.toml").read_text().replace(
        "mesh_size_mm = 2.0", "mesh_size_mm = 8.0").replace("refine_size_mm = 1.0", "refine_size_mm = 4.0").replace(
        'viscous = false', 'viscous = false\nC20_Pa = 0.0\nC11_Pa = 0.0\nC02_Pa = 0.0').replace(
        "time_s = [0.0, 1.0]", "time_s = [0.0, 6.0, 8.0]").replace(
        "value = [0.0, 10.0]", "value = [0.0, 10.0, 10.0]").replace("steps = 20", "steps = 24"))
    scenario = Scenario.from_toml(toml)
    expected = punch(6.0, 10.0, **NO_HIGHER_TERMS).to_dict()
    assert all(scenario.to_dict()[key] == expected[key] for key in ("geometry", "material", "tool", "loading"))
    record, _ = synthetic(scenario, seed=8)
    data = tmp_path / "record.csv"
    write_record(data, record)
    command = [sys.executable, "-m", "liverfx", "diagnose", str(data), "--scenario", str(toml), "--out",
               str(tmp_path / "out")]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "missing: nothing the catalogue can name" in done.stdout
    report = json.loads((tmp_path / "out/report.json").read_text())
    assert report["missing_effects"] == [] and report["steps"] == []
    assert report["noise_rmse_N"] > 0 and report["final_rmse_N"] > 0
    assert [p["phase"] for p in report["phases"]] == ["ramp", "hold"]
    bad = subprocess.run([*command[:6], str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o2")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "missing.toml" in bad.stderr
    assert report["records"] == [{"record": str(data), "scenario": str(toml), "noise_rmse_N": report["noise_rmse_N"]}]
    unpaired = subprocess.run([*command[:5], str(data), "--scenario", str(toml), "--out", str(tmp_path / "o3")],
                              capture_output=True, text=True, timeout=120)
    assert unpaired.returncode == 2 and "give one scenario per record" in unpaired.stderr, unpaired.stderr
