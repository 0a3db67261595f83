"""What one step of the compiled closed loop carries to the next (METHODS.md 3.3): the
projections of the positions (the APF forms' calls start from them) and the lower bounds
of the wall distances (the robots that cannot be the closest to a wall are not searched).
Both change no figure (the loops' bit-for-bit agreement, tests/test_compiled_loop.py);
here each one's own invariant is asserted on the kernel's state between blocks.
"""

from __future__ import annotations

import numpy as np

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
    skipped = 0
    for block, _ in blocks(kern, 10, 30):
        n = kern.active
        pos = np.ascontiguousarray(st.p[st.idx[:n]])
        true = walls.boundary_distance(sc.tube, pos, project(sc.tube, pos))
        low = x.wall_low[st.idx[:n]]
        assert np.all(low <= true + 1e-9)
        skipped += int(np.count_nonzero(low < true - 1e-6))
        # the last step's smallest distance: the all-rows search's, bit for bit
        assert block.bound[-1] == np.min(true)
    assert skipped > 300  # robots were left out of the search, step after step
