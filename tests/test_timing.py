"""The timing protocol (bench.timing: protocol, states, samples, summary) and its cells
(bench.timing.cells): summaries, replay, recorded states, cells.

No assertion here depends on how fast anything runs: fake controllers report known
CallInfo splits, and the only clocks compared are orders of magnitude apart.
"""

from __future__ import annotations

import math
import subprocess
import sys
import weakref
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pandas as pd
import pytest
from doubles import Timed, TimedDistributed, busy

import controllers
from bench.tables import schema, table_file
from bench.tables.schema import TIMING, normalize
from bench.timing import cells as timing_cells
from bench.timing import protocol
from bench.timing.samples import Samples
from bench.timing.states import State, load_states, record_states, save_states
from bench.timing.summary import SUMMARY_KEYS, summarize_pass
from controllers import CENTRALIZED, DISTRIBUTED


@pytest.fixture
def fake(register_double):
    """Factory: a registered ``Timed`` double built by name with its parameters."""
    name = register_double(Timed)
    return lambda **kw: controllers.create(name, tube=None, r_s=0.4, r_a=0.8, **kw)


def _states(n: int, m: int) -> list[State]:
    """n states of m robots, robot i at (x_k, 10 i): no neighbours; x_k = k identifies state k."""
    return [
        State(
            positions=np.column_stack([np.full(m, float(k)), 10.0 * np.arange(m)]),
            v_max=np.ones(m),
            step=10 * k,
            time_s=0.1 * k,
        )
        for k in range(n)
    ]


# -- summarize_pass -----------------------------------------------------------------


