"""The unbinned likelihood of the paper (eq. realistic_pdf) with exact normalisation.

Per event with time t [s] and energy E [TeV] inside the window [t_min, t_max] × [E_min, E_max]:

    p(t, E | λ) = w_s · Γ_s(E) · C(t − Δt(E)) / N_s(λ) + Σ_k w_k · Γ_k(E) / (t_max − t_min)

with Γ normalised spectra, C the (unnormalised) emission-time template, Δt(E) from
:func:`bayeslag.physics.delay` and

    N_s(λ) = ∫ Γ_s(E) · [A(t_max − Δt(E)) − A(t_min − Δt(E))] dE,   A(t) = ∫_{-∞}^t C,

where the time integral is the template's exact closed form and the energy integral a composite
Gauss–Legendre rule in log E whose panels are split wherever a feature of the template (a pulse
centre and its ±1.5/3/6 σ points, a power-law start, a table edge) crosses a window edge; this
keeps 1e-10 relative accuracy even when the lag pushes most of a pulse out of the window.

The likelihood depends on λ and the redshift only through μ = λ · κ_*(z) [s TeV^-I], so the
``*_mu`` functions are the primitives (one per source, model-independent) and the λ functions
wrap them. L_S = −2 Σ log p; sources combine by summing L_S. Everything is jnp: jit-able,
differentiable in every argument (λ, the template, spectra and fractions of the SourceModel
pytree) and vectorised with vmap over λ grids and padded batches of data sets.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.registry import card_matches
from bayeslag.physics import delay
from bayeslag.sources import (
    AsymmetricGaussianPulses,
    GaussianPulses,
    PowerLawDecay,
    SmoothedBlocks,
    SourceCard,
    SourceModel,
    Tabulated,
)

__all__ = [
    "EventData",
    "combined_neg2_log_likelihood",
    "log_density",
    "log_density_mu",
    "neg2_log_likelihood",
    "neg2_log_likelihood_mu",
    "signal_normalisation",
    "template_log_density",
]

_NODES_PER_PANEL = 16
_BASE_PANELS = 4
_GAUSS_FEATURES = (-6.0, -3.0, -1.5, 0.0, 1.5, 3.0, 6.0)
_POWER_FEATURES = tuple(2.0 ** k for k in range(0, 12))


class EventData(NamedTuple):
    """Padded event arrays for the likelihood (a pytree); shapes (..., N).

    Attributes
    ----------
    time : array [s]
    energy : array [TeV]
    mask : array bool
        False for padding; padded entries must hold finite in-window values.
    """

    time: Any
    energy: Any
    mask: Any

    @property
    def num_events(self) -> jax.Array:
        """Number of real (unmasked) events, shape (...): ``mask`` summed over its last axis."""
        return jnp.sum(self.mask, axis=-1)


# ----------------------------------------------------------------------------------------------
# template log densities and features (dispatch on the template's pytree type; static)


def template_log_density(template: Any, t: jax.Array) -> jax.Array:
    """The template's log density log C(t).

    Computed in log space so that far tails stay finite (−inf only where C = 0).
    """
    t = jnp.asarray(t, dtype=jnp.float64)
    if isinstance(template, GaussianPulses):
        mu, sig, amp = (jnp.asarray(x, dtype=jnp.float64) for x in template)
        z = (t[..., None] - mu) / sig
        return jax.nn.logsumexp(jnp.log(amp) - 0.5 * z * z, axis=-1)
    if isinstance(template, AsymmetricGaussianPulses):
        p, sr, sd, amp = (jnp.asarray(x, dtype=jnp.float64) for x in template)
        d = t[..., None] - p
        z = d / jnp.where(d < 0.0, sr, sd)
        return jax.nn.logsumexp(jnp.log(amp) - 0.5 * z * z, axis=-1)
    if isinstance(template, PowerLawDecay):
        idx = jnp.asarray(template.index, dtype=jnp.float64)
        start = jnp.asarray(template.t_start, dtype=jnp.float64)
        on = t >= start
        return jnp.where(on, -idx * jnp.log(jnp.where(on, t, start)), -jnp.inf)
    if isinstance(template, Tabulated):
        dens = template.density(t)
        return jnp.where(dens > 0, jnp.log(jnp.where(dens > 0, dens, 1.0)), -jnp.inf)
    if isinstance(template, SmoothedBlocks):
        return template.log_density(t)
    raise TypeError(f"unknown template type {type(template).__name__}")


def template_density(template: Any, t: jax.Array) -> jax.Array:
    """The template's density C(t) for the likelihood's hot loop.

    For pulse templates an unrolled sum over the K pulses (one fused elementwise loop per pulse
    vectorises far better than a (N, K) array reduced over its short last axis); other templates
    use their own ``density``.
    """
    if isinstance(template, GaussianPulses | AsymmetricGaussianPulses):
        t = jnp.asarray(t, dtype=jnp.float64)
        if isinstance(template, GaussianPulses):
            centre, amp = (jnp.asarray(x, dtype=jnp.float64) for x in
                           (template.means, template.amplitudes))
            inv_rise = inv_decay = 1.0 / jnp.asarray(template.sigmas, dtype=jnp.float64)
        else:
            centre, amp = (jnp.asarray(x, dtype=jnp.float64) for x in
                           (template.peaks, template.amplitudes))
            inv_rise = 1.0 / jnp.asarray(template.sigma_rise, dtype=jnp.float64)
            inv_decay = 1.0 / jnp.asarray(template.sigma_decay, dtype=jnp.float64)
        symmetric = isinstance(template, GaussianPulses)
        total = jnp.zeros_like(t)
        for k in range(centre.shape[0]):
            d = t - centre[k]
            z = d * inv_rise[k] if symmetric else d * jnp.where(d < 0, inv_rise[k], inv_decay[k])
            total = total + amp[k] * jnp.exp(-0.5 * z * z)
        return total
    return template.density(t)


def _template_features(template: Any) -> jax.Array:
    """Characteristic times of a template [s] where its antiderivative bends."""
    if isinstance(template, GaussianPulses):
        mu = jnp.asarray(template.means, dtype=jnp.float64)
        sig = jnp.asarray(template.sigmas, dtype=jnp.float64)
        k = jnp.asarray(_GAUSS_FEATURES)
        return (mu[:, None] + sig[:, None] * k).reshape(-1)
    if isinstance(template, AsymmetricGaussianPulses):
        p = jnp.asarray(template.peaks, dtype=jnp.float64)
        sr = jnp.asarray(template.sigma_rise, dtype=jnp.float64)
        sd = jnp.asarray(template.sigma_decay, dtype=jnp.float64)
        k = jnp.asarray(_GAUSS_FEATURES)
        return (p[:, None] + jnp.where(k < 0, sr[:, None], sd[:, None]) * k).reshape(-1)
    if isinstance(template, PowerLawDecay):
        return jnp.asarray(template.t_start, dtype=jnp.float64) * jnp.asarray(_POWER_FEATURES)
    if isinstance(template, Tabulated):
        return jnp.asarray(template.edges, dtype=jnp.float64)
    if isinstance(template, SmoothedBlocks):  # a smoothed step bends within ±4 widths
        edges = jnp.asarray(template.edges, dtype=jnp.float64)
        s = jnp.asarray(template.smoothing, dtype=jnp.float64)
        return (edges[:, None] + s * jnp.asarray((-4.0, -1.5, 0.0, 1.5, 4.0))).reshape(-1)
    raise TypeError(f"unknown template type {type(template).__name__}")


# ----------------------------------------------------------------------------------------------
# normalisation


def _gl(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(n)


def mu_range(source: Any, order: int) -> float:
    """The lag μ = λκ [s TeV^-I] that moves the highest-energy photons by one window length.

    ``source`` is a source card or model (anything with ``t_min``, ``t_max``, ``e_max`` and
    ``e_ref``); this is the scale of the frequentist scan and of the default λ prior.
    """
    lever = float(delay(float(source.e_max), 1.0, 1.0, order, float(source.e_ref)))
    return float(source.t_max - source.t_min) / abs(lever)


def _sorted_small(x: jax.Array) -> jax.Array:
    """``x`` (short, 1-D) in increasing order, the values of :func:`jnp.sort`, without a sort.

    Each element's rank is counted from pairwise comparisons (ties by position) and the
    elements are scattered to their ranks. XLA's CPU sort with its built-in comparator cannot
    be serialised (jaxlib 0.12: "`LessThan` is not serializable"), which the command line's
    stored executables need (:mod:`bayeslag._internal.exported`); for the ~20 panel edges of
    :func:`signal_normalisation` the comparisons cost less than a call of the sort.
    """
    idx = jnp.arange(x.shape[0])
    before = (x[None, :] < x[:, None]) | ((x[None, :] == x[:, None])
                                         & (idx[None, :] < idx[:, None]))
    rank = jnp.sum(before, axis=1)
    return jnp.zeros_like(x).at[rank].set(x)


def signal_normalisation(mu: jax.Array, source: SourceModel, order: int,
                         nodes_per_panel: int = _NODES_PER_PANEL) -> jax.Array:
    """N_s(μ) = ∫∫_window Γ_s(E) C(t − Δt(E)) dt dE with μ = λ κ_*(z) [s TeV^-I].

    The time integral is exact; the energy integral is composite Gauss–Legendre in log E with
    panel edges at the energies where template features cross the window edges.
    """
    mu = jnp.asarray(mu, dtype=jnp.float64)
    e_min = jnp.asarray(source.e_min, dtype=jnp.float64)
    e_max = jnp.asarray(source.e_max, dtype=jnp.float64)
    e_ref = jnp.asarray(source.e_ref, dtype=jnp.float64)
    v_min, v_max = jnp.log(e_min), jnp.log(e_max)
    # energies where t_edge − Δt(E) = τ for each feature τ and window edge: E^I = (t_e − τ)/c
    # + E_ref^I with c = μ (I+1)/2 (the delay of physics.delay with λκ = μ).
    c = delay(1.0, mu, 1.0, order, 0.0)  # μ (I+1)/2
    feats = _template_features(source.template)
    edges = jnp.stack([jnp.asarray(source.t_min, jnp.float64),
                       jnp.asarray(source.t_max, jnp.float64)])
    shift = (edges[:, None] - feats[None, :]).reshape(-1)
    c_safe = jnp.where(c == 0.0, 1.0, c)
    rhs = shift / c_safe + e_ref ** order
    ok = (c != 0.0) & (rhs > 0.0)
    v_feat = jnp.where(ok, jnp.log(jnp.where(ok, rhs, 1.0)) / order, v_min)
    v_feat = jnp.clip(v_feat, v_min, v_max)
    base = v_min + (v_max - v_min) * jnp.linspace(0.0, 1.0, _BASE_PANELS + 1)
    points = _sorted_small(jnp.concatenate([base, v_feat]))
    lo, hi = points[:-1], points[1:]
    x, w = _gl(nodes_per_panel)
    half = 0.5 * (hi - lo)[:, None]
    v = lo[:, None] + half * (1.0 + x)
    energy = jnp.exp(v)
    weight = half * w * energy  # dE = E dv
    dt_s = delay(energy, mu, 1.0, order, e_ref)
    t_min = jnp.asarray(source.t_min, jnp.float64)
    t_max = jnp.asarray(source.t_max, jnp.float64)
    mass = source.template.integral(t_min - dt_s, t_max - dt_s)
    return jnp.sum(weight * source.spectrum.pdf(energy) * mass)


# ----------------------------------------------------------------------------------------------
# densities and likelihoods


def log_density_mu(time: jax.Array, energy: jax.Array, mu: jax.Array, source: SourceModel,
                   order: int, log_norm: jax.Array | None = None) -> jax.Array:
    """Log density log p(t, E | μ) per event (paper eq. realistic_pdf), μ = λ κ_*(z) [s TeV^-I].

    With background components the mixture is summed in linear space (the background term
    bounds p from below, so an underflowing pulse tail only leaves the correct background
    value); without background, log C is computed in log space so far tails stay finite.

    Parameters
    ----------
    time : array [s]
    energy : array [TeV]
    mu : float [s TeV^-I]
    source : SourceModel
    order : int (static)
    log_norm : optional precomputed log N_s(μ)
    """
    if log_norm is None:
        log_norm = jnp.log(signal_normalisation(mu, source, order))
    time = jnp.asarray(time, dtype=jnp.float64)
    energy = jnp.asarray(energy, dtype=jnp.float64)
    shifted = time - delay(energy, mu, 1.0, order, source.e_ref)
    # N_s(μ) underflowing to 0: the lag moves the whole emission out of the window, where
    # log C − log N_s would be a finite number minus −∞ (+∞); no event can then be signal
    gone = log_norm == -jnp.inf
    if not source.background_spectra:
        logp = (jnp.log(source.signal_fraction) + source.spectrum.log_pdf(energy)
                + template_log_density(source.template, shifted) - log_norm)
        return jnp.where(gone, -jnp.inf, logp)
    safe = jnp.where(gone, 0.0, log_norm)
    signal = (source.signal_fraction * jnp.exp(source.spectrum.log_pdf(energy) - safe)
              * template_density(source.template, shifted))
    return jnp.log(jnp.where(gone, 0.0, signal) + background_density(energy, source))


def background_density(energy: jax.Array, source: SourceModel) -> jax.Array:
    """Σ_k w_k Γ_k(E) / (t_max − t_min) [s^-1 TeV^-1] (flat in time)."""
    fractions = jnp.asarray(source.background_fractions, dtype=jnp.float64).reshape(-1)
    total = jnp.zeros_like(jnp.asarray(energy, dtype=jnp.float64))
    for k, spec in enumerate(source.background_spectra):
        total = total + fractions[k] * spec.pdf(energy)
    return total / source.duration


def log_density(time: jax.Array, energy: jax.Array, lam: jax.Array, kappa: jax.Array,
                source: SourceModel, order: int) -> jax.Array:
    """Log density log p(t, E | λ) per event for a source at κ_*(z) = ``kappa`` (λ in s TeV^-I)."""
    return log_density_mu(time, energy, lam * kappa, source, order)


def _sanitise(data: EventData, source: SourceModel) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Replace padded entries by an in-window point so that no NaN reaches the gradient."""
    mask = jnp.asarray(data.mask, dtype=bool)
    t = jnp.where(mask, data.time, 0.5 * (source.t_min + source.t_max))
    e = jnp.where(mask, data.energy, source.e_min)
    return t, e, mask


