"""README's reference block against the committed reference report: every verdict it states
is REPORT.md's, and every interval it quotes stands in REPORT.md, so the README cannot
drift from ``results/reference/`` (docs/METHODS.md 9)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VERDICTS = ("does not hold", "holds", "inconclusive", "mixed")


def reference_block() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start, end = text.index("<!-- reference:begin -->"), text.index("<!-- reference:end -->")
    return text[start:end]


def report() -> str:
    return (ROOT / "results" / "reference" / "REPORT.md").read_text(encoding="utf-8")


def report_verdicts() -> dict[str, str]:
    """{"a": "mixed", ...} from REPORT.md's claims table."""
    out = {}
    for key, cell in re.findall(r"^\| \(([a-d])\) \|[^|]+\|([^|]+)\|", report(), re.M):
        out[key] = next(v for v in VERDICTS if v in cell)
    return out


def test_the_readme_states_each_claims_verdict_of_the_reference_report() -> None:
    said = {}
    for key, sentence in re.findall(r"\*\*\(([a-d])\) ([^*]+)\*\*", reference_block()):
        tail = sentence.rsplit(":", 1)[-1]
        said[key] = next(v for v in VERDICTS if v in tail)
    assert set(said) == {"a", "b", "c", "d"}
    assert said == report_verdicts()


def test_every_interval_the_readme_quotes_is_in_the_reference_report() -> None:
    found = re.findall(r"\[[0-9.]+,\s+[0-9.]+\]", reference_block())
    quoted = [re.sub(r"\s+", " ", q) for q in found]
    assert len(quoted) >= 10
    text = report()
    missing = [q for q in quoted if q not in text]
    assert not missing, f"README quotes intervals REPORT.md does not hold: {missing}"


def test_the_readme_speed_table_is_generated_from_the_reference_timing_table() -> None:
    """The headline table is ``headline_table`` of the committed timing.csv with its raw
    samples (the medians over all calls of REPORT.md section 1), character for character
    (METHODS.md 9: figures quoted in README come from the data)."""
    import json

    from bench.report.inputs import timing_data
    from bench.report.speed import headline_table
    from bench.tables import schema, table_file

    folder = ROOT / "results" / "reference"
    timing = table_file.read(folder / "timing.csv", schema.TIMING)
    bench = json.loads((folder / "bench.json").read_text(encoding="utf-8"))
    table = headline_table(timing_data(folder, timing, bench)).rstrip("\n")
    assert table in reference_block(), f"README's table should read:\n{table}"


def test_every_number_of_the_readme_reference_block_comes_from_the_reference_folder() -> None:
    """Each number in the block is a number of REPORT.md or the generated table (as a whole
    number, not a part of a longer one), is a phase time of bench.json (rounded; of any
    invocation of a resumed job) or its budget in seconds, or is one of the sums named here
    with their parts."""
    import json

    from bench.report.inputs import timing_data
    from bench.report.speed import headline_table
    from bench.tables import schema, table_file

    folder = ROOT / "results" / "reference"
    bench = json.loads((folder / "bench.json").read_text(encoding="utf-8"))
    timing = table_file.read(folder / "timing.csv", schema.TIMING)
    number = r"(?<![\w.,])\d[\d,]*(?:\.\d+)?(?![\w.]\d)"
    sources = report() + headline_table(timing_data(folder, timing, bench))
    known = {n.rstrip(",.") for n in re.findall(number, sources)}
    runs = [bench, *bench.get("history", [])]  # a resumed job: each invocation's phases
    phases = {f"{v:.0f}" for r in runs for v in r["phases_s"].values()}
    phases |= {f"{r['total_s']:.0f}" for r in runs}
    phases |= {f"{bench['budget_min'] * 60:.0f}"}  # "of its 480 s target"
    hard = [int(n.replace(",", "")) for n in re.findall(r"0 of ([\d,]+) \(", report())]
    sums = {f"{sum(hard):,}"}  # "0 of the 8,032 timed hard solves": the three hard counts
    block = re.sub(r"\(results/reference/[^)]*\)|`[^`]*`|<!--.*?-->", "", reference_block())
    numbers = re.findall(number, block)
    unknown = {n.rstrip(",.") for n in numbers} - known - phases - sums
    assert not unknown, f"README numbers found nowhere in results/reference: {unknown}"
