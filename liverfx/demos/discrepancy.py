"""# Which effect is the model missing? A model-discrepancy diagnosis, end to end

Run with ``python -m liverfx.demos.discrepancy [--out DIR]`` serially or under ``mpirun -n 2`` (about two
minutes on 2 cores).

What it illustrates: a researcher indents a liver sample with a smooth punch, ramps to 5 mm in 2 s and holds,
and fits a purely elastic Mooney-Rivlin model. The fit is poor, but *why*? Gokgol (2012) answered by hand, adding
a Prony series because the force relaxed during the hold. Here the workflow answers it from the force record
alone: it splits the record into its ramp and hold, finds that both residuals are structured rather than noise,
scores the catalogue's effects by the shape of that residual, refits the plausible ones, and names the one that
pays for its parameters (BIC, held-out data, whiteness), then shows the gap shrink.

The "measurement" is made here, so that the answer is known: the same punch with one Prony arm (alpha = 0.3,
tau = 1.5 s) hidden in it, sampled 96 times, plus a 2 mN load-cell offset and Gaussian noise of 1 % of the peak
force. The workflow never sees the arm; it starts from the elastic model. To diagnose your own record, replace the
record by ``read_record("your.csv")`` and the scenario by your experiment's TOML, or run
``liverfx diagnose your.csv --scenario your.toml --out DIR``.

Outputs in ``--out``: ``record.csv`` (the synthetic measurement), ``report.md``, ``report.json`` and
``report.png`` (data, base fit, final fit, residuals with the noise band).
"""

# %% [markdown]
# ## The experiment
#
# ``liverfx/demos/discrepancy.toml``: the shipped smooth punch (Gokgol's animal #1 cylinder, radius 30 mm,
# height 40 mm; the top face follows a Gaussian dimple of width 10 mm) on a coarse mesh, so that each of the
# workflow's hundred or so forward runs takes under a second. The base model is its elastic 5-term
# Mooney-Rivlin law.

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mpi4py import MPI

from liverfx.scenario import Scenario

SCENARIO = Path(__file__).with_name("discrepancy.toml")
HIDDEN_ARM = {"material.viscous": None, "material.prony.alpha": [0.3], "material.prony.tau_s": [1.5]}
#: The base model without Mooney-Rivlin's second-order terms (what ``strain_stiffening`` adds back).
NO_HIGHER_TERMS = {"material.C20_Pa": 0.0, "material.C11_Pa": 0.0, "material.C02_Pa": 0.0}
#: A small-strain base (what ``fractional_creep`` extends): Young's modulus 2400 Pa, near the animal's initial
#: 6 (C10 + C01), and Kobayashi's nu.
LINEAR_ELASTIC = {"material": {"model": "linear_elastic", "E_Pa": 2400.0, "poisson": 0.45}}


def fractional(order: float, E0_Pa: float = 2400.0) -> dict:
    """Changes that make the material Kobayashi's law of fractional ``order`` without stiffening (the linear
    elastic base of :data:`LINEAR_ELASTIC` when the order tends to 0)."""
    return {"material": {"model": "kobayashi_fractional", "E0_Pa": E0_Pa, "k": order, "eps0": 0.0, "a_eps": 0.0,
                         "poisson": LINEAR_ELASTIC["material"]["poisson"]}}


def experiment(ramp_s: float = 2.0, depth_mm: float = 5.0, **changes) -> Scenario:
    """The demo's experiment with a ramp to ``depth_mm`` in ``ramp_s``, held to its end (8 s), and ``changes``:
    the one home of the discrepancy tests' and benchmark's experiments too."""
    scenario = Scenario.from_toml(SCENARIO)
    end_s = scenario.loading.time_s[-1]
    return scenario.with_changes({"loading.time_s": [0.0, ramp_s, end_s],
                                  "loading.value": [0.0, depth_mm, depth_mm], **changes})


