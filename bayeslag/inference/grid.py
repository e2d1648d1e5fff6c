"""The exact one-dimensional posterior of a λ-only model on a dense grid (checks NUTS)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import LagModel, ModelData

__all__ = ["GridPosterior", "grid_posterior", "grid_posterior_values"]


@dataclass(frozen=True)
class GridPosterior:
    """A one-dimensional posterior of λ on a dense grid (exact up to the grid spacing).

    Attributes
    ----------
    lam : ndarray (G,)
        Sorted λ nodes [s TeV^-I].
    weight : ndarray (G,)
        Posterior probability mass of each node (sums to 1; trapezoid weights × density).
    log_evidence : float
        log ∫ L(λ) p(λ) dλ (the one-dimensional quadrature of TOOLING.md).
    """

    lam: np.ndarray
    weight: np.ndarray
    log_evidence: float

    def cdf(self, x: Any) -> np.ndarray:
        """P(λ ≤ x | D), linear between nodes."""
        c = np.cumsum(self.weight)
        mid = c - 0.5 * self.weight
        return np.interp(x, self.lam, mid, left=0.0, right=1.0)

    def quantile(self, q: Any) -> np.ndarray:
        """Inverse of :meth:`cdf`."""
        c = np.cumsum(self.weight)
        mid = c - 0.5 * self.weight
        return np.interp(q, mid, self.lam)

    def mean(self) -> float:
        """Posterior mean of λ [s TeV^-I]: Σ weight × λ over the nodes."""
        return float(np.sum(self.weight * self.lam))

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """Exact draws from the linear-CDF grid posterior (inverse CDF)."""
        return self.quantile(rng.uniform(size=size))


def _nan_to_minus_inf(x: np.ndarray) -> np.ndarray:
    """Log densities with NaN read as -inf.

    A λ that moves every photon out of the window can give inf - inf inside the likelihood;
    its density is zero.
    """
    x = np.asarray(x, dtype=np.float64)
    return np.where(np.isnan(x), -np.inf, x)


def _kept(logp: np.ndarray, tail: float) -> np.ndarray:
    """Indices where ``logp`` exceeds ``tail`` × its maximum (ValueError: none finite)."""
    if not np.any(np.isfinite(logp)):
        raise ValueError("the posterior of λ is zero on every point of the prior's range: the "
                         "data exclude the whole prior; check the λ prior (--lambda-prior, "
                         "--prior)")
    return np.flatnonzero(logp - np.max(logp) > math.log(tail))


def grid_posterior(model: LagModel, data: ModelData | Sequence[EventData], *,
                   num: int = 4001, coarse: int = 801, tail: float = 1e-13) -> GridPosterior:
    """Exact posterior of λ on a dense grid, for a model whose only free parameter is λ.

    Two passes: a coarse grid over the prior's support (±12 σ for a normal prior) locates
    the region where the posterior exceeds ``tail`` × its maximum; ``num`` nodes then cover it.
    For the ``loguniform_scale`` prior the grid is uniform in log10 Λ for each sign, where the
    prior is uniform; node masses include the Jacobian, so the result is a distribution in λ.
    """
    require_x64()
    if not isinstance(data, ModelData):
        data = model.data(list(data))
    if not model.is_lambda_only:
        raise ValueError("grid_posterior needs a model whose only free parameter is λ")
    prior = model.lambda_prior

    def ll_fn(lam):
        return model.lambda_log_likelihood(lam, data)

    if model.sign_marginalised:
        lo = math.log10(prior.params["Lambda_min_GeV"])
        hi = math.log10(prior.params["Lambda_max_GeV"])

        def branch_logp(u):
            lam_abs = np.asarray(model.lam_abs_from_log10_scale(jnp.asarray(u)))
            lp_pos = np.asarray(ll_fn(jnp.asarray(lam_abs)))
            lp_neg = np.asarray(ll_fn(jnp.asarray(-lam_abs)))
            return lam_abs, lp_pos, lp_neg

        u = np.linspace(lo, hi, coarse)
        _, a, b = branch_logp(u)
        m = _nan_to_minus_inf(np.maximum(a, b))
        keep = _kept(m, tail)
        u_lo = u[max(keep[0] - 1, 0)]
        u_hi = u[min(keep[-1] + 1, u.size - 1)]
        u = np.linspace(u_lo, u_hi, num)
        lam_abs, a, b = branch_logp(u)
        a, b = _nan_to_minus_inf(a), _nan_to_minus_inf(b)
        du = np.full(num, (u_hi - u_lo) / (num - 1))
        du[0] *= 0.5
        du[-1] *= 0.5
        log_w_prior = np.log(du) - math.log(hi - lo) - math.log(2.0)  # ½ per sign
        logs = np.concatenate([a + log_w_prior, b + log_w_prior])
        lam = np.concatenate([lam_abs, -lam_abs])
    else:
        lam, logs = _linear_grid(ll_fn, prior, model.order, model.cosmo.H0, num, coarse, tail)
    return _normalised(lam, logs)


def _normalised(lam: np.ndarray, logs: np.ndarray) -> GridPosterior:
    order_idx = np.argsort(lam, kind="stable")
    lam, logs = lam[order_idx], logs[order_idx]
    top = float(np.max(logs))
    if not math.isfinite(top):
        raise ValueError("the likelihood is zero (−2 ln L = +inf) wherever the λ prior is "
                         "positive: the prior and the data exclude each other")
    w = np.exp(logs - top)
    total = float(np.sum(w))
    return GridPosterior(lam=lam, weight=w / total, log_evidence=top + math.log(total))


def _linear_grid(ll_fn: Any, prior: Any, order: int, H0: float, num: int, coarse: int,
                 tail: float) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and log(likelihood × prior × trapezoid weight) of a prior with a λ density."""
    if prior.kind == "normal":
        loc, scale = float(prior.params["loc"]), float(prior.params["scale"])
        lo, hi = loc - 12 * scale, loc + 12 * scale
    else:
        lo, hi = prior.support()
        if not (math.isfinite(lo) and math.isfinite(hi)):
            q = prior.scipy().ppf([1e-12, 1 - 1e-12])
            lo, hi = max(lo, float(q[0])), min(hi, float(q[1]))
    g = np.linspace(lo, hi, coarse)
    lp = _nan_to_minus_inf(np.asarray(ll_fn(jnp.asarray(g)))
                           + prior.log_pdf_lambda(g, order, H0))
    keep = _kept(lp, tail)
    g_lo, g_hi = g[max(keep[0] - 1, 0)], g[min(keep[-1] + 1, g.size - 1)]
    lam = np.linspace(g_lo, g_hi, num)
    lp = _nan_to_minus_inf(np.asarray(ll_fn(jnp.asarray(lam)))
                           + prior.log_pdf_lambda(lam, order, H0))
    dl = np.full(num, (g_hi - g_lo) / (num - 1))
    dl[0] *= 0.5
    dl[-1] *= 0.5
    return lam, lp + np.log(dl)


