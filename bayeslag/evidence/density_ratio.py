"""The Savage–Dickey density ratio: ln B_01 of the no-lag model (λ = 0) against a λ-only model.

It is the posterior density at λ = 0 (a kernel density estimate of NUTS draws, or exact by
quadrature) over the prior density there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag.evidence.bayes_factors import BayesFactor
from bayeslag.evidence.bridge import ess, posterior_draws
from bayeslag.evidence.densities import as_data
from bayeslag.evidence.estimate import log_evidence
from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import LagModel, ModelData

__all__ = ["savage_dickey"]


def savage_dickey(model: LagModel, data: ModelData | Sequence[EventData], posterior: Any = None,
                  *, method: str = "kde", rng_key: Any = 0, num_warmup: int = 1000,
                  num_samples: int = 1000, num_chains: int = 4) -> BayesFactor:
    """Savage–Dickey density ratio: ln B_01 of the no-lag model (λ = 0) against the model.

    ln B_01 = ln p(λ = 0 | D) − ln p(λ = 0) for a λ-only model whose prior density at 0 is
    finite and positive (uniform containing 0, normal, truncated normal): the nested no-lag
    model has the same (fixed) other parameters.

    Parameters
    ----------
    method : {"kde", "quadrature"}
        ``"kde"``: posterior density at 0 from a Gaussian kernel density estimate of the NUTS
        draws of λ (``posterior``, sampled if None), bandwidth by Silverman's rule with the ESS
        as sample size, reflected at a hard prior edge at 0; the error is the KDE's
        standard deviation √(R(K) p̂ / (n_eff h)) / p̂ (variance only: the bias h² p''/2 is
        not included). ``"quadrature"``: p(0 | D) = L(0) p(0) / Z with Z from
        :func:`log_evidence` (exact in 1-D; then ln B_01 = ln L(0) − ln Z identically, the
        quadrature Bayes factor against :func:`no_lag_log_evidence`).

    Raises
    ------
    ValueError
        For the ``loguniform_scale`` prior (its density vanishes on a gap around λ = 0: the
        no-lag model is not nested in it with a finite density) or a prior with zero density
        at 0, and for models with other free parameters.
    """
    require_x64()
    data = as_data(model, data)
    prior = model.lambda_prior
    if model.sign_marginalised:
        raise ValueError("Savage-Dickey needs a λ prior with finite, positive density at λ = 0; "
                         "the loguniform_scale prior is zero on |λ| < λ(Λ_max) (the no-lag "
                         "model is its limit Λ_max → ∞, not a point of it): compare the "
                         "evidences with log_evidence and no_lag_log_evidence instead")
    if not model.is_lambda_only:
        raise ValueError("Savage-Dickey here needs a model whose only free parameter is λ")
    log_p0 = float(prior.log_pdf_lambda(np.zeros(1), model.order, model.cosmo.H0)[0])
    if not np.isfinite(log_p0):
        raise ValueError(f"the λ prior {prior.describe()} has zero density at λ = 0")
    if method == "quadrature":
        q = log_evidence(model, data, "quadrature")
        ll0 = float(np.asarray(model.lambda_log_likelihood(np.zeros(1), data))[0])
        return BayesFactor(ll0 - q.log_evidence, q.log_evidence_error, "no lag",
                           model.card.name, "savage_dickey_quadrature",
                           {"log_posterior_density_at_0": ll0 + log_p0 - q.log_evidence,
                            "log_prior_density_at_0": log_p0})
    if method != "kde":
        raise ValueError(f"method must be 'kde' or 'quadrature', got {method!r}")
    tree, _ = posterior_draws(model, data, posterior, rng_key, num_warmup, num_samples,
                              num_chains)
    lam = np.asarray(tree["posterior"]["lam"].values, dtype=np.float64)
    n_eff = min(ess(lam.reshape(lam.shape[0], -1)), float(lam.size))
    flat = lam.reshape(-1)
    sd = float(np.std(flat, ddof=1))
    iqr = float(np.subtract(*np.percentile(flat, [75, 25])))
    spread = min(sd, iqr / 1.349) if iqr > 0 else sd
    h = 0.9 * spread * n_eff ** -0.2
    lo, hi = prior.support()
    dens0 = float(np.mean(np.exp(-0.5 * (flat / h) ** 2))) / (h * math.sqrt(2 * math.pi))
    reflected = lo == 0.0 or hi == 0.0
    if reflected:  # reflection at a hard edge at 0: the mirrored kernel doubles the density
        dens0 *= 2.0
    if dens0 <= 0:
        raise ValueError("no posterior draws near λ = 0 (the KDE density is 0): use "
                         "method='quadrature'")
    rk = 1.0 / (2.0 * math.sqrt(math.pi))
    rel = math.sqrt(rk / (n_eff * h * dens0)) if not reflected else math.sqrt(
        2 * rk / (n_eff * h * dens0))
    return BayesFactor(math.log(dens0) - log_p0, rel, "no lag", model.card.name,
                       "savage_dickey_kde",
                       {"log_posterior_density_at_0": math.log(dens0),
                        "log_prior_density_at_0": log_p0, "bandwidth": h, "ess": n_eff,
                        "reflected_at_edge": reflected,
                        "error_note": "KDE variance only; its bias (h^2 p''(0)/2) is not "
                                      "included"})
