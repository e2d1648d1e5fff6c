"""The ArviZ-native DataTree of ``posterior.nc`` and the dashboard drawn from it (issue 16).

``bayeslag fit`` writes :func:`bayeslag.inference.datatree.arviz_datatree`: identifier names,
one event dimension per source shared by ``observed_data`` and ``log_likelihood`` (named
alike), a ``units`` attribute on every variable, ``prior`` and ``log_prior`` groups. Checks:

* a small fit (GRB 090510, 60 events, λ-only JP with the μ interpolant and prior
  normal(0, 40); 2 chains × (150 warm-up + 100 draws): the settings of FAST_NUTS and of
  tests/cli/test_cli_fit.py, so one compiled sampler serves both in the "nuts" work unit),
  written and read back: groups, names, dimensions, units (each parsed by astropy); the
  values against independent routes: observed times are the simulated events, the per-event
  log-likelihood summed over the events is the exact L_S of
  :meth:`LagModel.lambda_log_likelihood` (the profile function, not the pointwise path), the
  log prior is scipy's normal log density, the prior draws follow N(0, 40) (KS test,
  p > KS_P_MIN) and come from stream 1 of the fit's seed; then ``az.summary``, ``az.loo``,
  ``az.psense_summary`` and ``arviz_plots.plot_prior_posterior`` run on the file with no
  warning but the two the libraries raise on their own (Pareto k above its threshold with
  200 draws, xarray's deprecation of ``DataTree.ds`` inside arviz-stats);
* the dashboard of that fit: the table's digits follow the MCSE of ``arviz_stats.mcse``
  (recomputed here), units in the labels, the rank-test p-value explained in words;
* a two-source model with vector nuisance sites and intrinsic lags, without NUTS (prior
  draws stand in for posterior draws; the tree's bookkeeping does not depend on where the
  draws come from): names, dimensions, units, the per-source split of the log-likelihood, the
  prior of the derived τ_S (it must be the τ prior: KS test) and the conditional log prior of
  the aligned ``lag_mu`` sites against the normal density written out here; the dashboard's
  pages for many values;
* the sign-marginalised (log-uniform Λ) prior: log10 Λ uniform (KS), each sign with
  probability ½ (within NSIG binomial standard errors), λ = ±|λ(Λ)|;
* :func:`variable_name` and :func:`round_to_mcse` on hand-worked examples.
"""

from __future__ import annotations

import json
import math
import warnings

import arviz as az
import arviz_plots as azp
import arviz_stats as azs
import astropy.units as u
import numpy as np
import pytest
import xarray as xr
from scipy import stats

import bayeslag  # noqa: F401  (float64)
from bayeslag.inference import SamplerConfig, build_datatree
from bayeslag.inference.datatree import (
    DATATREE_FORMAT,
    arviz_datatree,
    prior_draws,
    variable_name,
)
from bayeslag.numpyro_models import build_model
from bayeslag.physics import intrinsic_mu
from bayeslag.priors import PriorConfig, parse_lambda_prior, parse_priors
from bayeslag.report.dashboard import round_to_mcse, summary_table, write_dashboard
from bayeslag.sources import load_source
from bayeslag.workflows import run_fit

from conftest import FAST_NUTS, GRB, KS_P_MIN, MKN, NSIG, simulated_events

GROUPS = {"posterior", "prior", "sample_stats", "log_likelihood", "log_prior", "observed_data",
          "constant_data"}
WITH_UNITS = GROUPS - {"sample_stats"}
EVENT_DIM = f"{GRB}_event"
LAMBDA_PRIOR = "normal:0:40"
#: warnings arviz-stats / arviz-plots raise on their own, whatever the names: PSIS's Pareto k
#: above min(1 - 1/log10(S), 0.7) = 0.565 for S = 200 draws, and xarray 2026.12's
#: deprecation of the DataTree.ds / Dataset.to_array they call (TOOLING.md)
LIBRARY_WARNINGS = ("Estimated shape parameter of Pareto distribution",
                    "DataTree.ds is deprecated", "Dataset.to_array is deprecated")


