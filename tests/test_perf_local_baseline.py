"""The baseline on another kind of machine (bench.perf.local_baseline): the commit that wrote
the baseline file is measured here and cached; the file itself is used only on the machine
kind that made it. The git repository, worktree and cache are real; the commit's
measurement is faked (a real one takes a minute) except in the end-to-end test, which
measures a tiny plan in-process and checks that a 3x slowdown fails in both modes."""

from __future__ import annotations

import copy
import io
import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from test_perf_check import TINY, slowed

import controllers
from bench import cli
from bench import files as bench_files
from bench.errors import UsageError
from bench.perf import check as perf_check
from bench.perf import local_baseline as lb

BASELINE = Path(__file__).resolve().parents[1] / "results" / "baseline" / "perf.json"
OTHER_CPU = "Another CPU 9000"


def git(root: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(root), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


@pytest.fixture(autouse=True)
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv(lb.CACHE_ENV, str(folder))
    return folder


def make_repo(root: Path, baseline: dict[str, Any]) -> tuple[Path, str]:
    """A repository whose one commit writes ``baseline`` as results/perf.json."""
    root.mkdir()
    git(root, "init", "-q")
    git(root, "config", "user.email", "t@example.org")
    git(root, "config", "user.name", "t")
    path = root / "results" / "perf.json"
    bench_files.write_json(path, baseline)
    git(root, "add", ".")
    git(root, "commit", "-qm", "baseline")
    return path, git(root, "rev-parse", "HEAD")


def committed() -> dict[str, Any]:
    return json.loads(BASELINE.read_text())


def fake_measure(figures: dict[str, Any]) -> tuple[Any, list[Path]]:
    """A measure function that writes ``figures``; and the list of trees it measured."""
    trees: list[Path] = []

    def measure(side: str, tree: Path, repeats: int, overrides: Any, out: Path) -> None:
        assert side == "base" and overrides == {}
        trees.append(tree)
        bench_files.write_json(
            out, {**figures, "plan": {**figures.get("plan", {}), "repeats": repeats}}
        )

    return measure, trees


# -- which machine ---------------------------------------------------------------------
def test_machine_key_takes_cpu_cores_and_the_comparable_key() -> None:
    fp = committed()["environment"]
    assert lb.machine_differences(fp, fp) == {}
    other = {**fp, "cpu": OTHER_CPU}
    assert lb.machine_differences(fp, other) == {"cpu": (fp["cpu"], OTHER_CPU)}
    assert set(lb.machine_differences(fp, {**fp, "cores": 8})) == {"cores"}
    newer = copy.deepcopy(fp)
    newer["packages"]["numpy"] = "9.9.9"
    assert set(lb.machine_differences(fp, newer)) == {"numpy"}
    # a solver the baseline's machine did not have (the Intel file predates highspy)
    older, with_it = copy.deepcopy(fp), copy.deepcopy(fp)
    older["packages"].pop("highspy", None)
    with_it["packages"]["highspy"] = "1.16.0"
    assert lb.machine_differences(older, with_it) == {}
    assert set(lb.machine_differences(with_it, older)) == {"highspy"}
    # the hostname, kernel release and timestamp are not part of it
    assert (
        lb.machine_differences(fp, {**fp, "hostname": "x", "release": "7", "timestamp": "t"}) == {}
    )


def test_the_commit_that_wrote_the_file(tmp_path: Path) -> None:
    path, commit = make_repo(tmp_path / "repo", committed())
    assert lb.baseline_commit(path, tmp_path / "repo") == (commit, "")
    (tmp_path / "repo" / "other.txt").write_text("x")  # a later commit of another file
    git(tmp_path / "repo", "add", ".")
    git(tmp_path / "repo", "commit", "-qm", "later")
    assert lb.baseline_commit(path, tmp_path / "repo")[0] == commit
    path.write_text(path.read_text() + "\n")
    found, why = lb.baseline_commit(path, tmp_path / "repo")
    assert found is None and "differs from its committed version" in why
    outside = tmp_path / "elsewhere.json"
    outside.write_text("{}")
    assert "is not in the repository" in lb.baseline_commit(outside, tmp_path / "repo")[1]
    untracked = tmp_path / "repo" / "new.json"
    untracked.write_text("{}")
    assert "has no commit" in lb.baseline_commit(untracked, tmp_path / "repo")[1]


# -- resolve ---------------------------------------------------------------------------
def test_same_machine_uses_the_file_and_measures_nothing(tmp_path: Path) -> None:
    base = committed()
    path, _ = make_repo(tmp_path / "repo", base)
    measure, trees = fake_measure(base)
    got = lb.resolve(path, base, 11, base["environment"], root=tmp_path / "repo", measure=measure)
    assert got.mode == "file" and got.baseline is base and trees == []
    assert "made on this machine's kind" in got.source


def test_a_machine_kind_s_own_file_beside_the_main_one_is_chosen(tmp_path: Path) -> None:
    """``<stem>-<kind>.json`` beside the baseline: the first file whose machine key is this
    machine's, the main file first; none: the main file (then its commit is measured);
    an unreadable sibling is skipped."""
    base = committed()
    here = {**base["environment"], "cpu": OTHER_CPU}
    main = tmp_path / "perf.json"
    bench_files.write_json(main, base)
    assert lb.machine_file(main, here) == main  # no file of this kind
    (tmp_path / "perf-broken.json").write_text("{")
    own = tmp_path / "perf-other.json"
    bench_files.write_json(own, {**base, "environment": here})
    assert lb.machine_files(main) == [main, tmp_path / "perf-broken.json", own]
    assert lb.machine_file(main, here) == own
    assert lb.machine_file(main, base["environment"]) == main  # the main file's own kind
    assert lb.machine_file(main, {**here, "cores": 64}) == main


def test_two_cpu_generations_of_one_name_each_find_their_own_file(tmp_path: Path) -> None:
    """A file that records the CPU kind (family, model, threads per core) is chosen before
    one that knows the CPU by name only; the name-only file stays the choice of every other
    kind of that name."""
    base = committed()
    legacy = {k: v for k, v in base["environment"].items() if k != "cpu_detail"}
    slow = {**legacy, "cpu_detail": {"family": 23, "model": 49, "threads_per_core": 2}}
    fast = {**legacy, "cpu_detail": {"family": 26, "model": 2, "threads_per_core": 1}}
    assert lb.cpu_kind(fast) == "26/2/1" and lb.cpu_kind(legacy) is None
    assert lb.machine_differences(legacy, fast) == {}  # the name-only file matches by name
    assert set(lb.machine_differences(slow, fast)) == {"cpu_kind"}
    assert set(lb.machine_differences(fast, legacy)) == {"cpu_kind"}
    main = tmp_path / "perf.json"
    bench_files.write_json(main, {**base, "environment": {**legacy, "cpu": OTHER_CPU}})
    by_name = tmp_path / "perf-amd.json"
    bench_files.write_json(by_name, {**base, "environment": legacy})
    assert lb.machine_file(main, fast) == by_name  # no file of its kind yet: by name
    own = tmp_path / "perf-amd-family26.json"  # sorts after by_name, and wins all the same
    bench_files.write_json(own, {**base, "environment": fast})
    assert lb.machine_file(main, fast) == own
    assert lb.machine_file(main, slow) == by_name
    assert lb.machine_file(main, legacy) == by_name


def test_another_machine_measures_the_commit_once_then_reads_the_cache(
    tmp_path: Path, cache: Path
) -> None:
    base = committed()
    root = tmp_path / "repo"
    path, commit = make_repo(root, base)
    here = {**base["environment"], "cpu": OTHER_CPU}
    measured = copy.deepcopy(base)
    measured["timing"] = {k: 2 * v for k, v in base["timing"].items()}
    measure, trees = fake_measure(measured)

    got = lb.resolve(path, base, 11, here, root=root, measure=measure)
    assert got.mode == "commit" and len(trees) == 1
    assert got.baseline["timing"] == measured["timing"]  # the figures measured here
    assert f"commit {commit[:10]}" in got.source and "measured in this job" in got.source
    assert "cpu" in got.source and OTHER_CPU in got.source
    assert git(root, "worktree", "list").count("\n") == 0  # the worktree is gone

    again = lb.resolve(path, base, 11, here, root=root, measure=measure)
    assert len(trees) == 1 and again.baseline["timing"] == measured["timing"]
    assert "cached in" in again.source and str(cache) in again.source
    # more repeats than the cached figures have: measured again
    lb.resolve(path, base, 25, here, root=root, measure=measure)
    assert len(trees) == 2
    # another machine kind: its own cache entry
    lb.resolve(path, base, 11, {**here, "cores": 64}, root=root, measure=measure)
    assert len(trees) == 3 and len(list(cache.iterdir())) == 2


def test_a_corrupt_cache_entry_is_measured_again(tmp_path: Path) -> None:
    base = committed()
    path, commit = make_repo(tmp_path / "repo", base)
    here = {**base["environment"], "cpu": OTHER_CPU}
    entry = lb.cache_file(commit, here)
    entry.parent.mkdir(parents=True)
    entry.write_text("{not json")
    measure, trees = fake_measure(base)
    assert (
        lb.resolve(path, base, 11, here, root=tmp_path / "repo", measure=measure).mode == "commit"
    )
    assert len(trees) == 1 and json.loads(entry.read_text())["timing"] == base["timing"]


def test_modes(tmp_path: Path) -> None:
    base = committed()
    root = tmp_path / "repo"
    path, _ = make_repo(root, base)
    here = {**base["environment"], "cpu": OTHER_CPU}
    measure, trees = fake_measure(base)
    forced = lb.resolve(path, base, 11, here, mode="file", root=root, measure=measure)
    assert forced.mode == "file" and "--baseline-mode file" in forced.source and trees == []
    same = lb.resolve(
        path, base, 11, base["environment"], mode="commit", root=root, measure=measure
    )
    assert same.mode == "commit" and len(trees) == 1
    with pytest.raises(UsageError, match="expected one of auto, file, commit"):
        lb.resolve(path, base, 11, here, mode="guess", root=root, measure=measure)


def test_an_uncommitted_baseline_on_another_machine(tmp_path: Path) -> None:
    base = committed()
    root = tmp_path / "repo"
    path, _ = make_repo(root, base)
    path.write_text(path.read_text() + "\n")
    here = {**base["environment"], "cpu": OTHER_CPU}
    measure, trees = fake_measure(base)
    got = lb.resolve(path, base, 11, here, root=root, measure=measure)
    assert got.mode == "file" and trees == []
    assert "compared across machines" in got.source and "differs from its committed" in got.source
    with pytest.raises(UsageError, match="cannot measure the baseline: .* differs"):
        lb.resolve(path, base, 11, here, mode="commit", root=root, measure=measure)


def test_cli_mode_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["perf-check", "--baseline-mode", "guess"])
    assert info.value.code == 2 and "invalid choice" in capsys.readouterr().err
    assert cli.main(["perf-check", "--against", "HEAD", "--baseline-mode", "file"]) == 2
    assert "not to --against" in capsys.readouterr().err
    assert (
        cli.main(["perf-check", "--write-baseline", "/tmp/x.json", "--baseline-mode", "file"]) == 2
    )
    assert "not to --write-baseline" in capsys.readouterr().err


