"""The paper's calculation-speed claims (section V-C, Fig. TimeCompare), judged on data.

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

Claims (a)-(c) take a :class:`TimingData` (``timing.csv`` with the raw samples of
its cells, or without them) and return a :class:`ClaimResult` holding one
:class:`Judgement` per comparison and reading: state family (the APF's closed-loop
states, cbf-central's), pair form of cbf-central (neighbours, all pairs, R*-sparse),
implementation (python, and the compiled kernels where measured, METHODS.md 4.6; never
pooled) and mode or axis. Each judgement states a dimensionless statistic, its
bootstrap interval (the recorded states are the clusters, resampled with the passes
within each, ``bench.claims.bootstrap``; from the rows' figures without raw samples),
the threshold, its reading and a three-way verdict: holds, does not hold,
inconclusive (the interval straddles the threshold; "inconclusive (trimmed)" when a
point it rests on was cut to fit a time budget). (d) takes the tables
(``bench.claims.feasibility``).

Which rows are compared (``bench.claims.common.method_rows``): the ``replay`` view
of the ``dense`` scenario at its main density (the density measured at the most
robot counts); per controller the default configuration of ``controllers.defaults``
(warm-started where both exist), else the configuration measured at the most robot
counts; cbf-central's python decomposed call is a method of its own, and the strongest
single configuration of ``bench.claims.strongest`` joins (a) and (b) where it is none of
the series' methods (measured on the passes after the one that selected it).
Units (``bench.timing.summary``): per step, the time of one control step
(centralized: the call for all robots; distributed: the slowest robot's call); per
robot, the per-step time / M (centralized) or one robot's call (distributed).

Thresholds (``bench.claims.common``; docs/METHODS.md 9 says why), fixed before the data:
``MUCH_FACTOR`` (a's headline) and ``FASTER_FACTOR``, ``GROWTH_RATIO`` (b's headline)
and ``ADDED_TIME_RATIO``, ``FLAT_FACTOR`` (c's headline margin) and
``LENIENT_FLAT_FACTOR``, ``INFEASIBLE_SHARE`` (d). Each judgement has a *reading*: the
headline decides the claim, a second reading is shown beside it, and a pairing of two
implementations is context. Within a variant (state family, implementation) a claim
needs every headline judgement (every mode, method, form and axis its sentence covers:
the strongest CBF configuration decides); across variants the verdicts agree or the
claim is mixed (``common.claim_verdict``).

Layout: :mod:`.common` (verdicts, thresholds, methods, result types, row selection),
:mod:`.bootstrap` (resampling), :mod:`.points` (the measured points),
:mod:`.judging` (statistic -> verdict), :mod:`.factors` (a), :mod:`.increments`
(b), :mod:`.flatness` (c), :mod:`.feasibility` (d); :func:`evaluate` runs all four.
"""

from __future__ import annotations

import pandas as pd

from bench.claims.bootstrap import DRAWS, LEVEL
from bench.claims.common import (
    ADDED_TIME_RATIO,
    CONFIG_COLUMNS,
    CONTEXT,
    FAILS,
    FASTER_FACTOR,
    FLAT_FACTOR,
    GROWTH_RATIO,
    HEADLINE,
    HOLDS,
    INCONCLUSIVE,
    INFEASIBLE_SHARE,
    INSUFFICIENT,
    LENIENT_FLAT_FACTOR,
    MIXED,
    MUCH_FACTOR,
    NEIGHBOUR_SPAN,
    SCENARIO,
    SECOND,
    SLACK_USED,
    TRIMMED,
    VIEW,
    ClaimResult,
    Judgement,
    claim_verdict,
    config_of,
    conjunction,
    default_rows,
    main_density,
    main_scenario,
    method_rows,
    variant_verdicts,
)
from bench.claims.factors import PRIMARY_UNIT, claim_apf_faster, distributed_factors
from bench.claims.feasibility import CONFIDENCE as FEASIBILITY_CONFIDENCE
from bench.claims.feasibility import FEASIBILITY_NOTE, claim_infeasibility
from bench.claims.flatness import claim_distributed_flat
from bench.claims.increments import claim_central_growth
from bench.claims.methods import (
    ALL_METHODS,
    APF_CENTRAL,
    APF_CENTRAL_COMPILED,
    APF_DISTRIBUTED,
    APF_DISTRIBUTED_COMPILED,
    CBF_CENTRAL,
    CBF_CENTRAL_ALL,
    CBF_CENTRAL_CERTIFIED,
    CBF_CENTRAL_COMPILED,
    CBF_CENTRAL_DECOMPOSED,
    CBF_CENTRAL_FORMS,
    CBF_DISTRIBUTED,
    CBF_DISTRIBUTED_COMPILED,
    CBF_DISTRIBUTED_FREE,
    CBF_DISTRIBUTED_FREE_COMPILED,
    COMPILED_METHODS,
    METHODS,
    Method,
)
from bench.claims.points import Point, TimingData
from bench.timing.store import SampleStore