@pytest.fixture(scope="module")
def fit(tmp_path_factory):
    """``run_fit`` of GRB 090510 (seed 31, λ = 6 s/TeV injected), its folder and its model."""
    events = simulated_events(GRB, 31, 6.0)
    out = tmp_path_factory.mktemp("native") / "fit"
    summary = run_fit([(events, load_source(GRB))], "JP", lambda_prior=LAMBDA_PRIOR,
                      out_dir=out, seed=0, progress=False, **FAST_NUTS)
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior(LAMBDA_PRIOR)))
    return out, summary, events, model


def _all_names(tree):
    for node in tree.subtree:
        ds = node.to_dataset()
        yield from (str(n) for n in ds.data_vars)
        yield from (str(d) for d in ds.dims)


@pytest.mark.slow  # the module fit fixture ~15 s; run by .ci/run (default run inside 5 min)
def test_posterior_nc_names_dims_units(fit):
    out, _, events, model = fit
    with xr.open_datatree(out / "posterior.nc", engine="h5netcdf") as dt:
        assert set(dt.children) == GROUPS
        assert dt.attrs["bayeslag_datatree"] == DATATREE_FORMAT
        bad = [n for n in _all_names(dt) if not n.isidentifier()]
        assert not bad, bad
        # one dimension name per event axis: no `event`, `event_all` or `SOURCE.event` left
        dims = {str(d) for node in dt.subtree for d in node.to_dataset().dims}
        assert dims == {"chain", "draw", EVENT_DIM, "source", "card_parameter"}, dims
        assert set(dt.log_likelihood.data_vars) == {GRB}
        assert set(dt.observed_data.data_vars) == {GRB, f"{GRB}_energy"}
        assert dt.log_likelihood[GRB].dims == ("chain", "draw", EVENT_DIM)
        assert dt.observed_data[GRB].dims == dt.observed_data[f"{GRB}_energy"].dims == (
            EVENT_DIM,)
        n = int(np.asarray(events.mask).sum())
        assert dt.observed_data.sizes[EVENT_DIM] == n == int(dt.constant_data.num_events[0])
        for group in WITH_UNITS:
            for name, da in dt[group].to_dataset().data_vars.items():
                assert "units" in da.attrs, (group, name)
                u.Unit(da.attrs["units"])  # astropy-parsable (raises otherwise)
        assert dt.posterior.lam.attrs["units"] == dt.prior.lam.attrs["units"] == "s TeV^-1"
        assert dt.posterior.lam.attrs["site"] == "lam"
        assert dt.observed_data[GRB].attrs["units"] == "s"
        assert dt.observed_data[f"{GRB}_energy"].attrs["units"] == "TeV"
        assert dt.constant_data.t_min.attrs["units"] == "s"
        assert dt.constant_data.e_max.attrs["units"] == "TeV"
        assert dt.constant_data.redshift.attrs["units"] == "1"
        assert dt.log_likelihood[GRB].attrs["density_units"] == "s^-1 TeV^-1"
        assert json.loads(dt.attrs["variable_sites"]) == {"lam": "lam"}

        # values, each against another route
        mask = np.asarray(events.mask, dtype=bool)
        np.testing.assert_array_equal(dt.observed_data[GRB].values, np.asarray(events.time)[mask])
        np.testing.assert_array_equal(dt.observed_data[f"{GRB}_energy"].values,
                                      np.asarray(events.energy)[mask])
        lam = dt.posterior.lam.values
        exact = model.lambda_log_likelihood(lam.reshape(-1), model.data([events]))
        np.testing.assert_allclose(dt.log_likelihood[GRB].values.sum(-1).reshape(-1), exact,
                                   rtol=1e-9)
        np.testing.assert_allclose(dt.log_prior.lam.values, stats.norm(0.0, 40.0).logpdf(lam),
                                   rtol=1e-12)
        prior_lam = dt.prior.lam.values.reshape(-1)
        assert dt.prior.lam.shape == (1, 500)
        assert stats.kstest(prior_lam, stats.norm(0.0, 40.0).cdf).pvalue > KS_P_MIN
        # the prior group is stream 1 of the fit's seed (0): reproducible, and not stream 0's
        again = prior_draws(model, model.data([events]), rng_key=0, num_draws=500)["lam"]
        np.testing.assert_array_equal(again, prior_lam)
        other = prior_draws(model, model.data([events]), rng_key=1, num_draws=500)["lam"]
        assert not np.allclose(other, prior_lam)