def neg2_log_likelihood_mu(mu: jax.Array, data: EventData, source: SourceModel,
                           order: int) -> jax.Array:
    """L_S(μ) = −2 Σ_i log p(t_i, E_i | μ) over the unmasked events of one source."""
    t, e, mask = _sanitise(data, source)
    logp = log_density_mu(t, e, mu, source, order)
    return -2.0 * jnp.sum(jnp.where(mask, logp, 0.0), axis=-1)


def per_event_log_density(lam: jax.Array, data: EventData, source: SourceModel,
                          kappa: jax.Array, order: int) -> jax.Array:
    """Log density log p per event, padded entries set to 0 (for ArviZ's log_likelihood group)."""
    t, e, mask = _sanitise(data, source)
    return jnp.where(mask, log_density_mu(t, e, lam * kappa, source, order), 0.0)


def neg2_log_likelihood(lam: jax.Array, data: EventData, source: SourceModel,
                        kappa: jax.Array, order: int) -> jax.Array:
    """L_S(λ) = −2 Σ_i log p(t_i, E_i | λ) for one source at κ_*(z) = ``kappa``."""
    return neg2_log_likelihood_mu(lam * kappa, data, source, order)


def combined_neg2_log_likelihood(lam: jax.Array, datas: Sequence[EventData],
                                 sources: Sequence[SourceModel], kappas: Sequence[jax.Array],
                                 order: int) -> jax.Array:
    """L_comb(λ) = Σ_S L_S(λ) over sources (paper sec. III.B)."""
    total = jnp.asarray(0.0)
    for data, source, kappa in zip(datas, sources, kappas, strict=True):
        total = total + neg2_log_likelihood(lam, data, source, kappa, order)
    return total


