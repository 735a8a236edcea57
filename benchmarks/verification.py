"""Figures of the plane crack verification problems (liverfx.verification), written to a JSON file.

The file is the reference of the regression tests in tests/test_insertion.py and tests/test_needle_trend.py:
the default cases those tests run (``plane_crack_penetration(1.0)``, ``needle_size_penetration_slope(2.0)`` and
``(4.0)``) and, with ``--rounded-tip``, a rounded, smoothed variant of the first (not run by the tests).

    .venv/bin/python benchmarks/verification.py --out benchmarks/results/verification-DATE.json [--rounded-tip]
"""

from __future__ import annotations

import argparse
import sys

import dolfinx
from mpi4py import MPI

from liverfx.io import write_json
from liverfx.provenance import git_commit
from liverfx.verification import needle_size_penetration_slope, plane_crack_penetration

ROUNDED_TIP = {"tip_radius_mm": 0.05, "penalty_smoothing_mm": 0.02}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="JSON file to write")
    parser.add_argument("--rounded-tip", action="store_true",
                        help=f"also plane_crack_penetration(1.0, {', '.join(f'{k}={v}' for k, v in ROUNDED_TIP.items())})")
    args = parser.parse_args(argv)
    commit = git_commit() or "unknown"  # None without git (the Docker image)
    plane = {"1.0": plane_crack_penetration(1.0)}
    if args.rounded_tip:
        plane["1.0 rounded tip"] = {"options": ROUNDED_TIP, **plane_crack_penetration(1.0, **ROUNDED_TIP)}
    figures = {"command": " ".join(["benchmarks/verification.py", *(argv if argv is not None else sys.argv[1:])]),
               "commit": commit, "dolfinx_version": dolfinx.__version__, "ranks": MPI.COMM_WORLD.size,
               "plane_crack_penetration": plane,
               "needle_size_penetration_slope": {str(d): needle_size_penetration_slope(d) for d in (2.0, 4.0)}}
    write_json(args.out, figures, MPI.COMM_WORLD)
    return figures


if __name__ == "__main__":
    main()
