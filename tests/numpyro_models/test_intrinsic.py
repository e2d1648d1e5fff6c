"""Source-intrinsic lags, sampled and flexible emission profiles and the μ interpolant (issue 14).

Every reference value is computed here by an independent route: the intrinsic delay from the
formula of PHYSICS.md ("Source-intrinsic lags") in numpy, the model's likelihood factor from
:func:`bayeslag.likelihood.neg2_log_likelihood_mu` at μ_S = λκ_S + 2(1+z)^(I+1)τ_S/(I+1) with κ
from :func:`bayeslag.physics.kappa_star`, its prior terms from scipy, the interpolant from the
exact :func:`bayeslag.likelihood.profile_function`, and the normalisation of the flexible
profile by a 2-D Gauss–Legendre quadrature of the per-event density over the window.
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro import handlers
from scipy import stats

import bayeslag  # noqa: F401  (float64)
from bayeslag import likelihood as lk
from bayeslag._internal.toml import CardError
from bayeslag.cards import load
from bayeslag.numpyro_models import build_model, interpolated_data
from bayeslag.numpyro_models.fields import default_intrinsic_scale
from bayeslag.numpyro_models.interpolant import (
    DEFAULT_TOL,
    build_interpolant,
    interpolant_value,
)
from bayeslag.physics import delay, intrinsic_delay, intrinsic_mu, kappa_star
from bayeslag.priors import PriorError, TemplateConfig, parse_priors
from bayeslag.sources import load_file, load_source

from conftest import FAST_NUTS, GRB, MKN, MODELS_DIR, simulated_events

PRIOR_FILE = "myprior.toml"
GRB_DATA = "grb090510_lat_data"  # a card without `class`


@pytest.fixture(scope="module")
def grb_events():
    """GRB 090510 (60 events), JP λ = 5 s/TeV, seed 11 (as tests/inference)."""
    return simulated_events(GRB, 11, lam=5.0)


@pytest.fixture(scope="module")
def mkn_events():
    """Mkn 501 (1491 events, with background), JP λ = 20 s/TeV, seed 12 (as tests/inference)."""
    return simulated_events(MKN, 12, lam=20.0)


_neg2_mu = jax.jit(lk.neg2_log_likelihood_mu, static_argnums=(3,))


def priors(table: dict) -> object:
    return parse_priors(table, PRIOR_FILE)


# ----------------------------------------------------------------------------------------------
# 1. physics


@pytest.mark.parametrize("order", [1, 2])
def test_intrinsic_delay_is_the_physics_formula(order):
    """Δt_int = (1+z) τ ((E(1+z))^I − (E_ref(1+z))^I) (numpy), and it is the propagation delay
    at μ = intrinsic_mu(τ, z, I) to 1e-13 relative (of the largest delay of the set)."""
    rng = np.random.default_rng(5)
    energy = np.exp(rng.uniform(math.log(1e-4), math.log(12.0), 64))
    for z in (0.034, 0.903, 2.5):
        for tau in (-3.7, 0.21, 40.0):
            for e_ref in (0.0, 3e-4, 0.5):
                ref = (1 + z) * tau * ((energy * (1 + z)) ** order - (e_ref * (1 + z)) ** order)
                got = np.asarray(intrinsic_delay(energy, tau, z, order, e_ref))
                scale = np.max(np.abs(ref))
                np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13 * scale)
                via_mu = np.asarray(delay(energy, intrinsic_mu(tau, z, order), 1.0, order,
                                          e_ref))
                np.testing.assert_allclose(via_mu, got, rtol=1e-13, atol=1e-13 * scale)
    # the closed form of μ_int itself
    assert float(intrinsic_mu(1.5, 0.903, order)) == pytest.approx(
        2 * 1.903 ** (order + 1) * 1.5 / (order + 1), rel=1e-15)


# ----------------------------------------------------------------------------------------------
# 2. the model's density: exact likelihood at the shifted μ, and the priors


def _trace(model, data, values):
    """Trace of the model with the site values substituted (jitted; log probs per site)."""
    def fn(vals, d):
        tr = handlers.trace(handlers.substitute(model, data=vals)).get_trace(d)
        out = {}
        for name, site in tr.items():
            if site["type"] != "sample":
                continue
            lp = site["fn"].log_prob(site["value"])
            out[name] = jnp.sum(lp)
        return out

    vals = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in values.items()}
    return {k: float(v) for k, v in jax.jit(fn)(vals, data).items()}


def _reference_loglik(card, names, events, lam, taus):
    """Σ_S −½ L_S(λκ_S + 2(1+z_S)^(I+1) τ_S/(I+1)) from the plain likelihood."""
    total = 0.0
    for name, ev, tau in zip(names, events, taus, strict=True):
        src = load_source(name)
        kappa = float(kappa_star(src.redshift, card))
        mu = lam * kappa + 2.0 * (1 + src.redshift) ** (card.order + 1) * tau / (card.order + 1)
        total += -0.5 * float(_neg2_mu(mu, ev, src.model(), card.order))
    return total


LAM_PRIOR = {"dist": "normal", "loc": 0.0, "scale": 50.0}
TAUS = {GRB: 2.0, MKN: -30.0}


@pytest.mark.parametrize(("parameterisation", "card_name"), [
    ("aligned", "JP"), ("non-centred", "JP"),
    # ~5 s: a second order compiles everything again; the physics test covers I = 2
    pytest.param("aligned", "JP2", marks=pytest.mark.slow)])
def test_per_source_density_is_the_shifted_likelihood(parameterisation, card_name, grb_events,
                                                      mkn_events):
    """Per-source τ_S: the factor is Σ_S −½ L_S at the shifted μ_S, the prior terms are scipy's
    (in aligned coordinates μ_S | λ ~ N(λκ_S + f_S loc, f_S scale): p(τ_S)/f_S), and the
    derived τ_S are the values put in."""
    card = load(card_name)
    names, events = [GRB, MKN], [grb_events, mkn_events]
    tau_priors = {GRB: {"dist": "normal", "loc": 0.5, "scale": 3.0},
                  MKN: {"dist": "normal", "loc": 0.0, "scale": 100.0}}
    model = build_model(card, names, priors({"lambda": LAM_PRIOR, "intrinsic": {
        "mode": "per-source", "parameterisation": parameterisation, "tau": tau_priors}}))
    assert model.aligned == (parameterisation == "aligned")
    lam = 4.0
    taus = [TAUS[n] for n in names]
    factors = [float(intrinsic_mu(1.0, load_source(n).redshift, card.order)) for n in names]
    kappas = [float(kappa_star(load_source(n).redshift, card)) for n in names]
    values = {"lam": lam}
    for n, tau, f, k in zip(names, taus, factors, kappas, strict=True):
        if model.aligned:
            values[f"lag_mu.{n}"] = lam * k + f * tau
        else:
            values[f"tau.{n}"] = tau
    lp = _trace(model, model.data(events), values)
    ref = _reference_loglik(card, names, events, lam, taus)
    assert lp["log_likelihood"] == pytest.approx(ref, rel=1e-10)
    assert lp["lam"] == pytest.approx(stats.norm(0, 50).logpdf(lam), rel=1e-12)
    for n, tau, f in zip(names, taus, factors, strict=True):
        p = tau_priors[n]
        ref_prior = stats.norm(p["loc"], p["scale"]).logpdf(tau)
        if model.aligned:
            assert lp[f"lag_mu.{n}"] == pytest.approx(ref_prior - math.log(f), rel=1e-12)
        else:
            assert lp[f"tau.{n}"] == pytest.approx(ref_prior, rel=1e-12)
    # the derived lags and the shifts the model uses
    np.testing.assert_allclose(np.asarray(model.taus(values)), taus, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(model.intrinsic_mus(values)),
                               [f * t for f, t in zip(factors, taus, strict=True)], rtol=1e-12)
    if model.aligned:
        draws = {k: np.full((2, 3), v) for k, v in values.items()}
        derived = model.derived_draws(draws)
        for n, tau in zip(names, taus, strict=True):
            assert derived[f"tau.{n}"].shape == (2, 3)
            np.testing.assert_allclose(derived[f"tau.{n}"], tau, rtol=1e-12)


@pytest.mark.parametrize("parameterisation", ["aligned", "non-centred"])
def test_hierarchical_density_is_the_shifted_likelihood(parameterisation, grb_events,
                                                        mkn_events):
    """Hierarchical τ_S = mean_c + scale_c ε_S: the factor is the shifted likelihood, and the
    prior terms are the hyperpriors (scipy) and N(ε; 0, 1) (non-centred) or N(τ_S; mean_c,
    scale_c)/f_S (aligned). Aligned: both sources in one class ([intrinsic.classes]);
    non-centred: each in its card's class."""
    names, events = [GRB, MKN], [grb_events, mkn_events]
    card = load("JP")
    intrinsic = {"mode": "hierarchical", "parameterisation": parameterisation,
                 "population": {"grb": {"mean": {"dist": "normal", "loc": 1.0, "scale": 4.0},
                                        "scale": {"dist": "halfnormal", "scale": 20.0}}}}
    if parameterisation == "aligned":
        intrinsic["classes"] = {MKN: "grb"}
    model = build_model(card, names, priors({"lambda": LAM_PRIOR, "intrinsic": intrinsic}))
    classes = ("grb", "grb") if parameterisation == "aligned" else ("grb", "agn_flare")
    assert model.source_classes == classes
    lam, taus = -3.0, [TAUS[n] for n in names]
    hyper = {"grb": (0.7, 12.0), "agn_flare": (-5.0, 40.0)}
    factors = [float(intrinsic_mu(1.0, load_source(n).redshift, 1)) for n in names]
    kappas = [float(kappa_star(load_source(n).redshift, card)) for n in names]
    values = {"lam": lam}
    for c in dict.fromkeys(classes):
        values[f"tau_mean.{c}"], values[f"tau_scale.{c}"] = hyper[c]
    for n, c, tau, f, k in zip(names, classes, taus, factors, kappas, strict=True):
        m, s = hyper[c]
        if model.aligned:
            values[f"lag_mu.{n}"] = lam * k + f * tau
        else:
            values[f"tau_raw.{n}"] = (tau - m) / s
    lp = _trace(model, model.data(events), values)
    assert lp["log_likelihood"] == pytest.approx(
        _reference_loglik(card, names, events, lam, taus), rel=1e-10)
    assert lp["tau_mean.grb"] == pytest.approx(stats.norm(1.0, 4.0).logpdf(0.7), rel=1e-12)
    assert lp["tau_scale.grb"] == pytest.approx(stats.halfnorm(scale=20.0).logpdf(12.0),
                                                rel=1e-12)
    if not model.aligned:  # agn_flare: the documented defaults, T = default_intrinsic_scale
        t = default_intrinsic_scale(load_source(MKN), 1)
        assert lp["tau_mean.agn_flare"] == pytest.approx(stats.norm(0, t).logpdf(-5.0),
                                                         rel=1e-12)
        assert lp["tau_scale.agn_flare"] == pytest.approx(
            stats.lognorm(0.5, scale=0.5 * t).logpdf(40.0), rel=1e-12)
    for n, c, tau, f in zip(names, classes, taus, factors, strict=True):
        m, s = hyper[c]
        if model.aligned:
            ref = stats.norm(m, s).logpdf(tau) - math.log(f)
            assert lp[f"lag_mu.{n}"] == pytest.approx(ref, rel=1e-12)
        else:
            assert lp[f"tau_raw.{n}"] == pytest.approx(stats.norm().logpdf((tau - m) / s),
                                                       rel=1e-12)
    np.testing.assert_allclose(np.asarray(model.taus(values)), taus, rtol=1e-12)
    derived = model.derived_draws({k: np.asarray([v]) for k, v in values.items()})
    for n, tau in zip(names, taus, strict=True):
        np.testing.assert_allclose(derived[f"tau.{n}"], [tau], rtol=1e-12)


