"""``--help`` of every command: each option explained with its default, examples that parse."""

from __future__ import annotations

import argparse
import re
import shlex

import pytest

from bayeslag.cli import build_parser, main
from bayeslag.cli._help import HelpFormatter, examples_text, wrap_command

#: The commands that run for more than a few seconds: they all take --progress/--no-progress.
LONG_COMMANDS = ("simulate", "coverage", "fit", "compare", "reproduce", "real", "intrinsic",
                 "design", "pulsar", "reconstruct")


def _parsers(parser: argparse.ArgumentParser, name: str = "bayeslag"):
    """(name, parser) of the command and of every sub-command below it, recursively."""
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _parsers(sub, f"{name} {sub_name}")


PARSERS = dict(_parsers(build_parser()))


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_every_command_is_walked():
    names = set(PARSERS)
    for module in ("models", "kappa", "sources", "simulate", "events", "source",
                   "source build", "limits", "coverage", "fit", "compare", "reproduce", "real",
                   "intrinsic"):
        assert f"bayeslag {module}" in names


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_every_option_has_help_and_every_command_an_example(name):
    parser = PARSERS[name]
    missing = [a.option_strings for a in parser._actions
               if a.option_strings and not (a.help or "").strip()]
    assert not missing, f"{name}: options without help: {missing}"
    text = parser.format_help()
    assert "Example" in text or "example" in text, f"{name} --help has no example"


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_examples_parse(name):
    """Every example command line of a --help parses with bayeslag's own parser."""
    epilog = PARSERS[name].epilog or ""
    joined = re.sub(r"\\\n\s*", " ", epilog)  # the continuation lines of long commands
    commands = [line.strip() for line in joined.splitlines()
                if line.strip().startswith("bayeslag ")]
    assert commands, f"{name}: no example command line"
    for command in commands:
        argv = shlex.split(command)[1:]
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:  # a usage error (exit 2): the example is wrong
            pytest.fail(f"{name}: example does not parse (exit {exc.code}): {command}")
        assert args.command == argv[0] or argv[0].startswith("-")


def test_defaults_are_shown_where_they_say_something():
    fit = _flat(PARSERS["bayeslag fit"].format_help())
    assert "NUTS draws per chain (default: 1000)" in fit
    assert "--num-chains N NUTS chains (at least 2: R-hat compares them) (default: 4)" in fit
    assert "(default: 73.0)" in fit and "(default: 0.315)" in fit
    # flags and options without a default value say nothing about it
    assert "(default: False)" not in fit and "(default: None)" not in fit
    simulate = _flat(PARSERS["bayeslag simulate"].format_help())
    assert "(default: fixed)" in simulate and "(default: 1)" in simulate
    assert "default 0; write a negative value" in simulate
    assert "(default: None)" not in simulate
    # a help text that already names its default is not given a second one
    limits = _flat(PARSERS["bayeslag limits"].format_help())
    assert "error (default) or drop" in limits and "(default: raise)" not in limits


def test_formatter_appends_the_default_only_when_useful():
    p = argparse.ArgumentParser(formatter_class=HelpFormatter, epilog="Example:\n  x  y")
    p.add_argument("--n", type=int, default=5, help="a count")
    p.add_argument("--s", default="a,b", help="a list (default: both)")
    p.add_argument("--flag", action="store_true", help="a flag")
    p.add_argument("--none", default=None, help="nothing")
    text = _flat(p.format_help())
    assert "a count (default: 5)" in text
    assert "a list (default: both)" in text and "(default: a,b)" not in text
    assert "a flag" in text and "(default: False)" not in text
    assert "(default: None)" not in text
    assert "\n  x  y" in p.format_help()  # the examples keep their lines and spacing


def test_long_example_lines_continue_with_a_backslash():
    command = "bayeslag fit " + " ".join(f"--option-{i} value{i}" for i in range(12))
    lines = wrap_command(command, width=40)
    assert len(lines) > 1 and all(line.endswith(" \\") for line in lines[:-1])
    assert all(len(line) <= 40 + len(" --option-10 value10") for line in lines)
    assert shlex.split(" ".join(line.rstrip("\\") for line in lines)) == shlex.split(command)
    text = examples_text([("a comment", command)])
    assert text.startswith("Example:\n  # a comment\n  bayeslag fit")


@pytest.mark.parametrize("command", LONG_COMMANDS)
def test_long_commands_take_progress_and_no_progress(command):
    options = {s for a in PARSERS[f"bayeslag {command}"]._actions for s in a.option_strings}
    assert {"--progress", "--no-progress"} <= options, command
    help_text = _flat(PARSERS[f"bayeslag {command}"].format_help())
    assert "default: on when stderr is a terminal" in help_text


def test_no_progress_still_accepted_where_it_was(capsys):
    """``--no-progress`` of fit and reproduce and ``--progress`` of compare keep working."""
    parser = build_parser()
    fit = parser.parse_args(["fit", "--model", "JP", "--out", "x", "--no-progress"])
    compare = parser.parse_args(["compare", "--models", "JP,SpaM", "--out", "x",
                                 "--progress"])
    reproduce = parser.parse_args(["reproduce", "--out", "x", "--no-progress"])
    default = parser.parse_args(["simulate", "--source", "S", "--model", "JP", "--lag", "0",
                                 "--out", "x.fits"])
    assert fit.progress is False and reproduce.progress is False
    assert compare.progress is True and default.progress is None


def test_help_of_a_command_exits_zero(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["limits", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "Examples:" in out and "bayeslag limits --events grb.fits" in out


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_help_shows_no_doubled_percent_sign(name):
    """'95 %' in every help text: argparse %-formats option help and the command list, not a
    description, so a '%%' written for the one must not show in the other."""
    assert "%%" not in PARSERS[name].format_help(), name


def test_ctrl_c_swallowed_by_a_gc_callback_still_exits_130(monkeypatch, capsys):
    """A KeyboardInterrupt raised where Python ignores exceptions (a ``__del__``, as JAX's
    gc callback in the fault suite's Ctrl-C case) exits 130 with one line, no traceback; the
    command's own return is kept otherwise, and the hook is restored."""
    import gc
    import importlib
    import sys

    from bayeslag.cli import models

    cli_main = importlib.import_module("bayeslag.cli.main")

    class Interrupts:
        def __del__(self):
            raise KeyboardInterrupt

    real_run = models.run

    def run(args):
        Interrupts()  # freed at once: its __del__ raises, Python reports it as unraisable
        gc.collect()
        return real_run(args)

    hook = sys.unraisablehook
    monkeypatch.setattr(models, "run", run)
    assert cli_main.main(["models"]) == cli_main.EXIT_INTERRUPTED
    err = capsys.readouterr().err
    assert "bayeslag models: interrupted as the work finished" in err
    assert "Traceback" not in err and err.count("\n") == 1
    assert sys.unraisablehook is hook
    monkeypatch.setattr(models, "run", real_run)
    assert cli_main.main(["models"]) == 0
