"""Fault suite, bad arguments: every option is checked before any work starts.

Each case runs one command in this process with one bad option and asserts exit status 2, one
line on stderr naming the option (the CLI flag, never the Python argument), no traceback and no
file changed or created in the working folder. The ``--realization`` cases check the label
semantics: ``--realization K`` analyses the realisation *labelled* K (a missing label is an
error listing the labels present), which on main selected the K-th one present.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from faults.faultkit import assert_unchanged, snapshot

GROUP = "arguments"
pytestmark = pytest.mark.faults

GRB = "grb090510_lat"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A one-realisation CSV of GRB 090510 and a four-realisation CSV with label 1 removed."""
    from bayeslag.events import EventList, write_events
    from bayeslag.simulate import simulate

    folder = tmp_path_factory.mktemp("args")
    one = write_events(simulate(11, GRB, "JP", 0.0).event_list(0), folder / "one.csv")
    batch = simulate(12, GRB, "JP", 5.0, num_realizations=4)
    parts = [batch.event_list(i) for i in (0, 2, 3)]
    gap = write_events(EventList(np.concatenate([p.time for p in parts]),
                                 np.concatenate([p.energy for p in parts]),
                                 realization=np.repeat([0, 2, 3], [len(p) for p in parts]),
                                 meta=parts[0].meta), folder / "gap.csv")
    only2 = write_events(batch.event_list(2), folder / "only2.csv")
    outside = folder / "outside.csv"  # no source line; one photon 10^6 s after the trigger
    outside.write_text("time [s],energy [TeV]\n0.5,0.01\n1000000,0.02\n")
    bad = folder / "bad.csv"  # one NaN energy among good rows
    bad.write_text("time [s],energy [TeV]\n0.6,0.01\n0.7,nan\n0.8,0.02\n")
    return {"one": one, "gap": gap, "only2": only2, "outside": outside, "bad": bad,
            "folder": folder}


def _limits(path, *extra):
    return ["limits", "--events", str(path), "--source", GRB, "--model", "JP", *extra]


def _simulate(tmp, *extra):
    return ["simulate", "--source", GRB, "--model", "JP", "--lag", "0",
            "--out", str(tmp / "sim.csv"), *extra]


def _fit(path, tmp, *extra):
    return ["fit", "--model", "JP", "--events", str(path), "--source", GRB, "--out",
            str(tmp / "fit"), "--num-warmup", "5", "--num-samples", "5", "--num-chains", "2",
            "--no-progress", "--no-dashboard", *extra]


def _compare(path, tmp, *extra):
    return ["compare", "--models", "JP,SpaM", "--evidence", "quadrature", "--events",
            str(path), "--source", GRB, "--out", str(tmp / "cmp"), *extra]


