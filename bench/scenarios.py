"""``bench.scenarios``: the import path users know for :mod:`bench.sim.scenarios`.

Every name of ``bench.sim.scenarios`` reads through this module (PEP 562); code inside
``bench`` imports ``bench.sim.scenarios`` itself (docs/ARCHITECTURE.md, "Contracts").
"""

from typing import Any

from bench.sim import scenarios as _impl


def __getattr__(name: str) -> Any:
    return getattr(_impl, name)


def __dir__() -> list[str]:
    return dir(_impl)
