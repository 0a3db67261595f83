"""bench.report.apf_forms: the apf / apf-panel comparison table and its distributed timing."""

from __future__ import annotations

import math

import numpy as np

from bench.report import apf_forms
from bench.sim import runner


def row(controller, arrived=20, violations=0, **kw):
    base = {
        "scenario": "paper-sine",
        "controller": controller,
        "robots": 20,
        "arrived": arrived,
        "status": "arrived",
        "first_arrival_s": 12.345,
        "mean_arrival_s": 20.0,
        "last_arrival_s": 31.14,
        "min_pair_margin_m": 0.165,
        "min_boundary_margin_m": -0.011,
        "violation_steps": violations,
        "max_penetration_m": 0.011 if violations else 0.0,
        "chatter_mps2": 2.05,
        "call_median_us": 1061.6,
        "distributed_call_us": math.nan,
        "promise": arrived == 20 and violations == 0,
    }
    return {**base, **kw}


def test_table_rows_in_order_with_the_promise_column():
    text = apf_forms.table([row("apf"), row("apf-panel", arrived=19, violations=231)])
    lines = text.splitlines()
    assert len(lines) == 4 and "all arrive, no violation" in lines[0]
    assert lines[2].startswith("| paper-sine | apf ") and lines[2].rstrip(" |").endswith("yes")
    assert (
        "19/20" in lines[3] and "231 (0.011)" in lines[3] and lines[3].rstrip(" |").endswith("no")
    )
    assert "12.3 / 20 / 31.1" in lines[2] and "–" in lines[2]  # NaN timing prints a dash


def test_distributed_timing_replays_recorded_states(tiny):
    sc = tiny()
    ctrl = sc.controller("apf")
    res = runner.run(sc, ctrl, t_max=0.5, record_trajectory=True)
    us = apf_forms.distributed_call_us(ctrl, res.trajectory, sc.v_max, states=5)
    assert np.isfinite(us) and us > 0
    empty = np.full((3, 3, 2), np.nan)
    assert math.isnan(apf_forms.distributed_call_us(ctrl, empty, sc.v_max))