# -- the check fails on a slowdown in both modes --------------------------------------------
@pytest.mark.slow
def test_an_injected_slowdown_fails_in_both_modes(tmp_path: Path) -> None:
    """The baseline file says another CPU made it; its commit's figures (here: the same code,
    measured in-process) are measured on this machine, and a 3x slowdown fails against them;
    with --baseline-mode file the same slowdown fails against the file."""
    figures = perf_check.measure(TINY)
    on_another = {**figures, "environment": {**figures["environment"], "cpu": OTHER_CPU}}
    root = tmp_path / "repo"
    path, commit = make_repo(root, on_another)
    measure, trees = fake_measure(figures)

    def check(mode: str, overrides: dict[str, str] | None = None) -> tuple[int, str]:
        out = io.StringIO()
        code = perf_check.run(
            TINY,
            path,
            factor=2.0,
            overrides=overrides,
            out=out,
            baseline_mode=mode,
            root=root,
            measure_commit=measure,
        )
        return code, out.getvalue()

    code, report = check("auto")
    assert code == 0, report
    assert report.startswith(f"baseline: commit {commit[:10]}") and len(trees) == 1
    controllers.register("slow-apf", slowed("apf"))
    try:
        for mode in ("auto", "file"):
            code, report = check(mode, {"apf": "slow-apf"})
            assert code == 1, report
            failed = {
                line.split()[2]
                for line in report.splitlines()
                if line.startswith("  timing metric")
            }
            assert failed == {"apf/centralized/dense-40/step", "apf/distributed/dense-40/robot"}
    finally:
        controllers.unregister("slow-apf")
    assert len(trees) == 1  # the second auto check read the cache
    assert report.startswith(f"baseline: {path} (made on another machine")
