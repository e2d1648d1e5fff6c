"""Fault suite, ``bayeslag simulate --intrinsic-lag`` (issue 14): bad values are refused first.

Each bad case runs one ``simulate`` in this process with one bad ``--intrinsic-lag`` and
asserts exit status 2, one stderr line naming the option (and the value or the sources of the
command), no traceback and no file changed or created in the working folder, as the other
bad-argument cases do (``test_arguments.py``; counted in the same group). The correct-result
cases write the events of the library call with the same τ and record τ in the file's notes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from faults.faultkit import assert_unchanged, snapshot

GROUP = "arguments"
pytestmark = pytest.mark.faults

GRB = "grb090510_lat"


def _simulate(tmp, *taus, name="sim.csv"):
    # a value starting with "-" as --intrinsic-lag=VALUE: Python 3.12's argparse reads -inf or
    # -1e6 as an option (it knows only -1 and -1.5 as negative numbers)
    extra = [a for tau in taus for a in
             ((f"--intrinsic-lag={tau}",) if tau.startswith("-") else ("--intrinsic-lag", tau))]
    return ["simulate", "--source", GRB, "--model", "JP", "--lag", "0", *extra,
            "--out", str(tmp / name)]


# (id, --intrinsic-lag values, words the message must contain)
CASES = [
    ("simulate-intrinsic-lag-nan", ["nan"], ["--intrinsic-lag", "finite", "nan"]),
    ("simulate-intrinsic-lag-inf", ["inf"], ["--intrinsic-lag", "finite", "inf"]),
    ("simulate-intrinsic-lag-minus-inf", ["-inf"], ["--intrinsic-lag", "finite"]),
    ("simulate-intrinsic-lag-word", ["slow"], ["--intrinsic-lag", "number", "slow"]),
    ("simulate-intrinsic-lag-empty", [""], ["--intrinsic-lag", "number"]),
    ("simulate-intrinsic-lag-unknown-source", ["nosuch=1"],
     ["--intrinsic-lag", "unknown source", "nosuch", GRB]),
    ("simulate-intrinsic-lag-no-source-name", ["=1"], ["--intrinsic-lag", "unknown source"]),
    ("simulate-intrinsic-lag-source-nan", [f"{GRB}=nan"], ["--intrinsic-lag", "finite"]),
    ("simulate-intrinsic-lag-source-empty", [f"{GRB}="], ["--intrinsic-lag", "number"]),
    ("simulate-intrinsic-lag-twice", ["1", "2"], ["--intrinsic-lag", "two values"]),
    ("simulate-intrinsic-lag-source-twice", [f"{GRB}=1", "GRB 090510=2"],
     ["--intrinsic-lag", GRB, "twice"]),
    ("simulate-intrinsic-lag-beyond-window", ["1e6"], ["window", "intrinsic lag"]),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_intrinsic_lag(case, tmp_path, cli):
    """One bad --intrinsic-lag: exit 2, one line naming it, nothing written or changed."""
    _name, taus, words = case
    (tmp_path / "old.csv").write_text("time [s],energy [TeV]\n1,1\n")
    before = snapshot(tmp_path)
    cli(*_simulate(tmp_path, *taus)).error(2, *words)
    assert_unchanged(before, tmp_path)
    assert snapshot(tmp_path).keys() == before.keys(), "a bad command must not create files"


@pytest.mark.parametrize("taus", [["-5e-1"], [f"{GRB}=-0.5"], ["3", "GRB090510=-0.5"]],
                         ids=["every-source", "source-name", "alias-overrides-every"])
def test_intrinsic_lag_writes_the_library_events(taus, tmp_path, cli):
    """Both forms write the events of ``simulate(..., intrinsic_lag=-0.5)``; τ is in the notes."""
    from bayeslag.events import read_events
    from bayeslag.simulate import simulate

    out = cli(*_simulate(tmp_path, *taus, name="tau.fits"), "--seed", "9", "--json").ok()
    assert json.loads(out.stdout)["intrinsic_lag"] == -0.5
    ev = read_events(tmp_path / "tau.fits")
    ref = simulate(9, GRB, "JP", 0.0, intrinsic_lag=-0.5).event_list(0)
    np.testing.assert_array_equal(ev.time, ref.time)
    np.testing.assert_array_equal(ev.energy, ref.energy)
    assert any("intrinsic lag tau = -0.5 s/TeV^1 in the source frame" in n
               for n in ev.meta.notes), ev.meta.notes