def grid_posterior_values(lam: Any, neg2_log_likelihood: Any, prior: Any, order: int,
                          H0: float) -> GridPosterior:
    """The posterior of λ from −2 ln L already evaluated on a grid (any likelihood).

    Trapezoid weights on the (possibly non-uniform) nodes inside the prior's support, times
    the prior density: one scan of an expensive likelihood (the IRF likelihood of DL3 data,
    :func:`bayeslag.frequentist.lambda_neg2_log_likelihood`) serves several priors. The grid
    must resolve the posterior (nodes much closer than its width where the mass is) and reach
    the edges of a bounded prior; nothing is interpolated.

    Parameters
    ----------
    lam : array (G,) [s TeV^-I]
        Nodes (any order; sorted here).
    neg2_log_likelihood : array (G,)
        −2 ln L at the nodes (+inf or NaN where the data exclude λ).
    prior : Prior
        A λ prior with a density in λ (not ``loguniform_scale``).
    order : int
    H0 : float [km/s/Mpc]

    Returns
    -------
    GridPosterior
        Its ``log_evidence`` is log ∫ L p(λ) dλ by the trapezoid rule.
    """
    if prior.kind == "loguniform_scale":
        raise ValueError("grid_posterior_values needs a prior with a density in λ; "
                         "loguniform_scale is a prior on Λ (use grid_posterior)")
    lam = np.asarray(lam, dtype=np.float64)
    val = np.asarray(neg2_log_likelihood, dtype=np.float64)
    if lam.shape != val.shape or lam.ndim != 1:
        raise ValueError(f"lam and neg2_log_likelihood must be 1-D of one length, got "
                         f"{lam.shape} and {val.shape}")
    idx = np.argsort(lam, kind="stable")
    lam, val = lam[idx], val[idx]
    lo, hi = prior.support()
    inside = (lam >= lo) & (lam <= hi)
    lam, val = lam[inside], val[inside]
    if lam.size < 3:
        raise ValueError(f"fewer than 3 grid nodes inside the prior's support [{lo}, {hi}]")
    dl = np.empty_like(lam)
    dl[1:-1] = 0.5 * (lam[2:] - lam[:-2])
    dl[0] = 0.5 * (lam[1] - lam[0])
    dl[-1] = 0.5 * (lam[-1] - lam[-2])
    logs = (_nan_to_minus_inf(-0.5 * val) + prior.log_pdf_lambda(lam, order, H0)
            + np.log(dl))
    return _normalised(lam, _nan_to_minus_inf(logs))
