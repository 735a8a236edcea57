"""Result files: atomic, and a failure on the writing rank raises on every rank (no rank left at a barrier)."""

import json
import tempfile
from pathlib import Path

import pytest

from liverfx.io import write_csv, write_json
from liverfx.parallel import on_root


@pytest.fixture
def shared_folder(comm):
    """One folder every rank sees (tmp_path differs between ranks)."""
    folder = Path(comm.bcast(tempfile.mkdtemp(prefix="liverfx-io-") if comm.rank == 0 else None, root=0))
    yield folder
    comm.barrier()


def test_written_files_are_whole_and_leave_no_temporary(comm, shared_folder):
    write_json(shared_folder / "sub" / "summary.json", {"peak_force_N": 2.1}, comm)
    write_csv(shared_folder / "history.csv", ["time_s", "force_N"], [[0.0, 0.0], [1.0, 0.5]], comm)
    assert json.loads((shared_folder / "sub" / "summary.json").read_text()) == {"peak_force_N": 2.1}
    assert (shared_folder / "history.csv").read_text() == "time_s,force_N\n0,0\n1,0.5\n"
    assert not [p for p in shared_folder.rglob("*") if p.name.endswith(".tmp")]


def test_written_files_get_the_users_usual_permissions(comm, shared_folder):
    # a colleague reading a shared results folder: mkstemp alone would leave every result private (0600)
    from liverfx.filesystem import UMASK

    write_json(shared_folder / "summary.json", {"peak_force_N": 2.1}, comm)
    assert (shared_folder / "summary.json").stat().st_mode & 0o777 == 0o666 & ~UMASK


def test_a_failed_write_raises_on_every_rank(comm, shared_folder):
    blocker = shared_folder / "not_a_folder"
    if comm.rank == 0:
        blocker.write_text("a file where the output folder should be\n")
    comm.barrier()
    expected = FileExistsError if comm.rank == 0 else RuntimeError
    with pytest.raises(expected, match="not_a_folder"):
        write_json(blocker / "summary.json", {"a": 1}, comm)
    # the ranks are still in step: a collective call after the failure completes
    assert comm.allreduce(1) == comm.size


def test_on_root_returns_rank_zeros_result_everywhere(comm):
    assert on_root(comm, lambda: comm.rank + 41) == 41
