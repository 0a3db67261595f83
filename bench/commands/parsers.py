"""Value parsers of the ``tubebench`` options: text -> value, strictly.

Each raises ``argparse.ArgumentTypeError`` on a bad value; argparse then prints one
line, ``tubebench CMD: error: argument --X: <message>``, and exits 2. Lists are
comma-separated (:func:`list_of`). ``--param [CONTROLLER.]KEY=VALUE`` is parsed by
:func:`param`, its value typed by the kind of the key's defaults in
``controllers.defaults``; :func:`controller_params` then assigns the settings to the
controllers a command runs. Only the standard library and the defaults modules are
imported, so that ``tubebench --help`` stays fast.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from bench.defaults import NOISE_MODELS, ROBOT_MODELS
from bench.errors import UsageError
from controllers import defaults as ctrl_defaults
from controllers.defaults import IMPLS, PAIR_FORMS, RELAX_MODES

T = TypeVar("T")

BOOLEANS = {"true": True, "yes": True, "on": True, "1": True}
BOOLEANS |= {"false": False, "no": False, "off": False, "0": False}
BOOLEAN_WORDS = "true/false, yes/no, on/off, 1/0"
PARAM_SYNTAX = "[CONTROLLER.]KEY=VALUE"


def warn(message: str) -> None:
    """One warning line on stderr (a deprecated spelling)."""
    print(f"tubebench: warning: {message}", file=sys.stderr)


def _fail(expected: str, text: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")


def integer(text: str) -> int:
    """Any integer."""
    try:
        return int(text.strip())
    except ValueError:
        raise _fail("an integer", text) from None


def number(text: str) -> float:
    """Any finite number."""
    try:
        value = float(text)
    except ValueError:
        raise _fail("a number", text) from None
    if not math.isfinite(value):
        raise _fail("a finite number", text)
    return value


def _bounded(
    convert: Callable[[str], T], ok: Callable[[T], bool], expected: str, doc: str
) -> Callable[[str], T]:
    def parse(text: str) -> T:
        value = convert(text)
        if not ok(value):
            raise _fail(expected, text)
        return value

    parse.__doc__ = doc
    return parse


positive_int = _bounded(
    integer, lambda v: v >= 1, "a positive integer", "An integer >= 1 (sizes, seeds, states)."
)
count = _bounded(
    integer,
    lambda v: v >= 0,
    "an integer >= 0",
    "An integer >= 0 (warm-up, a seed, --jobs).",
)
positive_float = _bounded(
    number, lambda v: v > 0, "a number > 0", "A finite number > 0 (dt, t_max, gains, radii)."
)
non_negative_float = _bounded(
    number, lambda v: v >= 0, "a number >= 0", "A finite number >= 0 (wall-time budgets)."
)
above_one = _bounded(
    number, lambda v: v > 1, "a number > 1", "A finite number > 1 (a threshold factor)."
)

probability = _bounded(
    number, lambda v: 0 <= v <= 1, "a probability in [0, 1]", "A number in [0, 1] (dropouts)."
)


class one_of:  # noqa: N801 (used like a function: type=one_of(("a", "b")))
    """The parser of one word among ``choices`` (exact, surrounding spaces ignored)."""

    def __init__(self, choices: Sequence[str]) -> None:
        self.choices = tuple(choices)

    def __call__(self, text: str) -> str:
        value = text.strip()
        if value not in self.choices:
            raise _fail(f"one of {', '.join(self.choices)}", text)
        return value


noise_model = one_of(NOISE_MODELS)
robot_model_name = one_of(ROBOT_MODELS)
pair_form = one_of(PAIR_FORMS)  # cbf-central's pairs (METHODS.md 4.3)


def boolean(text: str) -> bool:
    """true/false, yes/no, on/off or 1/0, in any case; anything else is an error."""
    try:
        return BOOLEANS[text.strip().lower()]
    except KeyError:
        raise _fail(f"a boolean ({BOOLEAN_WORDS})", text) from None


def name(text: str) -> str:
    """One name (a scenario, controller or solver): not empty, no comma."""
    value = text.strip()
    if not value or "," in value:
        raise _fail("one name", text)
    return value


def path(text: str) -> Path:
    """A file or folder path: not empty (``--out ""`` would mean the current folder)."""
    if not text.strip():
        raise _fail("a path", text)
    return Path(text)


def impl_name(text: str) -> str:
    """An implementation, one of ``controllers.defaults.IMPLS``."""
    value = text.strip()
    if value not in IMPLS:
        raise _fail(f"one of {', '.join(IMPLS)}", text)
    return value


def relax_mode(text: str) -> str:
    """A CBF relaxation, one of ``controllers.defaults.RELAX_MODES``."""
    value = text.strip()
    if value not in RELAX_MODES:
        raise _fail(f"one of {', '.join(RELAX_MODES)}", text)
    return value


class list_of(Generic[T]):  # noqa: N801 (used like a function: type=list_of(name))
    """The parser of a comma list: ``"a,b"`` -> ``[item("a"), item("b")]``; no empty entry."""

    def __init__(self, item: Callable[[str], T]) -> None:
        self.item = item

    def __call__(self, text: str) -> list[T]:
        entries = text.split(",")
        if not all(entry.strip() for entry in entries):
            raise argparse.ArgumentTypeError(f"empty entry in the list {text!r}")
        try:
            return [self.item(entry) for entry in entries]
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{exc} (in {text!r})") from None


names = list_of(name)


# -- --param ---------------------------------------------------------------------


@dataclass(frozen=True)
class Param:
    """One ``--param`` setting; controller None: the command's only controller."""

    controller: str | None
    key: str
    value: Any


