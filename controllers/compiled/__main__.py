"""``python -m controllers.compiled [--no-loop]``: compile or load every kernel and print
the seconds; ``--no-loop`` leaves out the compiled closed loop's kernels (METHODS.md 3.3)."""

from __future__ import annotations

import sys

from controllers.compiled import warm_up

if __name__ == "__main__":
    for name, seconds in warm_up(closed_loop="--no-loop" not in sys.argv[1:]).items():
        print(f"{name}: {seconds:.2f} s (compile, or load from numba's cache, and first calls)")
