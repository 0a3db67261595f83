"""Claims (b) and (c) on the compiled rows (bench.claims), on synthetic data with a known truth.

Like with like (METHODS.md 9): compiled against compiled decides a verdict of its own (the
compiled cbf-central, its decomposed call, against the compiled APF); the compiled APF
against a python cbf-central form is context.

The models and helpers are those of tests/test_claims.py: the python APF adds 0.5 us
per robot per step and the CBF 8 us; the compiled APF (``COMPILED``) adds 0.3 us, its
distributed call takes 0.5 us and the compiled CBF's 1.2 us. No timing is measured.
"""

from __future__ import annotations

import math

import pytest
from test_claims import COMPILED, Factory, data, only

from bench import claims
from bench.claims import increments
from bench.claims.methods import Pair
from bench.report.claims import claims_section

CENTRAL_COMPILED = "centralized per step, compiled APF"


def grows(t: float, factor: float, m0: float = 5.0, m1: float = 500.0) -> object:
    """A per-robot time t at M = m0 that is ``factor`` times larger at M = m1 (power law)."""
    return lambda m, d: t * (m / m0) ** (math.log(factor) / math.log(m1 / m0))


# -- claim (b) ---------------------------------------------------------------------------


SUPERLINEAR = {"cbf-central": lambda m, d: 300.0 + 2.0 * m**1.5}  # (b) holds on python


def test_claim_b_on_the_compiled_apf_is_context(synthetic_run: Factory) -> None:
    """The compiled APF against the python CBF (a mixed pairing) is shown as context, with
    the same statistics, and never decides."""
    res = claims.claim_central_growth(data(synthetic_run, {**COMPILED, **SUPERLINEAR}))
    assert res.verdict == claims.HOLDS
    py = only(res, method="CBF centralized", scope="centralized per step")
    assert py.reading == claims.HEADLINE and py.verdict == claims.HOLDS
    comp = only(res, method="CBF centralized / APF compiled", scope=CENTRAL_COMPILED)
    assert comp.reading == claims.CONTEXT and comp.impl == "compiled APF"
    truth = ((300 + 2 * 500**1.5) / (300 + 2 * 5**1.5)) / (170 / 21.5)
    assert comp.estimate == pytest.approx(truth, rel=0.05) and comp.lo < truth < comp.hi
    assert comp.threshold == py.threshold and comp.statistic == py.statistic
    context = [j for j in res.judgements if j.impl == "compiled APF"]
    # the neighbour form has a compiled impl (judged apart); the R*-sparse form has none
    basis = {j.method: j.basis for j in context}
    assert "the compiled CBF centralized is judged against it apart" in basis[comp.method]
    assert not any("python only" in b for b in basis.values())
    pair = Pair("centralized", claims.APF_CENTRAL_COMPILED, claims.CBF_CENTRAL_CERTIFIED)
    assert "has no compiled implementation" in increments._pairing_text(pair)
    assert "is context, outside the verdict" in res.explanation
    t = res.table
    assert t is not None and set(t["impl"]) == {"python", "compiled APF"}
    local = t[t["impl"] == "compiled APF"]
    assert local["apf_added_us"].to_numpy() == pytest.approx(0.3, rel=0.2)


def test_claim_b_a_failing_context_row_leaves_the_verdict(synthetic_run: Factory) -> None:
    # the compiled APF grows like the CBF: its context row does not hold, the claim does
    models = {**COMPILED, **SUPERLINEAR, "apf-central-compiled": lambda m, d: 3 + 0.02 * m**1.5}
    res = claims.claim_central_growth(data(synthetic_run, models, noise=0.02))
    assert only(res, scope="centralized per step").verdict == claims.HOLDS
    assert only(res, scope=CENTRAL_COMPILED).verdict == claims.FAILS
    assert res.verdict == claims.HOLDS


def test_claim_b_without_compiled_rows_says_so(synthetic_run: Factory) -> None:
    res = claims.claim_central_growth(data(synthetic_run))
    assert not any("compiled" in j.scope for j in res.judgements)
    assert "No compiled rows" in res.explanation
    assert res.table is not None and set(res.table["impl"]) == {"python"}


# -- claim (c) ---------------------------------------------------------------------------


def test_claim_c_on_the_compiled_rows(synthetic_run: Factory) -> None:
    res = claims.claim_distributed_flat(data(synthetic_run, COMPILED, densities=(0.5, 2.0)))
    assert res.verdict == claims.HOLDS
    scopes = {(j.method, j.scope) for j in res.judgements}
    for method in ("APF distributed, compiled", "CBF distributed, compiled"):
        assert (method, "along M, per robot, compiled") in scopes
        assert (method, "along density, per robot, compiled") in scopes
    j = only(res, method="CBF distributed, compiled", scope="along M, per robot, compiled")
    assert j.estimate == pytest.approx(1.0, rel=0.05)
    assert "M = 500 / at M = 5" in j.statistic
    # 2 impls x 2 methods x (along M, along density) x (margin, lenient band)
    assert len(res.judgements) == 16
    assert sum(j.reading == claims.HEADLINE for j in res.judgements) == 8
    assert "judged apart from the python ones" in res.explanation


