"""The strongest-CBF selection (``bench.claims.strongest``, METHODS.md 4.5) on synthetic
timing rows whose truth is known: selected on pass 0, measured on the later passes."""

from __future__ import annotations

import math
import re

import pandas as pd
import pytest

from bench import claims
from bench.claims import strongest
from bench.claims.common import method_rows
from bench.tables.schema import NA, TIMING, normalize

ROBOTS = (20, 100, 1000)


def row(solver: str, m: int, repeat: int, median: float, **kw: object) -> dict[str, object]:
    """One replay row per step of cbf-central on the APF's dense states."""
    warm = kw.pop("warm", "warm" if solver == "osqp" else "cold")
    out = {c: NA for c, t in TIMING.columns.items() if t == "str"}
    out |= {c: math.nan for c, t in TIMING.columns.items() if t == "float"}
    out |= {c: 0 for c, t in TIMING.columns.items() if t == "int"}
    out |= {c: False for c, t in TIMING.columns.items() if t == "bool"}
    out |= {
        "scenario": "dense",
        "density": 1.0,
        "controller": "cbf-central",
        "impl": "python",
        "mode": "centralized",
        "unit": "step",
        "view": "replay",
        "solver": solver,
        "warm": warm,
        "relax": "none",
        "gamma_m": 5.0,
        "gamma_t": 5.0,
        "tol": 1e-6,
        "pairs": "neighbours",
        "robots": m,
        "states": 40,
        "states_from": "apf",
        "repeat": repeat,
        "calls": 40,
        "median_us": median,
        "p5_us": median * 0.9,
        "p95_us": median * 1.1,
        "answers_checked": 3,
        "answers_ok": True,
    }
    return out | kw


def table(rows: list[dict[str, object]]) -> pd.DataFrame:
    return normalize(pd.DataFrame(rows), TIMING)


def base_rows(scale: float = 1.0) -> list[dict[str, object]]:
    """The default (osqp, warm) at every M and both passes: 10 us per robot."""
    return [row("osqp", m, r, 10.0 * m * scale) for m in ROBOTS for r in (0, 1)]


def test_a_constant_factor_faster_solver_is_chosen_at_every_m() -> None:
    rows = base_rows() + [row("piqp", m, r, 4.0 * m) for m in ROBOTS for r in (0, 1)]
    s = strongest.strongest(table(rows), "python")
    assert s is not None
    assert [p.config.solver for p in s.picks] == ["piqp"] * 3
    assert [p.measured_us for p in s.picks] == [4.0 * m for m in ROBOTS]
    assert s.single is not None and s.single.solver == "piqp" and s.robots == ROBOTS
    assert s.single_measured_us == {m: 4.0 * m for m in ROBOTS}
    method = strongest.single_method(s)
    assert method is not None and method.config == ("piqp", "cold") and method.from_pass == 1


def test_a_pass_zero_noise_winner_is_measured_on_pass_one_only() -> None:
    """clarabel is fastest at M = 100 on pass 0 alone (noise): it is selected there, and the
    curve reads its pass-1 figure (slower than the default's), never its lucky pass 0; the
    single configuration is the default, not clarabel (which exists at M = 100 only)."""
    rows = base_rows() + [row("clarabel", 100, 0, 600.0), row("clarabel", 100, 1, 1500.0)]
    s = strongest.strongest(table(rows), "python")
    assert s is not None
    at = {p.robots: p for p in s.picks}
    assert at[100].config.solver == "clarabel" and at[100].selected_us == 600.0
    assert at[100].measured_us == 1500.0  # not 600, not re-selected on pass 1
    assert at[100].candidates == 2
    assert at[20].config.solver == at[1000].config.solver == "osqp"
    assert s.single is not None and s.single.solver == "osqp"
    assert strongest.single_method(s) is strongest.CBF_CENTRAL


def test_selection_ignores_pass_one() -> None:
    """A solver fastest on pass 1 only is not selected (pass 0 selects)."""
    rows = base_rows() + [row("piqp", m, 0, 20.0 * m) for m in ROBOTS]
    rows += [row("piqp", m, 1, 1.0 * m) for m in ROBOTS]
    s = strongest.strongest(table(rows), "python")
    assert s is not None and {p.config.solver for p in s.picks} == {"osqp"}
    assert s.single is not None and s.single.solver == "osqp"


@pytest.mark.parametrize("bad", [{"answers_ok": False}, {"failed": 2}, {"calls": 0}])
def test_an_unchecked_configuration_is_never_chosen(bad: dict[str, object]) -> None:
    rows = base_rows() + [row("highs", m, r, 1.0 * m, **bad) for m in ROBOTS for r in (0, 1)]
    s = strongest.strongest(table(rows), "python")
    assert s is not None and {p.config.solver for p in s.picks} == {"osqp"}
    assert s.single is not None and s.single.solver == "osqp"


