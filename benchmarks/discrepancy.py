"""Benchmark of the model-discrepancy workflow (liverfx.analysis.discrepancy): how often it names the hidden effect.

    .venv/bin/python benchmarks/discrepancy.py [--records N] [--needle-records N] [--controls N] [--noisy N]
    mpirun -n 2 .venv/bin/python benchmarks/discrepancy.py ...    # the records shared out, one model per rank

For each effect of the catalogue, ``--records`` synthetic records (default 10; ``--needle-records``, default 5,
for the needle's effects) at 1 % noise and ``--noisy`` (default 3) at 5 %, each made by the model with the
effect, its parameters drawn at random within the ranges below but large enough to matter (the effect changes the
noise-free record by at least 5 times the noise RMSE; smaller draws are drawn again), and ``--controls`` (default
10) negative controls of each experiment, records of the base model itself, at 1 % (and ``--noisy`` at 5 %). In
every record the tissue's stiffness is the base model's times a factor drawn in ``STIFFNESS_FACTOR``. Each record
is diagnosed from the base model. Prints the confusion matrix (true effect against what was named), the
naming accuracy (goal >= 95 % at 1 % noise), the false-positive rate of the controls, and the time and forward
runs per diagnosis; ``--out`` keeps the text and a JSON beside it. Under ``mpirun`` each rank diagnoses every
n-th record on a model of its own (each record's draw has its own random stream, so the records are the same on
any number of ranks), and the times are those of a diagnosis with the other cores busy.

The experiments are those of ``tests/test_discrepancy.py`` (:mod:`liverfx.demos.discrepancy`): the coarse smooth
punch (640 dofs, 24 steps) ramped and held, sampled 96 times; a soft inclusion, which one punch record cannot
show, is diagnosed from two records of the same tissue under punches of 3 and 10 mm radius (and so is its control,
``nothing_two_widths``). The needle's effects use the needle experiment (``needle_experiment``, sampled at its
16 steps) from a base model that follows a path cut through the block: ``puncture`` hides the intact tissue with a drawn
toughness, ``shaft_friction`` Okamura's friction with a drawn C_p along the cut path (his second insertion), and
``nothing_cut_path`` is their control. Shaft friction on an intact needle's record is not benchmarked: the
workflow does not name it there (the README's catalogue says why).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections import Counter
from pathlib import Path

import numpy as np
from mpi4py import MPI

from liverfx.analysis.data import synthetic_record
from liverfx.analysis.discrepancy import BASE_PARAMETERS, diagnose
from liverfx.io import atomic_write_text
from liverfx.model import prepare
from liverfx.provenance import git_commit
from liverfx.demos.discrepancy import (CUT_THROUGH, LINEAR_ELASTIC, NO_HIGHER_TERMS, experiment as punch, fractional,
                                       needle_experiment)

ROOT = Path(__file__).resolve().parents[1]
#: The effect's size must change the noise-free record by at least this many noise RMSEs.
MIN_EFFECT_NOISES = 5.0


def _relaxation(rng):
    alpha, tau_s = rng.uniform(0.1, 0.5), float(np.exp(rng.uniform(np.log(0.5), np.log(4.0))))
    return {"material.viscous": None, "material.prony.alpha": [alpha], "material.prony.tau_s": [tau_s]}


def _fractional_creep(rng):
    return fractional(rng.uniform(0.05, 0.4))


def _stiffening(rng):
    return {"material.C20_Pa": rng.uniform(1000.0, 4000.0)}


def _soft_inclusion(rng):
    return {"material.soft_inclusion": {"y_mm": rng.uniform(22.0, 34.0), "radius_mm": rng.uniform(3.0, 8.0),
                                        "stiffness_ratio": rng.uniform(0.05, 0.5)}}


def _puncture(rng):
    """The intact tissue at a toughness that ruptures it within the needle's 6 mm with a drop (measured on this
    mesh: J = 2 J/m^2 ruptures at 4.2 mm, 4 at 5.8 mm, 5 not at all; at 1.5 the crack runs with the needle and
    the force never drops, a record no puncture shows in)."""
    return {"fracture.precut_mm": 0.0, "fracture.toughness_J_m2": rng.uniform(2.0, 4.0)}


def _shaft_friction(rng):
    """Okamura's law, C_p log-uniform up to his bovine liver's 10.57 N/m."""
    c_p = float(np.exp(rng.uniform(np.log(5e-4), np.log(0.0106))))
    return {"tool.shaft_friction": {"preset": "okamura2004.bovine_liver", "C_p_N_mm": c_p}}


def _two_widths():
    return [punch(6.0, 10.0, **NO_HIGHER_TERMS, **{"tool.radius_mm": radius}) for radius in (3.0, 10.0)]


def _cut_path():
    return [needle_experiment(**CUT_THROUGH)]


#: Samples of a punch record, and of a needle record (the needle experiment's own steps: a record sampled finer
#: than the model's release steps is what the model cannot follow).
PUNCH_SAMPLES, NEEDLE_SAMPLES = 96, 16
#: true effect -> (the base model's scenarios, one per record, a random draw of the changes that hide the effect in
#: them, the samples of each record)
CASES = {
    "viscoelastic_relaxation": (lambda: [punch(2.0, 5.0)], _relaxation, PUNCH_SAMPLES),
    "fractional_creep": (lambda: [punch(2.0, 5.0, **LINEAR_ELASTIC)], _fractional_creep, PUNCH_SAMPLES),
    "strain_stiffening": (lambda: [punch(6.0, 10.0, **NO_HIGHER_TERMS)], _stiffening, PUNCH_SAMPLES),
    "soft_inclusion": (_two_widths, _soft_inclusion, PUNCH_SAMPLES),
    "puncture": (_cut_path, _puncture, NEEDLE_SAMPLES),
    "shaft_friction": (_cut_path, _shaft_friction, NEEDLE_SAMPLES),
    "nothing": (lambda: [punch(4.0, 8.0, **NO_HIGHER_TERMS)], lambda rng: {}, PUNCH_SAMPLES),
    "nothing_two_widths": (_two_widths, lambda rng: {}, PUNCH_SAMPLES),
    "nothing_cut_path": (_cut_path, lambda rng: {}, NEEDLE_SAMPLES),
}
NEEDLE_EFFECTS = ("puncture", "shaft_friction")


#: The truth's stiffness is the base model's times a factor drawn log-uniformly in this range (the base fit has
#: to find it: a base model at the truth's own values would start the workflow at the answer).
STIFFNESS_FACTOR = (0.8, 1.25)


def _stiffness(scenario, factor: float) -> dict:
    """Changes that multiply ``scenario``'s leading stiffness (the parameter the base fit varies) by ``factor``."""
    material = scenario.to_dict()["material"]
    name = "E0_Pa" if material["model"] == "kobayashi_fractional" else BASE_PARAMETERS[material["model"]][0]
    return {f"material.{name}": factor * material[name]}


