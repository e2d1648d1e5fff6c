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
    default_intrinsic_scale,
    default_lambda_prior,
    nuisance_fields,
)
from bayeslag.numpyro_models.grid_functions import lambda_grid_function
from bayeslag.numpyro_models.interpolant import (
    DEFAULT_TOL,
    InterpolantError,
    build_interpolant,
    interpolant_value,
)
from bayeslag.numpyro_models.templates import (
    flexible_basis,
    flexible_heights,
    flexible_hyperpriors,
    sampled_template_priors,
)
from bayeslag.physics import (
    DEFAULT_COSMOLOGY,
    Cosmology,
    hubble_rate,
    intrinsic_mu,
    kappa_basis,
)
from bayeslag.priors import Prior, PriorConfig, PriorError, TemplateConfig
from bayeslag.sources import (
    SourceCard,
    SourceModel,
    load_source,
)
from bayeslag.sources.pulsar import check_H0

# arviz-base imports numpyro lazily (importlib.util.LazyLoader): when it was imported first,
# sys.modules["numpyro"] is a lazy stub, and a first `from numpyro.distributions import ...`
# then executes numpyro.distributions twice, leaving the module numpyro.primitives sees without
# its `distribution` attribute (AttributeError in numpyro.factor). Reading an attribute of the
# package loads it for real before anything below imports a submodule.
numpyro.__version__  # noqa: B018

__all__ = ["LagModel", "build_model", "interpolated_data", "model_data"]

_LN10 = math.log(10.0)
_TEV_PER_GEV = 1e-3
# Elements (draws × events) per vmapped chunk of the pointwise log-likelihood.
_POINTWISE_CHUNK_ELEMENTS = 1 << 22