def test_log_likelihood_method_takes_the_shifts(grb_events, mkn_events):
    """model.log_likelihood(λ, κ, models, data, model.intrinsic_mus(values)) is the shifted sum;
    without shifts it is the propagation-only likelihood."""
    names, events = [GRB, MKN], [grb_events, mkn_events]
    model = build_model("JP", names, priors({"lambda": LAM_PRIOR,
                                             "intrinsic": {"mode": "per-source"}}))
    data = model.data(events)
    lam, taus = 4.0, [TAUS[n] for n in names]
    values = {"lam": lam, **{f"tau.{n}": t for n, t in zip(names, taus, strict=True)}}
    if model.aligned:
        kap = np.asarray(model.kappas({}, data))
        values = {"lam": lam, **{f"lag_mu.{n}": lam * kap[i] + float(
            intrinsic_mu(t, load_source(n).redshift, 1)) for i, (n, t) in
            enumerate(zip(names, taus, strict=True))}}
    kappas = model.kappas(values, data)
    fn = jax.jit(lambda v, d, shifted: model.log_likelihood(
        model.lam_value(v), model.kappas(v, d), model.source_models(v), d,
        model.intrinsic_mus(v) if shifted else None), static_argnums=2)
    ref = _reference_loglik(load("JP"), names, events, lam, taus)
    assert float(fn(values, data, True)) == pytest.approx(ref, rel=1e-10)
    assert float(fn(values, data, False)) == pytest.approx(
        _reference_loglik(load("JP"), names, events, lam, [0.0, 0.0]), rel=1e-10)
    assert np.asarray(kappas).shape == (2,)


