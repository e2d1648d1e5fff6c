"""Bridge sampling of ln Z from NUTS draws (``method="bridge"``; see :mod:`bayeslag.evidence`).

Meng & Wong 1996, with the iterative scheme of Gronau et al. 2017: the NUTS draws are mapped to
numpyro's unconstrained space, with a multivariate normal proposal and the relative mean-square
error of Frühwirth-Schnatter (2004). Also the posterior draws and the bulk ESS it shares.
"""

from __future__ import annotations

import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.jaxtools import seed_int
from bayeslag.evidence.densities import model_densities
from bayeslag.evidence.results import EvidenceResult
from bayeslag.numpyro_models import LagModel, ModelData

__all__ = ["bridge_evidence", "ess", "posterior_draws"]


def posterior_draws(model: LagModel, data: ModelData, posterior: Any, rng_key: Any,
                    num_warmup: int, num_samples: int, num_chains: int
                    ) -> tuple[Any, float]:
    """The NUTS draws to use and the seconds it took to draw them.

    (posterior, 0.0) when NUTS draws are given, else (NUTS draws of the model and data by
    :func:`bayeslag.inference.sample`, the seconds it took).
    """
    if posterior is not None:
        return posterior, 0.0
    from bayeslag.inference import sample

    t0 = time.perf_counter()
    tree = sample(model, data, rng_key=rng_key, num_warmup=num_warmup, num_samples=num_samples,
                  num_chains=num_chains, progress=False, pointwise="source")
    return tree, time.perf_counter() - t0


def _logmeanexp(x: np.ndarray) -> float:
    top = float(np.max(x))
    return top + math.log(float(np.mean(np.exp(x - top))))


def ess(values: np.ndarray) -> float:
    """Bulk ESS (arviz-stats) of a (chains, draws) array."""
    import arviz_stats as azs

    if np.ptp(values) == 0:
        return float(values.size)
    return float(np.asarray(azs.ess(np.asarray(values), chain_axis=0, draw_axis=1)))


