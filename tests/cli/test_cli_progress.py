"""Progress bars: on when stderr is a terminal, off with --no-progress, never in pipes/tests."""

from __future__ import annotations

import importlib
import io
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bayeslag.cli import main
from bayeslag.cli._progress import StepBar, is_terminal, progress_enabled, write_line

GRB = "grb090510_lat"


class FakeTTY(io.StringIO):
    """A stderr that says it is a terminal (what a user's shell gives)."""

    def isatty(self) -> bool:
        return True


class Args:
    def __init__(self, progress):
        self.progress = progress


def test_enabled_by_the_option_else_by_the_terminal():
    tty, pipe = FakeTTY(), io.StringIO()
    assert progress_enabled(Args(None), tty) is True
    assert progress_enabled(Args(None), pipe) is False
    assert progress_enabled(Args(False), tty) is False  # --no-progress
    assert progress_enabled(Args(True), pipe) is True  # --progress
    assert progress_enabled(object(), pipe) is False  # a command without the option


def test_is_terminal_of_odd_streams():
    closed = io.StringIO()
    closed.close()
    assert not is_terminal(None) and not is_terminal(closed) and not is_terminal(object())
    assert not is_terminal(io.StringIO()) and is_terminal(FakeTTY())


def test_step_bar_counts_steps_and_disabled_prints_nothing():
    out = FakeTTY()
    with StepBar("demo", 3, True, refresh_s=0.05, file=out) as bar:
        bar.step("first")
        bar.step("second")
        time.sleep(0.2)  # the redraw thread moves the elapsed time during a long step
        bar.step("third")
    text = out.getvalue()
    for expected in ("demo: first [0/3", "demo: second [1/3", "demo: third [2/3"):
        assert expected in text, text
    assert "[3/3" in text  # the last step is counted when the block ends
    assert text.count("demo: second") >= 2  # redrawn while it ran
    assert bar._thread is not None and not bar._thread.is_alive()
    quiet = FakeTTY()
    with StepBar("demo", 3, False, file=quiet) as bar:
        bar.step("first")
    assert quiet.getvalue() == "" and bar._thread is None


def test_step_bar_status_line_and_error_exit():
    out = FakeTTY()
    with pytest.raises(RuntimeError), StepBar("demo", None, True, file=out) as bar:
        bar.step("working")
        raise RuntimeError("boom")
    assert "demo: working [00:00]" in out.getvalue()
    assert not bar._thread.is_alive()


def test_step_bar_counts_the_units_of_a_library_call():
    """StepBar.on_progress is a library call's on_progress(done, total, what): the status line
    then counts the units, and the exit adds no step of its own."""
    out = io.StringIO()
    with StepBar("demo", None, True, refresh_s=0.05, file=out) as bar:
        bar.step("waiting")
        bar.on_progress(0, 3, "3 units")
        bar.on_progress(1, 3, "first")
        bar.on_progress(3, 3, "last")
        total = bar._bar.total
        n = bar._bar.n
    text = out.getvalue()
    assert "demo: 3 units [0/3" in text and "demo: first done [1/3" in text
    assert "demo: last done [3/3" in text and (total, n) == (3, 3)
    quiet = io.StringIO()
    with StepBar("demo", None, False, file=quiet) as bar:
        bar.on_progress(1, 2, "nothing shown")
    assert quiet.getvalue() == ""


def test_write_line_keeps_the_text_whole(capsys):
    err = FakeTTY()
    with StepBar("demo", 2, True, refresh_s=0.05, file=err) as bar:
        bar.step("first")
        write_line("a warning line", err)
        bar.write("a result line")
    assert "a warning line\n" in err.getvalue()
    assert capsys.readouterr().out == "a result line\n"


def _simulate(tmp_path, name, *extra):
    out = tmp_path / name
    rc = main(["simulate", "--source", GRB, "--model", "JP", "--lag", "0", "--seed", "4",
               "--realizations", "2", "--out", str(out), *extra])
    assert rc == 0
    return out


