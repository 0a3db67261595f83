"""``python -m controllers.compiled [--no-loop] [--only=GROUP,GROUP]``: compile or load the
kernels and print the seconds; ``--no-loop`` leaves out the compiled closed loop's kernels
(METHODS.md 3.3), ``--only`` compiles the named groups of ``KERNEL_GROUPS`` (default: all).
A bad group name is a one-line error, exit 2."""

from __future__ import annotations

import sys

from controllers.base import ControllerError
from controllers.compiled import KERNEL_GROUPS, warm_up


def main(argv: list[str]) -> int:
    only: tuple[str, ...] = KERNEL_GROUPS
    for arg in argv:
        if arg.startswith("--only="):
            only = tuple(g for g in arg.removeprefix("--only=").split(",") if g)
        elif arg != "--no-loop":
            print(f"python -m controllers.compiled: unknown argument {arg!r}", file=sys.stderr)
            return 2
    try:
        seconds = warm_up(closed_loop="--no-loop" not in argv, only=only)
    except ControllerError as exc:
        print(f"python -m controllers.compiled: {exc}", file=sys.stderr)
        return 2
    for name, took in seconds.items():
        print(f"{name}: {took:.2f} s (compile, or load from numba's cache, and first calls)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
