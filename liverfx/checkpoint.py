"""Restart checkpoints of a time-stepped :class:`~liverfx.problem.SolidProblem`: continue a run bit-identically.

A checkpoint is a directory::

    path/checkpoint.json                 metadata, and the pointer to the live generation
    path/gen-<time>-<token>/rank-00000.npz, rank-00001.npz, ...   one file per MPI rank

**Contents.** Each rank file holds that rank's local arrays exactly as they are in memory (owned and ghost
entries): the unknown, every quadrature field of the problem's store, and the viscous state's ``state()``
(the fractional history store, the committed flags). The JSON holds what every rank shares: time, dt, the
Stepper's step count and records, the caller's ``extra`` dict, and what a restart must match: format version,
number of ranks, global dof count, mesh fingerprint (global cell count and an order-free checksum of the owned
geometry nodes), the problem's mode/formulation/degrees and the law's class and parameters. Floats go through
JSON as ``repr``, which round-trips exactly.

**Why per-rank files, not a gather to rank 0.** Bit-identical continuation needs the local arrays in their local
order, ghosts included; saving them as they are needs no renumbering (of dofs, or of quadrature points by
original cell index), no rank-0 memory proportional to the global problem, and each rank writes in parallel.
The price is that a restart needs the same number of ranks and the same partition, which is checked: the rank
count and, per rank, a hash of the local geometry array, so a different partition of the same mesh is refused
rather than loaded into the wrong points. (It also needs ``path`` on a file system every rank sees.) Rank 0's
file holds the owner of every cell by its input index (``CELL_OWNERS_KEY``, one int32 per cell):
:func:`read_cell_owners` gives them to the mesh builder of a restart, which then distributes the mesh as it was.

**Atomicity.** A save writes a *new* generation directory, fsyncs each rank file, records every file's size
and sha256 in the metadata, and only then replaces ``checkpoint.json`` atomically (temporary file, fsync,
``os.replace``). Old generations are deleted after that. A crash (or an exception, on any rank) at any point
before the replace leaves the previous ``checkpoint.json`` naming the previous, complete generation; after it,
the new one. A loader reads only what ``checkpoint.json`` names and checks sizes and hashes, so a truncated or
foreign rank file is refused with its name.

Not saved: the caller's load Constants and prescribed-displacement Functions (``update_loads(t)`` sets them from
the time at every step; put anything else in ``extra``), compiled forms, and the solver's wall-time counters.
Quadrature fields present only in the checkpoint are skipped: a problem creates probe fields such as ``detF``
lazily and overwrites them before every read, so a fresh problem may not have them yet.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import time
import uuid
from pathlib import Path

import numpy as np
from mpi4py import MPI

from liverfx.io import write_json

FORMAT = "liverfx-checkpoint"
FORMAT_VERSION = 1
METADATA_NAME = "checkpoint.json"
_GENERATION_PREFIX = "gen-"


class CheckpointError(RuntimeError):
    """A checkpoint could not be written or read."""


class CheckpointNotFoundError(CheckpointError, FileNotFoundError):
    """The checkpoint (its metadata or a rank file) does not exist."""


class CheckpointCorruptError(CheckpointError):
    """A checkpoint file is truncated, unreadable or not what the metadata recorded."""


class CheckpointMismatchError(CheckpointError, ValueError):
    """The checkpoint belongs to another problem (ranks, dofs, mesh, law, format)."""


_ERROR_TYPES = {cls.__name__: cls for cls in (CheckpointError, CheckpointNotFoundError, CheckpointCorruptError,
                                              CheckpointMismatchError)}


# -- collective error handling -------------------------------------------------------------------------------------
def _raise_if_any(comm, local_error: tuple[str, str] | None, cause: BaseException | None = None) -> None:
    """Raise the first rank's error on every rank: a rank that raised alone would leave the others waiting in
    the next collective call."""
    errors = comm.allgather(local_error)
    for rank, error in enumerate(errors):
        if error is not None:
            kind, message = error
            if comm.size > 1:
                message = f"{message} (on rank {rank})"
            raise _ERROR_TYPES[kind](message) from (cause if rank == comm.rank else None)


def _collective(comm, action, failure_kind: str = "CheckpointError", prefix: str = ""):
    """Run ``action()`` on this rank; if it fails on any rank, raise on all of them."""
    try:
        result = action()
    except CheckpointError as error:
        _raise_if_any(comm, (type(error).__name__, str(error)), error)
        raise  # pragma: no cover - _raise_if_any raised
    except Exception as error:  # noqa: BLE001 - every failure must reach every rank
        _raise_if_any(comm, (failure_kind, f"{prefix}{type(error).__name__}: {error}"), error)
        raise  # pragma: no cover
    _raise_if_any(comm, None)
    return result


# -- what identifies a problem -------------------------------------------------------------------------------------
def _mix64(values: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser: a bijective, well-mixing map of uint64 (wrap-around arithmetic is intended)."""
    with np.errstate(over="ignore"):
        z = values + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def mesh_fingerprint(mesh) -> dict:
    """Global cell count and a checksum of the owned geometry nodes' coordinates, reduced over ranks.

    The checksum is a sum (mod 2^64) of one 64-bit hash per node, so it depends neither on the node numbering
    nor on the partition: the same mesh gives the same value on any number of ranks.
    """
    tdim = mesh.topology.dim
    num_cells = mesh.topology.index_map(tdim).size_global
    owned = mesh.geometry.x[: mesh.geometry.index_map().size_local]
    bits = np.ascontiguousarray(owned + 0.0, dtype=np.float64).view(np.uint64)  # + 0.0: -0.0 hashes as 0.0
    node_hash = np.zeros(bits.shape[0], dtype=np.uint64)
    for column in range(bits.shape[1]):
        node_hash = _mix64(node_hash ^ bits[:, column])
    local = int(node_hash.sum(dtype=np.uint64)) if node_hash.size else 0
    total = mesh.comm.allreduce(local, op=MPI.SUM) % (1 << 64)
    return {"num_cells_global": int(num_cells), "vertex_checksum": f"{total:016x}"}


