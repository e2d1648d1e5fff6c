"""Priors as data (bayeslag.priors): parsing, command-line specs, densities, bad input.

References: scipy.stats densities for every named distribution; the loguniform-scale density
in λ derived by hand from log Λ ~ U(log Λ_min, log Λ_max) and λ = ±1/(H0 Λ^I) (module
docstring), checked by Monte Carlo and by normalisation.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import bayeslag  # noqa: F401  (float64)
from bayeslag.physics import lambda_from_scale
from bayeslag.priors import (
    DISTRIBUTIONS,
    Prior,
    PriorConfig,
    PriorError,
    load_priors,
    parse_lambda_prior,
    parse_priors,
)

SCALARS = [
    ("uniform", {"low": -3.0, "high": 5.0}),
    ("normal", {"loc": 1.0, "scale": 2.0}),
    ("truncated_normal", {"loc": 0.5, "scale": 1.0, "low": 0.0, "high": 3.0}),
    ("lognormal", {"loc": 0.3, "scale": 0.5}),
    ("loguniform", {"low": 0.1, "high": 10.0}),
    ("halfnormal", {"scale": 1.5}),
    ("beta", {"a": 2.0, "b": 5.0}),
]

PRIOR_FILE = """\
title = "test priors"

[lambda]
dist = "normal"
loc = 0.0
scale = 50.0

[parameters]
eta3 = { dist = "normal", loc = 1.0, scale = 0.5 }
eta1 = 0.0

[nuisance.grb090510_lat]
"spectrum.index" = { dist = "normal", loc = 1.6, scale = 0.1 }
"template.means" = { dist = "normal", loc = [0.80, 0.95], scale = 0.02 }

