"""The committed baseline, measured on this machine when it came from another (METHODS.md 7).

The calibration workloads divide out a machine that is uniformly faster or slower, not
another CPU's profile: on a 2-core AMD EPYC one metric ran 1.6x the Intel baseline while
the calibration ran 1.45x. So the committed file is compared with only on the machine
kind that made it: same CPU model, core count and comparable software key
(:func:`machine_key`). Elsewhere the check measures the *commit that wrote the baseline
file* here, in a temporary git worktree, by that commit's own code in a fresh process
(the same measurement as ``--against``, :func:`bench.perf.against.measure_in`), and
compares the working tree with that. The figures are cached per (commit, machine key):
the next check on the same kind of machine measures only the working tree.

A machine kind can have a baseline file of its own beside the main one,
``<stem>-<kind>.json`` (``results/baseline/perf-amd-epyc.json`` beside ``perf.json``):
:func:`machine_file` picks the first file, the main one first, whose machine key is this
machine's, so each CI machine kind that has its file is compared with it directly.

Modes (``perf-check --baseline-mode``): ``auto`` (the rules above), ``file`` (always the
given file, whatever the machine), ``commit`` (always measure the commit here).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench import environment
from bench.errors import UsageError
from bench.perf import against
from bench.perf.baseline import MODES, BaselineError, load_baseline, write_measurement

CACHE_ENV = "TUBEBENCH_PERF_CACHE"  # folder of the cached figures; default ~/.cache/tubebench/perf

Log = Callable[[str], None]


@dataclass(frozen=True)
class Resolved:
    """The baseline to compare with: its figures, how they were obtained, a one-line source."""

    baseline: dict[str, Any]
    mode: str  # "file" | "commit"
    source: str


# environment.cpu_detail's fields that tell two CPUs of one name apart (the clock is left
# out: a virtual machine may report another figure for the same part)
CPU_KIND = ("family", "model", "threads_per_core")


def cpu_kind(fp: Mapping[str, Any]) -> str | None:
    """'26/2/1': the CPU's family, model number and threads per core, None where the
    fingerprint has not all of them (a file written before they were recorded)."""
    detail = fp.get("cpu_detail") or {}
    if not all(k in detail for k in CPU_KIND):
        return None
    return "/".join(str(detail[k]) for k in CPU_KIND)


def machine_key(fp: Mapping[str, Any]) -> dict[str, str]:
    """What must agree for a baseline's normalized figures to hold: CPU model (and its
    :func:`cpu_kind` where recorded) and core count, and the comparable software key (OS
    and libc, Python, numpy, scipy, solvers)."""
    key = {
        "cpu": str(fp.get("cpu", environment.UNKNOWN)),
        "cores": str(fp.get("cores", environment.UNKNOWN)),
        **environment.comparable_key(dict(fp)),
    }
    kind = cpu_kind(fp)
    if kind is not None:
        key["cpu_kind"] = kind
    return key


def machine_differences(base_fp: Mapping[str, Any], now_fp: Mapping[str, Any]) -> dict[str, Any]:
    """The fields of the two machine keys that differ: {field: (baseline, now)}
    (``environment.key_differences``: a solver the baseline lacked does not count, nor the
    CPU kind of a baseline that did not record it: its CPU is known by name only)."""
    return environment.key_differences(machine_key(base_fp), machine_key(now_fp))


def machine_files(path: Path) -> list[Path]:
    """The baseline ``path`` and its machine kinds' files beside it (``<stem>-*.json``)."""
    return [path, *sorted(path.parent.glob(f"{path.stem}-*.json"))]


def machine_file(path: Path, now_fp: Mapping[str, Any]) -> Path:
    """The file of :func:`machine_files` made on this machine's kind (no field of the
    machine key differs), else ``path`` itself; an unreadable sibling is skipped. A file
    that records the CPU kind comes before one that knows the CPU by name only, so two
    CPU generations of one name (``AMD EPYC``) each find their own file; among equals the
    main file first."""
    by_name: Path | None = None
    for candidate in machine_files(path):
        try:
            env = load_baseline(candidate).get("environment", {})
        except BaselineError:
            continue
        if machine_differences(env, now_fp):
            continue
        if cpu_kind(env) is not None or cpu_kind(now_fp) is None:
            return candidate
        by_name = by_name or candidate
    return by_name or path