@pytest.mark.parametrize(
    ("factor", "verdict"),
    [
        (4.0, claims.FAILS),  # the compiled APF's call 4x slower at M = 500 than at 5
        (1.25, claims.INCONCLUSIVE),  # at the margin: the interval straddles 1.25
    ],
)
def test_claim_c_compiled_growth_in_m(synthetic_run: Factory, factor: float, verdict: str) -> None:
    models = {**COMPILED, "apf-distributed-compiled": grows(0.5, factor)}
    res = claims.claim_distributed_flat(data(synthetic_run, models, noise=0.02))
    j = only(res, method="APF distributed, compiled")
    assert j.estimate == pytest.approx(factor, rel=0.05) and j.verdict == verdict
    assert only(res, method="APF distributed").verdict == claims.HOLDS
    assert only(res, method="CBF distributed, compiled").verdict == claims.HOLDS
    assert res.verdict == claims.MIXED  # python holds, compiled does not: variants differ


def test_claim_c_compiled_along_density_and_its_own_range(synthetic_run: Factory) -> None:
    models = {**COMPILED, "cbf-distributed-compiled": lambda m, d: 1.2 * d}
    d = data(synthetic_run, models, densities=(0.5, 2.0))
    # the python CBF stops at M = 100 (as the QP scaling rule stops it); the compiled
    # series go on to M = 500, and each impl is judged over its own common range
    t = d.table.drop(columns="_cell")
    keep = ~((t["controller"] == "cbf-distributed") & (t["impl"] == "python") & (t["robots"] > 100))
    res = claims.claim_distributed_flat(claims.TimingData(t[keep], d.samples, draws=400))
    along_m = "along M, per robot"
    assert "M = 100 / at M = 5" in only(res, method="APF distributed", scope=along_m).statistic
    comp = only(res, method="CBF distributed, compiled", scope=f"{along_m}, compiled")
    assert "M = 500 / at M = 5" in comp.statistic and comp.verdict == claims.HOLDS
    dens = only(res, method="CBF distributed, compiled", scope="along density, per robot, compiled")
    assert dens.estimate == pytest.approx(4.0, rel=0.05) and dens.verdict == claims.FAILS
    assert "0.5: 2, 1: 4, 2: 8" in dens.basis
    python = only(res, method="CBF distributed", scope="along density, per robot")
    assert python.verdict == claims.HOLDS
    assert res.verdict == claims.MIXED


# -- the report's tables -----------------------------------------------------------------


def test_report_shows_the_impl_column_only_where_both_are_present(synthetic_run: Factory) -> None:
    def headers(models: dict[str, object]) -> dict[str, list[str]]:
        """The detail table's column names of (b) and (c) in REPORT.md's claims section."""
        d = data(synthetic_run, models, robots=(5, 100), densities=(2.0,))
        results = [claims.claim_central_growth(d), claims.claim_distributed_flat(d)]
        parts = claims_section(results, passes=d.passes).split("### ")
        out = {}
        for key in "bc":
            text = next(p for p in parts if p.startswith(f"({key})"))
            line = [ln for ln in text.splitlines() if ln.startswith("| states from")][-1]
            out[key] = [c.strip() for c in line.strip("|").split("|")]
        return out

    both = headers(dict(COMPILED))
    assert both["b"][1:4] == ["method", "impl", "from M"]
    assert both["c"][1:4] == ["method", "impl", "along"]
    python = headers({})
    assert python["b"][1:3] == ["method", "from M"] and "impl" not in python["b"]
    assert python["c"][1:3] == ["method", "along"] and "impl" not in python["c"]


def test_a_compiled_cbf_central_a_constant_factor_slower_does_not_grow(
    synthetic_run: Factory,
) -> None:
    """The compiled cbf-central (its decomposed call) is judged against the compiled APF.
    A truth built to fool (b): a CBF 3x the compiled APF at every M grows exactly as the APF
    does, so its growth ratio is 1, not "rapidly" (does not hold), while (a) reads the
    factor 3 (much faster: holds)."""
    apf = COMPILED["apf-central-compiled"]
    models = {**COMPILED, **SUPERLINEAR, "cbf-central-compiled": lambda m, d: 3.0 * apf(m, d)}
    d = data(synthetic_run, models)
    where = {"method": "CBF centralized, compiled", "scope": "centralized per step, compiled"}
    growth = only(claims.claim_central_growth(d), **where)
    assert growth.reading == claims.HEADLINE and growth.impl == "compiled"
    assert growth.estimate == pytest.approx(1.0, rel=0.05) and growth.lo < 1.0 < growth.hi
    assert growth.verdict == claims.FAILS
    faster = [
        j
        for j in claims.claim_apf_faster(d).judgements
        if j.method == where["method"] and j.reading == claims.HEADLINE
    ]
    assert len(faster) == 1 and faster[0].impl == "compiled"
    assert faster[0].estimate == pytest.approx(3.0, rel=0.1) and faster[0].verdict == claims.HOLDS
