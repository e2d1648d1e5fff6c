"""The console command ends without Python's teardown (``bayeslag.cli.main.exit_process``).

In process, ``os._exit``, ``sys.exit`` and ``atexit._run_exitfuncs`` are replaced (running the
real ones would end or disturb the test process); in a subprocess the real ones run.
"""

from __future__ import annotations

import atexit
import importlib
import os
import subprocess
import sys
import threading

import pytest

# the module: the name bayeslag.cli.main is also the function main
cli_main = importlib.import_module("bayeslag.cli.main")


class _Ended(Exception):
    def __init__(self, how: str, status: int) -> None:
        super().__init__(how, status)
        self.how, self.status = how, status


@pytest.fixture
def ends(monkeypatch):
    ran = []
    monkeypatch.setattr(atexit, "_run_exitfuncs", lambda: ran.append("atexit"))

    def fast(status):
        raise _Ended("os._exit", status)

    def full(status):
        raise _Ended("sys.exit", status)

    monkeypatch.setattr(os, "_exit", fast)
    monkeypatch.setattr(sys, "exit", full)
    monkeypatch.delenv("BAYESLAG_FULL_EXIT", raising=False)
    return ran


@pytest.fixture
def alone(monkeypatch):
    """Only the main thread (another test may leave an idle pool thread behind)."""
    monkeypatch.setattr(threading, "enumerate", lambda: [threading.main_thread()])


def test_fast_exit_runs_atexit_then_os_exit(ends, alone):
    with pytest.raises(_Ended) as e:
        cli_main.exit_process(3)
    assert (e.value.how, e.value.status) == ("os._exit", 3) and ends == ["atexit"]


def test_a_status_of_none_is_zero_as_with_sys_exit(ends, alone):
    with pytest.raises(_Ended) as e:
        cli_main.exit_process(None)
    assert (e.value.how, e.value.status) == ("os._exit", 0)


def test_full_exit_on_request(ends, monkeypatch):
    monkeypatch.setenv("BAYESLAG_FULL_EXIT", "1")
    with pytest.raises(_Ended) as e:
        cli_main.exit_process(0)
    assert (e.value.how, e.value.status) == ("sys.exit", 0) and ends == []


def test_full_exit_while_another_thread_runs(ends):
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait, daemon=False)
    worker.start()
    try:
        with pytest.raises(_Ended) as e:
            cli_main.exit_process(0)
    finally:
        stop.set()
        worker.join()
    assert e.value.how == "sys.exit" and ends == []


def test_full_exit_when_stdout_cannot_be_flushed(ends, alone, monkeypatch):
    class Closed:
        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Closed())
    with pytest.raises(_Ended) as e:
        cli_main.exit_process(0)
    assert e.value.how == "sys.exit"


def test_the_command_keeps_its_output_and_status(tmp_path):
    """A real process: everything printed arrives, and the status is the command's."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("BAYESLAG_")}
    env["BAYESLAG_NO_CACHE"] = "1"
    code = ("import atexit, sys; atexit.register(lambda: print('atexit ran', flush=True)); "
            "from bayeslag.cli.main import exit_process, main; "
            "exit_process(main(sys.argv[1:]))")
    ok = subprocess.run([sys.executable, "-c", code, "models"], env=env, capture_output=True,
                        text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert "JP" in ok.stdout and ok.stdout.rstrip().endswith("atexit ran")
    bad = subprocess.run([sys.executable, "-m", "bayeslag.cli", "kappa", "--model", "nosuch",
                          "--z", "1"], env=env, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "nosuch" in bad.stderr
