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

    def write(self, out: Path | None, figures) -> None:
        """OUT.txt (the lines said) and OUT.json (``figures``), when ``out`` is given."""
        if out is None:
            return
        out.parent.mkdir(parents=True, exist_ok=True)
        out.with_suffix(".txt").write_text("\n".join(self.lines) + "\n")
        out.with_suffix(".json").write_text(json.dumps(figures, indent=1))
