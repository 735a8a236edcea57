"""Benchmark of the model-discrepancy workflow (liverfx.analysis.discrepancy): how often it names the hidden effect.

    .venv/bin/python benchmarks/discrepancy.py [--records N] [--controls N] [--noisy N] [--quick]

For each effect of the catalogue, ``--records`` synthetic records (default 10) at 1 % noise and ``--noisy``
(default 3) at 5 %, each made by the model with the effect, its parameters drawn at random within the ranges
below but large enough to matter (the effect changes the noise-free record by at least 5 times the noise RMSE;
smaller draws are drawn again), and ``--controls`` (default 10) negative controls, records of the base model
itself, at 1 % (and ``--noisy`` at 5 %). Each record is diagnosed from the base model. Prints the confusion matrix
(true effect against what was named), the naming accuracy (goal >= 95 % at 1 % noise), the false-positive rate
of the controls, and the time and forward runs per diagnosis; ``--out`` keeps the text and a JSON beside it.

The experiments are those of ``tests/test_discrepancy.py``: the coarse smooth punch (640 dofs, 24 steps) ramped
and held; a soft inclusion, which one punch record cannot show, is diagnosed from two records of the same tissue
under punches of 3 and 10 mm radius (and so is its control, ``nothing_two_widths``). The needle's effect in the
catalogue, shaft friction, is not benchmarked yet: one diagnosis of a coarse needle took 965 s and 108 forward
runs, and did not name it (the README's catalogue says why). Puncture is not in the catalogue.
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
from liverfx.analysis.discrepancy import diagnose
from liverfx.io import atomic_write_text
from liverfx.model import prepare
from liverfx.provenance import git_commit
from liverfx.demos.discrepancy import LINEAR_ELASTIC, NO_HIGHER_TERMS, experiment as punch, fractional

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


def _two_widths():
    return [punch(6.0, 10.0, **NO_HIGHER_TERMS, **{"tool.radius_mm": radius}) for radius in (3.0, 10.0)]


#: true effect -> (the base model's scenarios, one per record, and a random draw of the changes that hide the
#: effect in them)
CASES = {
    "viscoelastic_relaxation": (lambda: [punch(2.0, 5.0)], _relaxation),
    "fractional_creep": (lambda: [punch(2.0, 5.0, **LINEAR_ELASTIC)], _fractional_creep),
    "strain_stiffening": (lambda: [punch(6.0, 10.0, **NO_HIGHER_TERMS)], _stiffening),
    "soft_inclusion": (_two_widths, _soft_inclusion),
    "nothing": (lambda: [punch(4.0, 8.0, **NO_HIGHER_TERMS)], lambda rng: {}),
    "nothing_two_widths": (_two_widths, lambda rng: {}),
}


def one_experiment(effect: str, noise_fraction: float, rng, seed: int):
    """(pairs (base scenario, record), their noises, the drawn changes, effect size in noise RMSEs, the largest
    over the records): drawn again until the effect matters."""
    make_bases, draw = CASES[effect]
    bases = make_bases()
    clean_bases = [prepare(base.with_changes({"loading.steps": 96})).evaluate().force_N for base in bases]
    for _ in range(20):
        changes = draw(rng)
        size = 0.0
        if changes:  # judged on the noise-free records first: a draw too small costs runs, not a diagnosis
            for base, clean_base in zip(bases, clean_bases):
                clean = prepare(base.with_changes({**changes, "loading.steps": 96})).evaluate().force_N
                size = max(size, float(np.sqrt(np.mean((clean - clean_base) ** 2)))
                           / (noise_fraction * np.max(np.abs(clean))))
            if size < MIN_EFFECT_NOISES:
                continue
        pairs, noises = [], []
        for index, base in enumerate(bases):
            record, noise = synthetic_record(base.with_changes(changes), noise_fraction=noise_fraction,
                                             seed=seed + 1000 * index, tare=2e-3,
                                             source=f"{effect}-{seed}-{index}.csv")
            pairs.append((base, record))
            noises.append(noise)
        return pairs, noises, changes, size
    raise RuntimeError(f"{effect}: no draw in 20 changed the record by {MIN_EFFECT_NOISES} noise levels")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--records", type=int, default=10, help="records per effect at 1 %% noise (default 10)")
    parser.add_argument("--controls", type=int, default=10, help="negative controls at 1 %% noise (default 10)")
    parser.add_argument("--noisy", type=int, default=3, help="records per case at 5 %% noise (default 3)")
    parser.add_argument("--quick", action="store_true", help="one record per case at 1 %% (a smoke test)")
    parser.add_argument("--out", default=None, help="write the text and JSON here (benchmarks/results/...)")
    args = parser.parse_args()
    if args.quick:
        args.records, args.controls, args.noisy = 1, 1, 0
    rng = np.random.default_rng(2026)
    plan = [(effect, 0.01, args.controls if effect.startswith("nothing") else args.records) for effect in CASES]
    plan += [(effect, 0.05, args.noisy) for effect in CASES]
    commit = git_commit() or "unknown"  # None without git (the Docker image)
    lines = [f"benchmarks/discrepancy.py --records {args.records} --controls {args.controls} --noisy {args.noisy}, "
             f"commit {commit}",
             f"machine: {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, dolfinx "
             f"{__import__('dolfinx').__version__}, {MPI.COMM_WORLD.size} rank(s)"]
    say = (lambda text: print(text, flush=True)) if MPI.COMM_WORLD.rank == 0 else (lambda text: None)
    for line in lines:
        say(line)
    results, seed = [], 0
    for effect, noise_fraction, count in plan:
        for _ in range(count):
            seed += 1
            pairs, noises, changes, size = one_experiment(effect, noise_fraction, rng, seed)
            start = time.perf_counter()
            diagnosis = diagnose(pairs)
            seconds = time.perf_counter() - start
            named = sorted(diagnosis.missing_effects)
            truth = [] if effect.startswith("nothing") else [effect]
            final = np.concatenate([band.residual / noise for band, noise in zip(diagnosis.final_fit.records,
                                                                                  noises)])
            row = {"effect": effect, "noise_percent": 100 * noise_fraction, "seed": seed,
                   "changes": {k: v for k, v in changes.items() if v is not None}, "effect_size_noises": size,
                   "named": named, "correct": named == truth,
                   "final_rmse_over_noise": float(np.sqrt(np.mean(final ** 2))),
                   "seconds": seconds, "forward_runs": diagnosis.forward_runs}
            results.append(row)
            say(f"{effect:24s} {100 * noise_fraction:3.0f} % seed {seed:3d}: named {named or 'nothing'}"
                f" ({'right' if row['correct'] else 'WRONG'}), effect {size:.1f} x noise, final RMSE "
                f"{row['final_rmse_over_noise']:.2f} x noise, {seconds:.0f} s, {diagnosis.forward_runs} runs")
    summary = []
    for noise_percent in (1.0, 5.0):
        rows = [r for r in results if r["noise_percent"] == noise_percent]
        if not rows:
            continue
        summary.append(f"at {noise_percent:g} % noise: confusion (true effect: what was named, count)")
        for effect in CASES:
            counts = Counter(" + ".join(r["named"]) or "nothing" for r in rows if r["effect"] == effect)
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
        summary.append(f"  per diagnosis: median {np.median([r['seconds'] for r in rows]):.0f} s, "
                       f"{np.median([r['forward_runs'] for r in rows]):.0f} forward runs")
    for line in summary:
        say(line)
    if args.out:
        out = Path(args.out)
        atomic_write_text(out.with_suffix(".txt"), "\n".join(lines + [
            f"{r['effect']} {r['noise_percent']:g} % seed {r['seed']}: named {r['named']}, effect "
            f"{r['effect_size_noises']:.1f} x noise, {r['seconds']:.0f} s" for r in results] + summary) + "\n")
        atomic_write_text(out.with_suffix(".json"), json.dumps({"header": lines, "records": results,
                                                                "summary": summary}, indent=2) + "\n")

if __name__ == "__main__":
    main()
