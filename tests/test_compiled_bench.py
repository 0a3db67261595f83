"""impl="compiled" in the harness: seeded closed loops, the in-kernel timing, the CLI.

Closed loops: the compiled run repeats bit for bit, and matches the python run's safety
figures within the chaos tolerance (a 1e-12 m change moves minimum distances by about
0.01 m; compiled and python velocities differ by ~1e-15 m/s). No assertion depends on
how fast anything runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench import cli
from bench.sim import runner, scenarios
from bench.tables import schema, table_file
from bench.timing import compiled as timing_compiled
from bench.timing import protocol

CHAOS_M = 0.02  # [m], minimum distances of compiled vs python closed loops
T_MAX = 8.0  # [s] of the 17 s tello-lab run: the robots meet and pass the narrow part
SAFETY_KEYS = ("arrived", "violation_steps", "infeasible", "recoveries", "brakes", "stalled")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["apf", "cbf-distributed"])
def test_closed_loop_compiled_matches_python_and_repeats(name: str) -> None:
    sc = scenarios.get("tello-lab").perturbed(1)
    py = runner.run(sc, sc.controller(name), t_max=T_MAX)
    runs = [runner.run(sc, sc.controller(name, impl="compiled"), t_max=T_MAX) for _ in range(2)]
    a, b = (  # NaN (no arrival yet) compares equal to NaN here
        {k: v if v == v else "nan" for k, v in r.metrics.items() if k not in runner.TIMING_KEYS}
        for r in runs
    )
    assert a == b and a["impl"] == "compiled"
    pd.testing.assert_frame_equal(runs[0].steps, runs[1].steps)
    for key in SAFETY_KEYS:
        assert a[key] == py.metrics[key], key
    for key in ("min_pair_distance_m", "min_boundary_distance_m"):
        assert abs(a[key] - py.metrics[key]) <= CHAOS_M, key


def test_in_kernel_timing_one_sample_per_robot() -> None:
    sc = scenarios.get("tello-lab")
    states = protocol.record_states(sc, k=3, horizon_s=1.0)
    for name in ("apf", "cbf-distributed"):
        ctrl = sc.controller(name, impl="compiled")
        assert timing_compiled.robot_timer(ctrl) is not None
        s = protocol.time_replay(ctrl, states, protocol.DISTRIBUTED, warmup=1)
        assert s.per == "robot" and s.calls == sum(st.robots for st in states)
        assert np.all(s.total_ns >= s.geometry_ns + s.build_ns) and np.all(s.geometry_ns > 0)
        assert (s.solve_ns > 0).all() == (name == "cbf-distributed")
        assert s.per_step().calls == len(states)
    assert timing_compiled.robot_timer(sc.controller("apf")) is None
    assert 0 < timing_compiled.clock_read_ns(1000) < 10_000


def test_in_kernel_timing_keeps_the_robot_sample() -> None:
    """A compiled pass with a robot sample keeps the calls of the sampled robots: each
    one's DAQP iterations are its own in the pass over every robot."""
    sc = scenarios.get("tello-lab")
    states = protocol.record_states(sc, k=3, horizon_s=1.0)
    ctrl = sc.controller("cbf-distributed", impl="compiled")
    every = protocol.time_replay(ctrl, states, protocol.DISTRIBUTED, warmup=0)
    part = protocol.time_replay(ctrl, states, protocol.DISTRIBUTED, warmup=0, robot_sample=4)
    assert part.calls == 4 * len(states)
    for k, st in enumerate(states):
        pick = protocol.sampled_robots(st.robots, 4, k)
        assert pick is not None
        mine, all_k = part.step == k, every.step == k
        np.testing.assert_array_equal(part.iterations[mine], every.iterations[all_k][pick])


def test_timing_cli_impl_column(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "t"
    argv = ["timing", "--scenario", "tello-lab", "--states", "2", "--warmup", "0"]
    argv += ["--no-closed-loop", "--out", str(out), "--no-progress"]
    argv += ["--t-max", "1"]  # the states of one simulated second: the cells are the point
    # (an impl a controller lacks is an error: tests/test_reliability.py, with a plug-in)
    both = ["--controllers", "apf,cbf-central", "--impl", "python,compiled"]
    assert cli.main([*argv, *both]) == 0
    df = table_file.read(out / "timing.csv", schema.TIMING)
    cells = set(zip(df["controller"], df["impl"], df["mode"], strict=True))
    assert cells == {
        ("apf", "python", "centralized"),
        ("apf", "python", "distributed"),
        ("apf", "compiled", "centralized"),
        ("apf", "compiled", "distributed"),
        ("cbf-central", "python", "centralized"),
        ("cbf-central", "compiled", "centralized"),  # the decomposed call (METHODS.md 4.3)
    }
    # a file written before the impl column existed migrates to impl = python (version 2
    # to 3; such a file is then refused as a whole, as every file before version 4)
    old = pd.read_csv(out / "timing.csv", dtype=str).drop(columns=["impl"])
    migrated = table_file.MIGRATIONS[2](old.assign(schema_version="2"), schema.TIMING)
    assert set(migrated["impl"]) == {"python"}
    old.assign(schema_version=2).to_csv(tmp_path / "old.csv", index=False)
    with pytest.raises(schema.SchemaError, match="schema version 2 was written before"):
        table_file.read(tmp_path / "old.csv", schema.TIMING)
