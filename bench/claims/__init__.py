"""The paper's calculation-speed claims (section V-C, Fig. TimeCompare), computed from data.

The paper states, around Fig. TimeCompare:

(a) "our method possesses a much higher calculation speed than the CBF method
    whether centralized or distributed";
(b) "for the centralized version, the calculation time of the CBF method will
    increase rapidly when the number of robots increases, while the calculation
    time of our method only increases just a little";
(c) "for the distributed version, the calculation time of both methods are
    limitedly affected by the increase of robots' number";
(d) and explains (b) by "inequality constraints of the CBF method may become
    contradictory, which leads to no solution to the QP problem".

Each ``claim_*`` function takes the timing table (``bench.schema.TIMING``; (d)
also the safety table) and returns a :class:`ClaimResult`: a verdict
(``"holds"``, ``"does not hold"`` or ``"insufficient data"``), the numbers
behind it (a dict and a small table) and a one-paragraph explanation. A claim
that does not hold on the data is reported as not holding.

Which rows are compared (:func:`series`)
    The ``replay`` view (every controller timed on the same recorded states,
    METHODS.md 5) of the ``dense`` scenario at its *main density* (the density value
    measured at the most robot counts; the other densities at a fixed M are the
    density variation of claim (c)). Per controller, one configuration: the
    default solver, relaxation, gains and tolerance of ``controllers.defaults``,
    warm-started where the table has both warm and cold cells; if the default
    is absent, the configuration measured at the most robot counts.

The four methods are APF centralized (``apf``, mode centralized), APF
distributed (``apf``, mode distributed), CBF centralized (``cbf-central``) and
CBF distributed (``cbf-distributed``). Units follow METHODS.md 5: *per step* is the
time one control step takes (centralized: the call for all robots;
distributed: the slowest robot's call, each robot on its own processor), *per
robot* is the per-step time / M (centralized) or one robot's call
(distributed).

Thresholds (module constants, stated in the report):

- ``FLOOR_FACTOR`` = 2: the fixed-overhead floor of a method is its time at the
  smallest common M; a method has left its floor at the first M from which its
  median per step stays at least twice that. Below that M, more than half of a call
  could be fixed overhead (interpreter, solver set-up), which dilutes a slope.
- ``MUCH_FASTER_SLOPE`` = 0.3: "grows much faster" means the CBF's log-log
  slope exceeds the APF's by more than 0.3; over a tenfold range of M that is
  a factor 10**0.3 = 2 more growth.
- ``FLAT_SLOPE`` = 0.15: "nearly flat" means |slope| < 0.15; over a tenfold
  range of M the time changes by less than 10**0.15 = 1.41x.
- ``MIN_POINTS`` = 3: a slope is fitted on at least three robot counts.
- ``INFEASIBLE_SHARE`` = 0.1: the infeasibility explanation of (d) could
  account for the CBF's cost only if at least 10 % of its timed solves were
  infeasible (each one costs a second, relaxed solve); judged on the share's 95 %
  Clopper-Pearson interval (``bench.claims.feasibility``).

Layout: :mod:`bench.claims.common` (verdicts, thresholds, methods, :class:`ClaimResult`,
row selection), :mod:`bench.claims.factors` (a), :mod:`bench.claims.slopes` (b, c) and
:mod:`bench.claims.feasibility` (d); this module re-exports their public names and
runs all four (:func:`evaluate`).
"""

from __future__ import annotations

import pandas as pd

from bench.claims.common import (
    ALGORITHMIC_COLUMNS,
    APF_CENTRAL,
    APF_DISTRIBUTED,
    CBF_CENTRAL,
    CBF_DISTRIBUTED,
    CONFIG_COLUMNS,
    FAILS,
    FLAT_SLOPE,
    FLOOR_FACTOR,
    HOLDS,
    INFEASIBLE_SHARE,
    INSUFFICIENT,
    METHODS,
    MIN_POINTS,
    MUCH_FASTER_SLOPE,
    SCENARIO,
    SLACK_USED,
    VIEW,
    ClaimResult,
    Method,
    algorithmic_us,
    config_of,
    default_rows,
    empty_like,
    main_density,
    main_scenario,
    series,
)
from bench.claims.factors import PRIMARY_UNIT, claim_apf_faster
from bench.claims.feasibility import CONFIDENCE as FEASIBILITY_CONFIDENCE
from bench.claims.feasibility import FEASIBILITY_NOTE, claim_infeasibility
from bench.claims.feasibility import INCONCLUSIVE as FEASIBILITY_INCONCLUSIVE
from bench.claims.feasibility import MIXED as FEASIBILITY_MIXED
from bench.claims.slopes import (
    claim_central_growth,
    claim_distributed_flat,
    density_effect,
    fit_range,
    fit_slope,
)

__all__ = [
    "ALGORITHMIC_COLUMNS",
    "APF_CENTRAL",
    "APF_DISTRIBUTED",
    "CBF_CENTRAL",
    "CBF_DISTRIBUTED",
    "CONFIG_COLUMNS",
    "FAILS",
    "FEASIBILITY_CONFIDENCE",
    "FEASIBILITY_INCONCLUSIVE",
    "FEASIBILITY_MIXED",
    "FEASIBILITY_NOTE",
    "FLAT_SLOPE",
    "FLOOR_FACTOR",
    "HOLDS",
    "INFEASIBLE_SHARE",
    "INSUFFICIENT",
    "METHODS",
    "MIN_POINTS",
    "MUCH_FASTER_SLOPE",
    "PRIMARY_UNIT",
    "SCENARIO",
    "SLACK_USED",
    "VIEW",
    "ClaimResult",
    "Method",
    "algorithmic_us",
    "claim_apf_faster",
    "claim_central_growth",
    "claim_distributed_flat",
    "claim_infeasibility",
    "config_of",
    "default_rows",
    "density_effect",
    "evaluate",
    "fit_range",
    "fit_slope",
    "main_density",
    "main_scenario",
    "series",
]


def evaluate(timing: pd.DataFrame | None, safety: pd.DataFrame | None = None) -> list[ClaimResult]:
    """All four claims, (a)-(d), from the timing and (optional) safety tables."""
    t = timing if timing is not None else empty_like(None)
    return [
        claim_apf_faster(t),
        claim_central_growth(t),
        claim_distributed_flat(t),
        claim_infeasibility(timing, safety),
    ]
