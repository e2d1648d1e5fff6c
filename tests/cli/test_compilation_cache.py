"""The CLI's persistent compilation cache: where it is, how it is turned off, that it is reused.

Run in subprocesses (the cache is process-wide JAX configuration, fixed at the first
compilation; the suite itself runs with ``BAYESLAG_NO_CACHE=1``, tests/conftest.py).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

_PROBE = ("from bayeslag._internal.cache import enable_compilation_cache as e; import jax; "
          "p = e(); print(p, jax.config.jax_compilation_cache_dir)")


def _env(**values):
    env = {k: v for k, v in os.environ.items() if not k.startswith("BAYESLAG_")
           and k != "XDG_CACHE_HOME"}
    env.update(values)
    return env


def _probe(env):
    proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                          text=True, timeout=120)
    return proc


def test_location_and_switches(tmp_path):
    home = tmp_path / "xdg"
    out = _probe(_env(XDG_CACHE_HOME=str(home))).stdout.split()
    assert out == [str(home / "bayeslag" / "jax")] * 2 and (home / "bayeslag" / "jax").is_dir()
    moved = tmp_path / "moved"
    assert _probe(_env(BAYESLAG_CACHE_DIR=str(moved))).stdout.split() == [str(moved)] * 2
    off = _probe(_env(BAYESLAG_CACHE_DIR=str(tmp_path / "off"), BAYESLAG_NO_CACHE="1"))
    assert off.stdout.split() == ["None", "None"] and not (tmp_path / "off").exists()
    # a file where the folder should be: a clear error, naming it
    (tmp_path / "file").write_text("x")
    bad = _probe(_env(BAYESLAG_CACHE_DIR=str(tmp_path / "file")))
    assert bad.returncode != 0 and "is not a folder" in bad.stderr


def test_uncreatable_folder_runs_without_cache(tmp_path):
    """A cache folder that cannot be made (under a file: what a read-only home gives too)
    leaves the cache off; the command still runs."""
    (tmp_path / "file").write_text("x")
    out = _probe(_env(BAYESLAG_CACHE_DIR=str(tmp_path / "file" / "sub")))
    assert out.returncode == 0 and out.stdout.split() == ["None", "None"]


@pytest.mark.slow  # ~10 s of subprocesses (a cold and a warm limits); run by .ci/run
def test_second_command_reuses_the_cache(tmp_path):
    """Two identical ``limits`` processes: the first writes entries, the second reads them
    (no new entry) and prints the same numbers; ``--no-cache`` writes nothing."""
    cache = tmp_path / "cache"
    env = _env(BAYESLAG_CACHE_DIR=str(cache))
    from bayeslag.events import write_events

    from conftest import GRB, simulated_batch

    events = write_events(simulated_batch(GRB, 3).event_list(0), tmp_path / "g.fits")
    cmd = [sys.executable, "-m", "bayeslag.cli"]
    subprocess.run([*cmd, "--no-cache", "kappa", "--model", "JP", "--z", "1"], env=env,
                   check=True, capture_output=True, timeout=300)
    assert not cache.exists()  # --no-cache: nothing written
    limits = [*cmd, "limits", "--events", str(events), "--source", "grb090510_lat", "--model",
              "JP,DSR2", "--json"]
    first = subprocess.run(limits, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    entries = sorted(p.name for p in cache.iterdir() if p.name.endswith("-cache"))
    assert entries  # XLA executables of the small programs around the profile search
    # the stored executable of the profile in μ (bayeslag/_internal/exported.py)
    def stored() -> dict[str, tuple[int, bytes]]:  # loading touches the time, not the file
        return {p.name: (p.stat().st_ino, p.read_bytes())
                for p in (cache / "bayeslag-exported").glob("*.jaxexe")}

    exported = stored()
    assert exported
    second = subprocess.run(limits, env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0 and second.stdout == first.stdout
    assert sorted(p.name for p in cache.iterdir() if p.name.endswith("-cache")) == entries
    assert stored() == exported  # read, not compiled and stored again
