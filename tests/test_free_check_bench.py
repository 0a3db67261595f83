"""The free check in the bench (METHODS.md 4.4): timing.csv's ``free_check`` key column and
``free`` count, the key text of a cell without it unchanged (its samples file keeps its
name), an older file read as off, and claims (a) and (c) judged against the free-check CBF
beside the default one (a claim must hold against both)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
import pytest

from bench import claims
from bench.tables import schema
from bench.tables.schema import NA, TIMING, cell_key_strings
from bench.tables.table_file import MIGRATIONS
from bench.timing.cells import TimingCell
from bench.timing.samples import Samples
from bench.timing.summary import summarize_pass

Factory = Callable[..., Any]


def test_the_key_of_a_free_check_cell_and_of_one_without() -> None:
    plain = TimingCell(controller="cbf-distributed", robots=20, states=2)
    free = TimingCell(controller="cbf-distributed", robots=20, states=2, free_check=True)
    apf = TimingCell(controller="apf", robots=20, states=2)
    assert plain.key()["free_check"] == NA and apf.key()["free_check"] == NA
    assert free.key()["free_check"] == "on"
    a, b = cell_key_strings([plain.key(), free.key()], TIMING)
    # without the check the text is the one of the columns before free_check existed
    old_columns = tuple(c for c in TIMING.cell_key if c != "free_check")
    frame = schema.cell_key_frame([plain.key()], TIMING)
    assert a == schema.key_strings(frame, old_columns)[0]
    assert b == a.replace("|-|20|", "|-|free_check=on|20|") and a != b
    assert free.settings()["free_check"] == "on" and plain.settings()["free_check"] == NA


def test_an_older_file_reads_as_off_with_no_free_robots() -> None:
    row = {c: "-" for c in TIMING.columns if c not in ("free_check", "free")}
    old = pd.DataFrame([row])
    new = MIGRATIONS[7](old, TIMING)
    assert new.loc[0, "free_check"] == NA and new.loc[0, "free"] == "0"


def test_summary_counts_the_free_robots() -> None:
    n = 6
    s = Samples(
        mode="distributed",
        per="robot",
        total_ns=np.full(n, 1000),
        geometry_ns=np.full(n, 100),
        build_ns=np.full(n, 200),
        solve_ns=np.array([0, 0, 0, 500, 0, 500]),
        iterations=np.array([0, 0, 0, 2, 0, 3]),
        setup=np.array([0, 0, 0, 1, 0, 1], dtype=bool),
        infeasible=np.zeros(n),
        failed=np.zeros(n),
        free=np.array([1, 1, 1, 0, 1, 0]),
        robots=np.full(n, 3),
        step=np.repeat([0, 1], 3),
        sense_ns=np.full(2, 10),
        state_robots=np.full(2, 3),
    )
    out = summarize_pass(s, "robot")
    assert out["free"] == 4 and out["setups"] == 2
    kw = {f: getattr(s, f) for f in ("total_ns", "geometry_ns", "build_ns", "solve_ns")}
    kw |= {f: getattr(s, f) for f in ("iterations", "setup", "infeasible", "failed", "robots")}
    kw |= {"step": s.step, "sense_ns": s.sense_ns, "state_robots": s.state_robots}
    plain = Samples(mode="distributed", per="robot", **kw)
    assert summarize_pass(plain, "robot")["free"] == 0  # no free column given: none


BASE = {
    "apf-central": lambda m, d: 200.0 + 0.5 * m,
    "cbf-central": lambda m, d: 2000.0 + 8.0 * m,
    "apf-distributed": lambda m, d: 8.0,
    "cbf-distributed": lambda m, d: 27.0,
}


def timing(synthetic_run: Factory, models: dict[str, Any]) -> Any:
    df, store = synthetic_run(
        {**BASE, **models}, robots=(5, 20, 100, 500), states=12, calls_per_state=3
    )
    return claims.TimingData(df, store, draws=400)


def judgements(res: Any, method: str, scope: str) -> list[Any]:
    return [j for j in res.judgements if j.method == method and j.scope == scope]


@pytest.mark.parametrize(("free_us", "verdict"), [(25.0, claims.HOLDS), (12.0, claims.FAILS)])
def test_claim_a_needs_the_free_check_too(
    synthetic_run: Factory, free_us: float, verdict: str
) -> None:
    """The default CBF 27 us, the APF 8 us (3.4x): (a) holds against it; the free check at
    12 us (1.5x, below 'much faster' 2x) makes (a) fail, at 25 us it holds."""
    d = timing(synthetic_run, {"cbf-distributed-free": lambda m, d: free_us})
    rows = d.series(claims.CBF_DISTRIBUTED_FREE, "robot")
    assert set(rows["free_check"]) == {"on"} and rows["median_us"].median() == pytest.approx(
        free_us, rel=0.05
    )
    assert set(d.series(claims.CBF_DISTRIBUTED, "robot")["free_check"]) == {NA}
    res = claims.claim_apf_faster(d)
    scope = "distributed per robot, wall time"
    default = judgements(res, "CBF distributed", scope)[0]
    free = judgements(res, "CBF distributed, free check", scope)[0]
    assert default.verdict == claims.HOLDS and free.reading == claims.HEADLINE
    assert free.estimate == pytest.approx(free_us / 8.0, rel=0.05) and free.verdict == verdict
    assert res.verdict == verdict


def test_claim_c_judges_the_free_check_along_m_and_the_apf_once(synthetic_run: Factory) -> None:
    d = timing(synthetic_run, {"cbf-distributed-free": lambda m, d: 10.0 * (m / 5.0) ** 0.5})
    res = claims.claim_distributed_flat(d)
    scope = "along M, per robot"
    assert len(judgements(res, "APF distributed", scope)) == 2  # headline and second, once
    free = judgements(res, "CBF distributed, free check", scope)[0]
    assert free.verdict == claims.FAILS and free.estimate == pytest.approx(10.0, rel=0.1)
    assert res.verdict == claims.FAILS


def test_a_folder_without_free_check_rows_leaves_the_claims_as_they_were(
    synthetic_run: Factory,
) -> None:
    d = timing(synthetic_run, {})
    assert d.series(claims.CBF_DISTRIBUTED_FREE, "robot").empty
    res = claims.claim_apf_faster(d)
    assert not any("free check" in j.method for j in res.judgements)
    assert "free check" not in res.explanation and res.verdict == claims.HOLDS
    assert not math.isnan(
        judgements(res, "CBF distributed", "distributed per robot, wall time")[0].estimate
    )
