"""``tubebench compare``: the change of each timing row (B / A, its interval, verdict:
``bench.report.changes``), the claims judged in both folders (``bench.report.claim_changes``),
the HTML page (``bench.report.compare_page``) and the command (``bench.commands.compare``).

Synthetic folders with a known truth: B = 2 x A call for call must give B / A = 2 inside
its interval, "slower"; a copy of A must give 1, "unchanged", and no claim changed.
"""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import _synthetic_run, _synthetic_safety

from bench import cli, files
from bench.report import changes as ch
from bench.report import claim_changes as cc
from bench.report.compare_page import build_page
from bench.report.comparison import compare_folders, safety_series
from bench.tables import schema, table_file

MODELS = {
    "apf-central": lambda m, d: 100.0 + 0.5 * m,
    "cbf-central": lambda m, d: 1000.0 + 5.0 * m,
    "apf-distributed": lambda m, d: 8.0,
    "cbf-distributed": lambda m, d: 30.0,
}

CHEAP_CBF = {
    **MODELS,
    "cbf-central": MODELS["apf-central"],
    "cbf-distributed": MODELS["apf-distributed"],
}


def _folder(path: Path, scale: float = 1.0, seed: int = 0, models: Any = None, **kw: Any) -> Path:
    """A results folder: timing.csv with its raw samples (every model of ``models``,
    default ``MODELS``, x ``scale``, the noise of ``seed``), safety.csv and an
    environment.json."""
    models = {k: (lambda m, d, f=f: scale * f(m, d)) for k, f in (models or MODELS).items()}
    timing, store = _synthetic_run(models, robots=(5, 20, 80), states=12, passes=2, seed=seed, **kw)
    files.write_csv(path / "timing.csv", timing)
    store.save(path / "samples")
    files.write_csv(path / "safety.csv", _synthetic_safety(seeds=2))
    files.write_json(path / "environment.json", {"cpu": "test CPU", "cores": 2, "commit": "abc"})
    return path


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("compare")
    a = _folder(root / "a")
    same = root / "same"
    shutil.copytree(a, same)
    return {
        "a": a,
        "same": same,
        "double": _folder(root / "double", scale=2.0),  # the very noise of A, doubled
        "double-noise": _folder(root / "double-noise", scale=2.0, seed=7),  # noise of its own
        # the CBF as cheap as the APF: claim (a), "APF is much faster", no longer holds
        "cheap-cbf": _folder(root / "cheap-cbf", models=CHEAP_CBF),
    }


@pytest.fixture(scope="module")
def a_vs_double(folders: dict[str, Path]) -> Any:
    """``compare_folders`` of A and 2 x A, timing and safety (two tests read it; it is
    not changed by them)."""
    return compare_folders(folders["a"], folders["double"], ["timing", "safety"])


# -- the change of a timing row -----------------------------------------------------------


def test_verdicts_against_the_threshold():
    assert ch.verdict(1.3, 1.5, 1.25) == ch.SLOWER
    assert ch.verdict(0.5, 0.79, 1.25) == ch.FASTER
    assert ch.verdict(0.81, 1.24, 1.25) == ch.UNCHANGED
    assert ch.verdict(1.1, 1.4, 1.25) == ch.INCONCLUSIVE  # straddles T
    assert ch.verdict(0.7, 0.9, 1.25) == ch.INCONCLUSIVE  # straddles 1 / T
    assert ch.verdict(math.nan, math.nan, 1.25) == ch.INCONCLUSIVE
    assert ch.verdict(1.3, 1.5, 2.0) == ch.UNCHANGED  # a wider threshold


def test_twice_as_slow_is_two_inside_its_interval_and_slower(folders, a_vs_double):
    got = a_vs_double
    assert len(got.changes) == len(got.data[0].table) > 20
    for c in got.changes:
        assert c.ratio == pytest.approx(2.0, rel=1e-3), c
        assert c.lo < 2.0 < c.hi and c.hi / c.lo < 1.3, c
        assert c.verdict == ch.SLOWER and c.changed, c
        assert c.basis == "raw samples, 12 / 12 states"
    assert ch.headline(got.changes, got.factor).startswith(
        f"{len(got.changes)} of {len(got.changes)} timing rows changed beyond x1.25 "
        f"({len(got.changes)} slower, 0 faster"
    )
    # the other way round: faster, 1/2
    back = compare_folders(folders["double"], folders["a"], ["timing"])
    assert {c.verdict for c in back.changes} == {ch.FASTER}
    assert all(c.lo < 0.5 < c.hi for c in back.changes)


