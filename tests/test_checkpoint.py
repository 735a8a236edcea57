"""Restart checkpoints: a restarted run continues bit-identically; foreign or damaged checkpoints are refused
with the file and key named; a save that fails midway leaves the previous checkpoint loadable."""

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import liverfx.checkpoint
from liverfx.boundary import constant
from liverfx.checkpoint import (CheckpointCorruptError, CheckpointError, CheckpointMismatchError,
                                CheckpointNotFoundError, load_checkpoint, mesh_fingerprint,
                                save_checkpoint)
from liverfx.geometry import rectangle
from liverfx.materials.fractional import KobayashiFractional
from liverfx.materials.presets import preset
from liverfx.problem import SolidProblem
from liverfx.solve.stepper import Stepper

STEPS = [0.1 * i for i in range(1, 21)]  # the ramp ends at 1.5 s, in the second half
RAMP_S, STRAIN = 1.5, -0.05


@pytest.fixture
def shared_dir(tmp_path, comm):
    """One folder for all ranks (each rank's tmp_path is its own)."""
    return Path(comm.bcast(str(tmp_path) if comm.rank == 0 else None, root=0))


def prony_law():
    return preset("gokgol2012.animal1")


def fractional_law(history):
    return KobayashiFractional(history=history, history_max_time_s=5.0, history_min_step_s=0.01,
                               E0_Pa=2600.0, eps0=0.15, a_eps=45000.0, k=0.1, poisson=0.49)


def build(law, x0=0.0, mesh_size=0.5):
    mode = "plane_stress" if isinstance(law, KobayashiFractional) else "axisymmetric"
    problem = SolidProblem(rectangle(x0, 0.0, 1.0, 1.0, mesh_size), mode, law, degree=1, thickness_mm=5.0)
    top = constant(problem.mesh, 0.0)
    problem.fix("left", 0)
    problem.fix("bottom", 1)
    problem.fix("top", 1, top)
    # A curved ramp: a linear one would be represented exactly by the fractional history's single first interval
    # of a restart without history, and the control in check_restart_is_bit_identical could not tell.
    stepper = Stepper(problem, update_loads=lambda t: setattr(
        top, "value", STRAIN * math.sin(0.5 * math.pi * min(t / RAMP_S, 1.0))))
    return problem, stepper


def run(problem, stepper, times):
    forces = []
    for t in times:
        stepper.step_to(t)
        forces.append(problem.reaction_force_N("top", 1))
    return np.array(forces)


def check_restart_is_bit_identical(make_law, directory):
    problem, stepper = build(make_law())
    first = run(problem, stepper, STEPS[:10])
    save_checkpoint(directory, problem, stepper=stepper, extra={"forces_N": first.tolist()})
    problem_at_checkpoint = {"unknown": problem.unknown.x.array.copy(), "dt": float(problem.dt.value)}
    reference = run(problem, stepper, STEPS[10:])
    reference_unknown = problem.unknown.x.array.copy()

    restarted, restarted_stepper = build(make_law())
    extra = load_checkpoint(directory, restarted, stepper=restarted_stepper)
    assert extra == {"forces_N": first.tolist()}
    assert restarted_stepper.step_count == 10 and restarted_stepper.time_s == STEPS[9]
    # Right after loading, outputs see the committed state of step 10 (the committed flag is restored too).
    assert restarted.reaction_force_N("top", 1) == first[-1]
    forces = run(restarted, restarted_stepper, STEPS[10:])
    assert np.array_equal(forces, reference)
    assert np.array_equal(restarted.unknown.x.array, reference_unknown)
    assert [r.newton_iterations for r in restarted_stepper.records] == [r.newton_iterations
                                                                        for r in stepper.records]
    assert abs(reference[-1]) < abs(reference[4])  # relaxation during the hold: the history matters

    # Control: the same restart from the unknown and the time alone, without the viscous state, is not it.
    amnesiac, amnesiac_stepper = build(make_law())
    amnesiac.unknown.x.array[:] = problem_at_checkpoint["unknown"]
    amnesiac.time.value, amnesiac.dt.value = STEPS[9], problem_at_checkpoint["dt"]
    assert np.max(np.abs(run(amnesiac, amnesiac_stepper, STEPS[10:]) - reference)) > 1e-3 * np.max(np.abs(reference))
    return problem, restarted


def test_prony_restart_is_bit_identical(shared_dir):
    problem, restarted = check_restart_is_bit_identical(prony_law, shared_dir / "prony")
    for a, b in zip(problem.store.fields, restarted.store.fields):
        assert a.name == b.name and np.array_equal(a.x.array, b.x.array)


