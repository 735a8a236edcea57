"""Model discrepancy: where a fitted model and a record disagree, which effect it lacks, and the gap closed.

::

    diagnosis = diagnose(Scenario.from_toml("S.toml"), read_record("DATA.csv"))
    print(diagnosis.story())
    diagnosis.write("out/")          # report.json, report.md, report.png

1. The scenario's model (the base model) is fitted to the record (:func:`liverfx.analysis.identify.fit`), its
   leading stiffness parameters (:data:`BASE_PARAMETERS`, or those named) and the load cell's tare.
2. The record is split into phases (:func:`liverfx.analysis.residuals.loading_phases`) and each phase's residual
   is tested against the record's own noise (:func:`~liverfx.analysis.residuals.phase_residual`). If no phase is
   systematic, nothing is missing.
3. Every catalogue effect (:mod:`liverfx.analysis.effects`) that can extend the model scores the residual by its
   signature (the drop of the residual's sum of squares, in noise variances, when its shape is regressed on it).
   Those whose score is significant (chi-square at ``residuals.ALPHA``) are refitted, in the order of their
   scores, with the base parameters and their own, from the current fit's values; a refit that takes no step
   (:attr:`Fit.stuck`: an insertion's fit that ended where a release decision changes) is repeated from the
   scenario's own values and the better kept.
4. An effect is named only when it pays on every count: the BIC falls by more than :data:`BIC_GAIN`; on its
   held-out data (the part of the record where it acts, :meth:`Effect.held_out`, left out of a fit of the model
   with and without it) the RMSE falls by at least :data:`HELD_OUT_GAIN`; and the phases that showed it are no
   longer systematic. When no single effect pays, the pairs of the strongest signatures are refitted together
   (effects that interact may pay only together), and a pair must also beat each of its members' own fits by
   :data:`BIC_GAIN`: each effect pays for its parameters in the other's company, so a pair one of whose effects
   fits to nothing (a friction coefficient at zero) is not named. Of those that pay, the one with the lowest
   BIC is added, and the loop goes on from the extended model until the residual is noise or nothing pays.

Several records of one tissue, each from its own experiment (punches of two widths, say), are diagnosed
together with ``diagnose([(scenario, record), ...])``: one joint fit with a tare per record, phases and their
tests per record, held-out windows per record, and each effect's signature over all records
(:meth:`Effect.joint_signature`), which is how an effect that shows only between records (``soft_inclusion``)
is found.

How sure the naming is: the BIC weights of the current model and each refitted candidate. A parameter of the
model before an addition that moves by more than its standard error is reported (the effect and that parameter
are confounded).
"""

from __future__ import annotations

import json
import math
from itertools import combinations
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from mpi4py import MPI

from liverfx.analysis.data import Record
from liverfx.analysis.effects import CATALOGUE, Context, Effect
from liverfx.analysis.identify import Fit, fit, predict, record_step_times, windows_label
from liverfx.analysis.residuals import (MIN_PHASE_POINTS, Phase, PhaseResidual, loading_phases, phase_residuals,
                                        phases_of)
from liverfx.scenario import Scenario, ScenarioError

#: The parameters the base fit varies when none are named: each law's overall stiffness (the shapes are what the
#: catalogue's effects add).
BASE_PARAMETERS = {"mooney_rivlin_5": ("C10_Pa",), "neo_hookean": ("shear_modulus_Pa",),
                   "linear_elastic": ("E_Pa",), "kobayashi_fractional": ("E0_Pa",)}
#: The BIC must fall by more than this for an effect to be named (Kass and Raftery 1995: "very strong").
BIC_GAIN = 10.0
#: ... and the held-out RMSE by at least this fraction.
HELD_OUT_GAIN = 0.30
#: Effects added at most (each addition refits every plausible candidate).
MAX_EFFECTS = 3
#: When no single effect pays, the pairs of the strongest this many signatures are refitted together.
MAX_JOINT_CANDIDATES = 3
#: A paying candidate with at least this BIC weight beside the named one is reported as a rival: the record
#: hardly tells the two apart (a power-law creep and one Prony arm under force control, say).
RIVAL_WEIGHT = 0.1


