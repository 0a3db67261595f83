# tubebench: `make test` and `make bench` set everything up themselves.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
KERNELS := $(VENV)/.kernels
# BLAS/OpenMP threads pinned to 1 (METHODS.md 5); bench/__init__ sets them too.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
# numpy's AVX-512 kernels off (bench/__init__ too): their exp and sin differ in the last bit
# from the C library's that the compiled kernels call (METHODS.md 4.6)
export NPY_DISABLE_CPU_FEATURES := X86_V4 AVX512_ICL AVX512_SPR
# numpy's huge-page advice off (bench/__init__ too): on the CI's virtual machines the first
# touch of advised memory is slow and erratic (METHODS.md 5)
export NUMPY_MADVISE_HUGEPAGE := 0

.PHONY: all setup kernels kernel-parts test lint pytest bench bench-full reference docs-figures perf-check perf-check-against perf-baseline clean

all: test

# Python writes the bytecode of the modules it imports (__pycache__) even where the calling
# environment says not to: with PYTHONDONTWRITEBYTECODE set (as on the development machines)
# and the packages installed without bytecode (--no-compile below), every process compiled
# each module it imported again, about 4 s of each start (scipy, cvxpy, pandas, numba).
unexport PYTHONDONTWRITEBYTECODE

# --no-compile: no byte-compiling of every installed module (a fresh install took 132 s with it,
# 46 s without, on the 2-core AMD EPYC; plotly's thousands of files most); Python compiles the
# modules it imports on first use.
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --no-compile -c constraints.txt -e '.[dev,dask]'
	touch $(STAMP)

# The numba kernels compiled into numba's on-disk cache, as a build step of the set-up
# (docs/METHODS.md 4.6: about 3.5 min of one core on the slow 2-core AMD EPYC, once per
# clone); a changed kernel source recompiles on its first use, so this only moves the cost.
# Two processes compile disjoint kernel groups side by side (make -j: each its own numba
# cache files), after one check of the cache (a stale cache is dropped once, not by both).
KERNEL_SOURCES := $(wildcard controllers/compiled/*.py tube/*_kernel.py tube/seed_grid.py)
$(VENV)/.kernel-cache: $(STAMP) $(KERNEL_SOURCES)
	$(BIN)/python -c 'from controllers.compiled import check_cache; check_cache()'
	touch $@
$(VENV)/.kernels-a: $(VENV)/.kernel-cache
	$(BIN)/python -m controllers.compiled --only=apf,cbf-distributed,cbf-central >/dev/null
	$(BIN)/python -m tube.seed_grid
	$(BIN)/python -m tube.curve_kernel
	$(BIN)/python -m tube.walls_kernel
	$(BIN)/python -m tube.crossings_kernel
	touch $@
$(VENV)/.kernels-b: $(VENV)/.kernel-cache
	$(BIN)/python -m controllers.compiled --only=apf-panel,3d >/dev/null
	touch $@
kernel-parts: $(VENV)/.kernels-a $(VENV)/.kernels-b
$(KERNELS): $(STAMP) $(KERNEL_SOURCES)
	$(MAKE) --no-print-directory -j2 kernel-parts
	touch $(KERNELS)

kernels: $(KERNELS)

setup: $(STAMP) $(KERNELS)

lint: $(STAMP)
	$(BIN)/ruff check tube controllers bench tests
	$(BIN)/ruff format --check tube controllers bench tests
	$(BIN)/mypy
	$(BIN)/lint-imports

# pytest exits 5 when it collects nothing; that is a failure here, as every non-zero code is.
# In parallel on every core (pytest-xdist; PYTEST_WORKERS=0 runs serially): tests sharing an
# expensive fixture run on one worker (--dist loadgroup, groups made in tests/conftest.py),
# and the order of the groups and tests is the one conftest gives (--no-loadscope-reorder).
PYTEST_WORKERS ?= logical
pytest: $(STAMP)
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup --no-loadscope-reorder

# lint (mypy) beside the kernel compile's two processes, then the tests on every core
test: $(STAMP)
	$(MAKE) --no-print-directory -j3 lint kernel-parts
	$(MAKE) --no-print-directory kernels
	$(MAKE) --no-print-directory pytest

bench: $(STAMP) $(KERNELS)
	$(BIN)/tubebench bench --out results/latest

# Overwrites the committed results/reference/ (README "Reference results": when to regenerate),
# rebuilds its REPORT.md and REPORT.html from the copied files (what a reader of the folder
# can rebuild), then rewrites the figures docs/METHODS.md and README.md quote from it.
reference: $(STAMP) $(KERNELS)
	$(BIN)/tubebench bench --out results/latest --reference results/reference
	$(BIN)/tubebench report results/reference --in-place
	$(MAKE) --no-print-directory docs-figures

# The generated blocks of docs/METHODS.md and README.md (<!-- generated:NAME:begin -->)
# written from results/reference/ (docs/METHODS.md 9); --check, as the tests do, only compares.
docs-figures: $(STAMP)
	$(BIN)/python -m bench.report.doc_figures

# The heavy parts: the bench's full plan (docs/METHODS.md 5, 9: more passes of the scaling
# series, cbf-central's naive all-pairs form and its own states at every M; resumes
# results/latest, so its report shows the default run and these together), then the full
# robustness grid and the margin search (docs/METHODS.md 3.2): hours on 2 cores;
# resumable, so an interrupted run continues where it stopped.
bench-full: $(STAMP) $(KERNELS)
	$(BIN)/tubebench bench --full --out results/latest
	$(BIN)/tubebench robustness --out results/full --margin-search

# PERF_FACTOR: allowed slowdown of a normalized timing metric (see bench/perf/compare.py).
PERF_FACTOR ?= 1.5
perf-check: $(STAMP) $(KERNELS)
	$(BIN)/tubebench perf-check --quick --factor $(PERF_FACTOR) --save results/perf-check.json

# REV: the revision to compare the working tree with, both measured now (pull requests: their base).
REV ?= origin/main
perf-check-against: $(STAMP) $(KERNELS)
	$(BIN)/tubebench perf-check --quick --factor $(PERF_FACTOR) --against $(REV) --save results/perf-check.json

perf-baseline: $(STAMP) $(KERNELS)
	$(BIN)/tubebench perf-check --write-baseline results/baseline/perf.json

clean:
	rm -rf $(VENV) results/latest .pytest_cache .mypy_cache .ruff_cache .import_linter_cache