def _text(text: str) -> str:
    if not text.strip():
        raise _fail("a value", text)
    return text.strip()


def _guess(text: str) -> Any:
    """A value of a parameter that no defaults table has: int, float, true/false or text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    lowered = text.strip().lower()
    return lowered == "true" if lowered in ("true", "false") else _text(text)


def value_parser(key: str) -> Callable[[str], Any]:
    """The parser of parameter ``key``: by the kind of its defaults in ``controllers.defaults``.

    Every dict in ``controllers.defaults`` is a table of defaults. A key whose default
    is a boolean (``warm``) takes only :func:`boolean` words; integers, numbers and
    strings likewise; ``relax`` a relaxation mode. A key no table has (``cbf_sense``,
    a plug-in's parameter) is guessed (:func:`_guess`) and judged by the controller.
    """
    if key == "relax":
        return relax_mode
    values = [
        table[key]
        for table in vars(ctrl_defaults).values()
        if isinstance(table, dict) and key in table
    ]
    if not values or any(v is None for v in values):
        return _guess
    if any(isinstance(v, bool) for v in values):
        return boolean
    if all(isinstance(v, int) for v in values):
        return integer
    if all(isinstance(v, int | float) for v in values):
        return number
    if all(isinstance(v, str) for v in values):
        return _text
    return _guess


def param(text: str) -> Param:
    """``[CONTROLLER.]KEY=VALUE`` -> :class:`Param`, the value typed by :func:`value_parser`.

    The sweeps' old spelling ``CONTROLLER:KEY=VALUE`` still works, with a warning.
    """
    lhs, eq, raw = text.partition("=")
    lhs = lhs.strip()
    if not eq or not lhs:
        raise _fail(PARAM_SYNTAX, text)
    controller: str | None = None
    key = lhs
    if "." in lhs:
        controller, key = lhs.rsplit(".", 1)
    elif ":" in lhs:
        controller, key = lhs.split(":", 1)
        warn(f"--param {text}: CONTROLLER:KEY=VALUE is deprecated; write {controller}.{key}={raw}")
    key = key.strip()
    if controller is not None and not controller.strip():
        raise argparse.ArgumentTypeError(f"no controller name before the '.' in {text!r}")
    if not key.isidentifier():
        raise argparse.ArgumentTypeError(f"{key!r} is not a parameter name (in {text!r})")
    try:
        value = value_parser(key)(raw)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{key}: {exc}") from None
    return Param(None if controller is None else controller.strip(), key, value)


def controller_params(
    params: Sequence[Param], controllers: Sequence[str], named: dict[str, str] | None = None
) -> dict[str, dict[str, Any]]:
    """The ``--param`` settings per controller run: ``{"apf": {"k2": 2.0}, "cbf-central": {}}``.

    A setting without CONTROLLER goes to the command's only controller; when it runs
    several, the setting must name one. named: parameter -> option of the named
    controller options given (``{"relax": "--relax"}``); a setting of the same key is
    an error. Raises UsageError naming the setting.
    """
    out: dict[str, dict[str, Any]] = {c: {} for c in controllers}
    for p in params:
        target = p.controller
        if target is None:
            if len(out) != 1:
                raise UsageError(
                    f"--param {p.key}=...: write CONTROLLER.{p.key}=VALUE, the command runs "
                    f"{', '.join(controllers)}"
                )
            target = next(iter(out))
        if target not in out:
            raise UsageError(
                f"--param {target}.{p.key}=...: {target!r} is not among the controllers run "
                f"({', '.join(controllers)})"
            )
        if named and p.key in named:
            raise UsageError(f"--param {p.key}=... and {named[p.key]} both set {p.key}: give one")
        if p.key in out[target]:
            raise UsageError(
                f"--param {target}.{p.key} is given twice ({out[target][p.key]!r} and "
                f"{p.value!r}): give it once"
            )
        out[target][p.key] = p.value
    return out
