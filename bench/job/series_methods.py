"""The curves of the timing phase's scaling series (METHODS.md 5): :class:`SeriesMethod`,
one per controller, pair form, impl and parameters, and :func:`series_methods`, the
curves a plan times (``bench.job.timing_phase`` times them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from bench.job.plan import BenchPlan, PairForm


@dataclass(frozen=True)
class SeriesMethod:
    """One curve of the scaling series: a controller, its pair form, impl and parameters."""

    key: str  # a bench.claims Method key
    controller: str
    form: PairForm | None = None  # cbf-central's pair form
    qp: bool = False
    impl: str = "python"
    params: tuple[tuple[str, Any], ...] = ()  # further controller parameters (decompose)
    free_check: bool = False  # cbf-distributed's free check (METHODS.md 4.4)

    @property
    def closed_loop(self) -> bool:
        """Only the default pair form of the python impl, in its default configuration,
        times the closed-loop view (not the free check: its replay is what the claims judge)."""
        default = self.form is None or self.form.pairs == "neighbours"
        return self.impl == "python" and default and not self.params and not self.free_check


def series_methods(plan: BenchPlan) -> list[SeriesMethod]:
    """apf, cbf-central in each pair form of the plan (and decomposed, where
    ``plan.central_decomposed``), cbf-distributed; then for each further impl of
    ``plan.impls`` (compiled) apf, cbf-central (neighbour form, ``plan.compiled_central``)
    and cbf-distributed; in the impls of ``plan.free_check`` the free check too."""
    out = [SeriesMethod("apf-central", "apf")]
    for form in plan.central_forms:
        key = "cbf-central" if form.pairs == "neighbours" else f"cbf-central-{form.pairs}"
        out.append(SeriesMethod(key, "cbf-central", form, qp=True))
    if plan.central_decomposed:  # the python path of the compiled call's algorithm
        neighbours = PairForm("neighbours")
        decomposed = (("decompose", True),)
        out.append(
            SeriesMethod(
                "cbf-central-decomposed", "cbf-central", neighbours, True, params=decomposed
            )
        )
    for impl in ("python", *(i for i in plan.impls if i != "python")):
        tail = "" if impl == "python" else f"-{impl}"
        if impl != "python":
            out.append(SeriesMethod(f"apf-central{tail}", "apf", impl=impl))
            if plan.compiled_central:  # its decomposed call, neighbour form (METHODS.md 4.3)
                neighbours = PairForm("neighbours")
                out.append(
                    SeriesMethod(f"cbf-central{tail}", "cbf-central", neighbours, True, impl)
                )
        out.append(SeriesMethod(f"cbf-distributed{tail}", "cbf-distributed", qp=True, impl=impl))
        if impl in plan.free_check:
            free = f"cbf-distributed-free{tail}"
            out.append(SeriesMethod(free, "cbf-distributed", qp=True, impl=impl, free_check=True))
    return out
