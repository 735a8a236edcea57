"""Rank-0 work that every rank agrees on: one helper for files, pictures and anything else only rank 0 does.

A rank that raises while the others wait at a collective call (a barrier, a broadcast) hangs the run for ever.
:func:`on_root` runs the work on rank 0 and broadcasts its outcome: every rank returns the result, or every rank
raises (rank 0 its original exception, the others a RuntimeError quoting it).
"""

from __future__ import annotations

from typing import Callable


def world(comm):
    """``comm``, or COMM_WORLD (mpi4py imported here: a render child process must never initialise MPI)."""
    if comm is not None:
        return comm
    from mpi4py import MPI

    return MPI.COMM_WORLD


def on_root(comm, work: Callable[[], object]):
    """Run ``work`` on rank 0; every rank returns its result or raises (rank 0 the original error)."""
    comm = world(comm)
    result, error = None, None
    if comm.rank == 0:
        try:
            result = work()
        except Exception as exc:  # noqa: BLE001 - re-raised below, on every rank
            error = exc
    message = comm.bcast(None if error is None else f"{type(error).__name__}: {error}", root=0)
    result = comm.bcast(result, root=0)
    if error is not None:
        raise error
    if message is not None:
        raise RuntimeError(f"rank 0 failed: {message}")
    return result