@dataclass
class Candidate:
    """One effect refitted at one step of the loop."""

    #: the effects added together (one, or two when no single one paid)
    effects: tuple[str, ...]
    score: float
    where: tuple[Phase, ...]
    fit: Fit | None = None
    #: effect -> (RMSE on its held-out data of the model fitted without that data, before and after the addition)
    held_out: dict[str, tuple[float, float]] = field(default_factory=dict)
    phases_after: list[PhaseResidual] = field(default_factory=list)
    #: the counts on which it did not pay (empty: it pays)
    failed: list[str] = field(default_factory=list)
    weight: float = math.nan

    @property
    def name(self) -> str:
        return " + ".join(self.effects)

    @property
    def pays(self) -> bool:
        return self.fit is not None and not self.failed


@dataclass
class Step:
    """One addition (one effect, or two that paid only together): the model before and after."""

    effects: tuple[str, ...]
    where: tuple[Phase, ...]
    before: Fit
    after: Fit
    phases_before: list[PhaseResidual]
    phases_after: list[PhaseResidual]
    candidates: list[Candidate]
    warnings: list[str]

    @property
    def name(self) -> str:
        return " + ".join(self.effects)

    @property
    def weight(self) -> float:
        return next(c.weight for c in self.candidates if c.effects == self.effects)

    @property
    def rivals(self) -> list[Candidate]:
        """The other candidates that paid too and keep a BIC weight of :data:`RIVAL_WEIGHT` or more."""
        return [c for c in self.candidates
                if c.effects != self.effects and c.pays and c.weight >= RIVAL_WEIGHT]


