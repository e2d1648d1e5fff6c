"""NUTS posteriors (bayeslag.inference): exact 1-D checks, the DataTree, diagnostics, the CLI.

Exact reference: for a λ-only model the posterior is one-dimensional, and
:func:`bayeslag.inference.grid_posterior` computes it on 4001 nodes from the same likelihood
× prior (trapezoid rule; the spacing is < 1/100 of the posterior width, so the grid quantiles
are exact to far below the Monte Carlo error). NUTS quantiles must agree within 4 Monte Carlo
standard errors (``arviz_stats.mcse(method="quantile")``, from the ESS of the draws): for a
correct sampler each comparison fails with probability ≈ 6e-5 (normal approximation of the
quantile estimator), ≈ 5e-4 for the test's ~8 comparisons; the seeds are fixed, so the test
is deterministic.
"""

from __future__ import annotations

import json
import math

import arviz_stats as azs
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

import bayeslag  # noqa: F401  (float64)
from bayeslag import likelihood as lk
from bayeslag.cli import main
from bayeslag.cli.fit import EXIT_DIAGNOSTICS_FAILED
from bayeslag.events import write_events
from bayeslag.inference import (
    diagnose,
    fit_summary,
    grid_posterior,
    lambda_summary,
    sample,
    write_posterior,
)
from bayeslag.numpyro_models import build_model
from bayeslag.physics import PLANCK_ENERGY_GEV, scale_from_lambda
from bayeslag.priors import PriorConfig, parse_lambda_prior, parse_priors
from bayeslag.simulate import simulate
from bayeslag.workflows import run_fit

GRB = "grb090510_lat"
MKN = "mkn501_magic2005"
NSIG = 4.0  # Monte Carlo standard errors allowed (module docstring)
# 3000 draws: quantile MCSEs of ~3 % of the posterior sd, well above the grid error
GRID_RUN = dict(num_warmup=500, num_samples=1500, num_chains=2, chain_method="sequential")
FAST = dict(num_warmup=150, num_samples=100, num_chains=2, chain_method="sequential")


def events(source, seed, lam=0.0, model="JP", boost=1.0):
    b = simulate(seed, source, model, lam, boost=boost)
    return lk.EventData(jnp.asarray(b.time[0]), jnp.asarray(b.energy[0]),
                        jnp.asarray(b.mask[0]))


@pytest.fixture(scope="module")
def grb():
    return events(GRB, 31, lam=6.0)


def _check_quantiles(draws_da, grid, probs):
    out = []
    for p in probs:
        q_nuts = float(np.quantile(draws_da.values, p))
        q_grid = float(grid.quantile(p))
        mcse = float(azs.mcse(draws_da, method="quantile", prob=p).values)
        assert abs(q_nuts - q_grid) <= NSIG * mcse, (p, q_nuts, q_grid, mcse)
        out.append((p, q_nuts, q_grid, mcse))
    return out


def test_nuts_matches_dense_grid_normal_prior(grb):
    """λ-only JP fit of GRB 090510 (60 events, injected λ = 6 s/TeV), normal(0, 40) prior:
    quantiles 5/16/50/84/95 % and the mean agree with the exact grid posterior."""
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:40")))
    data = model.data([grb])
    dt = sample(model, data, rng_key=7, **GRID_RUN)
    grid = grid_posterior(model, data)
    lam = dt.posterior.lam
    _check_quantiles(lam, grid, (0.05, 0.16, 0.5, 0.84, 0.95))
    mcse_mean = float(azs.mcse(lam, method="mean").values)
    assert abs(float(lam.mean()) - grid.mean()) <= NSIG * mcse_mean
    # the grid is a proper distribution resolving the posterior
    assert grid.weight.sum() == pytest.approx(1.0, abs=1e-12)
    sd = math.sqrt(np.sum(grid.weight * (grid.lam - grid.mean()) ** 2))
    assert np.diff(grid.lam).max() < sd / 100
    summary = fit_summary(dt)
    assert summary["diagnostics_ok"], summary["problems"]


