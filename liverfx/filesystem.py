"""Putting a finished file in place. No MPI here: the off-screen render child (:mod:`liverfx.viz`) runs in a
process of its own, where importing mpi4py would start an MPI that its parent's mpirun does not know."""

from __future__ import annotations

import os
from pathlib import Path


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: The process's umask, read once at import (reading it means setting it, which is not thread-safe).
UMASK = _read_umask()


def publish(temporary: str | Path, path: str | Path) -> None:
    """Rename a finished temporary file over ``path`` with the permissions any file the user makes gets
    (mkstemp's file is private, 0600, and a colleague could not read the results)."""
    os.chmod(temporary, 0o666 & ~UMASK)
    os.replace(temporary, path)
