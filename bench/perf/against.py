"""``tubebench perf-check --against REV`` (METHODS.md 7): the working tree against a revision,
measured on this machine in one job, :func:`run_against`.

The committed baseline holds for the machine it was made on. Against a revision, both
sides are measured here, the way asv compares commits (``asv continuous
--interleave-rounds``): REV is checked out into a temporary git worktree, and each
side is measured by its own code in fresh processes (``python -m bench perf-check
--write-baseline FILE --repeats R`` with that tree first on ``sys.path``), in
interleaved rounds A B B A (A: the revision, B: the working tree), so that a drift
in machine load falls on both alike. Each process normalizes by its own
calibration (``bench.perf.calibration``); a side's figure for a metric is the median
of its rounds' figures, its safety figures those of its first round (they are
deterministic). The comparison is the baseline's (``bench.perf.compare.compare``)
with the revision as the baseline: on one machine the environments agree, so the
safety figures must agree exactly.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from bench.environment import REPO_ROOT
from bench.errors import UsageError
from bench.perf.baseline import load_baseline, write_measurement
from bench.perf.compare import compare
from bench.perf.table import format_report

ROUNDS = {True: 2, False: 4}  # rounds per side: --quick, full
BASE, HEAD = "base", "head"

# (side, tree, repeats, overrides, file) -> None: one measurement of one side into file
Measure = Callable[[str, Path, int, Mapping[str, str], Path], None]


def _git(*args: str, cwd: Path = REPO_ROOT) -> str:
    try:
        proc = subprocess.run(
            ["git", "-C", str(cwd), *args], capture_output=True, text=True, timeout=120
        )
    except (OSError, subprocess.SubprocessError) as exc:
        raise UsageError(f"--against needs git: {exc}") from None
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["failed"])[-1]
        raise UsageError(f"--against: git {' '.join(args)}: {last}")
    return proc.stdout.strip()


def resolve(rev: str, root: Path = REPO_ROOT) -> str:
    """The commit ``rev`` names in the repository at ``root``; UsageError if none."""
    if not rev or rev.startswith("-"):
        raise UsageError(f"--against {rev!r}: not a revision")
    try:
        return _git("rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}", cwd=root)
    except UsageError:
        raise UsageError(
            f"--against {rev}: not a commit of the repository at {root} (a shallow clone "
            "may lack it: fetch it, e.g. git fetch --depth=1 origin REV)"
        ) from None


@contextmanager
def worktree(commit: str, root: Path = REPO_ROOT) -> Iterator[Path]:
    """A temporary detached git worktree of ``commit``, removed afterwards: also on
    Ctrl-C and SIGTERM (``bench.cli`` raises it as an interrupt), which are held off while
    it is removed, so that a second one does not leave it half-removed."""
    parent = Path(tempfile.mkdtemp(prefix="tubebench-against-"))
    tree = parent / "tree"
    try:
        _git("worktree", "add", "--detach", "--quiet", str(tree), commit, cwd=root)
        yield tree
    finally:
        held = {signal.SIGINT, signal.SIGTERM}
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, held)
        try:
            subprocess.run(
                ["git", "-C", str(root), "worktree", "remove", "--force", str(tree)],
                capture_output=True,
                timeout=120,
            )
            shutil.rmtree(parent, ignore_errors=True)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def measure_in(
    side: str, tree: Path, repeats: int, overrides: Mapping[str, str], out: Path
) -> None:
    """One measurement by the code of ``tree``, in a fresh process, into ``out``."""
    cmd = [sys.executable, "-m", "bench", "perf-check", "--write-baseline", str(out)]
    cmd += ["--repeats", str(repeats)]
    for name, target in overrides.items():
        cmd += ["--controller-override", f"{name}={target}"]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
        raise UsageError(f"perf-check --against: measuring the {side} ({tree}) failed: {last}")


def order(rounds: int) -> list[str]:
    """The sides in measuring order: A B B A A B B A ... (``rounds`` of each)."""
    pairs = [(BASE, HEAD) if i % 2 == 0 else (HEAD, BASE) for i in range(rounds)]
    return [side for pair in pairs for side in pair]


def combine(parts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One side's measurement from its rounds: per timing metric the median of the rounds'
    figures (spread: the rounds' extremes), the first round for everything else."""
    out = dict(parts[0])
    names = set.intersection(*(set(p["timing"]) for p in parts))
    out["timing"] = {n: statistics.median(p["timing"][n] for p in parts) for n in sorted(names)}
    out["spread"] = {}
    for n in sorted(names):
        lows = [p.get("spread", {}).get(n, {}).get("min", p["timing"][n]) for p in parts]
        highs = [p.get("spread", {}).get(n, {}).get("max", p["timing"][n]) for p in parts]
        lo, hi = min(lows), max(highs)
        out["spread"][n] = {
            "min": lo,
            "median": out["timing"][n],
            "max": hi,
            "max_over_min": hi / lo if lo > 0 else math.inf,
            "repeats": sum(int(p.get("spread", {}).get(n, {}).get("repeats", 1)) for p in parts),
        }
    out["rounds"] = len(parts)
    return out


def run_against(
    rev: str,
    *,
    repeats: int,
    quick: bool,
    factor: float,
    overrides: Mapping[str, str] | None = None,
    save: Path | None = None,
    out: IO[str] | None = None,
    log: Callable[[str], None] | None = None,
    measure: Measure = measure_in,
    root: Path = REPO_ROOT,
) -> int:
    """Compare the working tree at ``root`` with revision ``rev``; the exit code (0 pass,
    1 slower or changed). repeats: timing repeats of each side in total, split over its
    rounds (``ROUNDS``). save: also write the working tree's combined measurement."""
    out = out or sys.stdout
    log = log or (lambda _: None)
    commit = resolve(rev, root)
    rounds = ROUNDS[bool(quick)]
    per_round = max(1, math.ceil(repeats / rounds))
    parts: dict[str, list[dict[str, Any]]] = {BASE: [], HEAD: []}
    with worktree(commit, root) as base_tree, tempfile.TemporaryDirectory() as tmp:
        trees = {BASE: base_tree, HEAD: root}
        for i, side in enumerate(order(rounds)):
            name = f"{rev} ({commit[:10]})" if side == BASE else "the working tree"
            log(f"round {i // 2 + 1}/{rounds}: measuring {name}")
            path = Path(tmp) / f"{side}-{i}.json"
            measure(side, trees[side], per_round, dict(overrides or {}), path)
            parts[side].append(load_baseline(path))
    base, head = combine(parts[BASE]), combine(parts[HEAD])
    if save is not None:
        write_measurement(save, head)
    cmp = compare(base, head, factor)
    out.write(format_report(cmp, f"{rev} ({commit[:10]}), measured in this job"))
    return 0 if cmp.passed else 1
