"""``bayeslag source build`` and the selection options of ``bayeslag events``, in-process."""

from __future__ import annotations

import json
import time

import pytest

from bayeslag.cli import main

GRB_T0 = "263607781.971"


def run_json(capsys, argv):
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    lines = [ln for ln in captured.out.splitlines() if ln.strip()]
    assert len(lines) == 1, captured.out
    return json.loads(lines[0])


@pytest.fixture(scope="module")
def grb_csv(data_dir):
    path = data_dir / "fermi-lat-grbs" / "GRB090510_LAT_photons.csv"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return str(path)


def _grb_args(grb_csv, tmp_path, *extra):
    return ["source", "build", "--events", grb_csv, "--time-unit", "s", "--energy-unit", "MeV",
            "--direction-unit", "deg", "--name", "grb090510_data", "--redshift", "0.903",
            "--ra", "333.553", "--dec", "-26.5975", "--on-region", "psf",
            "--reference-time", GRB_T0, "--t-window=-1:5", "--template-band", "0.0001:0.001",
            "--fit-band", "0.001:0.05", "--out", str(tmp_path / "card.toml"),
            "--events-out", str(tmp_path / "events.csv"), *extra]


def test_events_selection_and_out(capsys, grb_csv, tmp_path):
    out = tmp_path / "sel.csv"
    argv = ["events", grb_csv, "--time-unit", "s", "--energy-unit", "MeV", "--direction-unit",
            "deg", "--ra", "333.553", "--dec", "-26.5975", "--on-region", "1",
            "--reference-time", GRB_T0, "--t-window=-1:5", "--out", str(out), "--json"]
    obj = run_json(capsys, argv)
    assert obj["num_events"] == 69 and obj["written"] == str(out)
    assert [s["num_kept"] for s in obj["selection_steps"]] == [137, 69]
    assert main(argv) == 2  # exists: refused without --overwrite
    assert "--overwrite" in capsys.readouterr().err
    assert main(["events", grb_csv, "--time-unit", "s", "--energy-unit", "MeV",
                 "--reference-time", GRB_T0, "--t-window=-1:5", "--t-start", "0"]) == 2
    assert "cannot be combined" in capsys.readouterr().err


def test_events_old_options_still_work(capsys, hess_dir):
    paths = sorted(str(p) for p in hess_dir.glob("hess_dl3_dr1_obs_id_*.fits.gz"))[:2]
    obj = run_json(capsys, ["events", *paths, "--on-region", "0.11", "--json"])
    full = run_json(capsys, ["events", *paths, "--json"])
    assert 0 < obj["num_events"] < full["num_events"]


@pytest.mark.parametrize(("extra", "message"), [
    (["--template-band", "0.0001:0.002"], "--template-band: template_band 0.0001:0.002 TeV "
                                          "overlaps fit_band"),
    (["--fit-band", "10:20"], "--fit-band: fit_band 10.0:20.0 TeV holds 0 selected events"),
    (["--reference-time", "1e6"], "--reference-time 1e6: "),
    (["--on-region", "psf:-1"], "--on-region psf:-1: K must be a positive number"),
    (["--t-window", "5:1"], "--t-window 5:1: LO 5 must be below HI 1"),
])
def test_source_build_errors(capsys, grb_csv, tmp_path, extra, message):
    assert main(_grb_args(grb_csv, tmp_path, *extra)) == 2
    err = capsys.readouterr().err
    assert err.startswith("bayeslag source: error: ") and message in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "card.toml").exists()


@pytest.mark.slow  # ~20-23 s on the 2-core machine: the build (~9 s) and limits (~12 s)
def test_grb_round_trip_with_limits(capsys, grb_csv, tmp_path):
    t0 = time.perf_counter()
    obj = run_json(capsys, _grb_args(grb_csv, tmp_path, "--template", "kde", "--json"))
    wall = time.perf_counter() - t0
    for key in ("name", "redshift", "num_template_events", "num_fit_events",
                "background_fraction", "spectral_index", "template_kind", "e_ref_tev",
                "selection_steps", "written"):
        assert key in obj
    assert obj["template_kind"] == "kde" and obj["num_fit_events"] == 23
    assert obj["num_template_events"] == 101 and obj["background_method"] == "annulus"
    assert wall < 30
    lim = run_json(capsys, ["limits", "--events", str(tmp_path / "events.csv"), "--source",
                            str(tmp_path / "card.toml"), "--model", "JP", "--json"])
    assert lim["num_events"] == obj["num_fit_events"]
    # a human-readable run of the same build says what it did
    assert main(_grb_args(grb_csv, tmp_path, "--template", "kde", "--overwrite")) == 0
    out = capsys.readouterr().out
    assert "excluded from the lag fit" in out and "fit_band" in out


def test_dl3_build(capsys, hess_dir, tmp_path):
    t0 = time.perf_counter()
    obj = run_json(capsys, [
        "source", "build", "--events", str(hess_dir / "hess_dl3_dr1_obs_id_*.fits.gz"),
        "--name", "pks2155_dl3", "--redshift", "0.116", "--ra", "329.71666666667",
        "--dec", "-30.225555555556", "--on-region", "0.11", "--reference-time", "175897475",
        "--t-window", "0:27800", "--template-band", "0.2:0.5", "--fit-band", "0.5:10",
        "--template", "blocks", "--out", str(tmp_path / "pks.toml"), "--events-out",
        str(tmp_path / "pks.csv"), "--json"])
    wall = time.perf_counter() - t0
    assert obj["background_method"] == "reflected" and "H.E.S.S." in obj["attribution"]
    assert 0 < obj["background_fraction"] < 0.1 and obj["background_fraction_err"] > 0
    assert obj["num_fit_events"] > 1000 and wall < 30