def test_simulate_no_bars_when_stderr_is_not_a_terminal(tmp_path, capsys):
    _simulate(tmp_path, "a.csv")
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out.startswith("wrote ")


def test_simulate_bars_on_a_terminal_and_off_with_no_progress(tmp_path, capsys,
                                                             monkeypatch):
    from bayeslag.events import read_events

    tty = FakeTTY()
    monkeypatch.setattr(sys, "stderr", tty)
    a = _simulate(tmp_path, "a.csv")
    text = tty.getvalue()
    assert "simulate: 2 realisation(s) of grb090510_lat" in text
    assert "simulate: writing a.csv [2/3" in text and "[3/3" in text
    assert capsys.readouterr().out == f"wrote {a}\n"  # stdout unchanged

    quiet = FakeTTY()
    monkeypatch.setattr(sys, "stderr", quiet)
    b = _simulate(tmp_path, "b.csv", "--no-progress")
    assert quiet.getvalue() == ""
    # the bars change nothing in the results
    ea, eb = read_events(a), read_events(b)
    np.testing.assert_array_equal(ea.time, eb.time)
    np.testing.assert_array_equal(ea.energy, eb.energy)
    np.testing.assert_array_equal(ea.realization, eb.realization)


def test_simulate_progress_forced_into_a_pipe(tmp_path, capsys):
    _simulate(tmp_path, "c.csv", "--progress", "--split")
    err = capsys.readouterr().err
    assert "simulate: writing c_0000.csv [1/3" in err and "writing c_0001.csv" in err


def test_intrinsic_bar_counts_its_parts(capsys, monkeypatch):
    calls = []

    def fake_run_intrinsic(out, *, parts, **kwargs):
        calls.append(list(parts))
        return {parts[0]: {"wall_s": 0.0, "table": [f"row of {parts[0]}"]}}

    monkeypatch.setattr("bayeslag.workflows.intrinsic.run_intrinsic", fake_run_intrinsic)
    tty = FakeTTY()
    monkeypatch.setattr(sys, "stderr", tty)
    assert main(["intrinsic", "--out", "unused", "--parts", "degeneracy,template"]) == 0
    # one call per part (each writes its own folder), counted by the bar
    assert calls == [["degeneracy"], ["template"]]
    assert "intrinsic: part degeneracy [0/2" in tty.getvalue()
    assert "intrinsic: part template [1/2" in tty.getvalue()
    out = capsys.readouterr().out
    assert out.index("row of degeneracy") < out.index("row of template")


