"""``perf-check --against REV`` (bench.perf.against): a temporary worktree of REV, both trees
measured in interleaved rounds, compared as with a baseline. The measurements are faked
(a real one takes minutes); the git worktree and the comparison are real."""

from __future__ import annotations

import copy
import json
import subprocess
from pathlib import Path
from typing import Any

import pytest

from bench import cli, files
from bench.errors import UsageError
from bench.perf import against

BASELINE = Path(__file__).resolve().parents[1] / "results" / "baseline" / "perf.json"


def git(root: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(root), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


@pytest.fixture
def repo(tmp_path: Path) -> tuple[Path, str]:
    """A git repository with two commits; the first one's file says "old"."""
    root = tmp_path / "repo"
    root.mkdir()
    git(root, "init", "-q")
    git(root, "config", "user.email", "t@example.org")
    git(root, "config", "user.name", "t")
    (root / "version.txt").write_text("old\n")
    git(root, "add", ".")
    git(root, "commit", "-qm", "old")
    first = git(root, "rev-parse", "HEAD")
    (root / "version.txt").write_text("new\n")
    git(root, "commit", "-qam", "new")
    return root, first


def fake(slow: dict[str, float]) -> tuple[Any, list[tuple[str, str]]]:
    """A measure function writing the committed baseline, the working tree's timing metrics
    multiplied by ``slow``; and the log of (side, version.txt of its tree)."""
    seen: list[tuple[str, str]] = []
    base = json.loads(BASELINE.read_text())

    def measure(side: str, tree: Path, repeats: int, overrides: Any, out: Path) -> None:
        seen.append((side, (tree / "version.txt").read_text().strip()))
        m = copy.deepcopy(base)
        if side == against.HEAD:
            for name, factor in slow.items():
                m["timing"][name] *= factor
        files.write_json(out, m)

    return measure, seen


def test_rounds_alternate_and_the_worktree_is_removed(repo, capsys):
    root, first = repo
    measure, seen = fake({})
    code = against.run_against(
        first, repeats=11, quick=True, factor=1.5, measure=measure, root=root
    )
    assert code == 0
    assert seen == [("base", "old"), ("head", "new"), ("head", "new"), ("base", "old")]
    assert git(root, "worktree", "list").count("\n") == 0  # only the main tree is left
    out = capsys.readouterr().out
    assert f"baseline: {first} ({first[:10]}), measured in this job" in out


def test_a_slower_working_tree_fails(repo, capsys, tmp_path):
    root, first = repo
    metric = next(iter(json.loads(BASELINE.read_text())["timing"]))
    measure, _ = fake({metric: 3.0})
    save = tmp_path / "head.json"
    code = against.run_against(
        first, repeats=25, quick=False, factor=1.5, measure=measure, root=root, save=save
    )
    assert code == 1 and "SLOWER" in capsys.readouterr().out
    saved = files.read_json(save)
    assert saved["rounds"] == 4 and saved["spread"][metric]["repeats"] == 4 * 25


def test_combine_takes_the_median_of_rounds():
    base = json.loads(BASELINE.read_text())
    parts = []
    for f in (1.0, 1.2, 3.0):
        m = copy.deepcopy(base)
        m["timing"] = {k: v * f for k, v in m["timing"].items()}
        parts.append(m)
    combined = against.combine(parts)
    for name, value in base["timing"].items():
        assert combined["timing"][name] == pytest.approx(1.2 * value)


def test_an_unknown_revision_is_one_line_before_any_measurement(repo, capsys):
    root, _ = repo
    measure, seen = fake({})
    with pytest.raises(UsageError, match="not a commit of the repository"):
        against.run_against(
            "no-such-rev", repeats=3, quick=True, factor=1.5, measure=measure, root=root
        )
    assert seen == []
    assert cli.main(["perf-check", "--against", "no-such-rev-xyz"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--against no-such-rev-xyz: not a commit" in err[0]
    assert cli.main(["perf-check", "--against", "HEAD", "--write-baseline", "/tmp/x.json"]) == 2
    assert "give one" in capsys.readouterr().err
