"""Phase 3 of ``tubebench bench``: the paper's two APF forms, :func:`run_apf_forms`.

``apf-panel`` (eq. control_highway_dis) against ``apf`` (eq. modifiedcontroller) on the
safety scenarios over the plan's seeds, and ``FULL``'s grid of ``apf-panel`` over its
back-extent cap and k3 (``bench.safety.apf_forms``, on all cores: each run times its own
calls on a core of its own), into ``apf_forms.csv``, written after every run; a resumed
run adds the runs the file lacks. REPORT.md section 6 shows the tables.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bench.job.plan import BenchPlan, loop_impl_of
from bench.report.paths import APF_FORMS_CSV


def run_apf_forms(plan: BenchPlan, out: Path, jobs: int = 1) -> dict[str, Any]:
    """Phase 3, its runs in ``jobs`` processes (0: all cores); returns what ``bench.json``
    records of it (runs made, rows kept, failures)."""
    from bench import environment
    from bench.safety import apf_forms

    environment.pin_threads()
    jobs = jobs if jobs > 0 else environment.cores_available()
    impl = loop_impl_of("apf-panel", plan.loop_impl) or "python"
    runs = apf_forms.planned_runs(
        plan.scenarios,
        plan.apf_form_seeds,
        impl,
        plan.panel_caps,
        plan.panel_gains,
        plan.panel_grid_seeds,
    )
    return apf_forms.run_all(runs, out / APF_FORMS_CSV, t_max=plan.sim_t_max, jobs=jobs)
