"""``python -m controllers.compiled``: compile or load every kernel and print the seconds."""

from __future__ import annotations

from controllers.compiled import warm_up

if __name__ == "__main__":
    for name, seconds in warm_up().items():
        print(f"{name}: {seconds:.2f} s (compile, or load from numba's cache, and first calls)")