# ----------------------------------------------------------------------------------------------
# 3. the μ interpolant


_CHUNK = 200  # μ points per call of the compiled evaluators below (one compilation each)


def _chunked(fn, mus):
    mus = np.asarray(mus, dtype=np.float64)
    size = -(-mus.size // _CHUNK) * _CHUNK
    padded = np.concatenate([mus, np.full(size - mus.size, mus[-1])])
    return np.concatenate([np.asarray(fn(jnp.asarray(padded[k:k + _CHUNK])))
                           for k in range(0, size, _CHUNK)])[:mus.size]


_EXACT = {}


def _exact_values(events, source, name, mus):
    """The exact L_S(μ) (profile_function), compiled once per source."""
    if name not in _EXACT:
        _EXACT[name] = jax.jit(jax.vmap(lambda m, d, s: lk.profile_function(d, s, 1)(m),
                                        in_axes=(0, None, None)))
    return _chunked(lambda m: _EXACT[name](m, events, source), mus)


_interp_jit = jax.jit(jax.vmap(interpolant_value, in_axes=(None, 0)))


def _interp_values(interp, mus):
    return _chunked(lambda m: _interp_jit(interp, m), mus)


def _realistic(which, grb_events, mkn_events):
    """Events, name and the μ range of the default per-source intrinsic model (mu_ranges)."""
    events, name = {"grb": (grb_events, GRB), "mkn": (mkn_events, MKN)}[which]
    model = build_model("JP", [name], priors({"intrinsic": {"mode": "per-source"}}))
    (lo, hi), = model.mu_ranges()
    return events, name, model.source_models({})[0], lo, hi


@pytest.mark.parametrize("which", [
    "grb", pytest.param("mkn", marks=pytest.mark.slow)])  # mkn: 1491 events, ~10 s compiling
def test_interpolant_is_exact_to_its_tolerance(which, grb_events, mkn_events):
    """On the μ range of the default per-source model, at 200 random μ where L_S is within
    ``focus`` = 200 of its minimum (seed 2024), the interpolant is within 2 × tol of the exact
    profile function. Not within tol: the midpoint check does not bound the error, because the
    cubic Hermite error L⁽⁴⁾(ξ)/4! (μ−x_k)²(μ−x_{k+1})² is largest at the midpoint only for a
    constant L⁽⁴⁾; measured (64 points per interval, 3 GRB data sets) the largest error is
    1.31–1.39 × the largest midpoint error, up to 1.23e-3 (see the xfail below). At the nodes
    the values are exact; beyond the range the wall raises the value ever more steeply."""
    events, name, source, lo, hi = _realistic(which, grb_events, mkn_events)
    interp, info = build_interpolant(events, source, 1, lo, hi)
    assert info["unresolved"] == 0 and info["max_error"] <= DEFAULT_TOL
    scan = np.linspace(lo, hi, 400)
    exact_scan = _exact_values(events, source, name, scan)
    inside = scan[exact_scan <= exact_scan.min() + 200.0]
    rng = np.random.default_rng(2024)
    mus = rng.uniform(inside.min(), inside.max(), 200)
    exact = _exact_values(events, source, name, mus)
    err = np.abs(_interp_values(interp, mus) - exact)
    print(f"{name}: {info['num_nodes']} nodes, midpoint error {info['max_error']:.3g}, "
          f"random-point error {err.max():.3g}")
    assert err.max() <= 2.0 * DEFAULT_TOL, (err.max(), info)
    nodes = np.asarray(interp.nodes)
    np.testing.assert_allclose(_interp_values(interp, nodes),
                               _exact_values(events, source, name, nodes), rtol=1e-12, atol=1e-9)
    width = hi - lo
    for end, sign in ((hi, 1.0), (lo, -1.0)):
        steps = end + sign * width * np.array([0.0, 0.01, 0.05, 0.2, 1.0])
        vals = _interp_values(interp, steps)
        assert np.all(np.diff(vals) > 0), (end, vals)
        assert np.all(np.diff(np.diff(vals) / np.diff(steps) * sign) > 0), (end, vals)
        assert vals[-1] - vals[0] > 1e5


def test_interpolant_small_range_far_below_tolerance(grb_events):
    """On a narrow range (129 start nodes over 40 s/TeV) no refinement is needed and the
    error at 200 random points is far below tol (1e-3): seen 1.4e-7."""
    source = load_source(GRB).model()
    interp, info = build_interpolant(grb_events, source, 1, -15.0, 25.0)
    assert info["rounds"] == 1 and info["mu_range"] == [-15.0, 25.0]
    mus = np.random.default_rng(7).uniform(-15.0, 25.0, 200)
    err = np.abs(_interp_values(interp, mus) - _exact_values(grb_events, source, GRB, mus))
    assert err.max() <= 0.01 * DEFAULT_TOL


def test_interpolant_dense_error_within_tolerance(grb_events, mkn_events):
    """64 points per interval over the focus region: the largest error is ≤ tol."""
    events, name, source, lo, hi = _realistic("grb", grb_events, mkn_events)
    interp, _ = build_interpolant(events, source, 1, lo, hi)
    x = np.asarray(interp.nodes)
    s = np.linspace(0.0, 1.0, 65)[1:-1]
    mus = (x[:-1, None] + np.diff(x)[:, None] * s[None, :]).ravel()
    exact = _exact_values(events, source, name, mus)
    near = exact <= exact.min() + 200.0
    err = np.abs(_interp_values(interp, mus) - exact)[near]
    assert err.max() <= DEFAULT_TOL, err.max()


@pytest.mark.slow  # ~8 s: 61 λ × 3 τ exact evaluations; test_fit_per_source_intrinsic_summary
#                   (tests/cli) checks the interpolant's stated accuracy in the default run
def test_interpolated_data_matches_the_exact_path(grb_events):
    """A per-source intrinsic model of GRB 090510 fed interpolated_data: its log-likelihood
    equals the exact path's within 1e-3 in ln L on a grid of λ at three τ (the focus region;
    tol = 1e-3 in −2 ln L would be 5e-4, but see the xfail above: seen 5.2e-4), and the
    normalised grid posterior in λ at τ = 0 agrees to 1e-3."""
    model = build_model("JP", [GRB], priors({"intrinsic": {"mode": "per-source"}}))
    exact_data = model.data([grb_events])
    fast_data, infos = interpolated_data(model, exact_data)
    assert infos[0] is not None and infos[0]["max_error"] <= DEFAULT_TOL
    (a, b), = model.mu_ranges()
    z = load_source(GRB).redshift

    def loglik(d):
        return jax.jit(jax.vmap(lambda lam, sh: model.log_likelihood(
            lam, model.kappas({}, d), model.source_models({}), d, jnp.stack([sh])),
            in_axes=(0, None)))

    grid = jnp.linspace(-10.0, 20.0, 61)
    exact_fn, fast_fn = loglik(exact_data), loglik(fast_data)
    kappa = float(kappa_star(z, load("JP")))
    for tau in (0.0, 0.5, -0.4):
        shift = float(intrinsic_mu(tau, z, 1))
        assert a <= grid[0] * kappa + shift and grid[-1] * kappa + shift <= b
        exact = np.asarray(exact_fn(grid, jnp.float64(shift)))
        fast = np.asarray(fast_fn(grid, jnp.float64(shift)))
        near = exact >= exact.max() - 100.0  # −2 ln L within 200 of the minimum
        assert near.sum() > 10
        assert np.max(np.abs(fast - exact)[near]) <= DEFAULT_TOL, tau
        if tau == 0.0:
            pe, pf = exact - np.logaddexp.reduce(exact), fast - np.logaddexp.reduce(fast)
            assert np.max(np.abs(pe - pf)[near]) <= 1e-3


# ----------------------------------------------------------------------------------------------
# 4. prior files: [intrinsic] and [template.SOURCE]


_BAD = {
    "intrinsic_not_a_table": ({"intrinsic": 5}, "intrinsic"),
    "intrinsic_unknown_key": ({"intrinsic": {"mood": "x"}}, "intrinsic.mood"),
    "intrinsic_unknown_mode": ({"intrinsic": {"mode": "both"}}, "intrinsic.mode"),
    "intrinsic_mode_not_a_string": ({"intrinsic": {"mode": 1}}, "intrinsic.mode"),
    "intrinsic_bad_parameterisation": ({"intrinsic": {"parameterisation": "centred"}},
                                       "intrinsic.parameterisation"),
    "tau_not_a_table": ({"intrinsic": {"tau": 3.0}}, "intrinsic.tau"),
    "tau_prior_vector": ({"intrinsic": {"tau": {GRB: {"dist": "normal", "loc": [0.0, 1.0],
                                                      "scale": 1.0}}}}, f"intrinsic.tau.{GRB}"),
    "tau_prior_loguniform_scale": ({"intrinsic": {"tau": {GRB: {
        "dist": "loguniform_scale", "Lambda_min_GeV": 1e10, "Lambda_max_GeV": 1e19}}}},
        f"intrinsic.tau.{GRB}"),
    "tau_prior_scale_zero": ({"intrinsic": {"tau": {GRB: {"dist": "normal", "loc": 0.0,
                                                          "scale": 0.0}}}},
                             f"intrinsic.tau.{GRB}.scale"),
    "tau_prior_string": ({"intrinsic": {"tau": {GRB: "normal(0, 1)"}}}, f"intrinsic.tau.{GRB}"),
    "classes_not_a_table": ({"intrinsic": {"classes": "grb"}}, "intrinsic.classes"),
    "bad_class": ({"intrinsic": {"classes": {GRB: "quasar"}}}, f"intrinsic.classes.{GRB}"),
    "population_not_a_table": ({"intrinsic": {"population": 1.0}}, "intrinsic.population"),
    "population_unknown_class": ({"intrinsic": {"population": {"quasar": {}}}},
                                 "intrinsic.population.quasar"),
    "population_class_not_a_table": ({"intrinsic": {"population": {"grb": 2.0}}},
                                     "intrinsic.population.grb"),
    "population_unknown_key": ({"intrinsic": {"population": {"grb": {"median": 1.0}}}},
                               "intrinsic.population.grb.median"),
    "population_scale_negative_support": (
        {"intrinsic": {"population": {"grb": {"scale": {"dist": "normal", "loc": 1.0,
                                                        "scale": 1.0}}}}},
        "intrinsic.population.grb.scale"),
    "population_scale_uniform_below_zero": (
        {"intrinsic": {"population": {"grb": {"scale": {"dist": "uniform", "low": -1.0,
                                                        "high": 1.0}}}}},
        "intrinsic.population.grb.scale"),
    "population_scale_fixed_negative": (
        {"intrinsic": {"population": {"grb": {"scale": -2.0}}}}, "intrinsic.population.grb.scale"),
    "population_mean_vector": (
        {"intrinsic": {"population": {"grb": {"mean": {"dist": "normal", "loc": [0.0, 1.0],
                                                       "scale": 1.0}}}}},
        "intrinsic.population.grb.mean"),
    "template_not_a_table": ({"template": 5}, "template"),
    "template_source_not_a_table": ({"template": {GRB: "flexible"}}, f"template.{GRB}"),
    "template_unknown_key": ({"template": {GRB: {"kind": "flexible", "colour": 1}}},
                             f"template.{GRB}.colour"),
    "template_unknown_kind": ({"template": {GRB: {"kind": "spline"}}}, f"template.{GRB}.kind"),
    "num_basis_on_sampled": ({"template": {GRB: {"kind": "sampled", "num_basis": 10}}},
                             f"template.{GRB}.num_basis"),
    "length_scale_on_card": ({"template": {GRB: {"kind": "card", "length_scale": 0.1}}},
                             f"template.{GRB}.length_scale"),
    "amplitude_without_kind": ({"template": {GRB: {"amplitude": 1.0}}},
                               f"template.{GRB}.amplitude"),
    "num_basis_1": ({"template": {GRB: {"kind": "flexible", "num_basis": 1}}},
                    f"template.{GRB}.num_basis"),
    "num_basis_201": ({"template": {GRB: {"kind": "flexible", "num_basis": 201}}},
                      f"template.{GRB}.num_basis"),
    "num_basis_float": ({"template": {GRB: {"kind": "flexible", "num_basis": 12.0}}},
                        f"template.{GRB}.num_basis"),
    "num_basis_bool": ({"template": {GRB: {"kind": "flexible", "num_basis": True}}},
                       f"template.{GRB}.num_basis"),
    "length_scale_normal": ({"template": {GRB: {"kind": "flexible", "length_scale": {
        "dist": "normal", "loc": 0.1, "scale": 0.05}}}}, f"template.{GRB}.length_scale"),
    "amplitude_fixed_zero": ({"template": {GRB: {"kind": "flexible", "amplitude": 0.0}}},
                             f"template.{GRB}.amplitude"),
    "amplitude_vector": ({"template": {GRB: {"kind": "flexible", "amplitude": {
        "dist": "halfnormal", "scale": [1.0, 2.0]}}}}, f"template.{GRB}.amplitude"),
}


@pytest.mark.parametrize("case", sorted(_BAD))
def test_bad_intrinsic_and_template_tables(case):
    """Each error path of _parse_intrinsic / _parse_template: a PriorError naming the file and
    the key."""
    table, key = _BAD[case]
    with pytest.raises(PriorError) as info:
        priors(table)
    assert info.value.path == PRIOR_FILE
    assert info.value.key == key, str(info.value)
    assert f"{PRIOR_FILE}: key '{key}'" in str(info.value)


def test_good_tables_parse():
    """The documented layout parses into IntrinsicConfig and TemplateConfig."""
    cfg = priors({"intrinsic": {"mode": "hierarchical", "parameterisation": "non-centred",
                                "classes": {GRB_DATA: "grb"},
                                "population": {"grb": {"mean": {"dist": "normal", "loc": 0.0,
                                                                "scale": 2.0},
                                                       "scale": {"dist": "halfnormal",
                                                                 "scale": 2.0}}}},
                  "template": {GRB_DATA: {"kind": "flexible", "num_basis": 24,
                                          "length_scale": {"dist": "lognormal", "loc": -2.0,
                                                           "scale": 0.5}}}})
    assert cfg.intrinsic.mode == "hierarchical"
    assert cfg.intrinsic.parameterisation == "non-centred"
    assert cfg.intrinsic.classes == {GRB_DATA: "grb"}
    assert cfg.intrinsic.population["grb"]["scale"].kind == "halfnormal"
    assert cfg.templates[GRB_DATA] == TemplateConfig(
        "flexible", 24, cfg.templates[GRB_DATA].length_scale, None)
    assert priors({}).intrinsic.mode == "none" and priors({}).templates == {}


_MODEL_BAD = {
    "tau_unknown_source": ([GRB], {"intrinsic": {"mode": "per-source",
                                                 "tau": {"nosuch": 1.0}}}, "nosuch"),
    "classes_unknown_source": ([GRB], {"intrinsic": {"mode": "hierarchical",
                                                     "classes": {"nosuch": "grb"}}}, "nosuch"),
    "template_unknown_source": ([GRB], {"template": {"nosuch": {"kind": "flexible"}}},
                                "template.nosuch"),
    "hierarchical_without_class": ([GRB, GRB_DATA], {"intrinsic": {"mode": "hierarchical"}},
                                   f"intrinsic.classes.{GRB_DATA}"),
    "flexible_and_template_nuisance": (
        [GRB], {"template": {GRB: {"kind": "flexible"}},
                "nuisance": {GRB: {"template.means": {"dist": "normal", "loc": [0.8, 0.95],
                                                      "scale": 0.02}}}},
        f"nuisance.{GRB}.template.means"),
}


@pytest.mark.parametrize("case", sorted(_MODEL_BAD))
def test_model_refuses(case):
    """build_model refuses sources that are not in the fit, a hierarchical source without a
    class, template nuisances beside a flexible profile: a PriorError naming the file and the
    key (the source's name at least: see the xfail below)."""
    names, table, key = _MODEL_BAD[case]
    with pytest.raises(PriorError) as info:
        build_model("JP", names, priors(table))
    assert info.value.path == PRIOR_FILE
    assert key in info.value.key, str(info.value)


@pytest.mark.parametrize("table", ["tau", "classes"])
def test_unknown_intrinsic_source_names_the_full_key(table):
    """The key named is the file's key: intrinsic.tau.nosuch / intrinsic.classes.nosuch."""
    value = 1.0 if table == "tau" else "grb"
    mode = "per-source" if table == "tau" else "hierarchical"
    with pytest.raises(PriorError) as info:
        build_model("JP", [GRB], priors({"intrinsic": {"mode": mode, table: {"nosuch": value}}}))
    assert info.value.key == f"intrinsic.{table}.nosuch", str(info.value)


def test_hierarchical_class_from_the_prior_file():
    """A source without a card class is accepted once [intrinsic.classes] gives it; a card's
    class is used otherwise."""
    model = build_model("JP", [GRB, GRB_DATA], priors({"intrinsic": {
        "mode": "hierarchical", "classes": {GRB_DATA: "grb"}}}))
    assert model.source_classes == ("grb", "grb")
    assert [s.name for s in model.sites if s.role in ("tau_mean", "tau_scale")] == [
        "tau_mean.grb", "tau_scale.grb"]
    model = build_model("JP", [GRB, MKN], priors({"intrinsic": {"mode": "hierarchical"}}))
    assert model.source_classes == ("grb", "agn_flare")


_FIXED = {
    "tau": ({"intrinsic": {"mode": "per-source", "tau": {GRB: 0.5}}}, f"intrinsic.tau.{GRB}"),
    "population_mean": ({"intrinsic": {"mode": "hierarchical",
                                       "population": {"grb": {"mean": 0.0}}}},
                        "intrinsic.population.grb.mean"),
    "flexible_length_scale": ({"template": {GRB: {"kind": "flexible", "length_scale": 0.1}}},
                              f"template.{GRB}.length_scale"),
}


@pytest.mark.parametrize("case", sorted(_FIXED))
def test_fixed_hyperparameter_is_refused_or_held(case, grb_events):
    """A fixed τ_S, population mean or GP hyperparameter is either held at its value or refused
    up front with a PriorError naming the file and the key; never an error at sampling."""
    table, key = _FIXED[case]
    try:
        model = build_model("JP", [GRB], priors(table))
    except PriorError as exc:
        assert exc.path == PRIOR_FILE and exc.key == key
        return
    tr = handlers.trace(handlers.seed(model, 0)).get_trace(model.data([grb_events]))
    assert "log_likelihood" in tr


# ----------------------------------------------------------------------------------------------
# 5. templates: flexible (normalised exactly) and sampled (default priors)


def _gl_nodes(lo, hi, panels, order=12):
    x, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(lo, hi, panels + 1)
    half = 0.5 * np.diff(edges)[:, None]
    return ((edges[:-1, None] + half * (1 + x)).ravel(), (half * w).ravel())


@pytest.mark.parametrize("name", [GRB, MKN])
def test_flexible_profile_is_normalised(name):
    """kind = "flexible": ∫∫_window p(t, E | μ) dt dE = 1 within 1e-6 for random GP heights and
    three lags (2-D composite Gauss–Legendre: 12 nodes × 120 panels in t, × 40 panels in log E;
    the quadrature error is far below 1e-8 for Gaussians of width ≥ the basis spacing)."""
    num = 16
    model = build_model("JP", [name], priors({"template": {name: {"kind": "flexible",
                                                                  "num_basis": num}}}))
    assert [s.name for s in model.sites][1:] == [f"{name}.template.length_scale",
                                                 f"{name}.template.amplitude",
                                                 f"{name}.template.log_heights_raw"]
    card = load_source(name)
    rng = np.random.default_rng(7)
    h = (card.t_max - card.t_min) / (num - 1)
    values = {f"{name}.template.length_scale": 2.5 * h, f"{name}.template.amplitude": 1.3,
              f"{name}.template.log_heights_raw": rng.normal(size=num)}
    source = model.source_models(values)[0]
    heights = np.asarray(source.template.amplitudes)
    assert heights.shape == (num,) and np.ptp(heights) > 0.1 * heights.max()
    t, wt = _gl_nodes(card.t_min, card.t_max, 120)
    v, wv = _gl_nodes(math.log(card.e_min), math.log(card.e_max), 40)
    e = np.exp(v)
    tt, ee = np.meshgrid(t, e, indexing="ij")
    weights = wt[:, None] * (wv * e)[None, :]
    dens = jax.jit(lambda mu: lk.log_density_mu(jnp.asarray(tt), jnp.asarray(ee), mu, source, 1))
    span = lk.mu_range(card, 1)
    for mu in (0.0, 0.3 * span, -0.6 * span):
        total = float(np.sum(np.exp(np.asarray(dens(mu))) * weights))
        assert total == pytest.approx(1.0, abs=1e-6), (mu, total)


def test_sampled_template_default_priors_and_overrides():
    """kind = "sampled": every pulse parameter is a site whose default prior is centred on the
    card's value; an explicit [nuisance] prior replaces its default."""
    card = load_source(GRB)
    means, sigmas = np.asarray(card.template.means), np.asarray(card.template.sigmas)
    amps = np.asarray(card.template.amplitudes)
    model = build_model("JP", [GRB], priors({"template": {GRB: {"kind": "sampled"}}}))
    sites = {s.name: s for s in model.sites}
    assert {f"{GRB}.template.means", f"{GRB}.template.sigmas",
            f"{GRB}.template.amplitudes"} <= set(sites)
    p = sites[f"{GRB}.template.means"].prior
    assert p.kind == "normal"
    np.testing.assert_allclose(p.params["loc"], means, rtol=1e-15)
    np.testing.assert_allclose(p.params["scale"], 0.5 * sigmas, rtol=1e-15)
    p = sites[f"{GRB}.template.sigmas"].prior
    assert p.kind == "lognormal"
    np.testing.assert_allclose(p.params["loc"], np.log(sigmas), rtol=1e-15)
    p = sites[f"{GRB}.template.amplitudes"].prior
    np.testing.assert_allclose(np.atleast_1d(p.params["loc"]), np.log(amps[1:] / amps[0]),
                               rtol=1e-15)
    at_loc = {k: np.broadcast_to(v.prior.params["loc"] if k.endswith("means") else np.exp(
        v.prior.params["loc"]), (v.size,)) for k, v in sites.items() if ".template." in k}
    pulses = model.source_models(at_loc)[0].template
    np.testing.assert_allclose(np.asarray(pulses.means), means, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(pulses.sigmas), sigmas, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(pulses.amplitudes) / float(pulses.amplitudes[0]),
                               amps / amps[0], rtol=1e-14)
    # an explicit prior wins, the other defaults stay
    own = {"dist": "normal", "loc": [0.81, 0.96], "scale": 0.01}
    model = build_model("JP", [GRB], priors({"template": {GRB: {"kind": "sampled"}},
                                             "nuisance": {GRB: {"template.means": own}}}))
    sites = {s.name: s for s in model.sites}
    p = sites[f"{GRB}.template.means"].prior
    assert p.params["loc"] == (0.81, 0.96) and p.params["scale"] == 0.01
    assert sites[f"{GRB}.template.sigmas"].prior.kind == "lognormal"


# ----------------------------------------------------------------------------------------------
# 6. NUTS smoke run through the interpolant


@pytest.mark.slow  # ~18 s at load 9 on 2 cores (NUTS compile + 2 × 250 iterations)
def test_nuts_per_source_through_the_interpolant(grb_events):
    """Per-source intrinsic model of GRB 090510 on interpolated data, FAST_NUTS, seed 3: runs,
    ``tau.grb090510_lat`` is in the posterior, nothing is NaN."""
    from bayeslag.inference import sample

    model = build_model("JP", [GRB], priors({"intrinsic": {"mode": "per-source"}}))
    data, infos = interpolated_data(model, model.data([grb_events]))
    assert infos[0] is not None
    tree = sample(model, data, rng_key=3, **FAST_NUTS)
    post = tree["posterior"]
    names = set(post.data_vars)
    assert f"tau.{GRB}" in names and "lam" in names, names
    for n in names:
        values = np.asarray(post[n].values)
        assert values.shape[:2] == (FAST_NUTS["num_chains"], FAST_NUTS["num_samples"])
        assert np.all(np.isfinite(values)), n
    assert np.std(np.asarray(post[f"tau.{GRB}"].values)) > 0


# ----------------------------------------------------------------------------------------------
# 7. the card's class


def test_card_class_is_checked(tmp_path):
    """class = "quasar" is a CardError naming the file and the key; the known ones load."""
    text = (MODELS_DIR / "sources" / f"{GRB}.toml").read_text()
    assert 'class = "grb"' in text
    bad = tmp_path / "mycard.toml"
    bad.write_text(text.replace('class = "grb"', 'class = "quasar"', 1))
    with pytest.raises(CardError) as info:
        load_file(bad)
    assert info.value.key == "class" and "mycard.toml" in str(info.value)
    assert "quasar" in str(info.value)
    for cls in ("agn_flare", "grb", "pulsar"):
        good = tmp_path / f"{cls}.toml"
        good.write_text(text.replace('class = "grb"', f'class = "{cls}"', 1))
        assert load_file(good).source_class == cls
    none = tmp_path / "none.toml"
    none.write_text(text.replace('class = "grb"', "", 1))
    assert load_file(none).source_class == ""
    assert Path(load_source(GRB_DATA).path).is_file() and load_source(GRB_DATA).source_class == ""
