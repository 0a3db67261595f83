"""``bench.runner``: the import path users know for :mod:`bench.sim.runner`.

Every name of ``bench.sim.runner`` reads through this module (PEP 562); code inside
``bench`` imports ``bench.sim.runner`` itself (docs/ARCHITECTURE.md, "Contracts").
"""

from typing import Any

from bench.sim import runner as _impl


def __getattr__(name: str) -> Any:
    return getattr(_impl, name)


def __dir__() -> list[str]:
    return dir(_impl)
