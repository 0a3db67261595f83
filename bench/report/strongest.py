"""``REPORT.md`` section 2's strongest-CBF tables (``bench.claims.strongest``, METHODS.md 4.5).

Per implementation: at each M the fastest checked configuration selected on pass 0 and its
median on the measuring passes, beside the default configuration's; then the strongest
single configuration across M (the one claims (a) and (b) judge besides the default), and
the configurations the comparison refused to time (``bench.json``).
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from bench import claims
from bench.claims import strongest
from bench.report.markdown import DASH, fmt, md_table


def _measured_default(rows: pd.DataFrame, impl: str, m: int) -> float:
    cfg = strongest.default_config(rows[rows["impl"] == impl], impl)
    return strongest.measured(rows, cfg, m) if cfg is not None else math.nan


def _apf_medians(timing: pd.DataFrame, impl: str) -> dict[int, float]:
    """The APF's centralized call per step [µs] at each M in ``impl`` (median of its rows'
    medians over the passes)."""
    method = claims.APF_CENTRAL if impl == "python" else claims.APF_CENTRAL_COMPILED
    rows = claims.method_rows(timing, method, "step")
    rows = rows[rows["calls"] > 0]
    return {int(m): float(g["median_us"].median()) for m, g in rows.groupby("robots")}


def strongest_table(timing: pd.DataFrame, impl: str) -> str:
    """The per-M picks of ``impl`` and the default's measured median ('' without picks)."""
    s = strongest.strongest(timing, impl)
    if s is None:
        return ""
    rows = strongest.candidate_rows(timing)
    apf = _apf_medians(timing, impl)
    out = []
    for p in s.picks:
        default = _measured_default(rows, impl, p.robots)
        ratio = p.measured_us / default if default > 0 else math.nan
        factor = p.measured_us / apf[p.robots] if apf.get(p.robots, 0) > 0 else math.nan
        out.append(
            [
                fmt(p.robots),
                p.config.label,
                str(p.candidates),
                fmt(p.selected_us),
                fmt(p.measured_us) if math.isfinite(p.measured_us) else "not measured",
                fmt(default) if math.isfinite(default) else DASH,
                fmt(ratio) if math.isfinite(ratio) else DASH,
                fmt(factor) if math.isfinite(factor) else DASH,
            ]
        )
    headers = [
        "M",
        "selected on pass 0",
        "checked",
        "pass 0 [µs]",
        "measured [µs]",
        "default, measured [µs]",
        "measured / default",
        f"measured / APF {impl}",
    ]
    text = md_table(headers, out, align="ll" + "r" * 6) + "\n"
    if s.single is not None:
        span = ", ".join(fmt(m) for m in s.robots)
        figures = ", ".join(
            f"{fmt(m)}: {fmt(v)}" for m, v in s.single_measured_us.items() if math.isfinite(v)
        )
        method = strongest.single_method(s)
        judged = f" (claims (a) and (b): *{method.label}*)" if method is not None else ""
        text += (
            f"\nStrongest single configuration over M = {span}: **{s.single.label}**{judged}; "
            f"measured medians per step [µs]: {figures or 'not measured'}.\n"
        )
    else:
        text += "\nNo configuration was checked at every M of the default's range.\n"
    return text


def strongest_section(timing: pd.DataFrame, bench: dict[str, Any] | None = None) -> str:
    """The strongest-CBF part of section 2 ('' without checked cbf-central rows)."""
    parts = []
    for impl in ("python", "compiled"):
        table = strongest_table(timing, impl)
        if table:
            parts.append(f"#### {impl}\n\n{table}")
    if not parts:
        return ""
    head = (
        "### The strongest CBF centralized, by measurement\n\n"
        "cbf-central on the APF's states, neighbour form, replay view, per step. Candidates: "
        "every configuration timed (solver, warm or cold start, and on the python path the "
        "decomposed call) whose calls all answered and whose answers passed the check on "
        "three recorded states (rows within 1e-5, objective within 1e-5 relative of the "
        "cvxpy reference; METHODS.md 4.5). At each M the fastest candidate on pass 0 is "
        "selected and read on the later passes only (no winner's curse). The curve stitched "
        "from these picks is shown here and in `timing.png` with its factor over the APF's "
        "centralized call (medians, no interval: it is read, not judged); claims (a) and (b) "
        "judge single configurations: the default, the decomposed call, the compiled call, "
        "and the strongest single configuration across M below.\n"
    )
    refused = (((bench or {}).get("timing") or {}).get("solver_comparison") or {}).get(
        "refused"
    ) or {}
    tail = ""
    if refused:
        items = [[k, v] for k, v in sorted(refused.items())]
        tail = "\nNot timed (refused before the cell, with the estimate):\n\n" + md_table(
            ["configuration", "why"], items
        )
    return head + "\n" + "\n".join(parts) + tail + "\n"


def curve(timing: pd.DataFrame, impl: str) -> list[tuple[int, float, str]]:
    """The stitched curve of ``impl``: (M, measured median per step [µs], solver label) of
    every pick measured on a later pass."""
    s = strongest.strongest(timing, impl)
    if s is None:
        return []
    return [
        (p.robots, p.measured_us, short_label(p.config))
        for p in s.picks
        if math.isfinite(p.measured_us)
    ]


def short_label(cfg: strongest.Config) -> str:
    """'osqp', 'osqp cold', 'osqp dec.', 'daqp': the point labels of ``timing.png``."""
    if cfg.impl != "python":
        return cfg.impl
    text = cfg.solver + (" cold" if cfg.solver == "osqp" and cfg.warm == "cold" else "")
    return text + (" dec." if cfg.decompose == "on" else "")
