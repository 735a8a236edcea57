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

from mpi4py import MPI

from liverfx.io import write_json
from liverfx.verification import plane_crack_penetration

def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=float, nargs="+", default=[1.0, 0.5, 0.25])
    parser.add_argument("--depth-mm", type=float, default=12.0)
    parser.add_argument("--steps", type=int, default=48)
    parser.add_argument("--increment-mm", type=float, default=1.0)
    parser.add_argument("--tip-radius-mm", type=float, default=0.0, help="rounded needle tip (0: sharp)")
    parser.add_argument("--penalty-smoothing-mm", type=float, default=0.02, help="C1 penalty over this penetration")
    parser.add_argument("--out", default=None, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    say = print if MPI.COMM_WORLD.rank == 0 else (lambda *a, **k: None)
    say(f"plane crack convergence: depth {args.depth_mm} mm in {args.steps} steps, crack increment "
        f"{args.increment_mm} mm, {MPI.COMM_WORLD.size} rank(s)")
    say(f"{'h mm':>6}{'dofs':>8}{'peak N':>9}{'rupture mm':>11}{'mean pen N':>11}{'/ J t':>7}{'balance':>10}"
        f"{'wall s':>8}")
    results = []
    for size in args.sizes:
        r = plane_crack_penetration(size, depth_mm=args.depth_mm, steps=args.steps, increment_mm=args.increment_mm,
                                    tip_radius_mm=args.tip_radius_mm, penalty_smoothing_mm=args.penalty_smoothing_mm)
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
