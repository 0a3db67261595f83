"""The settings of a result cell: everything that changes its rows (METHODS.md 6.1).

A cell's settings are one flat dict, name -> value, made of

- its key: the table's cell-key columns, in their table form (``bench.tables.schema``);
- what the cell resolves from its scenario: ``dt``, the horizon, ``scenario_hash``
  (:func:`scenario_hash`: the content of a TOML scenario; a preset is its name and
  parameters, which are key columns);
- :func:`controller_settings`: every entry of the controller's ``describe()``, every
  controller parameter given (a plug-in's ``describe()`` may list fewer), and the
  settings of each QP solver back end the controller holds;
- :func:`field_settings`: every field of the cell's dataclass not yet there, unless
  the field is marked ``field(metadata=NOT_A_SETTING)`` (an output folder, which
  rows to make).

So a parameter that a controller's ``describe()`` gains, or a field a cell gains,
joins the settings, and with them the resume check, with no change here.
:func:`to_columns` writes them as the table's settings columns plus JSON in its
``settings`` column, :func:`from_row` reads them back, :func:`differences`
compares two sets.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from bench import files
from bench.tables.schema import (
    NA,
    SETTINGS_COLUMN,
    VERSION,
    VERSION_COLUMN,
    Table,
    unknown_settings,
)

if TYPE_CHECKING:
    from bench.sim.scenarios import Scenario
    from controllers import Controller

NOT_A_SETTING = {"setting": False}  # dataclass field metadata: not recorded, not compared


def scenario_hash(sc: Scenario) -> str:
    """The content hash of a TOML scenario (``options["content_hash"]``); ``-`` for a preset,
    whose parameters (robots, density) are key columns and whose content is code."""
    return str(sc.options.get("content_hash", NA))


def controller_settings(ctrl: Controller, given: Mapping[str, Any]) -> dict[str, Any]:
    """``describe()``, the ``given`` parameters it lacks, and ``<attr>_settings`` of each
    solver back end the controller holds (``controllers.solvers.Backend``).

    A given parameter that ``describe()`` lacks and that equals the controller's own
    default (its ``defaults`` table: the CBFs' w, w1, row_check_tol) is left out: the
    run is the one made without it, so a folder made without it resumes.
    """
    from controllers.solvers import Backend

    own = getattr(ctrl, "defaults", None) or {}
    kept = {
        k: v for k, v in dict(given).items() if not (k in own and canonical(own[k]) == canonical(v))
    }
    out = {**kept, **ctrl.describe()}
    for attr, value in sorted(vars(ctrl).items()):
        if isinstance(value, Backend):
            out[f"{attr.strip('_')}_settings"] = dict(value.settings)
    return out


def cell_settings(
    cell: Any, resolved: Mapping[str, Any], ctrl: Controller, given: Mapping[str, Any]
) -> dict[str, Any]:
    """A cell's settings: ``resolved`` (its key and what it resolved from the scenario),
    then :func:`controller_settings` and :func:`field_settings` not already there."""
    out = dict(resolved)
    out |= {k: v for k, v in controller_settings(ctrl, given).items() if k not in out}
    return {**out, **field_settings(cell, out)}


def field_settings(cell: Any, skip: Mapping[str, Any]) -> dict[str, Any]:
    """The dataclass fields of ``cell`` that are settings and not in ``skip``."""
    return {
        f.name: getattr(cell, f.name)
        for f in dataclasses.fields(cell)
        if f.init and f.metadata.get("setting", True) and f.name not in skip
    }


# -- comparing --------------------------------------------------------------------


def canonical(value: Any) -> Any:
    """A comparable form: numbers as floats (5 == 5.0), None / NaN / ``-`` as None,
    sequences as tuples, mappings as sorted tuples of pairs."""
    if value is None or (isinstance(value, str) and value == NA):
        return None
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | float | np.integer | np.floating):
        x = float(value)
        return None if math.isnan(x) else x
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), canonical(v)) for k, v in value.items()))
    if isinstance(value, list | tuple | np.ndarray):
        return tuple(canonical(v) for v in value)
    return str(value)


def show(value: Any) -> str:
    """A setting's value as the messages print it."""
    value = canonical(value)
    if value is None:
        return "none"
    if isinstance(value, float):
        return f"{value:.10g}"
    return str(value) if isinstance(value, bool | str) else json.dumps(files.to_jsonable(value))


def differences(
    stored: Mapping[str, Any], planned: Mapping[str, Any], ignore: tuple[str, ...] = ()
) -> list[tuple[str, Any, Any]]:
    """(name, stored value, planned value) of each setting that differs, by name. A
    setting missing on one side counts as None there (shown as ``not recorded``): a
    setting added later whose default is None matches rows made before it."""
    out = []
    missing = "not recorded"
    for name in sorted(set(stored) | set(planned)):
        if name in ignore:
            continue
        if canonical(stored.get(name)) != canonical(planned.get(name)):
            out.append((name, stored.get(name, missing), planned.get(name, missing)))
    return out


def describe_differences(diffs: list[tuple[str, Any, Any]], left: str, right: str) -> str:
    """``"t_max 3 in the file, 60 now; dt ..."`` for the first three, then a count."""
    shown = [f"{n} {show(a)} {left}, {show(b)} {right}" for n, a, b in diffs[:3]]
    more = f" (and {len(diffs) - 3} more)" if len(diffs) > 3 else ""
    return "; ".join(shown) + more


# -- in the table ------------------------------------------------------------------


def to_columns(settings: Mapping[str, Any], table: Table) -> dict[str, Any]:
    """The row entries of ``settings``: its :attr:`Table.settings` columns (not recorded,
    NaN or ``-``, where it has none), the rest (not a column) as JSON in the ``settings``
    column, and ``schema_version``."""
    rest = {k: v for k, v in settings.items() if k not in table.columns}
    unknown = unknown_settings(table)
    out = {
        c: settings[c] if c in settings else unknown[c]
        for c in table.settings
        if c in settings or c in unknown
    }
    out[SETTINGS_COLUMN] = json.dumps(
        files.to_jsonable(rest), sort_keys=True, separators=(",", ":")
    )
    out[VERSION_COLUMN] = VERSION
    return out


def from_row(row: Mapping[str, Any], table: Table) -> dict[str, Any] | None:
    """The settings recorded in a row (cell key, settings columns, JSON); None if the row
    has none (a file of schema version 1, or a row made without settings)."""
    text = str(row.get(SETTINGS_COLUMN, NA))
    if text == NA:
        return None
    try:
        rest = json.loads(text)
    except json.JSONDecodeError:
        return None
    if not isinstance(rest, dict):
        return None
    out = {c: row[c] for c in (*table.cell_key, *table.settings)}
    out.update(rest)
    return out
