"""The Laplace approximation of ln Z (``log_evidence(..., method="laplace")``).

References
----------
* Posteriors that are exactly Gaussian in numpyro's unconstrained space, where the Laplace
  approximation is exact: a conjugate normal (θ ~ N(m, t²), y_i ~ N(θ, 1)), a correlated 2-D
  Gaussian likelihood under normal priors, and a log-normal prior with a likelihood Gaussian in
  ln θ (the transform θ = e^z and its Jacobian enter). Closed forms from scipy; tolerance 1e-9
  (a Newton decrement ≤ 1e-10 nat leaves < 1e-10 in −U; the rest is rounding).
* A Gamma prior with a Poisson likelihood (conjugate): in z = ln θ the integrand is
  e^{a z − b e^z}, whose Laplace series is Stirling's, ln Γ(a) = Laplace + 1/(12 a) −
  1/(360 a³) + …: the Laplace value must miss the closed form by 1/(12 a) to 1e-6 (the next
  term, 1/(360 a³) = 8e-9 at a = 32), and ``second_order_term`` must be that 1/(12 a).
* The GRB 090510 model with λ and the spectral index (2-D, boost 5: 300 events, seed 31):
  against the 2-D quadrature (ground truth to 1e-8). The posterior is near Gaussian and
  Laplace's error is O(1/N): 0.043 nat, equal to its own series term c₂ (slow test: |L + c₂ − Q|
  ≤ 0.005 and ≤ |L − Q| / 5); the fast check allows 0.1 nat (2.3 c₂). At 60 events the same
  model is far from Gaussian (L − Q = −0.13, c₂ = 0.63: the series is no longer small), which
  is why 300 events are used. Deterministic (no Monte Carlo).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest
from scipy import special, stats

import bayeslag  # noqa: F401  (float64)
from bayeslag.evidence import LaplaceError, bayes_factor, log_evidence
from bayeslag.numpyro_models import build_model
from bayeslag.priors import Prior, parse_priors

from conftest import GRB, simulated_events


class _Site:
    def __init__(self, name, d):
        self.name, self.role, self.size, self._d = name, "parameter", None, d
        self.prior = Prior("normal", {"loc": 0.0, "scale": 1.0})

    def distribution(self):
        return self._d


class Toy:
    """A NumPyro model with the attributes the evidence code reads from a LagModel."""

    is_lambda_only = False
    sign_marginalised = False

    def __init__(self, sites, loglik):
        self.sites = tuple(sites)
        self._loglik = loglik

    def __call__(self, data):
        vals = {s.name: numpyro.sample(s.name, s.distribution()) for s in self.sites}
        numpyro.factor("log_likelihood", self._loglik(vals, data))


def test_exact_for_conjugate_gaussian():
    """θ ~ N(0.5, 2²), 20 draws y ~ N(θ, 1) (seed 1): ln Z = ln N(y; m 1, I + t² 11ᵀ)."""
    y = np.random.default_rng(1).normal(0.7, 1.0, 20)
    model = Toy([_Site("theta", dist.Normal(0.5, 2.0))],
                lambda v, d: jnp.sum(dist.Normal(v["theta"], 1.0).log_prob(d)))
    truth = float(stats.multivariate_normal(np.full(20, 0.5),
                                            np.eye(20) + 4.0 * np.ones((20, 20))).logpdf(y))
    r = log_evidence(model, jnp.asarray(y), "laplace")
    assert r.method == "laplace" and r.log_evidence_error is None
    assert "exact for a Gaussian posterior" in r.details["error_note"]
    assert abs(r.log_evidence - truth) < 1e-9
    assert abs(r.details["second_order_term"]) < 1e-9  # U is quadratic: no series terms
    assert r.details["mode"]["theta"] == pytest.approx((0.5 / 4 + y.sum()) / (0.25 + 20),
                                                       abs=1e-8)
    # a Bayes factor with a Laplace estimate has no stated error
    assert bayes_factor(r, r).error is None


def test_exact_for_correlated_gaussian_and_lognormal_jacobian():
    """(a) Correlated Gaussian likelihood (ρ = 0.8, sd 0.3, 0.5) with N(0, 2²) priors; (b) θ ~
    LogNormal(0.3, 0.5), ln-likelihood −(ln θ − 0.1)² / (2 · 0.2²) (unnormalised): in z = ln θ
    the integrand is N(z; 0.3, 0.5²) · exp(−(z − 0.1)²/0.08), Z = √(2π 0.04) N(0.1; 0.3, 0.29)."""
    cov_l = np.array([[0.09, 0.12], [0.12, 0.25]])
    mu = np.array([0.4, -0.6])

    def loglik(vals, _):
        th = jnp.stack([vals["a"], vals["b"]])
        return dist.MultivariateNormal(jnp.asarray(mu), jnp.asarray(cov_l)).log_prob(th)

    model = Toy([_Site("a", dist.Normal(0.0, 2.0)), _Site("b", dist.Normal(0.0, 2.0))], loglik)
    truth = float(stats.multivariate_normal(np.zeros(2), cov_l + 4.0 * np.eye(2)).logpdf(mu))
    r = log_evidence(model, jnp.zeros(1), "laplace")
    assert abs(r.log_evidence - truth) < 1e-9
    assert r.details["dim"] == 2 and r.details["converged"]

    ln_model = Toy([_Site("theta", dist.LogNormal(0.3, 0.5))],
                   lambda v, _: -(jnp.log(v["theta"]) - 0.1) ** 2 / (2 * 0.2 ** 2))
    truth = 0.5 * math.log(2 * math.pi * 0.04) + float(
        stats.norm(0.3, math.sqrt(0.29)).logpdf(0.1))
    r = log_evidence(ln_model, jnp.zeros(1), "laplace")
    assert abs(r.log_evidence - truth) < 1e-9


def test_gamma_poisson_matches_stirling_series():
    """θ ~ Gamma(2, 1), 10 Poisson counts (seed 2, mean 3): the posterior in z = ln θ is
    e^{a z − b e^z} with a = 2 + Σk, b = 1 + n; Laplace misses ln Z by 1/(12 a) − 1/(360 a³) +
    …, and its ``second_order_term`` is 1/(12 a)."""
    k = np.random.default_rng(2).poisson(3.0, 10)
    a, b = 2.0 + k.sum(), 1.0 + len(k)
    model = Toy([_Site("theta", dist.Gamma(2.0, 1.0))],
                lambda v, d: jnp.sum(dist.Poisson(v["theta"]).log_prob(d)))
    # Z = b0^a0 / Γ(a0) · Γ(a) / b^a / Π k!
    truth = (2.0 * math.log(1.0) - special.gammaln(2.0) + special.gammaln(a) - a * math.log(b)
             - float(np.sum(special.gammaln(k + 1.0))))
    r = log_evidence(model, jnp.asarray(k, dtype=jnp.float64), "laplace")
    assert truth - r.log_evidence == pytest.approx(1 / (12 * a), abs=1e-6)
    assert r.details["second_order_term"] == pytest.approx(1 / (12 * a), rel=1e-6)
    assert abs(r.details["log_evidence_second_order"] - truth) < 1e-6


def test_series_term_in_correlated_coordinates():
    """The cross terms of the series: log density g(u₁) + g(u₂), g(u) = α u − β eᵘ, with
    u = A (a, b), A = [[1, 0.5], [1, −1]] (priors cancelled): Z = (Γ(α) β^−α)² / |det A|, the
    Hessian is not diagonal in (a, b), and the series term is 2 / (12 α) (α = 20, β = 3)."""
    alpha, beta = 20.0, 3.0

    def loglik(vals, _):
        u1 = vals["a"] + 0.5 * vals["b"]
        u2 = vals["a"] - vals["b"]
        g = lambda u: alpha * u - beta * jnp.exp(u)  # noqa: E731
        return (g(u1) + g(u2) - dist.Normal(0.0, 1.0).log_prob(vals["a"])
                - dist.Normal(0.0, 1.0).log_prob(vals["b"]))

    model = Toy([_Site("a", dist.Normal(0.0, 1.0)), _Site("b", dist.Normal(0.0, 1.0))], loglik)
    truth = 2 * (special.gammaln(alpha) - alpha * math.log(beta)) - math.log(1.5)
    r = log_evidence(model, jnp.zeros(1), "laplace")
    assert r.details["second_order_term"] == pytest.approx(2 / (12 * alpha), rel=1e-6)
    # the next terms: 2 (−1/(360 α³)) = −4e-7
    assert abs(r.details["log_evidence_second_order"] - truth) < 1e-6
    assert truth - r.log_evidence == pytest.approx(2 / (12 * alpha), abs=1e-6)


def test_refuses_without_positive_definite_mode():
    """(a) Only a − b enters (the priors cancelled): the Hessian is singular everywhere and
    there is no isolated mode; (b) the log density grows without bound in b: no mode at all.
    Both raise LaplaceError; a bad option raises ValueError naming it."""
    def flat(vals, _):
        return (-0.5 * (vals["a"] - vals["b"]) ** 2
                - dist.Normal(0.0, 1.0).log_prob(vals["b"])
                - dist.Normal(0.0, 1.0).log_prob(vals["a"]))

    def unbounded(vals, _):
        return 3.0 * vals["b"] - dist.Normal(0.0, 1.0).log_prob(vals["b"])

    sites = [_Site("a", dist.Normal(0.0, 1.0)), _Site("b", dist.Normal(0.0, 1.0))]
    for loglik in (flat, unbounded):
        with pytest.raises(LaplaceError, match="positive definite"):
            log_evidence(Toy(sites, loglik), jnp.zeros(1), "laplace", laplace_max_iter=50)
    with pytest.raises(ValueError, match="laplace max_iter"):
        log_evidence(Toy(sites, flat), jnp.zeros(1), "laplace", laplace_max_iter=0)


@pytest.fixture(scope="module")
def grb2d():
    """GRB 090510 at boost 5 (300 events, JP λ = 6 s/TeV injected, seed 31), λ ~ N(0, 40²)
    and the spectral index ~ N(1.6, 0.2²), with its 2-D quadrature ln Z."""
    pri = parse_priors({"lambda": {"dist": "normal", "loc": 0.0, "scale": 40.0},
                        "nuisance": {GRB: {"spectrum.index": {"dist": "normal", "loc": 1.6,
                                                              "scale": 0.2}}}})
    model = build_model("JP", [GRB], pri)
    data = model.data([simulated_events(GRB, 31, 6.0, boost=5.0)])
    q = log_evidence(model, data, "quadrature")
    assert q.details["converged"]
    return model, data, q.log_evidence


@pytest.mark.slow  # ~15 s (a 300-event fixture, the quadrature and the Laplace compilations);
#                   the Gaussian and Gamma–Poisson cases above test the estimator in the default run
def test_grb_two_dimensional_near_gaussian_against_quadrature(grb2d):
    """Laplace within 0.1 nat of the 2-D quadrature (module docstring: O(1/N) error, measured
    0.043 = its series term by the slow test below); the mode is interior and converged."""
    model, data, q = grb2d
    r = log_evidence(model, data, "laplace", laplace_series=False)
    assert r.details["converged"] and r.details["newton_decrement"] <= 1e-10
    assert "second_order_term" not in r.details
    assert abs(r.log_evidence - q) <= 0.1, r.log_evidence - q


# slow: the series term needs third and fourth derivatives of the lag likelihood, whose
# compilation takes ~35 s on two cores
@pytest.mark.slow
def test_grb_two_dimensional_series_term_explains_the_difference(grb2d):
    """The Laplace error on the 2-D GRB model is its leading series term: |L + c₂ − Q| ≤ 0.005
    nat and ≤ |L − Q| / 5 (the next terms are O(1/N²), N = 300 events)."""
    model, data, q = grb2d
    r = log_evidence(model, data, "laplace")
    dev = r.log_evidence - q
    dev2 = r.details["log_evidence_second_order"] - q
    assert abs(dev2) <= 0.005 and abs(dev2) <= abs(dev) / 5, (dev, dev2)
