"""λ-only likelihood functions shared by every card (κ_* an argument, one compilation).

:func:`lambda_grid_function` (Σ_S log L_S(λ κ_S) on a λ grid) and :func:`lambda_fgh_function`
(value, first and second derivative in the sampled coordinate) are compiled once per source
set, order, cosmology and fixed nuisance values, and kept here: the cards of a comparison and
the evidence estimators share them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

__all__ = ["lambda_fgh_function", "lambda_grid_function"]


# One compiled function per source set, order, cosmology and fixed nuisance values (and shapes).
_LAMBDA_FUNCTIONS: dict[Any, Callable] = {}


def lambda_grid_function(model: Any) -> Callable:
    """Jitted (λ array, κ_* per source, data) ↦ Σ_S log L_S(λ κ_S) of a λ-only model.

    The same sum as :meth:`LagModel.lambda_log_likelihood` but with κ_* an argument: one
    compilation per source set, order and fixed nuisance values (and shapes), shared by every
    card.
    """
    key = (model.sources, model.order, model.cosmo,
           json.dumps(model.describe()["fixed_nuisance"], sort_keys=True))
    fn = _LAMBDA_FUNCTIONS.get(key)
    if fn is None:
        models = model.source_models({})

        def grid(lam, kappas, data):
            return jax.lax.map(lambda x: model.log_likelihood(x, kappas, models, data), lam,
                               batch_size=min(16, lam.shape[0]))

        fn = jax.jit(grid)
        _LAMBDA_FUNCTIONS[key] = fn
    return fn


def lambda_fgh_function(model: Any) -> Callable:
    """Jitted (x, κ_*, data) ↦ (ℓ, ℓ', ℓ'') of the log-likelihood of a λ-only model.

    The derivatives are in its sampled coordinate (λ, or log10 Λ with the two signs summed);
    the function is shared by the cards as in :func:`lambda_grid_function`.
    """
    key = ("fgh", model.sources, model.order, model.cosmo, model.sign_marginalised,
           json.dumps(model.describe()["fixed_nuisance"], sort_keys=True))
    fn = _LAMBDA_FUNCTIONS.get(key)
    if fn is None:
        models = model.source_models({})
        sign = model.sign_marginalised

        def ll(x, kappas, data):
            if sign:
                lam_abs = model.lam_abs_from_log10_scale(x)
                a = model.log_likelihood(lam_abs, kappas, models, data)
                b = model.log_likelihood(-lam_abs, kappas, models, data)
                return jnp.logaddexp(a, b) - math.log(2.0)
            return model.log_likelihood(x, kappas, models, data)

        def fgh(x, kappas, data):
            f = lambda y: ll(y, kappas, data)  # noqa: E731
            return f(x), jax.grad(f)(x), jax.grad(jax.grad(f))(x)

        fn = jax.jit(fgh)
        _LAMBDA_FUNCTIONS[key] = fn
    return fn