def _git(root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["git", "-C", str(root), "--no-optional-locks", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def baseline_commit(path: Path, root: Path = environment.REPO_ROOT) -> tuple[str | None, str]:
    """The commit that last wrote the baseline file ``path``, or None and why not.

    None when git is missing, ``path`` lies outside the repository at ``root``, was never
    committed, or differs from its committed version (then no commit holds the code it
    was measured with).
    """
    try:
        rel = path.resolve().relative_to(root.resolve())
    except ValueError:
        return None, f"{path} is not in the repository at {root}"
    try:
        log = _git(root, "log", "-1", "--format=%H", "--", str(rel))
        if log.returncode != 0 or not log.stdout.strip():
            return None, f"{rel} has no commit in the repository at {root}"
        dirty = _git(root, "diff", "--quiet", "HEAD", "--", str(rel))
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f"git is not available ({exc})"
    if dirty.returncode != 0:
        return None, f"{rel} differs from its committed version"
    return log.stdout.strip(), ""


def cache_dir() -> Path:
    """``$TUBEBENCH_PERF_CACHE``, else ``$XDG_CACHE_HOME/tubebench/perf`` (~/.cache)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "tubebench" / "perf"


def cache_file(commit: str, now_fp: Mapping[str, Any]) -> Path:
    """Where the figures of ``commit`` measured on this kind of machine are kept."""
    key = json.dumps(machine_key(now_fp), sort_keys=True).encode()
    return cache_dir() / f"{commit[:12]}-{hashlib.sha256(key).hexdigest()[:12]}.json"


def _cached(path: Path, repeats: int) -> dict[str, Any] | None:
    """The cached figures at ``path`` when readable and measured with >= ``repeats``."""
    try:
        data = load_baseline(path)
    except BaselineError:
        return None
    return data if int(data.get("plan", {}).get("repeats", 0)) >= repeats else None


def measure_commit(
    commit: str,
    repeats: int,
    now_fp: Mapping[str, Any],
    *,
    root: Path = environment.REPO_ROOT,
    measure: against.Measure = against.measure_in,
    log: Log = lambda _: None,
) -> tuple[dict[str, Any], bool]:
    """The figures of ``commit`` on this machine and whether they came from the cache.

    Measured by the commit's own code in a temporary worktree (no controller overrides:
    it stands for the unchanged code), then cached (:func:`cache_file`); an unwritable
    cache folder only costs the next check a new measurement.
    """
    path = cache_file(commit, now_fp)
    hit = _cached(path, repeats)
    if hit is not None:
        return hit, True
    log(f"measuring the baseline's commit {commit[:10]} on this machine ({repeats} repeats)")
    with against.worktree(commit, root) as tree, tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "baseline.json"
        measure(against.BASE, tree, repeats, {}, out)
        data = load_baseline(out)
    try:
        write_measurement(path, data)
    except OSError as exc:
        log(f"could not cache the figures in {path}: {exc}")
    return data, False


def resolve(
    path: Path,
    base: dict[str, Any],
    repeats: int,
    now_fp: Mapping[str, Any],
    *,
    mode: str = "auto",
    root: Path = environment.REPO_ROOT,
    measure: against.Measure = against.measure_in,
    log: Log = lambda _: None,
) -> Resolved:
    """The baseline to compare the working tree with (module docstring: the modes)."""
    if mode not in MODES:
        raise UsageError(f"--baseline-mode {mode!r}: expected one of {', '.join(MODES)}")
    diffs = machine_differences(base.get("environment", {}), now_fp)
    if mode == "file" or (mode == "auto" and not diffs):
        same = "this machine's kind" if not diffs else "another machine (--baseline-mode file)"
        return Resolved(base, "file", f"{path} (made on {same})")
    commit, why = baseline_commit(path, root)
    changed = ", ".join(f"{k} {a!r} -> {b!r}" for k, (a, b) in diffs.items()) or "none"
    if commit is None:
        if mode == "commit":
            raise UsageError(f"--baseline-mode commit: cannot measure the baseline: {why}")
        return Resolved(
            base,
            "file",
            f"{path}, made on another machine ({changed}); its commit cannot be measured "
            f"here ({why}), so the figures are compared across machines",
        )
    data, from_cache = measure_commit(commit, repeats, now_fp, root=root, measure=measure, log=log)
    how = f"cached in {cache_file(commit, now_fp)}" if from_cache else "measured in this job"
    return Resolved(
        data,
        "commit",
        f"commit {commit[:10]} (the one that wrote {path}) {how} on this machine; the file "
        f"was made on another ({changed})",
    )