def test_nuts_matches_dense_grid_loguniform_scale_prior(grb):
    """loguniform-scale prior (Λ in [1e16, 1e21] GeV, either sign): NUTS samples log10 Λ with
    the sign marginalised and draws the sign afterwards. λ quantiles and P(λ > 0) agree with
    the grid posterior over both branches (grid in log10 Λ, Jacobian included)."""
    model = build_model("JP", [GRB], PriorConfig(
        lam=parse_lambda_prior("loguniform-scale:1e16:1e21")))
    data = model.data([grb])
    dt = sample(model, data, rng_key=8, **GRID_RUN)
    grid = grid_posterior(model, data)
    lam = dt.posterior.lam
    lo, hi = model.lambda_prior.lambda_range(1, 73.0)
    assert np.all((np.abs(lam.values) >= lo * (1 - 1e-12)) & (np.abs(lam.values) <= hi))
    _check_quantiles(lam, grid, (0.05, 0.16, 0.84, 0.95))
    # P(λ > 0): the draws' fraction against the grid; its MC error from the ESS of the
    # indicator (arviz-stats), and the Rao-Blackwell estimate mean(sigmoid(log odds))
    positive = (lam > 0).astype(float)
    p_grid = float(1.0 - grid.cdf(0.0))
    mcse = float(azs.mcse(positive, method="mean").values)
    assert abs(float(positive.mean()) - p_grid) <= NSIG * mcse
    p_rb = float((1.0 / (1.0 + np.exp(-dt.posterior.sign_log_odds))).mean())
    assert abs(p_rb - p_grid) <= NSIG * mcse
    summary = fit_summary(dt)
    assert summary["sign_marginalised"] and summary["diagnostics_ok"], summary["problems"]
    assert summary["lambda_fraction_positive"] == pytest.approx(float(positive.mean()))


def test_datatree_groups_and_netcdf_round_trip(grb, tmp_path):
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:40")))
    data = model.data([grb])
    dt = sample(model, data, rng_key=3, attrs={"provenance": {"command": "test"}}, **FAST)
    assert set(dt.children) == {"posterior", "sample_stats", "log_likelihood",
                                "observed_data", "constant_data"}
    assert dt.posterior.lam.shape == (2, 100)
    for var in ("diverging", "energy", "lp", "n_steps", "tree_depth", "reached_max_treedepth",
                "acceptance_rate", "step_size"):
        assert dt.sample_stats[var].shape == (2, 100)
    assert dt.log_likelihood.events.shape == (2, 100, 60)
    np.testing.assert_array_equal(np.sort(dt.observed_data[f"{GRB}.time"].values),
                                  np.sort(np.asarray(grb.time)))
    assert dt.constant_data.kappa_star_at_card_values.values[0] == pytest.approx(
        float(model.kappas({}, data)[0]))
    assert json.loads(dt.attrs["model"])["model"] == "JP"
    assert json.loads(dt.attrs["provenance"]) == {"command": "test"}
    # tree depth from the number of leapfrog steps (n = 2^depth − 1 for a full tree)
    depth, steps = dt.sample_stats.tree_depth.values, dt.sample_stats.n_steps.values
    assert np.all((2 ** (depth - 1) <= steps) & (steps < 2 ** depth))

    path = write_posterior(dt, tmp_path / "post.nc")
    with xr.open_datatree(path, engine="h5netcdf") as back:
        np.testing.assert_array_equal(back.posterior.lam.values, dt.posterior.lam.values)
        np.testing.assert_array_equal(back.log_likelihood.events.values,
                                      dt.log_likelihood.events.values)
        assert back.attrs["model"] == dt.attrs["model"]
        assert list(back.constant_data.event_source.values[:2]) == [GRB, GRB]
    # a per-source log_likelihood group sums the per-event one
    dt_src = sample(model, data, rng_key=3, pointwise="source", **FAST)
    np.testing.assert_allclose(dt_src.log_likelihood.sources.values[..., 0],
                               dt.log_likelihood.events.values.sum(-1), rtol=1e-10)


def test_lambda_summary_definitions(grb):
    """The limits are the 95 % and 5 % quantiles of the λ draws; Λ = (H0 |λ|)^(-1/I)."""
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:40")))
    dt = sample(model, model.data([grb]), rng_key=4, **FAST)
    s = lambda_summary(dt)
    lam = dt.posterior.lam.values.reshape(-1)
    assert s["lambda_mean"] == pytest.approx(lam.mean())
    assert s["lambda_upper95_subluminal"] == pytest.approx(np.quantile(lam, 0.95))
    assert s["lambda_lower95_superluminal"] == pytest.approx(np.quantile(lam, 0.05))
    lo, hi = s["lambda_ci95"]
    assert np.mean((lam >= lo) & (lam <= hi)) == pytest.approx(0.95, abs=0.01)
    assert s["Lambda_limit_subluminal_GeV"] == pytest.approx(
        float(scale_from_lambda(s["lambda_upper95_subluminal"], 1)))
    assert s["Lambda_limit_superluminal_EP"] == pytest.approx(
        s["Lambda_limit_superluminal_GeV"] / PLANCK_ENERGY_GEV)
    assert s["lambda_upper95_given_positive"] == pytest.approx(np.quantile(lam[lam > 0], 0.95))


