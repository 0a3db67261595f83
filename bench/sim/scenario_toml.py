"""Scenarios from TOML files (see ``examples/scenario.toml``): :func:`load`.

``bench.sim.scenarios.get`` takes a path ending in ``.toml`` and builds it here; the file
gives the tube (read by ``tube.load_tube``), the swarm's start (positions, or a
lattice built by :func:`bench.sim.scenario.lattice`) and the controller parameters. The
result is an ordinary :class:`~bench.sim.scenario.Scenario`, checked as every scenario
is; a file that cannot be read, holds unknown or missing keys, a number that is not
finite, or a ``[params.X]`` table that controller X does not accept (or no
controller X) is a :class:`~bench.sim.scenarios.ScenarioError` naming the file and key.
The scenario's ``options["content_hash"]`` is the hash of the parsed document
(comments and layout aside), so that results made from an edited file are not
taken for the old file's (``bench.tables.settings``).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

import tube as tube_pkg
from bench.files import content_hash
from bench.sim.scenario import Scenario, lattice
from bench.sim.scenario_checks import ScenarioError

_TOML_TOP = ("name", "description", "dt", "t_max", "eps_0", "tube", "swarm", "params")
_TOML_SWARM = ("positions", "s", "lam", "rho", "count", "twist", "v_max", "r_s", "r_a")
_RINGS = ("rho", "count", "twist")  # the lattice of a three-dimensional tube


def _only(table: dict[str, Any], accepted: Sequence[str], where: str) -> None:
    unknown = sorted(set(table) - set(accepted))
    if unknown:
        raise ScenarioError(
            f"{where}: unknown key {', '.join(unknown)}; accepted: {', '.join(accepted)}"
        )


def _non_finite(value: Any, where: str) -> str | None:
    """The key path of the first number in ``value`` that is not finite (None: none)."""
    if isinstance(value, float) and not math.isfinite(value):
        return where
    items = (
        value.items()
        if isinstance(value, dict)
        else enumerate(value)
        if isinstance(value, list)
        else ()
    )
    for key, item in items:
        inner = f"{where}.{key}" if isinstance(key, str) else f"{where}[{key}]"
        found = _non_finite(item, inner.lstrip("."))
        if found:
            return found
    return None


def _check_params(sc: Scenario, where: str) -> None:
    """Every ``[params.X]`` names a registered controller that is built with its values."""
    import controllers

    known = controllers.available()
    for name in sc.params:
        if name not in known:
            raise ScenarioError(
                f"{where} [params.{name}]: unknown controller {name!r}; available: "
                f"{', '.join(known)}"
            )
        try:
            sc.controller(name)
        except controllers.ControllerError as exc:
            raise ScenarioError(f"{where} [params.{name}]: {exc}") from None


def load(path: str | Path) -> Scenario:
    """A scenario from a TOML file (see ``examples/scenario.toml``).

    Top level: ``name`` (default: the file stem), ``description``, ``dt``, ``t_max``,
    ``eps_0``. ``[tube]`` is read by ``tube.load_tube``. ``[swarm]``: ``r_s``,
    ``r_a`` [m]; either ``positions = [[x, y], ...]`` [m] or a lattice ``s = [...]``
    (column arc lengths, back to front) and ``lam = [...]`` (row offsets along n_c)
    [m]; ``v_max`` [m/s], a number, one per robot, or for a lattice one per column.
    ``[params.<controller>]``: controller parameters, e.g. ``[params.apf] k2 = 1.0``.

    A three-dimensional tube (``[tube]`` points [x, y, z], METHODS.md 2.10) takes
    ``positions = [[x, y, z], ...]`` or a lattice of rings: ``s = [...]`` (columns),
    ``rho`` (their distance from the centre line [m]), ``count`` (robots per ring) and
    ``twist`` (each column turned against the one behind [rad], default pi / count),
    built by ``bench.sim.scenarios3d.ring_lattice``.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"scenario file {path} line {line}: not UTF-8 text (byte 0x{data[exc.start]:02x}); "
            "TOML files are UTF-8: save it in that encoding"
        ) from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"cannot read scenario file {path}: {exc}") from exc
    where = str(path)
    bad = _non_finite(doc, "")
    if bad:
        raise ScenarioError(f"{where}: {bad} is not a finite number; every number must be")
    _only(doc, _TOML_TOP, where)
    for key in ("tube", "swarm"):
        if not isinstance(doc.get(key), dict):
            raise ScenarioError(f"{where}: missing [{key}] table")
    try:
        t = tube_pkg.load_tube(doc["tube"])
    except tube_pkg.TubeError as exc:
        text = re.sub(r"\b(\w+): \1: ", r"\1: ", str(exc))  # "waypoints: waypoints: ..."
        raise tube_pkg.TubeError(f"{where} {text}") from None
    swarm = doc["swarm"]
    _only(swarm, _TOML_SWARM, f"{where} [swarm]")
    dim = getattr(t, "dim", 2)
    _lattice_keys(swarm, dim, where)
    for key in ("r_s", "r_a", "v_max"):
        if key not in swarm:
            raise ScenarioError(f"{where} [swarm]: missing {key}")
    _v_max_numbers(swarm["v_max"], where)
    v_max: Any = swarm["v_max"]
    if "positions" in swarm:
        if "s" in swarm or "lam" in swarm:
            raise ScenarioError(f"{where} [swarm]: give positions or a lattice (s, lam), not both")
        positions: Any = swarm["positions"]
    elif dim == 2 and "s" in swarm and "lam" in swarm:
        positions, col = lattice(cast(Any, t), swarm["s"], swarm["lam"])
        if isinstance(v_max, list) and len(v_max) == len(swarm["s"]):
            v_max = np.asarray(v_max, dtype=float)[col]
    elif dim == 3 and {"s", "rho", "count"} <= set(swarm):
        positions, col = _rings(t, swarm, where)
        if isinstance(v_max, list) and len(v_max) == len(swarm["s"]):
            v_max = np.asarray(v_max, dtype=float)[col]
    elif dim == 3:
        raise ScenarioError(
            f"{where} [swarm]: give positions = [[x, y, z], ...] or rings: s, rho and count"
        )
    else:
        raise ScenarioError(f"{where} [swarm]: give positions = [[x, y], ...] or both s and lam")
    _check_v_max(swarm, len(positions), where)
    params = doc.get("params", {})
    if not (isinstance(params, dict) and all(isinstance(v, dict) for v in params.values())):
        raise ScenarioError(f"{where}: [params] must hold one table per controller")
    extra = {k: doc[k] for k in ("dt", "t_max", "eps_0") if k in doc}
    for key, value in [("r_s", swarm["r_s"]), ("r_a", swarm["r_a"]), *extra.items()]:
        if isinstance(value, bool) or not isinstance(value, int | float):
            table = "[swarm] " if key in ("r_s", "r_a") else ""
            raise ScenarioError(
                f"{where} {table}{key}: expected a number, got {type(value).__name__} {value!r}"
            )
    sc = Scenario(
        str(doc.get("name", path.stem)),
        cast(Any, t),  # a Tube, or a Tube3D (Scenario.tube is typed as the plane Tube)
        positions,
        v_max,
        r_s=swarm["r_s"],
        r_a=swarm["r_a"],
        params=params,
        description=str(doc.get("description", "")),
        options={"file": str(path), "content_hash": content_hash(doc)},
        **extra,
    )
    _check_params(sc, where)
    return sc