@dataclass
class Diagnosis:
    base_model: str
    response: str
    #: each record's noise (the standard deviation its own scatter shows)
    noises: list[float]
    #: every record's phases, each tagged with its record
    phases: list[Phase]
    base_fit: Fit
    base_phases: list[PhaseResidual]
    steps: list[Step]
    final_fit: Fit
    final_phases: list[PhaseResidual]
    #: why the loop stopped
    stopped: str
    #: the candidates of the step that named nothing (empty when the loop stopped on a noise-like residual)
    rejected: list[Candidate]
    record_sources: list[str]
    scenario_sources: list[str]
    forward_runs: int
    #: what limits the diagnosis itself (a phase too short to judge at the model's output steps)
    warnings: list[str] = field(default_factory=list)

    @property
    def noise(self) -> float:
        """The first record's noise (the only one's, usually)."""
        return self.noises[0]

    @property
    def record_source(self) -> str:
        return self.record_sources[0]

    @property
    def scenario_source(self) -> str:
        return self.scenario_sources[0]

    @property
    def missing_effects(self) -> list[str]:
        return [name for step in self.steps for name in step.effects]

    @property
    def unit(self) -> str:
        return "N" if self.response == "force_N" else "mm"

    def as_dict(self) -> dict:
        u = self.unit
        phase_rmse = lambda stats: {s.phase.label: s.rmse for s in stats}  # noqa: E731
        steps = []
        for step in self.steps:
            steps.append({
                "effect": step.name, "effects": list(step.effects), "where": [p.as_dict() for p in step.where],
                f"rmse_before_{u}": step.before.rmse, f"rmse_after_{u}": step.after.rmse,
                "bic_before": step.before.bic, "bic_after": step.after.bic,
                f"phase_rmse_before_{u}": phase_rmse(step.phases_before),
                f"phase_rmse_after_{u}": phase_rmse(step.phases_after),
                "parameters": _parameters(step.after), "weight": step.weight,
                "candidates": [_candidate_dict(c, u) for c in step.candidates], "warnings": list(step.warnings),
                "rivals": [c.name for c in step.rivals]})
        return {"base_model": self.base_model, "record": self.record_source, "scenario": self.scenario_source,
                "response": self.response, f"noise_rmse_{u}": self.noise,
                "records": [{"record": r, "scenario": sc, f"noise_rmse_{u}": n}
                            for r, sc, n in zip(self.record_sources, self.scenario_sources, self.noises)],
                "phases": [p.as_dict() for p in self.phases],
                "base_fit": {f"rmse_{u}": self.base_fit.rmse, "bic": self.base_fit.bic,
                             "parameters": _parameters(self.base_fit),
                             "phases": [s.as_dict(u) for s in self.base_phases]},
                "steps": steps, "missing_effects": self.missing_effects, f"final_rmse_{u}": self.final_fit.rmse,
                "final_phases": [s.as_dict(u) for s in self.final_phases], "stopped": self.stopped,
                "rejected": [_candidate_dict(c, u) for c in self.rejected], "forward_runs": self.forward_runs,
                "warnings": list(self.warnings)}

    def story(self) -> str:
        """The diagnosis in a few lines, as the command prints it."""
        u = self.unit
        noises = ", ".join(f"{n:.3g}" for n in self.noises)
        lines = [f"base model {self.base_model}: RMSE {self.base_fit.rmse:.4g} {u} against a noise of "
                 f"{noises} {u} (from the record{'s' if len(self.noises) > 1 else ''})"]
        systematic = [s.phase.label for s in self.base_phases if s.systematic]
        lines.append("systematic disagreement in: " + (", ".join(systematic) if systematic else "no phase"))
        lines.extend(f"  warning: {w}" for w in self.warnings)
        for step in self.steps:
            described = "; ".join(f"{e}: {CATALOGUE[e].description}" if len(step.effects) > 1 else
                                  CATALOGUE[e].description for e in step.effects)
            together = " (together: neither alone paid)" if len(step.effects) > 1 else ""
            lines.append(f"missing: {step.name}{together} ({described}); RMSE "
                         f"{step.before.rmse:.4g} -> {step.after.rmse:.4g} {u}, BIC {step.before.bic:.1f} -> "
                         f"{step.after.bic:.1f}, BIC weight {step.weight:.3f}")
            lines.extend(f"  warning: {w}" for w in step.warnings)
            lines.extend(f"  rival: {c.name} paid too (BIC {c.fit.bic:.1f}, weight {c.weight:.3f}): this record "
                         f"hardly tells it from {step.name}" for c in step.rivals)
        if not self.steps:
            lines.append("missing: nothing the catalogue can name")
        for candidate in self.rejected:
            if candidate.fit is not None:
                lines.append(f"  not named: {candidate.name}: {'; '.join(candidate.failed)}")
        lines.append(f"final RMSE {self.final_fit.rmse:.4g} {u} ({_noise_units(self.final_fit):.2f} x the "
                     f"noise); {self.stopped}")
        return "\n".join(lines)

    def markdown(self) -> str:
        u = self.unit
        described = "; ".join(
            f"{'record ' + str(i + 1) + ' ' if len(self.noises) > 1 else 'Record '}`{r}`, scenario `{sc}`, noise "
            f"{n:.3g} {u}" for i, (r, sc, n) in enumerate(zip(self.record_sources, self.scenario_sources,
                                                              self.noises)))
        lines = [f"# Model discrepancy: {', '.join(Path(r).name for r in self.record_sources)}", "",
                 f"{described} (each noise estimated from its record's sample-to-sample scatter); base model "
                 f"`{self.base_model}`, response `{self.response}`.", "",
                 "**Missing effects: " + (", ".join(f"`{e}`" for e in self.missing_effects) or "none") + "**", "",
                 *[f"- warning: {w}" for w in self.warnings], *([""] if self.warnings else []),
                 "## Phases", "", f"| phase | t0 (s) | t1 (s) | base RMSE ({u}) | final RMSE ({u}) | base systematic |",
                 "|---|---|---|---|---|---|"]
        for before, after in zip(self.base_phases, self.final_phases):
            lines.append(f"| {before.phase.label} | {before.phase.t0_s:g} | {before.phase.t1_s:g} | "
                         f"{before.rmse:.4g} | {after.rmse:.4g} | {'yes' if before.systematic else 'no'} |")
        lines += ["", "## Steps", ""]
        for i, step in enumerate(self.steps, 1):
            described = " ".join(f"`{e}`: {CATALOGUE[e].description}." for e in step.effects)
            lines += [f"### {i}. {step.name}", "", described, "",
                      f"RMSE {step.before.rmse:.4g} -> {step.after.rmse:.4g} {u}; BIC {step.before.bic:.1f} -> "
                      f"{step.after.bic:.1f}; BIC weight {step.weight:.3f}.", "",
                      "| candidate | signature | BIC | held-out RMSE before -> after | weight | pays |",
                      "|---|---|---|---|---|---|"]
            lines += [_candidate_row(c) for c in step.candidates]
            lines += ["", "```", step.after.report(), "```", ""]
            lines += [f"- warning: {w}" for w in step.warnings]
            lines += [f"- rival: `{c.name}` paid too (BIC weight {c.weight:.3f}): this record hardly tells it from "
                      f"`{step.name}`" for c in step.rivals]
        if self.rejected:
            lines += ["## Candidates that did not pay", "", "| candidate | signature | BIC | held-out RMSE before -> "
                      "after | weight | pays |", "|---|---|---|---|---|---|"]
            lines += [_candidate_row(c) for c in self.rejected]
            lines += [""] + [f"- {c.name}: {'; '.join(c.failed)}" for c in self.rejected if c.failed]
        lines += ["", "## Final fit", "", "```", self.final_fit.report(), "```", "", f"Stopped: {self.stopped}.",
                  f"{self.forward_runs} forward runs."]
        return "\n".join(lines) + "\n"

    def write(self, directory: str | Path, *, comm=MPI.COMM_WORLD) -> Path:
        """report.json, report.md and report.png in ``directory`` (rank 0 writes; each file whole or not at all)."""
        from liverfx.io import atomic_write_text
        from liverfx.viz import plot_diagnosis

        directory = Path(directory)
        atomic_write_text(directory / "report.json", json.dumps(self.as_dict(), indent=2, default=_json) + "\n",
                          comm)
        atomic_write_text(directory / "report.md", self.markdown(), comm)
        plot_diagnosis(self, directory / "report.png", comm=comm)
        return directory