# (id, argv builder, words the message must contain)
CASES = [
    # parser-level: unknown commands and options, missing or malformed values
    ("unknown-command", lambda f, t: ["frobnicate"], ["invalid choice"]),
    ("unknown-option", lambda f, t: ["kappa", "--model", "JP", "--z", "1", "--frob"],
     ["--frob"]),
    ("simulate-missing-out", lambda f, t: ["simulate", "--source", GRB, "--model", "JP",
                                           "--lag", "0"], ["--out"]),
    ("simulate-lag-nan", lambda f, t: [*_simulate(t)[:6], "nan", "--out", str(t / "x.csv")],
     ["--lag", "finite"]),
    ("simulate-lag-inf", lambda f, t: [*_simulate(t)[:6], "inf", "--out", str(t / "x.csv")],
     ["--lag", "finite"]),
    ("simulate-lag-word", lambda f, t: [*_simulate(t)[:6], "fast", "--out", str(t / "x.csv")],
     ["--lag"]),
    ("simulate-lag-beyond-window", lambda f, t: [*_simulate(t)[:6], "1e5", "--out",
                                                 str(t / "x.csv")], ["window"]),
    ("simulate-boost-zero", lambda f, t: _simulate(t, "--boost", "0"), ["--boost"]),
    ("simulate-boost-negative", lambda f, t: _simulate(t, "--boost", "-2"), ["--boost"]),
    ("simulate-boost-nan", lambda f, t: _simulate(t, "--boost", "nan"), ["--boost"]),
    ("simulate-boost-huge", lambda f, t: _simulate(t, "--boost", "1e12"), ["--boost"]),
    ("simulate-realizations-zero", lambda f, t: _simulate(t, "--realizations", "0"),
     ["--realizations"]),
    ("simulate-realizations-negative", lambda f, t: _simulate(t, "--realizations", "-3"),
     ["--realizations"]),
    ("simulate-realizations-float", lambda f, t: _simulate(t, "--realizations", "1e9"),
     ["--realizations"]),
    ("simulate-realizations-1e8", lambda f, t: _simulate(t, "--realizations", "100000000"),
     ["--realizations"]),
    ("simulate-memory", lambda f, t: _simulate(t, "--realizations", "900000", "--boost",
                                               "1000"), ["memory", "--realizations"]),
    ("simulate-seed-negative", lambda f, t: _simulate(t, "--seed", "-1"), ["--seed"]),
    ("simulate-seed-2**70", lambda f, t: _simulate(t, "--seed", str(2**70)), ["--seed"]),
    ("simulate-seed-word", lambda f, t: _simulate(t, "--seed", "abc"), ["--seed"]),
    ("simulate-mode", lambda f, t: _simulate(t, "--mode", "random"), ["--mode"]),
    ("simulate-out-suffix", lambda f, t: [*_simulate(t)[:-1], str(t / "sim.txt")], [".fits"]),
    ("simulate-out-no-folder", lambda f, t: [*_simulate(t)[:-1], str(t / "no" / "x.csv")],
     ["does not exist"]),
    ("simulate-out-is-folder", lambda f, t: [*_simulate(t)[:-1], str(t / "d.csv")],
     ["folder"]),
    ("simulate-param-malformed", lambda f, t: _simulate(t, "--param", "eta3"),
     ["--param", "NAME=VALUE"]),
    ("simulate-param-nan", lambda f, t: _simulate(t, "--param", "x=nan"), ["finite"]),
    ("simulate-unknown-model", lambda f, t: ["simulate", "--source", GRB, "--model", "NOPE",
                                             "--lag", "0", "--out", str(t / "x.csv")],
     ["NOPE"]),
    ("simulate-unknown-source", lambda f, t: ["simulate", "--source", "nowhere", "--model",
                                              "JP", "--lag", "0", "--out", str(t / "x.csv")],
     ["nowhere"]),
    ("simulate-order-missing", lambda f, t: _simulate(t, "--order", "7"), ["order"]),
    ("simulate-order-word", lambda f, t: _simulate(t, "--order", "two"), ["--order"]),
    ("simulate-exists", lambda f, t: [*_simulate(t)[:-1], str(t / "old.csv")], ["--overwrite"]),
    # outputs beside the one named, existing files (found by a review after the first suite)
    ("coverage-out-exists", lambda f, t: ["coverage", "--source", GRB, "--realizations", "2",
                                          "--out", str(t / "old.csv")], ["--overwrite"]),
    ("kappa-plot-pdf-exists", lambda f, t: ["kappa", "--plot", str(t / "old.png")],
     ["old.pdf", "--overwrite"]),
    ("kappa-plot-with-param", lambda f, t: ["kappa", "--plot", str(t / "k.png"), "--model",
                                            "DSR", "--param", "eta3=5"], ["--param"]),
    ("light-curve-provenance-exists", lambda f, t: ["events", str(f["one"]), "--light-curve",
                                                    str(t / "old.png")],
     ["old.pdf", "--overwrite"]),
    ("limits-H0-tiny", lambda f, t: _limits(f["one"], "--H0", "1e-300"), ["--H0"]),
    ("fit-one-chain", lambda f, t: _fit(f["one"], t, "--num-chains", "1"), ["--num-chains"]),
    ("fit-card-without-lag", lambda f, t: [*_fit(f["one"], t), "--model", "DSR", "--param",
                                           "eta1=0", "--param", "eta2=0", "--param", "eta3=0"],
     ["κ_*"]),
    ("fit-lambda-prior-far", lambda f, t: _fit(f["one"], t, "--lambda-prior", "normal:1e308:1"),
     ["--lambda-prior"]),
    ("compare-prior-excluded", lambda f, t: [*_compare(f["one"], t), "--lambda-prior",
                                             "loguniform-scale:1:1e10"], ["--lambda-prior"]),
    ("fit-out-under-a-file", lambda f, t: [*_fit(f["one"], t), "--out",
                                           str(t / "old.csv" / "fit")], ["old.csv", "is a file"]),
    ("simulate-out-under-a-file", lambda f, t: [*_simulate(t)[:-1], str(t / "old.csv" / "x.csv")],
     ["old.csv", "is a file"]),
    ("simulate-out-name-too-long", lambda f, t: [*_simulate(t)[:-1], str(t / ("x" * 300 + ".csv"))],
     ["too long"]),
    # kappa
    ("kappa-z-nan", lambda f, t: ["kappa", "--model", "JP", "--z", "nan"], ["finite"]),
    ("kappa-z-word", lambda f, t: ["kappa", "--model", "JP", "--z", "far"], ["far"]),
    ("kappa-z-negative", lambda f, t: ["kappa", "--model", "JP", "--z", "-1"], [">= 0"]),
    ("kappa-no-z", lambda f, t: ["kappa", "--model", "JP"], ["--z"]),
    ("kappa-H0-nan", lambda f, t: ["kappa", "--model", "JP", "--z", "1", "--H0", "nan"],
     ["--H0"]),
    ("kappa-H0-negative", lambda f, t: ["kappa", "--model", "JP", "--z", "1", "--H0", "-5"],
     ["H0"]),
    ("kappa-Om0-out", lambda f, t: ["kappa", "--model", "JP", "--z", "1", "--Om0", "1.5"],
     ["Om0"]),
    ("kappa-two-models", lambda f, t: ["kappa", "--model", "JP", "--model", "SpaM", "--z", "1"],
     ["one --model"]),
    ("kappa-unknown-param", lambda f, t: ["kappa", "--model", "JP", "--z", "1", "--param",
                                          "zeta=1"], ["zeta"]),
    # limits and the event options
    ("limits-no-events", lambda f, t: ["limits", "--model", "JP"], ["--events"]),
    ("limits-unpaired", lambda f, t: _limits(f["one"], "--source", GRB),
     ["--source grb090510_lat: no --events before it"]),
    ("limits-missing-file", lambda f, t: _limits(t / "missing.csv"), ["missing.csv"]),
    ("limits-on-outside-choice", lambda f, t: _limits(f["one"], "--on-outside", "keep"),
     ["--on-outside"]),
    ("limits-outside-window", lambda f, t: _limits(f["outside"]), ["--on-outside drop"]),
    ("limits-other-source", lambda f, t: ["limits", "--events", str(f["one"]), "--source",
                                          "mkn501_magic2005", "--model", "JP"],
     ["grb090510_lat", "--source"]),
    ("limits-realization-needed", lambda f, t: _limits(f["gap"]), ["--realization", "0, 2-3"]),
    ("limits-realization-missing-label", lambda f, t: _limits(f["gap"], "--realization", "1"),
     ["--realization 1", "0, 2-3"]),
    ("limits-realization-out-of-range", lambda f, t: _limits(f["gap"], "--realization", "9"),
     ["--realization 9"]),
    ("limits-realization-single", lambda f, t: _limits(f["one"], "--realization", "0"),
     ["--realization", "no realization column"]),
    ("limits-nan-energy", lambda f, t: _limits(f["bad"]), ["bad.csv", "--on-bad drop"]),
    ("limits-on-bad-choice", lambda f, t: _limits(f["bad"], "--on-bad", "ignore"),
     ["--on-bad"]),
    ("events-nan-energy", lambda f, t: ["events", str(f["bad"])], ["--on-bad drop"]),
    ("limits-time-unit", lambda f, t: _limits(f["one"], "--time-unit", "parsec"),
     ["not a unit of time"]),
    ("limits-energy-unit", lambda f, t: _limits(f["one"], "--energy-unit", "kg"), ["kg"]),
    ("limits-unknown-model", lambda f, t: ["limits", "--events", str(f["one"]), "--source",
                                           GRB, "--model", "XYZ"], ["XYZ"]),
    # events
    ("events-bin-width-zero", lambda f, t: ["events", str(f["one"]), "--light-curve",
                                            str(t / "lc.png"), "--bin-width", "0"],
     ["bin"]),
    ("events-bin-width-nan", lambda f, t: ["events", str(f["one"]), "--bin-width", "nan"],
     ["--bin-width"]),
    ("events-t-start-inf", lambda f, t: ["events", str(f["one"]), "--t-start", "inf"],
     ["--t-start"]),
    ("events-on-region-nan", lambda f, t: ["events", str(f["one"]), "--on-region", "nan"],
     ["--on-region"]),
    # fit
    ("fit-num-samples-zero", lambda f, t: _fit(f["one"], t, "--num-samples", "0"),
     ["--num-samples"]),
    ("fit-num-chains-zero", lambda f, t: _fit(f["one"], t, "--num-chains", "0"),
     ["--num-chains"]),
    ("fit-num-warmup-word", lambda f, t: _fit(f["one"], t, "--num-warmup", "many"),
     ["--num-warmup"]),
    ("fit-seed-2**64", lambda f, t: _fit(f["one"], t, "--seed", str(2**64)), ["--seed"]),
    ("fit-lambda-prior-malformed", lambda f, t: _fit(f["one"], t, "--lambda-prior", "uniform:1"),
     ["uniform"]),
    ("fit-lambda-prior-nan", lambda f, t: _fit(f["one"], t, "--lambda-prior", "normal:0:nan"),
     ["--lambda-prior", "finite"]),
    ("fit-lambda-prior-unknown", lambda f, t: _fit(f["one"], t, "--lambda-prior", "cauchy:0:1"),
     ["cauchy"]),
    ("fit-chain-method", lambda f, t: _fit(f["one"], t, "--chain-method", "magic"),
     ["--chain-method"]),
    ("fit-prior-missing", lambda f, t: _fit(f["one"], t, "--prior", str(t / "nope.toml")),
     ["nope.toml"]),
    # compare
    ("compare-evidence-unknown", lambda f, t: ["compare", "--models", "JP,SpaM", "--evidence",
                                               "guess", "--events", str(f["one"]), "--source",
                                               GRB, "--out", str(t / "cmp")], ["guess"]),
    ("compare-one-model", lambda f, t: ["compare", "--models", "JP", "--evidence", "quadrature",
                                        "--events", str(f["one"]), "--source", GRB, "--out",
                                        str(t / "cmp")], ["two"]),
    ("compare-num-live-zero", lambda f, t: _compare(f["one"], t, "--num-live", "0"),
     ["--num-live"]),
    ("compare-seed-negative", lambda f, t: _compare(f["one"], t, "--seed", "-5"), ["--seed"]),
    # coverage
    ("coverage-realizations-zero", lambda f, t: ["coverage", "--source", GRB,
                                                 "--realizations", "0"], ["--realizations"]),
    ("coverage-lag-nan", lambda f, t: ["coverage", "--source", GRB, "--lag", "nan"], ["--lag"]),
    ("coverage-boost-negative", lambda f, t: ["coverage", "--source", GRB, "--boost", "-1"],
     ["--boost"]),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_argument(case, files, tmp_path, cli):
    """One bad option: exit 2, one line naming it, nothing written or changed."""
    _name, build, words = case
    (tmp_path / "d.csv").mkdir()
    (tmp_path / "old.csv").write_text("time [s],energy [TeV]\n1,1\n")
    (tmp_path / "old.pdf").write_bytes(b"%PDF-1.4 someone's figure\n")
    before, inputs = snapshot(tmp_path), snapshot(files["folder"])
    cli(*build(files, tmp_path)).error(2, *words)
    assert_unchanged(before, tmp_path)
    assert snapshot(tmp_path).keys() == before.keys(), "a bad command must not create files"
    assert_unchanged(inputs, files["folder"])


def test_realization_is_a_label(files, cli):
    """``--realization 2`` of a file whose labels are 0, 2, 3 analyses the rows labelled 2:
    the same numbers as the file that holds only realisation 2 (on main it analysed label 3,
    the third present)."""
    picked = json.loads(cli(*_limits(files["gap"], "--realization", "2", "--json"))
                        .ok().stdout)
    alone = json.loads(cli(*_limits(files["only2"], "--json")).ok().stdout)
    assert picked["num_events"] == alone["num_events"]
    for key in ("lambda_min", "lambda_lim_low", "lambda_lim_high", "neg2logL_min"):
        assert np.isclose(picked[key], alone[key], rtol=1e-12, atol=0), key


def test_help_is_clean(cli):
    """``--help`` of every command exits 0 and prints its usage (no work, no traceback)."""
    from bayeslag.cli.main import COMMANDS

    for module in COMMANDS:
        name = module.__name__.rsplit(".", 1)[-1]
        out = cli(name, "--help").ok()
        assert f"bayeslag {name}" in out.stdout


def test_on_bad_drop_counts_the_dropped_rows(files, cli):
    """``--on-bad drop``: the NaN row is dropped and counted; the other two are analysed."""
    doc = json.loads(cli("events", str(files["bad"]), "--on-bad", "drop", "--json").ok().stdout)
    assert doc["num_events"] == 2
    assert any("dropped" in n or "drop" in n for n in doc["notes"]), doc["notes"]


def test_log_uniform_prior_reaching_far_lags_compares(files, tmp_path, cli):
    """A log-uniform Λ prior from 10^10 GeV (λ up to 4·10^10 s/TeV, the emission far outside
    the window) is a valid prior: ``compare`` gives finite evidences (on main: exit 70, the
    likelihood read +∞ where N_s(μ) underflowed)."""
    out = cli(*_compare(files["one"], tmp_path), "--lambda-prior",
              "loguniform-scale:1e10:1e25", "--json").ok()
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(np.isfinite(r["log_evidence"]) for r in doc["results"])