def _local_partition_hash(mesh) -> str:
    """Order-sensitive hash of this rank's geometry array: equal only for the same partition and numbering."""
    return hashlib.sha256(np.ascontiguousarray(mesh.geometry.x, dtype=np.float64).tobytes()).hexdigest()


#: Rank 0's array of the owner rank of every cell, by the mesh's input (gmsh) cell order.
CELL_OWNERS_KEY = "global/cell_owners"


def _cell_owners(mesh) -> np.ndarray | None:
    """On rank 0 the owner of every cell by input index (collective; None on the other ranks)."""
    from liverfx import _compat

    comm = mesh.comm
    pieces = comm.gather(_compat.owned_original_cells(mesh), root=0)
    if comm.rank != 0:
        return None
    owners = np.full(sum(piece.size for piece in pieces), -1, dtype=np.int32)
    for rank, piece in enumerate(pieces):
        owners[piece] = rank
    return owners


def read_cell_owners(path, comm) -> np.ndarray | None:
    """On rank 0 the cell owners the checkpoint in ``path`` was written with, when it was written on as many
    ranks as ``comm`` has (None otherwise, and on the other ranks): build the mesh on them and the checkpoint
    finds its partition. A missing or damaged checkpoint gives None here; :func:`load_checkpoint` then names
    the problem."""
    if comm.rank != 0:
        return None
    path = Path(path)
    try:
        metadata = read_metadata(path)
        if metadata.get("num_ranks") != comm.size:
            return None
        return _read_rank_file(path, metadata, 0).get(CELL_OWNERS_KEY)
    except (CheckpointError, KeyError, TypeError):
        return None


