"""Phase 3 of ``tubebench bench``: the paper's two APF forms compared, :func:`run_apf_forms`.

``apf-panel`` (eq. control_highway_dis) against ``apf`` (eq. modifiedcontroller) on the
safety scenarios, one run each from the preset start (``bench.report.apf_forms``, on all
cores: each run times its own calls on a core of its own), into ``apf_forms.csv``;
REPORT.md section 6 shows the table. A finished file is kept (a resumed run skips the
phase).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bench.job.plan import BenchPlan
from bench.report.paths import APF_FORMS_CSV


def run_apf_forms(plan: BenchPlan, out: Path, jobs: int = 1) -> dict[str, Any]:
    """Phase 3, its runs in ``jobs`` processes (0: all cores); returns what ``bench.json``
    records of it (runs, failures)."""
    import pandas as pd

    from bench import environment, files
    from bench.report import apf_forms

    path = out / APF_FORMS_CSV
    if path.exists():
        return {"runs": 0, "kept": True, "failed": []}
    environment.pin_threads()
    jobs = jobs if jobs > 0 else environment.cores_available()
    try:
        rows = apf_forms.compare(plan.scenarios, t_max=plan.sim_t_max, jobs=jobs)
    except Exception as exc:  # reported, and the bench goes on to the safety phase
        return {"runs": 0, "failed": [f"apf forms: {type(exc).__name__}: {exc}"]}
    files.write_csv(path, pd.DataFrame(rows))
    return {"runs": len(rows), "failed": []}
