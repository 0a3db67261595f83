"""The seeded safety sweep (METHODS.md 4.1): :mod:`.cells` (the cells and their runs) and
:mod:`.summary` (series and statistics over seeds), re-exported here."""

from bench.safety.cells import (
    METRIC_OF,
    SafetyCell,
    check_robot_model,
    measured_row,
    planned_seeds,
    run_safety_cell,
    safety_cells,
    seed_scenario,
)
from bench.safety.summary import (
    GROUP_COLUMNS,
    MEASURES,
    series_label,
    series_texts,
    summarize_safety,
)

__all__ = [
    "GROUP_COLUMNS",
    "MEASURES",
    "METRIC_OF",
    "SafetyCell",
    "check_robot_model",
    "measured_row",
    "planned_seeds",
    "run_safety_cell",
    "safety_cells",
    "seed_scenario",
    "series_label",
    "series_texts",
    "summarize_safety",
]
