"""docs/METHODS.md against the committed reference run: the tables it quotes from
``results/reference/`` are generated from those files, so the methods cannot drift from the
data (METHODS.md 9)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from bench.report import apf_forms

ROOT = Path(__file__).resolve().parents[1]


def test_the_apf_forms_table_of_methods_is_the_reference_apf_forms_csv() -> None:
    rows = pd.read_csv(ROOT / "results" / "reference" / "apf_forms.csv").to_dict("records")
    table = apf_forms.table(rows)
    methods = (ROOT / "docs" / "METHODS.md").read_text(encoding="utf-8")
    assert table in methods, f"METHODS.md 4.2's table should read:\n{table}"
