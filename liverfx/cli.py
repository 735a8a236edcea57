"""The ``liverfx`` command."""

from __future__ import annotations

import argparse
import json
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="liverfx", description="needle insertion into liver tissue (dolfinx)")
    commands = parser.add_subparsers(dest="command", required=True)
    verify = commands.add_parser("verify", help="run the verified problem (Lame thick cylinder) and print errors")
    verify.add_argument("--mesh-size-mm", type=float, default=1.0)
    commands.add_parser("version", help="print liverfx and dolfinx versions")
    args = parser.parse_args(argv)

    if args.command == "version":
        import liverfx
        from liverfx import _compat
        print(f"liverfx {liverfx.__version__}, dolfinx {_compat.DOLFINX_VERSION}")
        return 0
    if args.command == "verify":
        from mpi4py import MPI

        from liverfx.verification import thick_cylinder
        results = [thick_cylinder(mode, mesh_size_mm=args.mesh_size_mm).as_dict()
                   for mode in ("plane_strain", "axisymmetric")]
        if MPI.COMM_WORLD.rank == 0:
            json.dump(results, sys.stdout, indent=2)
            print()
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())
