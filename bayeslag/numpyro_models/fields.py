"""Per-source nuisance fields (what a prior file may sample) and the default λ prior."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayeslag.cards import DispersionCard
from bayeslag.likelihood import mu_range
from bayeslag.physics import DEFAULT_COSMOLOGY, Cosmology, intrinsic_mu, kappa_basis
from bayeslag.priors import Prior, PriorError
from bayeslag.sources import (
    AsymmetricGaussianPulses,
    GaussianPulses,
    PowerLawCutoff,
    PowerLawDecay,
    SourceCard,
    SourceModel,
    load_source,
)

__all__ = ["Field", "apply_field", "check_support", "default_intrinsic_scale",
           "default_lambda_prior", "nuisance_fields"]


@dataclass(frozen=True)
class Field:
    """A nuisance field of a source card: its length (None: scalar) and its constraint."""

    size: int | None
    constraint: str  # "real", "positive" or "unit"
    note: str


def nuisance_fields(source: SourceCard | str | Path) -> dict[str, Field]:
    """The fields of a source card that can carry a prior, with length and constraint.

    ``template.amplitudes`` are the peak heights of pulses 2..K relative to the first, whose
    height stays at its card value: the likelihood only depends on ratios (the template is
    normalised by N_s), so a common scale is not identifiable.
    """
    card = load_source(source)
    out: dict[str, Field] = {}
    t = card.template
    if isinstance(t, GaussianPulses | AsymmetricGaussianPulses):
        k = len(t.amplitudes)
        if isinstance(t, GaussianPulses):
            out["template.means"] = Field(k, "real", "pulse centres [s]")
            out["template.sigmas"] = Field(k, "positive", "pulse widths [s]")
        else:
            out["template.peaks"] = Field(k, "real", "pulse peaks [s]")
            out["template.sigma_rise"] = Field(k, "positive", "rise widths [s]")
            out["template.sigma_decay"] = Field(k, "positive", "decay widths [s]")
        if k > 1:
            out["template.amplitudes"] = Field(k - 1, "positive",
                                                "peak heights of pulses 2..K / the first's")
    elif isinstance(t, PowerLawDecay):
        out["template.index"] = Field(None, "real", "decay index α of C(t) = t^-α")
        out["template.t_start"] = Field(None, "positive", "start of the emission [s]")
    out["spectrum.index"] = Field(None, "real", "photon index of the signal spectrum")
    if isinstance(card.spectrum, PowerLawCutoff):
        out["spectrum.e_cut"] = Field(None, "positive", "cutoff energy [TeV]")
    for name, _, spec in card.backgrounds:
        out[f"backgrounds.{name}.fraction"] = Field(None, "unit", "fraction of the events")
        out[f"backgrounds.{name}.index"] = Field(None, "real", "photon index")
        if isinstance(spec, PowerLawCutoff):
            out[f"backgrounds.{name}.e_cut"] = Field(None, "positive", "cutoff energy [TeV]")
    return out


def check_support(prior: Prior, constraint: str, what: str) -> None:
    """Check that a nuisance prior's support lies in its field's domain.

    Parameters
    ----------
    prior : Prior
        The prior (or fixed value) given for the field.
    constraint : str
        The field's domain: ``"positive"`` (values > 0; a sampled prior may reach 0),
        ``"unit"`` (values in (0, 1); a sampled prior may reach the ends); any other constraint
        is not checked.
    what : str
        Name of the field for the message (``source.field``).

    Raises
    ------
    PriorError
        When the prior allows values outside the domain; the message names the priors that fit.
    """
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


def apply_field(model: SourceModel, card: SourceCard, name: str, value: Any) -> SourceModel:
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


#: The largest phase shift of a pulsar's highest-energy photons inside the default λ prior.
PULSAR_MAX_PHASE_SHIFT = 0.5


def _span(source: SourceCard, span: float) -> float:
    """``span`` window lengths, or fewer at a pulsar (half a period at the top energy)."""
    spec = getattr(source, "pulsar", None)
    if spec is None:
        return span
    window_phase = float(source.t_max - source.t_min) * spec.frequency
    return min(span, PULSAR_MAX_PHASE_SHIFT / window_phase)


def default_lambda_prior(card: DispersionCard, sources: Sequence[SourceCard],
                         cosmo: Cosmology = DEFAULT_COSMOLOGY, span: float = 4.0) -> Prior:
    """Default uniform λ prior, the frequentist scan range (from the cards only, not the data).

    Uniform on ±span × the lag that moves the highest-energy photons of the most constraining
    source by one window length. At a pulsar the lag of the highest-energy photons is capped
    at half a period (:data:`PULSAR_MAX_PHASE_SHIFT`): beyond it the periodic pulse makes
    the likelihood rugged (photons re-enter the pulse a period later, different periods at
    different energies) and NUTS chains stick in its local modes (measured on a 3000-event
    card with a full-period window and the 4-window rule: R̂ 1.83, the pooled 68 %
    interval [−2.19e5, −0.79e5] s/TeV, while the profile's 95 % interval is 360 s/TeV wide).
    """
    offset, basis = kappa_basis(jnp.asarray([s.redshift for s in sources]), card, cosmo)
    kappa = np.asarray(offset + basis @ jnp.asarray(card.defaults, dtype=jnp.float64))
    widths = [_span(s, span) * mu_range(s, card.order) / abs(float(k))
              for s, k in zip(sources, kappa, strict=True) if float(k) != 0.0]
    if not widths:
        raise ValueError(f"κ_* = 0 for every source under {card.name}: give a λ prior")
    w = float(f"{min(widths):.3g}")
    return Prior("uniform", {"low": -w, "high": w}, origin="default",
                 key="lambda")


def default_intrinsic_scale(source: SourceCard, order: int) -> float:
    """The scale of the default intrinsic-lag priors of a source [s TeV^-I, source frame].

    The τ_S whose lag moves the source's highest-energy photons by one window length (as the
    default λ prior is built from the lag that does so): ``mu_range / intrinsic_mu(1, z)``,
    rounded to 3 significant digits. Per-source default: τ_S ~ normal(0, this); hierarchical
    default for a class c: mean_c ~ normal(0, T_c), scale_c ~ lognormal(log(T_c/2), 0.5), T_c the
    smallest
    of these over the class's sources.
    """
    value = mu_range(source, order) / float(intrinsic_mu(1.0, source.redshift, order))
    return float(f"{value:.3g}")