def test_diagnostics_come_from_arviz_stats(grb):
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:40")))
    dt = sample(model, model.data([grb]), rng_key=5, **FAST)
    d = diagnose(dt)
    assert d["r_hat"]["lam"] == pytest.approx(float(azs.rhat(dt.posterior.lam).values))
    assert d["ess_bulk"]["lam"] == pytest.approx(
        float(azs.ess(dt.posterior.lam, method="bulk").values))
    assert d["ess_tail"]["lam"] == pytest.approx(
        float(azs.ess(dt.posterior.lam, method="tail").values))
    assert d["divergences"] == int(dt.sample_stats.diverging.sum())
    assert len(d["bfmi"]) == 2
    # 200 draws in 2 chains cannot reach ESS ≥ 100 per chain of arviz-stats' diagnose
    assert not d["diagnostics_ok"] and any("ESS" in p for p in d["problems"])


def test_sample_rejects_bad_settings(grb):
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:40")))
    data = model.data([grb])
    with pytest.raises(ValueError, match="num_samples must be a positive integer"):
        sample(model, data, rng_key=0, num_samples=0)
    with pytest.raises(ValueError, match=r"chain_method='parallel' needs 4 devices"):
        sample(model, data, rng_key=0, num_chains=4, chain_method="parallel")
    with pytest.raises(ValueError, match="chain_method must be"):
        sample(model, data, rng_key=0, chain_method="threads")
    with pytest.raises(ValueError, match="pointwise must be"):
        sample(model, data, rng_key=0, pointwise="all")
    with pytest.raises(ValueError, match="only free parameter is λ"):
        grid_posterior(build_model("JP", [GRB], parse_priors({"lambda": {
            "dist": "normal", "loc": 0.0, "scale": 40.0}, "nuisance": {GRB: {
                "spectrum.index": {"dist": "normal", "loc": 1.6, "scale": 0.1}}}})), [grb])


# ----------------------------------------------------------------------------------------------
# the fit command


def _fit_args(tmp_path, path, *extra):
    return ["fit", "--events", str(path), "--source", GRB, "--model", "JP",
            "--lambda-prior", "normal:0:40", "--out", str(tmp_path / "fit"),
            "--num-warmup", "150", "--num-samples", "100", "--num-chains", "2",
            "--no-progress", *extra]


def test_cmd_fit_end_to_end(tmp_path, capsys):
    """Simulated events in a CSV file → ``bayeslag fit`` → posterior.nc, summary.json with
    the documented keys, the dashboard; a short run fails the diagnostics (exit 3) unless
    --accept-failed-diagnostics (exit 0)."""
    batch = simulate(31, GRB, "JP", 6.0)
    path = write_events(batch.event_list(0), tmp_path / "grb.csv")
    rc = main(_fit_args(tmp_path, path))
    captured = capsys.readouterr()
    assert rc == EXIT_DIAGNOSTICS_FAILED
    assert "diagnostics failed" in captured.err and "--accept-failed-diagnostics" in captured.err
    out = tmp_path / "fit"
    summary = json.loads((out / "summary.json").read_text())
    for key in ("model", "sources", "lambda_mean", "lambda_ci68", "lambda_ci95",
                "lambda_upper95_subluminal", "lambda_lower95_superluminal",
                "Lambda_limit_subluminal_GeV", "Lambda_limit_superluminal_GeV", "r_hat",
                "ess_bulk", "ess_tail", "divergences", "diagnostics_ok"):
        assert key in summary, key
    assert summary["model"] == "JP" and summary["sources"] == [GRB]
    assert summary["diagnostics_ok"] is False and summary["accepted_failed_diagnostics"] is False
    with xr.open_datatree(out / "posterior.nc", engine="h5netcdf") as dt:
        assert dt.posterior.lam.shape == (2, 100)
        prov = json.loads(dt.attrs["provenance"])
    assert prov["config"]["lambda_prior"] == "normal:0:40" and "versions" in prov
    assert json.loads((out / "provenance.json").read_text())["config"]["seed"] == 0
    for name in ("trace", "rank", "posterior", "energy", "ess"):
        assert (out / f"{name}.png").stat().st_size > 1000
    assert not (out / "pair.png").exists()  # one variable: no pair plot
    page = (out / "dashboard.html").read_text()
    assert "posterior.png" in page and "λ 95 % upper limit" in page and "FAILED" in page

    rc = main(_fit_args(tmp_path, path, "--accept-failed-diagnostics", "--json"))
    captured = capsys.readouterr()
    assert rc == 0
    printed = json.loads(captured.out.strip().splitlines()[-1])
    assert printed["accepted_failed_diagnostics"] is True