@pytest.mark.parametrize("history", ["full", "fast"])
def test_fractional_restart_is_bit_identical(shared_dir, history):
    problem, restarted = check_restart_is_bit_identical(lambda: fractional_law(history), shared_dir / history)
    saved, loaded = problem.state.history.state(), restarted.state.history.state()
    assert saved["num_steps"] == loaded["num_steps"] == 20
    for key, value in saved.items():
        assert np.array_equal(np.asarray(value), np.asarray(loaded[key])), key


def test_mesh_fingerprint_does_not_depend_on_the_partition():
    together = mesh_fingerprint(rectangle(0.0, 0.0, 1.0, 1.0, 0.2, comm=MPI.COMM_WORLD).mesh)
    alone = mesh_fingerprint(rectangle(0.0, 0.0, 1.0, 1.0, 0.2, comm=MPI.COMM_SELF).mesh)
    assert together == alone
    shifted = mesh_fingerprint(rectangle(1e-9, 0.0, 1.0, 1.0, 0.2, comm=MPI.COMM_SELF).mesh)
    assert shifted["num_cells_global"] == alone["num_cells_global"]
    assert shifted["vertex_checksum"] != alone["vertex_checksum"]


def a_checkpoint(directory, law=None, steps=2):
    problem, stepper = build(law or prony_law())
    run(problem, stepper, STEPS[:steps])
    save_checkpoint(directory, problem, stepper=stepper)
    return problem, stepper


@pytest.mark.parametrize("law, x0, mesh_size, key", [
    (prony_law, 0.0, 0.25, "mesh.num_cells_global"),
    (prony_law, 1.0, 0.5, "mesh.vertex_checksum"),  # same mesh shifted: same cells and dofs
    (lambda: preset("gokgol2012.animal2"), 0.0, 0.5, "law.alpha"),
    (lambda: fractional_law("fast"), 0.0, 0.5, "law.class"),
])
def test_a_checkpoint_of_another_mesh_or_law_is_refused_naming_the_key(shared_dir, law, x0, mesh_size, key):
    a_checkpoint(shared_dir)
    other, other_stepper = build(law(), x0=x0, mesh_size=mesh_size)
    before = other.unknown.x.array.copy()
    with pytest.raises(CheckpointMismatchError, match=f"checkpoint.json: {key} = "):
        load_checkpoint(shared_dir, other, stepper=other_stepper)
    assert np.array_equal(other.unknown.x.array, before) and other_stepper.step_count == 0


def test_full_and_fast_fractional_histories_do_not_mix(shared_dir):
    a_checkpoint(shared_dir, fractional_law("full"))
    other, _ = build(fractional_law("fast"))
    with pytest.raises(CheckpointMismatchError, match=r"law.history = 'full' in the checkpoint but 'fast'"):
        load_checkpoint(shared_dir, other)


def edit_metadata(directory, comm, **changes):
    if comm.rank == 0:
        file = directory / "checkpoint.json"
        metadata = json.loads(file.read_text())
        metadata.update(changes)
        file.write_text(json.dumps(metadata))
    comm.barrier()


@pytest.mark.parametrize("key, value", [("num_ranks", 7), ("format_version", 99), ("global_dofs", 3)])
def test_rank_count_format_version_and_dof_count_are_checked(shared_dir, comm, key, value):
    a_checkpoint(shared_dir)
    edit_metadata(shared_dir, comm, **{key: value})
    problem, _ = build(prony_law())
    with pytest.raises(CheckpointMismatchError, match=f"checkpoint.json: {key} = {value} in the checkpoint"):
        load_checkpoint(shared_dir, problem)