def test_twice_as_slow_with_noise_of_its_own_covers_two(folders):
    got = compare_folders(folders["a"], folders["double-noise"], ["timing"])
    ratios = np.array([c.ratio for c in got.changes])
    covered = np.mean([c.lo <= 2.0 <= c.hi for c in got.changes])
    assert np.all(np.abs(np.log(ratios / 2.0)) < 0.1)
    assert covered >= 0.85, covered  # a 95 % interval, on about 40 rows
    assert {c.verdict for c in got.changes} == {ch.SLOWER}
    # a threshold above 2 makes the same rows inconclusive or unchanged, never slower
    wide = compare_folders(folders["a"], folders["double-noise"], ["timing"], factor=2.0)
    assert not any(c.changed for c in wide.changes)
    assert ch.INCONCLUSIVE in {c.verdict for c in wide.changes}


def test_identical_folders_show_no_change(folders):
    got = compare_folders(folders["a"], folders["same"], ["timing", "safety"])
    assert got.changes and all(c.ratio == 1.0 for c in got.changes)
    assert {c.verdict for c in got.changes} == {ch.UNCHANGED}
    assert all(c.lo < 1.0 < c.hi for c in got.changes)
    assert ch.headline(got.changes, got.factor).startswith(
        f"0 of {len(got.changes)} timing rows changed"
    )
    assert [v.key for v in got.verdicts] == ["a", "b", "c", "d"]
    assert not any(v.changed or v.rows_changed for v in got.verdicts)
    assert all(v.rows for v in got.verdicts[:3])  # the timing claims have rows
    assert cc.headline(got.verdicts).startswith("0 of 4 claims changed verdict; 0 of ")
    safety = got.matched("safety")
    assert safety is not None and len(safety.keys) == 6
    assert not [d for d in safety.differences() if "not recorded" not in d]  # no settings


def test_row_figures_without_raw_samples(folders, tmp_path):
    """Without samples/ the interval comes from the rows' p5 and p95; 2 x A still covers 2."""
    a, b = tmp_path / "a", tmp_path / "b"
    for src, dst in ((folders["a"], a), (folders["double"], b)):
        shutil.copytree(src, dst, ignore=shutil.ignore_patterns("samples"))
    got = compare_folders(a, b, ["timing"])
    assert all(c.basis == "row figures, 12 / 12 states" for c in got.changes)
    assert all(c.lo < 2.0 < c.hi for c in got.changes)


def test_trimmed_and_untimed_rows_and_too_few_states(folders, tmp_path):
    a = _folder(tmp_path / "a", budget_hit=lambda key, m: key == "cbf-central" and m == 80)
    got = compare_folders(a, folders["double"], ["timing"])
    trimmed = [c for c in got.changes if c.verdict == ch.TRIMMED]
    assert trimmed and all(c.row["controller"] == "cbf-central" for c in trimmed)
    assert all(c.row["robots"] == 80 for c in trimmed)
    # a row that timed no call: no data
    table = table_file.read(folders["a"] / "timing.csv", schema.TIMING)
    table.loc[0, ["calls", "median_us"]] = [0, math.nan]
    empty = tmp_path / "empty"
    files.write_csv(empty / "timing.csv", table)
    got = compare_folders(empty, folders["same"], ["timing"])
    assert [c.verdict for c in got.changes].count(ch.NO_DATA) == 1
    # fewer than MIN_STATES states: no interval, inconclusive
    few_a, few_b = tmp_path / "few-a", tmp_path / "few-b"
    for path, scale in ((few_a, 1.0), (few_b, 2.0)):
        models = {k: (lambda m, d, f=f, s=scale: s * f(m, d)) for k, f in MODELS.items()}
        timing, store = _synthetic_run(models, robots=(5, 20), states=3, passes=2)
        files.write_csv(path / "timing.csv", timing)
        store.save(path / "samples")
    got = compare_folders(few_a, few_b, ["timing"])
    assert {c.verdict for c in got.changes} == {ch.INCONCLUSIVE}
    assert all(math.isnan(c.lo) and c.basis.startswith("no interval") for c in got.changes)


