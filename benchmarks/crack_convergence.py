"""Mesh convergence of the plane crack model: peak force, rupture depth and mean penetration force.

A 2 mm Gokgol needle (a 12 degree wedge in the plane) is pushed 12 mm into a half slab (20 x 16 mm, 20 mm thick,
plane strain, neo-Hookean 20 kPa, frictionless) whose symmetry line is the crack path; J = 110 J/m^2 and the
crack advances in increments of ``--increment-mm``. The path is refined to h = 1, 0.5, 0.25 mm (``--sizes``).

Printed per mesh: dofs, peak force (before the first release), rupture depth, mean penetration force (over the
depths at least 2 mm past rupture), its ratio to J x thickness (the fracture energy per unit advance, which a
frictionless elastic steady penetration must approach), the worst energy-balance error and the wall time; then
the relative changes between successive meshes. The acceptance figure is the change between the two finest
meshes (goal: below 5 % for both forces).

    .venv/bin/python benchmarks/crack_convergence.py [--sizes 1 0.5 0.25] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from mpi4py import MPI

from liverfx.drivers.insertion import ContactInsertion, CrackSpec, ToolPath
from liverfx.geometry.slab import plane_slab
from liverfx.geometry.tools import Needle
from liverfx.io import write_json
from liverfx.materials.hyperelastic import NeoHookean

THICKNESS_MM, TOUGHNESS_J_M2 = 20.0, 110.0


def penetrate(size_mm: float, *, depth_mm: float, steps: int, increment_mm: float, comm=MPI.COMM_WORLD) -> dict:
    tagged = plane_slab(20.0, 16.0, mesh_size_mm=2.0, refine_size_mm=size_mm, refine_depth_mm=14.0, half=True,
                        comm=comm)
    run = ContactInsertion(tagged, mode="plane_strain", law=NeoHookean(shear_modulus_Pa=20000.0, bulk_modulus_Pa=2e6),
                           tool=Needle.gokgol(2.0), surface_y_mm=16.0, contact_groups=["front", "symmetry"],
                           fixed=[("rear", 0), ("rear", 1)],
                           crack=CrackSpec("symmetry", TOUGHNESS_J_M2, THICKNESS_MM, increment_mm=increment_mm),
                           symmetry_factor=2.0, thickness_mm=THICKNESS_MM, penalty_factor=1000.0,
                           solver_options={"snes_linesearch_type": "bt"})
    start = time.perf_counter()
    rows = run.run(ToolPath((0.0, depth_mm), (0.0, depth_mm)), np.linspace(0.0, depth_mm, steps + 1)[1:])
    wall = time.perf_counter() - start
    force = np.array([r["force_N"] for r in rows])
    depth = np.array([r["depth_mm"] for r in rows])
    released = np.array([r["released_nodes"] for r in rows])
    if not released.any():
        raise RuntimeError(f"h = {size_mm} mm: no rupture within {depth_mm} mm")
    first = int(np.argmax(released > 0))
    steady = depth >= depth[first] + 2.0
    return {"size_mm": size_mm,
            "dofs": run.problem.space.dofmap.index_map.size_global * run.problem.space.dofmap.index_map_bs,
            "peak_force_N": float(force[:first].max()), "rupture_depth_mm": float(depth[first - 1]),
            "mean_penetration_force_N": float(force[steady].mean()),
            "fracture_force_N": TOUGHNESS_J_M2 * 1e-3 * THICKNESS_MM,
            "energy_balance_max_rel_error": float(max(r["energy_balance_rel_error"] for r in rows[1:])),
            "crack_length_mm": rows[-1]["crack_length_mm"], "wall_time_s": wall, "rows": len(rows)}


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=float, nargs="+", default=[1.0, 0.5, 0.25])
    parser.add_argument("--depth-mm", type=float, default=12.0)
    parser.add_argument("--steps", type=int, default=48)
    parser.add_argument("--increment-mm", type=float, default=1.0)
    parser.add_argument("--out", default=None, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    say = print if MPI.COMM_WORLD.rank == 0 else (lambda *a, **k: None)
    say(f"plane crack convergence: depth {args.depth_mm} mm in {args.steps} steps, crack increment "
        f"{args.increment_mm} mm, {MPI.COMM_WORLD.size} rank(s)")
    say(f"{'h mm':>6}{'dofs':>8}{'peak N':>9}{'rupture mm':>11}{'mean pen N':>11}{'/ J t':>7}{'balance':>10}"
        f"{'wall s':>8}")
    results = []
    for size in args.sizes:
        r = penetrate(size, depth_mm=args.depth_mm, steps=args.steps, increment_mm=args.increment_mm)
        results.append(r)
        say(f"{size:6.3g}{r['dofs']:8d}{r['peak_force_N']:9.4f}{r['rupture_depth_mm']:11.3f}"
            f"{r['mean_penetration_force_N']:11.4f}{r['mean_penetration_force_N'] / r['fracture_force_N']:7.3f}"
            f"{r['energy_balance_max_rel_error']:10.2e}{r['wall_time_s']:8.1f}")
    for coarse, fine in zip(results, results[1:]):
        peak = abs(fine["peak_force_N"] / coarse["peak_force_N"] - 1)
        mean = abs(fine["mean_penetration_force_N"] / coarse["mean_penetration_force_N"] - 1)
        say(f"h {coarse['size_mm']:g} -> {fine['size_mm']:g}: peak changes {100 * peak:.1f} %, mean penetration "
            f"force {100 * mean:.1f} % (goal for the two finest: < 5 %)")
    if args.out:
        write_json(args.out, {"arguments": vars(args), "results": results}, MPI.COMM_WORLD)
    return results


if __name__ == "__main__":
    main()