def one_experiment(effect: str, noise_fraction: float, rng, seed: int, comm):
    """(pairs (base scenario, record), their noises, the truth's changes, effect size in noise RMSEs, the largest
    over the records): the effect's parameters and the truth's stiffness drawn, again until the effect matters."""
    make_bases, draw, samples = CASES[effect]
    bases = make_bases()

    def clean(scenario, at_s=None):
        """The noise-free force at the output steps (or at ``at_s``: a run that cuts adds rows at its substeps)."""
        history = prepare(scenario.with_changes({"loading.steps": samples}), comm=comm).evaluate()
        return history.force_N if at_s is None else np.interp(at_s, history.time_s, history.force_N)

    times = bases[0].with_changes({"loading.steps": samples}).loading.step_times_s()

    for _ in range(20):
        changes = draw(rng)
        factor = float(np.exp(rng.uniform(*np.log(STIFFNESS_FACTOR))))
        truths = [base.with_changes(changes) for base in bases]
        truths = [truth.with_changes(_stiffness(truth, factor)) for truth in truths]
        size = 0.0
        if changes:  # judged on the noise-free records first: a draw too small costs runs, not a diagnosis
            for base, truth in zip(bases, truths):
                without = clean(base.with_changes(_stiffness(base, factor)), times)
                force = clean(truth, times)
                size = max(size, float(np.sqrt(np.mean((force - without) ** 2)))
                           / (noise_fraction * np.max(np.abs(force))))
            if size < MIN_EFFECT_NOISES:
                continue
        pairs, noises = [], []
        for index, (base, truth) in enumerate(zip(bases, truths)):
            record, noise = synthetic_record(truth, noise_fraction=noise_fraction, seed=10 * seed + index,
                                             samples=samples, tare=2e-3, source=f"{effect}-{seed}-{index}.csv",
                                             comm=comm)
            pairs.append((base, record))
            noises.append(noise)
        stated = {**changes, **_stiffness(truths[0], 1.0)}
        return pairs, noises, {k: v for k, v in stated.items() if v is not None}, size
    raise RuntimeError(f"{effect}: no draw in 20 changed the record by {MIN_EFFECT_NOISES} noise levels")