@dataclass(frozen=True)
class _Site:
    name: str
    role: str  # "lambda", "log10_Lambda", "parameter", "nuisance", "tau", "tau_raw",
    #            "tau_mean", "tau_scale", "template_hyper", "template_raw"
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
        if self.role == "lag_mu":
            # only the support, shape and initial point come from here: the model samples the
            # site from its conditional prior given λ and the hyperparameters
            return dist.Normal(0.0, 1.0)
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
        for s in self.sources:  # a pulsar's z_eff must be made for this H0
            check_H0(s, cosmo.H0)
        lam_prior = priors.lam if priors.lam is not None else default_lambda_prior(
            card, self.sources, cosmo)
        self.priors = PriorConfig(lam=lam_prior, parameters=dict(priors.parameters),
                                  nuisance={k: dict(v) for k, v in priors.nuisance.items()},
                                  path=priors.path, intrinsic=priors.intrinsic,
                                  templates=dict(priors.templates))
        origin = priors.path or "<priors>"
        for sname, tconf in self.priors.templates.items():
            if sname not in names:
                raise PriorError(origin, f"template.{sname}",
                                 f"source '{sname}' is not part of this fit; its sources are: "
                                 f"{', '.join(names)}")
            if tconf.kind == "sampled":  # defaults for the fields the file does not give
                given = self.priors.nuisance.get(sname, {})
                defaults = sampled_template_priors(self.sources[names.index(sname)], origin)
                self.priors.nuisance[sname] = {**defaults, **given}
            elif tconf.kind == "flexible":
                clash = [f for f in self.priors.nuisance.get(sname, {})
                         if f.startswith("template.")]
                if clash:
                    raise PriorError(origin, f"nuisance.{sname}.{clash[0]}",
                                     f"source '{sname}' has a flexible template "
                                     f"([template.{sname}]): its card's template fields "
                                     "cannot be sampled as well")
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
        # flexible emission profiles, per source
        self._flexible: list[tuple[np.ndarray, float] | None] = [None for _ in self.sources]
        for i, src in enumerate(self.sources):
            tconf = self.priors.templates.get(src.name, TemplateConfig())
            if tconf.kind != "flexible":
                continue
            centres, width = flexible_basis(src, tconf.num_basis)
            self._flexible[i] = (centres, width)
            hyper = flexible_hyperpriors(src, tconf, origin)
            for hname in ("length_scale", "amplitude"):
                sites.append(_Site(f"{src.name}.template.{hname}", "template_hyper",
                                   hyper[hname], None, i, hname))
            sites.append(_Site(f"{src.name}.template.log_heights_raw", "template_raw",
                               Prior("normal", {"loc": 0.0, "scale": 1.0}, origin="default",
                                     key=f"template.{src.name}"), tconf.num_basis, i,
                               "log_heights_raw"))

        # source-intrinsic lags (PHYSICS.md): τ_S per source, or τ_S = mean_c + scale_c · ε_S
        self.intrinsic = self.priors.intrinsic
        self._tau_scales = tuple(default_intrinsic_scale(s, self.order) for s in self.sources)
        self.source_classes: tuple[str, ...] = ()
        if self.intrinsic.mode != "none":
            unknown = [(t, n) for t, table in (("tau", self.intrinsic.tau),
                                               ("classes", self.intrinsic.classes))
                       for n in table if n not in names]
            if unknown:
                table, bad = unknown[0]
                raise PriorError(origin, f"intrinsic.{table}.{bad}",
                                 f"source '{bad}' is not part of this fit; its sources "
                                 f"are: {', '.join(names)}")
        # aligned coordinates need a normal τ prior (the population is normal by definition)
        # and a λ prior that is not the sign-marginalised one (its λ has no single sign)
        tau_priors = [self.intrinsic.tau.get(src.name) or Prior(
            "normal", {"loc": 0.0, "scale": self._tau_scales[i]}, origin="default",
            key=f"intrinsic.tau.{src.name}") for i, src in enumerate(self.sources)]
        self.aligned = (self.intrinsic.mode != "none"
                        and self.intrinsic.parameterisation == "aligned"
                        and lam_prior.kind != "loguniform_scale"
                        and (self.intrinsic.mode == "hierarchical"
                             or all(p.kind == "normal" for p in tau_priors)))
        self._tau_priors = tuple(tau_priors)
        self._tau_factor = tuple(float(intrinsic_mu(1.0, s.redshift, self.order))
                                 for s in self.sources)
        if self.intrinsic.mode == "per-source":
            for i, src in enumerate(self.sources):
                if self.aligned:
                    sites.append(_Site(f"lag_mu.{src.name}", "lag_mu", tau_priors[i], None, i))
                else:
                    sites.append(_Site(f"tau.{src.name}", "tau", tau_priors[i], None, i))
        elif self.intrinsic.mode == "hierarchical":
            classes = []
            for src in self.sources:
                cls = self.intrinsic.classes.get(src.name) or src.source_class
                if not cls:
                    raise PriorError(origin, f"intrinsic.classes.{src.name}",
                                     f"source '{src.name}' has no class for the hierarchical "
                                     "intrinsic-lag model: give `class` in its card or "
                                     f"[intrinsic.classes] {src.name} = \"grb\" (or "
                                     "\"agn_flare\", \"pulsar\")")
                classes.append(cls)
            self.source_classes = tuple(classes)
            for cls in dict.fromkeys(classes):
                scale = min(t for t, c in zip(self._tau_scales, classes, strict=True) if c == cls)
                given = self.intrinsic.population.get(cls, {})
                mean = given.get("mean") or Prior("normal", {"loc": 0.0, "scale": scale},
                                                  origin="default",
                                                  key=f"intrinsic.population.{cls}.mean")
                # boundary-avoiding (Chung et al. 2013): with two or three sources per class
                # a half-normal scale puts mass at 0, where the posterior is a funnel in
                # (λ, scale) that NUTS cannot enter without divergences (README)
                spread = given.get("scale") or Prior(
                    "lognormal", {"loc": math.log(0.5 * scale), "scale": 0.5},
                    origin="default", key=f"intrinsic.population.{cls}.scale")
                sites.append(_Site(f"tau_mean.{cls}", "tau_mean", mean, None, -1, cls))
                sites.append(_Site(f"tau_scale.{cls}", "tau_scale", spread, None, -1, cls))
            for i, src in enumerate(self.sources):
                if self.aligned:
                    sites.append(_Site(f"lag_mu.{src.name}", "lag_mu", Prior(
                        "normal", {"loc": 0.0, "scale": self._tau_scales[i]},
                        origin="default", key=f"intrinsic.{src.name}"), None, i, classes[i]))
                else:
                    sites.append(_Site(f"tau_raw.{src.name}", "tau_raw", Prior(
                        "normal", {"loc": 0.0, "scale": 1.0}, origin="default",
                        key=f"intrinsic.{src.name}"), None, i, classes[i]))

        self.sites = tuple(sites)
        if not self.sites:
            raise ValueError("nothing to sample: λ is fixed and no card or nuisance parameter "
                             "has a prior")
        self._sampled_nuisance = tuple(
            tuple(s for s in self.sites if s.role == "nuisance" and s.source == i)
            for i in range(len(self.sources)))
        self._exact = tuple(bool(self._sampled_nuisance[i]) or self._flexible[i] is not None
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
            if s.role == "template_raw":
                dim = f"{src}.basis"
                coords[dim] = np.arange(1, s.size + 1)
            elif s.field == "template.amplitudes":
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
            "intrinsic": {"mode": self.intrinsic.mode,
                          "classes": dict(zip(self.source_names, self.source_classes,
                                              strict=True)) if self.source_classes else {},
                          "order": self.order},
            "templates": {self.sources[i].name: "flexible" for i in range(len(self.sources))
                          if self._flexible[i] is not None},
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
        if self._flexible[i] is not None:
            from bayeslag.sources import GaussianPulses

            centres, width = self._flexible[i]
            model = model._replace(template=GaussianPulses(
                jnp.asarray(centres), jnp.full(centres.shape, width), jnp.ones(centres.shape)))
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
        """Each source's SourceModel with its sampled nuisance fields (and profile) put in."""
        out = []
        for i, model in enumerate(self._card_models):
            for site in self._sampled_nuisance[i]:
                model = apply_field(model, self.sources[i], site.field, values[site.name])
            if self._flexible[i] is not None and values:
                name = self.sources[i].name
                heights = flexible_heights(self._flexible[i][0],
                                           values[f"{name}.template.length_scale"],
                                           values[f"{name}.template.amplitude"],
                                           values[f"{name}.template.log_heights_raw"])
                model = model._replace(template=model.template._replace(amplitudes=heights))
            out.append(model)
        return tuple(out)

    # -- source-intrinsic lags -------------------------------------------------------------

    @property
    def has_intrinsic(self) -> bool:
        """True when source-intrinsic lags τ_S are sampled (``per-source`` or ``hierarchical``)."""
        return self.intrinsic.mode != "none"

    @property
    def tau_names(self) -> tuple[str, ...]:
        """Names ``tau.SOURCE`` of the intrinsic lags (sampled or derived), in source order."""
        return tuple(f"tau.{n}" for n in self.source_names) if self.has_intrinsic else ()

    def taus(self, values: Mapping[str, Any], kappas: Any = None) -> jax.Array:
        """τ_S [s TeV^-I] of each source (S,) from site values (zeros without intrinsic lags).

        Aligned coordinates: τ_S = (μ_S − λκ_S) / f_S with f_S = :func:`intrinsic_mu` (1, z_S)
        (``kappas``: κ_S, default the card values); non-centred hierarchical:
        τ_S = mean_c + scale_c · ε_S, c the class of source S.
        """
        if self.aligned and all(f"lag_mu.{n}" in values for n in self.source_names):
            if kappas is None:
                kappas = self.kappas(values, self.data_kappas())
            lam = self.lam_value(values)
            return jnp.stack([(values[f"lag_mu.{n}"] - lam * kappas[i]) / self._tau_factor[i]
                              for i, n in enumerate(self.source_names)])
        if self.intrinsic.mode == "per-source":
            return jnp.stack([jnp.asarray(values[f"tau.{n}"], dtype=jnp.float64)
                              for n in self.source_names])
        if self.intrinsic.mode == "hierarchical":
            if all(f"tau.{n}" in values for n in self.source_names):
                return jnp.stack([jnp.asarray(values[f"tau.{n}"], dtype=jnp.float64)
                                  for n in self.source_names])
            return jnp.stack([values[f"tau_mean.{c}"] + values[f"tau_scale.{c}"]
                              * values[f"tau_raw.{n}"]
                              for n, c in zip(self.source_names, self.source_classes,
                                              strict=True)])
        return jnp.zeros(len(self.sources))

    def intrinsic_mus(self, values: Mapping[str, Any], kappas: Any = None) -> jax.Array:
        """The intrinsic lag of each source as a propagation μ [s TeV^-I] (S,).

        :func:`bayeslag.physics.intrinsic_mu`: 2 (1+z)^(I+1) τ_S / (I+1), so the total lag of
        source S is that of μ_S = λκ_S + this.
        """
        if not self.has_intrinsic:
            return jnp.zeros(len(self.sources))
        if self.aligned and all(f"lag_mu.{n}" in values for n in self.source_names):
            if kappas is None:
                kappas = self.kappas(values, self.data_kappas())
            lam = self.lam_value(values)
            return jnp.stack([values[f"lag_mu.{n}"] - lam * kappas[i]
                              for i, n in enumerate(self.source_names)])
        z = jnp.asarray([s.redshift for s in self.sources], dtype=jnp.float64)
        return intrinsic_mu(self.taus(values), z, self.order)

    def derived_draws(self, samples: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Draws of the derived intrinsic lags ``tau.SOURCE`` (aligned or non-centred sites).

        ``samples`` holds site draws with any leading shape; nothing for other models.
        """
        if self.aligned:
            lam = np.asarray(self.lam_value(samples))
            if "kappa_star" in samples:
                kappas = np.moveaxis(np.asarray(samples["kappa_star"]), -1, 0)
            else:
                kappas = np.asarray(self.kappas({}, self.data_kappas()))
            return {f"tau.{n}": (np.asarray(samples[f"lag_mu.{n}"]) - lam * kappas[i])
                    / self._tau_factor[i] for i, n in enumerate(self.source_names)}
        if self.intrinsic.mode != "hierarchical" or not self.source_names:
            return {}
        out = {}
        for n, c in zip(self.source_names, self.source_classes, strict=True):
            out[f"tau.{n}"] = (np.asarray(samples[f"tau_mean.{c}"])
                               + np.asarray(samples[f"tau_scale.{c}"])
                               * np.asarray(samples[f"tau_raw.{n}"]))
        return out

    def log_likelihood(self, lam: jax.Array, kappas: jax.Array,
                       models: Sequence[SourceModel], data: ModelData,
                       shifts: jax.Array | None = None) -> jax.Array:
        """Σ_S log L_S = −½ Σ_S L_S(λ κ_S + μ_int,S) (paper eq. realistic_pdf; sum over sources).

        ``shifts`` are the intrinsic lags as μ (:meth:`intrinsic_mus`; zero when omitted).
        Sources whose profile and spectra are fixed use the interpolant of L_S(μ) when ``data``
        carries one (:func:`interpolated_data`), else the exact profile function.
        """
        total = jnp.asarray(0.0)
        interps = data.interpolants
        for i, (events, model) in enumerate(zip(data.events, models, strict=True)):
            mu = lam * kappas[i]
            if shifts is not None:
                mu = mu + shifts[i]
            if self._exact[i]:
                total = total + neg2_log_likelihood_mu(mu, events, model, self.order)
            elif interps is not None and interps[i] is not None:
                total = total + interpolant_value(interps[i], mu)
            else:
                total = total + profile_function(events, model, self.order)(mu)
        return -0.5 * total

    def mu_ranges(self, coverage: float = 1e-7) -> list[tuple[float, float]]:
        """The range of μ_S = λκ_S + μ_int,S [s TeV^-I] each source's likelihood must cover.

        From the priors: λ over its support (a normal prior: the 1e-7 and 1 − 1e-7 quantiles),
        κ_S at the card values, τ_S over its prior's central 1 − 2·``coverage`` mass (the
        hierarchical τ_S = mean + scale · ε with each factor over that range). For
        :func:`interpolated_data`; refused when card parameters are sampled (κ_S varies).
        """
        if self.parameter_sites:
            raise ValueError("the μ interpolant needs fixed card parameters (κ_S fixed); "
                             "use the exact likelihood")

        def span(prior: Prior) -> tuple[float, float]:
            if prior.is_fixed:
                v = float(prior.params["value"])
                return v, v
            lo, hi = prior.support()
            if not (math.isfinite(lo) and math.isfinite(hi)):
                d = prior.scipy()
                lo = max(lo, float(d.ppf(coverage)))
                hi = min(hi, float(d.ppf(1.0 - coverage)))
            return lo, hi

        if self.sign_marginalised:
            lo_gev = self.lambda_prior.params["Lambda_min_GeV"]
            top = float(self.lam_abs_from_log10_scale(jnp.float64(math.log10(lo_gev))))
            lam_lo, lam_hi = -top, top
        else:
            lam_lo, lam_hi = span(self.lambda_prior)
        kappas = np.asarray(self.kappas({}, self.data_kappas()))
        z = np.asarray([s.redshift for s in self.sources])
        factor = np.asarray(intrinsic_mu(1.0, z, self.order))
        eps = float(abs(np.asarray(jax.scipy.special.ndtri(coverage))))
        out = []
        for i in range(len(self.sources)):
            a, b = sorted((lam_lo * kappas[i], lam_hi * kappas[i]))
            if self.intrinsic.mode == "per-source":
                t_lo, t_hi = span(self._tau_priors[i])
            elif self.intrinsic.mode == "hierarchical":
                cls = self.source_classes[i]
                m_lo, m_hi = span(next(s.prior for s in self.sites if s.name ==
                                       f"tau_mean.{cls}"))
                _, s_hi = span(next(s.prior for s in self.sites if s.name ==
                                    f"tau_scale.{cls}"))
                t_lo, t_hi = m_lo - eps * s_hi, m_hi + eps * s_hi
            else:
                t_lo = t_hi = 0.0
            out.append((a + factor[i] * t_lo, b + factor[i] * t_hi))
        return out

    def data_kappas(self) -> ModelData:
        """A ModelData without events holding only κ_* of the sources (for :meth:`kappas`)."""
        z = jnp.asarray([s.redshift for s in self.sources], dtype=jnp.float64)
        offset, basis = kappa_basis(z, self.card, self.cosmo)
        return ModelData((), offset, basis)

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
        import numpyro.distributions as dist

        values: dict[str, Any] = {}
        kappas = None
        for s in self.sites:
            if s.role != "lag_mu":
                values[s.name] = numpyro.sample(s.name, s.distribution())
                continue
            # aligned coordinates: the total lag μ_S = λκ_S + f_S τ_S, τ_S ~ its prior (or the
            # class population N(mean_c, scale_c)), so μ_S | λ ~ N(λκ_S + f_S loc, f_S scale)
            if kappas is None:
                kappas = self.kappas(values, data)
            f = self._tau_factor[s.source]
            base = self.lam_value(values) * kappas[s.source]
            if self.intrinsic.mode == "hierarchical":
                loc, scale = values[f"tau_mean.{s.field}"], values[f"tau_scale.{s.field}"]
            else:
                loc, scale = s.prior.params["loc"], s.prior.params["scale"]
            values[s.name] = numpyro.sample(s.name, dist.Normal(base + f * loc, f * scale))
        kappas = self.kappas(values, data)
        if self.parameter_sites:
            numpyro.deterministic("kappa_star", kappas)
        models = self.source_models(values)
        shifts = self.intrinsic_mus(values, kappas) if self.has_intrinsic else None
        if any(self._fraction_check):
            numpyro.factor("fraction_constraint", self._fraction_penalty(models))
        if self.sign_marginalised:
            lam_abs = self.lam_abs_from_log10_scale(values["log10_Lambda_GeV"])
            numpyro.deterministic("lam_abs", lam_abs)
            both = jax.vmap(lambda lam: self.log_likelihood(lam, kappas, models, data,
                                                            shifts))(
                jnp.stack([lam_abs, -lam_abs]))
            numpyro.deterministic("sign_log_odds", both[0] - both[1])
            numpyro.factor("log_likelihood", jax.nn.logsumexp(both) - math.log(2.0))
        else:
            lam = self.lam_value(values)
            numpyro.factor("log_likelihood", self.log_likelihood(lam, kappas, models, data,
                                                                 shifts))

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
        shifts = self.intrinsic_mus(values, kappas)
        out = []
        for i, (events, model) in enumerate(zip(data.events, models, strict=True)):
            mu = lam * kappas[i] + shifts[i]
            if per == "source" and data.interpolants is not None and \
                    data.interpolants[i] is not None and not self._exact[i]:
                out.append(-0.5 * interpolant_value(data.interpolants[i], mu))
                continue
            logp = per_event_log_density(mu, events, model, jnp.float64(1.0), self.order)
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
        names = [s.name for s in self.sites] + (["lam"] if "lam" in samples else []) + [
            n for n in self.tau_names if n in samples]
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


def interpolated_data(model: LagModel, data: ModelData, *, tol: float = DEFAULT_TOL,
                      ranges: Sequence[tuple[float, float]] | None = None
                      ) -> tuple[ModelData, list[dict[str, Any] | None]]:
    """The model's data with an interpolant of L_S(μ) for every source whose likelihood allows.

    A source qualifies when nothing of it is sampled but lags (no nuisance field, no flexible
    profile): its likelihood depends on λ and τ_S only through μ_S = λκ_S + μ_int,S, tabulated
    on :meth:`LagModel.mu_ranges` to ``tol`` in −2 ln L near the minimum
    (:mod:`bayeslag.numpyro_models.interpolant`). The node arrays are padded to a power of two
    (beyond the range, on the interpolant's wall) so that data sets of the same event shapes
    mostly share one compiled sampler.

    ``ranges`` (per source, [s TeV^-I]) replaces :meth:`LagModel.mu_ranges` — a wider range
    serves every model whose own range it contains (:func:`prepared_data_many`).

    Returns
    -------
    data : ModelData
        With ``interpolants`` set (None for the sources that stay exact).
    info : list
        Per source the interpolant's ``info`` dict (nodes, largest midpoint error) or None.
    """
    ranges = model.mu_ranges() if ranges is None else list(ranges)
    out, infos = [], []
    models = model.source_models({})
    for i, events in enumerate(data.events):
        if model._exact[i]:
            out.append(None)
            infos.append(None)
            continue
        lo, hi = ranges[i]
        if hi - lo <= 0:
            pad = max(abs(lo), 1.0) * 1e-6
            lo, hi = lo - pad, hi + pad
        interp, info = build_interpolant(events, models[i], model.order, lo, hi, tol=tol)
        out.append(_padded(interp))
        infos.append(info)
    return data._replace(interpolants=tuple(out)), infos


#: The choices of how a model's likelihood is evaluated (:func:`prepared_data`).
LIKELIHOODS = ("auto", "exact", "interpolated")


def prepared_data(model: LagModel, data: ModelData, likelihood: str = "auto", *,
                  tol: float = DEFAULT_TOL) -> tuple[ModelData, list[dict[str, Any]] | None]:
    """The data to sample: with the μ interpolant of L_S where ``likelihood`` asks for it.

    Every source whose likelihood depends on the sampled values only through its total lag
    μ_S = λκ_S + μ_int,S (no sampled nuisance field, no flexible profile) can be evaluated on
    the interpolant of :func:`interpolated_data` (error ≤ ``tol`` in −2 ln L near the minimum,
    checked at every node interval), which makes a gradient cost microseconds instead of a
    pass over the events. The exact per-event likelihood stays in use for the pointwise
    (per-event) log-likelihood and for sources that do not qualify.

    Parameters
    ----------
    likelihood : {"auto", "exact", "interpolated"}
        ``auto``: the interpolant wherever the card parameters are fixed (κ_S fixed) and at
        least one source qualifies — λ-only models as well as intrinsic-lag models; the exact
        likelihood otherwise, and where the interpolant cannot be built on the range the
        priors reach (:class:`~bayeslag.numpyro_models.interpolant.InterpolantError`: e.g. a
        log-uniform prior on Λ reaching lags that push every photon out of the window).
        ``interpolated`` forces it (an error where κ_S is sampled); ``exact`` never uses it.

    Returns
    -------
    data, info
        The data (with ``interpolants`` set, or unchanged) and the per-source interpolant
        info (None when exact).
    """
    if not _interpolation_wanted(model, likelihood):
        return data, None
    try:
        return interpolated_data(model, data, tol=tol)
    except InterpolantError:
        if likelihood == "auto":  # a prior reaching lags the data exclude: the exact path
            return data, None
        raise


def prepared_data_many(models: Sequence[LagModel], datas: Sequence[ModelData],
                       likelihood: str = "auto", *, tol: float = DEFAULT_TOL
                       ) -> list[tuple[ModelData, list[dict[str, Any]] | None]]:
    """:func:`prepared_data` for several models (the cards of a comparison), interpolants shared.

    For models of the same sources and source priors each source's interpolant is built once.
    L_S(μ) of a source with everything but the lags fixed does not depend on the card, only
    the μ range each card's λ prior reaches does; so one interpolant per source over the union
    of the models' ranges serves them all (the accuracy check holds on every interval of it).
    Models whose card parameters are sampled, or that the policy leaves exact, get their data
    unchanged. The models must share their sources, order and source priors (else each is
    prepared on its own).
    """
    plans = [(m, d, _interpolation_wanted(m, likelihood)) for m, d in zip(models, datas,
                                                                           strict=True)]
    wanted = [(m, d) for m, d, w in plans if w]
    out: dict[int, tuple[ModelData, Any]] = {}
    if wanted:
        first = wanted[0][0]
        key = (first.source_names, first.order, first._exact,
               repr(first.priors.nuisance), repr(first.priors.templates))
        same = all((m.source_names, m.order, m._exact, repr(m.priors.nuisance),
                    repr(m.priors.templates)) == key for m, _ in wanted)
        if same and len(wanted) > 1:
            spans = [m.mu_ranges() for m, _ in wanted]
            union = [(min(r[i][0] for r in spans), max(r[i][1] for r in spans))
                     for i in range(len(first.source_names))]
            try:
                shared, infos = interpolated_data(first, wanted[0][1], tol=tol, ranges=union)
            except InterpolantError:
                pass  # some card's range cannot be tabulated: each card on its own below
            else:
                for m, d in wanted:
                    out[id(m)] = (d._replace(interpolants=shared.interpolants), infos)
    result = []
    for m, d, w in plans:
        if not w:
            result.append((d, None))
        elif id(m) in out:
            result.append(out[id(m)])
        else:
            result.append(prepared_data(m, d, likelihood, tol=tol))
    return result


def _interpolation_wanted(model: LagModel, likelihood: str) -> bool:
    """The policy of :func:`prepared_data` (errors for what cannot apply)."""
    if likelihood not in LIKELIHOODS:
        raise ValueError(f"likelihood must be one of {', '.join(LIKELIHOODS)}, got "
                         f"{likelihood!r}")
    if likelihood == "exact":
        return False
    if model.parameter_sites:
        if likelihood == "interpolated":
            raise ValueError("--likelihood interpolated needs the card parameters fixed (the "
                             "interpolant is of L_S(μ) at fixed κ_S)")
        return False
    return not (likelihood == "auto" and all(model._exact))


def _padded(interp: Any) -> Any:
    x = np.asarray(interp.nodes)
    y = np.asarray(interp.values)
    d = np.asarray(interp.slopes)
    size = 1 << math.ceil(math.log2(x.size))
    extra = size - x.size
    if extra:
        step = (x[-1] - x[0]) / (x.size - 1)
        xs = x[-1] + step * np.arange(1, extra + 1)
        ys = np.asarray(interpolant_value(interp, jnp.asarray(xs)))
        ds = np.asarray(jax.vmap(jax.grad(lambda m: interpolant_value(interp, m)))(
            jnp.asarray(xs)))
        x, y, d = np.concatenate([x, xs]), np.concatenate([y, ys]), np.concatenate([d, ds])
    return type(interp)(jnp.asarray(x), jnp.asarray(y), jnp.asarray(d))


def model_data(model: LagModel, events: Sequence[EventData] | EventData) -> ModelData:
    """Same as ``model.data(events)``."""
    return model.data(events)