def profile_function(data: EventData, source: SourceModel, order: int):
    """The function μ ↦ L_S(μ) with every λ-independent per-event factor precomputed.

    Same value as :func:`neg2_log_likelihood_mu`; the fast path of the frequentist scans, where
    only λ varies.
    """
    t, e, mask = _sanitise(data, source)
    lever = delay(e, 1.0, 1.0, order, source.e_ref)  # Δt = μ · lever
    log_spec = source.spectrum.log_pdf(e)
    if source.background_spectra:
        spec = source.signal_fraction * jnp.exp(log_spec)
        bkg = background_density(e, source)

        def f(mu):
            norm = signal_normalisation(mu, source, order)
            gone = norm == 0.0  # the emission is out of the window (see log_density_mu)
            sig = spec / jnp.where(gone, 1.0, norm) * template_density(source.template,
                                                                     t - mu * lever)
            p = jnp.where(gone, 0.0, sig) + bkg
            return -2.0 * jnp.sum(jnp.where(mask, jnp.log(p), 0.0), axis=-1)
    else:
        const = jnp.log(source.signal_fraction) + log_spec

        def f(mu):
            log_norm = jnp.log(signal_normalisation(mu, source, order))
            logp = const + template_log_density(source.template, t - mu * lever) - log_norm
            logp = jnp.where(log_norm == -jnp.inf, -jnp.inf, logp)  # see log_density_mu
            return -2.0 * jnp.sum(jnp.where(mask, logp, 0.0), axis=-1)

    return f