# -- the safety runs per series ------------------------------------------------------------


def test_safety_series_pair_the_seeds(folders, tmp_path):
    from bench.report.safety_changes import margin_change

    b = tmp_path / "b"
    safety = _synthetic_safety(seeds=2)  # pair margins 0.05 and 0.06 m
    safety["min_pair_margin_m"] -= [0.01, 0.03] * 3  # B - A: -0.01, -0.03 per series
    safety.loc[safety["controller"] == "apf", "violation_steps"] = [0, 4]
    files.write_csv(b / "safety.csv", safety)
    got = compare_folders(folders["a"], b, ["safety"])
    m = got.matched("safety")
    assert m is not None
    rows = {r[0]: r for r in safety_series(*m.rows()).rows}
    assert set(rows) == {
        "apf on paper-sine",
        "cbf-central [osqp, none] on paper-sine",
        "cbf-distributed [daqp, quadratic] on paper-sine",
    }
    apf = rows["apf on paper-sine"]
    assert apf[1:6] == ["2", "2/2", "2/2", "0", "1"]
    # mean -0.02, t(0.975, 1) = 12.706, s = 0.01414, s / sqrt(2) = 0.01: [-0.147, 0.107]
    assert apf[6].startswith("-0.02 [-0.147, 0.107]") and apf[7] == ""
    assert apf[8] == "0 [0, 0]" and apf[9] == ""
    assert margin_change([-0.02, -0.03, -0.025]) == ("-0.025 [-0.0374, -0.0126]", "smaller in B")
    assert margin_change([0.02, 0.03, 0.025])[1] == "larger in B"
    assert margin_change([0.01]) == ("0.01", "")  # one seed: no interval


# -- the claims side by side --------------------------------------------------------------


def test_claim_changes_match_rows_by_label():
    from bench import claims
    from bench.claims.common import ClaimResult, Judgement, combine

    def result(verdicts: dict[str, str]) -> ClaimResult:
        js = [
            Judgement("a", "mode", "apf", m, "ratio over M", 3.0, 2.5, 3.5, "> 2", v)
            for m, v in verdicts.items()
        ]
        return ClaimResult(
            "a",
            "APF is faster",
            "paper",
            combine(list(verdicts.values())),
            "",
            judgements=js,
        )

    a = [result({"centralized": claims.HOLDS, "distributed": claims.HOLDS})]
    b = [
        result({"centralized": claims.HOLDS, "distributed": claims.INCONCLUSIVE, "x": claims.HOLDS})
    ]
    (got,) = cc.claim_changes(a, b)
    assert got.verdict_a == claims.HOLDS and got.verdict_b == claims.MIXED and got.changed
    changes = {r.label.split(",")[0]: r.change for r in got.rows}
    assert changes == {
        "centralized": "",
        "distributed": f"{claims.HOLDS} -> {claims.INCONCLUSIVE}",
        "x": cc.ONLY_B,
    }
    table = cc.row_table([got], only_changed=True)
    assert len(table.rows) == 2 and table.rows[0][1] == "3 [2.5, 3.5]"
    assert cc.headline([got]).startswith(f"1 of 1 claims changed verdict ((a) {claims.HOLDS} -> ")


def test_a_claim_that_changed_verdict(folders, capsys):
    got = compare_folders(folders["a"], folders["cheap-cbf"], ["timing"])
    a = got.verdicts[0]
    assert a.key == "a" and a.verdict_a == "holds" and a.verdict_b == "does not hold"
    assert a.changed and a.rows_changed > 0
    assert a.rows_changed == len(a.rows) == 6  # every judgement held in A
    headline = [r.change for r in a.rows if "2nd" not in r.label]
    assert headline == ["holds -> does not hold"] * 2  # factor > 2, both modes
    cbf = [c for c in got.changes if c.row["controller"] != "apf"]
    assert {c.verdict for c in cbf} == {ch.FASTER}  # 10 and 4 times cheaper
    assert {c.verdict for c in got.changes if c.row["controller"] == "apf"} <= {
        ch.UNCHANGED,
        ch.INCONCLUSIVE,
    }
    assert cli.main(["compare", str(folders["a"]), str(folders["cheap-cbf"]), "--no-html"]) == 0
    out = capsys.readouterr().out
    assert "(a) holds -> does not hold" in out and "Claim rows whose verdict changed:" in out
    assert "claims: 1 of 4 changed verdict" in build_page(got)