def _jsonable(value):
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value, True
    if isinstance(value, (list, tuple)):
        items = [_jsonable(v) for v in value]
        return [v for v, _ in items], all(ok for _, ok in items)
    if isinstance(value, dict):
        items = {k: _jsonable(v) for k, v in value.items()}
        return {k: v for k, (v, _) in items.items()}, all(isinstance(k, str) and ok for k, (_, ok) in items.items())
    return None, False


def describe_law(law, _depth: int = 0) -> dict:
    """The law's class name and every public parameter-like attribute (numbers, strings, lists of them),
    recursing into composed laws (a Prony series' ``base``)."""
    description: dict = {"class": type(law).__name__}
    for key, value in sorted(vars(law).items()):
        if key.startswith("_"):
            continue
        converted, ok = _jsonable(value)
        if ok:
            description[key] = converted
        elif _depth < 4 and type(value).__module__.startswith("liverfx.materials") and hasattr(value, "__dict__"):
            description[key] = describe_law(value, _depth + 1)
    return json.loads(json.dumps(description))  # the form it takes after a round trip through the file


def _problem_settings(problem) -> dict:
    return {"mode": problem.kinematics.mode, "thickness_mm": float(problem.kinematics.thickness_mm),
            "formulation": problem.formulation, "degree": int(problem.degree),
            "quadrature_degree": int(problem.quadrature_degree)}


def _fields_by_name(problem) -> dict:
    fields = {}
    for function in problem.store.fields:
        if function.name in fields:
            raise CheckpointError(f"two quadrature fields are named {function.name!r}: a checkpoint keys them "
                                  "by name")
        fields[function.name] = function
    return fields


def first_difference(saved, current, key: str):
    """(key, saved, current) of the first difference between two JSON-like values, or None."""
    if isinstance(saved, dict) and isinstance(current, dict):
        for name in [*saved, *(k for k in current if k not in saved)]:
            if name not in saved or name not in current:
                return f"{key}.{name}", saved.get(name, "<absent>"), current.get(name, "<absent>")
            difference = first_difference(saved[name], current[name], f"{key}.{name}")
            if difference:
                return difference
        return None
    return None if saved == current else (key, saved, current)


# -- flattening nested state dicts into npz keys --------------------------------------------------------------------
def _flatten(prefix: str, state: dict, out: dict) -> None:
    for key, value in state.items():
        if "/" in key:
            raise CheckpointError(f"state key {key!r} contains '/', which checkpoints use as separator")
        name = f"{prefix}/{key}"
        if isinstance(value, dict):
            _flatten(name, value, out)
        else:
            array = np.asarray(value)
            if array.dtype == object:
                raise CheckpointError(f"state entry {name} = {value!r} is not a number, string or numeric array")
            out[name] = array


def _unflatten(prefix: str, arrays: dict) -> dict:
    state: dict = {}
    for name, value in arrays.items():
        if not name.startswith(prefix + "/"):
            continue
        *parents, leaf = name[len(prefix) + 1:].split("/")
        node = state
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = value
    return state


# -- file helpers ---------------------------------------------------------------------------------------------------
def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fsync_directory(path: Path) -> None:
    try:
        handle = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory handles
        return
    try:
        os.fsync(handle)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(handle)


def _rank_file_name(rank: int) -> str:
    return f"rank-{rank:05d}.npz"


