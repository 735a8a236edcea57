"""What every benchmark script prints and keeps: a header naming the command, date, commit, machine, load and
dolfinx version; the lines it says; OUT.txt and OUT.json written together at the end."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path


class Report:
    def __init__(self, ranks: int = 1):
        from liverfx import _compat
        from liverfx.provenance import git_commit

        self.lines: list[str] = []
        command = " ".join(["benchmarks/" + Path(sys.argv[0]).name, *sys.argv[1:]])
        self.say(f"# {command}")
        self.say(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, commit {git_commit() or 'unknown'}, "
                 f"{platform.node()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}, "
                 f"dolfinx {_compat.DOLFINX_VERSION}, {ranks} rank(s), "
                 f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")

    def say(self, text: str = "") -> None:
        print(text, flush=True)
        self.lines.append(text)

    def write(self, out: Path | None, figures, dated_name: str | None = None) -> None:
        """OUT.txt (the lines said) and OUT.json (``figures``), when ``out`` is given; an existing folder given
        as ``out`` with a ``dated_name`` holds them as DATED_NAME-YYYY-MM-DD.txt and .json."""
        if out is None:
            return
        from mpi4py import MPI

        from liverfx.io import atomic_write_text

        if dated_name is not None and out.is_dir():
            out = out / f"{dated_name}-{time.strftime('%Y-%m-%d', time.gmtime())}"
        out.parent.mkdir(parents=True, exist_ok=True)
        # a Report is one process's (the benchmark's parent, or rank 0): the files are written by it alone
        # a stem may hold dots (a refine size): only a .txt or .json given is the suffix
        stem = out.with_suffix("") if out.suffix in (".txt", ".json") else out
        atomic_write_text(stem.with_name(stem.name + ".txt"), "\n".join(self.lines) + "\n", MPI.COMM_SELF)
        atomic_write_text(stem.with_name(stem.name + ".json"), json.dumps(figures, indent=1), MPI.COMM_SELF)
