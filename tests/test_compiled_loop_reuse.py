"""What one step of the compiled closed loop carries to the next (METHODS.md 3.3): the
projections of the positions (the APF forms' calls start from them) and the lower bounds
of the wall distances (the robots that cannot be the closest to a wall are not searched;
on a constant width their d_t bounds them, since there it is their distance).
Both change no figure (the loops' bit-for-bit agreement, tests/test_compiled_loop.py);
here each one's own invariant is asserted on the kernel's state between blocks.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.sim import scenarios
from controllers.compiled import closed_loop, loop, walls
from controllers.compiled.geometry import frames, project


def kernel(sc, name: str) -> closed_loop.LoopKernel:
    ctrl = sc.controller(name, impl="compiled")
    settings, state = closed_loop.fresh(ctrl, sc.positions, sc.v_max, sc.dt)
    settings = settings._replace(stall_limit=np.inf)  # no stall reference in a fresh state
    return closed_loop.LoopKernel(ctrl, settings, state)


def blocks(kern: closed_loop.LoopKernel, steps: int, count: int):
    """Run ``count`` blocks of ``steps`` steps; yield each block and its status."""
    for _ in range(count):
        block = kern.block(steps, np.zeros(steps, dtype=np.bool_))
        status = kern.run(block, kern.done + steps)
        while status == loop.SETTLE:  # the python settle is not needed by these invariants
            status = kern.finish(block)
            if status == loop.CONTINUE:
                status = kern.run(block, kern.done + steps - int(kern.state.ints[loop.ROWS]))
        yield block, status
        if status != loop.BLOCK_END:
            return


def test_the_frames_a_step_hands_over_are_its_positions_through_arrivals() -> None:
    sc = scenarios.get("paper-sine").perturbed(2)
    for name in ("apf", "apf-panel"):
        kern = kernel(sc, name)
        st, x = kern.state, kern.scratch
        arrivals, last = 0, kern.active
        for _ in blocks(kern, 1, 4000):  # the state after every step: what the next one takes
            n = kern.active
            arrivals += int(0 < n < last)
            last = n
            pos = np.ascontiguousarray(st.p[st.idx[:n]])
            want = np.empty((n, 16))
            frames(kern.F, kern.T, pos, want)
            np.testing.assert_array_equal(x.frames[:n], want)
            if arrivals == 4:
                break
        assert arrivals == 4, name  # steps whose removals compacted the rows


def test_wall_bounds_are_lower_bounds_and_the_smallest_is_exact() -> None:
    sc = scenarios.get("dense", robots=300).perturbed(4)
    kern = kernel(sc, "apf")
    st, x = kern.state, kern.scratch
    skipped = tight = 0
    for block, _ in blocks(kern, 10, 30):
        n = kern.active
        pos = np.ascontiguousarray(st.p[st.idx[:n]])
        true = walls.boundary_distance(sc.tube, pos, project(sc.tube, pos))
        low = x.wall_low[st.idx[:n]]
        assert np.all(low <= true + 1e-9)
        left_out = low < true - 1e-9  # took their bound, not a search
        skipped += int(np.count_nonzero(left_out))
        # a constant width: the bounds are d_t less WALL_BOUND_SLACK, so tight
        tight += int(np.count_nonzero(left_out & (low >= true - 2.0 * loop.WALL_BOUND_SLACK)))
        # the last step's smallest distance: the all-rows search's, bit for bit
        assert block.bound[-1] == np.min(true)
    assert skipped > 5000  # robots were left out of the search, step after step
    assert tight > 0.9 * skipped


@pytest.mark.parametrize("name", ["dense", "gazebo-waypoints", "paper-sine"])
def test_a_constant_widths_wall_distance_is_its_d_t(name: str) -> None:
    """The premise of ``loop.wall_bound``: where ``WallLayout`` says so (a constant width,
    its clean pieces), the wall distance is d_t to far below WALL_BOUND_SLACK, at points
    inside the tube over the whole range, its end extensions included; a varying width
    (paper-sine) has no such range."""
    sc = scenarios.get(name, **({"robots": 300} if name == "dense" else {}))
    t = sc.tube
    _, C = walls.wall_tables(t)
    if name == "paper-sine":
        assert C.dt_lo == np.inf and C.dt_hi == -np.inf
        return
    assert C.dt_lo < -1.0 and C.dt_hi > t.length + 1.0  # the extensions' clean pieces too
    rng = np.random.default_rng(8)
    s = rng.uniform(C.dt_lo, C.dt_hi, 20000)
    lo, hi, _, _ = t.width.bounds(np.clip(s, 0.0, t.length))  # held beyond the ends
    pts = t.point_at(s, lo + (hi - lo) * rng.uniform(0.0005, 0.9995, 20000))
    f = project(t, pts)
    inside = (f.d_t >= 0.0) & (f.s >= C.dt_lo) & (f.s < C.dt_hi)
    assert inside.mean() > 0.99
    dist = walls.boundary_distance(t, pts, f)
    np.testing.assert_allclose(dist[inside], f.d_t[inside], rtol=0, atol=1e-9)
