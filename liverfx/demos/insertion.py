"""# liverfx main demo: needle insertion

Run with ``python -m liverfx.demos.insertion [--out DIR]`` (serially or under ``mpirun -n 2``).

**Status.** The insertion model (contact, crack advance) is built in the insertion issue. Until it lands, this
demo runs liverfx's *verified problem* instead and says so in its output: a thick-walled cylinder under internal
pressure, solved in plane strain and in axisymmetry through the whole chain (gmsh mesh on rank 0, UFL form with
an explicit quadrature degree, PETSc SNES through liverfx's solver) and compared with Lame's closed form.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mpi4py import MPI

from liverfx import _compat
from liverfx.io import write_csv, write_json
from liverfx.verification import thick_cylinder


def parse_arguments(argv=None):
    parser = argparse.ArgumentParser(prog="python -m liverfx.demos.insertion", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/insertion"), help="output folder")
    parser.add_argument("--mesh-size-mm", type=float, default=1.0, help="target element size in mm")
    parser.add_argument("--quick", action="store_true", help="coarse mesh (for tests)")
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_arguments(argv)
    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    mesh_size = 2.0 if args.quick else args.mesh_size_mm
    start = time.perf_counter()
    say("liverfx insertion demo -- NOTE: the insertion model is not built yet; running the verified problem")
    say("(thick-walled cylinder under internal pressure vs. Lame's solution) through the same solver chain.\n")
    say(f"{'mode':<14}{'dofs':>8}{'u_r(a) FE mm':>15}{'u_r(a) exact':>15}{'rel. L2 error':>15}{'Newton':>8}")
    rows, cases = [], {}
    for mode in ("plane_strain", "axisymmetric"):
        result = thick_cylinder(mode, mesh_size_mm=mesh_size, comm=comm)
        cases[mode] = result.as_dict()
        rows.append([mode, result.dofs, result.inner_displacement_mm, result.inner_displacement_exact_mm,
                     result.relative_l2_error, result.newton_iterations])
        say(f"{mode:<14}{result.dofs:>8}{result.inner_displacement_mm:>15.6f}"
            f"{result.inner_displacement_exact_mm:>15.6f}{result.relative_l2_error:>15.3e}"
            f"{result.newton_iterations:>8}")
    summary = {"demo": "verified problem (insertion model pending)", "cases": cases, "ranks": comm.size,
               "dolfinx_version": _compat.DOLFINX_VERSION, "wall_time_s": time.perf_counter() - start}
    write_csv(args.out / "verification.csv", ["mode", "dofs", "inner_displacement_mm",
                                              "inner_displacement_exact_mm", "relative_l2_error",
                                              "newton_iterations"], rows, comm)
    write_json(args.out / "summary.json", summary, comm)
    say(f"\nwrote {args.out}/verification.csv and {args.out}/summary.json ({summary['wall_time_s']:.1f} s, "
        f"{comm.size} rank(s), dolfinx {_compat.DOLFINX_VERSION})")
    return summary


if __name__ == "__main__":
    main()
