"""What the perf check prints (METHODS.md 7): the comparison table and its verdict lines,
a measurement's table (``--write-baseline``) and the run-to-run spread of saved runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from bench.perf.baseline import as_number, spread_stats
from bench.perf.compare import EXACT_TOL, SAFETY_TOLERANCE, Comparison, fmt_figure


def format_report(cmp: Comparison, baseline_source: str = "") -> str:
    """The printed table (metric, baseline, now, ratio, verdict) and its verdict lines."""
    head = ("metric", "baseline", "now", "ratio", "verdict")
    body = [
        (r.metric, fmt_figure(r.baseline), fmt_figure(r.now), r.ratio, r.verdict) for r in cmp.rows
    ]
    widths = [
        max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)
    ]

    def line(cells: tuple[str, ...]) -> str:
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:4], widths[1:4], strict=True)]
        return "  ".join([first, *rest, cells[4].ljust(widths[4])]).rstrip()

    out = []
    if baseline_source:
        out.append(f"baseline: {baseline_source}")
    out.append(
        "timing: normalized median call time (call / calibration workload); "
        f"fails above {cmp.factor:g}x the baseline"
    )
    if cmp.exact:
        out.append(f"safety: same environment as the baseline, compared exactly ({EXACT_TOL:g})")
    else:
        diffs = ", ".join(f"{k} {b!r} -> {n!r}" for k, (b, n) in cmp.differences.items())
        tols = ", ".join(f"{k} {t.describe()}" for k, t in SAFETY_TOLERANCE.items())
        out.append(f"safety: environment differs from the baseline's ({diffs}); tolerances: {tols}")
    out.extend(f"note: {n}" for n in cmp.notes)
    out.append("")
    out.append(line(head))
    out.append(line(tuple("-" * w for w in widths)))
    out.extend(line(b) for b in body)
    out.append("")
    fails = cmp.failures
    if fails:
        out.append(f"perf-check FAILED: {len(fails)} problem(s)")
        out.extend(f"  {r.message}" for r in fails)
    else:
        n_t = sum(r.kind == "timing" for r in cmp.rows)
        n_s = sum(r.kind == "safety" for r in cmp.rows)
        out.append(
            f"perf-check passed: {n_t} timing metrics within {cmp.factor:g}x, "
            f"{n_s} safety figures unchanged"
        )
        faster = [r.metric for r in cmp.rows if r.verdict == "faster"]
        if faster:
            out.append(
                f"  faster than the baseline: {', '.join(faster)}; after an intended "
                "speed-up, rewrite it (`make perf-baseline`)"
            )
    return "\n".join(out) + "\n"


def format_measurement(m: Mapping[str, Any]) -> str:
    """A table of one measurement (for --write-baseline): figure and its spread."""
    lines = ["metric  normalized  median_us  min  max  max/min"]
    for metric, value in m["timing"].items():
        s = m["spread"][metric]
        lines.append(
            f"{metric}  {value:.4g}  {m['raw_median_us'][metric]:.4g}  "
            f"{s['min']:.4g}  {s['max']:.4g}  {s['max_over_min']:.3f}"
        )
    for run, figures in m["safety"].items():
        for figure, value in figures.items():
            lines.append(f"{run} {figure}  {fmt_figure(as_number(value))}")
    cal = m["calibration"]
    if cal:
        lines.append(
            f"calibration: python {cal['python_ns'] / 1e6:.3f} ms, "
            f"numpy {cal['numpy_ns'] / 1e6:.3f} ms"
        )
    return _align(lines) + "\n"


def _align(lines: list[str]) -> str:
    rows = [ln.split("  ") for ln in lines]
    ncol = max(len(r) for r in rows if len(r) > 1)
    widths = [max(len(r[i]) for r in rows if len(r) > 1 and i < len(r)) for i in range(ncol)]
    out = []
    for r in rows:
        if len(r) == 1:
            out.append(r[0])
        else:
            out.append(
                "  ".join(
                    [
                        r[0].ljust(widths[0]),
                        *(c.rjust(w) for c, w in zip(r[1:], widths[1:], strict=False)),
                    ]
                )
            )
    return "\n".join(out)


def run_to_run_spread(measurements: list[Mapping[str, Any]]) -> str:
    """Table of each timing metric over several measurements: min, median, max, max/min.

    What the CI factor is chosen from: ``--factor`` must exceed the worst max/min of
    repeated runs of the unchanged code on the CI machine, with a margin.
    ``python -m bench.perf.check spread FILE...`` prints it for files written with
    ``--save`` (or ``--write-baseline``).
    """
    metrics: list[str] = []
    for m in measurements:
        metrics += [k for k in m["timing"] if k not in metrics]
    lines = [f"runs: {len(measurements)}", "metric  min  median  max  max/min"]
    worst = 0.0
    for metric in metrics:
        values = [float(m["timing"][metric]) for m in measurements if metric in m["timing"]]
        s = spread_stats(values)
        worst = max(worst, s["max_over_min"])
        lines.append(
            f"{metric}  {s['min']:.4g}  {s['median']:.4g}  {s['max']:.4g}  {s['max_over_min']:.3f}"
        )
    lines.append(f"worst max/min: {worst:.3f}")
    return _align(lines) + "\n"