def _lattice_keys(swarm: dict[str, Any], dim: int, where: str) -> None:
    """ScenarioError for a lattice key of the other dimension, or positions with one."""
    if dim == 3 and "lam" in swarm:
        raise ScenarioError(
            f"{where} [swarm] lam: the plane lattice's row offsets; a three-dimensional tube "
            "takes rings: s, rho, count (and twist)"
        )
    ring = [k for k in _RINGS if k in swarm]
    if dim == 2 and ring:
        raise ScenarioError(
            f"{where} [swarm] {ring[0]}: a key of the rings of a three-dimensional tube; a "
            "plane tube takes s and lam"
        )
    if "positions" in swarm and ring:
        raise ScenarioError(f"{where} [swarm]: give positions or rings (s, rho, count), not both")


def _rings(t: Any, swarm: dict[str, Any], where: str) -> tuple[Any, Any]:
    """The ring lattice of a three-dimensional tube's [swarm] (``scenarios3d.ring_lattice``)."""
    from bench.sim.scenarios3d import ring_lattice

    s, rho, count = swarm["s"], swarm["rho"], swarm["count"]
    if not (isinstance(s, list) and s and all(_is_number(x) for x in s)):
        raise ScenarioError(f"{where} [swarm] s: expected a list of arc lengths [m], got {s!r}")
    if not (_is_number(rho) and rho >= 0):
        raise ScenarioError(f"{where} [swarm] rho: expected a distance >= 0 [m], got {rho!r}")
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ScenarioError(f"{where} [swarm] count: expected a whole number >= 1, got {count!r}")
    twist = swarm.get("twist", math.pi / count)
    if not _is_number(twist):
        raise ScenarioError(f"{where} [swarm] twist: expected an angle [rad], got {twist!r}")
    return ring_lattice(t, s, float(rho), count, float(twist))


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float)


def _v_max_numbers(v_max: Any, where: str) -> None:
    """ScenarioError unless ``v_max`` is a number or a list of numbers."""
    values = v_max if isinstance(v_max, list) else [v_max]
    bad = [v for v in values if isinstance(v, bool) or not isinstance(v, int | float)]
    if bad:
        raise ScenarioError(
            f"{where} [swarm] v_max: expected numbers [m/s], got {type(bad[0]).__name__} {bad[0]!r}"
        )


def _check_v_max(swarm: dict[str, Any], robots: int, where: str) -> None:
    """ScenarioError unless ``v_max`` is a number, one per robot or (a lattice) one per
    column."""
    v_max = swarm["v_max"]
    columns = len(swarm["s"]) if "s" in swarm and isinstance(swarm["s"], list) else None
    if not isinstance(v_max, list) or len(v_max) in (1, robots, columns):
        return
    per_column = f" or one per column ({columns})" if columns is not None else ""
    raise ScenarioError(
        f"{where} [swarm] v_max: {len(v_max)} values for {robots} robots; give one number, "
        f"one per robot ({robots}){per_column}"
    )
