"""The main demo runs end to end (quick) and writes every promised output."""

import csv
import json

import pytest
from mpi4py import MPI

from liverfx.demos import insertion


@pytest.mark.serial
def test_quick_demo_writes_its_outputs(tmp_path):
    summary = insertion.main(["--quick", "--out", str(tmp_path)])
    for name in ("insertion.csv", "summary.json", "force_depth.png", "fields.xdmf"):
        assert (tmp_path / name).stat().st_size > 0, name
    written = json.loads((tmp_path / "summary.json").read_text())
    for key in ("peak_force_N", "puncture_depth_mm", "force_at_max_depth_N", "crack_length_mm",
                "energy_balance_max_rel_error", "steps", "newton_iterations", "wall_time_s", "dofs", "ranks",
                "dolfinx_version", "release_failures", "form_compile_s"):
        assert key in written, key
    assert written["ranks"] == MPI.COMM_WORLD.size
    with open(tmp_path / "insertion.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == summary["steps"] >= 12  # extra rows where steps are split near rupture
    assert float(rows[-1]["depth_mm"]) == pytest.approx(6.0)
    assert float(rows[-1]["force_N"]) > 0
    assert summary["energy_balance_max_rel_error"] < 0.05
