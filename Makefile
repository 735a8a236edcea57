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

# Each half names its ten slowest tests; test-fast leaves out those marked slow (over about a minute each).
PYTEST_REPORT := --durations=10
FAST := not slow

.PHONY: setup demo test test-fast test-serial test-mpi test-docker test-debian13 benchmark

setup:
	@VENV=$(VENV) scripts/setup

demo: setup
	$(PYTHON) -m liverfx.demos.insertion

# pytest exits 5 when no test ran, so an empty selection fails here too.
test: setup
	@start=$$(date +%s); $(MAKE) --no-print-directory test-serial test-mpi && \
	echo "make test: passed in $$(( $$(date +%s) - start )) s"

# While working: the same two halves without the slow tests (CI and make test run everything).
test-fast: setup
	@start=$$(date +%s); $(MAKE) --no-print-directory test-serial test-mpi MARKS="$(FAST)" && \
	echo "make test-fast: passed in $$(( $$(date +%s) - start )) s"

test-serial:
	$(PYTHON) -m pytest -n $(TEST_WORKERS) --dist loadfile $(PYTEST_REPORT) $(if $(MARKS),-m "$(MARKS)")

test-mpi:
	$(MPIRUN) $(PYTHON) -m pytest $(PYTEST_REPORT) -m "not serial$(if $(MARKS), and ($(MARKS)))"

test-docker:
	scripts/check-docker

test-debian13:
	scripts/check-debian13

benchmark: setup
	$(PYTHON) benchmarks/materials.py
	$(PYTHON) benchmarks/kernels.py
	$(PYTHON) benchmarks/interactive.py
	$(PYTHON) benchmarks/newton.py
	test -x benchmarks/.venv-felupe/bin/python || $(PYTHON) benchmarks/peer.py --setup-peer
	$(PYTHON) benchmarks/peer.py
	$(PYTHON) benchmarks/insertion.py
	$(PYTHON) benchmarks/evaluate.py