def test_the_single_configuration_must_cover_every_m_of_the_default() -> None:
    """piqp is fastest wherever it ran, but not at M = 1000: the single configuration is the
    fastest of those checked at every M (the decomposed call), by geometric mean."""
    rows = base_rows() + [row("piqp", m, r, 1.0 * m) for m in (20, 100) for r in (0, 1)]
    rows += [row("osqp", m, r, 5.0 * m, decompose="on") for m in ROBOTS for r in (0, 1)]
    s = strongest.strongest(table(rows), "python")
    assert s is not None
    assert [p.config.solver for p in s.picks] == ["piqp", "piqp", "osqp"]
    assert s.picks[-1].config.decompose == "on"
    assert s.single is not None and s.single.decompose == "on"
    assert strongest.single_method(s) is strongest.CBF_CENTRAL_DECOMPOSED
    assert strongest.extra_methods(table(rows)) == []  # a series method: judged anyway


def test_implementations_are_selected_apart() -> None:
    rows = base_rows() + [
        row("osqp", m, r, 0.5 * m, impl="compiled", decompose=NA) for m in ROBOTS for r in (0, 1)
    ]
    py = strongest.strongest(table(rows), "python")
    comp = strongest.strongest(table(rows), "compiled")
    assert py is not None and comp is not None
    assert {p.config.impl for p in py.picks} == {"python"}
    assert {p.config.impl for p in comp.picks} == {"compiled"}
    assert strongest.single_method(comp) is strongest.CBF_CENTRAL_COMPILED


def test_the_extra_method_reads_the_measuring_passes_only() -> None:
    rows = base_rows() + [row("piqp", m, 0, 4.0 * m) for m in ROBOTS]
    rows += [row("piqp", m, 1, 5.0 * m) for m in ROBOTS]
    t = table(rows)
    (method,) = strongest.extra_methods(t)
    got = method_rows(t, method, "step")
    assert set(got["repeat"]) == {1} and set(got["solver"]) == {"piqp"}
    assert list(got["median_us"]) == [5.0 * m for m in ROBOTS]
    (pair,) = strongest.extra_pairs(t)
    assert pair.like and pair.cbf == method


def test_claims_a_and_b_judge_the_strongest_single_configuration() -> None:
    """A solver configuration outside the series that is the strongest single one is judged
    by (a) and (b) as a headline configuration of the python variant."""
    apf = [
        row(NA, m, r, 1.0 * m, controller="apf", warm=NA, relax=NA, tol=math.nan, pairs=NA)
        for m in ROBOTS
        for r in (0, 1)
    ]
    rows = apf + base_rows() + [row("piqp", m, r, 4.0 * m) for m in ROBOTS for r in (0, 1)]
    data = claims.TimingData(table(rows))
    label = "CBF centralized, strongest single (piqp, cold)"
    for result in (claims.claim_apf_faster(data), claims.claim_central_growth(data)):
        mine = [j for j in result.judgements if j.method == label]
        assert mine and all(j.impl == "python" for j in mine), result.key
        assert any(j.reading == claims.HEADLINE for j in mine)
    (a,) = [
        j
        for j in claims.claim_apf_faster(data).judgements
        if j.method == label and j.reading == claims.HEADLINE
    ]
    assert a.estimate == pytest.approx(4.0)


def test_no_checked_rows_no_strongest() -> None:
    rows = [row("osqp", m, r, 10.0 * m, answers_ok=False) for m in ROBOTS for r in (0, 1)]
    assert strongest.strongest(table(rows), "python") is None


def test_the_report_shows_the_picks_the_single_one_and_the_refusals() -> None:
    from bench.report.strongest import curve, strongest_section

    apf = [
        row(NA, m, r, 2.0 * m, controller="apf", warm=NA, relax=NA, tol=math.nan, pairs=NA)
        for m in ROBOTS
        for r in (0, 1)
    ]
    rows = apf + base_rows() + [row("clarabel", 100, 0, 600.0), row("clarabel", 100, 1, 1500.0)]
    t = table(rows)
    bench = {"timing": {"solver_comparison": {"refused": {"cbf-central daqp cold M=10000": "x"}}}}
    text = strongest_section(t, bench)
    # selected on its pass-0 600 us, shown at its pass-1 1,500 us: 1.5x the default, 7.5x the APF
    assert re.search(
        r"\| 100 +\| clarabel, cold +\| +2 \| +600 \| +1,500 \| +1,000 \| +1.5 \| +7.5 \|", text
    )
    assert "Strongest single configuration over M = 20, 100, 1,000: **osqp, warm**" in text
    assert "cbf-central daqp cold M=10000" in text
    assert curve(t, "python") == [
        (20, 200.0, "osqp"),
        (100, 1500.0, "clarabel"),
        (1000, 1e4, "osqp"),
    ]
    assert strongest_section(table(apf), None) == ""