def bridge_evidence(model: LagModel, data: ModelData, *, rng_key: Any, posterior: Any,
                    num_warmup: int, num_samples: int, num_chains: int,
                    num_proposal: int | None, max_iter: int, tol: float) -> EvidenceResult:
    """Log evidence by bridge sampling (``log_evidence(..., method="bridge")``)."""
    t_total = time.perf_counter()
    dens = model_densities(model)
    tree, t_nuts = posterior_draws(model, data, posterior, rng_key, num_warmup, num_samples,
                                   num_chains)
    t0 = time.perf_counter()
    post = tree["posterior"]
    draws = {s.name: np.asarray(post[s.name].values) for s in model.sites}
    x = dens.flatten_draws(draws, lead=2)  # (chains, draws, dim)
    n_chain, n_draw, dim = x.shape
    if n_draw < 20:
        raise ValueError(f"bridge sampling needs ≥ 20 draws per chain, got {n_draw}")
    z = dens.unconstrain(x.reshape(-1, dim)).reshape(n_chain, n_draw, dim)
    half = n_draw // 2
    z_fit = z[:, :half].reshape(-1, dim)
    z_it = z[:, half:]
    n1_chain, n1_draw = z_it.shape[:2]
    z_it = z_it.reshape(-1, dim)
    n1 = len(z_it)
    numpyro_potential = dens.batched("potential")

    def potential(pts: np.ndarray) -> np.ndarray:
        if not model.is_lambda_only:
            return np.asarray(numpyro_potential(jnp.asarray(pts), data))
        # λ-only fast path (model.lambda_log_likelihood), checked below against numpyro
        xs, logj = jax.vmap(dens.constrain)(jnp.asarray(pts))
        return -(dens.lambda_only_log_joint(np.asarray(xs), data) + np.asarray(logj))

    # log posterior (unnormalised) at the iteration draws: the sampler's lp = −potential,
    # checked at one draw against numpyro's potential_energy here
    reference = -float(np.asarray(numpyro_potential(jnp.asarray(z_it[:1]), data))[0])
    fast = -float(potential(z_it[:1])[0])
    if abs(fast - reference) > 1e-8 * max(1.0, abs(reference)):
        raise RuntimeError(f"log posterior mismatch: {fast!r} against numpyro's potential "
                           f"{reference!r}")
    q11 = None
    if "sample_stats" in tree.children and "lp" in tree["sample_stats"].data_vars:
        lp = np.asarray(tree["sample_stats"]["lp"].values)[:, half:].reshape(-1)
        if lp.shape[0] == n1 and abs(reference - lp[0]) <= 1e-8 * max(1.0, abs(reference)):
            q11 = lp
    n_eval = 0
    if q11 is None:
        q11 = -potential(z_it)
        n_eval += n1
    # proposal: multivariate normal fitted to the first halves
    mean = z_fit.mean(axis=0)
    cov = np.atleast_2d(np.cov(z_fit, rowvar=False))
    chol = np.linalg.cholesky(cov + 1e-300 * np.eye(dim))
    n2 = int(num_proposal) if num_proposal is not None else n1
    rng = np.random.default_rng(seed_int(rng_key))
    z_prop = mean + rng.standard_normal((n2, dim)) @ chol.T
    log_det = float(np.sum(np.log(np.diag(chol))))

    def log_g(pts: np.ndarray) -> np.ndarray:
        u = np.linalg.solve(chol, (pts - mean).T).T
        return -0.5 * np.sum(u * u, axis=1) - log_det - 0.5 * dim * math.log(2 * math.pi)

    q21 = -potential(z_prop)
    n_eval += n2
    q12 = log_g(z_it)
    q22 = log_g(z_prop)
    q21 = np.where(np.isnan(q21), -np.inf, q21)
    # effective N1 (bridgesampling's use_neff): median ESS of the iteration draws
    ess_params = [ess(z_it[:, k].reshape(n1_chain, n1_draw)) for k in range(dim)]
    n1_eff = float(min(np.median(ess_params), n1))
    s1 = n1_eff / (n1_eff + n2)
    s2 = n2 / (n1_eff + n2)
    l1 = q11 - q12  # log ratio at posterior draws
    l2 = q21 - q22  # log ratio at proposal draws
    lstar = float(np.median(l1))
    log_r = 0.0  # log (Z · e^-lstar)
    iterations = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007
        # r_new = mean_g[ l2 / (s1 l2 + s2 r) ] / mean_post[ 1 / (s1 l1 + s2 r) ]
        num = (l2 - lstar) - np.logaddexp(math.log(s1) + l2 - lstar, math.log(s2) + log_r)
        den = -np.logaddexp(math.log(s1) + l1 - lstar, math.log(s2) + log_r)
        new = _logmeanexp(num) - _logmeanexp(den)
        done = abs(new - log_r) < tol
        log_r = new
        if done:
            break
    log_z = log_r + lstar
    # relative mean-square error (Frühwirth-Schnatter 2004; Gronau et al. 2017 eq. 15-17)
    p_g = q21 - log_z  # normalised posterior at proposal draws
    p_p = q11 - log_z
    f1 = np.exp(p_g - np.logaddexp(math.log(s1) + p_g, math.log(s2) + q22))
    f2 = np.exp(q12 - np.logaddexp(math.log(s1) + p_p, math.log(s2) + q12))
    ess_f2 = min(ess(f2.reshape(n1_chain, n1_draw)), float(n1))
    term1 = float(np.var(f1, ddof=1) / np.mean(f1) ** 2 / n2)
    term2 = float(np.var(f2, ddof=1) / np.mean(f2) ** 2 / ess_f2)
    re2 = term1 + term2
    return EvidenceResult("bridge", float(log_z), float(math.sqrt(re2)), {
        "re2": re2, "re2_proposal_term": term1, "re2_posterior_term": term2,
        "iterations": iterations, "converged": iterations < max_iter, "tol": tol,
        "n_fit": len(z_fit), "n_iteration_draws": n1, "n_proposal": n2,
        "ess_iteration_draws": n1_eff, "ess_f2": ess_f2,
        "n_potential_evaluations": n_eval, "nuts_time_s": t_nuts,
        "time_s": time.perf_counter() - t0,
        "total_time_s": time.perf_counter() - t_total,
        "error_note": "sqrt(RE^2); TOOLING.md measured it 1.1-1.4x too small",
    })

