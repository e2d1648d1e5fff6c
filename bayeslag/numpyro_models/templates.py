"""Sampled emission profiles: default priors for a card's template, and the flexible profile.

``[template.SOURCE] kind = "sampled"`` samples every parameter of the card's template with the
defaults of :func:`sampled_template_priors` (explicit ``[nuisance.SOURCE]`` priors win).

``kind = "flexible"`` replaces the card's profile by K Gaussian basis functions on a uniform
grid over the window (centres c_k = t_min + k h, k = 0..K−1, h = (t_max − t_min)/(K − 1), widths
h) whose log heights f = log a_k have a Gaussian-process prior: f = L ε with ε ~ N(0, I_K) and
L the Cholesky factor of A² exp(−(c_i − c_j)² / 2ℓ²) + 1e-8 δ_ij (non-centred). The profile is
a :class:`bayeslag.sources.GaussianPulses`, so the likelihood normalises it exactly over the
window for every lag (closed-form time integrals), as it does the card's pulses. Hyperpriors:
length scale ℓ ~ lognormal(log 3h, 0.5) [s] and A ~ halfnormal(2) unless the table gives them.
"""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayeslag.priors import Prior, TemplateConfig
from bayeslag.sources import (
    AsymmetricGaussianPulses,
    GaussianPulses,
    PowerLawDecay,
    SourceCard,
)

__all__ = ["flexible_basis", "flexible_heights", "flexible_hyperpriors",
           "sampled_template_priors"]

_JITTER = 1e-8


def sampled_template_priors(card: SourceCard, origin: str) -> dict[str, Prior]:
    """Default priors on every template field of a card (``kind = "sampled"``).

    Pulses: centres normal(card, card width / 2), widths lognormal(log card, 0.3), heights of
    pulses 2..K lognormal(log card ratio, 0.5); power-law decay: index normal(card, 0.2), start
    lognormal(log card, 0.2). Tabulated and smoothed-blocks profiles have no parameters of this
    kind: use ``kind = "flexible"`` for them.
    """
    t = card.template
    where = f"template.{card.name}"

    def p(kind: str, **params: Any) -> Prior:
        # one pulse: scalar parameters (a scalar site); several: vectors
        params = {k: (float(np.asarray(v).reshape(-1)[0]) if np.size(v) == 1 else
                      tuple(float(x) for x in np.asarray(v).reshape(-1)))
                  for k, v in params.items()}
        return Prior(kind, params, origin=origin, key=where)

    if isinstance(t, GaussianPulses | AsymmetricGaussianPulses):
        amp = np.asarray(t.amplitudes, np.float64)
        if isinstance(t, GaussianPulses):
            out = {"template.means": p("normal", loc=tuple(t.means),
                                       scale=tuple(0.5 * np.asarray(t.sigmas))),
                   "template.sigmas": p("lognormal", loc=tuple(np.log(t.sigmas)), scale=0.3)}
        else:
            width = np.minimum(t.sigma_rise, t.sigma_decay)
            out = {"template.peaks": p("normal", loc=tuple(t.peaks), scale=tuple(0.5 * width)),
                   "template.sigma_rise": p("lognormal", loc=tuple(np.log(t.sigma_rise)),
                                            scale=0.3),
                   "template.sigma_decay": p("lognormal", loc=tuple(np.log(t.sigma_decay)),
                                             scale=0.3)}
        if amp.size > 1:
            out["template.amplitudes"] = p("lognormal", loc=tuple(np.log(amp[1:] / amp[0])),
                                           scale=0.5)
        return out
    if isinstance(t, PowerLawDecay):
        return {"template.index": p("normal", loc=float(t.index), scale=0.2),
                "template.t_start": p("lognormal", loc=math.log(float(t.t_start)), scale=0.2)}
    raise ValueError(f"{origin}: [template.{card.name}] kind = \"sampled\": the "
                     f"{card.template_kind} profile of source '{card.name}' has no pulse "
                     "parameters to sample; use kind = \"flexible\"")


def flexible_basis(card: SourceCard, num_basis: int) -> tuple[np.ndarray, float]:
    """Centres [s] of the basis functions and their common width h [s] (= the spacing)."""
    centres = np.linspace(card.t_min, card.t_max, num_basis)
    return centres, float(centres[1] - centres[0])


def flexible_hyperpriors(card: SourceCard, config: TemplateConfig, origin: str
                         ) -> dict[str, Prior]:
    """The length-scale and amplitude priors of a flexible profile (given or default)."""
    _, h = flexible_basis(card, config.num_basis)
    where = f"template.{card.name}"
    return {
        "length_scale": config.length_scale or Prior(
            "lognormal", {"loc": math.log(3.0 * h), "scale": 0.5}, origin=origin,
            key=f"{where}.length_scale"),
        "amplitude": config.amplitude or Prior("halfnormal", {"scale": 2.0}, origin=origin,
                                               key=f"{where}.amplitude"),
    }


def flexible_heights(centres: Any, length_scale: Any, amplitude: Any, raw: Any) -> Any:
    """Heights a_k = exp(f_k), f = L ε of the flexible profile (jnp; non-centred GP)."""
    c = jnp.asarray(centres, dtype=jnp.float64)
    diff = (c[:, None] - c[None, :]) / length_scale
    cov = amplitude ** 2 * jnp.exp(-0.5 * diff * diff) + _JITTER * jnp.eye(c.shape[0])
    chol = jnp.linalg.cholesky(cov)
    return jnp.exp(chol @ jnp.asarray(raw, dtype=jnp.float64))