@pytest.mark.slow  # the module fit fixture ~15 s; run by .ci/run (default run inside 5 min)
def test_arviz_functions_run_on_posterior_nc(fit):
    """What a user does with the file: az.summary, az.loo, az.psense_summary, a prior–posterior
    plot; any warning beyond LIBRARY_WARNINGS (a name not found, several log-likelihood
    arrays, a missing group) fails the test."""
    out = fit[0]
    dt = az.from_netcdf(out / "posterior.nc")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = az.summary(dt)
        loo = az.loo(dt)
        sens = az.psense_summary(dt)
        pc = azp.plot_prior_posterior(dt, backend="matplotlib")
    unexpected = [f"{w.category.__name__}: {w.message}" for w in caught
                  if not any(s in str(w.message) for s in LIBRARY_WARNINGS)]
    assert not unexpected, unexpected
    assert list(table.index) == ["lam"]
    assert loo.n_data_points == dt.observed_data.sizes[EVENT_DIM] == 60
    assert loo.n_samples == 200 and math.isfinite(loo.elpd)
    # p_loo = lpd − elpd_loo, with lpd = Σ_i ln mean_s p(y_i | θ_s) computed here, is the
    # effective number of parameters: about 1 for this one-parameter model, so in (0, 5)
    ll = dt.log_likelihood[GRB].values.reshape(-1, 60)
    lpd = float(np.sum(np.log(np.mean(np.exp(ll - ll.max(0)), axis=0)) + ll.max(0)))
    assert lpd - 5.0 < loo.elpd <= lpd
    assert "lam" in list(sens.index)
    assert pc is not None
    import matplotlib.pyplot as plt

    plt.close("all")


@pytest.mark.slow  # the module fit fixture ~15 s; run by .ci/run (default run inside 5 min)
def test_dashboard_of_the_fit(fit):
    out, summary, _, _ = fit
    for name in ("trace", "rank", "posterior", "prior_posterior", "energy", "ess"):
        assert (out / f"{name}.png").stat().st_size > 1000, name
    assert summary["dashboard"]["prior_posterior"] == "prior_posterior.png"
    assert not (out / "pair.png").exists()  # one sampled value: no pair plot
    page = (out / "dashboard.html").read_text()
    assert "<td>λ</td><td>s TeV⁻¹</td>" in page  # the table: symbol, then units
    assert "λ 95 % upper limit (subluminal) [s TeV⁻¹]" in page
    assert "multi-chain rank uniformity test" in page and "not part of" in page
    for head in ("MCSE mean", "ESS bulk", "ESS tail", "R̂", "rank p", "95 % HDI"):
        assert f"<th>{head}</th>" in page, head
    # digits: the mean at the decimal of the leading digit of its MCSE (arviz_stats.mcse)
    dt = az.from_netcdf(out / "posterior.nc")
    row = summary_table(dt)[0]
    mcse = float(azs.mcse(dt.posterior.lam, method="mean").values)
    decimals = -math.floor(math.log10(mcse))
    text = row["text"]["mean"]
    shown = len(text.split(".")[1]) if "." in text else 0
    assert shown == max(decimals, 0), (text, mcse)
    assert float(text) == pytest.approx(round(float(dt.posterior.lam.mean()), decimals))
    assert f"<td>{text}</td>" in page
    assert row["rank_p"] is not None and 0.0 <= row["rank_p"] <= 1.0
    assert f"<td>{row['text']['rank_p']}</td>" in page


def _fake_run(model, data, num_chains=2, num_draws=40, seed=5):
    """A site-named tree whose 'posterior' draws are prior draws (no NUTS)."""
    draws = prior_draws(model, data, rng_key=seed, num_draws=num_chains * num_draws)
    samples = {s.name: draws[s.name].reshape(num_chains, num_draws, *draws[s.name].shape[1:])
               for s in model.sites}
    rng = np.random.default_rng(seed)
    shape = (num_chains, num_draws)
    sample_stats = {"num_steps": np.full(shape, 7), "diverging": np.zeros(shape, bool),
                    "energy": rng.normal(size=shape), "potential_energy": rng.normal(size=shape),
                    "accept_prob": np.full(shape, 0.9), "step_size": np.full(shape, 0.1)}
    config = SamplerConfig(num_warmup=0, num_samples=num_draws, num_chains=num_chains)
    return build_datatree(model, data, samples, sample_stats, config, "event", 0.0, None)


