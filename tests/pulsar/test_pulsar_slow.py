"""Pulsar sources end to end (slow): lag recovery through the periodic wrap, the CLI.

All statistical checks are seeded; each states its false-failure rate.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bayeslag.cli.main import main
from bayeslag.frequentist import lag_limits
from bayeslag.likelihood import batch_event_data
from bayeslag.physics import lambda_from_scale
from bayeslag.simulate import simulate
from bayeslag.sources import load_file
from bayeslag.sources.pulsar import pulsar_delay

pytestmark = pytest.mark.slow

_CARD = """
name = "psr_wrap"
distance_kpc = 1.0
num_events = 3000
[window]
e_min = 0.4
e_max = 4.0
[pulsar]
frequency = 10.0
phase_min = 0.0
phase_max = 1.0
[signal.template]
kind = "phase_gaussians"
phases = [0.97]
sigmas = [0.01]
amplitudes = [1.0]
[signal.spectrum]
kind = "power_law"
index = 2.0
[[backgrounds]]
name = "flat"
fraction = 0.5
[backgrounds.spectrum]
kind = "power_law"
index = 2.0
"""


def test_lag_recovery_through_the_wrap(tmp_path):
    """A pulse at phase 0.97 in a full-period window, a JP lag that moves 4 TeV photons by
    +0.06 in phase (across φ = 1, so they arrive at φ ≈ 0.03): the simulated events wrap, and
    the likelihood with the periodic template recovers λ. Seed 11; the check |λ_min − λ| <
    4σ (σ from the 95 % interval) fails with probability ~6e-5; the injected λ lies inside the
    95 % interval except with probability 5 % × (a check on 1 realisation) — so that check is
    made on the 4σ interval instead (same rate)."""
    path = tmp_path / "psr.toml"
    path.write_text(_CARD)
    card = load_file(path)
    # Λ such that Δt(4 TeV) = 0.06 periods = 6 ms at 1 kpc (JP, k₁ = 1)
    target = 0.06 / 10.0
    scale = float(pulsar_delay(4.0, 1.0, "JP", 1.0)) / target  # Δt ∝ 1/Λ
    lam = float(lambda_from_scale(scale, 1))
    assert float(pulsar_delay(4.0, scale, "JP", 1.0)) == pytest.approx(target, rel=1e-12)
    batch = simulate(11, card, "JP", lam, num_realizations=1)
    phases = np.asarray(batch.time[0]) * 10.0
    energies = np.asarray(batch.energy[0])
    high = energies > 3.0
    # wrapped photons: high-energy events pile up just after φ = 0, not before φ = 1
    assert np.count_nonzero(high & (phases < 0.06)) > 3 * np.count_nonzero(
        high & (phases > 0.93) & (phases < 0.99))
    data = batch_event_data(batch)
    one = type(data)(*(np.asarray(x)[0] for x in data))
    res = lag_limits([(one, card)], "JP")
    sigma = 0.5 * (res.lambda_lim_high - res.lambda_lim_low) / 1.96
    assert abs(res.lambda_min - lam) < 4 * sigma, (res.lambda_min, lam, sigma)
    assert sigma < 0.2 * lam  # the lag is detected, not just allowed


def test_cli_limits_lambda_scale_is_h0_free(tmp_path):
    """`bayeslag simulate` then `bayeslag limits` of crab_magic at --H0 73 and 67.4: λ limits
    scale as 1/H0 but the Λ limits of JP agree (to the printed JSON's float64 rounding,
    relative 1e-7: κ_*(z_eff) = z_eff (1 + κ_*''(0) z_eff / 2), and that O(z_eff) = 1e-7 term
    changes by ~1e-8 between the two z_eff)."""
    events = tmp_path / "crab.fits"
    assert main(["simulate", "--source", "crab_magic", "--model", "JP", "--lag", "0",
                 "--seed", "5", "--out", str(events)]) == 0
    out = {}
    for h0 in ("73", "67.4"):
        path = tmp_path / f"lim{h0}.json"
        import contextlib
        import io

        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main(["limits", "--events", str(events), "--source", "crab_magic",
                         "--model", "JP", "--H0", h0, "--json"]) == 0
        path.write_text(buf.getvalue())
        out[h0] = json.loads(buf.getvalue())
    for key in ("Lambda_limit_subluminal_GeV", "Lambda_limit_superluminal_GeV"):
        assert out["73"][key] == pytest.approx(out["67.4"][key], rel=1e-7)
    assert out["73"]["lambda_lim_high"] == pytest.approx(
        out["67.4"]["lambda_lim_high"] * 67.4 / 73, rel=1e-7)


def test_cli_pulsar_command(tmp_path, capsys):
    """`bayeslag pulsar` on a small pulsar card (slopes and crab, 2 realisations): the folder,
    its provenance and the k₁ table."""
    card = tmp_path / "psr.toml"
    card.write_text(_CARD)
    out = tmp_path / "pulsar"
    assert main(["pulsar", "--out", str(out), "--source", str(card), "--parts", "slopes,crab",
                 "--realizations", "2"]) == 0
    res = json.loads((out / "results.json").read_text())
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["command"].startswith("bayeslag pulsar --out")
    assert {r["model"]: r["k1_exact"] for r in res["slopes"]}["DSR1"] == 0.0
    assert res["crab"]["order1"]["realizations"] == 2
    assert (out / "results.md").read_text().startswith("# Pulsars")
    assert "k1 = 1" in capsys.readouterr().out
    assert main(["pulsar", "--out", str(tmp_path / "x"), "--source", "grb090510_lat"]) != 0
    assert "not a pulsar card" in capsys.readouterr().err


def test_combination_slope0_cards_share_the_pulsar_change(tmp_path):
    """The combination part on GRB 090510 + a small pulsar, one realisation: under the
    slope-0 cards the pulsar's likelihood is a constant, so it changes ln B(JP vs card) by the
    same amount for CInd and DSR1 (to 1e-5: their κ_*(z_eff) is the O(z_eff²) remainder,
    ~1e-13 and different for the two cards, so the pulsar's L moves by ~1e-7 over their
    priors), and the table holds every card but the reference."""
    from bayeslag.workflows.pulsar import combination

    card = tmp_path / "psr.toml"
    card.write_text(_CARD)
    res = combination(str(card), sources=("grb090510_lat",), models=("JP", "CInd", "DSR1"),
                      realizations=1, injections={"planck": 34.62})
    rows = res["injections"]["planck"]["rows"]
    assert [r["model"] for r in rows] == ["CInd", "DSR1"]
    changes = [r["change"]["ln_B"]["median"] for r in rows]
    assert changes[0] == pytest.approx(changes[1], abs=1e-5)
    assert res["kappa_star"]["CInd"][str(card)] < 1e-10 < res["kappa_star"]["JP"][str(card)]


def test_cli_fit_on_a_pulsar(tmp_path, capsys):
    """`bayeslag fit` (NUTS) on a small pulsar card: JP (k₁ = 1) gives Λ limits whose λ
    interval holds the simulated λ = 0 (seed 3; a 95 % interval misses it with probability
    5 %, so the check is made on ±4 posterior sd: false-failure rate ~6e-5); CInd (k₁ = 0)
    gives the λ posterior but no Λ limit, with the note, as `bayeslag limits` does."""
    card = tmp_path / "psr.toml"
    card.write_text(_CARD)
    events = tmp_path / "psr.fits"
    assert main(["simulate", "--source", str(card), "--model", "JP", "--lag", "0",
                 "--seed", "3", "--out", str(events)]) == 0
    common = ["--events", str(events), "--source", str(card), "--no-progress",
              "--no-dashboard", "--num-warmup", "300", "--num-samples", "300",
              "--num-chains", "2", "--accept-failed-diagnostics", "--seed", "1"]
    assert main(["fit", "--model", "JP", "--out", str(tmp_path / "jp"), *common]) == 0
    jp = json.loads((tmp_path / "jp" / "summary.json").read_text())
    assert abs(jp["lambda_mean"]) < 4 * jp["lambda_sd"]
    assert jp["Lambda_limit_subluminal_GeV"] > 0 and jp["Lambda_limit_superluminal_GeV"] > 0
    assert "no_first_order_constraint" not in jp
    capsys.readouterr()
    assert main(["fit", "--model", "CInd", "--out", str(tmp_path / "cind"), *common]) == 0
    cind = json.loads((tmp_path / "cind" / "summary.json").read_text())
    assert cind["no_first_order_constraint"] == ["psr_wrap"]
    assert cind["Lambda_limit_subluminal_GeV"] is None
    assert cind["Lambda_limit_superluminal_EP"] is None
    assert cind["lambda_notes"][-1].startswith("no first-order constraint: k₁ = dκ_*/dz(0) = 0")
    assert "no first-order constraint on Lambda subluminal" in capsys.readouterr().out
