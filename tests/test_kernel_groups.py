"""The set-up's kernel compile in two processes (METHODS.md 4.6): the Makefile's groups
cover every group of ``KERNEL_GROUPS`` once, and a bad group or argument is a one-line
error with exit 2."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from controllers.base import ControllerError
from controllers.compiled import KERNEL_GROUPS, warm_up
from controllers.compiled.__main__ import main

MAKEFILE = Path(__file__).resolve().parent.parent / "Makefile"


def test_makefile_compiles_every_group_once() -> None:
    parts = re.findall(r"-m controllers\.compiled --only=(\S+)", MAKEFILE.read_text())
    groups = [g for part in parts for g in part.split(",")]
    assert len(parts) == 2
    assert sorted(groups) == sorted(KERNEL_GROUPS)  # each once: no group compiled twice


def test_unknown_group_is_an_error() -> None:
    with pytest.raises(ControllerError, match="unknown kernel group 'bogus'"):
        warm_up(only=("apf", "bogus"))


@pytest.mark.parametrize("argv", [["--only=bogus"], ["--frob"]])
def test_bad_argument_exits_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("python -m controllers.compiled: ") and "\n" not in err
