"""Shared test set-up: every test runs serially and, unless marked ``serial``, under ``mpirun -n 2``.

After each test the garbage collector runs on every rank together (PETSc objects are collective: destroying
them on one rank only deadlocks the next collective call) and the ranks meet at a barrier, so that one test's
late collective work cannot interleave with the next test's.
"""

import gc

import pytest
from mpi4py import MPI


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
