"""Controllers, registered by name (METHODS.md section 4).

>>> import controllers
>>> controllers.available()
['apf', 'cbf-central', 'cbf-distributed']
>>> ctrl = controllers.create("apf", tube=tube, r_s=0.4, r_a=0.8)

Built-in controllers are listed in ``_BUILTIN`` as "module:Class" and imported
on first use. External packages add theirs through the ``tubebench.controllers``
entry-point group (``name = "package.module:Class"``); tests and scripts may
call :func:`register` directly. A controller's tube is any :class:`TubeLike`
(``tube.Tube``, or a test double with the same queries); ``impl="compiled"`` needs a
:class:`CompiledTubeLike` (``tube.Tube``).

The classes (``Controller``, ``ControllerError``, ``Neighbours``, ...) load on first
access, so that ``import controllers.defaults`` stays light (``tubebench --help``
reads it without importing numpy or scipy).
"""

from __future__ import annotations

import functools
import importlib
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from controllers.base import (
        ACCELERATION,
        CENTRALIZED,
        DISTRIBUTED,
        VELOCITY,
        CallInfo,
        Controller,
        ControllerError,
    )
    from controllers.neighbours import Neighbours, find_neighbours
    from controllers.tube_protocol import CompiledTubeLike, TubeLike

__all__ = [
    "ACCELERATION",
    "CENTRALIZED",
    "DISTRIBUTED",
    "VELOCITY",
    "CallInfo",
    "CompiledTubeLike",
    "Controller",
    "ControllerError",
    "Neighbours",
    "TubeLike",
    "available",
    "create",
    "find_neighbours",
    "get_class",
    "register",
    "unregister",
]

ENTRY_POINT_GROUP = "tubebench.controllers"

_BUILTIN: dict[str, str] = {
    "apf": "controllers.apf:APF",
    "apf-panel": "controllers.apf_panel:APFPanel",
    "cbf-central": "controllers.cbf_central:CBFCentral",
    "cbf-distributed": "controllers.cbf_distributed:CBFDistributed",
}
_registered: dict[str, type[Controller] | str] = {}

# name -> module of the classes loaded on first access (module __getattr__, PEP 562)
_LAZY = {
    **dict.fromkeys(
        (
            "ACCELERATION",
            "CENTRALIZED",
            "DISTRIBUTED",
            "VELOCITY",
            "CallInfo",
            "Controller",
            "ControllerError",
        ),
        "controllers.base",
    ),
    **dict.fromkeys(("Neighbours", "find_neighbours"), "controllers.neighbours"),
    **dict.fromkeys(("CompiledTubeLike", "TubeLike"), "controllers.tube_protocol"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")


@functools.cache
def _entry_points() -> dict[str, str]:
    """The controllers packages register, read once per process (the metadata scan takes
    about 20 ms, and a sweep resolves hundreds of cells)."""
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _table() -> dict[str, type[Controller] | str]:
    return {**_BUILTIN, **_entry_points(), **_registered}


def available() -> list[str]:
    """Names of all controllers: built-in, from entry points, and registered."""
    return sorted(_table())


def register(name: str, cls: type[Controller] | str) -> None:
    """Register a controller class (or a "module:Class" path) under ``name``."""
    _registered[name] = cls


def unregister(name: str) -> None:
    """Remove a controller added with :func:`register`."""
    _registered.pop(name, None)


def get_class(name: str) -> type[Controller]:
    """The class registered under ``name``; an unknown name lists the known ones."""
    from controllers.base import Controller, ControllerError

    table = _table()
    if name not in table:
        raise ControllerError(f"unknown controller {name!r}; available: {', '.join(sorted(table))}")
    target = table[name]
    if isinstance(target, str):
        module_name, _, attr = target.partition(":")
        try:
            target = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise ControllerError(
                f"controller {name!r} is registered as {table[name]!r} but cannot be loaded: {exc}"
            ) from exc
    if not (isinstance(target, type) and issubclass(target, Controller)):
        raise ControllerError(f"controller {name!r} ({target!r}) is not a Controller subclass")
    return target


def create(name: str, *, tube: TubeLike, r_s: float, r_a: float, **params: Any) -> Controller:
    """Build controller ``name`` for ``tube`` with safety radius r_s and avoidance radius r_a [m].

    Other parameters default to ``controllers.defaults``; an unknown one is an error.
    The controller is named ``name`` everywhere (its ``describe()``, messages, tables),
    also when it is a plug-in whose class sets another ``name``.
    """
    cls = get_class(name)
    from controllers.defaults import IMPLS

    impl = params.get("impl")
    if impl in IMPLS and impl not in cls.impls:
        from controllers.base import ControllerError

        raise ControllerError(
            f"{name} has no {impl} implementation (it has {', '.join(cls.impls)})"
        )
    if impl in cls.impls and len(cls.impls) == 1:  # its only one: no impl parameter
        params = {k: v for k, v in params.items() if k != "impl"}
    ctrl = cls(tube=tube, r_s=r_s, r_a=r_a, **params)
    if ctrl.name != name:
        vars(ctrl)["name"] = name  # the registered (entry-point) name, as the user gives it
    return ctrl