def test_missing_and_truncated_files_are_named(shared_dir, comm):
    problem, _ = build(prony_law())
    with pytest.raises(CheckpointNotFoundError, match=r"nowhere/checkpoint.json: no checkpoint metadata"):
        load_checkpoint(shared_dir / "nowhere", problem)

    a_checkpoint(shared_dir)
    metadata = json.loads((shared_dir / "checkpoint.json").read_text())
    rank_file = shared_dir / metadata["generation"] / "rank-00000.npz"
    content = rank_file.read_bytes()
    comm.barrier()
    if comm.rank == 0:
        rank_file.write_bytes(content[: len(content) // 2])
    comm.barrier()
    with pytest.raises(CheckpointCorruptError, match=rf"{metadata['generation']}/rank-00000.npz: \d+ bytes, but "
                                                     r"the checkpoint recorded \d+ \(truncated"):
        load_checkpoint(shared_dir, problem)
    comm.barrier()
    if comm.rank == 0:
        rank_file.unlink()
    comm.barrier()
    with pytest.raises(CheckpointNotFoundError, match=r"rank-00000.npz: rank file missing"):
        load_checkpoint(shared_dir, problem)

    metadata_text = (shared_dir / "checkpoint.json").read_text()
    comm.barrier()
    if comm.rank == 0:
        (shared_dir / "checkpoint.json").write_text(metadata_text[: len(metadata_text) // 2])
    comm.barrier()
    with pytest.raises(CheckpointCorruptError, match=r"checkpoint.json: not a readable checkpoint metadata file"):
        load_checkpoint(shared_dir, problem)
    # Refused loads changed nothing.
    assert np.all(problem.unknown.x.array == 0.0) and float(problem.time.value) == 0.0


def savez_that_crashes_halfway(stream, **arrays):
    buffer = io.BytesIO()
    _real_savez(buffer, **arrays)
    stream.write(buffer.getvalue()[: len(buffer.getvalue()) // 2])
    raise OSError("simulated crash: no space left on device")


_real_savez = np.savez


def write_json_that_crashes(path, data, comm=None):
    Path(path).with_name(".checkpoint.json.partial.tmp").write_text(json.dumps(data)[:100])
    raise OSError("simulated crash before the metadata rename")


@pytest.mark.parametrize("where", ["rank file", "metadata"])
def test_a_save_that_crashes_midway_leaves_the_previous_checkpoint_loadable(shared_dir, monkeypatch, where):
    problem, stepper = a_checkpoint(shared_dir, steps=3)
    at_checkpoint = problem.unknown.x.array.copy()
    run(problem, stepper, STEPS[3:5])
    if where == "rank file":
        monkeypatch.setattr(np, "savez", savez_that_crashes_halfway)
    else:
        monkeypatch.setattr(liverfx.checkpoint, "write_json", write_json_that_crashes)
    with pytest.raises(CheckpointError, match="simulated crash"):
        save_checkpoint(shared_dir, problem, stepper=stepper)
    monkeypatch.undo()
    assert len(list(shared_dir.glob("gen-*"))) == 1  # the half-written generation was removed

    restarted, restarted_stepper = build(prony_law())
    load_checkpoint(shared_dir, restarted, stepper=restarted_stepper)
    assert restarted_stepper.step_count == 3 and restarted_stepper.time_s == STEPS[2]
    assert np.array_equal(restarted.unknown.x.array, at_checkpoint)
    # A later successful save replaces it and removes the old generation.
    save_checkpoint(shared_dir, problem, stepper=stepper)
    assert len(list(shared_dir.glob("gen-*"))) == 1
    load_checkpoint(shared_dir, restarted, stepper=restarted_stepper)
    assert restarted_stepper.step_count == 5 and np.array_equal(restarted.unknown.x.array, problem.unknown.x.array)


def test_bad_extra_is_refused_before_anything_is_written(shared_dir):
    problem, stepper = build(prony_law())
    with pytest.raises(TypeError, match=r"extra\['forces'\] is not JSON-serialisable"):
        save_checkpoint(shared_dir, problem, extra={"forces": np.zeros(3)})
    assert not shared_dir.joinpath("checkpoint.json").exists()


def test_a_mesh_built_on_a_checkpoints_cell_owners_is_distributed_as_it_was():
    """The owners a checkpoint keeps (checkpoint._cell_owners) rebuild the same distribution and local numbering;
    other owners (the ranks swapped) put every cell where they say."""
    from liverfx import _compat
    from liverfx.checkpoint import _cell_owners, _local_partition_hash
    from liverfx.drivers.run import build_mesh
    from liverfx.scenario import Scenario

    comm = MPI.COMM_WORLD
    scenario = Scenario.from_dict({
        "geometry": {"kind": "plane_slab", "width_mm": 20.0, "height_mm": 10.0, "thickness_mm": 5.0,
                     "mesh_size_mm": 2.0},
        "material": {"model": "neo_hookean", "shear_modulus_Pa": 1000.0, "bulk_modulus_Pa": 1.0e5},
        "tool": {"kind": "smooth_punch", "radius_mm": 4.0}, "loading": {"time_s": [0.0, 1.0], "value": [0.0, 1.0]}})
    first = build_mesh(scenario, comm).mesh
    owners = _cell_owners(first)  # rank 0's array, None elsewhere
    again = build_mesh(scenario, comm, cell_owners=owners).mesh
    assert _local_partition_hash(again) == _local_partition_hash(first)
    swapped = None if owners is None else (comm.size - 1 - owners).astype(np.int32)
    other = build_mesh(scenario, comm, cell_owners=swapped).mesh
    mine = _compat.owned_original_cells(other)
    everyone = comm.bcast(swapped, root=0)
    assert np.all(everyone[mine] == comm.rank) and comm.allreduce(mine.size) == everyone.size