# -- the page and the command -------------------------------------------------------------


def test_the_page_holds_every_part_offline(a_vs_double):
    got = a_vs_double
    text = build_page(got)
    for section in ("changes", "claims", "curves", "timing", "safety", "settings", "environment"):
        assert f'<section id="{section}">' in text
    for div in ("fig-change-step", "fig-change-robot", "fig-timing-step", "fig-timing-robot"):
        assert f'id="{div}"' in text
    assert "B / A" in text and "A: APF centralized" in text and "B: APF centralized" in text
    assert text.count('table class="sortable"') >= 4
    markup = re.sub(r"<script>.*?</script>", "", text, flags=re.S)  # plotly's JS inlined
    assert "<script src" not in text and not re.search(r"""(src|href)=["']https?://""", markup)
    assert "cdn.plot.ly" not in markup
    assert "Two machines" not in text  # one CPU named in both
    other = dataclasses.replace(got, envs=(got.envs[0], {"cpu": "another CPU"}))
    assert "<strong>Two machines</strong>" in build_page(other)


def test_compare_writes_the_page_beside_b(folders, capsys):
    page = folders["double"].parent / "compare-a-vs-double.html"
    page.unlink(missing_ok=True)
    assert cli.main(["compare", str(folders["a"]), str(folders["double"])]) == 0
    out = capsys.readouterr().out
    assert "| 95% interval | change" in out and "| slower" in out
    assert "## claims: each folder's verdicts" in out
    assert out.rstrip().endswith(str(page)) and page.stat().st_size > 1_000_000
    assert "<title>tubebench compare: a vs double</title>" in page.read_text()


def test_compare_html_options(folders, tmp_path, capsys):
    where = tmp_path / "sub" / "page.html"
    args = ["compare", str(folders["a"]), str(folders["same"]), "--tables", "safety"]
    assert cli.main([*args, "--html", str(where)]) == 0
    assert where.exists() and "No timing rows in both folders" in where.read_text()
    capsys.readouterr()
    beside = folders["same"].parent / "compare-a-vs-same.html"
    beside.unlink(missing_ok=True)
    assert cli.main([*args, "--no-html"]) == 0
    assert not beside.exists() and ".html" not in capsys.readouterr().out


def _error(argv: list[str], capsys: Any) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tubebench: error: "), err
    return err[0]


def test_bad_folders_are_one_line_errors(folders, tmp_path, capsys):
    a = str(folders["a"])
    (tmp_path / "empty").mkdir()
    text = _error(["compare", a, str(tmp_path / "empty")], capsys)
    assert "holds no timing.csv or safety.csv: not a results folder to compare" in text
    assert "does not exist" in _error(["compare", a, str(tmp_path / "nothing")], capsys)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "timing.csv").write_text("not,a,timing,table\n1,2,3,4\n")
    assert "timing.csv" in _error(["compare", a, str(bad)], capsys)
    with pytest.raises(SystemExit) as exc:
        cli.main(["compare", a, a, "--threshold", "1"])
    assert exc.value.code == 2 and "expected a number > 1" in capsys.readouterr().err
    text = _error(["compare", a, a, "--html", str(folders["same"])], capsys)
    assert "--html" in text
    blocker = tmp_path / "blocked"
    shutil.copytree(folders["same"], blocker / "b")
    (blocker / "compare-a-vs-b.html").mkdir()  # where the page would go is a folder
    text = _error(["compare", a, str(blocker / "b")], capsys)
    assert "the HTML page" in text and "--no-html leaves it out" in text
    with pytest.raises(SystemExit) as exc:
        cli.main(["compare", a, a, "--html", "x.html", "--no-html"])
    assert exc.value.code == 2


def test_help_says_where_the_page_goes(capsys):
    with pytest.raises(SystemExit):
        cli.main(["compare", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "compare-A-vs-B.html beside DIR_B" in text
    assert "--no-html" in text and "--html PATH" in text and "--threshold T" in text