@pytest.fixture(scope="module")
def nuisance_model():
    priors = parse_priors({
        "lambda": {"dist": "normal", "loc": 0.0, "scale": 15.0},
        "nuisance": {GRB: {"spectrum.index": {"dist": "normal", "loc": 1.6, "scale": 0.15},
                           "template.means": {"dist": "normal", "loc": [0.81, 0.96],
                                              "scale": 0.01}}},
        "intrinsic": {"mode": "per-source"}}, "test_datatree_native")
    model = build_model("JP", [GRB, MKN], priors)
    data = model.data([simulated_events(GRB, 31, 6.0), simulated_events(MKN, 7, 0.0)])
    return model, data


@pytest.mark.slow  # ~12 s (two-source model, prior draws); run by .ci/run
def test_native_tree_of_a_nuisance_and_intrinsic_model(nuisance_model, tmp_path):
    model, data = nuisance_model
    tree = _fake_run(model, data)
    dt = arviz_datatree(tree, model, data, rng_key=2, num_prior_draws=400)
    expected = {"lam", f"{GRB}_spectrum_index", f"{GRB}_template_means", f"lag_mu_{GRB}",
                f"lag_mu_{MKN}", f"tau_{GRB}", f"tau_{MKN}"}
    assert set(dt.posterior.data_vars) == expected
    assert set(dt.prior.data_vars) == expected
    assert set(dt.log_prior.data_vars) == expected - {f"tau_{GRB}", f"tau_{MKN}"}  # derived
    sites = json.loads(dt.attrs["variable_sites"])
    for name in expected:
        assert dt.posterior[name].attrs["site"] == sites[name]
        assert variable_name(sites[name]) == name
    assert sites[f"{GRB}_template_means"] == f"{GRB}.template.means"
    assert dt.posterior[f"{GRB}_template_means"].dims == ("chain", "draw", f"{GRB}_pulse")
    assert dt.prior[f"{GRB}_template_means"].dims == ("chain", "draw", f"{GRB}_pulse")
    units = {n: dt.posterior[n].attrs["units"] for n in expected}
    assert units == {"lam": "s TeV^-1", f"{GRB}_spectrum_index": "1",
                     f"{GRB}_template_means": "s", f"lag_mu_{GRB}": "s TeV^-1",
                     f"lag_mu_{MKN}": "s TeV^-1", f"tau_{GRB}": "s TeV^-1",
                     f"tau_{MKN}": "s TeV^-1"}
    assert dt.posterior[f"tau_{MKN}"].attrs["source"] == MKN
    assert all(n.isidentifier() for n in _all_names(dt))

    # log_likelihood: the site-named tree's concatenated `events`, cut at the source counts
    counts = [int(c) for c in dt.constant_data.num_events.values]
    assert set(dt.log_likelihood.data_vars) == {GRB, MKN}
    joined = np.concatenate([dt.log_likelihood[GRB].values, dt.log_likelihood[MKN].values], -1)
    np.testing.assert_array_equal(joined, tree["log_likelihood"]["events"].values)
    assert dt.log_likelihood[MKN].dims == ("chain", "draw", f"{MKN}_event")
    assert dt.log_likelihood.sizes[f"{MKN}_event"] == counts[1] == dt.observed_data.sizes[
        f"{MKN}_event"]

    # the prior of the derived τ_S is the τ prior (here normal(0, default scale)), although
    # NUTS-side the aligned coordinates sample μ_S = λκ_S + f_S τ_S given λ
    site = {s.name: s for s in model.sites}
    for src in (GRB, MKN):
        tau_prior = site[f"lag_mu.{src}"].prior
        assert tau_prior.kind == "normal"
        draws = dt.prior[f"tau_{src}"].values.reshape(-1)
        assert stats.kstest(draws, tau_prior.scipy().cdf).pvalue > KS_P_MIN, src
        # conditional log prior of μ_S: N(λκ_S + f_S loc, f_S scale), f_S = intrinsic_mu(1, z)
        z = load_source(src).redshift
        f = float(intrinsic_mu(1.0, z, model.order))
        kappa = float(model.kappas({}, data)[model.source_names.index(src)])
        lam = dt.posterior.lam.values
        ref = stats.norm(lam * kappa + f * tau_prior.params["loc"],
                         f * tau_prior.params["scale"]).logpdf(
                             dt.posterior[f"lag_mu_{src}"].values)
        np.testing.assert_allclose(dt.log_prior[f"lag_mu_{src}"].values, ref, rtol=1e-10)
    index = dt.prior[f"{GRB}_spectrum_index"].values.reshape(-1)
    assert stats.kstest(index, stats.norm(1.6, 0.15).cdf).pvalue > KS_P_MIN
    # vector site: one log prior per draw, the sum over the pulses
    means = dt.posterior[f"{GRB}_template_means"].values
    ref = stats.norm([0.81, 0.96], 0.01).logpdf(means).sum(-1)
    np.testing.assert_allclose(dt.log_prior[f"{GRB}_template_means"].values, ref, rtol=1e-10)

    # the dashboard of many values: grouped pages, every value in the table
    files = write_dashboard(dt, {"model": "JP", "sources": [GRB, MKN]}, tmp_path / "dash")
    assert {"trace", f"trace_{GRB}", f"trace_{MKN}", "rank", "pair", "ess",
            "prior_posterior", "html"} <= set(files), sorted(files)
    rows = summary_table(dt)
    assert [r["variable"] for r in rows] == [
        "lam", f"{GRB}_spectrum_index", f"{GRB}_template_means[1]",
        f"{GRB}_template_means[2]", f"lag_mu_{GRB}", f"lag_mu_{MKN}", f"tau_{GRB}",
        f"tau_{MKN}"]
    assert rows[2]["label"] == f"{GRB}.template.means[1]" and rows[2]["units"] == "s"
    import matplotlib.pyplot as plt

    plt.close("all")