def _json(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


def _parameters(result: Fit) -> dict:
    return {name: {"value": e.value, "stderr": e.stderr, "unit": e.unit} for name, e in result.estimates.items()}


def _candidate_dict(c: Candidate, unit: str) -> dict:
    return {"effect": c.name, "effects": list(c.effects), "signature": c.score,
            "where": [p.as_dict() for p in c.where], "bic": None if c.fit is None else c.fit.bic,
            f"held_out_rmse_{unit}": {e: {"before": b, "after": a} for e, (b, a) in c.held_out.items()},
            "weight": c.weight, "pays": c.pays, "failed": list(c.failed)}


def _candidate_row(c: Candidate) -> str:
    bic = "-" if c.fit is None else f"{c.fit.bic:.1f}"
    held = ", ".join(f"{b:.4g} -> {a:.4g}" for b, a in c.held_out.values()) or "-"
    return (f"| {c.name} | {c.score:.1f} | {bic} | {held} | {c.weight:.3f} | "
            f"{'yes' if c.pays else 'no: ' + '; '.join(c.failed)} |")


class _Fitter:
    """Models built once per model structure and fits of them to the records (jointly, when several)."""

    def __init__(self, records: Sequence[Record], tare, max_evaluations: int, comm):
        self.records, self.max_evaluations, self.comm = list(records), max_evaluations, comm
        #: each record's tare held at a value, or None where it is fitted
        self.held_tares = [tare] * len(self.records)
        self.forward_runs = 0

    def prepare(self, scenarios) -> list:
        from liverfx.model import prepare

        return [prepare(scenario, comm=self.comm) for scenario in scenarios]

    def fit(self, models, paths: Sequence[str], start: Mapping[str, float], exclude_s=None) -> Fit:
        """``exclude_s``: one list of windows per record (None: none)."""
        for model in models:
            model.set_parameters(dict(start))
        # forward differences: the workflow refits many candidates, and a model comparison needs no better
        result = fit(list(zip(models, self.records)), parameters=list(paths), tare=self.held_tares,
                     max_evaluations=self.max_evaluations, differences="forward",
                     exclude_s_by_record=[list(w) for w in exclude_s] if exclude_s else None)
        self.forward_runs += result.forward_runs
        return result

    def held_out_rmse(self, models, paths, start, windows, noises) -> float:
        """The RMSE, on the windows' output steps (one list of windows per record), of ``models`` fitted without
        them: in the first record's units, each record's residual scaled by the ratio of the records' ``noises``
        (the plain RMSE for one record). NaN, with no fit, when the windows hold none of the output steps."""
        chosen = []
        for model, record, record_windows in zip(models, self.records, windows):
            times = record_step_times(model, record)
            inside = np.zeros(times.size, dtype=bool)
            for t0, t1 in record_windows:
                inside |= (times >= t0) & (times <= t1)
            chosen.append(times[inside])
        if not any(times.size for times in chosen):
            return math.nan
        result = self.fit(models, paths, start, exclude_s=windows)
        tares = _tares(result, self.held_tares)
        squares = []
        for model, record, times, tare, noise in zip(models, self.records, chosen, tares, noises):
            if not times.size:
                continue
            predicted = predict(model, times, tare=tare)
            self.forward_runs += 1
            measured = record.at(times, model.response)
            squares.append(((measured - predicted) * noises[0] / noise) ** 2)
        return float(np.sqrt(np.mean(np.concatenate(squares))))


def _tares(result: Fit, held: Sequence[float | None]) -> list[float]:
    """Each record's tare: ``held[i]`` where the fit held it, else the fitted one."""
    prefix = (lambda i: "tare") if len(held) == 1 else (lambda i: f"tare[{i}]")  # noqa: E731
    return [value if value is not None else
            next(e.value for name, e in result.estimates.items() if name.startswith(prefix(i)))
            for i, value in enumerate(held)]


def _model_values(result: Fit, paths) -> dict:
    return {path: result.estimates[path].value for path in paths}


def _phase_residuals(phases, result: Fit, noises, noise_dofs) -> list[PhaseResidual]:
    """Every record's phases' statistics, in record order (``noise_dofs``: the degrees of freedom of each record's
    noise estimate)."""
    stats = []
    for index, (band, noise, dof) in enumerate(zip(result.records, noises, noise_dofs)):
        stats += phase_residuals(phases_of(phases, index), band.time_s, band.residual, noise, dof)
    return stats


def _contexts(models, phases, result: Fit, noises, held_tares) -> list[Context]:
    return [Context(model.scenario, tuple(phases_of(phases, index)), band.time_s,
                    np.asarray(model.scenario.loading.value_at(band.time_s)), band.residual, band.fitted, noise,
                    band.model_columns, tuple(path for path in result.estimates if path in model.values), model.comm,
                    held_tare)
            for index, (model, band, noise, held_tare) in enumerate(zip(models, result.records, noises, held_tares))]


def _noise_units(result: Fit) -> float:
    """The RMSE of a fit in units of each record's noise (the RMSE over the noise, for one record)."""
    return float(np.sqrt(np.mean(np.concatenate([(band.residual / band.noise) ** 2 for band in result.records]))))


def _bic_weights(bics: Sequence[float]) -> np.ndarray:
    bics = np.asarray(bics, dtype=float)
    relative = np.exp(-0.5 * (bics - np.nanmin(bics)))
    relative[~np.isfinite(relative)] = 0.0
    return relative / relative.sum()


class CannotJoin(ValueError):
    """An effect of a group cannot extend the model its partners made."""


def extend_together(scenario, group, paths: Sequence[str]) -> tuple[object, dict, dict]:
    """(the scenario with every effect of ``group`` ((signature, effect) pairs) added in turn, {path: start} of
    the parameters they add, {base path: its path in the extended model}). Each effect was checked against the
    base model alone; a partner may rule it out (a Prony arm and Kobayashi's law, which has no Prony series):
    that raises :class:`CannotJoin` with the reason."""
    extended, added, carried = scenario, {}, {path: path for path in paths}
    for signature, effect in group:
        reason = effect.cannot_extend(extended)
        if reason is not None:
            raise CannotJoin(f"{effect.name} cannot join the others: {reason}")
        extended, more = effect.extend(extended, signature.hints)
        added.update(more)
        carried = {path: effect.carried(now) for path, now in carried.items()}
    return extended, added, carried


def diagnose(scenario, record: Record | None = None, *, parameters: Sequence[str] | None = None,
             tare: float | None = None, catalogue: Mapping[str, Effect] | None = None,
             max_effects: int = MAX_EFFECTS, max_evaluations: int = 60, comm=MPI.COMM_WORLD) -> Diagnosis:
    """The workflow of the module docstring on one record of ``scenario``'s experiment, or, with ``scenario`` a
    list of (scenario, record) pairs and no ``record``, on several records of one tissue at once (each from its
    own experiment: two punch widths, say): the models share their parameters, each record keeps its tare, and
    the effects are judged on all records together (an inclusion shows only between them)."""
    from liverfx.analysis.data import check_against_scenario

    if record is None and isinstance(scenario, Scenario):
        raise ValueError(f"diagnose: {scenario.source}: give its record, or a list of (scenario, record) pairs")
    pairs = list(scenario) if record is None else [(scenario, record)]
    if not pairs:
        raise ValueError("diagnose: no records")
    scenarios, records = [s for s, _ in pairs], [r for _, r in pairs]
    catalogue = dict(CATALOGUE if catalogue is None else catalogue)
    for s, r in pairs:
        check_against_scenario(r, s)
    tissue = scenarios[0].to_dict()["material"]
    others = [str(s.source) for s in scenarios[1:] if s.to_dict()["material"] != tissue]
    if others:
        raise ValueError(f"diagnose: the [material] of {', '.join(others)} differs from that of "
                         f"{scenarios[0].source}: a joint diagnosis is of one tissue, one base model")
    model_name = scenarios[0].material.model
    if parameters is None:
        if model_name not in BASE_PARAMETERS:
            raise ValueError(f"diagnose: no default parameters for model {model_name!r}; name them")
        parameters = BASE_PARAMETERS[model_name]
    fitter = _Fitter(records, tare, max_evaluations, comm)
    models = fitter.prepare(scenarios)
    responses = {model.response for model in models}
    if len(responses) > 1:
        raise ValueError(f"diagnose: the records' responses differ ({sorted(responses)}): one control for all")
    response = models[0].response
    paths = [models[0].resolve(name) for name in parameters]
    noises = [r.noise(response) for r in records]
    noise_dofs = [r.noise_dof(response) for r in records]
    for r, noise in zip(records, noises):
        if not noise > 0:
            raise ValueError(f"{r.source}: its {response} shows no noise, so no disagreement can be judged "
                             "against it (a record of a model needs noise added)")
    phases = [replace(phase, record=index if len(pairs) > 1 else None)
              for index, (s, r) in enumerate(pairs) for phase in loading_phases(s, r)]
    given = {path: models[0].values[path] for path in paths}  # the scenario's own values: a second start
    current = fitter.fit(models, paths, given)
    contexts = _contexts(models, phases, current, noises, fitter.held_tares)
    stats = _phase_residuals(phases, current, noises, noise_dofs)
    base_fit, base_stats = current, stats
    base_label = f"{model_name}{'' if scenarios[0].material.prony is None else ' + Prony'}"
    steps: list[Step] = []
    rejected: list[Candidate] = []
    stopped = ""
    while True:
        named = [name for step in steps for name in step.effects]
        if not any(s.systematic for s in stats):
            stopped = "the residual is noise in every phase"
            break
        if len(steps) >= max_effects:
            stopped = f"{max_effects} effects added (the limit)"
            break
        candidates = []
        for effect in catalogue.values():
            if (effect.name in named or any(effect.cannot_extend(m.scenario) is not None for m in models)
                    or all(effect.cannot_show(m.scenario) is not None for m in models)):
                continue
            signature = effect.joint_signature(contexts)
            fitter.forward_runs += signature.forward_runs
            if signature.significant:
                candidates.append((signature, effect))
        candidates.sort(key=lambda pair: -pair[0].score)
        if not candidates:
            stopped = "no catalogue effect shows in the residual"
            break
        held_out_base: dict[tuple, float] = {}
        start = _model_values(current, paths)

        def refit(group, members: Sequence[Candidate] = ()) -> tuple[Candidate, object, list[str]]:
            """The models with every effect of ``group`` ((signature, effect) pairs) added, fitted and judged;
            ``members``: the refits of a pair's effects alone (:func:`_judge_against_members`)."""
            candidate = Candidate(tuple(e.name for _, e in group), sum(sig.score for sig, _ in group),
                                  tuple(p for sig, _ in group for p in sig.where))
            try:
                extensions = [extend_together(m.scenario, group, paths) for m in models]
            except (CannotJoin, ScenarioError) as refusal:  # a partner's veto, or a start the scenario refuses
                candidate.failed.append(str(refusal))
                return candidate, None, []
            _, added, carried = extensions[0]
            extended = fitter.prepare([scenario for scenario, _, _ in extensions])
            new_paths = [extended[0].resolve(carried[p]) for p in paths]
            new_paths += [p for p in (extended[0].resolve(p) for p in added) if p not in new_paths]
            restarts = {carried[p]: v for sig, effect in group for p, v in effect.base_starts(sig.hints).items()
                        if p in carried}
            new_start = {**{carried[p]: v for p, v in start.items()}, **restarts, **added}
            try:
                candidate.fit = fitter.fit(extended, new_paths, new_start)
                if candidate.fit.stuck and any(given.get(p, v) != v for p, v in start.items()):
                    # an insertion's fit can end on a release decision's edge, where no step of the extended
                    # model's fit is taken either: the scenario's values are the other natural start
                    again = fitter.fit(extended, new_paths,
                                       {**{carried[p]: given.get(p, v) for p, v in start.items()}, **added})
                    candidate.fit = min((candidate.fit, again), key=lambda f: f.bic)
            except Exception as error:  # the extended model does not converge at some trial values
                candidate.failed.append(f"its fit failed: {type(error).__name__}: {error}")
                return candidate, None, new_paths
            fitted_values = _model_values(candidate.fit, new_paths)
            candidate.phases_after = _phase_residuals(phases, candidate.fit, noises, noise_dofs)
            if not current.bic - candidate.fit.bic > BIC_GAIN:
                candidate.failed.append(f"BIC {current.bic:.1f} -> {candidate.fit.bic:.1f} falls by no more "
                                        f"than {BIC_GAIN:g} (held-out data not tried)")
                return candidate, extended, new_paths  # it cannot pay: its validation fits would be wasted
            if _judge_against_members(candidate, members):
                return candidate, extended, new_paths
            for _, effect in group:
                windows = tuple(tuple(effect.held_out(phases_of(phases, index),
                                                      models[index].scenario.loading.step_times_s()))
                                for index in range(len(pairs)))
                if not any(windows):
                    candidate.failed.append(f"{effect.name} has no held-out data here: no record has a part "
                                            "where it acts that its fit can do without")
                    continue
                try:
                    if windows not in held_out_base:
                        held_out_base[windows] = fitter.held_out_rmse(models, paths, start, windows, noises)
                    before = held_out_base[windows]
                    # from the full fit's values: the validation fit moves them a little, in a few iterations
                    after = fitter.held_out_rmse(extended, new_paths, fitted_values, windows, noises)
                except Exception as error:  # too few steps left to fit, or a model that fails without them
                    candidate.failed.append(f"{effect.name}'s validation fit failed: {type(error).__name__}: "
                                            f"{error}")
                    continue
                candidate.held_out[effect.name] = (before, after)
                if math.isnan(before):
                    spans = windows_label(w for record_windows in windows for w in record_windows)
                    candidate.failed.append(f"{effect.name} has no held-out data here: its windows {spans} hold "
                                            "none of the model's output steps")
                elif not after <= (1.0 - HELD_OUT_GAIN) * before:
                    candidate.failed.append(f"{effect.name}'s held-out RMSE {before:.4g} -> {after:.4g} falls by "
                                            f"less than {100 * HELD_OUT_GAIN:.0f} %")
            for model in extended:
                model.set_parameters(fitted_values)
            shown = set(candidate.where)
            still = sorted({s.phase.label for s in candidate.phases_after if s.phase in shown and s.systematic})
            if still:
                candidate.failed.append(f"the residual of {', '.join(still)} is still systematic")
            return candidate, extended, new_paths

        evaluated = [refit([pair]) for pair in candidates]
        if not any(c.pays for c, _, _ in evaluated) and len(candidates) > 1:
            # effects that interact (a relaxation and a stiffening both bend the ramp) may pay only together
            singles = {c.effects[0]: c for c, _, _ in evaluated}
            evaluated += [refit(list(group), [singles[effect.name] for _, effect in group])
                          for group in combinations(candidates[:MAX_JOINT_CANDIDATES], 2)]
        fitted = [c for c, _, _ in evaluated if c.fit is not None]
        for candidate, weight in zip(fitted, _bic_weights([current.bic] + [c.fit.bic for c in fitted])[1:]):
            candidate.weight = float(weight)
        paying = [(c, m, p) for c, m, p in evaluated if c.pays]
        if not paying:
            stopped = "no candidate pays for its parameters"
            rejected = [c for c, _, _ in evaluated]
            break
        winner, winner_models, winner_paths = min(paying, key=lambda item: item[0].fit.bic)
        warnings = []
        for path in paths:
            if path not in winner.fit.estimates:
                continue  # carried into a nesting law under another name and scale: not comparable
            before, after = current.estimates[path], winner.fit.estimates[path]
            if abs(after.value - before.value) > before.stderr:
                where = "these records" if len(pairs) > 1 else "this record"
                warnings.append(f"{path} moved from {before.value:.6g} to {after.value:.6g} {before.unit}, more "
                                f"than its standard error {before.stderr:.3g}: without {winner.name} its value "
                                f"stood in for it (the two are confounded in {where})")
        steps.append(Step(winner.effects, winner.where, current, winner.fit, stats, winner.phases_after,
                          [c for c, _, _ in evaluated], warnings))
        models, paths, current = winner_models, winner_paths, winner.fit
        contexts = _contexts(models, phases, current, noises, fitter.held_tares)
        stats = _phase_residuals(phases, current, noises, noise_dofs)
    return Diagnosis(base_label, response, noises, phases, base_fit, base_stats, steps, current, stats, stopped,
                     rejected, [r.source for r in records], [str(s.source) for s in scenarios],
                     fitter.forward_runs, _unjudged_phases(base_stats))


def _judge_against_members(pair: Candidate, members: Sequence[Candidate]) -> bool:
    """Fail the fitted ``pair`` unless its BIC is more than :data:`BIC_GAIN` below each of its ``members``' own
    fits (a member whose own fit failed sets no bar); whether it failed."""
    failed = False
    for member in members:
        if member.fit is None:
            continue
        if not member.fit.bic - pair.fit.bic > BIC_GAIN:
            added = " + ".join(name for name in pair.effects if name not in member.effects)
            pair.failed.append(f"{added} adds nothing {member.name} alone does not: BIC {pair.fit.bic:.1f} "
                               f"together against {member.fit.bic:.1f} for {member.name} alone, not more than "
                               f"{BIC_GAIN:g} below (held-out data not tried)")
            failed = True
    return failed


def _unjudged_phases(stats: Sequence[PhaseResidual]) -> list[str]:
    """A warning for each phase with too few of the model's output steps for its tests (a rupture aside: a drop
    is a few samples, found in the record and not tested for whiteness)."""
    return [f"the {s.phase.label} phase ({s.phase.t0_s:g}-{s.phase.t1_s:g} s) holds {s.points} of the model's "
            f"output steps, fewer than the {MIN_PHASE_POINTS} its tests need, so it is not judged: no effect that "
            "acts there can be found (more [loading] steps would judge it)"
            for s in stats if s.points < MIN_PHASE_POINTS and s.phase.name != "rupture"]
