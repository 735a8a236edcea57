"""``liverfx verify``: the verified problem (Lame's thick cylinder) and its errors."""

from __future__ import annotations

import json
import sys

NAME = "verify"
HELP = "run the verified problem (Lame thick cylinder, plane strain and axisymmetric) and print its errors"
EXAMPLE = "liverfx verify --mesh-size-mm 0.5"


def add_arguments(parser) -> None:
    parser.add_argument("--mesh-size-mm", type=float, default=1.0, help="element size (mm, default 1)")


def handle(args) -> int:
    from mpi4py import MPI

    from liverfx.verification import thick_cylinder

    results = [thick_cylinder(mode, mesh_size_mm=args.mesh_size_mm).as_dict()
               for mode in ("plane_strain", "axisymmetric")]
    if MPI.COMM_WORLD.rank == 0:
        json.dump(results, sys.stdout, indent=2)
        print()
    return 0