def test_run_fit_with_nuisance_and_prior_file(tmp_path):
    """A prior file with a nuisance parameter: the pair plot appears; --param fixes a card
    parameter and conflicts with a prior on it."""
    prior = tmp_path / "priors.toml"
    # the priors of tests/test_sbc.py's nuisance model (one compiled sampler for both)
    prior.write_text('[lambda]\ndist = "normal"\nloc = 0.0\nscale = 15.0\n'
                     f'[nuisance.{GRB}]\n"spectrum.index" = '
                     '{ dist = "normal", loc = 1.6, scale = 0.15 }\n')
    grb = events(GRB, 31, lam=6.0)
    card = __import__("bayeslag.sources", fromlist=["load_source"]).load_source(GRB)
    summary = run_fit([(grb, card)], "JP", prior_file=prior, out_dir=tmp_path / "n",
                      progress=False, **{k: v for k, v in FAST.items()})
    assert set(summary["parameters"]) == {"lam", f"{GRB}.spectrum.index"}
    assert (tmp_path / "n" / "pair.png").exists()
    assert summary["priors"][f"{GRB}.spectrum.index"]["dist"] == "normal"

    dsr_prior = tmp_path / "dsr.toml"
    dsr_prior.write_text('[parameters.eta3]\ndist = "normal"\nloc = 1.0\nscale = 0.5\n')
    from bayeslag.priors import PriorError

    with pytest.raises(PriorError, match=r"--param: key 'eta3': parameter 'eta3' has a prior"):
        run_fit([(grb, card)], "DSR", prior_file=dsr_prior, lambda_prior="fixed:10",
                params={"eta3": 1.0}, out_dir=tmp_path / "d", progress=False, **FAST)


def test_cmd_fit_bad_input(tmp_path, capsys):
    batch = simulate(31, GRB, "JP", 0.0)
    path = write_events(batch.event_list(0), tmp_path / "grb.csv")
    assert main([*_fit_args(tmp_path, path), "--num-samples", "0"]) == 2
    assert "--num-samples must be >= 1" in capsys.readouterr().err
    assert main([*_fit_args(tmp_path, path), "--source", MKN]) == 2
    assert "come in pairs" in capsys.readouterr().err


def test_fit_is_a_cli_command(tmp_path, capsys):
    """``bayeslag fit`` is registered in the CLI; bad input exits 2 with a message that names
    the problem (unknown card, malformed --lambda-prior), and nothing is written."""
    from bayeslag.cli import main

    with pytest.raises(SystemExit) as info:
        main(["fit", "--help"])
    assert info.value.code == 0
    assert "--lambda-prior" in capsys.readouterr().out
    batch = simulate(31, GRB, "JP", 0.0)
    path = write_events(batch.event_list(0), tmp_path / "grb.csv")
    base = ["fit", "--events", str(path), "--source", GRB, "--no-progress",
            "--num-warmup", "10", "--num-samples", "10", "--num-chains", "1"]
    assert main([*base, "--model", "NoSuchCard", "--out", str(tmp_path / "a")]) == 2
    assert "NoSuchCard" in capsys.readouterr().err
    assert main([*base, "--model", "JP", "--lambda-prior", "uniform:5",
                 "--out", str(tmp_path / "b")]) == 2
    assert "--lambda-prior" in capsys.readouterr().err
    assert not (tmp_path / "a" / "posterior.nc").exists()
    assert not (tmp_path / "b" / "posterior.nc").exists()