def test_real_prints_its_lines_above_the_status_line(tmp_path, capsys, monkeypatch):
    def fake_real_data(data, out, *, log, **kwargs):
        log("grb090510-lat: card built")
        log("  limits, Λ subluminal [E_P]: JP 1.2")
        return {"grb090510-lat": {}}

    monkeypatch.setattr(importlib.import_module("bayeslag.workflows.real"), "real_data",
                        fake_real_data)
    tty = FakeTTY()
    monkeypatch.setattr(sys, "stderr", tty)
    assert main(["real", "--data", str(tmp_path), "--out", str(tmp_path / "r"),
                 "--parts", "grb090510-lat"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines() == ["grb090510-lat: card built",
                                "  limits, Λ subluminal [E_P]: JP 1.2", f"wrote {tmp_path / 'r'}"]
    assert "real: grb090510-lat [00:00]" in tty.getvalue()
    # --json: the log lines go to stderr, stdout holds the JSON object alone
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert main(["real", "--data", str(tmp_path), "--out", str(tmp_path / "r"),
                 "--parts", "grb090510-lat", "--json"]) == 0
    assert capsys.readouterr().out.strip() == '{"grb090510-lat": {}}'
    assert "card built" in sys.stderr.getvalue() and "real:" not in sys.stderr.getvalue()


@pytest.fixture(scope="module")
def grb_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("progress") / "grb.csv"
    assert main(["simulate", "--source", GRB, "--model", "JP", "--lag", "0", "--seed", "2",
                 "--out", str(path)]) == 0
    return path


@pytest.mark.parametrize(("tty", "extra", "expected"), [
    (False, [], False), (True, [], True), (True, ["--no-progress"], False),
    (False, ["--progress"], True)])
@pytest.mark.parametrize("command", ["fit", "compare", "reproduce"])
def test_sampler_and_study_bars_follow_the_option(grb_file, tmp_path, monkeypatch, capsys,
                                                  command, tty, extra, expected):
    """fit, compare and reproduce hand the same decision to the sampler's/study's bars."""
    seen = {}

    def record(*args, **kwargs):
        seen["progress"] = kwargs["progress"]
        raise KeyboardInterrupt  # stop before any work: the decision is what is tested

    module, name = {"fit": ("bayeslag.workflows.fit", "run_fit"),
                    "compare": ("bayeslag.workflows.compare", "run_compare"),
                    "reproduce": ("bayeslag.workflows.reproduce", "reproduce")}[command]
    # the module itself (bayeslag.workflows exports a function named like the module)
    monkeypatch.setattr(importlib.import_module(module), name, record)
    events = ["--events", str(grb_file), "--source", GRB]
    argv = {"fit": ["fit", "--model", "JP", *events],
            "compare": ["compare", "--models", "JP,SpaM", "--evidence", "quadrature", *events],
            "reproduce": ["reproduce", "--quick"]}[command]
    if tty:
        monkeypatch.setattr(sys, "stderr", FakeTTY())
    assert main([*argv, "--out", str(tmp_path / "out"), *extra]) == 130
    assert seen == {"progress": expected}
@pytest.mark.slow  # ~5 s (a subprocess in a pseudo-terminal); run by .ci/run
@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
def test_bar_shown_in_a_real_terminal(tmp_path):
    """A subprocess in a pseudo-terminal: what a user sees (bars by default).

    The terminal reports no size (0 × 0, as some pseudo-terminals do): the bar is drawn
    anyway, at the fallback width.
    """
    import select
    import subprocess

    exe = shutil.which("bayeslag") or str(Path(sys.executable).parent / "bayeslag")
    if not Path(exe).exists():
        pytest.skip("bayeslag console script not installed in this environment")
    out = tmp_path / "pty.csv"
    master, slave = os.openpty()
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    proc = subprocess.Popen([exe, "simulate", "--source", GRB, "--model", "JP", "--lag", "0",
                             "--out", str(out)], stdin=slave, stdout=slave, stderr=slave,
                            close_fds=True, env=env)
    os.close(slave)
    raw = b""
    deadline = time.time() + 300
    try:
        while time.time() < deadline:
            ready, _, _ = select.select([master], [], [], 1.0)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:  # the child closed the terminal
                    break
                if not chunk:
                    break
                raw += chunk
            elif proc.poll() is not None:
                break
        status = proc.wait(timeout=60)
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
    text = raw.decode("utf-8", "replace")
    assert status == 0, text
    assert "\rsimulate: 1 realisation(s) of grb090510_lat [0/2" in text, text
    assert "simulate: writing pty.csv [1/2" in text, text
    assert f"wrote {out}" in text and out.exists()


@pytest.mark.slow  # ~9 s of one worker: run by .ci/run (the default run's 5-minute bar)
def test_coverage_status_line_counts_its_units(capsys):
    """``coverage --progress``: the simulation of each source, then the analysis (2 units),
    counted on stderr; the JSON on stdout is that of a run without the line."""
    argv = ["coverage", "--source", GRB, "--model", "JP", "--lag", "0", "--realizations", "2",
            "--seed", "2", "--json"]
    assert main([*argv, "--progress"]) == 0
    shown = capsys.readouterr()
    assert f"coverage: simulation of {GRB} done [1/2" in shown.err, shown.err
    assert "coverage: limits with JP done [2/2" in shown.err, shown.err
    assert main([*argv, "--no-progress"]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and quiet.out.replace("\n", "") != ""
    import json

    a, b = json.loads(shown.out), json.loads(quiet.out)
    a.pop("provenance", None), b.pop("provenance", None)
    assert a == b
