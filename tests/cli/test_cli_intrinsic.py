"""``bayeslag fit --intrinsic``, ``bayeslag compare --intrinsic`` and ``bayeslag intrinsic``.

The model itself is tested in tests/numpyro_models/test_intrinsic.py; here the command line:
the summary keys the issue asks for (``intrinsic``, per source ``tau_mean`` and ``tau_ci95``),
the recorded configuration, and one-line errors.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bayeslag.cli import main
from bayeslag.events import write_events

from conftest import GRB, simulated_batch


def _fit_args(tmp_path, path, *extra):
    return ["fit", "--events", str(path), "--source", GRB, "--model", "JP",
            "--lambda-prior", "normal:0:40", "--out", str(tmp_path / "fit"),
            "--num-warmup", "150", "--num-samples", "100", "--num-chains", "2",
            "--no-progress", "--no-dashboard", "--accept-failed-diagnostics", "--json", *extra]


@pytest.mark.slow  # ~9–17 s (a NUTS compilation); .ci/run runs it with the slow checks
def test_fit_per_source_intrinsic_summary(tmp_path, capsys):
    """``--intrinsic per-source`` on one source: the summary's ``intrinsic`` entry holds the
    mode, the coordinates, per source tau_mean inside tau_ci95, the interpolant's accuracy
    (≤ 1e-3 in −2 ln L, its tolerance), and the posterior file has ``tau_SOURCE``; τ_S and λ
    are degenerate for one source (the issue's point), so their draws are anti-correlated:
    μ = λκ + 2(1+z)²τ/2 is what the data fix (corr < −0.9 with 200 draws: the correlation of
    a ridge whose width is ≪ its length; seed 0, the same every run)."""
    import xarray as xr

    batch = simulated_batch(GRB, 31, 6.0)
    path = write_events(batch.event_list(0), tmp_path / "grb.csv")
    assert main(_fit_args(tmp_path, path, "--intrinsic", "per-source")) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    entry = summary["intrinsic"]
    assert entry["mode"] == "per-source" and entry["parameterisation"] == "aligned"
    tau = entry["sources"][GRB]
    assert tau["tau_ci95"][0] < tau["tau_mean"] < tau["tau_ci95"][1]
    assert entry["likelihood"] == "interpolated"
    assert entry["interpolant"][GRB]["max_error"] <= 1e-3
    with xr.open_datatree(tmp_path / "fit" / "posterior.nc", engine="h5netcdf") as dt:
        lam = np.asarray(dt.posterior["lam"]).ravel()
        draws = np.asarray(dt.posterior[f"tau_{GRB}"]).ravel()
    assert np.corrcoef(lam, draws)[0, 1] < -0.9
    config = json.loads((tmp_path / "fit" / "provenance.json").read_text())["config"]
    assert config["intrinsic"] == "per-source" and config["likelihood"] == "auto"


@pytest.mark.slow  # ~10 s: another NUTS compilation; the key is set by the same code path
def test_fit_without_intrinsic_has_mode_none(tmp_path, capsys):
    """Without ``--intrinsic`` the summary says ``mode: none`` and has no τ entries."""
    batch = simulated_batch(GRB, 31, 6.0)
    path = write_events(batch.event_list(0), tmp_path / "grb.csv")
    assert main(_fit_args(tmp_path, path)) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    entry = summary["intrinsic"]
    assert entry["mode"] == "none" and "sources" not in entry and "classes" not in entry


@pytest.mark.parametrize("argv, message", [
    (["--intrinsic", "sometimes"], "invalid choice"),
    (["--likelihood", "approximate"], "invalid choice"),
])
def test_fit_intrinsic_option_errors(tmp_path, capsys, argv, message):
    """Bad values of the new options: a one-line usage error, exit 2."""
    with pytest.raises(SystemExit) as exc:
        main(["fit", "--events", "x.csv", "--source", GRB, "--model", "JP", "--out",
              str(tmp_path / "o"), *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("argv, message", [
    (["--parts", "nosuch"], "unknown part(s) nosuch"),
    (["--parts", "real"], "--parts real needs --data"),
    (["--realisations", "0"], "--realisations must be >= 1"),
])
def test_intrinsic_command_errors(tmp_path, capsys, monkeypatch, argv, message):
    """``bayeslag intrinsic``: unknown parts, ``real`` without data and a zero realisation
    count are one-line errors (exit 2) before any work."""
    monkeypatch.delenv("BAYESLAG_DATA_DIR", raising=False)
    assert main(["intrinsic", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # ~2–4 min: three NUTS fits of GRB 090510 (one with a 27-D flexible profile)
def test_intrinsic_command_template_part_quick(tmp_path, capsys):
    """``bayeslag intrinsic --quick --parts template`` writes its folder: the table of the three
    profiles, results.json with the λ interval of each, provenance.json."""
    assert main(["intrinsic", "--out", str(tmp_path / "o"), "--quick", "--parts",
                 "template"]) == 0
    folder = tmp_path / "o" / "template"
    res = json.loads((folder / "results.json").read_text())
    assert res["rows"][0]["fit"] == "card profile, fixed"
    assert res["rows"][2]["num_sampled_dims"] == 27  # λ + length scale + amplitude + 24
    assert (folder / "provenance.json").exists() and "flexible" in (
        folder / "results.md").read_text()