NEEDLE_SCENARIO = Path(__file__).with_name("insertion_node_release.toml")
#: The needle effects' experiment: the main demo's 2 mm needle, with Gokgol's node release (16 steps, where the
#: cohesive crack takes several solves a step), 6 mm into a 10 x 12 mm block at 4 mm/s, held for
#: 0.5 s, with a low toughness (3 J/m^2: the intact tissue first ruptures at about 4.5 mm), the channel radius
#: held at the demo's 0.286 mm, no friction on the crack faces, and a coarse mesh: 1,104 dofs, 6 to 7 s a run of
#: 16 steps that cuts, 1.3 s one along a cut path.
NEEDLE_SPEED_MM_S, NEEDLE_RAMP_END_S = 4.0, 1.5
NEEDLE_EXPERIMENT = {
    "geometry.radius_mm": 10.0, "geometry.height_mm": 12.0, "geometry.mesh_size_mm": 3.0,
    "geometry.refine_size_mm": 0.75, "geometry.refine_depth_mm": 9.0,
    "loading.time_s": [0.0, NEEDLE_RAMP_END_S, NEEDLE_RAMP_END_S + 0.5],
    "loading.value": [0.0, NEEDLE_SPEED_MM_S * NEEDLE_RAMP_END_S, NEEDLE_SPEED_MM_S * NEEDLE_RAMP_END_S],
    "loading.steps": 16, "fracture.toughness_J_m2": 3.0, "fracture.channel_energy_fraction": None,
    "geometry.channel_radius_mm": 0.286, "tool.friction_coefficient": 0.0, "solver.max_cutbacks": 6,
    "solver.contact.penalty_scale": 100.0}
#: The needle follows a path cut through the whole block (Okamura's second insertion): it punctures nothing.
CUT_THROUGH = {"fracture.precut_mm": 20.0}


def needle_experiment(**changes) -> Scenario:
    """:data:`NEEDLE_EXPERIMENT` with ``changes``: the one home of the needle effects' tests and benchmark
    records."""
    return Scenario.from_toml(NEEDLE_SCENARIO).with_changes({**NEEDLE_EXPERIMENT, **changes})


def say(text: str) -> None:
    if MPI.COMM_WORLD.rank == 0:
        print(text, flush=True)


def run(out: Path, *, seed: int = 3, noise_percent: float = 1.0):
    """The demo: writes ``out``/record.csv and the report, returns the
    :class:`~liverfx.analysis.discrepancy.Diagnosis`."""
    out = Path(out)

    # %% [markdown]
    # ## A record with an effect the model lacks
    #
    # The measured record: the experiment with a Prony arm, run at 96 output steps, plus offset and noise.
    from liverfx.analysis.data import synthetic_record, write_record

    scenario = experiment()
    start = time.perf_counter()
    record, noise_N = synthetic_record(scenario.with_changes(HIDDEN_ARM), noise_fraction=noise_percent / 100,
                                       seed=seed, tare=2e-3, source=str(out / "record.csv"))
    if MPI.COMM_WORLD.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        write_record(out / "record.csv", record)
    say(f"record: {len(record)} samples over {record.time_s[-1]:g} s, noise {noise_N:.3g} N (hidden: a Prony arm "
        f"alpha = {HIDDEN_ARM['material.prony.alpha'][0]}, tau = {HIDDEN_ARM['material.prony.tau_s'][0]} s)")

    # %% [markdown]
    # ## The diagnosis
    #
    # ``diagnose`` fits the elastic model (C10 and the tare), tests the residual phase by phase against the noise
    # it estimates from the record itself, tries the catalogue's effects and names what pays.
    from liverfx.analysis.discrepancy import diagnose

    diagnosis = diagnose(scenario, record)
    say(diagnosis.story())

    # %% [markdown]
    # ## The report
    #
    # report.md is what a person reads first; report.png is the picture of the gap before and after.
    diagnosis.write(out)
    say(f"report -> {out}/report.md, report.json, report.png ({time.perf_counter() - start:.0f} s, "
        f"{diagnosis.forward_runs} forward runs)")
    return diagnosis


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0].lstrip("# "))
    parser.add_argument("--out", default="results/discrepancy", help="output folder (default results/discrepancy)")
    parser.add_argument("--seed", type=int, default=3, help="seed of the measurement noise (default 3)")
    parser.add_argument("--noise-percent", type=float, default=1.0,
                        help="noise as a percentage of the peak force (default 1)")
    args = parser.parse_args(argv)
    if not args.noise_percent > 0:
        parser.error(f"--noise-percent must be positive, got {args.noise_percent}")
    run(Path(args.out), seed=args.seed, noise_percent=args.noise_percent)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