__all__ = [
    "ADDED_TIME_RATIO",
    "CONTEXT",
    "GROWTH_RATIO",
    "HEADLINE",
    "LENIENT_FLAT_FACTOR",
    "MUCH_FACTOR",
    "NEIGHBOUR_SPAN",
    "SECOND",
    "claim_verdict",
    "conjunction",
    "variant_verdicts",
    "ALL_METHODS",
    "APF_CENTRAL",
    "APF_CENTRAL_COMPILED",
    "APF_DISTRIBUTED",
    "APF_DISTRIBUTED_COMPILED",
    "CBF_CENTRAL",
    "CBF_CENTRAL_ALL",
    "CBF_CENTRAL_CERTIFIED",
    "CBF_CENTRAL_COMPILED",
    "CBF_CENTRAL_DECOMPOSED",
    "CBF_CENTRAL_FORMS",
    "CBF_DISTRIBUTED",
    "CBF_DISTRIBUTED_COMPILED",
    "CBF_DISTRIBUTED_FREE",
    "CBF_DISTRIBUTED_FREE_COMPILED",
    "COMPILED_METHODS",
    "CONFIG_COLUMNS",
    "DRAWS",
    "FAILS",
    "FASTER_FACTOR",
    "FEASIBILITY_CONFIDENCE",
    "FEASIBILITY_NOTE",
    "FLAT_FACTOR",
    "HOLDS",
    "INCONCLUSIVE",
    "INFEASIBLE_SHARE",
    "INSUFFICIENT",
    "LEVEL",
    "METHODS",
    "MIXED",
    "PRIMARY_UNIT",
    "SCENARIO",
    "SLACK_USED",
    "TRIMMED",
    "VIEW",
    "ClaimResult",
    "Judgement",
    "Method",
    "Point",
    "TimingData",
    "claim_apf_faster",
    "claim_central_growth",
    "claim_distributed_flat",
    "claim_infeasibility",
    "distributed_factors",
    "config_of",
    "default_rows",
    "evaluate",
    "main_density",
    "main_scenario",
    "method_rows",
]


def evaluate(
    timing: pd.DataFrame | TimingData | None,
    safety: pd.DataFrame | None = None,
    samples: SampleStore | None = None,
    cut: dict[str, str] | None = None,
    safety_planned: dict[str, int] | None = None,
    robustness: pd.DataFrame | None = None,
) -> list[ClaimResult]:
    """All four claims, (a)-(d), from the timing table (with its raw ``samples`` and the
    series a plan cut short, ``cut``: method key -> why, from ``bench.json``; or a
    :class:`TimingData` holding all three) and the (optional) safety table with the seeds
    planned per series (``safety_planned``, from ``bench.json``: claim (d) marks its
    closed-loop rows resting on fewer) and the (optional) robustness table, whose
    disturbed runs claim (d) reports beside the others."""
    data = timing if isinstance(timing, TimingData) else TimingData(timing, samples, cut)
    table = None if timing is None else data.table.drop(columns="_cell")
    return [
        claim_apf_faster(data),
        claim_central_growth(data),
        claim_distributed_flat(data),
        claim_infeasibility(table, safety, safety_planned, robustness),
    ]
