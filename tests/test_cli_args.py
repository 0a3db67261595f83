"""The shared options and value parsers of the command line (bench.commands.common_args, .parsers).

In-process through ``bench.cli``: a bad value is argparse's one-line error naming the
option (exit 2), a deprecated spelling warns on stderr and acts as the new one, and
``--param`` values are typed by their key, so ``warm=no`` turns warm start off.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest

from bench import cli, defaults
from bench.commands import parsers, simulate
from bench.commands.parsers import Param, controller_params, list_of, param
from bench.sim import scenarios

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = tuple(name.replace("_", "-") for name in cli.COMMANDS)
SIM = ["simulate", "--scenario", "tello-lab", "--controller", "cbf-central"]


def parse(argv: list[str]) -> argparse.Namespace:
    return cli.build_parser().parse_args(argv)


def subparsers() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    return dict(sub.choices)  # type: ignore[arg-type]


# -- value parsers ------------------------------------------------------------------


def test_booleans_are_strict_words_in_any_case():
    for word in ("true", "YES", "On", "1", " true "):
        assert parsers.boolean(word) is True
    for word in ("false", "No", "OFF", "0"):
        assert parsers.boolean(word) is False
    for word in ("", "maybe", "2", "nope", "t"):
        with pytest.raises(argparse.ArgumentTypeError, match="expected a boolean"):
            parsers.boolean(word)


@pytest.mark.parametrize(
    ("parse", "good", "bad"),
    [
        (parsers.positive_int, {"1": 1, " 7 ": 7}, ["0", "-3", "1.5", "x", ""]),
        (parsers.count, {"0": 0, "12": 12}, ["-1", "2.0", "all"]),
        (parsers.positive_float, {"0.01": 0.01, "3": 3.0}, ["0", "-1", "nan", "inf", "x"]),
        (parsers.non_negative_float, {"0": 0.0, "2.5": 2.5}, ["-0.1", "nan", "-inf"]),
        (parsers.relax_mode, {"l1": "l1", " none": "none"}, ["L1", "hard", ""]),
        (parsers.name, {"osqp": "osqp"}, ["", " ", "a,b"]),
    ],
)
def test_number_and_name_parsers(parse, good, bad):
    for text, value in good.items():
        assert parse(text) == value
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError, match=re.escape(repr(text))):
            parse(text)


def test_lists_name_the_bad_entry():
    ints = list_of(parsers.positive_int)
    assert ints("5,10, 20") == [5, 10, 20]
    with pytest.raises(argparse.ArgumentTypeError, match="positive integer, got '0' .in '5,0'"):
        ints("5,0")
    with pytest.raises(argparse.ArgumentTypeError, match="empty entry"):
        ints("5,,10")


def test_param_values_are_typed_by_their_key(capsys):
    assert param("warm=no") == Param(None, "warm", False)
    assert param("cbf-central.warm=ON") == Param("cbf-central", "warm", True)
    assert param("speed_sides=12") == Param(None, "speed_sides", 12)
    assert param("apf.k2=2") == Param("apf", "k2", 2.0)
    assert param("solver=clarabel").value == "clarabel"
    assert param("cbf_sense=1.6").value == 1.6  # in no defaults table: guessed
    assert param("plugin.flag=true").value is True
    assert param("my.plugin.gain=0.5") == Param("my.plugin", "gain", 0.5)  # last dot splits
    for text, match in [
        ("warm=maybe", "warm: expected a boolean"),
        ("speed_sides=8.5", "speed_sides: expected an integer"),
        ("k2=fast", "k2: expected a number"),
        ("relax=hard", "relax: expected one of none, quadratic, l1"),
        ("solver=", "solver: expected a value"),
        ("k2", "expected .CONTROLLER.]KEY=VALUE"),
        ("=2", "expected .CONTROLLER.]KEY=VALUE"),
        (".k2=2", "no controller name"),
        ("apf.2k=1", "'2k' is not a parameter name"),
    ]:
        with pytest.raises(argparse.ArgumentTypeError, match=match):
            param(text)
    assert capsys.readouterr().err == ""


def test_params_go_to_the_named_or_the_only_controller():
    ps = [param("apf.k2=2"), param("cbf-central.warm=off")]
    assert controller_params(ps, ["apf", "cbf-central"]) == {
        "apf": {"k2": 2.0},
        "cbf-central": {"warm": False},
    }
    assert controller_params([param("k2=3")], ["apf"]) == {"apf": {"k2": 3.0}}
    with pytest.raises(ValueError, match=r"write CONTROLLER\.k2=VALUE, the command runs apf, cbf"):
        controller_params([param("k2=3")], ["apf", "cbf-central"])
    with pytest.raises(ValueError, match="'cbf-central' is not among the controllers run .apf."):
        controller_params([param("cbf-central.warm=off")], ["apf"])
    with pytest.raises(ValueError, match="--param relax=... and --relax both set relax"):
        controller_params([param("relax=l1")], ["cbf-central"], {"relax": "--relax"})


# -- every command ------------------------------------------------------------------

BAD_VALUES = [
    (["timing", "--states", "0"], "--states", "positive integer"),
    (["timing", "--warmup", "-1"], "--warmup", "integer >= 0"),
    (["timing", "--jobs", "two"], "--jobs", "an integer"),
    (["timing", "--budget-s", "-5"], "--budget-s", "number >= 0"),
    (["timing", "--robots", "5,-10"], "--robots", "positive integer"),
    (["timing", "--density", "0"], "--density", "number > 0"),
    (["timing", "--t-max", "0"], "--t-max", "number > 0"),
    (["timing", "--budget-s", "-1"], "--budget-s", "number >= 0"),
    (["timing", "--jobs", "-5"], "--jobs", "integer >= 0"),
    (["safety", "--t-max", "-1"], "--t-max", "number > 0"),
    (["safety", "--seeds", "-1"], "--seeds", "positive integer"),
    (["compare", "a", "b", "--tables", ""], "--tables", "empty entry"),
    (["safety", "--seeds", "0"], "--seeds", "positive integer"),
    (["safety", "--relax", "none,hard"], "--relax", "one of none, quadratic, l1"),
    (["safety", "--gamma-m", "1,x"], "--gamma-m", "expected a number"),
    (["safety", "--jobs", "-1"], "--jobs", "integer >= 0"),
    ([*SIM, "--dt", "-0.01"], "--dt", "number > 0"),
    ([*SIM, "--t-max", "inf"], "--t-max", "finite number"),
    ([*SIM, "--seed", "-1"], "--seed", "integer >= 0"),
    ([*SIM, "--relax", "hard"], "--relax", "one of none, quadratic, l1"),
    ([*SIM, "--param", "warm=maybe"], "--param", "warm: expected a boolean"),
    (["bench", "--jobs", "-2"], "--jobs", "integer >= 0"),
    (["bench", "--budget-min", "-1"], "--budget-min", "number >= 0"),
    (["perf-check", "--factor", "0"], "--factor", "number > 0"),
]


@pytest.mark.parametrize(("argv", "option", "message"), BAD_VALUES)
def test_a_bad_value_is_one_line_naming_the_option(argv, option, message, capsys):
    with pytest.raises(SystemExit) as info:
        parse(argv)
    assert info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in lines if "error:" in line]
    assert len(errors) == 1 and lines[-1] == errors[0]
    assert f"tubebench {argv[0]}: error: argument {option}: " in errors[0]
    assert message in errors[0]


def test_deprecated_spellings_warn_and_act_as_the_new_ones(capsys):
    base = ["timing", "--robots", "5", "--controllers", "apf"]
    for old, new, advice in [
        (["--steps", "3"], ["--states", "3"], "use --states"),
        (["--horizon-s", "2.5"], ["--t-max", "2.5"], "use --t-max"),
        (["--param", "apf:k2=2"], ["--param", "apf.k2=2"], "write apf.k2=2"),
    ]:
        assert vars(parse(base + old)) == vars(parse(base + new))
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("tubebench: warning: ")
        assert "deprecated" in err and advice in err
    parse(["safety", "--param", "cbf-central:warm=off"])
    assert "write cbf-central.warm=off" in capsys.readouterr().err
    assert parse(base + ["--states", "3"]).states == 3
    assert capsys.readouterr().err == ""


def test_progress_and_jobs_parse_alike_in_every_command(monkeypatch):
    sim = parse(SIM)
    assert sim.progress is False and parse([*SIM, "--progress"]).progress is True
    for command, jobs in (("timing", 1), ("safety", 0), ("bench", 0)):
        args = parse([command, "--no-progress"])
        assert args.progress is False and args.jobs == jobs
        assert parse([command, "--progress"]).progress is True
    # one default everywhere: on when stderr is a terminal
    for tty in (True, False):
        monkeypatch.setattr(sys.stderr, "isatty", lambda tty=tty: tty)
        for command in (
            SIM,
            ["animate", "--scenario", "tello-lab"],
            ["timing"],
            ["safety"],
            ["robustness"],
            ["bench"],
        ):
            assert parse(command).progress is tty, command


def test_an_option_parses_the_same_way_in_every_command():
    """Options of one name have one value parser (a list of it in sweeps) and one metavar."""
    seen: dict[str, tuple[str, object, str]] = {}
    for command, sub in subparsers().items():
        for action in sub._actions:
            for option in action.option_strings:
                if option in ("-h", "--help"):
                    continue
                item = getattr(action.type, "item", action.type)
                metavar = str(action.metavar).split("[,")[0]
                if option in seen:
                    first, first_item, first_metavar = seen[option]
                    assert item is first_item, f"{option}: {command} vs {first}"
                    assert metavar == first_metavar, f"{option}: {command} vs {first}"
                else:
                    seen[option] = (command, item, metavar)
    assert {"--param", "--solver", "--jobs", "--out", "--t-max", "--progress"} <= set(seen)


def test_param_warm_no_turns_warm_start_off():
    sc = scenarios.get("tello-lab")
    for word, warm in [("no", False), ("off", False), ("0", False), ("yes", True)]:
        args = parse([*SIM, "--param", f"warm={word}"])
        ctrl = sc.controller("cbf-central", **simulate.controller_params(args))
        assert ctrl.describe()["warm"] is warm, word
    args = parse(["timing", "--robots", "5", "--controllers", "cbf-central"])
    assert args.controllers == ["cbf-central"]


@pytest.mark.parametrize(
    "argv",
    [
        ["timing", "--robots", "5", "--controllers", "apf", "--param", "apf.nope=1"],
        ["safety", "--scenarios", "tello-lab", "--controllers", "apf", "--param", "nope=1"],
        [*SIM, "--param", "nope=1"],
    ],
)
def test_an_unknown_param_key_fails_before_any_work(argv, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tubebench: error: ") and "nope" in err and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["timing", "--param", "k2=2"], "write CONTROLLER.k2=VALUE, the command runs apf"),
        (["safety", "--controllers", "apf", "--param", "cbf-central.warm=off"], "not among"),
        (["safety", "--relax", "l1", "--param", "cbf-central.relax=none"], "give one"),
        ([*SIM, "--solver", "daqp", "--param", "solver=osqp"], "give one"),
    ],
)
def test_params_that_fit_no_controller_fail_before_any_work(argv, message, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main([*argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


# -- help -----------------------------------------------------------------------------


def test_help_cites_no_issue_or_spec_and_shows_the_defaults():
    texts = {"": cli.build_parser().format_help()}
    texts |= {c: p.format_help() for c, p in subparsers().items()}
    texts = {c: " ".join(text.split()) for c, text in texts.items()}  # unwrapped
    assert set(texts) == {"", *COMMANDS}
    for command, text in texts.items():
        assert not re.search(r"\bissue\b|\bSPEC\b", text, re.IGNORECASE), command
    timing = texts["timing"]
    assert f"(default {defaults.STATES}); formerly --steps (deprecated)" in timing
    assert f"(default {defaults.WARMUP})" in timing
    assert f"(default {','.join(defaults.CONTROLLERS)})" in texts["safety"]
    assert "none, quadratic, l1" in texts["simulate"]


def test_building_the_parser_imports_no_numpy_and_no_controller():
    code = (
        "import sys; from bench import cli; cli.build_parser(); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy', 'pandas')"
        " or m.startswith('controllers.') and m != 'controllers.defaults'))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def readme_synopses() -> dict[str, str]:
    """``tubebench COMMAND ...`` lines of the README's "Command line" block, by command."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Command line") : text.index("## Outputs")]
    block = section.split("```")[1]
    out: dict[str, str] = {}
    current = ""
    for line in block.splitlines():
        if line.startswith("tubebench "):
            current = line.split()[1]
            out[current] = line
        elif line.startswith(" ") and current:
            out[current] += " " + line.strip()
    return out


def test_the_readme_synopses_list_every_option_help_shows():
    synopses = readme_synopses()
    assert set(synopses) == set(COMMANDS)
    for command, sub in subparsers().items():
        words = set(re.split(r"[\s\[\]|]+", synopses[command]))
        for action in sub._actions:
            if action.help == argparse.SUPPRESS or "-h" in action.option_strings:
                continue
            if not action.option_strings:  # a positional argument, by its metavar
                assert str(action.metavar) in synopses[command], (command, action.metavar)
            for shown in (o for o in action.option_strings if o.startswith("--")):
                assert shown in words, f"README synopsis of {command} lacks {shown}"
