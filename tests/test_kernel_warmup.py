"""bench.job.kernel_warmup: the background compile's record, with stand-in commands."""

from __future__ import annotations

import sys

import pytest

from bench.job import kernel_warmup


def test_not_needed_starts_nothing() -> None:
    with kernel_warmup.kernels_in_background(False) as warm:
        pass
    assert warm.record() == {
        "outcome": "not needed",
        "seconds": 0.0,
        "waited_s": 0.0,
        "load_s": 0.0,
    }


def test_records_the_childs_seconds(monkeypatch: pytest.MonkeyPatch) -> None:
    script = "print('apf: 1.25 s (compile)'); print('cbf-distributed: 2.5 s (compile)')"
    monkeypatch.setattr(kernel_warmup, "COMMAND", (sys.executable, "-c", script))
    with kernel_warmup.kernels_in_background(True, load=False) as warm:
        pass
    assert warm.outcome == "ok" and warm.seconds == pytest.approx(3.75)
    assert warm.waited_s >= 0.0


def test_a_failure_is_recorded_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(
        kernel_warmup, "COMMAND", (sys.executable, "-c", "raise SystemExit('no numba')")
    )
    with kernel_warmup.kernels_in_background(True, load=False) as warm:
        pass
    assert warm.outcome == "failed: no numba"
