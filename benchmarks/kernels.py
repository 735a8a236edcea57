"""Benchmark of the assembly kernels: the Jacobian and residual of each law, against linear elasticity's.

    .venv/bin/python benchmarks/kernels.py [--sizes-mm 0.5 0.25] [--repeats 30] [--out benchmarks/results/kernels-DATE]

Issue 13's figure 2 ("Mooney-Rivlin Jacobian assembly at most 3 times linear elasticity's, on the same mesh and
element"). Problem: a 10 x 10 mm axisymmetric block, P2 displacement, the problems' default quadrature degree,
at a smooth deformation with J > 0 everywhere. Laws: linear elasticity, neo-Hookean, Gokgol's animal #1
Mooney-Rivlin 5 (Table 3) and the same with its Prony series. Each figure is the median of ``--repeats``
assemblies into an existing matrix or vector (matrix insertion included, form compilation and sparsity apart).

Each set of C compiler flags runs in a child process of its own (the flags enter the JIT through
``LIVERFX_JIT_CFLAGS``, and each set has its own cache entries): liverfx's default (``liverfx.forms.JIT_CFLAGS``)
and dolfinx's (``-O2 -g0``). The children also report the assembled matrix's and vector's norms: equal norms
do not prove equal entries, but a set of flags that changed the numbers would almost surely show.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from _problems import run_child

DOLFINX_CFLAGS = "-O2 -g0"
LAWS = ("linear_elastic", "neo_hookean", "mooney_rivlin_5", "mooney_rivlin_5 + prony")


def make_law(name):
    from liverfx.materials.hyperelastic import LinearElastic, NeoHookean
    from liverfx.materials.presets import preset

    if name == "linear_elastic":
        return LinearElastic(E_Pa=5000.0, poisson=0.49)
    if name == "neo_hookean":
        return NeoHookean(shear_modulus_Pa=1668.8, bulk_modulus_Pa=166880.0)
    if name == "mooney_rivlin_5":
        return preset("gokgol2012.animal1", viscous=False)
    return preset("gokgol2012.animal1")


def child(sizes_mm, repeats):
    """Runs in the child: one JSON line per law and mesh size."""
    import dolfinx.fem.petsc
    import numpy as np
    import ufl

    from liverfx import forms
    from liverfx.geometry import rectangle
    from liverfx.problem import SolidProblem

    for size in sizes_mm:
        tagged = rectangle(0.0, 0.0, 10.0, 10.0, size)
        for name in LAWS:
            problem = SolidProblem(tagged, "axisymmetric", make_law(name), degree=2)
            # a smooth field, the same on every partition: radial bulge and axial compression of a few per cent
            problem.unknown.interpolate(lambda x: np.vstack([0.02 * x[0] * (1.0 - x[1] / 20.0), -0.03 * x[1]]))
            residual = problem.residual()
            jacobian = ufl.derivative(residual, problem.unknown, ufl.TrialFunction(problem.space))
            start = time.perf_counter()
            a, r = forms.compile_form(jacobian, label="J"), forms.compile_form(residual, label="R")
            compile_s = time.perf_counter() - start
            A = dolfinx.fem.petsc.create_matrix(a)
            b = dolfinx.fem.petsc.create_vector(r)
            jacobian_s, residual_s = [], []
            for _ in range(repeats):
                A.zeroEntries()
                start = time.perf_counter()
                dolfinx.fem.petsc.assemble_matrix(A, a)
                A.assemble()
                jacobian_s.append(time.perf_counter() - start)
                with b.localForm() as local:
                    local.set(0.0)
                start = time.perf_counter()
                dolfinx.fem.petsc.assemble_vector(b, r)
                residual_s.append(time.perf_counter() - start)
            print(json.dumps({"law": name, "size_mm": size, "dofs": problem.dofs,
                              "cells": tagged.mesh.topology.index_map(2).size_global,
                              "jacobian_ms": 1e3 * float(np.median(jacobian_s)),
                              "jacobian_best_ms": 1e3 * float(np.min(jacobian_s)),
                              "residual_ms": 1e3 * float(np.median(residual_s)), "compile_s": compile_s,
                              "matrix_norm": A.norm(), "vector_norm": b.norm()}), flush=True)


def measure(flags, sizes_mm, repeats):
    command = [sys.executable, __file__, "--child", "--repeats", str(repeats), "--sizes-mm", *map(str, sizes_mm)]
    return run_child(command, f"kernels.py: the child with LIVERFX_JIT_CFLAGS={flags!r}",
                     env={"LIVERFX_JIT_CFLAGS": flags})


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes-mm", type=float, nargs="+", default=[0.5, 0.25])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--out", type=Path, help="write OUT.txt and OUT.json")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.sizes_mm, args.repeats)
        return

    from _report import Report

    from liverfx.forms import JIT_CFLAGS

    report = Report()
    say = report.say
    variants = {"liverfx": JIT_CFLAGS, "dolfinx": DOLFINX_CFLAGS}
    results = {label: measure(flags, args.sizes_mm, args.repeats) for label, flags in variants.items()}
    say(f"\nflags: liverfx = {JIT_CFLAGS!r}, dolfinx = {DOLFINX_CFLAGS!r}; median of {args.repeats} assemblies")
    say(f"{'law':<26}{'dofs':>7}{'J ms':>9}{'best':>8}{'R ms':>8}{'J / linear':>11}{'J ms (dolfinx flags)':>22}"
        f"{'speed-up':>10}{'same numbers':>14}")
    goal_ratio = None
    for size in args.sizes_mm:
        rows = {flags: {row["law"]: row for row in results[flags] if row["size_mm"] == size} for flags in results}
        linear = rows["liverfx"]["linear_elastic"]["jacobian_ms"]
        for law in LAWS:
            ours, theirs = rows["liverfx"][law], rows["dolfinx"][law]
            same = (ours["matrix_norm"] == theirs["matrix_norm"] and ours["vector_norm"] == theirs["vector_norm"])
            ratio = ours["jacobian_ms"] / linear
            if law == "mooney_rivlin_5":
                goal_ratio = ratio
            say(f"{law:<26}{ours['dofs']:>7}{ours['jacobian_ms']:>9.2f}{ours['jacobian_best_ms']:>8.2f}"
                f"{ours['residual_ms']:>8.2f}{ratio:>11.2f}"
                f"{theirs['jacobian_ms']:>22.2f}{theirs['jacobian_ms'] / ours['jacobian_ms']:>10.2f}"
                f"{'yes' if same else 'NO':>14}")
    # the goal is read on the last size given (the finest, when the sizes are given coarse to fine)
    verdict = "met" if goal_ratio <= 3.0 else f"missed by {goal_ratio / 3.0:.2f}x"
    say(f"\ngoal: the Mooney-Rivlin 5 Jacobian at most 3 x linear elasticity's (last mesh): {goal_ratio:.2f} x, "
        f"{verdict}")
    say("J ms, R ms: medians; best: the fastest Jacobian assembly (the least disturbed by other load); J / linear "
        "from the medians")
    say("'same numbers': the matrix's and vector's norms agree bit for bit between the two sets of flags")
    report.write(args.out, {"flags": variants, "results": results})

if __name__ == "__main__":
    main()
