"""Result files written atomically: a reader (or a crash) never sees a half-written CSV or JSON."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from pathlib import Path

from mpi4py import MPI

from liverfx.parallel import on_root


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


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
            # mkstemp's file is private (0600); a result is as readable as any file the user makes
            os.chmod(temporary, 0o666 & ~_umask())
            os.replace(temporary, path)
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
