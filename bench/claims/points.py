"""The measured points the claims judge: a method at one M, pooled over the sweep's passes.

:class:`TimingData` joins ``timing.csv`` with the raw samples of its cells
(``bench.timing.store``). A :class:`Point` is one method at one M in one unit and
state family: the median of all its values over every pass (``repeat``) and its
bootstrap draws (``bench.claims.bootstrap``: the states are the clusters). Without raw
samples a point falls back on its rows' figures (median, 5th and 95th percentiles,
K): its draws are log-normal with the standard error of a median of K states, so
``timing.csv`` alone still gives every statistic an interval. :meth:`TimingData.series`
pools the passes into one row per M for the report's tables and figures (exact
statistics from the samples, else the median over passes of each row figure).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from bench import defaults
from bench.claims.bootstrap import DRAWS, MIN_STATES, Resampler, row_sigma
from bench.claims.common import (
    SECTION_COLUMNS,
    VIEW,
    empty_like,
    main_density,
    main_scenario,
    method_rows,
)
from bench.claims.methods import Method
from bench.tables import schema
from bench.timing.samples import Samples
from bench.timing.store import SampleStore
from bench.timing.summary import time_statistics, unit_values

FloatArray = NDArray[np.float64]


@dataclass
class Point:
    """One method at one M in one unit: the median of its pooled values and its draws.

    part: ``total`` (the call's wall time) or ``sections`` (geometry + build + solve);
    estimate [us]; draws: bootstrap draws of it (None: no interval); passes and
    states (K, distinct recorded states): what it rests on; trimmed: a pass stopped at
    its budget, or the method's series was cut short (``TimingData.cut``); raw: from the
    raw samples.
    """

    method: Method
    robots: int
    unit: str
    part: str
    estimate: float
    draws: FloatArray | None
    passes: int
    states: int
    trimmed: bool
    raw: bool


@dataclass
class Estimate:
    """A median [us] pooled over passes and its bootstrap draws (None: no interval);
    passes and states (K): what it rests on; raw: from the raw samples."""

    estimate: float
    draws: FloatArray | None
    passes: int
    states: int
    raw: bool


class TimingData:
    """``timing.csv`` (``table``) with its raw samples and the series a plan cut short.

    cut: method key -> why its series stops before the planned M (``bench.json``).
    """

    def __init__(
        self,
        table: pd.DataFrame | None,
        samples: SampleStore | None = None,
        cut: dict[str, str] | None = None,
        draws: int = DRAWS,
    ) -> None:
        table = table if table is not None else empty_like(None)
        # each row's cell-key text, once: it names the row's samples file
        self.table = table.assign(_cell=schema.key_strings(table, schema.TIMING.cell_key))
        self._rows: dict[tuple[Any, ...], pd.DataFrame] = {}
        scen = main_scenario(self.table)
        base = self.table[self.table["scenario"] == scen]
        self._main_density = main_density(base)
        self._by_controller = {str(c): g for c, g in base.groupby("controller", sort=False)}
        self.samples = samples if samples is not None else SampleStore()
        self.cut = dict(cut or {})
        passes = int(self.table["repeat"].nunique()) if len(self.table) else 1
        self.resampler = Resampler(passes, draws)
        self._points: dict[tuple[Any, ...], Point | None] = {}
        self._series: dict[tuple[Any, ...], pd.DataFrame] = {}
        self._values: dict[tuple[int, str, str], tuple[FloatArray, NDArray[np.int64]]] = {}

    @property
    def passes(self) -> int:
        return self.resampler.passes

    def rows(self, method: Method, unit: str, **where: Any) -> pd.DataFrame:
        """``method_rows`` of the table (cached; a ``_cell`` column holds the key text)."""
        memo = (method.key, unit, *sorted((k, str(v)) for k, v in where.items()))
        if memo not in self._rows:
            if where.get("density", "main") == "main":
                where = {**where, "density": self._main_density}
            part = self._by_controller.get(method.controller, self.table.iloc[0:0])
            self._rows[memo] = method_rows(part, method, unit, **where)
        return self._rows[memo]

    def robots(self, method: Method, unit: str, **where: Any) -> list[int]:
        """The robot counts measured for ``method`` (ascending)."""
        return sorted(int(m) for m in self.rows(method, unit, **where)["robots"].unique())

    def families(self) -> list[str]:
        """The state families in the table, the default first."""
        have = set(self.table["states_from"]) if len(self.table) else set()
        order = [f for f in defaults.STATE_FAMILIES if f in have]
        return order + sorted(have - set(order))

    def point(
        self,
        method: Method,
        robots: int,
        unit: str,
        part: str = "total",
        *,
        states_from: str = defaults.REFERENCE_CONTROLLER,
        density: float | str | None = "main",
        view: str = VIEW,
    ) -> Point | None:
        """The method at ``robots`` (None if not measured); cached."""
        memo = (method.key, robots, unit, part, states_from, str(density), view)
        if memo not in self._points:
            rows = self.rows(method, unit, view=view, density=density, states_from=states_from)
            rows = rows[rows["robots"] == robots]
            self._points[memo] = self._point(method, robots, unit, part, rows, memo)
        return self._points[memo]

    def _point(
        self,
        method: Method,
        robots: int,
        unit: str,
        part: str,
        rows: pd.DataFrame,
        memo: tuple[Any, ...],
    ) -> Point | None:
        rows = rows[rows["calls"] > 0]
        if rows.empty:
            return None
        trimmed = bool(rows["budget_hit"].any()) or method.key in self.cut
        # the states it was timed on (family, M, density, view): shared by the methods
        # timed on them, so that their draws pair (bench.claims.bootstrap)
        states_key = "|".join(map(str, (memo[4], robots, memo[5], memo[6])))
        got = self.estimate(rows, unit, part, states_key, "|".join(map(str, memo)))
        if got is None:
            return None
        est, draws, n, states, raw = got.estimate, got.draws, got.passes, got.states, got.raw
        return Point(method, robots, unit, part, est, draws, n, states, trimmed, raw)

    def estimate(
        self, rows: pd.DataFrame, unit: str, part: str, states_key: str, label: str
    ) -> Estimate | None:
        """The median of ``rows`` (rows of :attr:`table`, one per pass) in ``unit``,
        pooled over their passes, and its bootstrap draws (None if nothing was timed).

        From the raw samples when every row has them: the two-stage draws seeded by
        ``states_key`` (rows timed on the same states with the same key draw alike);
        else from the rows' figures, log-normal draws seeded by ``label``. Fewer than
        ``MIN_STATES`` states: no draws.
        """
        passes = self._passes(rows, unit, part)
        if passes is not None:
            values = np.concatenate([v for v, _ in passes])
            values = values[np.isfinite(values)]
            if not len(values):
                return None
            states = len(np.unique(np.concatenate([s[np.isfinite(v)] for v, s in passes])))
            draws = self.resampler.medians(passes, states_key) if states >= MIN_STATES else None
            return Estimate(float(np.median(values)), draws, len(passes), states, True)
        per_pass = _row_values(rows, part)
        if not np.isfinite(per_pass).any():
            return None
        est = float(np.nanmedian(per_pass))
        states = int(rows["states"].max())
        sigma = row_sigma(rows["p5_us"], rows["p95_us"], per_pass, states)
        draws = self.resampler.lognormal(est, sigma, states, label)
        ok = bool(np.isfinite(draws).all()) and states >= MIN_STATES
        return Estimate(est, draws if ok else None, len(per_pass), states, False)

    def _samples(self, rows: pd.DataFrame) -> list[Samples] | None:
        """The raw pass of each row (None if any is missing)."""
        out = []
        for text, mode, view in zip(rows["_cell"], rows["mode"], rows["view"], strict=True):
            s = self.samples.get(text, str(mode), str(view))
            if s is None or s.calls == 0:
                return None
            out.append(s)
        return out

    def _passes(
        self, rows: pd.DataFrame, unit: str, part: str
    ) -> list[tuple[FloatArray, NDArray[np.int64]]] | None:
        """Per repeat, the raw values in ``unit`` and their states (None if any is missing)."""
        passes = self._samples(rows)
        return None if passes is None else [self._unit_values(s, unit, part) for s in passes]

    def neighbours(
        self, method: Method, robots: int, states_from: str, density: float | str | None
    ) -> float:
        """Mean neighbours per robot over the recorded states the method was timed on
        (2 x pairs / robots per state, from the raw samples; NaN without them)."""
        rows = self.rows(method, "robot", density=density, states_from=states_from)
        rows = rows[rows["robots"] == robots]
        for text, mode, view in zip(rows["_cell"], rows["mode"], rows["view"], strict=True):
            s = self.samples.get(text, str(mode), str(view))
            if s is not None and len(s.state_pairs) and (s.state_pairs >= 0).all():
                return float(np.mean(2.0 * s.state_pairs / np.maximum(s.state_robots, 1)))
        return math.nan

    def series(self, method: Method, unit: str, **where: Any) -> pd.DataFrame:
        """One row per M, pooled over the passes (see the module docstring); cached, a copy."""
        memo = (method.key, unit, *sorted((k, str(v)) for k, v in where.items()))
        if memo not in self._series:
            rows = self.rows(method, unit, **where)
            out = [self._pooled_row(grp) for _, grp in rows.groupby("robots", sort=True)]
            self._series[memo] = pd.DataFrame(out).reset_index(drop=True) if out else rows
        return self._series[memo].copy()

    def _unit_values(
        self, s: Samples, unit: str, part: str = "total"
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """``unit_values(s, unit, part)``, cached per pass (the figures and claims ask again)."""
        memo = (id(s), unit, part)
        if memo not in self._values:
            self._values[memo] = unit_values(s, unit, part)
        return self._values[memo]

    def _pooled_row(self, grp: pd.DataFrame) -> dict[str, Any]:
        row = grp.iloc[0].to_dict()
        floats = [c for c in schema.TIMING.measures if schema.TIMING.columns[c] == "float"]
        row.update(grp[floats].median(skipna=True).to_dict())
        row.update(
            calls=int(grp["calls"].sum()),
            setups=int(grp["setups"].sum()),
            infeasible=int(grp["infeasible"].sum()),
            budget_hit=bool(grp["budget_hit"].any()),
            passes=len(grp),
        )
        timed = grp[grp["calls"] > 0]
        passes = self._samples(timed) if len(timed) else None
        if not passes:
            return row
        unit = str(row["unit"])
        row.update(time_statistics(np.concatenate([self._unit_values(s, unit)[0] for s in passes])))
        for part in ("geometry", "build", "solve", "overhead"):
            values = np.concatenate([self._unit_values(s, unit, part)[0] for s in passes])
            finite = values[np.isfinite(values)]
            row[f"{part}_median_us"] = float(np.median(finite)) if len(finite) else math.nan
        return row


def _row_values(rows: pd.DataFrame, part: str) -> FloatArray:
    """Per row (pass), its median of ``part`` from the row's own figures."""
    if part == "total":
        return rows["median_us"].to_numpy(dtype=float)
    if part == "sections":
        parts = rows[list(SECTION_COLUMNS)].to_numpy(dtype=float)
        total = np.nansum(parts, axis=1)
        total[np.all(np.isnan(parts), axis=1)] = np.nan
        return total
    return rows[f"{part}_median_us"].to_numpy(dtype=float)
