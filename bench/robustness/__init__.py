"""The robustness sweep (METHODS.md 3.2): :mod:`.plan` (axes, plan, cells, the margin
search; re-exported here) and :mod:`.summary` (success shares, breaking points, margins).
"""

from bench.robustness.plan import (
    AXES,
    Axis,
    RobustnessCell,
    RobustnessPlan,
    axis_points,
    check_plan,
    config_text,
    left_out,
    margin_cells,
    plan_levels,
    robustness_cells,
    variants,
)

__all__ = [
    "AXES",
    "Axis",
    "RobustnessCell",
    "RobustnessPlan",
    "axis_points",
    "check_plan",
    "config_text",
    "left_out",
    "margin_cells",
    "plan_levels",
    "robustness_cells",
    "variants",
]
