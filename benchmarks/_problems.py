"""Problems more than one benchmark solves, and how a benchmark runs a child process and reads its figures."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: ``demos/mooney_rivlin_smooth_punch.toml``'s mesh sizes (mesh_size_mm, refine_size_mm), scaled by a mesh factor
SMOOTH_PUNCH_SIZES_MM = (2.0, 1.0)
#: Open MPI refuses root without the first two; vader's single-copy mode needs ptrace, which chroots and
#: containers deny; one thread per rank
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_btl_vader_single_copy_mechanism": "none", "OMP_NUM_THREADS": "1"}


def smooth_punch(*, mesh_factor: float = 1.0, steps: int = 12, viscous: bool = False):
    """Issue 13's smooth punch: ``demos/mooney_rivlin_smooth_punch.toml`` with width 5 mm, 6 mm deep in ``steps``
    steps, its mesh sizes times ``mesh_factor``; ``viscous`` adds the preset's Prony series."""
    from liverfx.scenario import Scenario

    changes = {"tool.radius_mm": 5.0, "loading.value": [0.0, 6.0], "loading.steps": steps}
    if mesh_factor != 1.0:
        changes.update({"geometry.mesh_size_mm": SMOOTH_PUNCH_SIZES_MM[0] * mesh_factor,
                        "geometry.refine_size_mm": SMOOTH_PUNCH_SIZES_MM[1] * mesh_factor})
    if viscous:
        changes["material.viscous"] = True
    return Scenario.from_toml(ROOT / "demos/mooney_rivlin_smooth_punch.toml").with_changes(changes)


def run_child(command: list[str], what: str, env: dict | None = None) -> list[dict]:
    """Run ``command`` (with MPI_ENV and ``env`` added to the environment) and return the JSON objects it printed,
    one per line; a child that fails ends the benchmark with ``what`` and the end of its error output."""
    done = subprocess.run(command, env={**os.environ, **MPI_ENV, **(env or {})}, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{what} failed ({' '.join(command)}):\n{done.stderr[-3000:]}")
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
