"""The log densities of a model in numpyro's unconstrained space.

:class:`Densities` maps flat vectors to the model's sites and back, and gives the jitted log
joint, potential energy, prior and likelihood (with a fast path for λ-only models);
:func:`model_densities` caches one per model, :func:`as_data` turns event data into the model's
data.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import (
    LagModel,
    ModelData,
    lambda_fgh_function,
    lambda_grid_function,
)

__all__ = ["Densities", "as_data", "model_densities"]


def as_data(model: LagModel, data: ModelData | Sequence[EventData] | EventData) -> ModelData:
    """The model's data (:meth:`LagModel.data`) of event data (one per source).

    Model data pass through unchanged.
    """
    if isinstance(data, ModelData) or not isinstance(model, LagModel):
        return data  # (duck-typed models, e.g. the toy models of the tests, take any pytree)
    if isinstance(data, EventData):
        data = [data]
    return model.data(list(data))


def _split_log_density(model: LagModel, values: Mapping[str, Any], data: ModelData
                       ) -> tuple[jax.Array, jax.Array]:
    """(log prior, log likelihood) of constrained site values.

    The sum of the latent sites' ``log_prob`` and the sum of the observed (factor) sites of one
    trace of the model.
    """
    from numpyro.handlers import substitute, trace

    tr = trace(substitute(model, data=dict(values))).get_trace(data)
    log_prior = jnp.asarray(0.0)
    log_lik = jnp.asarray(0.0)
    for site in tr.values():
        if site["type"] != "sample":
            continue
        lp = jnp.sum(site["fn"].log_prob(site["value"]))
        if site.get("scale") is not None:
            lp = lp * site["scale"]
        if site["is_observed"]:
            log_lik = log_lik + lp
        else:
            log_prior = log_prior + lp
    return log_prior, log_lik


class Densities:
    """Jitted log densities of one model (cached per model; data are arguments)."""

    def __init__(self, model: LagModel) -> None:
        from numpyro.distributions import biject_to

        self.model = model
        self.sites = model.sites
        self.dists = {s.name: s.distribution() for s in model.sites}
        self.transforms = {k: biject_to(d.support) for k, d in self.dists.items()}
        self.shapes = {k: tuple(d.shape()) for k, d in self.dists.items()}
        self.sizes = {k: int(np.prod(v)) if v else 1 for k, v in self.shapes.items()}
        self.dim = int(sum(self.sizes.values()))
        self._cache: dict[Any, Callable] = {}

    # flat vector <-> dict of sites
    def unflatten(self, x: jax.Array) -> dict[str, jax.Array]:
        """The site values of one flat vector (constrained or unconstrained).

        Parameters
        ----------
        x : jax.Array
            Flat vector of shape ``(dim,)``: the sites' values concatenated in :attr:`sites`
            order.

        Returns
        -------
        dict of str to jax.Array
            Site name → its slice of ``x``, reshaped to the site's shape.
        """
        out, i = {}, 0
        for s in self.sites:
            n = self.sizes[s.name]
            out[s.name] = x[i:i + n].reshape(self.shapes[s.name])
            i += n
        return out

    def flatten_draws(self, draws: Mapping[str, np.ndarray], lead: int) -> np.ndarray:
        """(lead..., dim) array from site → (lead..., *shape) draws."""
        cols = []
        for s in self.sites:
            v = np.asarray(draws[s.name], dtype=np.float64)
            cols.append(v.reshape(*v.shape[:lead], self.sizes[s.name]))
        return np.concatenate(cols, axis=-1)

    def constrain(self, z: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(x, log|J|) for an unconstrained flat vector z."""
        zs = self.unflatten(z)
        xs, logj = [], jnp.asarray(0.0)
        for s in self.sites:
            t = self.transforms[s.name]
            x = t(zs[s.name])
            logj = logj + jnp.sum(t.log_abs_det_jacobian(zs[s.name], x))
            xs.append(jnp.reshape(x, (-1,)))
        return jnp.concatenate(xs), logj

    def unconstrain(self, x: np.ndarray) -> np.ndarray:
        """Unconstrained flat vectors (n, dim) of constrained flat vectors (n, dim)."""
        xs = self.unflatten_batch(jnp.asarray(x))
        zs = [jnp.reshape(self.transforms[s.name].inv(xs[s.name]), (x.shape[0], -1))
              for s in self.sites]
        return np.asarray(jnp.concatenate(zs, axis=-1))

    def unflatten_batch(self, x: jax.Array) -> dict[str, jax.Array]:
        """The site values of a batch of flat vectors (constrained or unconstrained).

        Parameters
        ----------
        x : jax.Array
            Flat vectors of shape ``(n, dim)``.

        Returns
        -------
        dict of str to jax.Array
            Site name → its columns of ``x``, reshaped to ``(n, *shape)`` of the site.
        """
        out, i = {}, 0
        for s in self.sites:
            n = self.sizes[s.name]
            out[s.name] = x[:, i:i + n].reshape((x.shape[0], *self.shapes[s.name]))
            i += n
        return out

    def split(self, x: jax.Array, data: ModelData) -> tuple[jax.Array, jax.Array]:
        """(log prior, log likelihood) at a constrained flat vector.

        Parameters
        ----------
        x : jax.Array
            Constrained flat vector of shape ``(dim,)``.
        data : ModelData
            The model's data (:func:`as_data`).

        Returns
        -------
        tuple of jax.Array
            The sum of the latent sites' ``log_prob`` and the sum of the observed (factor)
            sites of one trace of the model.
        """
        return _split_log_density(self.model, self.unflatten(x), data)

    def log_joint(self, x: jax.Array, data: ModelData) -> jax.Array:
        """Log joint density, log prior + log likelihood, at a constrained flat vector.

        Parameters
        ----------
        x : jax.Array
            Constrained flat vector of shape ``(dim,)`` (no Jacobian is added).
        data : ModelData
            The model's data (:func:`as_data`).

        Returns
        -------
        jax.Array
            Scalar log joint density (:meth:`split` summed).
        """
        lp, ll = self.split(x, data)
        return lp + ll

    def potential_lambda(self, z: jax.Array, data: ModelData) -> jax.Array:
        """−(log likelihood + log prior + log|J|) from the model's own pieces (λ-only models).

        Equal to :meth:`potential`, checked at one draw by the bridge estimator.
        """
        x, logj = self.constrain(z)
        return -(self.log_joint(x, data) + logj)

    def potential(self, z: jax.Array, data: ModelData) -> jax.Array:
        """The potential energy of numpyro at an unconstrained flat vector.

        This is −log density in the unconstrained space, Jacobian included
        (``numpyro.infer.util.potential_energy``).
        """
        from numpyro.infer.util import potential_energy

        return potential_energy(self.model, (data,), {}, self.unflatten(z))

    def prior_log_prob(self, x: jax.Array) -> jax.Array:
        """Σ of the sites' prior ``log_prob`` at a constrained flat vector."""
        xs = self.unflatten(x)
        return sum((jnp.sum(self.dists[s.name].log_prob(xs[s.name])) for s in self.sites),
                   jnp.asarray(0.0))

    def log_likelihood(self, x: jax.Array, data: ModelData) -> jax.Array:
        """The model's likelihood factor(s) at a constrained flat vector."""
        return self.split(x, data)[1]

    def lambda_only_log_joint(self, x: np.ndarray, data: ModelData) -> np.ndarray:
        """Fast path of the log joint for λ-only models on (n, 1) points.

        The likelihood Σ_S log L_S(λ κ_S) is mapped over the points in one jitted call (the
        model's own ``log_likelihood``; its λ-independent per-event factors are computed once
        per batch; compiled once for all cards of the same sources and order), the prior comes
        from the site's distribution; for the ``loguniform_scale`` prior the two signs are
        summed with ½ each, as in the model.
        """
        model = self.model
        u = np.asarray(x, dtype=np.float64).reshape(-1)
        site = self.sites[0]
        lp = np.asarray(self.dists[site.name].log_prob(jnp.asarray(u)))
        kappas = model.kappas({}, data)
        fn = lambda_grid_function(model)
        if model.sign_marginalised:
            lam_abs = np.asarray(model.lam_abs_from_log10_scale(jnp.asarray(u)))
            both = np.asarray(fn(jnp.concatenate([lam_abs, -lam_abs]), kappas, data))
            ll = np.logaddexp(both[:u.size], both[u.size:]) - math.log(2.0)
        else:
            ll = np.asarray(fn(jnp.asarray(u), kappas, data))
        return lp + ll

    def batched(self, name: str) -> Callable:
        """A jitted map of a per-point function over (n, dim) points."""
        fn = self._cache.get(name)
        if fn is None:
            point = {"log_joint": self.log_joint, "potential": self.potential,
                     "potential_lambda": self.potential_lambda}[name]

            def run(xs, data):
                return jax.lax.map(lambda x: point(x, data), xs,
                                   batch_size=min(16, xs.shape[0]))

            fn = jax.jit(run)
            self._cache[name] = fn
        return fn

    def fgh(self) -> Callable:
        """Jitted (f, ∇f, ∇²f) of the log joint in the constrained coordinates."""
        fn = self._cache.get("fgh")
        if fn is None and self.model.is_lambda_only:
            shared = lambda_fgh_function(self.model)
            d = self.dists[self.sites[0].name]

            def prior(u):
                return d.log_prob(u)

            prior_fgh = jax.jit(lambda u: (prior(u), jax.grad(prior)(u),
                                           jax.grad(jax.grad(prior))(u)))
            model = self.model

            def run(x, data):
                u = x[0]
                a = shared(u, model.kappas({}, data), data)
                b = prior_fgh(u)
                return (a[0] + b[0], jnp.reshape(a[1] + b[1], (1,)),
                        jnp.reshape(a[2] + b[2], (1, 1)))

            self._cache["fgh"] = run
            return run
        if fn is None:
            def run(x, data):
                f = lambda y: self.log_joint(y, data)  # noqa: E731
                return f(x), jax.jacfwd(f)(x), jax.jacfwd(jax.jacfwd(f))(x)

            fn = jax.jit(run)
            self._cache["fgh"] = fn
        return fn


_DENSITIES: dict[int, tuple[LagModel, Densities]] = {}


def model_densities(model: LagModel) -> Densities:
    """The :class:`Densities` of a model (one per model object, cached)."""
    entry = _DENSITIES.get(id(model))
    if entry is None or entry[0] is not model:
        entry = (model, Densities(model))
        _DENSITIES[id(model)] = entry
    return entry[1]
