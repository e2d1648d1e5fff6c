"""The NumPyro model (bayeslag.numpyro_models): its log density is the likelihood × prior.

References are independent routes to the same numbers:

* log densities from :func:`bayeslag.likelihood.neg2_log_likelihood` at κ_* of
  :func:`bayeslag.physics.kappa_star` plus scipy.stats prior densities;
* nuisance values: a *source card* edited with ``dataclasses.replace`` (the card's floats, as a
  user would edit the TOML) and turned into its SourceModel, not the model's ``_replace`` path;
* the sign-marginalised λ prior: the two-term mixture ½ L(+|λ|) + ½ L(−|λ|) written out with
  numpy's logaddexp.

Tolerances: 1e-10 relative on log densities of O(1e2–1e4) (float64 sums over ≤ 1500 events).
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro.infer.util import log_density as numpyro_log_density

import bayeslag  # noqa: F401  (float64)
from bayeslag import likelihood as lk
from bayeslag.cards import load
from bayeslag.inference import sample
from bayeslag.inference.nuts import _COMPILED
from bayeslag.numpyro_models import LagModel, ModelData, build_model, nuisance_fields
from bayeslag.physics import kappa_star, lambda_from_scale
from bayeslag.priors import Prior, PriorConfig, PriorError, parse_lambda_prior, parse_priors
from bayeslag.sources import GaussianPulses, PowerLaw, load_source

from conftest import FAST_NUTS, GRB, MKN, simulated_events

REL = 1e-10


@pytest.fixture(scope="module")
def grb_events():
    return simulated_events(GRB, 11, lam=5.0)


@pytest.fixture(scope="module")
def mkn_events():
    return simulated_events(MKN, 12, lam=20.0)


_neg2_jit = jax.jit(lk.neg2_log_likelihood, static_argnums=(4,))


def neg2(lam, data, source_card, card="JP", params=None):
    card = load(card)
    kappa = float(kappa_star(source_card.redshift, card, params))
    return float(_neg2_jit(lam, data, source_card.model(), kappa, card.order))


_LOG_DENSITY = {}


def log_density(model, args, kwargs, values):
    """numpyro.infer.util.log_density under jax.jit (eager op-by-op dispatch of the
    likelihood is slow); returns (log density, {site: {"value": ...}})."""
    if model not in _LOG_DENSITY:
        def fn(vals, data):
            ld, tr = numpyro_log_density(model, (data,), {}, vals)
            return ld, {k: {"value": v["value"]} for k, v in tr.items()
                        if v["type"] in ("sample", "deterministic")}

        _LOG_DENSITY[model] = jax.jit(fn)
    vals = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in values.items()}
    return _LOG_DENSITY[model](vals, args[0])


def test_lambda_only_log_density(grb_events, mkn_events):
    """One and two sources: log p = Σ_S −L_S/2 + log prior (scipy)."""
    prior = parse_lambda_prior("normal:0:50")
    for names, evs in (([GRB], [grb_events]), ([GRB, MKN], [grb_events, mkn_events])):
        model = build_model("JP", names, PriorConfig(lam=prior))
        data = model.data(evs)
        for lam in (-7.0, 0.0, 3.3):
            got, _ = log_density(model, (data,), {}, {"lam": lam})
            ref = sum(-0.5 * neg2(lam, e, load_source(n)) for n, e in zip(names, evs,
                                                                            strict=True))
            ref += prior.scipy().logpdf(lam)
            assert float(got) == pytest.approx(ref, rel=REL)


def test_sign_marginalised_log_density(grb_events):
    """loguniform-scale: p(u, D) = U(u) × (½ L(+|λ(u)|) + ½ L(−|λ(u)|)), u = log10 Λ/GeV."""
    prior = parse_lambda_prior("loguniform-scale:1e16:1e21")
    model = build_model("JP", [GRB], PriorConfig(lam=prior))
    assert model.sign_marginalised and [s.name for s in model.sites] == ["log10_Lambda_GeV"]
    data = model.data([grb_events])
    src = load_source(GRB)
    for u in (16.5, 18.0, 20.7):
        lam = float(lambda_from_scale(10.0 ** u, 1))
        got, tr = log_density(model, (data,), {}, {"log10_Lambda_GeV": u})
        lp, ln = -0.5 * neg2(lam, grb_events, src), -0.5 * neg2(-lam, grb_events, src)
        ref = -math.log(5.0) + np.logaddexp(lp, ln) - math.log(2.0)
        assert float(got) == pytest.approx(ref, rel=REL)
        assert float(tr["sign_log_odds"]["value"]) == pytest.approx(lp - ln, rel=1e-9,
                                                                    abs=1e-9)
        assert float(tr["lam_abs"]["value"]) == pytest.approx(lam, rel=1e-13)


def test_card_parameters_enter_through_kappa_basis(grb_events, mkn_events):
    """DSR with η3 free and λ fixed, and mixed with D_s, C_v free and λ free: κ from
    physics.kappa_star at the same parameter values."""
    pri = parse_priors({"lambda": 20.0, "parameters": {
        "eta3": {"dist": "normal", "loc": 1.0, "scale": 0.5}, "eta1": 0.0}})
    model = build_model("DSR", [GRB, MKN], pri)
    assert [s.name for s in model.sites] == ["eta3"]
    data = model.data([grb_events, mkn_events])
    for eta3 in (0.3, 1.0, 1.7):
        got, tr = log_density(model, (data,), {}, {"eta3": eta3})
        params = {"eta1": 0.0, "eta2": 0.0, "eta3": eta3}
        ref = sum(-0.5 * neg2(20.0, e, load_source(n), "DSR", params)
                  for n, e in ((GRB, grb_events), (MKN, mkn_events)))
        ref += Prior("normal", {"loc": 1.0, "scale": 0.5}).scipy().logpdf(eta3)
        assert float(got) == pytest.approx(ref, rel=REL)
        kap = [float(kappa_star(load_source(n).redshift, load("DSR"), params))
               for n in (GRB, MKN)]
        np.testing.assert_allclose(np.asarray(tr["kappa_star"]["value"]), kap, rtol=1e-12)

    pri = parse_priors({"lambda": {"dist": "normal", "loc": 0.0, "scale": 30.0}, "parameters": {
        "D_s": {"dist": "normal", "loc": 1.0, "scale": 0.3},
        "C_v": {"dist": "normal", "loc": -1.0, "scale": 0.3}}})
    model = build_model("mixed", [MKN], pri)
    data = model.data([mkn_events])
    vals = {"lam": 12.0, "D_s": 0.8, "C_v": -0.6}
    got, _ = log_density(model, (data,), {}, vals)
    ref = -0.5 * neg2(12.0, mkn_events, load_source(MKN), "mixed", {"D_s": 0.8, "C_v": -0.6})
    ref += sum(p.scipy().logpdf(vals[k]) for k, p in
               (("lam", model.lambda_prior), ("D_s", pri.parameters["D_s"]),
                ("C_v", pri.parameters["C_v"])))
    assert float(got) == pytest.approx(ref, rel=REL)


def test_nuisance_parameters_equal_an_edited_card(grb_events, mkn_events):
    """Sampled template, spectrum and background values give the likelihood of the card
    edited to those values (dataclasses.replace on the frozen SourceCard)."""
    pri = parse_priors({"lambda": {"dist": "normal", "loc": 0.0, "scale": 50.0}, "nuisance": {
        GRB: {"spectrum.index": {"dist": "normal", "loc": 1.6, "scale": 0.1},
              "template.means": {"dist": "normal", "loc": [0.80, 0.95], "scale": 0.02},
              "template.amplitudes": {"dist": "lognormal", "loc": math.log(0.8),
                                      "scale": 0.3}},
        MKN: {"backgrounds.baseline.fraction": {"dist": "beta", "a": 85.5, "b": 14.5},
              "backgrounds.baseline.index": {"dist": "normal", "loc": 2.7, "scale": 0.1},
              "template.sigmas": {"dist": "lognormal", "loc": 5.4, "scale": 0.2}}}})
    model = build_model("JP", [GRB, MKN], pri)
    assert set(model.nuisance_sites) == {
        f"{GRB}.spectrum.index", f"{GRB}.template.means", f"{GRB}.template.amplitudes",
        f"{MKN}.backgrounds.baseline.fraction", f"{MKN}.backgrounds.baseline.index",
        f"{MKN}.template.sigmas"}
    data = model.data([grb_events, mkn_events])
    vals = {"lam": 4.0, f"{GRB}.spectrum.index": 1.7,
            f"{GRB}.template.means": jnp.asarray([0.79, 0.97]),
            f"{GRB}.template.amplitudes": jnp.asarray([0.6]),
            f"{MKN}.backgrounds.baseline.fraction": 0.84,
            f"{MKN}.backgrounds.baseline.index": 2.65,
            f"{MKN}.template.sigmas": jnp.asarray([240.0])}
    got, _ = log_density(model, (data,), {}, vals)

    grb = load_source(GRB)
    grb2 = dataclasses.replace(
        grb, spectrum=PowerLaw(1.7, grb.e_min, grb.e_max),
        template=GaussianPulses(means=(0.79, 0.97), sigmas=grb.template.sigmas,
                                amplitudes=(1.0, 0.6)))
    mkn = load_source(MKN)
    mkn2 = dataclasses.replace(
        mkn, backgrounds=(("baseline", 0.84, PowerLaw(2.65, mkn.e_min, mkn.e_max)),),
        template=mkn.template._replace(sigmas=(240.0,)))
    ref = -0.5 * (neg2(4.0, grb_events, grb2) + neg2(4.0, mkn_events, mkn2))
    logp = {k: float(np.sum(pri.nuisance[s][f].numpyro(None if np.ndim(vals[k]) == 0
                                                       else np.size(vals[k])).log_prob(
                                                           jnp.asarray(vals[k]))))
            for k in vals if k != "lam" for s, f in [k.split(".", 1)]}
    ref += sum(logp.values()) + model.lambda_prior.scipy().logpdf(4.0)
    assert float(got) == pytest.approx(ref, rel=REL)


def test_fixed_nuisance_values_change_the_card(grb_events):
    pri = parse_priors({"lambda": {"dist": "normal", "loc": 0.0, "scale": 50.0},
                        "nuisance": {GRB: {"spectrum.index": 1.9}}})
    model = build_model("JP", [GRB], pri)
    assert model.nuisance_sites == ()
    got, _ = log_density(model, (model.data([grb_events]),), {}, {"lam": 2.0})
    grb = load_source(GRB)
    grb2 = dataclasses.replace(grb, spectrum=PowerLaw(1.9, grb.e_min, grb.e_max))
    ref = -0.5 * neg2(2.0, grb_events, grb2) + model.lambda_prior.scipy().logpdf(2.0)
    assert float(got) == pytest.approx(ref, rel=REL)


def test_pointwise_log_likelihood_sums_to_the_factor(grb_events, mkn_events):
    model = build_model("JP", [GRB, MKN], PriorConfig(lam=parse_lambda_prior("normal:0:50")))
    data = model.data([grb_events, mkn_events])
    draws = {"lam": np.asarray([-3.0, 0.5, 8.0])}
    per_event = model.pointwise_log_likelihood(draws, data, per="event")
    per_source = model.pointwise_log_likelihood(draws, data, per="source")
    assert [p.shape for p in per_event] == [(3, 60), (3, 1491)]
    for i, lam in enumerate(draws["lam"]):
        ref = [-0.5 * neg2(lam, grb_events, load_source(GRB)),
               -0.5 * neg2(lam, mkn_events, load_source(MKN))]
        np.testing.assert_allclose([p[i].sum() for p in per_event], ref, rtol=REL)
        np.testing.assert_allclose([p[i] for p in per_source], ref, rtol=REL)
    grid = np.asarray([-3.0, 0.5, 8.0])
    np.testing.assert_allclose(model.lambda_log_likelihood(grid, data),
                               [sum(p[i] for p in per_source) for i in range(3)], rtol=REL)


def test_padded_events_are_ignored(grb_events):
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:50")))
    pad = 40
    padded = lk.EventData(jnp.concatenate([grb_events.time, jnp.full(pad, 1.0)]),
                          jnp.concatenate([grb_events.energy, jnp.full(pad, 0.01)]),
                          jnp.concatenate([grb_events.mask, jnp.zeros(pad, bool)]))
    a, _ = log_density(model, (model.data([grb_events]),), {}, {"lam": 3.0})
    b, _ = log_density(model, (model.data([padded]),), {}, {"lam": 3.0})
    assert float(a) == pytest.approx(float(b), rel=1e-13)
    pw = model.pointwise_log_likelihood({"lam": np.asarray([3.0])}, model.data([padded]))
    assert pw[0].shape == (1, 60)


def test_same_shapes_do_not_retrace_or_recompile():
    """A second data set of the same shapes reuses the traced and compiled sampler: the
    model body is not traced again and the jitted chain function holds one compiled entry."""
    model = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:40")))
    first = model.data([simulated_events(GRB, 101, lam=2.0)])
    second = model.data([simulated_events(GRB, 102, lam=-4.0)])
    assert jnp.shape(first.events[0].time) == jnp.shape(second.events[0].time)
    kw = FAST_NUTS
    dt1 = sample(model, first, rng_key=1, **kw)
    traces = model.trace_count
    # (other tests may have compiled this model object with other sampler settings: the
    # check is that the second data set adds no entry and no compilation to any of them)
    entries = dict(_COMPILED[model])
    sizes = {k: c.sequential._cache_size() for k, c in entries.items()}
    assert 1 in sizes.values()
    dt2 = sample(model, second, rng_key=2, **kw)
    assert model.trace_count == traces
    assert dict(_COMPILED[model]) == entries
    assert {k: c.sequential._cache_size() for k, c in entries.items()} == sizes
    # different data give different posteriors (the data really are arguments)
    assert not np.allclose(dt1.posterior.lam.values, dt2.posterior.lam.values)


def test_build_model_reuses_the_model_object():
    a = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:40")))
    b = build_model(load("JP"), load_source(GRB), PriorConfig(lam=parse_lambda_prior(
        "normal:0:40")))
    assert a is b and isinstance(a, LagModel)
    c = build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("normal:0:41")))
    assert c is not a


def test_default_lambda_prior_is_card_based():
    """Default: uniform ±4 × (window length / highest energy) / |κ_*| of the tightest source
    (GRB 090510: 0.95 s / 0.031 TeV / κ_*(0.903) for JP)."""
    model = build_model("JP", [GRB])
    prior = model.lambda_prior
    assert prior.kind == "uniform" and prior.origin == "default"
    ref = 4 * 0.95 / 0.031 / float(kappa_star(0.903, load("JP")))
    assert prior.params["high"] == pytest.approx(ref, rel=5e-3)  # rounded to 3 digits
    assert prior.params["low"] == -prior.params["high"]


def test_nuisance_fields_of_every_card():
    f = nuisance_fields(GRB)
    assert set(f) == {"template.means", "template.sigmas", "template.amplitudes",
                      "spectrum.index"}
    assert f["template.means"].size == 2 and f["template.amplitudes"].size == 1
    f = nuisance_fields("grb190114c_magic")
    assert {"template.index", "template.t_start", "backgrounds.background.fraction"} <= set(f)
    f = nuisance_fields("pks2155_hess2006")
    assert f["template.peaks"].size == 5 and f["template.amplitudes"].size == 4
    assert f["template.sigma_rise"].constraint == "positive"
    f = nuisance_fields(MKN)
    assert "template.amplitudes" not in f  # one pulse: its height is not identifiable
    assert f["backgrounds.baseline.fraction"].constraint == "unit"


def test_model_data_shapes(grb_events, mkn_events):
    model = build_model("DSR", [GRB, MKN], parse_priors(
        {"lambda": 10.0, "parameters": {"eta3": {"dist": "normal", "loc": 1, "scale": 1}}}))
    data = model.data([grb_events, mkn_events])
    assert isinstance(data, ModelData)
    assert np.shape(data.kappa_offset) == (2,) and np.shape(data.kappa_basis) == (2, 3)
    z = np.asarray([0.903, 0.034])
    kap = [float(kappa_star(zi, load("DSR"), {"eta3": 1.0})) for zi in z]
    np.testing.assert_allclose(np.asarray(model.kappas({}, data)), kap, rtol=1e-12)
    desc = model.describe()
    json.dumps(desc)
    assert desc["sites"] == {"eta3": {"dist": "normal", "loc": 1.0, "scale": 1.0}}


# ----------------------------------------------------------------------------------------------
# bad input


def test_unknown_source_in_nuisance():
    pri = parse_priors({"nuisance": {"crab": {"spectrum.index": {"dist": "normal", "loc": 2,
                                                                 "scale": 1}}}}, "p.toml")
    with pytest.raises(PriorError, match=r"p\.toml: key 'nuisance.crab': source 'crab' is not "
                       r"part of this fit; its sources are: grb090510_lat"):
        build_model("JP", [GRB], pri)


def test_unknown_nuisance_field():
    pri = parse_priors({"nuisance": {GRB: {"template.index": {"dist": "normal", "loc": 2,
                                                              "scale": 1}}}}, "p.toml")
    with pytest.raises(PriorError, match=r"key 'nuisance.grb090510_lat.template.index': source "
                       r"'grb090510_lat' has no nuisance field 'template.index'; its fields are"):
        build_model("JP", [GRB], pri)


def test_prior_support_must_fit_the_field():
    pri = parse_priors({"nuisance": {GRB: {"template.sigmas": {"dist": "normal", "loc": 0.1,
                                                               "scale": 0.05}}}}, "p.toml")
    with pytest.raises(PriorError, match=r"key 'nuisance.grb090510_lat.template.sigmas': "
                       r"normal\(.*\) allows values outside the domain"):
        build_model("JP", [GRB], pri)
    pri = parse_priors({"nuisance": {MKN: {"backgrounds.baseline.fraction": {
        "dist": "uniform", "low": 0.5, "high": 1.2}}}}, "p.toml")
    with pytest.raises(PriorError, match=r"values in \[0, 1\]"):
        build_model("JP", [MKN], pri)


def test_vector_length_must_match():
    pri = parse_priors({"nuisance": {GRB: {"template.means": {"dist": "normal",
                                                              "loc": [0.8, 0.9, 1.0],
                                                              "scale": 0.1}}}}, "p.toml")
    with pytest.raises(PriorError, match=r"key 'nuisance.grb090510_lat.template.means.loc': "
                       r"expected 2 values"):
        build_model("JP", [GRB], pri)


def test_unknown_card_parameter():
    pri = parse_priors({"parameters": {"eta4": {"dist": "normal", "loc": 0, "scale": 1}}},
                       "p.toml")
    with pytest.raises(PriorError, match=r"p\.toml: key 'parameters.eta4': card 'DSR' has no "
                       r"parameter 'eta4'; its parameters are: eta1, eta2, eta3"):
        build_model("DSR", [GRB], pri)
    with pytest.raises(PriorError, match=r"card 'JP' has no parameter 'eta3'; its parameters "
                       r"are: \(none\)"):
        build_model("JP", [GRB], parse_priors({"parameters": {"eta3": 1.0}}))


def test_nothing_to_sample_and_bad_sources(grb_events):
    with pytest.raises(ValueError, match="nothing to sample"):
        build_model("JP", [GRB], PriorConfig(lam=parse_lambda_prior("fixed:3")))
    with pytest.raises(ValueError, match="each source may appear once"):
        build_model("JP", [GRB, GRB])
    model = build_model("JP", [GRB, MKN], PriorConfig(lam=parse_lambda_prior("normal:0:5")))
    with pytest.raises(ValueError, match=r"expected 2 event data sets"):
        model.data([grb_events])
    with pytest.raises(KeyError, match="unknown source 'crab'"):
        build_model("JP", ["crab"])


def test_model_layer_does_not_import_matplotlib():
    code = ("import sys, bayeslag.numpyro_models, bayeslag.inference, bayeslag.priors; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "[]"


def test_numpyro_after_a_lazy_arviz_import():
    """arviz-base imports numpyro lazily; bayeslag must still see a whole numpyro.distributions
    (a first submodule import through the lazy stub left it without ``distribution``, and
    numpyro.factor then failed; tests/inference run alone showed it)."""
    code = ("import arviz_base, bayeslag.numpyro_models; "
            "from numpyro.distributions import biject_to; import numpyro.distributions as d; "
            "import sys; print(hasattr(d, 'distribution'), 'matplotlib' in sys.modules)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert res.stdout.split() == ["True", "False"]
