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
