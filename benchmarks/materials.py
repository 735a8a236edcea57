"""Benchmark of the constitutive laws: Newton iterations, cost per iteration, compilation, history cost.

    .venv/bin/python benchmarks/materials.py [--quick]

Problem: the smooth-punch indentation of a 10 x 10 mm block (axisymmetric; plane stress, 20 mm thick, for the
fractional law) with P2 displacements, 1.5 mm deep in 4 steps. Prints, per law and mesh size: Newton iterations
per step, ms per Newton iteration split into assembly (residual + Jacobian), linear solve + Python overhead, and
the form compilation time of the first build (a JIT cache hit if the forms were compiled before: delete
~/.cache/fenics to see the cold figure). For the fractional law, also the wall time of step 2000 over step 100
for each history store (goal for the fast store: at most 1.2) and the history memory per quadrature point.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from mpi4py import MPI

import liverfx.forms
from liverfx import _compat
from liverfx.geometry import groups, rectangle
from liverfx.materials.fractional import KobayashiFractional
from liverfx.materials.presets import preset
from liverfx.problem import SolidProblem
from liverfx.solve.stepper import Stepper


def build(law, mode, mesh_size_mm):
    tagged = rectangle(0.0, 0.0, 10.0, 10.0, mesh_size_mm)
    problem = SolidProblem(tagged, mode, law, degree=2, thickness_mm=20.0)
    problem.fix(groups.LEFT, 0)
    problem.fix(groups.BOTTOM, 0)
    problem.fix(groups.BOTTOM, 1)
    profile = problem.prescribe(groups.TOP, 1)
    depth = {"value": 0.0}

    def loads(t):
        profile.interpolate(lambda x: -depth["value"] * np.exp(-(x[0] / 3.0) ** 2))

    compile_before = liverfx.forms.compile_seconds["total"]
    stepper = Stepper(problem, update_loads=loads)
    return problem, stepper, depth, liverfx.forms.compile_seconds["total"] - compile_before


def indentation(law, mode, mesh_size_mm, steps=4):
    problem, stepper, depth, compile_s = build(law, mode, mesh_size_mm)
    for i in range(1, steps + 1):
        depth["value"] = 1.5 * i / steps
        stepper.step_to(float(i))
    timings = stepper.solver.timings
    its = max(timings.newton_iterations, 1)
    dofs = problem.dofs
    return dict(dofs=dofs, its_per_step=timings.newton_iterations / steps,
                assembly_ms=1e3 * (timings.residual_assembly + timings.jacobian_assembly) / its,
                solve_ms=1e3 * timings.linear_solve_and_overhead / its, compile_s=compile_s)


def history_cost(store, steps, mesh_size_mm):
    law = KobayashiFractional(history=store, history_max_time_s=steps * 0.01 + 1.0, history_min_step_s=0.005,
                              E0_Pa=2600.0, eps0=0.15, a_eps=45000.0, k=0.1, poisson=0.49)
    problem, stepper, depth, _ = build(law, "plane_stress", mesh_size_mm)
    wall = []
    for i in range(1, steps + 1):
        depth["value"] = 1.0 * min(i / 50, 1.0)
        start = time.perf_counter()
        stepper.step_to(0.01 * i)
        wall.append(time.perf_counter() - start)
    history = np.array(problem.state.history_seconds)
    wall = np.array(wall)

    def around(values, step):  # median of 21 steps around ``step`` (1-based): single steps are noisy
        return float(np.median(values[step - 11:step + 10]))

    points = problem.store.values(problem.state.previous_strain).shape[0]
    return (around(wall, 100), around(wall, steps), around(history, 100), around(history, steps),
            problem.state.history.memory_bytes_per_point, points)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller meshes and 400 history steps")
    args = parser.parse_args()
    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    say(f"machine: {platform.node()}, {os.cpu_count()} cores, {comm.size} rank(s), dolfinx {_compat.DOLFINX_VERSION}")
    sizes = (2.0, 1.0) if args.quick else (1.0, 0.5)
    laws = [("kobayashi elastic (eq. 12)", lambda: preset("kobayashi2009.table1a").elastic_law(), "plane_stress"),
            ("neo_hookean", lambda: _neo(), "axisymmetric"),
            ("mooney_rivlin_5", lambda: preset("gokgol2012.animal1", viscous=False), "axisymmetric"),
            ("mooney_rivlin_5 + prony", lambda: preset("gokgol2012.animal1"), "axisymmetric"),
            ("kobayashi (full)", lambda: _kobayashi("full"), "plane_stress"),
            ("kobayashi (fast)", lambda: _kobayashi("fast"), "plane_stress")]
    say(f"\n{'law':<26}{'h mm':>6}{'dofs':>8}{'its/step':>10}{'assembly ms/it':>16}{'solve+py ms/it':>16}"
        f"{'compile s':>11}")
    for name, make, mode in laws:
        for h in sizes:
            r = indentation(make(), mode, h)
            say(f"{name:<26}{h:>6}{r['dofs']:>8}{r['its_per_step']:>10.1f}{r['assembly_ms']:>16.2f}"
                f"{r['solve_ms']:>16.2f}{r['compile_s']:>11.2f}")
    steps = 400 if args.quick else 2000
    say(f"\nfractional history, step {steps} vs step 100 (median of 21 steps each), mesh 2 mm:")
    say("  (whole step = solve + history; history = the store's prepare + commit alone)")
    for store in ("full", "fast"):
        early, late, h_early, h_late, memory, points = history_cost(store, steps, 2.0)
        say(f"  {store:<5} whole step {1e3 * early:6.2f} -> {1e3 * late:6.2f} ms (ratio {late / early:5.2f});"
            f" history {1e3 * h_early:6.3f} -> {1e3 * h_late:6.3f} ms (ratio {h_late / h_early:5.2f});"
            f" memory {memory:7.0f} B per quadrature point ({points} points)")
    say(f"\ntotal form compilation in this run: {liverfx.forms.compile_seconds['total']:.1f} s")


def _neo():
    from liverfx.materials.hyperelastic import NeoHookean
    return NeoHookean(shear_modulus_Pa=1668.8, bulk_modulus_Pa=166880.0)


def _kobayashi(store):
    return KobayashiFractional(history=store, history_max_time_s=10.0, history_min_step_s=0.1,
                               E0_Pa=2600.0, eps0=0.15, a_eps=45000.0, k=0.1, poisson=0.49)


if __name__ == "__main__":
    main()
