"""Shared test set-up: every test runs serially and, unless marked ``serial``, under ``mpirun -n 2``.

After each test the garbage collector runs on every rank together (PETSc objects are collective: destroying
them on one rank only deadlocks the next collective call) and the ranks meet at a barrier, so that one test's
late collective work cannot interleave with the next test's.
"""

import gc
import json
from pathlib import Path

import pytest
from mpi4py import MPI

#: The figures of liverfx.verification's plane crack problems as they were when each built its ContactInsertion by
#: hand (benchmarks/verification.py wrote them); the Scenario path must give the same.
VERIFICATION_FIGURES = Path(__file__).resolve().parents[1] / "benchmarks/results/verification-2026-12-24.json"


@pytest.fixture(autouse=True)
def _collect_and_synchronise():
    yield
    gc.collect()
    MPI.COMM_WORLD.barrier()


@pytest.fixture
def comm():
    return MPI.COMM_WORLD


def pytest_report_header(config):
    import dolfinx
    return f"liverfx: dolfinx {dolfinx.__version__}, {MPI.COMM_WORLD.size} MPI rank(s)"


def _numbers(value, path=""):
    """Every number in a verification result by its path (``rows[3].force_N``); wall times left out."""
    if isinstance(value, dict):
        return {k: v for key, item in value.items() if key != "wall_time_s"
                for k, v in _numbers(item, f"{path}.{key}" if path else key).items()}
    if isinstance(value, (list, tuple)):
        return {k: v for i, item in enumerate(value) for k, v in _numbers(item, f"{path}[{i}]").items()}
    return {path: value}


#: How far a Newton iteration count may move on a dolfinx (and PETSc) other than the stored figures' own: the line
#: search and convergence tests differ between PETSc releases, the answers do not (measured on dolfinx 0.9.0 for
#: the 2 mm needle's slope, every iteration counted: 6160 against 0.5.2's 5945, +3.6 %, the same slope to 1e-12).
OTHER_VERSION_ITERATIONS_REL = 0.10


@pytest.fixture(scope="session")
def stored_figures():
    """``check(problem, case, result)``: every number of ``result`` is the stored one to 1e-6 (the stored figures
    are from one rank: on two, MUMPS replaces PETSc's LU and the iterates differ in the last digits). Iteration
    counts are a cost, not an answer: exact on the stored figures' dolfinx, within
    ``OTHER_VERSION_ITERATIONS_REL`` on another."""
    import dolfinx

    stored = json.loads(VERIFICATION_FIGURES.read_text())
    same_version = dolfinx.__version__ == stored["dolfinx_version"]

    def check(problem: str, case: str, result: dict) -> None:
        if MPI.COMM_WORLD.size != stored["ranks"]:
            pytest.skip(f"the stored figures are from {stored['ranks']} rank(s)")
        obtained, expected = _numbers(result), _numbers(stored[problem][case])
        assert obtained.keys() == expected.keys()
        counts = [] if same_version else [key for key in expected if key.endswith("iterations")]
        for key in counts:
            assert obtained.pop(key) == pytest.approx(expected.pop(key), rel=OTHER_VERSION_ITERATIONS_REL), key
        assert obtained == pytest.approx(expected, rel=1e-6, abs=0.0)

    return check
