"""Where a result came from: the versions, the checkout and the command line that made it, kept with every run's
results (``summary.json``'s ``provenance``) so that a colleague can tell which code produced a figure."""

from __future__ import annotations

import functools
import platform
import subprocess
import sys
from pathlib import Path

#: The folder holding the liverfx package: a git checkout when liverfx runs from one.
CHECKOUT = Path(__file__).resolve().parents[1]


@functools.cache
def versions() -> dict[str, str]:
    """liverfx's version and those of the libraries its answers depend on."""
    import dolfinx
    import gmsh
    import numpy
    import petsc4py
    from petsc4py import PETSc

    import liverfx

    return {"liverfx": liverfx.__version__, "dolfinx": dolfinx.__version__,
            "petsc": ".".join(str(part) for part in PETSc.Sys.getVersion()), "petsc4py": petsc4py.__version__,
            "gmsh": gmsh.__version__, "numpy": numpy.__version__, "python": platform.python_version()}


@functools.cache
def git_commit() -> str | None:
    """The checkout's commit, ending in ``-dirty`` when tracked files differ from it; None when liverfx does not
    run from a git checkout (an installed package, the Docker image) or git cannot read it."""
    if not (CHECKOUT / ".git").exists():
        return None
    try:
        def git(*arguments):
            return subprocess.run(["git", "-C", str(CHECKOUT), *arguments], capture_output=True, text=True,
                                  timeout=30, check=True).stdout.strip()
        head = git("rev-parse", "HEAD")
        changed = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("-dirty" if changed else "")


def provenance(comm=None) -> dict:
    """{"versions", "git_commit", "command"}, taken on rank 0 and shared with every rank."""
    from mpi4py import MPI

    comm = comm or MPI.COMM_WORLD
    found = {"versions": versions(), "git_commit": git_commit(), "command": list(sys.argv)} if comm.rank == 0 else None
    return comm.bcast(found, root=0)