[nuisance.mkn501_magic2005.backgrounds.baseline.fraction]
dist = "beta"
a = 85.5
b = 14.5
"""


@pytest.mark.parametrize(("kind", "params"), SCALARS)
def test_numpyro_density_matches_scipy(kind, params):
    """log p of the numpyro distribution equals scipy.stats' logpdf (independent code) to
    1e-10 at points inside the support (float64 round-off of the closed forms)."""
    prior = Prior(kind, params)
    ref = prior.scipy()
    x = ref.ppf(np.linspace(0.02, 0.98, 9))
    got = np.asarray(prior.numpyro().log_prob(jnp.asarray(x)))
    np.testing.assert_allclose(got, ref.logpdf(x), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(prior.log_pdf_lambda(x), ref.logpdf(x), rtol=1e-12)


@pytest.mark.parametrize(("kind", "params"), SCALARS)
def test_support_and_description(kind, params):
    prior = Prior(kind, params)
    lo, hi = prior.support()
    ref = prior.scipy()
    assert lo <= ref.ppf(1e-9) and ref.ppf(1 - 1e-9) <= hi
    assert prior.describe().startswith(kind + "(")
    again = Prior(prior.to_dict()["dist"], {k: v for k, v in prior.to_dict().items()
                                            if k != "dist"})
    assert again.params == prior.params


def test_vector_prior_event_shape():
    prior = Prior("normal", {"loc": [0.8, 0.95], "scale": 0.02})
    d = prior.check_size(2).numpyro(2)
    assert d.event_shape == (2,) and d.batch_shape == ()
    ref = (np.log(1 / (0.02 * math.sqrt(2 * math.pi))) * 2)
    assert float(d.log_prob(jnp.asarray([0.8, 0.95]))) == pytest.approx(ref, rel=1e-12)
    with pytest.raises(PriorError, match="expected 3 values"):
        prior.check_size(3)
    with pytest.raises(PriorError, match="expected a single number"):
        prior.check_size(None)


def test_cli_specs():
    p = parse_lambda_prior("uniform:-100:100")
    assert p.kind == "uniform" and p.params == {"low": -100.0, "high": 100.0}
    p = parse_lambda_prior("normal:0:36")
    assert p.kind == "normal" and p.params == {"loc": 0.0, "scale": 36.0}
    p = parse_lambda_prior("loguniform-scale:1e15:1e22")
    assert p.kind == "loguniform_scale"
    assert p.params == {"Lambda_min_GeV": 1e15, "Lambda_max_GeV": 1e22}
    assert parse_lambda_prior("fixed:34.6").is_fixed


def test_loguniform_scale_lambda_range_and_density():
    """|λ| range: λ(Λ_max) .. λ(Λ_min) from physics.lambda_from_scale; the density
    1/(2 I ln(Λmax/Λmin) |λ|) integrates to 1 over both branches (scipy quad, 1e-9) and
    matches a Monte Carlo histogram of log|λ| drawn as the model does (4e5 draws, seed 1;
    bin probabilities within 5 σ of their binomial error)."""
    for order in (1, 2):
        p = parse_lambda_prior("loguniform-scale:1e16:1e21")
        lo, hi = p.lambda_range(order, 73.0)
        assert lo == pytest.approx(float(lambda_from_scale(1e21, order)), rel=1e-14)
        assert hi == pytest.approx(float(lambda_from_scale(1e16, order)), rel=1e-14)
        # integrate in log|λ| (the density times |λ| is flat)
        def f(v, p=p, order=order):
            return 2 * math.exp(p.log_pdf_lambda(np.exp(v), order)) * math.exp(v)

        total = integrate.quad(f, math.log(lo), math.log(hi), epsabs=0, epsrel=1e-11)[0]
        assert total == pytest.approx(1.0, abs=1e-9)
        assert p.log_pdf_lambda(np.asarray([0.5 * lo, 2 * hi, 0.0]), order).max() == -np.inf
        assert p.log_pdf_lambda(-lo * 1.5, order) == p.log_pdf_lambda(lo * 1.5, order)
    rng = np.random.default_rng(1)
    u = rng.uniform(16, 21, 400_000)
    lam = 1.0 / ((73.0 / 3.0856775814913673e19) * (10.0 ** u * 1e-3))
    edges = np.linspace(np.log(lam.min()), np.log(lam.max()), 11)
    counts, _ = np.histogram(np.log(lam), edges)
    widths = np.diff(edges)
    expected = widths / (math.log(10) * 5) * lam.size
    err = np.sqrt(expected)
    assert np.all(np.abs(counts - expected) < 5 * err)


def test_prior_file_round_trip(tmp_path):
    path = tmp_path / "priors.toml"
    path.write_text(PRIOR_FILE)
    cfg = load_priors(path)
    assert cfg.path == str(path)
    assert cfg.lam.kind == "normal" and cfg.lam.params["scale"] == 50.0
    assert cfg.parameters["eta3"].kind == "normal"
    assert cfg.parameters["eta1"].is_fixed and cfg.parameters["eta1"].params["value"] == 0.0
    g = cfg.nuisance["grb090510_lat"]
    assert set(g) == {"spectrum.index", "template.means"}
    assert g["template.means"].size == 2
    m = cfg.nuisance["mkn501_magic2005"]
    assert set(m) == {"backgrounds.baseline.fraction"} and m[
        "backgrounds.baseline.fraction"].kind == "beta"
    d = cfg.to_dict()
    assert d["lambda"] == {"dist": "normal", "loc": 0.0, "scale": 50.0}
    assert cfg.with_lambda("uniform:-1:1").lam.kind == "uniform"
    assert cfg.with_lambda(None) is cfg
    assert PriorConfig().lam is None


def test_every_distribution_is_constructible():
    examples = {"uniform": {"low": 0, "high": 1}, "normal": {"loc": 0, "scale": 1},
                "truncated_normal": {"loc": 0, "scale": 1}, "lognormal": {"loc": 0, "scale": 1},
                "loguniform": {"low": 1, "high": 2}, "halfnormal": {"scale": 1},
                "beta": {"a": 1, "b": 1}, "fixed": {"value": 3},
                "loguniform_scale": {"Lambda_min_GeV": 1e10, "Lambda_max_GeV": 1e20}}
    assert set(examples) == set(DISTRIBUTIONS)
    for kind, params in examples.items():
        assert Prior(kind, params).kind == kind


# ----------------------------------------------------------------------------------------------
# bad input: one test per kind, naming the file and the key


def _write(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def test_unknown_distribution_names_file_and_key(tmp_path):
    path = _write(tmp_path, '[lambda]\ndist = "cauchy"\nloc = 0.0\nscale = 1.0\n')
    with pytest.raises(PriorError, match=r"bad\.toml: key 'lambda': unknown distribution "
                       r"'cauchy'"):
        load_priors(path)


def test_missing_parameter(tmp_path):
    path = _write(tmp_path, '[parameters.eta3]\ndist = "normal"\nloc = 0.0\n')
    with pytest.raises(PriorError, match=r"key 'parameters.eta3.scale': missing parameter"):
        load_priors(path)


def test_unknown_parameter(tmp_path):
    path = _write(tmp_path, '[lambda]\ndist = "normal"\nloc = 0.0\nsigma = 1.0\n')
    with pytest.raises(PriorError, match=r"key 'lambda.sigma': unknown parameter for normal"):
        load_priors(path)


def test_string_value_is_never_evaluated(tmp_path):
    path = _write(tmp_path, '[lambda]\ndist = "normal"\nloc = "__import__(\'os\')"\n'
                  'scale = 1.0\n')
    with pytest.raises(PriorError, match=r"key 'lambda.loc': expected a number, got the "
                       r"string .* never evaluated"):
        load_priors(path)


def test_invalid_values(tmp_path):
    with pytest.raises(PriorError, match=r"key 'lambda.scale': expected scale > 0"):
        load_priors(_write(tmp_path, '[lambda]\ndist = "normal"\nloc = 0.0\nscale = -1.0\n'))
    with pytest.raises(PriorError, match=r"key 'lambda.high': expected high > low"):
        load_priors(_write(tmp_path, '[lambda]\ndist = "uniform"\nlow = 1.0\nhigh = 1.0\n'))
    with pytest.raises(PriorError, match=r"expected Λ_max > Λ_min"):
        load_priors(_write(tmp_path, '[lambda]\ndist = "loguniform_scale"\n'
                           'Lambda_min_GeV = 1e20\nLambda_max_GeV = 1e19\n'))


def test_unknown_table_and_missing_dist(tmp_path):
    with pytest.raises(PriorError, match=r"key 'priors': unknown table"):
        load_priors(_write(tmp_path, '[priors]\nx = 1\n'))
    with pytest.raises(PriorError, match=r"key 'lambda.dist': missing key 'dist'"):
        load_priors(_write(tmp_path, '[lambda]\nloc = 0.0\n'))


def test_lambda_only_prior_elsewhere(tmp_path):
    path = _write(tmp_path, '[parameters.eta3]\ndist = "loguniform_scale"\n'
                  'Lambda_min_GeV = 1e10\nLambda_max_GeV = 1e20\n')
    with pytest.raises(PriorError, match=r"key 'parameters.eta3.dist': loguniform_scale is a "
                       r"prior on λ only"):
        load_priors(path)


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(PriorError, match="not valid TOML"):
        load_priors(_write(tmp_path, "[lambda\n"))
    with pytest.raises(FileNotFoundError, match="prior file not found"):
        load_priors(tmp_path / "nope.toml")


@pytest.mark.parametrize(("spec", "message"), [
    ("cauchy:0:1", r"--lambda-prior: key '<spec>': unknown λ prior 'cauchy:0:1'"),
    ("normal:0", r"normal takes 2 number\(s\)"),
    ("uniform:a:1", r"--lambda-prior: key 'low': .* expected a number for low"),
    ("normal:0:0", r"--lambda-prior: key 'scale': expected scale > 0"),
    ("loguniform-scale:1e20:1e19", r"expected Λ_max > Λ_min"),
    ("uniform:-inf:1", r"expected a finite number"),
])
def test_bad_cli_specs(spec, message):
    with pytest.raises(PriorError, match=message):
        parse_lambda_prior(spec)


def test_parse_priors_from_dict_names_origin():
    cfg = parse_priors({"lambda": {"dist": "uniform", "low": -1.0, "high": 1.0}}, "inline")
    assert cfg.lam.origin == "inline" and cfg.lam.key == "lambda"
    with pytest.raises(PriorError, match=r"inline: key 'nuisance.src.spectrum.index': "
                       r"expected a table"):
        parse_priors({"nuisance": {"src": {"spectrum": {"index": "wide"}}}}, "inline")


# ----------------------------------------------------------------------------------------------
# bounds (issue 12): non-finite values, widths, truncation, Λ range, sizes, metadata, nesting


@pytest.mark.parametrize(("text", "message"), [
    ('dist = "uniform"\nlow = nan\nhigh = 1.0', r"key 'lambda.low': expected a finite number"),
    ('dist = "uniform"\nlow = -1e308\nhigh = 1e308', r"key 'lambda.high': high − low overflows"),
    ('dist = "truncated_normal"\nloc = 0.0\nscale = 1.0\nlow = nan',
     r"key 'lambda.low': expected a number or -inf, got nan"),
    ('dist = "truncated_normal"\nloc = 0.0\nscale = 1.0\nhigh = -inf',
     r"key 'lambda.high': expected a number or inf"),
    ('dist = "truncated_normal"\nloc = 0.0\nscale = 1.0\nlow = 31.0',
     r"key 'lambda.low': the interval .* more than 30 scales from loc"),
    ('dist = "truncated_normal"\nloc = 0.0\nscale = 1.0\nhigh = -40.0',
     r"key 'lambda.high': the interval"),
    ('dist = "loguniform_scale"\nLambda_min_GeV = 0.5\nLambda_max_GeV = 1e19',
     r"key 'lambda.Lambda_min_GeV': 0.5 is outside \[1, 1e\+40\] GeV"),
    ('dist = "loguniform_scale"\nLambda_min_GeV = 1e10\nLambda_max_GeV = 1e41',
     r"key 'lambda.Lambda_max_GeV': 1e\+41 is outside"),
    (f'dist = "normal"\nloc = {"9" * 400}\nscale = 1.0',
     r"key 'lambda.loc': expected a finite number, got an integer of 1329 bits"),
])
def test_bounds(tmp_path, text, message):
    with pytest.raises(PriorError, match=message):
        load_priors(_write(tmp_path, f"[lambda]\n{text}\n"))


def test_vector_bounds(tmp_path):
    loc = ", ".join(["0.9"] * 1001)
    with pytest.raises(PriorError, match=r"key 'nuisance.src.template.means.loc': 1001 values "
                       r"is more than the 1000 allowed"):
        load_priors(_write(tmp_path, f'[nuisance.src]\n"template.means" = {{ dist = "normal", '
                           f'loc = [{loc}], scale = 0.1 }}\n'))
    with pytest.raises(PriorError, match=r"key 'nuisance.src.m.scale': expected 2 values \(as "
                       r"many as loc\), got 3"):
        load_priors(_write(tmp_path, '[nuisance.src]\nm = { dist = "normal", loc = [0.8, 0.9], '
                           'scale = [0.1, 0.1, 0.1] }\n'))


@pytest.mark.parametrize(("text", "key"), [("title = 5", "title"), ("note = [1]", "note"),
                                           ("references = 3", "references")])
def test_metadata_types(tmp_path, text, key):
    with pytest.raises(PriorError, match=rf"key '{key}': expected a string"):
        load_priors(_write(tmp_path, text + "\n"))


def test_nesting(tmp_path):
    deep = "[nuisance." + ".".join(["a"] * 100) + "]\nx = 1.0\n"
    with pytest.raises(PriorError, match=r"key 'nuisance': nested too deeply"):
        load_priors(_write(tmp_path, deep))
    with pytest.raises(PriorError, match=r"key '<file>': nested too deeply"):
        load_priors(_write(tmp_path, "x = " + "[" * 5000 + "]" * 5000 + "\n"))
    # parse_priors walks dicts built in code with the same guard
    table: dict = {"x": 1.0}
    for _ in range(100):
        table = {"a": table}
    with pytest.raises(PriorError, match=r"nested too deeply"):
        parse_priors({"nuisance": {"src": table}}, "inline")


def test_priors_at_their_bounds(tmp_path):
    cfg = load_priors(_write(tmp_path, '[lambda]\ndist = "loguniform_scale"\n'
                             'Lambda_min_GeV = 1.0\nLambda_max_GeV = 1e40\n'
                             '[parameters]\neta3 = { dist = "truncated_normal", loc = 0.0, '
                             'scale = 1.0, low = -30.0, high = -29.0 }\n'))
    assert cfg.lam.lambda_range(4, 73.0)[1] < math.inf
    assert 0.0 < cfg.lam.lambda_range(4, 73.0)[0]
    assert cfg.parameters["eta3"].support() == (-30.0, -29.0)
