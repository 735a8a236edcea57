"""Result files written atomically: a reader (or a crash) never sees a half-written CSV or JSON."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from pathlib import Path

from mpi4py import MPI

from liverfx.filesystem import publish
from liverfx.parallel import on_root


def atomic_write_text(path: str | Path, text: str, comm=MPI.COMM_WORLD) -> Path:
    """Write ``text`` to ``path`` via a temporary file in the same folder and a rename; rank 0 writes, and a
    failure there (an unwritable folder, a full disk) raises on every rank instead of leaving the others waiting."""
    path = Path(path)

    def write():
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(handle, "w", newline="") as stream:
                stream.write(text)
                stream.flush()
                os.fsync(stream.fileno())
            publish(temporary, path)
        except BaseException:
            Path(temporary).unlink(missing_ok=True)
            raise

    on_root(comm, write)
    return path


def write_json(path: str | Path, data: dict, comm=MPI.COMM_WORLD) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n", comm)


def write_csv(path: str | Path, columns: list[str], rows: list[list], comm=MPI.COMM_WORLD) -> Path:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        if len(row) != len(columns):
            raise ValueError(f"{path}: row has {len(row)} values for {len(columns)} columns {columns}")
        writer.writerow([f"{v:.12g}" if isinstance(v, float) else v for v in row])
    return atomic_write_text(path, buffer.getvalue(), comm)


def write_xdmf_atomically(path: str | Path, comm, write) -> Path:
    """``write(xdmf)`` into an XDMFFile at ``path`` (.xdmf) and its .h5, both under their final names only when
    both are complete: written in a hidden folder beside them (the .xdmf names its .h5 relative to itself) and
    moved into place, the data first, so an .xdmf never names a missing .h5. Collective; a failure on rank 0's
    file work raises on every rank."""
    import shutil

    import dolfinx.io

    path = Path(path)
    staging = path.with_name(f".{path.stem}.partial")

    def prepare():
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)

    def finish():
        for name in (path.with_suffix(".h5").name, path.name):
            publish(staging / name, path.with_name(name))
        shutil.rmtree(staging, ignore_errors=True)

    on_root(comm, prepare)
    with dolfinx.io.XDMFFile(comm, str(staging / path.name), "w") as xdmf:
        write(xdmf)
    comm.barrier()
    on_root(comm, finish)
    return path
