"""The NumPyro model of a lag-redshift card, one or several sources and their priors.

:func:`build_model` returns a :class:`LagModel`, a callable NumPyro model ``model(data)``. Its
only argument is a :class:`ModelData` pytree — the padded event arrays of each source and the
κ_* basis of each source (κ_*(z; θ) = offset + basis @ θ, :func:`bayeslag.physics.kappa_basis`)
— so a new data set of the same shapes reuses the compiled sampler
(``MCMC(..., jit_model_args=True)``, see :func:`bayeslag.inference.sample`).

The likelihood is :mod:`bayeslag.likelihood` (paper eq. realistic_pdf), not a second
implementation: the model adds priors and one ``numpyro.factor("log_likelihood", ...)`` equal to
Σ_S −L_S/2 over the sources. A source without nuisance parameters uses
:func:`bayeslag.likelihood.profile_function` (its λ-independent per-event factors are computed
once per evaluation instead of inside the λ-dependent expression, same value as
:func:`~bayeslag.likelihood.neg2_log_likelihood`); a source with nuisance parameters uses
:func:`~bayeslag.likelihood.neg2_log_likelihood_mu` on its card's
:class:`~bayeslag.sources.SourceModel` with the sampled fields put in by ``_replace``. The
per-event values for ArviZ's ``log_likelihood`` group come from
:func:`~bayeslag.likelihood.per_event_log_density` at each posterior draw
(:meth:`LagModel.pointwise_log_likelihood`), outside the sampler, so that NUTS never carries
(draws × events) arrays.

Sites
-----
``lam``
    λ [s TeV^-I], for a prior on λ (``uniform``, ``normal``, ...).
``log10_Lambda_GeV`` (and deterministic ``lam_abs``, ``sign_log_odds``)
    For the ``loguniform_scale`` prior: log10 of the scale Λ [GeV], uniform, and the sign of λ
    marginalised exactly. NUTS cannot move between two components separated by the gap
    |λ| < λ(Λ_max) around 0 (nor sample a discrete sign), so the model sums the likelihood over
    the two signs with their prior probabilities 1/2::

        p(D | Λ) = ½ L(+|λ(Λ)|) + ½ L(−|λ(Λ)|)      (log-sum-exp, both signs in one vmapped pass)

    and records ``sign_log_odds`` = log L(+|λ|) − log L(−|λ|). After sampling,
    :func:`bayeslag.inference.sample` draws the sign of each draw from its exact conditional
    posterior p(+ | Λ, D) = sigmoid(sign_log_odds), which gives exact joint draws of (Λ, sign)
    and so of λ (``lam`` in the posterior). The sampled coordinate log Λ has a smooth, bounded
    posterior even when the data cannot tell the signs apart. Cost: two likelihood values per
    gradient (one pass over the events).
card parameters (``eta1``, ``eta2``, ``eta3``, ``D_s``, ``C_v``, ...)
    When given a prior; then deterministic ``kappa_star`` (one per source) is recorded. They are
    shared by all sources, as λ is.
``SOURCE.FIELD`` (e.g. ``grb090510_lat.spectrum.index``)
    Per-source nuisance parameters, see :func:`nuisance_fields`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag.cards import DispersionCard, load
from bayeslag.likelihood import (
    EventData,
    mu_range,
    neg2_log_likelihood_mu,
    per_event_log_density,
    profile_function,
)
from bayeslag.physics import (
    DEFAULT_COSMOLOGY,
    Cosmology,
    hubble_rate,
    kappa_basis,
)
from bayeslag.priors import Prior, PriorConfig, PriorError
from bayeslag.sources import (
    AsymmetricGaussianPulses,
    GaussianPulses,
    PowerLawCutoff,
    PowerLawDecay,
    SourceCard,
    SourceModel,
    load_source,
)

__all__ = [
    "LagModel",
    "ModelData",
    "build_model",
    "default_lambda_prior",
    "model_data",
    "nuisance_fields",
]

_LN10 = math.log(10.0)
_TEV_PER_GEV = 1e-3
# Elements (draws × events) per vmapped chunk of the pointwise log-likelihood.
_POINTWISE_CHUNK_ELEMENTS = 1 << 22


class ModelData(NamedTuple):
    """The arguments of a :class:`LagModel` (a pytree; shapes fixed per compiled sampler).

    Attributes
    ----------
    events : tuple of EventData
        One per source, in the model's source order (padded, masked).
    kappa_offset : array (S,)
        κ_* offset of each source: κ_*(z_S; θ) = offset_S + basis_S @ θ.
    kappa_basis : array (S, P)
        κ_* basis of each source for the card's P parameters.
    """

    events: tuple[EventData, ...]
    kappa_offset: Any
    kappa_basis: Any


@dataclass(frozen=True)
class _Field:
    """A nuisance field of a source card: its length (None: scalar) and its constraint."""

    size: int | None
    constraint: str  # "real", "positive" or "unit"
    note: str


def nuisance_fields(source: SourceCard | str | Path) -> dict[str, _Field]:
    """The fields of a source card that can carry a prior, with length and constraint.

    ``template.amplitudes`` are the peak heights of pulses 2..K relative to the first, whose
    height stays at its card value: the likelihood only depends on ratios (the template is
    normalised by N_s), so a common scale is not identifiable.
    """
    card = load_source(source)
    out: dict[str, _Field] = {}
    t = card.template
    if isinstance(t, GaussianPulses | AsymmetricGaussianPulses):
        k = len(t.amplitudes)
        if isinstance(t, GaussianPulses):
            out["template.means"] = _Field(k, "real", "pulse centres [s]")
            out["template.sigmas"] = _Field(k, "positive", "pulse widths [s]")
        else:
            out["template.peaks"] = _Field(k, "real", "pulse peaks [s]")
            out["template.sigma_rise"] = _Field(k, "positive", "rise widths [s]")
            out["template.sigma_decay"] = _Field(k, "positive", "decay widths [s]")
        if k > 1:
            out["template.amplitudes"] = _Field(k - 1, "positive",
                                                "peak heights of pulses 2..K / the first's")
    elif isinstance(t, PowerLawDecay):
        out["template.index"] = _Field(None, "real", "decay index α of C(t) = t^-α")
        out["template.t_start"] = _Field(None, "positive", "start of the emission [s]")
    out["spectrum.index"] = _Field(None, "real", "photon index of the signal spectrum")
    if isinstance(card.spectrum, PowerLawCutoff):
        out["spectrum.e_cut"] = _Field(None, "positive", "cutoff energy [TeV]")
    for name, _, spec in card.backgrounds:
        out[f"backgrounds.{name}.fraction"] = _Field(None, "unit", "fraction of the events")
        out[f"backgrounds.{name}.index"] = _Field(None, "real", "photon index")
        if isinstance(spec, PowerLawCutoff):
            out[f"backgrounds.{name}.e_cut"] = _Field(None, "positive", "cutoff energy [TeV]")
    return out


def _check_support(prior: Prior, constraint: str, what: str) -> None:
    lo, hi = prior.support()
    if constraint == "positive":
        ok = lo > 0 if prior.is_fixed else lo >= 0
        need = "positive values: use lognormal, halfnormal, loguniform, beta, or uniform / " \
               "truncated_normal with low >= 0"
    elif constraint == "unit":
        ok = (lo > 0 and hi < 1) if prior.is_fixed else (lo >= 0 and hi <= 1)
        need = "values in [0, 1]: use beta, or uniform / truncated_normal inside [0, 1]"
    else:
        return
    if not ok:
        raise PriorError(prior.origin, prior.key or what,
                         f"{prior.describe()} allows values outside the domain of {what}; it "
                         f"needs {need}")


def _apply_field(model: SourceModel, card: SourceCard, name: str, value: Any) -> SourceModel:
    """The SourceModel with one card field replaced by ``value`` (a traced array)."""
    value = jnp.asarray(value, dtype=jnp.float64)
    if name.startswith("template."):
        attr = name.split(".", 1)[1]
        template = model.template
        if attr == "amplitudes":
            value = jnp.concatenate([jnp.asarray(template.amplitudes)[:1], value])
        return model._replace(template=template._replace(**{attr: value}))
    if name.startswith("spectrum."):
        attr = name.split(".", 1)[1]
        return model._replace(spectrum=model.spectrum._replace(**{attr: value}))
    _, bg, attr = name.split(".", 2)
    k = card.background_names.index(bg)
    if attr == "fraction":
        fractions = jnp.asarray(model.background_fractions).at[k].set(value)
        return model._replace(background_fractions=fractions)
    spectra = list(model.background_spectra)
    spectra[k] = spectra[k]._replace(**{attr: value})
    return model._replace(background_spectra=tuple(spectra))


def default_lambda_prior(card: DispersionCard, sources: Sequence[SourceCard],
                         cosmo: Cosmology = DEFAULT_COSMOLOGY, span: float = 4.0) -> Prior:
    """Uniform λ prior on ±span × the lag that moves the highest-energy photons of the most
    constraining source by one window length (the frequentist scan range; from the cards
    only, not from the data)."""
    offset, basis = kappa_basis(jnp.asarray([s.redshift for s in sources]), card, cosmo)
    kappa = np.asarray(offset + basis @ jnp.asarray(card.defaults, dtype=jnp.float64))
    widths = [span * mu_range(s, card.order) / abs(float(k))
              for s, k in zip(sources, kappa, strict=True) if float(k) != 0.0]
    if not widths:
        raise ValueError(f"κ_* = 0 for every source under {card.name}: give a λ prior")
    w = float(f"{min(widths):.3g}")
    return Prior("uniform", {"low": -w, "high": w}, origin="default",
                 key="lambda")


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
    """A NumPyro model: priors on λ (or Λ), card parameters and nuisances, and the likelihood
    of :mod:`bayeslag.likelihood` summed over the sources (paper eq. realistic_pdf, sec. III.B).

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
                _check_support(prior, spec.constraint, f"{sname}.{fname}")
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
        return tuple(s.name for s in self.sources)

    @property
    def lambda_prior(self) -> Prior:
        assert self.priors.lam is not None
        return self.priors.lam

    @property
    def sign_marginalised(self) -> bool:
        """True for the ``loguniform_scale`` prior (the sign of λ summed out, see module)."""
        return self.lambda_prior.kind == "loguniform_scale"

    @property
    def lambda_fixed(self) -> bool:
        return self.lambda_prior.is_fixed

    @property
    def parameter_sites(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sites if s.role == "parameter")

    @property
    def nuisance_sites(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sites if s.role == "nuisance")

    @property
    def has_nuisance(self) -> bool:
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
            model = _apply_field(model, self.sources[i], fname, value)
        return model

    def lam_abs_from_log10_scale(self, log10_scale: jax.Array) -> jax.Array:
        """|λ| = 1/(H0 Λ^I) [s TeV^-I] for log10 Λ [GeV] (PHYSICS.md)."""
        log_lam = -jnp.log(hubble_rate(self.cosmo.H0)) - self.order * (
            log10_scale * _LN10 + math.log(_TEV_PER_GEV))
        return jnp.exp(log_lam)

    def lam_value(self, values: Mapping[str, Any]) -> jax.Array:
        """λ from site values: ``lam`` if present (sampled, or signed after sampling), else
        |λ| from ``log10_Lambda_GeV`` (sign-marginalised model), else the fixed value."""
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
                model = _apply_field(model, self.sources[i], site.field, values[site.name])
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
        """Σ_S log L_S(λ κ_S) on an array of λ values, the other parameters at their fixed
        values (for grids and exact one-dimensional checks; jitted once per shape).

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
        """log p(t_i, E_i | draw) per source, for each posterior draw.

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


# ----------------------------------------------------------------------------------------------
# λ-only likelihood functions shared by every card (κ_* an argument)

# One compiled function per source set, order, cosmology and fixed nuisance values (and shapes).
_LAMBDA_FUNCTIONS: dict[Any, Callable] = {}


def lambda_grid_function(model: LagModel) -> Callable:
    """Jitted (λ array, κ_* per source, data) ↦ Σ_S log L_S(λ κ_S) of a λ-only model, the same
    sum as :meth:`LagModel.lambda_log_likelihood` but with κ_* an argument: one compilation
    per source set, order and fixed nuisance values (and shapes), shared by every card."""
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


def lambda_fgh_function(model: LagModel) -> Callable:
    """Jitted (x, κ_*, data) ↦ (ℓ, ℓ', ℓ'') of the log-likelihood of a λ-only model in its
    sampled coordinate (λ, or log10 Λ with the two signs summed), shared by the cards as in
    :func:`lambda_grid_function`."""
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
