"""The figures docs/METHODS.md and README.md quote from the reference run, written from
``results/reference/`` (METHODS.md 9: every number the docs take from the reference run
comes from its files).

Each figure sits in a *generated block* of its document, between the lines
``<!-- generated:NAME:begin -->`` and ``<!-- generated:NAME:end -->``; :data:`BLOCKS`
(:mod:`.doc_blocks`) names the document and the function that writes each block's text
from a :class:`Reference` (:mod:`.doc_reference`: the folder's tables, ``bench.json``,
``environment.json`` and the claims judged on them, as its report judges them). This
module puts the texts between the markers and is the command. The text is wrapped to the
width of the documents, indented as its begin marker is, and depends on nothing but the
files (no clock, no machine), so the same folder gives the same bytes.

    python -m bench.report.doc_figures            # rewrite the blocks (make docs-figures)
    python -m bench.report.doc_figures --check    # exit 1 naming each block that differs

``make reference`` runs it after the copy, so a new reference run rewrites the docs'
figures with it. A bad folder, a missing file or marker is a one-line error (exit 2).
Figures a block does not hold are not the reference run's: the documents give each one's
date, machine and conditions.
"""

from __future__ import annotations

import argparse
import re
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

from bench.report.doc_blocks import BLOCKS
from bench.report.doc_reference import DocFiguresError, Reference

__all__ = ["BLOCKS", "DocFiguresError", "Reference", "documents", "main", "render"]

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = Path("results") / "reference"
WIDTH = 90  # the documents' line length
BEGIN = "<!-- generated:{}:begin -->"
END = "<!-- generated:{}:end -->"
MARKER = re.compile(r"^([ \t]*)<!-- generated:([a-z0-9-]+):begin -->[ \t]*$", re.M)


def fill(text: str, indent: str) -> str:
    """``text`` wrapped to :data:`WIDTH` with ``indent`` before every line; words are
    never broken, and a code span or path stays on one line. A text of several lines (a
    table) keeps its lines as they are, each indented."""
    if "\n" in text.strip("\n"):
        return "\n".join(indent + line if line else line for line in text.strip("\n").split("\n"))
    return textwrap.fill(
        text,
        width=WIDTH,
        initial_indent=indent,
        subsequent_indent=indent,
        break_long_words=False,
        break_on_hyphens=False,
    )


def render(doc: str, texts: dict[str, str], path: str = "document") -> str:
    """``doc`` with the text of each of its generated blocks replaced by ``texts[name]``
    (the blocks ``texts`` does not name are left as they are)."""
    out, pos = [], 0
    for match in MARKER.finditer(doc):
        indent, name = match.group(1), match.group(2)
        end = doc.find(END.format(name), match.end())
        if end < 0:
            raise DocFiguresError(f"{path}: block {name!r} has no end marker")
        line_start = doc.rfind("\n", 0, end) + 1
        if name in texts:
            out.append(doc[pos : match.end()] + "\n" + fill(texts[name], indent) + "\n")
            pos = line_start
    out.append(doc[pos:])
    return "".join(out)


def documents(root: Path, ref: Reference) -> dict[str, tuple[str, str]]:
    """Per document of :data:`BLOCKS`: its committed text and the text with every block
    written from ``ref``."""
    out = {}
    for doc in sorted({d for d, _ in BLOCKS.values()}):
        path = root / doc
        if not path.is_file():
            raise DocFiguresError(f"{path}: no such file")
        text = path.read_text(encoding="utf-8")
        names = [n for n, (d, _) in BLOCKS.items() if d == doc]
        for name in names:
            if BEGIN.format(name) not in text:
                raise DocFiguresError(f"{path}: no marker {BEGIN.format(name)}")
        out[doc] = (text, render(text, {n: BLOCKS[n][1](ref) for n in names}, str(path)))
    return out


def differing_blocks(old: str, new: str) -> list[str]:
    """The names of the blocks whose text differs between two versions of a document."""

    def blocks(text: str) -> dict[str, str]:
        found = {}
        for m in MARKER.finditer(text):
            end = text.find(END.format(m.group(2)), m.end())
            found[m.group(2)] = text[m.end() : end]
        return found

    a, b = blocks(old), blocks(new)
    return sorted(n for n in b if a.get(n) != b[n])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m bench.report.doc_figures",
        description="Write the reference run's figures into the generated blocks of "
        "docs/METHODS.md and README.md (docs/METHODS.md 9).",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 naming each block that differs from what the folder gives",
    )
    parser.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="the reference folder (default: results/reference under --root)",
    )
    parser.add_argument(
        "--root", type=Path, default=ROOT, help="the repository (default: this checkout)"
    )
    args = parser.parse_args(argv)
    folder = args.reference or args.root / REFERENCE
    try:
        if not folder.is_dir():
            raise DocFiguresError(f"{folder}: no such folder")
        docs = documents(args.root, Reference(folder))
    except DocFiguresError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stale = {doc: differing_blocks(old, new) for doc, (old, new) in docs.items() if old != new}
    if args.check:
        for doc, names in stale.items():
            print(f"{doc}: generated blocks differ from {folder}: {', '.join(names)}")
        if stale:
            print("run `make docs-figures` to rewrite them", file=sys.stderr)
        return 1 if stale else 0
    for doc, names in stale.items():
        (args.root / doc).write_text(docs[doc][1], encoding="utf-8")
        print(f"{doc}: rewrote {', '.join(names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
