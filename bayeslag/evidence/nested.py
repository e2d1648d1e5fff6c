"""Nested sampling of ln Z with blackjax's nested slice sampler on the unconstrained space.

Prior draws are the initial live points; ln Z and its error come from simulated shrinkage
sequences (``method="nested"``, see :mod:`bayeslag.evidence`); the jitted step function is
cached per model, data shapes and settings.
"""

from __future__ import annotations

import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.jaxtools import as_key
from bayeslag.evidence.densities import Densities, model_densities
from bayeslag.evidence.results import EvidenceResult
from bayeslag.numpyro_models import LagModel, ModelData

__all__ = ["nested_evidence"]


class _NestedRunner:
    """The jitted blackjax NSS pieces of one model and settings (data are arguments)."""

    def __init__(self, dens: Densities, num_live: int, num_delete: int,
                 num_inner_steps: int, steps_per_call: int) -> None:
        import blackjax

        self.dens = dens
        self.num_live = num_live

        def build(data):
            def logprior(z):
                x, logj = dens.constrain(z)
                return dens.prior_log_prob(x) + logj

            def loglik(z):
                x, _ = dens.constrain(z)
                return dens.log_likelihood(x, data)

            return blackjax.nss(logprior_fn=logprior, loglikelihood_fn=loglik,
                                num_inner_steps=num_inner_steps, num_delete=num_delete)

        def init(key, data):
            algo = build(data)
            keys = jax.random.split(key, len(dens.sites))
            cols = []
            for k, s in zip(keys, dens.sites, strict=True):
                x = dens.dists[s.name].sample(k, (num_live,))
                zs = dens.transforms[s.name].inv(x)
                cols.append(jnp.reshape(zs, (num_live, -1)))
            z0 = jnp.concatenate(cols, axis=-1)
            return algo.init(z0)

        def steps(state, key, data):
            algo = build(data)

            def one(s, k):
                s, info = algo.step(k, s)
                return s, info.particles

            state, dead = jax.lax.scan(one, state, jax.random.split(key, steps_per_call))
            return state, dead

        self.init = jax.jit(init)
        self.steps = jax.jit(steps)


_NESTED: dict[Any, tuple[LagModel, _NestedRunner]] = {}


def nested_evidence(model: LagModel, data: ModelData, *, rng_key: Any, num_live: int,
                    num_delete: int | None, num_inner_steps: int | None, termination: float,
                    max_dead: int | None, num_shrinkage: int) -> EvidenceResult:
    """Log evidence by nested slice sampling (``log_evidence(..., method="nested")``)."""
    from blackjax.ns.base import NSInfo
    from blackjax.ns.utils import log_weights
    from scipy.special import logsumexp

    t0 = time.perf_counter()
    dens = model_densities(model)
    d = dens.dim
    if num_live < 500:
        import warnings

        warnings.warn(f"num_live = {num_live} < 500: nested-sampling errors of ln Z grow as "
                      "sqrt(H / num_live)", stacklevel=3)
    num_delete = int(num_delete or max(1, num_live // 20))
    num_inner_steps = int(num_inner_steps or max(5, 3 * d))
    steps_per_call = max(1, num_live // num_delete // 2)
    key = (id(model), num_live, num_delete, num_inner_steps, steps_per_call)
    entry = _NESTED.get(key)
    if entry is None or entry[0] is not model:
        entry = (model, _NestedRunner(dens, num_live, num_delete, num_inner_steps,
                                      steps_per_call))
        _NESTED[key] = entry
    runner = entry[1]
    k_init, k_run, k_w = jax.random.split(as_key(rng_key), 3)
    state = runner.init(k_init, data)
    if not np.all(np.isfinite(np.asarray(state.particles.loglikelihood))):
        bad = int(np.sum(~np.isfinite(np.asarray(state.particles.loglikelihood))))
        if bad == num_live:
            raise RuntimeError("every initial live point has a non-finite log-likelihood")
    dead = []
    n_dead = 0
    max_dead = int(max_dead or 200 * num_live)
    call = 0
    log_frac = math.log(termination)
    while True:
        state, particles = runner.steps(state, jax.random.fold_in(k_run, call), data)
        call += 1
        dead.append(particles)
        n_dead += steps_per_call * num_delete
        logz = float(state.integrator.logZ)
        logz_live = float(state.integrator.logZ_live)
        if logz_live - logz < log_frac or n_dead >= max_dead:
            break
    flat = jax.tree.map(lambda *xs: jnp.concatenate(
        [x.reshape((-1, *x.shape[2:])) for x in xs], axis=0), *dead)
    allp = jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=0), flat, state.particles)
    info = NSInfo(allp, None)
    logw = np.asarray(log_weights(k_w, info, shape=num_shrinkage))  # (n, num_shrinkage)
    top = np.max(logw, axis=0)
    logz_draws = top + np.log(np.sum(np.exp(logw - top), axis=0))
    logz_mean = float(np.mean(logz_draws))
    logz_sd = float(np.std(logz_draws, ddof=1))
    # information H = ∫ p(θ|D) ln(L/Z) dθ from the mean weights, and the classical error
    # (log-mean-exp over the shrinkage draws, in logs: a dead point whose weight underflows in
    # every draw gets −inf, not a log(0) warning)
    lw_mean = logsumexp(logw, axis=1) - math.log(logw.shape[1])
    w = np.exp(lw_mean - np.max(lw_mean))
    w = w / w.sum()
    ll = np.asarray(allp.loglikelihood)
    info_h = float(np.sum(w * (ll - logz_mean)))
    return EvidenceResult("nested", logz_mean, logz_sd, {
        "num_live": num_live, "num_delete": num_delete, "num_inner_steps": num_inner_steps,
        "termination_live_fraction": termination,
        "terminated": bool(logz_live - logz < log_frac),
        "final_live_fraction": math.exp(logz_live - logz),
        "n_dead": int(n_dead), "iterations": int(call * steps_per_call),
        "information_H": info_h,
        "error_sqrt_H_over_n": math.sqrt(max(info_h, 0.0) / num_live),
        "num_shrinkage_draws": num_shrinkage,
        "time_s": time.perf_counter() - t0,
    })

