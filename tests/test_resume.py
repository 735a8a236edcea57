"""Resumable runs: a punch or a needle insertion killed in the middle continues from its last checkpoint to the
history of an uninterrupted run (bit for bit on one rank, to round-off on 2), its mesh rebuilt on the ranks that
wrote the checkpoint; a signal (SIGTERM, or SIGUSR1 through mpirun) saves the state and ends the run. Serially
and on 2 ranks."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from liverfx.drivers.run import CHECKPOINT_DIR, run_scenario
from liverfx.scenario import Scenario

#: Gokgol's animal #1 with its Prony series in a small block, a ramp and a hold: the viscous state (the Prony
#: arms' internal variables) must come back with the displacement for the hold to relax as it would have.
VISCOUS_PUNCH = {
    "title": "viscous smooth punch",
    "geometry": {"kind": "axisymmetric_block", "radius_mm": 10.0, "height_mm": 10.0, "mesh_size_mm": 2.5},
    "material": {"preset": "gokgol2012.animal1", "viscous": True},
    "tool": {"kind": "smooth_punch", "radius_mm": 4.0},
    "loading": {"time_s": [0.0, 1.0, 3.0], "value": [0.0, 1.5, 1.5], "steps": 12},
}


def shared(tmp_path) -> Path:
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


def assert_same_history(resumed, whole):
    """Bit for bit on one rank. On 2 ranks to round-off: the uninterrupted run's mesh may have gone to the ranks
    the other way round (SCOTCH numbers its parts differently from one build to the next; a resume rebuilds the
    checkpoint's distribution), and the counts (steps, released nodes, Newton iterations) agree exactly."""
    if MPI.COMM_WORLD.size == 1:
        assert resumed == whole
        return
    assert [list(r) for r in resumed] == [list(r) for r in whole]
    for key in whole[0]:
        values = [[r[key] for r in rows] for rows in (resumed, whole)]
        if isinstance(whole[0][key], int):
            assert values[0] == values[1], key
        else:
            np.testing.assert_allclose(values[0], values[1], rtol=1e-9, atol=1e-12, err_msg=key)


class Killed(BaseException):
    """Stands in for the process dying: nothing after it runs (no outputs, no clean-up; a run writes what it
    computed on any Exception, so this is not one)."""


def test_a_run_killed_after_a_checkpoint_resumes_to_the_uninterrupted_history(tmp_path):
    scenario = Scenario.from_dict(VISCOUS_PUNCH, source="viscous_punch.toml")
    folder = shared(tmp_path)
    whole = run_scenario(scenario, out_dir=folder / "whole", checkpoint_every=0).rows

    def die_at_step_7(row):
        if row["time_s"] > 7 * 0.25 - 1e-9:
            raise Killed

    with pytest.raises(Killed):
        run_scenario(scenario, out_dir=folder / "killed", checkpoint_every=3, progress=die_at_step_7)
    saved = json.loads((folder / "killed" / CHECKPOINT_DIR / "checkpoint.json").read_text())
    assert len(saved["extra"]["rows"]) == 6  # the last checkpoint, after step 6 of 12
    resumed = run_scenario(scenario, out_dir=folder / "killed", checkpoint_every=3, resume=True)
    assert_same_history(resumed.rows, whole)
    assert resumed.summary["status"] == "completed" and resumed.summary["resumed"]
    assert not (folder / "killed" / CHECKPOINT_DIR).exists()  # a completed run keeps no checkpoint


#: A needle in the plane crack model (half slab, 1 mm grid) with Coulomb friction on the opened faces: ruptures
#: at 1.8 mm (in a substep of the interval to 2 mm) and again at 3 mm, so a resume at 2.5 mm needs the crack's front and books, the energy ledger, the
#: release controller's memory and the contact's slip reference as they were.
NEEDLE_IN_SLAB = {
    "title": "needle in a half slab",
    "geometry": {"kind": "plane_slab", "mode": "plane_strain", "width_mm": 20.0, "height_mm": 16.0,
                 "thickness_mm": 20.0, "mesh_size_mm": 1.0, "structured": True, "half": True},
    "material": {"model": "neo_hookean", "shear_modulus_Pa": 20000.0, "bulk_modulus_Pa": 2.0e6},
    "tool": {"kind": "needle", "diameter_mm": 2.0, "friction_coefficient": 0.3},
    "fracture": {"toughness_J_m2": 8.0, "release_substeps": 4},  # 4 instead of 16: half the time, same decisions
    "solver": {"contact": {"penalty_scale": 1000.0}},
    "loading": {"time_s": [0.0, 4.0], "value": [0.0, 4.0], "steps": 8},
}


def test_a_needle_insertion_killed_after_its_rupture_resumes_to_the_uninterrupted_history(tmp_path):
    scenario = Scenario.from_dict(NEEDLE_IN_SLAB, source="needle_in_slab.toml")
    folder = shared(tmp_path)
    whole = run_scenario(scenario, out_dir=folder / "whole", checkpoint_every=0).rows
    released_by = {round(r["time_s"], 1): r["released_nodes"] for r in whole}
    assert 0 < released_by[2.5] < whole[-1]["released_nodes"]  # releases before and after the checkpoint
    assert len(whole) > 8  # and rows of substeps near the first rupture, where no checkpoint is taken

    def die_after_2_5_s(row):
        if row["time_s"] > 2.6:
            raise Killed

    with pytest.raises(Killed):
        run_scenario(scenario, out_dir=folder / "killed", checkpoint_every=1, progress=die_after_2_5_s)
    saved = json.loads((folder / "killed" / CHECKPOINT_DIR / "checkpoint.json").read_text())
    assert saved["extra"]["rows"][-1]["time_s"] == pytest.approx(2.5)
    assert saved["extra"]["driver"]["crack"]["front_index"] > 0
    resumed = run_scenario(scenario, out_dir=folder / "killed", checkpoint_every=1, resume=True)
    assert_same_history(resumed.rows, whole)  # the energies and the release trials too
    assert resumed.summary["status"] == "completed" and resumed.summary["resumed"]


def test_a_resume_refuses_another_scenario_and_a_missing_checkpoint(tmp_path):
    scenario = Scenario.from_dict(VISCOUS_PUNCH, source="viscous_punch.toml")
    folder = shared(tmp_path)
    with pytest.raises(Exception, match=r"checkpoint"):
        run_scenario(scenario, out_dir=folder / "nothing", resume=True)

    def die_at_step_4(row):
        if row["time_s"] > 4 * 0.25 - 1e-9:
            raise Killed

    with pytest.raises(Killed):
        run_scenario(scenario, out_dir=folder / "run", checkpoint_every=2, progress=die_at_step_4)
    other = scenario.with_changes({"material.C10_Pa": 500.0})
    with pytest.raises(ValueError, match=r"the checkpoint is of another scenario than viscous_punch.toml "
                                         r"\(scenario.material.C10_Pa = 417.31 in the checkpoint, 500.0 here"):
        run_scenario(other, out_dir=folder / "run", resume=True)

    # a checkpoint written before a key existed resumes: the key takes its default, as in the run that saved it
    metadata_file = folder / "run" / CHECKPOINT_DIR / "checkpoint.json"
    MPI.COMM_WORLD.barrier()
    if MPI.COMM_WORLD.rank == 0:
        metadata = json.loads(metadata_file.read_text())
        del metadata["extra"]["scenario"]["solver"]["contact"]["penalty_smoothing_mm"]
        metadata_file.write_text(json.dumps(metadata))
    MPI.COMM_WORLD.barrier()
    resumed = run_scenario(scenario, out_dir=folder / "run", resume=True)
    assert resumed.summary["status"] == "completed" and resumed.summary["resumed"]


@pytest.mark.serial  # spawns liverfx run, serially and on 2 ranks
@pytest.mark.parametrize("ranks", [1, 2])
def test_a_signal_saves_the_state_and_liverfx_run_resume_finishes(tmp_path, ranks):
    """The way a cluster's scheduler stops a job: a signal, a checkpoint, exit code 1 with the folder named; then
    ``liverfx run S.toml --resume --out DIR`` on as many ranks, and the same history as a run never stopped. A
    resume on another rank count is refused with exit code 2."""
    scenario_file = tmp_path / "punch.toml"
    long_run = {**VISCOUS_PUNCH, "loading": {**VISCOUS_PUNCH["loading"], "steps": 120}}
    scenario_file.write_text(Scenario.from_dict(long_run, source=str(scenario_file)).to_toml())
    # A pytest-xdist worker inherits the MPI singleton environment of the pytest process that started it (PMIx's
    # and Open MPI's variables): an mpirun started with it believes it runs inside a job and exits 1 silently.
    singleton = ("OMPI_", "PMIX_", "PMI_", "ORTE_", "OPAL_", "PRTE_")
    inherited = {k: v for k, v in os.environ.items() if not k.startswith(singleton)}
    environment = {**inherited, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
                   "OMPI_MCA_btl_vader_single_copy_mechanism": "none", "OMP_NUM_THREADS": "1"}

    def command(out, *options, n=ranks):
        launcher = ["mpirun", "-n", str(n), "--oversubscribe"] if n > 1 else []
        return [*launcher, sys.executable, "-m", "liverfx", "run", str(scenario_file), "--out", str(out),
                "--checkpoint-every", "0", *options]

    out = tmp_path / "stopped"
    job = subprocess.Popen(command(out), env=environment, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "scenario.toml").exists() and job.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)  # written once the model is built, before the first step
    time.sleep(0.5)
    # a scheduler's stop: SIGTERM to a process of its own; mpirun kills its ranks on SIGTERM but forwards SIGUSR1
    job.send_signal(signal.SIGUSR1 if ranks > 1 else signal.SIGTERM)
    _, stderr = job.communicate(timeout=120)
    assert job.returncode == 1, stderr
    assert "stopped by a signal after" in stderr and str(out) in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and 0 < summary["steps"] < 120
    assert summary["checkpoint"]["after_steps"] == summary["steps"]

    other = 3 - ranks
    refused = subprocess.run(command(out, "--resume", n=other), env=environment, capture_output=True, text=True,
                             timeout=300)
    assert refused.returncode == 2 and f"resume it on as many (mpirun -n {ranks})" in refused.stderr
    done = subprocess.run(command(out, "--resume"), env=environment, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    reference = tmp_path / "whole"
    subprocess.run(command(reference), env=environment, capture_output=True, text=True, timeout=300, check=True)
    resumed, whole = (np.loadtxt(folder / "history.csv", delimiter=",", skiprows=1) for folder in (out, reference))
    if ranks == 1:
        assert (out / "history.csv").read_text() == (reference / "history.csv").read_text()
    else:  # two 2-rank runs of one scenario differ in the last digits (MUMPS's parallel round-off)
        np.testing.assert_allclose(resumed, whole, rtol=1e-9, atol=1e-12)


def test_a_cutting_needle_killed_between_its_cuts_resumes_to_the_uninterrupted_history(tmp_path):
    """With [fracture] tip_cuts the steps are split from the push's rate over the last step: a resume needs that
    rate and the last push back, or its cut substeps land elsewhere. Bit for bit on one rank. On 2 ranks the rows'
    times, cuts and forces to round-off, not the Newton iterations: there two uninterrupted runs already differ
    in them (62 and 42 in the step to 4.5 s, measured), a cut's release path halving a substep or not at
    round-off."""
    scenario = Scenario.from_dict({
        **NEEDLE_IN_SLAB, "tool": {"kind": "needle", "diameter_mm": 2.0},
        "fracture": {"toughness_J_m2": 100.0, "release_substeps": 4, "tip_cuts": True},
        "solver": {"contact": {"penalty_scale": 1000.0, "push_held_tissue": True, "penalty_length_mm": 1.0}},
        "loading": {"time_s": [0.0, 6.0], "value": [0.0, 6.0], "steps": 12}}, source="cutting_needle.toml")
    folder = shared(tmp_path)
    whole = run_scenario(scenario, out_dir=folder / "whole", checkpoint_every=0).rows
    cut_times = [r["time_s"] for before, r in zip(whole, whole[1:]) if r["released_nodes"] > before["released_nodes"]]
    assert len(cut_times) >= 2
    stop = next(t for t in np.arange(0.5, 6.0, 0.5) if cut_times[0] < t < cut_times[-1])

    def die_after_stop(row):
        if row["time_s"] > stop + 1e-9:
            raise Killed

    with pytest.raises(Killed):
        run_scenario(scenario, out_dir=folder / "killed", checkpoint_every=1, progress=die_after_stop)
    saved = json.loads((folder / "killed" / CHECKPOINT_DIR / "checkpoint.json").read_text())
    assert saved["extra"]["driver"]["push_record"]["rate_N_s"] is not None
    resumed = run_scenario(scenario, out_dir=folder / "killed", checkpoint_every=1, resume=True).rows
    if MPI.COMM_WORLD.size == 1:
        assert resumed == whole
        return
    assert [r["released_nodes"] for r in resumed] == [r["released_nodes"] for r in whole]
    for key in ("time_s", "depth_mm", "force_N"):
        np.testing.assert_allclose([r[key] for r in resumed], [r[key] for r in whole], rtol=1e-6, atol=1e-9,
                                   err_msg=key)
