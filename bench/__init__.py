"""tubebench harness: scenarios, runner, timing, sweeps, reports and the CLI.

Importing this package pins BLAS/OpenMP threads to 1 before numpy loads
(METHODS.md section 5), and turns numpy's AVX-512 kernels off (``NPY_DISABLE_CPU_FEATURES``:
their exp, sin and friends differ in the last bit from the C library's, which the compiled
kernels call, so the python and compiled paths would no longer agree bit for bit; METHODS.md
4.6), and numpy's huge-page advice for large arrays off (``NUMPY_MADVISE_HUGEPAGE``: on the
CI's virtual machines the first touch of advised memory is slow and erratic, METHODS.md 5),
unless the caller has set them already; the settings in force are recorded in every
report (``bench.environment``).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# numpy's x86 dispatch targets with AVX-512 (names of other CPUs' features are ignored)
NUMPY_FEATURES_OFF = "X86_V4 AVX512_ICL AVX512_SPR"
os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", NUMPY_FEATURES_OFF)
os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
