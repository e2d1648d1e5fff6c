"""Fault cases of the real-data path (issue 13): ``source build``, ``events --out``,
``limits --profile-out``, ``real`` and ``reproduce --combinations``.

Each case is one bad option or input: exit 2, one line naming the option and the numbers, and
nothing written or changed (the output folder and the inputs are compared byte for byte).
"""

from __future__ import annotations

import numpy as np
import pytest

from faults.faultkit import assert_unchanged, snapshot

pytestmark = pytest.mark.faults
GROUP = "real-data path: source build, selections, real"


@pytest.fixture(scope="module")
def photons(tmp_path_factory):
    """A photon list with directions (60 photons around RA 10, Dec −20) and one without."""
    folder = tmp_path_factory.mktemp("photons")
    rng = np.random.default_rng(5)
    n = 60
    t = np.sort(rng.uniform(0.0, 10.0, n))
    e = np.exp(rng.uniform(np.log(0.1), np.log(10.0), n))
    ra = 10.0 + rng.normal(0.0, 0.1, n)
    dec = -20.0 + rng.normal(0.0, 0.1, n)
    lines = ["# source: x", "time [s],energy [TeV],ra [deg],dec [deg]"]
    rows = zip(t.tolist(), e.tolist(), ra.tolist(), dec.tolist(), strict=True)
    lines += [f"{a!r},{b!r},{c!r},{d!r}" for a, b, c, d in rows]
    (folder / "ph.csv").write_text("\n".join(lines) + "\n")
    (folder / "nodir.csv").write_text("time [s],energy [TeV]\n" + "\n".join(
        f"{a!r},{b!r}" for a, b in zip(t.tolist(), e.tolist(), strict=True)) + "\n")
    return folder


def _build(folder, tmp, *extra, events=None):
    argv = ["source", "build", "--events", str(events or folder / "ph.csv"), "--name", "x",
            "--redshift", "0.5", "--ra", "10", "--dec", "-20", "--on-region", "1",
            "--reference-time", "5", "--t-window", "-5:5", "--template-band", "0.1:0.5",
            "--fit-band", "0.5:10", "--out", str(tmp / "c.toml"), "--events-out",
            str(tmp / "e.csv")]
    for i in range(0, len(extra), 2):
        if extra[i] in argv:
            argv[argv.index(extra[i]) + 1] = extra[i + 1]
        else:
            argv += [extra[i], extra[i + 1]]
    return argv


CASES = [
    ("build-bands-overlap", lambda p, t: _build(p, t, "--fit-band", "0.3:10"),
     ["--template-band", "overlaps"]),
    ("build-fit-band-empty", lambda p, t: _build(p, t, "--fit-band", "20:30"),
     ["--fit-band", "holds 0"]),
    ("build-template-band-too-few", lambda p, t: _build(p, t, "--template-band", "0.1:0.102"),
     ["--template-band"]),
    ("build-reference-outside", lambda p, t: _build(p, t, "--reference-time", "1e9"),
     ["--reference-time", "outside"]),
    ("build-no-directions", lambda p, t: _build(p, t, events=p / "nodir.csv"),
     ["--on-region", "RA/DEC"]),
    ("build-window-one-number", lambda p, t: _build(p, t, "--t-window", "5"), ["--t-window"]),
    ("build-window-reversed", lambda p, t: _build(p, t, "--t-window", "4:-1"), ["--t-window"]),
    ("build-window-nan", lambda p, t: _build(p, t, "--t-window", "nan:1"), ["--t-window"]),
    ("build-template-kind", lambda p, t: _build(p, t, "--template", "histogram"),
     ["--template"]),
    ("build-redshift-negative", lambda p, t: _build(p, t, "--redshift", "-1"), ["redshift"]),
    ("build-dec-out-of-range", lambda p, t: _build(p, t, "--dec", "95"), ["dec"]),
    ("build-psf-scale-word", lambda p, t: _build(p, t, "--on-region", "psf:wide"),
     ["--on-region"]),
    ("build-name-bad", lambda p, t: _build(p, t, "--name", "1bad name"), ["--name"]),
    ("build-out-exists", lambda p, t: _build(p, t, "--out", str(t / "old.toml")),
     ["--overwrite"]),
    ("build-card-is-events", lambda p, t: _build(p, t, "--events-out", str(t / "c.toml")),
     ["both"]),
    ("build-glob-matches-nothing", lambda p, t: _build(p, t, events=p / "nothing*.csv"),
     ["nothing*.csv"]),
    ("build-template-option-unknown", lambda p, t: _build(p, t, "--template-option",
                                                          "colour=blue"),
     ["colour"]),
    ("events-out-exists", lambda p, t: ["events", str(p / "ph.csv"), "--out",
                                        str(t / "old.toml")], ["--overwrite"]),
    ("events-out-under-a-file", lambda p, t: ["events", str(p / "ph.csv"), "--out",
                                              str(t / "old.toml" / "sel.csv")],
     ["old.toml", "is a file"]),
    ("real-no-data", lambda p, t: ["real", "--data", str(t / "none"), "--out",
                                   str(t / "real")], ["--data"]),
    ("real-unknown-part", lambda p, t: ["real", "--data", str(p), "--out", str(t / "real"),
                                        "--parts", "crab"], ["crab"]),
    ("reproduce-combination-malformed", lambda p, t: ["reproduce", "--quick", "--combinations",
                                                      "AGN", "--out", str(t / "rep")],
     ["--combinations", "NAME=SOURCE+SOURCE"]),
    ("reproduce-combination-unknown-source", lambda p, t: [
        "reproduce", "--quick", "--combinations", "X=crab+vela", "--out", str(t / "rep")],
     ["crab"]),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_real_data_option(case, photons, tmp_path, cli):
    """One bad option of the real-data path: exit 2, one line naming it, nothing written."""
    _name, build, words = case
    (tmp_path / "old.toml").write_text("# someone's card\n")
    before, inputs = snapshot(tmp_path), snapshot(photons)
    cli(*build(photons, tmp_path)).error(2, *words)
    assert_unchanged(before, tmp_path)
    assert snapshot(tmp_path).keys() == before.keys(), "a bad command must not create files"
    assert_unchanged(inputs, photons)


def test_profile_out_exists_is_refused(photons, tmp_path, cli):
    """``limits --profile-out`` onto an existing file: refused before anything is computed."""
    card, events = tmp_path / "c.toml", tmp_path / "e.csv"
    cli(*_build(photons, tmp_path)).ok()
    old = tmp_path / "old.csv"
    old.write_text("someone's profile\n")
    before = snapshot(tmp_path)
    cli("limits", "--events", str(events), "--source", str(card), "--model", "JP",
        "--profile-out", str(old)).error(2, "--overwrite")
    assert_unchanged(before, tmp_path)
