"""The NumPyro model of a card, its sources and their priors (:class:`LagModel`)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpyro

from bayeslag._internal.config import require_x64
from bayeslag.cards import DispersionCard, load
from bayeslag.likelihood import (
    EventData,
    neg2_log_likelihood_mu,
    per_event_log_density,
    profile_function,
)
from bayeslag.numpyro_models.data import ModelData
from bayeslag.numpyro_models.fields import (
    apply_field,
    check_support,
    default_lambda_prior,
    nuisance_fields,
)
from bayeslag.numpyro_models.grid_functions import lambda_grid_function
from bayeslag.physics import (
    DEFAULT_COSMOLOGY,
    Cosmology,
    hubble_rate,
    kappa_basis,
)
from bayeslag.priors import Prior, PriorConfig, PriorError
from bayeslag.sources import (
    SourceCard,
    SourceModel,
    load_source,
)

# arviz-base imports numpyro lazily (importlib.util.LazyLoader): when it was imported first,
# sys.modules["numpyro"] is a lazy stub, and a first `from numpyro.distributions import ...`
# then executes numpyro.distributions twice, leaving the module numpyro.primitives sees without
# its `distribution` attribute (AttributeError in numpyro.factor). Reading an attribute of the
# package loads it for real before anything below imports a submodule.
numpyro.__version__  # noqa: B018

__all__ = ["LagModel", "build_model", "model_data"]

_LN10 = math.log(10.0)
_TEV_PER_GEV = 1e-3
# Elements (draws × events) per vmapped chunk of the pointwise log-likelihood.
_POINTWISE_CHUNK_ELEMENTS = 1 << 22


@dataclass(frozen=True)
class _Site:
    name: str
    role: str  # "lambda", "log10_Lambda", "parameter", "nuisance"
    prior: Prior
    size: int | None = None
    source: int = -1
    field: str = ""

    def distribution(self) -> Any:
        import numpyro.distributions as dist

        if self.role == "log10_Lambda":
            lo = math.log10(self.prior.params["Lambda_min_GeV"])
            hi = math.log10(self.prior.params["Lambda_max_GeV"])
            return dist.Uniform(lo, hi)
        return self.prior.numpyro(self.size)


def _is_traced(tree: Any) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


class LagModel:
    """A NumPyro model of the lags of one card and one or several sources.

    Priors on λ (or Λ), card parameters and nuisances, and the likelihood of
    :mod:`bayeslag.likelihood` summed over the sources (paper eq. realistic_pdf, sec. III.B).

    Call it as ``model(data)`` with a :class:`ModelData` (from :meth:`data`). Build it with
    :func:`build_model`. Static structure (the card's order and terms, which sites exist, the
    sources' template kinds and card values) is fixed here; the events and κ_* are arguments.

    Attributes
    ----------
    card : DispersionCard
    sources : tuple of SourceCard
    priors : PriorConfig
        As given, with the λ prior filled in (``priors.lam`` is never None).
    cosmo : Cosmology
    order : int
    sites : tuple
        The sampled sites in order (name, role, prior, size).
    trace_count : int
        How many times the model body has been traced by JAX (a test checks that a second
        data set of the same shapes does not retrace).
    """

    def __init__(self, card: DispersionCard, sources: Sequence[SourceCard], priors: PriorConfig,
                 cosmo: Cosmology = DEFAULT_COSMOLOGY) -> None:
        self.card = card
        self.sources = tuple(sources)
        self.cosmo = cosmo
        self.order = card.order
        names = [s.name for s in self.sources]
        if not names:
            raise ValueError("a model needs at least one source")
        if len(set(names)) != len(names):
            raise ValueError(f"each source may appear once in a combination, got {names}")
        lam_prior = priors.lam if priors.lam is not None else default_lambda_prior(
            card, self.sources, cosmo)
        self.priors = PriorConfig(lam=lam_prior, parameters=dict(priors.parameters),
                                  nuisance={k: dict(v) for k, v in priors.nuisance.items()},
                                  path=priors.path)
        self._card_models = tuple(s.model() for s in self.sources)
        self.trace_count = 0
        self._pointwise_cache: dict[Any, Any] = {}
        sites: list[_Site] = []

        # λ
        if lam_prior.kind == "loguniform_scale":
            sites.append(_Site("log10_Lambda_GeV", "log10_Lambda", lam_prior))
        elif not lam_prior.is_fixed:
            lam_prior.check_size(None)
            sites.append(_Site("lam", "lambda", lam_prior))

        # card parameters
        theta_fixed = list(card.defaults)
        for pname, prior in self.priors.parameters.items():
            if pname not in card.parameters:
                raise PriorError(prior.origin, prior.key or f"parameters.{pname}",
                                 f"card '{card.name}' has no parameter '{pname}'; its "
                                 f"parameters are: {', '.join(card.parameters) or '(none)'}")
            prior.check_size(None)
            if prior.is_fixed:
                theta_fixed[card.parameters.index(pname)] = float(prior.params["value"])
            else:
                sites.append(_Site(pname, "parameter", prior))
        self._theta_fixed = tuple(theta_fixed)

        # nuisance parameters, per source
        self._nuisance_fixed: list[dict[str, Any]] = [{} for _ in self.sources]
        for sname, fields in self.priors.nuisance.items():
            if sname not in names:
                first = next(iter(fields.values()), None)
                origin = first.origin if first is not None else priors.path or "<priors>"
                raise PriorError(origin, f"nuisance.{sname}",
                                 f"source '{sname}' is not part of this fit; its sources are: "
                                 f"{', '.join(names)}")
            i = names.index(sname)
            allowed = nuisance_fields(self.sources[i])
            for fname, prior in fields.items():
                if fname not in allowed:
                    raise PriorError(prior.origin, prior.key or f"nuisance.{sname}.{fname}",
                                     f"source '{sname}' has no nuisance field '{fname}'; its "
                                     f"fields are: {', '.join(allowed)}")
                spec = allowed[fname]
                prior.check_size(spec.size)
                check_support(prior, spec.constraint, f"{sname}.{fname}")
                if prior.is_fixed:
                    value = np.broadcast_to(np.asarray(prior.params["value"], np.float64),
                                            () if spec.size is None else (spec.size,))
                    self._nuisance_fixed[i][fname] = value
                else:
                    sites.append(_Site(f"{sname}.{fname}", "nuisance", prior, spec.size, i,
                                       fname))
        self.sites = tuple(sites)
        if not self.sites:
            raise ValueError("nothing to sample: λ is fixed and no card or nuisance parameter "
                             "has a prior")
        self._sampled_nuisance = tuple(
            tuple(s for s in self.sites if s.role == "nuisance" and s.source == i)
            for i in range(len(self.sources)))
        self._fraction_check = tuple(
            any(s.field.endswith(".fraction") for s in self._sampled_nuisance[i])
            and len(self.sources[i].backgrounds) > 1 for i in range(len(self.sources)))
        self._card_models = tuple(self._with_fixed(i) for i in range(len(self.sources)))

    # ------------------------------------------------------------------------------------
    # descriptions

    @property
    def source_names(self) -> tuple[str, ...]:
        """Names of the model's sources, in the model's source order."""
        return tuple(s.name for s in self.sources)

    @property
    def lambda_prior(self) -> Prior:
        """The λ prior (as given, or the default of :func:`default_lambda_prior`)."""
        assert self.priors.lam is not None
        return self.priors.lam

    @property
    def sign_marginalised(self) -> bool:
        """True for the ``loguniform_scale`` prior (the sign of λ summed out, see module)."""
        return self.lambda_prior.kind == "loguniform_scale"

    @property
    def lambda_fixed(self) -> bool:
        """True when λ is fixed (a ``fixed:`` prior) and not sampled."""
        return self.lambda_prior.is_fixed

    @property
    def parameter_sites(self) -> tuple[str, ...]:
        """Names of the sampled card-parameter sites, in site order."""
        return tuple(s.name for s in self.sites if s.role == "parameter")

    @property
    def nuisance_sites(self) -> tuple[str, ...]:
        """Names of the sampled nuisance sites (``source.field``), in site order."""
        return tuple(s.name for s in self.sites if s.role == "nuisance")

    @property
    def has_nuisance(self) -> bool:
        """True when at least one nuisance parameter is sampled."""
        return bool(self.nuisance_sites)

    @property
    def is_lambda_only(self) -> bool:
        """One-dimensional: only λ (or Λ) is sampled."""
        return len(self.sites) == 1 and self.sites[0].role in ("lambda", "log10_Lambda")

    def dims(self) -> tuple[dict[str, list[str]], dict[str, Any]]:
        """ArviZ dims and coords of the vector sites (pulses) and of ``kappa_star``."""
        dims: dict[str, list[str]] = {}
        coords: dict[str, Any] = {}
        for s in self.sites:
            if s.size is None:
                continue
            src = self.sources[s.source].name
            if s.field == "template.amplitudes":
                dim = f"{src}.pulse_2_to_K"
                coords[dim] = np.arange(2, s.size + 2)
            else:
                dim = f"{src}.pulse"
                coords[dim] = np.arange(1, s.size + 1)
            dims[s.name] = [dim]
        if self.parameter_sites:
            dims["kappa_star"] = ["source"]
            coords["source"] = list(self.source_names)
        return dims, coords

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable description (card, sources, priors of the sampled sites)."""
        return {
            "model": self.card.name, "order": self.order,
            "sources": list(self.source_names),
            "lambda_prior": self.lambda_prior.to_dict(),
            "lambda_prior_text": self.lambda_prior.describe(),
            "sign_marginalised": self.sign_marginalised,
            "card_parameters": dict(zip(self.card.parameters, self._theta_fixed, strict=True)),
            "sites": {s.name: s.prior.to_dict() for s in self.sites},
            "fixed_nuisance": {self.sources[i].name: {k: np.asarray(v).tolist()
                                                      for k, v in f.items()}
                               for i, f in enumerate(self._nuisance_fixed) if f},
            "H0": self.cosmo.H0, "Om0": self.cosmo.Om0,
        }

    # ------------------------------------------------------------------------------------
    # data

    def data(self, events: Sequence[EventData] | EventData) -> ModelData:
        """The model argument for one event data set per source (same order as the sources)."""
        require_x64()
        if isinstance(events, EventData):
            events = [events]
        events = tuple(EventData(jnp.asarray(e.time, dtype=jnp.float64),
                                 jnp.asarray(e.energy, dtype=jnp.float64),
                                 jnp.asarray(e.mask, dtype=bool)) for e in events)
        if len(events) != len(self.sources):
            raise ValueError(f"expected {len(self.sources)} event data sets (one per source "
                             f"{', '.join(self.source_names)}), got {len(events)}")
        for e, s in zip(events, self.sources, strict=True):
            if jnp.ndim(e.time) != 1:
                raise ValueError(f"events of {s.name}: expected 1-D arrays, got shape "
                                 f"{jnp.shape(e.time)}")
        z = jnp.asarray([s.redshift for s in self.sources], dtype=jnp.float64)
        offset, basis = kappa_basis(z, self.card, self.cosmo)
        return ModelData(events, offset, basis)

    # ------------------------------------------------------------------------------------
    # the pieces of the model, shared by the model body and the post-hoc computations

    def _with_fixed(self, i: int) -> SourceModel:
        model = self.sources[i].model()
        for fname, value in self._nuisance_fixed[i].items():
            model = apply_field(model, self.sources[i], fname, value)
        return model

    def lam_abs_from_log10_scale(self, log10_scale: jax.Array) -> jax.Array:
        """|λ| = 1/(H0 Λ^I) [s TeV^-I] for log10 Λ [GeV] (PHYSICS.md)."""
        log_lam = -jnp.log(hubble_rate(self.cosmo.H0)) - self.order * (
            log10_scale * _LN10 + math.log(_TEV_PER_GEV))
        return jnp.exp(log_lam)

    def lam_value(self, values: Mapping[str, Any]) -> jax.Array:
        """λ [s TeV^-I] from site values.

        ``lam`` if present (sampled, or signed after sampling), else |λ| from
        ``log10_Lambda_GeV`` (sign-marginalised model), else the fixed value.
        """
        if "lam" in values:
            return jnp.asarray(values["lam"], dtype=jnp.float64)
        if self.sign_marginalised:
            return self.lam_abs_from_log10_scale(values["log10_Lambda_GeV"])
        return jnp.asarray(self.lambda_prior.params["value"], dtype=jnp.float64)

    def theta(self, values: Mapping[str, Any]) -> jax.Array:
        """The card's parameter vector (sampled values where there are sites)."""
        vals = [jnp.asarray(values[p], dtype=jnp.float64) if p in values
                else jnp.asarray(v, dtype=jnp.float64)
                for p, v in zip(self.card.parameters, self._theta_fixed, strict=True)]
        return jnp.stack(vals) if vals else jnp.zeros((0,))

    def kappas(self, values: Mapping[str, Any], data: ModelData) -> jax.Array:
        """κ_*(z_S; θ) of each source (S,)."""
        return data.kappa_offset + data.kappa_basis @ self.theta(values)

    def source_models(self, values: Mapping[str, Any]) -> tuple[SourceModel, ...]:
        """Each source's SourceModel with its sampled nuisance fields put in."""
        out = []
        for i, model in enumerate(self._card_models):
            for site in self._sampled_nuisance[i]:
                model = apply_field(model, self.sources[i], site.field, values[site.name])
            out.append(model)
        return tuple(out)

    def log_likelihood(self, lam: jax.Array, kappas: jax.Array,
                       models: Sequence[SourceModel], data: ModelData) -> jax.Array:
        """Σ_S log L_S = −½ Σ_S L_S(λ κ_S) (paper eq. realistic_pdf; sources combine by sum)."""
        total = jnp.asarray(0.0)
        for i, (events, model) in enumerate(zip(data.events, models, strict=True)):
            mu = lam * kappas[i]
            if self._sampled_nuisance[i]:
                total = total + neg2_log_likelihood_mu(mu, events, model, self.order)
            else:
                total = total + profile_function(events, model, self.order)(mu)
        return -0.5 * total

    def _fraction_penalty(self, models: Sequence[SourceModel]) -> jax.Array:
        penalty = jnp.asarray(0.0)
        for i, model in enumerate(models):
            if self._fraction_check[i]:
                penalty = penalty + jnp.where(model.signal_fraction > 0, 0.0, -jnp.inf)
        return penalty

    # ------------------------------------------------------------------------------------
    # the NumPyro model

    def __call__(self, data: ModelData) -> None:
        """The NumPyro model body for one data set.

        Samples every site from its prior, records ``kappa_star`` (when card parameters are
        sampled) and, for the sign-marginalised model, ``lam_abs`` and ``sign_log_odds`` as
        deterministic sites, and adds the likelihood as the factor ``log_likelihood`` (the two
        signs of λ averaged in the sign-marginalised model), plus a ``fraction_constraint``
        factor (−inf where the signal fraction is not positive) where sampled background
        fractions of several components need it.

        Parameters
        ----------
        data : ModelData
            The events and κ_* of the sources (:meth:`data`).
        """
        import numpyro

        if _is_traced(data):
            self.trace_count += 1
        values = {s.name: numpyro.sample(s.name, s.distribution()) for s in self.sites}
        kappas = self.kappas(values, data)
        if self.parameter_sites:
            numpyro.deterministic("kappa_star", kappas)
        models = self.source_models(values)
        if any(self._fraction_check):
            numpyro.factor("fraction_constraint", self._fraction_penalty(models))
        if self.sign_marginalised:
            lam_abs = self.lam_abs_from_log10_scale(values["log10_Lambda_GeV"])
            numpyro.deterministic("lam_abs", lam_abs)
            both = jax.vmap(lambda lam: self.log_likelihood(lam, kappas, models, data))(
                jnp.stack([lam_abs, -lam_abs]))
            numpyro.deterministic("sign_log_odds", both[0] - both[1])
            numpyro.factor("log_likelihood", jax.nn.logsumexp(both) - math.log(2.0))
        else:
            lam = self.lam_value(values)
            numpyro.factor("log_likelihood", self.log_likelihood(lam, kappas, models, data))

    # ------------------------------------------------------------------------------------
    # after sampling

    def lambda_log_likelihood(self, lam: Any, data: ModelData) -> np.ndarray:
        """Σ_S log L_S(λ κ_S) on an array of λ values [s TeV^-I].

        The other parameters are at their fixed values (for grids and exact one-dimensional
        checks; jitted once per shape).

        ``data`` may hold a batch of data sets (a leading axis on every leaf, e.g. stacked
        ``model.data(...)`` results, all with the same κ_*); the result then has shape
        (B,) + lam.shape, and the λ-dependent normalisations N_s(λ κ) are computed once for
        the whole batch.
        """
        lam = jnp.asarray(lam, dtype=jnp.float64)
        batched = jnp.ndim(data.kappa_offset) == 2
        if not batched and lam.size > 0:
            # κ_* as an argument: one compilation per source set, order and fixed nuisance
            # values (and λ shape), shared by every card (:func:`lambda_grid_function`)
            kappas = self.kappas({}, data)
            fn = lambda_grid_function(self)
            return np.asarray(fn(lam.reshape(-1), kappas, data)).reshape(lam.shape)
        key = ("lambda_grid", lam.shape, batched)
        fn = self._pointwise_cache.get(key)
        if fn is None:
            def total(grid, d):
                if batched:  # κ from the first data set: shared, so N_s is not batched
                    first = jax.tree.map(lambda a: a[0], d)
                    kappas, models = self.kappas({}, first), self.source_models({})

                    def f(x):
                        return jax.vmap(lambda ev: self.log_likelihood(
                            x, kappas, models, first._replace(events=ev)))(d.events)
                else:
                    kappas, models = self.kappas({}, d), self.source_models({})

                    def f(x):
                        return self.log_likelihood(x, kappas, models, d)

                out = jax.lax.map(f, grid.reshape(-1), batch_size=16)
                if batched:
                    return jnp.moveaxis(out, 0, -1).reshape((out.shape[1], *grid.shape))
                return out.reshape(grid.shape)

            fn = jax.jit(total)
            self._pointwise_cache[key] = fn
        return np.asarray(fn(lam, data))

    def _pointwise_one(self, values: Mapping[str, Any], data: ModelData, per: str) -> list:
        lam = self.lam_value(values)
        kappas = self.kappas(values, data)
        models = self.source_models(values)
        out = []
        for i, (events, model) in enumerate(zip(data.events, models, strict=True)):
            logp = per_event_log_density(lam, events, model, kappas[i], self.order)
            out.append(jnp.sum(logp) if per == "source" else logp)
        return out

    def pointwise_log_likelihood(self, samples: Mapping[str, Any], data: ModelData,
                                 per: str = "event") -> list[np.ndarray]:
        """Pointwise log-likelihood log p(t_i, E_i | draw) per source, for each posterior draw.

        Parameters
        ----------
        samples : mapping site → array (M, ...)
            Flat draws; for the sign-marginalised model they must hold the signed ``lam``.
        data : ModelData
        per : {"event", "source"}
            ``"event"``: arrays (M, N_S) over the unmasked events of each source;
            ``"source"``: arrays (M,) with each source's total log-likelihood.
        """
        names = [s.name for s in self.sites] + (["lam"] if "lam" in samples else [])
        names = list(dict.fromkeys(n for n in names if n in samples))
        flat = {n: jnp.asarray(samples[n]) for n in names}
        num = int(next(iter(flat.values())).shape[0])
        masks = [np.asarray(e.mask, dtype=bool) for e in data.events]
        num_events = sum(int(m.size) for m in masks)

        batch = max(1, min(num, _POINTWISE_CHUNK_ELEMENTS // max(num_events, 1)))
        key = (per, tuple(names), batch)
        fn = self._pointwise_cache.get(key)
        if fn is None:
            fn = jax.jit(lambda v, d: jax.lax.map(lambda x: self._pointwise_one(x, d, per), v,
                                                  batch_size=batch))
            self._pointwise_cache[key] = fn
        result = fn(flat, data)
        if per == "source":
            return [np.asarray(r) for r in result]
        return [np.asarray(r)[:, m] for r, m in zip(result, masks, strict=True)]


def build_model(dispersion_card: DispersionCard | str | Path,
                sources: Sequence[SourceCard | str | Path] | SourceCard | str,
                priors: PriorConfig | None = None, *,
                cosmo: Cosmology = DEFAULT_COSMOLOGY) -> LagModel:
    """The NumPyro model of one dispersion card for one source or a combination.

    Parameters
    ----------
    dispersion_card : DispersionCard, name or path
        The lag-redshift model (order I, κ_* terms, parameters).
    sources : source card(s), names or paths
        Several give the combined fit: λ and the card's parameters are shared, nuisance
        parameters are per source.
    priors : PriorConfig, optional
        Priors on λ (default: :func:`default_lambda_prior`), the card parameters (default:
        fixed at the card values) and nuisance fields (default: fixed at the card values).
    cosmo : Cosmology

    Returns
    -------
    LagModel
        Callable as ``model(data)`` with ``data = model.data(events)``.
    """
    require_x64()
    card = load(dispersion_card)
    if isinstance(sources, SourceCard | str | Path):
        sources = [sources]
    cards = tuple(load_source(s) for s in sources)
    priors = priors or PriorConfig()
    # The same card, sources, priors and cosmology give the same model object, so that its
    # compiled samplers (bayeslag.inference) are reused by later fits in the process.
    key = (card, cards, json.dumps(priors.to_dict(), sort_keys=True, default=str), cosmo)
    model = _MODELS.get(key)
    if model is None:
        model = LagModel(card, cards, priors, cosmo)
        _MODELS[key] = model
    return model


_MODELS: dict[Any, LagModel] = {}


def model_data(model: LagModel, events: Sequence[EventData] | EventData) -> ModelData:
    """Same as ``model.data(events)``."""
    return model.data(events)