def diagnose_one(effect: str, noise_fraction: float, seed: int, comm) -> dict:
    """The row of one record: drawn from its own random stream (``seed``), made and diagnosed on ``comm``; a
    record whose making or diagnosis raises is a row with its error (a wrong answer), not the end of the run."""
    row = {"effect": effect, "noise_percent": 100 * noise_fraction, "seed": seed}
    try:
        pairs, noises, changes, size = one_experiment(effect, noise_fraction, np.random.default_rng([2026, seed]),
                                                      seed, comm)
        start = time.perf_counter()
        diagnosis = diagnose(pairs, comm=comm)
        seconds = time.perf_counter() - start
    except Exception as error:  # noqa: BLE001 - kept in the results, with its type
        return {**row, "changes": {}, "effect_size_noises": float("nan"), "named": [], "correct": False,
                "final_rmse_over_noise": float("nan"), "seconds": float("nan"), "forward_runs": 0, "warnings": [],
                "error": f"{type(error).__name__}: {error}"}
    named = sorted(diagnosis.missing_effects)
    truth = [] if effect.startswith("nothing") else [effect]
    final = np.concatenate([band.residual / noise for band, noise in zip(diagnosis.final_fit.records, noises)])
    return {**row, "changes": changes, "effect_size_noises": size, "named": named, "correct": named == truth,
            "final_rmse_over_noise": float(np.sqrt(np.mean(final ** 2))), "seconds": seconds,
            "forward_runs": diagnosis.forward_runs, "warnings": list(diagnosis.warnings), "error": None}


