"""tubebench harness: scenarios, runner, timing, sweeps, reports and the CLI.

Importing this package pins BLAS/OpenMP threads to 1 before numpy loads
(METHODS.md section 5), unless the caller has set them already; the settings in force
are recorded in every report (``bench.environment``).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
