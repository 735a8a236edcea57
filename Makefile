# The two commands of the README: `make demo` and `make test`. Both do the whole set-up first (scripts/setup),
# which skips what is already installed.
VENV ?= $(CURDIR)/.venv
PYTHON := $(VENV)/bin/python
NPROCS ?= 2
# Open MPI refuses root without these; vader's single-copy mode needs ptrace, which chroots and containers deny.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_btl_vader_single_copy_mechanism := none
export OMP_NUM_THREADS := 1
MPIRUN := mpirun -n $(NPROCS) --oversubscribe
# The serial half runs in pytest-xdist workers, one per core up to four (each holds its own dolfinx, about
# 0.3 GB); a test file stays on one worker, so its module fixtures are built once. nproc counts OMP_NUM_THREADS,
# which this file exports to the sub-make: the count is taken without it.
TEST_WORKERS ?= $(shell n=$$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc); [ $$n -gt 4 ] && n=4; echo $$n)

.PHONY: setup demo test test-serial test-mpi test-docker test-debian13 benchmark

setup:
	@VENV=$(VENV) scripts/setup

demo: setup
	$(PYTHON) -m liverfx.demos.insertion

# pytest exits 5 when no test ran, so an empty selection fails here too.
test: setup
	$(MAKE) --no-print-directory test-serial test-mpi

test-serial:
	$(PYTHON) -m pytest -n $(TEST_WORKERS) --dist loadfile

test-mpi:
	$(MPIRUN) $(PYTHON) -m pytest -m "not serial"

test-docker:
	scripts/check-docker

test-debian13:
	scripts/check-debian13

benchmark: setup
	$(PYTHON) benchmarks/materials.py
	$(PYTHON) benchmarks/insertion.py
	$(PYTHON) benchmarks/evaluate.py