def _central_samples(totals_ns: list[int], robots: list[int]) -> Samples:
    n = len(totals_ns)
    return Samples(
        mode=CENTRALIZED,
        per="step",
        total_ns=totals_ns,
        geometry_ns=[t // 10 for t in totals_ns],
        build_ns=[t // 5 for t in totals_ns],
        solve_ns=[t // 2 for t in totals_ns],
        iterations=list(range(n)),
        setup=[True] + [False] * (n - 1),
        infeasible=[0, 1] + [0] * (n - 2),
        failed=[0, 0, 1] + [0] * (n - 3),
        robots=robots,
        step=list(range(n)),
        sense_ns=[500] * n,
        state_robots=robots,
    )


def test_summarize_step_unit_percentiles_and_split():
    totals = [1000 * (k + 1) for k in range(20)]  # 1 .. 20 us
    s = _central_samples(totals, [10] * 20)
    out = summarize_pass(s, "step")
    x = np.asarray(totals, dtype=float)
    assert out["calls"] == 20
    assert out["median_us"] == pytest.approx(np.median(x) / 1e3)
    assert out["mean_us"] == pytest.approx(x.mean() / 1e3)
    assert out["p5_us"] == pytest.approx(np.percentile(x, 5) / 1e3)
    assert out["p95_us"] == pytest.approx(np.percentile(x, 95) / 1e3)
    assert out["max_us"] == pytest.approx(20.0)
    assert out["geometry_median_us"] == pytest.approx(np.median(x // 10) / 1e3)
    assert out["solve_median_us"] == pytest.approx(np.median(x // 2) / 1e3)
    overhead = x - x // 10 - x // 5 - x // 2
    assert out["overhead_median_us"] == pytest.approx(np.median(overhead) / 1e3)
    assert out["sense_median_us"] == pytest.approx(0.5)
    assert out["iterations_median"] == pytest.approx(9.5)
    assert out["setups"] == 1 and out["infeasible"] == 1 and out["failed"] == 1
    assert set(out) == set(SUMMARY_KEYS)


def test_summarize_robot_unit_divides_centralized_calls_by_their_m():
    s = _central_samples([4000, 9000, 30000], [4, 3, 10])
    out = summarize_pass(s, "robot")
    per_robot = np.array([1000.0, 3000.0, 3000.0])
    assert out["calls"] == 3
    assert out["median_us"] == pytest.approx(np.median(per_robot) / 1e3)
    assert out["max_us"] == pytest.approx(3.0)
    assert out["sense_median_us"] == pytest.approx(np.median([500 / 4, 500 / 3, 500 / 10]) / 1e3)


def _distributed_samples() -> Samples:
    # step 0: robots with 1, 5, 2 us; step 1: 7, 3 us
    totals = [1000, 5000, 2000, 7000, 3000]
    return Samples(
        mode=DISTRIBUTED,
        per="robot",
        total_ns=totals,
        geometry_ns=[100, 400, 200, 700, 300],
        build_ns=[100, 500, 200, 600, 300],
        solve_ns=[100, 600, 200, 500, 300],
        iterations=[1, 2, 3, 4, 5],
        setup=[False] * 5,
        infeasible=[0, 0, 1, 0, 0],
        failed=[0, 0, 0, 0, 0],
        robots=[3, 3, 3, 2, 2],
        step=[0, 0, 0, 1, 1],
        sense_ns=[3000, 4000],
        state_robots=[3, 2],
    )


def test_summarize_distributed_step_is_max_over_robots_with_its_split():
    s = _distributed_samples()
    step = summarize_pass(s, "step")
    assert step["calls"] == 2
    assert step["median_us"] == pytest.approx(6.0)  # max 5 and 7 us
    assert step["max_us"] == pytest.approx(7.0)
    assert step["geometry_median_us"] == pytest.approx((0.4 + 0.7) / 2)
    # overhead of the slowest robots: 5000 - 1500 = 3500, 7000 - 1800 = 5200
    assert step["overhead_median_us"] == pytest.approx((3.5 + 5.2) / 2)
    assert step["sense_median_us"] == pytest.approx(3.5)
    np.testing.assert_array_equal(s.step_total_ns, [5000, 7000])
    robot = summarize_pass(s, "robot")
    assert robot["calls"] == 5
    assert robot["median_us"] == pytest.approx(3.0)
    assert robot["sense_median_us"] == pytest.approx(np.median([1000, 2000]) / 1e3)
    assert robot["infeasible"] == step["infeasible"] == 1


def test_summarize_empty_and_bad_unit():
    empty = Samples(mode=CENTRALIZED, per="step", view="closed_loop", budget_hit=True)
    out = summarize_pass(empty, "robot")
    assert out["calls"] == 0 and math.isnan(out["median_us"]) and math.isnan(out["max_us"])
    with pytest.raises(ValueError, match="unit"):
        summarize_pass(empty, "second")


# -- time_replay --------------------------------------------------------------------


def test_replay_centralized_reads_callinfo_and_excludes_warmup(fake):
    ctrl = fake()
    states = _states(5, 4)
    s = protocol.time_replay(ctrl, states, CENTRALIZED, warmup=2)
    assert s.per == "step" and s.mode == CENTRALIZED and s.view == "replay"
    assert s.calls == 5 and not s.budget_hit
    np.testing.assert_array_equal(s.geometry_ns, [400] * 5)
    np.testing.assert_array_equal(s.solve_ns, [1200] * 5)
    np.testing.assert_array_equal(s.robots, [4] * 5)
    np.testing.assert_array_equal(s.step, range(5))
    assert ctrl.total_calls == 2 + 5  # warm-up calls ran but are not samples
    assert ctrl.resets >= 2  # before the warm-up and before the timed pass
    assert s.setup.tolist() == [True, False, False, False, False]  # reset after warm-up
    assert [x for _, _, x in ctrl.log] == [0.0, 1.0, 2.0, 3.0, 4.0]  # in recorded order
    assert (s.total_ns > 0).all()


def test_replay_distributed_per_robot_calls_and_max_per_step(fake):
    ctrl = fake(slow_robot=2, slow_s=0.003)
    states = _states(3, 4)
    s = protocol.time_replay(ctrl, states, DISTRIBUTED, warmup=1)
    assert s.per == "robot" and s.calls == 3 * 4
    np.testing.assert_array_equal(s.step, np.repeat(np.arange(3), 4))
    np.testing.assert_array_equal(s.geometry_ns, [100] * 12)
    per_step = s.total_ns.reshape(3, 4)
    np.testing.assert_array_equal(s.step_total_ns, per_step.max(axis=1))
    assert (per_step[:, 2] >= 3_000_000).all()  # robot 2 busy-waits 3 ms
    assert summarize_pass(s, "step")["calls"] == 3
    assert summarize_pass(s, "robot")["calls"] == 12
    assert s.setup.sum() == 1


def test_robot_sample_is_a_seeded_draw_of_distinct_robots():
    assert protocol.sampled_robots(200, 200, 0) is None  # a swarm no larger: every robot
    assert protocol.sampled_robots(5000, None, 0) is None
    a = protocol.sampled_robots(5000, 200, 3)
    assert a is not None and len(a) == 200 and len(set(a.tolist())) == 200
    assert (np.diff(a) > 0).all() and a[0] >= 0 and a[-1] < 5000  # index order
    np.testing.assert_array_equal(a, protocol.sampled_robots(5000, 200, 3))  # reproducible
    assert not np.array_equal(a, protocol.sampled_robots(5000, 200, 4))  # a new draw a state
    # over many states every robot is about equally likely (no part of the swarm left out)
    hits = np.bincount(
        np.concatenate([protocol.sampled_robots(1000, 100, k) for k in range(400)]),
        minlength=1000,
    )
    assert hits.min() > 0 and abs(hits.mean() - 40.0) < 1e-9 and hits.std() < 12.0


def test_replay_distributed_times_the_sampled_robots_only(fake):
    ctrl = fake()
    seen: list[tuple[float, int]] = []
    inner = ctrl._velocity_one

    def spy(position: Any, v_max: float, neighbour_positions: Any) -> Any:
        seen.append((float(position[0]), int(round(position[1] / 10.0))))
        return inner(position, v_max, neighbour_positions)

    ctrl._velocity_one = spy
    states = _states(4, 50)
    s = protocol.time_replay(ctrl, states, DISTRIBUTED, warmup=1, robot_sample=7)
    assert s.calls == 4 * 7
    np.testing.assert_array_equal(s.robots, [50] * 28)  # the swarm's M, not the sample's
    timed = seen[7:]  # after the warm-up state's sampled calls
    for k in range(4):
        got = [i for x, i in timed if x == float(k)]
        assert got == protocol.sampled_robots(50, 7, k).tolist()
    assert [i for x, i in seen[:7]] == protocol.sampled_robots(50, 7, 0).tolist()
    full = protocol.time_replay(ctrl, states, DISTRIBUTED, warmup=0, robot_sample=50)
    assert full.calls == 4 * 50  # a sample as large as the swarm: every robot


def test_a_cell_records_its_robot_sample_where_it_applies():
    apf = timing_cells.TimingCell(controller="apf", robots=300, states=3, robot_sample=200)
    assert apf.settings()["robot_sample"] == 200
    assert "robot_sample" not in timing_cells.TimingCell(robots=200, states=3).settings()
    central = timing_cells.TimingCell(controller="cbf-central", robots=300, states=3)
    assert "robot_sample" not in central.settings()  # no distributed call to sample
    every = timing_cells.TimingCell(controller="apf", robots=300, states=3, robot_sample=None)
    assert "robot_sample" not in every.settings()


def test_the_closed_loop_stops_at_the_first_step_past_its_budget(tiny, register_double):
    """Each call waits 0.03 s, so the wall time passes 0.05 s during step 2 whatever the
    machine's load: the run stops there (warm-up 1, then one timed step), not at 1 s."""
    sc = tiny()
    name = register_double(Timed)
    ctrl = controllers.create(name, tube=sc.tube, r_s=0.2, r_a=0.4, delay_s=0.03)
    cl = protocol.time_closed_loop(sc, ctrl, horizon_s=1.0, budget_s=0.05, warmup=1)
    assert cl.budget_hit and cl.calls == 1
    assert cl.note == "budget 0.05 s hit after 2 of 100 steps"
    free = protocol.time_closed_loop(sc, ctrl, horizon_s=0.05, budget_s=None, warmup=1)
    assert not free.budget_hit and free.calls == 4  # steps 2-5 of 5


def test_replay_times_sensing_apart(fake, monkeypatch):
    real = controllers.find_neighbours

    def slow_find(positions: Any, radius: float) -> Any:
        busy(0.04)
        return real(positions, radius)

    monkeypatch.setattr(controllers, "find_neighbours", slow_find)
    s = protocol.time_replay(fake(), _states(3, 3), CENTRALIZED, warmup=0)
    assert len(s.sense_ns) == 3 and (s.sense_ns >= 40_000_000).all()
    assert np.median(s.total_ns) < 20_000_000  # the call's clock excludes the search


def test_replay_budget_stops_early_and_marks(fake):
    ctrl = fake(delay_s=0.03)
    s = protocol.time_replay(ctrl, _states(10, 3), CENTRALIZED, warmup=0, budget_s=0.05)
    assert s.budget_hit and "budget" in s.note
    assert 1 <= s.calls < 10
    assert len(s.sense_ns) == s.calls


def test_replay_rejects_a_mode_the_controller_lacks(fake):
    class CentralOnly(Timed):
        modes = (CENTRALIZED,)

    with pytest.raises(ValueError, match="distributed"):
        protocol.time_replay(CentralOnly(None, 0.4, 0.8), _states(2, 2), DISTRIBUTED)


# -- record_states ------------------------------------------------------------------


def _fake_run(calls: int, m: int, arrive_at: dict[int, int]):
    """A runner.run double: robot j at (step, j); robot j arrives after step arrive_at[j].

    It offers each trajectory row to the sampler (as the runner does) and counts its runs.
    """
    dt = 0.01
    traj = np.zeros((calls + 1, m, 2))
    traj[:, :, 0] = np.arange(calls + 1)[:, None]
    traj[:, :, 1] = np.arange(m)[None, :]
    arrival = np.full(m, np.nan)
    for j, k in arrive_at.items():
        arrival[j] = k * dt
        traj[k + 1 :, j] = np.nan
    res = SimpleNamespace(
        trajectory=None,
        arrival_s=arrival,
        times_s=np.arange(calls + 1) * dt,
        call_ns=np.zeros(calls, dtype=np.int64),
    )

    def run(*args, sampler, **kw):
        run.runs += 1
        for k, row in enumerate(traj):
            if sampler.wants(k):
                sampler.keep(k, row.copy())
        return res

    run.runs = 0
    return run


@pytest.mark.parametrize("buffer_bytes", [32e6, 0.0])
def test_record_states_even_spacing_active_robots(monkeypatch, buffer_bytes):
    from bench.sim import runner

    # robot 0 is last commanded at call 29 (step 30), robot 1 at call 59: from call 60 on,
    # a single robot remains, so the states are spread over calls 0..59
    fake_run = _fake_run(100, 3, {0: 30, 1: 60})
    monkeypatch.setattr(runner, "run", fake_run)
    sc = SimpleNamespace(t_max=5.0, dt=0.01, v_max=np.array([1.0, 2.0, 3.0]))
    sc.controller = lambda name, **kw: name
    states = record_states(sc, k=5, buffer_bytes=buffer_bytes)
    # the plan (500 steps) missed: the buffer has every step, else a second run
    assert fake_run.runs == (1 if buffer_bytes else 2)
    steps = [st.step for st in states]
    assert steps == [0, 15, 30, 44, 59]  # round(linspace(0, 59, 5))
    assert [st.robots for st in states] == [3, 3, 2, 2, 2]
    np.testing.assert_array_equal(states[2].v_max, [2.0, 3.0])
    np.testing.assert_array_equal(states[2].positions[:, 1], [1.0, 2.0])
    np.testing.assert_array_equal(states[2].positions[:, 0], [30.0, 30.0])
    assert states[2].time_s == pytest.approx(0.30)
    assert record_states(sc, k=5)[1].positions.tolist() == states[1].positions.tolist()
    # more states asked than steps: all of them
    assert len(record_states(sc, k=500)) == 60


def test_record_states_runs_once_over_the_whole_horizon(monkeypatch):
    """A run over its whole horizon keeps only the K planned rows, in a single run."""
    from bench.sim import runner

    fake_run = _fake_run(100, 3, {0: 30})
    monkeypatch.setattr(runner, "run", fake_run)
    sc = SimpleNamespace(t_max=1.0, dt=0.01, v_max=np.array([1.0, 2.0, 3.0]))
    sc.controller = lambda name, **kw: name
    states = record_states(sc, k=5, buffer_bytes=0.0)
    assert fake_run.runs == 1
    assert [st.step for st in states] == [0, 25, 50, 74, 99]
    assert [st.robots for st in states] == [3, 3, 2, 2, 2]


def test_states_npz_round_trip(tmp_path):
    states = _states(3, 2) + [State(np.array([[1.5, 2.5]]), np.array([0.9]), step=99, time_s=0.99)]
    path = save_states(tmp_path / "s.npz", states, {"a": 1})
    back, meta = load_states(path)
    assert meta == {"a": 1} and len(back) == 4
    for a, b in zip(states, back, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.v_max, b.v_max)
        assert (a.step, a.time_s) == (b.step, b.time_s)
    assert not list(tmp_path.glob("*.tmp"))


# -- with the real scenarios and apf ----------------------------------------------------


def test_record_states_real_run_is_deterministic():
    from bench.sim import scenarios

    sc = scenarios.get("paper-sine")
    a = record_states(sc, k=6, horizon_s=1.0)
    b = record_states(sc, k=6, horizon_s=1.0)
    assert [s.step for s in a] == [0, 20, 40, 59, 79, 99]  # round(linspace(0, 99, 6))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.positions, y.positions)
    np.testing.assert_array_equal(a[0].positions, sc.positions)


def _states_from_trajectory(sc, k: int, horizon_s: float | None) -> list[State]:
    """record_states as it was before the runner sampled states: from the whole trajectory
    of the reference run (the reference the sampled states must equal bit for bit)."""
    from bench.sim import runner
    from bench.timing.states import _pick_even

    t_max = sc.t_max if horizon_s is None else min(sc.t_max, float(horizon_s))
    res = runner.run(sc, sc.controller("apf"), t_max=t_max, record_trajectory=True)
    dt = float(res.times_s[1] - res.times_s[0])
    calls = len(res.call_ns)
    arrived_step = np.where(
        np.isnan(res.arrival_s), np.inf, np.round(np.nan_to_num(res.arrival_s) / dt)
    )
    done_sorted = np.sort(arrived_step)
    counts = len(done_sorted) - np.searchsorted(done_sorted, np.arange(calls), side="right")
    candidates = np.flatnonzero(counts >= 2)
    if candidates.size == 0:
        candidates = np.arange(calls)
    chosen = candidates[_pick_even(len(candidates), k)]
    v_all = np.asarray(sc.v_max, dtype=float)
    return [
        State(
            positions=np.ascontiguousarray(res.trajectory[c][arrived_step > c], dtype=float),
            v_max=np.ascontiguousarray(v_all[arrived_step > c]),
            step=int(c),
            time_s=float(res.times_s[c]),
        )
        for c in chosen
    ]


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, options, horizon_s, buffers",
    [
        ("dense", {"robots": 30}, 1.5, (0.0,)),  # the whole horizon: the planned rows
        # ends early: with no buffer, run again; with one, from the buffer (one reference run);
        # tello-lab's swarm started 5.5 m further on (all arrived in about 6 s, not 18 s)
        ("tello-lab", {}, None, (0.0, 32e6)),
    ],
)
def test_record_states_equal_the_trajectory_s_bit_for_bit(name, options, horizon_s, buffers):
    from dataclasses import replace

    from bench.sim import scenarios
    from bench.sim.scenario import lattice

    sc = scenarios.get(name, **options)
    if name == "tello-lab":
        sc = replace(sc, positions=lattice(sc.tube, (6.0, 6.65), (-0.65, 0.0, 0.65))[0])
    want = _states_from_trajectory(sc, 7, horizon_s)
    for buffer_bytes in buffers:
        got = record_states(sc, k=7, horizon_s=horizon_s, buffer_bytes=buffer_bytes)
        assert [s.step for s in got] == [s.step for s in want], buffer_bytes
        for a, b in zip(got, want, strict=True):
            assert a.positions.tobytes() == b.positions.tobytes()
            assert a.v_max.tobytes() == b.v_max.tobytes()
            assert a.time_s == b.time_s
        if name == "tello-lab":  # the run ended before its horizon: not the planned steps
            assert got[-1].step < round(sc.t_max / sc.dt) - 1


def test_run_timing_cell_apf_rows_and_shared_states(tmp_path):
    cell = timing_cells.TimingCell(
        scenario="dense",
        controller="apf",
        robots=5,
        states=3,
        warmup=1,
        horizon_s=0.3,
        states_dir=str(tmp_path / "states"),
    )
    key = cell.key()
    assert key["robots"] == 5 and key["solver"] == "-" and key["density"] == 1.0
    rows = timing_cells.run_timing_cell(cell)
    df = normalize(pd.DataFrame(rows), TIMING)
    combos = set(zip(df["mode"], df["unit"], df["view"], strict=True))
    assert combos == {
        (mode, unit, view)
        for mode, view in (
            (CENTRALIZED, "replay"),
            (DISTRIBUTED, "replay"),
            (CENTRALIZED, "closed_loop"),
        )
        for unit in ("step", "robot")
    }
    replay = df[(df["view"] == "replay") & (df["unit"] == "step")]
    assert (replay["calls"] == 3).all()
    dist_robot = df[(df["mode"] == DISTRIBUTED) & (df["unit"] == "robot")]
    assert int(dist_robot["calls"].iloc[0]) == 15
    assert not df["budget_hit"].any()
    assert len(list((tmp_path / "states").glob("*.npz"))) == 1


def test_closed_loop_view_has_a_budget_of_its_own(tmp_path):
    """``closed_loop_budget_s`` shortens the closed-loop view alone (marked budget_hit),
    not the replay, and is a setting of the cell only when given (METHODS.md 5)."""
    from dataclasses import replace

    base = timing_cells.TimingCell(
        scenario="dense",
        controller="apf",
        robots=5,
        states=3,
        warmup=1,
        budget_s=30.0,
        horizon_s=2.0,
        states_dir=str(tmp_path / "states"),
    )
    short = replace(base, closed_loop_budget_s=1e-3)
    assert "closed_loop_budget_s" not in base.settings()
    assert short.settings()["closed_loop_budget_s"] == 1e-3 and short.key() == base.key()
    views = {}
    for cell in (base, short):
        df = normalize(pd.DataFrame(timing_cells.run_timing_cell(cell)), TIMING)
        steps = df[(df["unit"] == "step") & (df["mode"] == CENTRALIZED)]
        views[cell.closed_loop_budget_s] = steps.set_index("view")[["calls", "budget_hit"]]
    full, cut = views[None], views[1e-3]
    assert full.loc["replay", "calls"] == cut.loc["replay", "calls"] == 3
    assert not full["budget_hit"].any() and full.loc["closed_loop", "calls"] > 100
    assert cut.loc["closed_loop", "budget_hit"] and not cut.loc["replay", "budget_hit"]
    assert cut.loc["closed_loop", "calls"] < full.loc["closed_loop", "calls"]


def test_cell_key_state_family_repeat_and_raw_samples(tmp_path):
    from bench import claims
    from bench.timing.store import SampleStore, samples_file

    cell = timing_cells.TimingCell(
        controller="apf",
        robots=5,
        states=3,
        warmup=1,
        horizon_s=0.3,
        states_from="cbf-central",
        repeat=2,
        closed_loop=False,
        states_dir=str(tmp_path / "states"),
        samples_dir=str(tmp_path / "samples"),
    )
    key = cell.key()
    assert (key["states_from"], key["repeat"], key["pairs"]) == ("cbf-central", 2, "-")
    rows = normalize(pd.DataFrame(timing_cells.run_timing_cell(cell)), TIMING)
    assert set(rows["states_from"]) == {"cbf-central"} and set(rows["repeat"]) == {2}
    (states_file,) = (tmp_path / "states").glob("*.npz")
    assert "-cbf-central-" in states_file.name  # recorded from cbf-central's own run
    text = schema.key_strings(rows, TIMING.cell_key)[0]
    assert samples_file(tmp_path / "samples", text).exists()
    store = SampleStore(tmp_path / "samples")
    central = store.get(text, CENTRALIZED, "replay")
    assert central is not None and central.calls == 3 and (central.state_pairs >= 0).all()
    distributed = store.get(text, DISTRIBUTED, "replay")
    assert distributed is not None and distributed.calls == 15
    # the row's summary is the samples' summary
    row = rows[(rows["mode"] == DISTRIBUTED) & (rows["unit"] == "robot")].iloc[0]
    assert row["median_us"] == pytest.approx(np.median(distributed.total_ns) / 1e3)
    data = claims.TimingData(rows, store, draws=50)
    point = data.point(claims.APF_DISTRIBUTED, 5, "robot", states_from="cbf-central")
    assert point is not None and point.raw and point.states == 3
    assert point.draws is None  # 3 states, fewer than bootstrap.MIN_STATES: no interval


def test_closed_loop_of_a_distributed_controller_is_per_robot_like_the_replay(
    tiny, register_double
):
    sc = tiny()
    ctrl = controllers.create(register_double(TimedDistributed), tube=sc.tube, r_s=0.2, r_a=0.4)
    cl = protocol.time_closed_loop(sc, ctrl, horizon_s=0.05, warmup=1)
    assert cl.per == "robot" and not cl.split and cl.calls == 3 * 4
    step = summarize_pass(cl, "step")
    assert step["median_us"] == pytest.approx(3.0)  # the slowest of the 3 robots, not the sum
    assert math.isnan(step["geometry_median_us"]) and math.isnan(step["iterations_median"])
    assert step["infeasible"] == 4  # one per step, counted once
    assert summarize_pass(cl, "robot")["median_us"] == pytest.approx(2.0)


def test_samples_npz_round_trip(tmp_path):
    from bench.timing.store import load_cell_samples, save_cell_samples

    s = _central_samples([1000, 2000, 3000], [4, 4, 5])
    key = {c: 0 for c in TIMING.cell_key} | {"scenario": "dense", "controller": "apf"}
    path = save_cell_samples(tmp_path, key, [s])
    text, (back,) = load_cell_samples(path)
    assert text == schema.cell_key_strings([key], TIMING)[0]
    for name in ("total_ns", "geometry_ns", "robots", "step", "sense_ns", "state_pairs"):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))
    assert (back.mode, back.per, back.split) == (s.mode, s.per, True)


# -- the CLI ----------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parent.parent


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bench", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_timing_cli_help_reads_like_the_readme():
    proc = _cli("timing", "--help")
    assert proc.returncode == 0, proc.stderr
    for option in ("--robots", "--solver", "--cold", "--states", "--budget-s", "--dask"):
        assert option in proc.stdout
    assert "parallel jobs" in proc.stdout


def test_timing_cli_tiny_end_to_end(tmp_path):
    """The command and its resume, over a horizon of 2 s (``--t-max``: 200 steps of its
    reference and closed-loop runs, against the 1000 of dense's default, for K = 3)."""
    out = tmp_path / "run"
    options = "--scenario dense --robots 5,10 --controllers apf --states 3 --t-max 2"
    args = ("timing", *options.split(), "--out", str(out))
    proc = _cli(*args)
    assert proc.returncode == 0, proc.stderr
    df = table_file.read(out / "timing.csv", TIMING)
    assert sorted(set(df["robots"])) == [5, 10]
    assert len(df) == 2 * 3 * 2  # robots x (replay c, replay d, closed_loop c) x units
    replay_step = df[(df["view"] == "replay") & (df["unit"] == "step")]
    assert (replay_step["calls"] == 3).all()
    assert (df["median_us"] > 0).all() and not df["budget_hit"].any()
    assert (df["controller"] == "apf").all() and (df["solver"] == "-").all()
    assert (out / "environment.json").exists()
    assert len(list((out / "states").glob("*.npz"))) == 2
    again = _cli(*args)  # resume: nothing left to do, the file is unchanged
    assert again.returncode == 0, again.stderr
    pd.testing.assert_frame_equal(table_file.read(out / "timing.csv", TIMING), df)


def test_a_version_5_table_reads_as_one_pass_on_the_apf_states(tmp_path, synthetic_timing):
    """Schema version 5 had no pairs, states_from or repeat: one pass on the APF's states,
    cbf-central in its neighbour form (the only one there was; pairs "-" selects it)."""
    from bench import claims

    old = synthetic_timing(robots=(5, 10)).drop(columns=["pairs", "states_from", "repeat"])
    old["schema_version"] = 5
    old.to_csv(tmp_path / "timing.csv", index=False)
    df = table_file.read(tmp_path / "timing.csv", TIMING)
    assert set(df["states_from"]) == {"apf"} and set(df["repeat"]) == {0}
    assert set(df["pairs"]) == {"-"}
    assert list(claims.method_rows(df, claims.CBF_CENTRAL, "step")["robots"]) == [5, 10]


def test_apf_family_records_its_states_with_the_compiled_apf(tmp_path, monkeypatch):
    """METHODS.md 5: wherever the compiled APF runs the tube, the APF family's reference run
    is the compiled APF's; the cache names the impl, the cell's settings say so, and the
    states are the compiled run's (close to the python run's over a short horizon, not
    equal). Elsewhere (no compiled path, or a tube without tables) the python run's."""
    from bench.sim import scenarios
    from bench.timing import states as timing_states
    from tube import TubeError

    sc = scenarios.get("paper-sine")
    assert timing_states.recording_impl("apf", sc) == "compiled"
    assert timing_states.recording_impl("cbf-central", sc) is None  # not the APF family

    python = record_states(sc, k=4, horizon_s=1.0)
    compiled = record_states(sc, k=4, horizon_s=1.0, impl="compiled")
    assert [s.step for s in compiled] == [s.step for s in python]
    for a, b in zip(python, compiled, strict=True):
        np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-9)

    monkeypatch.setattr(timing_states, "_CACHE", {})
    got = timing_states.cached_states(sc, "paper-sine", 4, 1.0, "apf", str(tmp_path))
    (saved,) = tmp_path.glob("*.npz")
    assert load_states(saved)[1]["impl"] == "compiled"
    for a, b in zip(compiled, got, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
    cell = timing_cells.TimingCell(scenario="paper-sine", controller="apf", states=4)
    assert cell.settings()["states_impl"] == "compiled"

    def no_tables(self):
        raise TubeError("no table for this width profile")

    built: list[str] = []
    monkeypatch.setattr(type(sc), "controller", lambda self, name, **kw: built.append(name))
    assert timing_states.recording_impl("apf", sc) == "compiled"  # known for this scenario
    assert built == []  # ... without building the controller again
    monkeypatch.undo()

    monkeypatch.setattr(timing_states, "_COMPILED_APF_RUNS", weakref.WeakKeyDictionary())
    monkeypatch.setattr(type(sc.tube), "tables", no_tables)
    assert timing_states.recording_impl("apf", sc) is None
    assert "states_impl" not in timing_cells.TimingCell(scenario="paper-sine").settings()


def test_samples_are_written_in_the_narrowest_integer_type_and_read_back_exactly(tmp_path):
    """bench.timing.store: each integer column in the narrowest type that holds it (the
    committed reference's samples stay small), read back as int64, the same numbers."""
    from bench.timing.store import load_cell_samples, write_samples

    big = [5, 2**33, 7]  # a column beyond uint32 stays int64
    s = Samples(
        mode=CENTRALIZED,
        per="step",
        total_ns=big,
        geometry_ns=[1, 2, 3],
        build_ns=[0, 0, 70_000],
        solve_ns=[-1, 0, 1],
        iterations=[3, 4, 5],
        setup=[True, False, False],
        infeasible=[0, 0, 0],
        failed=[0, 0, 0],
        robots=[20, 20, 20],
        step=[0, 1, 2],
        sense_ns=[10, 11, 12],
        state_robots=[20, 20, 20],
        state_pairs=[30, 31, 32],
    )
    arrays = s.to_arrays("p0_")
    assert arrays["p0_total_ns"].dtype == np.int64
    assert arrays["p0_geometry_ns"].dtype == np.uint8
    assert arrays["p0_build_ns"].dtype == np.uint32
    assert arrays["p0_solve_ns"].dtype == np.int8
    path = write_samples(tmp_path, "key", [s])
    _, (back,) = load_cell_samples(path)
    for name in ("total_ns", "geometry_ns", "build_ns", "solve_ns", "sense_ns", "state_pairs"):
        got = getattr(back, name)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, getattr(s, name))
    assert back.overhead_ns.tolist() == s.overhead_ns.tolist()  # no wrap-around in int64
