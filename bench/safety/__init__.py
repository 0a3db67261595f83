"""The seeded safety sweep (METHODS.md 4.1): :mod:`.cells`, re-exported here."""

from bench.safety.cells import (
    GROUP_COLUMNS,
    MEASURES,
    METRIC_OF,
    SafetyCell,
    check_robot_model,
    measured_row,
    planned_seeds,
    run_safety_cell,
    safety_cells,
    seed_scenario,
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