def test_sign_marginalised_prior_draws(grb_lag6):
    """loguniform-scale prior: log10 Λ uniform on [16, 21], sign + or − with probability ½."""
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior(
        "loguniform-scale:1e16:1e21")))
    draws = prior_draws(model, model.data([grb_lag6]), rng_key=4, num_draws=2000)
    log10 = draws["log10_Lambda_GeV"]
    assert stats.kstest(log10, stats.uniform(16.0, 5.0).cdf).pvalue > KS_P_MIN
    np.testing.assert_allclose(np.abs(draws["lam"]), draws["lam_abs"], rtol=0)
    np.testing.assert_allclose(draws["lam_abs"],
                               np.asarray(model.lam_abs_from_log10_scale(log10)), rtol=1e-12)
    positive = float(np.mean(draws["lam"] > 0))
    assert abs(positive - 0.5) <= NSIG * math.sqrt(0.25 / log10.size)
    assert "sign_log_odds" not in draws  # a function of the data, not a prior quantity


@pytest.mark.parametrize(("site", "name"), [
    ("lam", "lam"),
    (f"{GRB}.spectrum.index", f"{GRB}_spectrum_index"),
    (f"{GRB}.backgrounds.hadrons.fraction", f"{GRB}_backgrounds_hadrons_fraction"),
    (f"tau.{MKN}", f"tau_{MKN}"),
    ("tau_mean.agn_flare", "tau_mean_agn_flare"),
    (f"{GRB}.pulse_2_to_K", f"{GRB}_pulse_2_to_K"),
    ("my-source.event", "my_source_event"),
    ("2fhl.x", "v_2fhl_x"),
    ("class", "class_"),
])
def test_variable_name(site, name):
    assert variable_name(site) == name and name.isidentifier()


@pytest.mark.parametrize(("value", "mcse", "text"), [
    (5.23456, 0.0312, "5.23"),      # MCSE's leading digit at 10^-2
    (5.23456, 0.0099, "5.235"),     # ... at 10^-3
    (3.87, 0.33, "3.9"),
    (-2.02, 0.9, "-2.0"),
    (1234.5, 35.0, "1230"),         # at 10^1: rounded to tens
    (0.04, 0.3, "0.0"),
    (-0.001, 0.3, "0.0"),           # no "-0.0"
    (5.55e19, 4e17, "5.55e+19"),    # scientific from 1e5 on
    (1.0, None, "1"),
    (None, 0.1, "—"),
])
def test_round_to_mcse(value, mcse, text):
    assert round_to_mcse(value, mcse) == text
