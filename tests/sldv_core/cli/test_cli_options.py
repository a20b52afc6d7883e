"""Every numeric option of every command is range-checked by one type, says its range and unit, and refuses.

The walk goes through each registered command's parser (the core's and the plugins' commands, with
their subcommands) and holds every int/float option to three rules: its ``type`` is a
``sldv_core.cli.Number`` (or its values are ``choices``), its help shows the range and unit, and
NaN, infinities and a value just outside the range end in exit status 2 with one line naming the flag.
"""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from sldv_core import cli
from sldv_core.cli import Number

ROOT = Path(__file__).resolve().parents[3]


def _walk(parser, path):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, [*path, name])
        else:
            yield path, parser, action


def _commands():
    names = [m.replace("_", "-") for m in cli.COMMAND_MODULES] + list(cli.KNOWN_PLUGIN_COMMANDS)
    out = []
    for name in names:
        top = cli.build_parser(name)
        (sub,) = [a for a in top._actions if isinstance(a, argparse._SubParsersAction)]
        parser = sub.choices[name]
        if any(a.dest == "rest" for a in parser._actions):
            continue  # its extra or plugin is not installed here: it has no options to check
        out += list(_walk(parser, [name]))
    return out


def _numeric(action) -> bool:
    if action.nargs == 0 or isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
        return False  # flags (store_true ...) take no value
    default = action.default
    return (
        action.type in (int, float)
        or isinstance(action.type, Number)
        or (isinstance(default, (int, float)) and not isinstance(default, bool))
        or (isinstance(default, (list, tuple)) and any(isinstance(d, (int, float)) for d in default))
    )


OPTIONS = [(" ".join(path), p, a) for path, p, a in _commands() if _numeric(a)]
IDS = [f"{path} {a.option_strings[0] if a.option_strings else a.dest}" for path, _, a in OPTIONS]


def test_the_walk_sees_the_options():
    # a walk that found nothing would pass everything
    found = set(IDS)
    assert len(OPTIONS) >= 25
    assert {"campaign new --grid", "plan --max-incidence", "aim --max-incidence", "fuse --min-heads"} <= found
    if cli.missing_requirement(importlib.import_module("sldv_core.cli.scan")) is None:  # pymodbus is here
        assert {"scan --port", "controller-sim --delay", "register-targets --samples"} <= found
        assert len(OPTIONS) >= 55
    try:
        import sldv_pyvista  # noqa: F401
    except ImportError:
        return
    assert {"render --frequency", "render --frames", "register --separation"} <= found


@pytest.mark.parametrize("path, parser, action", OPTIONS, ids=IDS)
def test_each_numeric_option_has_a_range_type_and_says_its_range(path, parser, action):
    if action.choices is not None:
        assert action.help and all(str(abs(c)) in action.help for c in action.choices), action.help
        return
    assert isinstance(action.type, Number), f"{path} {action.option_strings}: type {action.type!r}, not a Number"
    shown = parser._get_formatter()._expand_help(action)
    assert str(action.type) in shown, f"{path} {action.option_strings}: help {shown!r} does not say {action.type}"
    defaults = action.default if isinstance(action.default, (list, tuple)) else [action.default]
    for d in defaults:  # the default is in the range too
        assert d is None or action.type(str(d)) == d


def _bad_values(t: Number) -> list[str]:
    bad = ["nan", "inf", "-inf", "x"]
    if t.low is not None:
        bad.append(f"{t.low:g}" if t.low_open else f"{t.low - 1:g}" if t.kind is int else f"{t.low - 0.5:g}")
    if t.high is not None:
        bad.append(f"{t.high:g}" if t.high_open else f"{t.high + 1:g}" if t.kind is int else f"{t.high + 0.5:g}")
    return bad


@pytest.mark.parametrize("path, parser, action", OPTIONS, ids=IDS)
def test_each_numeric_option_refuses_bad_values_with_one_line_naming_it(path, parser, action, capsys):
    flag = action.option_strings[0]
    n = action.nargs if isinstance(action.nargs, int) else 1
    bad = ["nan", "inf", "-inf", "x"] if action.choices is not None else _bad_values(action.type)
    for value in bad:
        if n > 1 and value.startswith("-") and not value[1:2].isdigit():
            continue  # "-inf" among several values reads as an option (argparse); alone it is --flag=-inf
        given = [f"{flag}={value}"] if n == 1 else [flag, *[value] * n]
        with pytest.raises(SystemExit) as exit_:
            cli.main([*path.split(), *given])
        out, err = capsys.readouterr()
        assert exit_.value.code == 2 and out == "", (value, out, err)
        assert err.count("\n") == 1 and err.startswith(f"sldv {path}: error: argument {flag}"), (value, err)
        if action.choices is None:
            assert str(action.type) in err, (value, err)


def test_the_messages_read_well(capsys):
    cases = [
        (["campaign", "new", "r.sldv", "--geometry", "g.stl", "--grid", "nan"],
         "sldv campaign new: error: argument --grid: must be a number > 0 mm; got nan"),
        (["aim", "r.sldv", "--placement", "P1", "--out", "s.csv", "--max-incidence", "200"],
         "sldv aim: error: argument --max-incidence: must be a number in [0, 90] degrees; got 200"),
        (["plan", "--max-incidence", "90"],
         "sldv plan: error: argument --max-incidence: must be a number in [0, 90) degrees; got 90"),
        (["correlate", "r.sldv", "m.unv", "--frequency", "-5"],
         "sldv correlate: error: argument --frequency: must be a number > 0 Hz; got -5"),
        (["fuse", "r.sldv", "--lines-per-block", "2.5"],
         "sldv fuse: error: argument --lines-per-block: must be an integer >= 1; got '2.5'"),
        (["plan", "--room", "0", "0", "0", "1", "1", "nan"],
         "sldv plan: error: argument --room: must be a finite number of mm; got nan"),
    ]  # fmt: skip
    for argv, line in cases:
        with pytest.raises(SystemExit) as exit_:
            cli.main(argv)
        assert exit_.value.code == 2
        assert (
            capsys.readouterr().err
            == f"{line} (see sldv {' '.join(argv[: 2 if argv[0] == 'campaign' else 1])} --help)\n"
        )


def test_help_shows_the_range_and_unit(capsys):
    with pytest.raises(SystemExit):
        cli.main(["campaign", "new", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "a grid of points over the surface, this far apart (> 0 mm)" in out


def test_a_command_run_alone_refuses_the_same_way():
    r = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli.fuse", "r.sldv", "--max-condition", "0.5"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == (
        "sldv fuse: error: argument --max-condition: must be a number >= 1; got 0.5 (see sldv fuse --help)\n"
    )


def test_the_check_catches_an_unchecked_option():
    # a parser with a bare type=float option and one without its range in the help fails the rules above
    p = argparse.ArgumentParser()
    p.add_argument("--bare", type=float, help="a number")
    p.add_argument("--silent", type=cli.positive("mm"), help="says nothing of its range")
    bare, silent = p._actions[1], p._actions[2]
    assert _numeric(bare) and not isinstance(bare.type, Number)
    assert str(silent.type) not in p._get_formatter()._expand_help(silent)
