"""The strongest centralized CBF of each implementation, chosen by measurement (METHODS.md
4.5, "The strongest CBF"; 9).

The candidates are cbf-central's configurations (solver, warm or cold start, relaxation,
tolerance, and on the python path the decomposed call) timed in one implementation on the
main swarm family's replay, neighbour form, per step. A configuration is *checked* at M
when its row of the selection pass has every call answered (``failed`` = 0) and its
answers passed the check of ``bench.timing.answers`` (feasible and optimal against cvxpy).

- *Per M*: the checked configuration with the smallest median per step on the selection
  pass (``SELECT_PASS`` = 0) is selected; its figure is then read on the measuring passes
  (every later pass) only, so that a configuration that won pass 0 by noise is not also
  measured on the noise that made it win (no winner's curse). The stitched curve (a
  solver per M) is shown and read, never judged.
- *Single*: over the M at which the implementation's default configuration is checked
  (python: ``controllers.defaults``; compiled: its one configuration), the configurations
  checked at every one of them; the one with the smallest geometric mean of its selection
  medians is the strongest single configuration. Claims (a) and (b) judge it like every
  other configuration (:func:`extra_methods`: a solver configuration outside the scaling
  series joins the judgements, measured on the measuring passes only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from bench import defaults
from bench.claims.common import VIEW, default_rows, main_density, main_scenario
from bench.claims.methods import (
    APF_CENTRAL,
    CBF_CENTRAL,
    CBF_CENTRAL_COMPILED,
    CBF_CENTRAL_DECOMPOSED,
    Method,
    Pair,
)
from bench.tables.schema import NA

SELECT_PASS = 0  # the pass a configuration is selected on; later passes measure it
CONFIG = ("impl", "solver", "warm", "relax", "tol", "decompose")


@dataclass(frozen=True, order=True)
class Config:
    """One configuration of cbf-central (the table's values of :data:`CONFIG`)."""

    impl: str
    solver: str
    warm: str
    relax: str
    tol: float
    decompose: str

    @property
    def label(self) -> str:
        """'osqp, warm', 'osqp, warm, decomposed', 'compiled (osqp for the rest)'."""
        if self.impl != "python":
            return f"{self.impl} (DAQP components, {self.solver} for the rest)"
        decomposed = ", decomposed" if self.decompose == "on" else ""
        return f"{self.solver}, {self.warm}{decomposed}"

    def mask(self, rows: pd.DataFrame) -> pd.Series:
        """The rows of this configuration."""
        out = pd.Series(True, index=rows.index)
        for col in CONFIG:
            value = getattr(self, col)
            if col == "tol":
                out &= np.isclose(rows[col].to_numpy(dtype=float), value, rtol=1e-9)
            else:
                out &= rows[col] == value
        return out


@dataclass(frozen=True)
class Pick:
    """The configuration selected at one M: its selection median [us] and its median on the
    measuring passes [us] (NaN: not measured there), among ``candidates`` checked ones."""

    robots: int
    config: Config
    selected_us: float
    measured_us: float
    candidates: int


@dataclass(frozen=True)
class Strongest:
    """One implementation's strongest CBF: the per-M picks and the strongest single
    configuration (None: none is checked at every M of ``robots``), with its selection and
    measuring medians per M."""

    impl: str
    states_from: str
    picks: tuple[Pick, ...]
    single: Config | None
    robots: tuple[int, ...]
    single_selected_us: dict[int, float]
    single_measured_us: dict[int, float]


def candidate_rows(timing: pd.DataFrame, states_from: str = defaults.REFERENCE_CONTROLLER):
    """cbf-central's replay rows per step (centralized), neighbour form, on the main
    scenario and density of ``states_from``'s states: every configuration, every pass."""
    scen = main_scenario(timing)
    rows = timing[
        (timing["scenario"] == scen)
        & (timing["controller"] == "cbf-central")
        & (timing["mode"] == "centralized")
        & (timing["unit"] == "step")
        & (timing["view"] == VIEW)
        & (timing["states_from"] == states_from)
        & (timing["pairs"].replace({NA: "neighbours"}) == "neighbours")
    ]
    dens = main_density(timing[timing["scenario"] == scen])
    if dens is not None and not math.isnan(dens) and len(rows):
        rows = rows[np.isclose(rows["density"].to_numpy(dtype=float), dens)]
    return rows


def configs(rows: pd.DataFrame) -> list[Config]:
    """The configurations in ``rows``, sorted (so that ties break alike every time)."""
    seen = rows.drop_duplicates(list(CONFIG))
    return sorted(
        Config(
            impl=str(r["impl"]),
            solver=str(r["solver"]),
            warm=str(r["warm"]),
            relax=str(r["relax"]),
            tol=float(r["tol"]),
            decompose=str(r["decompose"]),
        )
        for _, r in seen.iterrows()
    )


def checked(rows: pd.DataFrame) -> pd.Series:
    """Rows whose calls all answered and whose answers passed their check."""
    ok = rows["answers_ok"].astype(bool) & (rows["failed"] == 0) & (rows["calls"] > 0)
    return ok & np.isfinite(rows["median_us"].to_numpy(dtype=float))


def selection_table(rows: pd.DataFrame) -> dict[Config, dict[int, float]]:
    """Configuration -> M -> its selection-pass median [us], where checked."""
    sel = rows[(rows["repeat"] == SELECT_PASS)]
    sel = sel[checked(sel)]
    out: dict[Config, dict[int, float]] = {}
    for cfg in configs(sel):
        part = sel[cfg.mask(sel)]
        pairs = zip(part["robots"], part["median_us"], strict=True)
        out[cfg] = {int(m): float(v) for m, v in pairs}
    return out


def measured(rows: pd.DataFrame, cfg: Config, robots: int) -> float:
    """The median per step of ``cfg`` at ``robots`` on the measuring passes (the median of
    their rows' medians; NaN: not measured there)."""
    part = rows[cfg.mask(rows) & (rows["robots"] == robots) & (rows["repeat"] > SELECT_PASS)]
    part = part[part["calls"] > 0]
    return float(np.median(part["median_us"])) if len(part) else math.nan


def default_config(rows: pd.DataFrame, impl: str) -> Config | None:
    """The implementation's default configuration (``bench.claims.default_rows``)."""
    base = rows[(rows["impl"] == impl) & (rows["decompose"] == NA)]
    found = configs(default_rows(base, "cbf-central"))
    return found[0] if found else None


def strongest(
    timing: pd.DataFrame, impl: str, states_from: str = defaults.REFERENCE_CONTROLLER
) -> Strongest | None:
    """The strongest CBF of ``impl`` (module docstring); None without checked rows."""
    rows = candidate_rows(timing, states_from)
    rows = rows[rows["impl"] == impl]
    table = selection_table(rows)
    if not table:
        return None
    picks = []
    for m in sorted(set().union(*(set(v) for v in table.values()))):
        at = {cfg: v[m] for cfg, v in table.items() if m in v}
        best = min(at, key=lambda c: (at[c], c))
        picks.append(Pick(m, best, at[best], measured(rows, best, m), len(at)))
    base = default_config(rows, impl)
    span = tuple(sorted(table.get(base, {}))) if base is not None else ()
    full = [c for c, v in table.items() if span and all(m in v for m in span)]
    single = min(full, key=lambda c: (_geomean([table[c][m] for m in span]), c), default=None)
    return Strongest(
        impl=impl,
        states_from=states_from,
        picks=tuple(picks),
        single=single,
        robots=span,
        single_selected_us={m: table[single][m] for m in span} if single else {},
        single_measured_us={m: measured(rows, single, m) for m in span} if single else {},
    )


def _geomean(values: list[float]) -> float:
    return float(np.exp(np.mean(np.log(values))))


def single_method(s: Strongest) -> Method | None:
    """The claims' method of the strongest single configuration: a series method where it
    is one (the default, the decomposed python call, the compiled call), else a method
    of that solver configuration measured on the measuring passes only."""
    cfg = s.single
    if cfg is None:
        return None
    if cfg.impl != "python":
        return CBF_CENTRAL_COMPILED if cfg.impl == CBF_CENTRAL_COMPILED.impl else None
    if cfg.decompose == "on":
        return CBF_CENTRAL_DECOMPOSED
    default = _is_default(cfg)
    if default:
        return CBF_CENTRAL
    return Method(
        "cbf-central-strongest",
        f"CBF centralized, strongest single ({cfg.label})",
        "cbf-central",
        "centralized",
        "neighbours",
        config=(cfg.solver, cfg.warm),
        from_pass=SELECT_PASS + 1,
    )


def _is_default(cfg: Config) -> bool:
    from controllers import defaults as ctrl_defaults

    d = ctrl_defaults.CBF_CENTRAL
    return cfg.solver == d.get("solver") and cfg.warm == "warm" and cfg.relax == d.get("relax")


def extra_methods(timing: pd.DataFrame) -> list[Method]:
    """The strongest single configurations that claims (a) and (b) judge besides the
    series' methods (a solver configuration outside it), on the default state family."""
    out = []
    for impl in ("python",):
        s = strongest(timing, impl)
        method = single_method(s) if s is not None else None
        if method is not None and method.config is not None:
            out.append(method)
    return out


def extra_pairs(timing: pd.DataFrame) -> list[Pair]:
    """:func:`extra_methods` as claims (a) and (b)'s comparisons with the python APF."""
    return [Pair("centralized", APF_CENTRAL, m) for m in extra_methods(timing)]