# -- save -----------------------------------------------------------------------------------------------------------
def save_checkpoint(path, problem, *, stepper=None, extra: dict | None = None, functions: dict | None = None) -> Path:
    """Write a checkpoint of ``problem`` (and ``stepper``) to the directory ``path``; collective, returns path.

    ``extra`` is any JSON-serialisable dict of the caller's (a force history, the load schedule's position);
    :func:`load_checkpoint` returns it. ``functions`` ({name: dolfinx Function}) are the caller's own fields
    (a contact's slip reference), saved rank by rank like the problem's and restored by :func:`load_checkpoint`
    given the same names. Replaces an earlier checkpoint in ``path`` atomically.
    """
    comm = problem.mesh.comm
    path = Path(path)
    if stepper is not None and stepper.problem is not problem:
        raise ValueError("save_checkpoint: the stepper given belongs to another problem")
    extra = {} if extra is None else extra
    if not isinstance(extra, dict):
        raise TypeError(f"save_checkpoint: extra must be a dict, got {type(extra).__name__}")
    converted, ok = _jsonable(extra)
    if not ok:
        bad = next(key for key, value in extra.items() if not isinstance(key, str) or not _jsonable(value)[1])
        raise TypeError(f"save_checkpoint: extra[{bad!r}] is not JSON-serialisable (string keys; numbers, strings, "
                        "lists and dicts of them; use .tolist() for arrays)")

    fields = _collective(comm, lambda: _fields_by_name(problem))
    arrays = {"unknown": problem.unknown.x.array.copy()}
    for name, function in fields.items():
        arrays[f"field/{name}"] = function.x.array.copy()
    for name, function in (functions or {}).items():
        arrays[f"function/{name}"] = function.x.array.copy()
    state = problem.state
    if state is not None:
        if not hasattr(state, "state"):
            raise CheckpointError(f"save_checkpoint: the viscous state of {type(problem.law).__name__} "
                                  "has no state() method, so it cannot be checkpointed")
        _collective(comm, lambda: _flatten("state", state.state(), arrays))
    arrays["local/partition_sha256"] = np.asarray(_local_partition_hash(problem.mesh))
    owners = _cell_owners(problem.mesh)  # rank 0 keeps the distribution, so that a restart can rebuild it
    if owners is not None:
        arrays[CELL_OWNERS_KEY] = owners

    metadata = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "num_ranks": comm.size,
        "global_dofs": problem.dofs,
        "mesh": mesh_fingerprint(problem.mesh),
        "problem": _problem_settings(problem),
        "law": describe_law(problem.law),
        "quadrature_fields": {name: int(f.function_space.dofmap.index_map_bs) for name, f in fields.items()},
        "functions": sorted(functions or {}),
        "has_viscous_state": state is not None,
        "time_s": float(problem.time.value),
        "dt_s": float(problem.dt.value),
        "stepper": None if stepper is None else {
            "step_count": int(stepper.step_count),
            "records": [dataclasses.asdict(record) for record in stepper.records]},
        "extra": converted,
    }

    # A new generation directory, named by rank 0 and shared.
    generation = comm.bcast(f"{_GENERATION_PREFIX}{time.time_ns():020d}-{uuid.uuid4().hex[:8]}"
                            if comm.rank == 0 else None, root=0)
    generation_dir = path / generation

    def make_directory():
        if comm.rank == 0:
            if path.exists() and not path.is_dir():
                raise CheckpointError(f"{path} exists and is not a directory: a checkpoint is a directory")
            generation_dir.mkdir(parents=True)

    _collective(comm, make_directory, prefix=f"cannot create {generation_dir}: ")

    rank_file = generation_dir / _rank_file_name(comm.rank)

    def write_rank_file():
        with open(rank_file, "wb") as stream:
            np.savez(stream, **arrays)
            stream.flush()
            os.fsync(stream.fileno())
        return {"bytes": rank_file.stat().st_size, "sha256": _sha256(rank_file)}

    try:
        summary = _collective(comm, write_rank_file, prefix=f"writing {rank_file} failed: ")
        summaries = comm.gather(summary, root=0)

        def write_metadata():
            if comm.rank == 0:
                _fsync_directory(generation_dir)
                metadata["generation"] = generation
                metadata["rank_files"] = {_rank_file_name(r): s for r, s in enumerate(summaries)}
                # The commit point: until this replace, checkpoint.json names the previous generation.
                write_json(path / METADATA_NAME, metadata, comm=MPI.COMM_SELF)
                _fsync_directory(path)

        _collective(comm, write_metadata, prefix=f"writing {path / METADATA_NAME} failed: ")
    except CheckpointError:  # raised on every rank together, so the barrier is reached by all
        if comm.rank == 0:
            shutil.rmtree(generation_dir, ignore_errors=True)
        comm.barrier()  # the failed generation is gone once save_checkpoint returns, on every rank
        raise

    # Older generations (and leftovers of interrupted saves) are garbage now; failing to remove one is harmless.
    if comm.rank == 0:
        for entry in path.iterdir():
            if entry.name.startswith(_GENERATION_PREFIX) and entry.name != generation and entry.is_dir():
                shutil.rmtree(entry, ignore_errors=True)
    comm.barrier()
    return path