# ----------------------------------------------------------------------------------------------
# from event lists to EventData


class EventSourceMismatch(ValueError):
    """Events that do not belong to the source card they are analysed with."""


def event_data(events: Any, source: SourceCard, *, on_outside: str = "raise",
               pad_to: int | None = None) -> EventData:
    """EventData of one :class:`bayeslag.events.EventList` for a source card.

    Checks that the list belongs to the card (``meta.source``, when set, must be the card's
    name) and that every selected event lies inside the card's window; ``on_outside='drop'``
    removes outside events explicitly instead of raising. ``pad_to`` pads with a mask.
    """
    from bayeslag.events import EventList

    if not isinstance(events, EventList):
        raise TypeError(f"expected an EventList, got {type(events).__name__}")
    src = getattr(events.meta, "source", "")
    if src and not card_matches(source, src):
        raise EventSourceMismatch(
            f"events of source '{src}' ({events.meta.origin or 'events'}) cannot be analysed "
            f"with the source card '{source.name}'; pass the matching --source")
    sel = events.selected() if events.mask is not None else events
    t = np.asarray(sel.time, dtype=np.float64)
    e = np.asarray(sel.energy, dtype=np.float64)
    inside = (t >= source.t_min) & (t <= source.t_max) & (e >= source.e_min) & (e <= source.e_max)
    n_out = int(np.sum(~inside))
    if n_out:
        if on_outside != "drop":
            raise EventSourceMismatch(
                f"{n_out} of {t.size} events lie outside the window of source '{source.name}' "
                f"(t in [{source.t_min:g}, {source.t_max:g}] s, E in [{source.e_min:g}, "
                f"{source.e_max:g}] TeV); select them first or use on_outside='drop'")
        t, e = t[inside], e[inside]
    if t.size == 0:
        raise EventSourceMismatch(f"no events inside the window of source '{source.name}'")
    n = t.size if pad_to is None else int(pad_to)
    if n < t.size:
        raise ValueError(f"pad_to={n} is smaller than the number of events {t.size}")
    mask = np.zeros(n, dtype=bool)
    mask[: t.size] = True
    tp = np.full(n, 0.5 * (source.t_min + source.t_max))
    ep = np.full(n, source.e_min)
    tp[: t.size], ep[: t.size] = t, e
    return EventData(jnp.asarray(tp), jnp.asarray(ep), jnp.asarray(mask))


def batch_event_data(batch: Any) -> EventData:
    """EventData (R, N) of a :class:`bayeslag.simulate.SimulatedBatch` (padded, masked)."""
    return EventData(jnp.asarray(batch.time), jnp.asarray(batch.energy),
                     jnp.asarray(batch.mask))
