"""The figures docs/METHODS.md and README.md quote from the reference run against
``results/reference/``: every generated block (``<!-- generated:NAME:begin -->``) is what
``bench.report.doc_figures`` writes from the folder, character for character, so a number
edited by hand, or a reference run regenerated without ``make docs-figures``, fails here
(docs/METHODS.md 9). The few figures outside a block that still describe the folder are
checked against its files with the rounding the text uses."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from bench.report import doc_figures

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "results" / "reference"


@pytest.fixture(scope="module")
def generated(
    report_folders: dict[str, Path], reference_inputs: Callable[[], Any]
) -> dict[str, tuple[str, str]]:
    """Per document: (committed text, text with every block written from the folder); the
    folder is the session's copy of it and its inputs the session's (tests/conftest.py
    ``reference_inputs``, shared with the rebuilt REPORT.md and the HTML page)."""
    ref = doc_figures.Reference(report_folders["reference"], reference_inputs())
    return doc_figures.documents(ROOT, ref)


def test_every_generated_block_is_what_the_reference_folder_gives(
    generated: dict[str, tuple[str, str]],
) -> None:
    stale = {
        doc: doc_figures.differing_blocks(old, new)
        for doc, (old, new) in generated.items()
        if old != new
    }
    assert not stale, f"blocks not generated from results/reference (make docs-figures): {stale}"


def test_a_number_edited_by_hand_in_a_block_is_found(
    generated: dict[str, tuple[str, str]],
) -> None:
    """Change one digit inside each block in turn: the rewrite restores it and the check
    names that block (and only that one)."""
    for name, (doc, _) in doc_figures.BLOCKS.items():
        text, fresh = generated[doc]
        begin = text.index(doc_figures.BEGIN.format(name))
        end = text.index(doc_figures.END.format(name))
        digit = re.compile(r"\d").search(text, begin + len(doc_figures.BEGIN.format(name)), end)
        assert digit is not None, f"block {name} quotes no number"
        i = digit.start()
        edited = text[:i] + str((int(text[i]) + 1) % 10) + text[i + 1 :]
        assert doc_figures.differing_blocks(edited, fresh) == [name]
        assert doc_figures.differing_blocks(fresh, text) == []


def test_every_block_has_one_begin_and_one_end_marker_and_no_marker_is_orphaned() -> None:
    named = {}
    for doc in {d for d, _ in doc_figures.BLOCKS.values()}:
        text = (ROOT / doc).read_text(encoding="utf-8")
        for m in doc_figures.MARKER.finditer(text):
            named[m.group(2)] = doc
        for name in re.findall(r"<!-- generated:([a-z0-9-]+):end -->", text):
            assert name in named, f"{doc}: end marker of {name} without its begin marker"
    for name, (doc, _) in doc_figures.BLOCKS.items():
        text = (ROOT / doc).read_text(encoding="utf-8")
        assert text.count(doc_figures.BEGIN.format(name)) == 1, f"{doc}: {name}"
        assert text.count(doc_figures.END.format(name)) == 1, f"{doc}: {name}"
    assert named == {n: d for n, (d, _) in doc_figures.BLOCKS.items()}


def test_render_keeps_the_indent_of_its_marker_and_wraps_to_the_documents_width() -> None:
    doc = "- item\n\n  <!-- generated:x:begin -->\n  old\n  <!-- generated:x:end -->\nrest\n"
    out = doc_figures.render(doc, {"x": "word " * 40})
    lines = out.splitlines()
    body = lines[3 : lines.index("  <!-- generated:x:end -->")]
    assert body and all(line.startswith("  word") for line in body)
    assert max(len(line) for line in body) <= doc_figures.WIDTH
    assert out.endswith("  <!-- generated:x:end -->\nrest\n")
    assert doc_figures.render(out, {"x": "word " * 40}) == out  # idempotent


def test_the_command_checks_writes_and_refuses_bad_input(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--check`` exits 1 naming the block, a rewrite makes it pass; a missing folder or
    marker is a one-line error, exit 2 (a cheap block stands in for the folder's)."""
    (tmp_path / "docs").mkdir()
    readme = tmp_path / "README.md"
    readme.write_text("a\n<!-- generated:t:begin -->\n1\n<!-- generated:t:end -->\nb\n")
    monkeypatch.setattr(doc_figures, "BLOCKS", {"t": ("README.md", lambda ref: "2 s.")})
    args = ["--root", str(tmp_path), "--reference", str(tmp_path)]
    assert doc_figures.main([*args, "--check"]) == 1
    assert "README.md: generated blocks differ" in capsys.readouterr().out
    assert readme.read_text().count("1\n") == 1  # --check writes nothing
    assert doc_figures.main(args) == 0
    assert (
        readme.read_text() == "a\n<!-- generated:t:begin -->\n2 s.\n<!-- generated:t:end -->\nb\n"
    )
    assert doc_figures.main([*args, "--check"]) == 0
    capsys.readouterr()
    assert doc_figures.main([*args[:2], "--reference", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "no such folder" in err and "\n" not in err
    readme.write_text("no markers\n")
    assert doc_figures.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "no marker <!-- generated:t:begin -->" in err and "\n" not in err


def test_the_generator_imports_nothing_heavy_at_parse_time() -> None:
    import subprocess
    import sys

    code = (
        "import sys, bench.report.doc_figures as d\n"
        "heavy = [m for m in ('pandas', 'numpy', 'scipy', 'numba', 'bench.claims') "
        "if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.strip() == ""


def _mb(path: Path) -> float:
    files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files) / 1e6


def test_the_readme_sizes_of_the_reference_files_are_the_folder_s() -> None:
    """README quotes REPORT.html's size to 0.1 MB and the samples' to 1 MB (MB = 10^6 B)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    html = re.search(r"\(results/reference/REPORT\.html\) \((\d+\.\d) MB", text)
    samples = re.search(r"\(`samples/`, (\d+) MB\)", text)
    assert html and samples
    assert f"{_mb(REFERENCE / 'REPORT.html'):.1f}" == html.group(1)
    assert f"{_mb(REFERENCE / 'samples'):.0f}" == samples.group(1)


def test_documents_whose_blocks_are_emptied_are_rewritten_to_the_generated_ones(
    generated: dict[str, tuple[str, str]],
) -> None:
    """The blocks' texts written into copies whose blocks are emptied give the generated
    documents again: the text between the markers is the block's text and nothing else."""
    for doc, (old, new) in generated.items():
        emptied = re.sub(
            r"(<!-- generated:([a-z0-9-]+):begin -->\n).*?(\n[ \t]*<!-- generated:\2:end -->)",
            r"\1\3",
            old,
            flags=re.S,
        )
        assert emptied != old
        texts = {}
        for name, (d, _) in doc_figures.BLOCKS.items():
            if d == doc:
                b = new.index(doc_figures.BEGIN.format(name)) + len(doc_figures.BEGIN.format(name))
                body = new[b : new.index(doc_figures.END.format(name), b)].strip()
                lines = [line.strip() for line in body.splitlines()]
                table = all(line.startswith("|") for line in lines)
                texts[name] = "\n".join(lines) if table else " ".join(body.split())
        assert doc_figures.render(emptied, texts) == new


def test_the_bench_cost_of_a_resumed_run_gives_its_first_invocation_then_the_rest():
    from types import SimpleNamespace

    from bench.report.doc_blocks import bench_cost

    first = {"total_s": 463.7, "load": {"timing": [0.65, 0.99], "safety": [1.78, 2.0]}}
    bench = {"history": [first], "total_s": 186.0, "load": {"safety": [0.9, 1.9]}}
    bench["safety"] = {"seeds": {"a": 10}, "planned": {"a": 10}}
    text = bench_cost(SimpleNamespace(bench=bench, env={"cpu": "AMD EPYC"}))  # type: ignore[arg-type]
    assert text.startswith("On that AMD EPYC the default set took 464 s (the reference run")
    assert "load average 0.65-2 over its phases" in text
    assert "(1 more invocation, reusing what was done) added" in text and "in 186 s." in text
    one = bench_cost(SimpleNamespace(bench={"total_s": 400.0}, env={"cpu": "X"}))  # type: ignore[arg-type]
    assert one == (
        "On that X the default set took 400 s (the reference run below, one invocation; "
        "load average not recorded over its phases)."
    )