# -- load -----------------------------------------------------------------------------------------------------------
def read_metadata(path) -> dict:
    """The metadata of the checkpoint in directory ``path`` (this process only; no MPI)."""
    file = Path(path) / METADATA_NAME
    if not file.is_file():
        raise CheckpointNotFoundError(f"{file}: no checkpoint metadata there (missing file)")
    try:
        metadata = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointCorruptError(f"{file}: not a readable checkpoint metadata file "
                                     f"({type(error).__name__}: {error})") from error
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        found = metadata.get("format") if isinstance(metadata, dict) else type(metadata).__name__
        raise CheckpointCorruptError(f"{file}: format = {found!r} is not {FORMAT!r}")
    return metadata


def _check_metadata(file: Path, metadata: dict, problem, stepper) -> None:
    def mismatch(key, saved, current):
        raise CheckpointMismatchError(f"{file}: {key} = {saved!r} in the checkpoint but {current!r} in the "
                                      "problem it is loaded into")

    if metadata.get("format_version") != FORMAT_VERSION:
        mismatch("format_version", metadata.get("format_version"), FORMAT_VERSION)
    comm = problem.mesh.comm
    # The most basic difference first: another mesh also has another dof count, and the mesh says more.
    current = {"num_ranks": comm.size, "mesh": mesh_fingerprint(problem.mesh),
               "global_dofs": problem.dofs, "law": describe_law(problem.law),
               "problem": _problem_settings(problem)}
    for key, value in current.items():
        difference = first_difference(metadata.get(key, "<absent>"), value, key)
        if difference:
            mismatch(*difference)
    if metadata.get("has_viscous_state") != (problem.state is not None):
        mismatch("has_viscous_state", metadata.get("has_viscous_state"), problem.state is not None)
    if stepper is not None and metadata.get("stepper") is None:
        raise CheckpointMismatchError(f"{file}: stepper = None in the checkpoint (saved without a stepper), "
                                      "but a stepper was given to restore")