def _line(row: dict) -> str:
    head = f"{row['effect']:24s} {row['noise_percent']:3.0f} % seed {row['seed']:5d}: "
    if row["error"]:
        return head + f"FAILED ({row['error']})"
    return head + (f"named {row['named'] or 'nothing'} ({'right' if row['correct'] else 'WRONG'}), effect "
                   f"{row['effect_size_noises']:.1f} x noise, final RMSE {row['final_rmse_over_noise']:.2f} x noise, "
                   f"{row['seconds']:.0f} s, {row['forward_runs']} runs")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--records", type=int, default=10, help="records per effect at 1 %% noise (default 10)")
    parser.add_argument("--needle-records", type=int, default=5,
                        help="records per needle effect at 1 %% noise (default 5)")
    parser.add_argument("--controls", type=int, default=10,
                        help="negative controls per experiment at 1 %% noise (default 10)")
    parser.add_argument("--noisy", type=int, default=3, help="records per case at 5 %% noise (default 3)")
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES), metavar="CASE",
                        help=f"the cases to run (default all: {', '.join(CASES)})")
    parser.add_argument("--quick", action="store_true", help="one record per case at 1 %% (a smoke test)")
    parser.add_argument("--out", default=None, help="write the text and JSON here (benchmarks/results/...)")
    args = parser.parse_args()
    if args.quick:
        args.records, args.needle_records, args.controls, args.noisy = 1, 1, 1, 0
    world = MPI.COMM_WORLD

    def count(effect):
        if effect.startswith("nothing"):
            return args.controls
        return args.needle_records if effect in NEEDLE_EFFECTS else args.records

    plan = [(effect, 0.01, count(effect)) for effect in args.cases]
    plan += [(effect, 0.05, args.noisy) for effect in args.cases]
    # each record's seed names its case, noise level and number, so that any selection of cases and counts draws
    # what the full run draws for those records
    jobs = [(effect, noise_fraction, 1000 * (2 * list(CASES).index(effect) + level) + k + 1)
            for level, noise_fraction in enumerate((0.01, 0.05)) for effect, f, n in plan if f == noise_fraction
            for k in range(n)]
    commit = git_commit() or "unknown"  # None without git (the Docker image)
    lines = [f"benchmarks/discrepancy.py --records {args.records} --needle-records {args.needle_records} "
             f"--controls {args.controls} --noisy {args.noisy}"
             + ("" if args.cases == list(CASES) else f" --cases {' '.join(args.cases)}") + f", commit {commit}",
             f"machine: {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, dolfinx "
             f"{__import__('dolfinx').__version__}, {world.size} rank(s)"
             + (", the records shared out, a model per rank" if world.size > 1 else "")]
    if world.rank == 0:
        for line in lines:
            print(line, flush=True)
    started = time.perf_counter()
    mine = []
    for index, (effect, noise_fraction, seed) in enumerate(jobs):
        if index % world.size != world.rank:
            continue
        row = diagnose_one(effect, noise_fraction, seed, MPI.COMM_SELF)
        mine.append(row)
        print(_line(row), flush=True)
    parts = world.gather(mine)
    if world.rank != 0:
        return
    results = sorted((r for part in parts for r in part), key=lambda r: r["seed"])
    wall_s = time.perf_counter() - started
    summary = []
    for noise_percent in (1.0, 5.0):
        rows = [r for r in results if r["noise_percent"] == noise_percent]
        if not rows:
            continue
        summary.append(f"at {noise_percent:g} % noise: confusion (true effect: what was named, count)")
        for effect in CASES:
            counts = Counter(" + ".join(r["named"]) or ("failed" if r["error"] else "nothing")
                             for r in rows if r["effect"] == effect)
            if counts:
                summary.append(f"  {effect:24s} " + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())))
        effects = [r for r in rows if not r["effect"].startswith("nothing")]
        controls = [r for r in rows if r["effect"].startswith("nothing")]
        if effects:
            accuracy = np.mean([r["correct"] for r in effects])
            summary.append(f"  naming accuracy {100 * accuracy:.0f} % of {len(effects)} diagnoses"
                           + (f" (goal >= 95 %: {'met' if accuracy >= 0.95 else 'MISSED'})" if noise_percent == 1.0
                              else ""))
        if controls:
            summary.append(f"  false positives {100 * np.mean([not r['correct'] for r in controls]):.0f} % of "
                           f"{len(controls)} controls")
        for label, group in (("punch and probe", [r for r in rows if CASES[r["effect"]][2] == PUNCH_SAMPLES]),
                             ("needle", [r for r in rows if CASES[r["effect"]][2] == NEEDLE_SAMPLES])):
            if group:
                done = [r for r in group if not r["error"]]
                summary.append(f"  per {label} diagnosis: median {np.median([r['seconds'] for r in done]):.0f} s, "
                               f"{np.median([r['forward_runs'] for r in done]):.0f} forward runs"
                               + (f" ({len(group) - len(done)} failed)" if len(done) < len(group) else ""))
    summary.append(f"wall time {wall_s / 60:.1f} min for {len(results)} diagnoses on {world.size} rank(s)")
    for line in summary:
        print(line, flush=True)
    if args.out:
        out = Path(args.out)
        atomic_write_text(out.with_suffix(".txt"), "\n".join(lines + [_line(r) for r in results] + summary) + "\n",
                          MPI.COMM_SELF)
        atomic_write_text(out.with_suffix(".json"), json.dumps({"header": lines, "records": results,
                                                                "summary": summary}, indent=2) + "\n",
                          MPI.COMM_SELF)


if __name__ == "__main__":
    main()