def _read_rank_file(path: Path, metadata: dict, rank: int) -> dict:
    name = _rank_file_name(rank)
    file = path / str(metadata["generation"]) / name
    recorded = metadata["rank_files"].get(name)
    if recorded is None:
        raise CheckpointCorruptError(f"{path / METADATA_NAME}: records no file {name} for rank {rank}")
    if not file.is_file():
        raise CheckpointNotFoundError(f"{file}: rank file missing")
    size = file.stat().st_size
    if size != recorded["bytes"]:
        raise CheckpointCorruptError(f"{file}: {size} bytes, but the checkpoint recorded {recorded['bytes']} "
                                     "(truncated or overwritten)")
    if _sha256(file) != recorded["sha256"]:
        raise CheckpointCorruptError(f"{file}: sha256 differs from the one the checkpoint recorded (corrupted)")
    try:
        with np.load(file, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except Exception as error:  # noqa: BLE001 - a bad zip/npy raises many types
        raise CheckpointCorruptError(f"{file}: unreadable ({type(error).__name__}: {error})") from error


def _check_rank_arrays(file: Path, arrays: dict, problem, fields: dict, functions: dict) -> None:
    def mismatch(key, saved, current):
        raise CheckpointMismatchError(f"{file}: {key} = {saved!r} in the checkpoint but {current!r} in the "
                                      "problem it is loaded into")

    partition = str(arrays["local/partition_sha256"])
    if partition != _local_partition_hash(problem.mesh):
        mismatch("local/partition_sha256 (the partition of the mesh among ranks)", partition[:12] + "...",
                 _local_partition_hash(problem.mesh)[:12] + "...")
    if arrays["unknown"].shape != problem.unknown.x.array.shape:
        mismatch("unknown.shape", arrays["unknown"].shape, problem.unknown.x.array.shape)
    for kind, named in (("field", fields), ("function", functions)):
        for name, function in named.items():
            key = f"{kind}/{name}"
            if key not in arrays:
                mismatch(key, "<absent>", f"a {kind} of {function.x.array.size} values")
            if arrays[key].shape != function.x.array.shape:
                mismatch(f"{key}.shape", arrays[key].shape, function.x.array.shape)


def load_checkpoint(path, problem, *, stepper=None, functions: dict | None = None) -> dict:
    """Restore ``problem`` (and ``stepper``) from the checkpoint in ``path``; collective; returns ``extra``.

    Refuses (CheckpointMismatchError, naming the file and the key) a checkpoint of another format version,
    rank count, dof count, mesh, partition, problem setting, law or set of ``functions`` (those given to
    :func:`save_checkpoint`, restored in place); a missing or damaged file raises
    CheckpointNotFoundError / CheckpointCorruptError naming it. Nothing is changed unless all checks pass.
    """
    comm = problem.mesh.comm
    path = Path(path)
    if stepper is not None and stepper.problem is not problem:
        raise ValueError("load_checkpoint: the stepper given belongs to another problem")
    metadata = None
    try:
        metadata = read_metadata(path) if comm.rank == 0 else None
        error = None
    except CheckpointError as failure:
        error = (type(failure).__name__, str(failure))
    error = comm.bcast(error, root=0)
    if error is not None:
        raise _ERROR_TYPES[error[0]](error[1])
    metadata = comm.bcast(metadata, root=0)
    file = path / METADATA_NAME

    # Every rank takes part in the collectives of the checks; the outcome is the same on all of them.
    # A malformed (hand-edited, foreign) metadata file surfaces as KeyError and the like: name the file.
    _collective(comm, lambda: _check_metadata(file, metadata, problem, stepper),
                failure_kind="CheckpointCorruptError", prefix=f"{file}: ")
    fields = _collective(comm, lambda: _fields_by_name(problem))
    arrays = _collective(comm, lambda: _read_rank_file(path, metadata, comm.rank),
                         failure_kind="CheckpointCorruptError", prefix=f"{file}: ")
    rank_file = path / str(metadata["generation"]) / _rank_file_name(comm.rank)
    functions = functions or {}
    _collective(comm, lambda: _check_rank_arrays(rank_file, arrays, problem, fields, functions),
                failure_kind="CheckpointCorruptError", prefix=f"{rank_file}: ")

    if problem.state is not None:
        _collective(comm, lambda: problem.state.load_state(_unflatten("state", arrays)),
                    failure_kind="CheckpointMismatchError", prefix=f"{rank_file}: viscous state: ")
    problem.unknown.x.array[:] = arrays["unknown"]
    for name, function in fields.items():
        function.x.array[:] = arrays[f"field/{name}"]
    for name, function in functions.items():
        function.x.array[:] = arrays[f"function/{name}"]
    problem.time.value = metadata["time_s"]
    problem.dt.value = metadata["dt_s"]
    if stepper is not None:
        from liverfx.solve.stepper import StepRecord
        saved = metadata["stepper"]
        stepper.step_count = int(saved["step_count"])
        stepper.records = [StepRecord(**record) for record in saved["records"]]
    return metadata["extra"]
