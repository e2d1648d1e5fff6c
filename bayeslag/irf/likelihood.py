"""The unbinned lag likelihood with the instrument response (PHYSICS.md, *Instrument response*).

The lag acts on the true energy E; a photon is recorded at the reconstructed energy E'. Per
event (t, E') inside the window [t_min, t_max] × [E'_min, E'_max] (time restricted to the
exposure segments, i.e. the good-time intervals):

    p(t, E' | μ) = w_s S(t, E'; μ) / N_s(μ) + Σ_b w_b g_b(E') ℓ(t) / T_live

    S(t, E'; μ) = ∫ dE Γ(E) A(E, t) ℓ(t) D(E' | E) C(t − μ x(E)),   x(E) = (I+1)/2 (E^I − E_ref^I)
    N_s(μ) = Σ_k q_k Γ(E_k) Σ_j A_j(E_k) ℓ_j R_j(E_k) [C_int(hi_j − μ x_k) − C_int(lo_j − μ x_k)]

with A_j, ℓ_j and D_j constant in segment j (:mod:`bayeslag.irf.exposure`), R_j(E) =
∫_{E'min}^{E'max} D_j(E' | E) dE', (E_k, q_k) the true-energy quadrature (composite
Gauss–Legendre in log E on [E_true_min, E_true_max]) and the time integrals exact (the
template's closed form). S uses the same nodes, so p integrates to one over the window up to
the accuracy of that one rule (tests/irf/test_irf.py).

Background choice: each background is a rate flat in *live* time inside the segments (ℓ(t) /
T_live, T_live = Σ_j ℓ_j (hi_j − lo_j), zero outside GTIs) with a spectrum g_b given in
reconstructed energy (the card's background spectra, normalised on the E' window), i.e. the
hadron rate does not follow the zenith.

δ dispersion (``edisp=None``): E' = E, the nodes span the reconstructed window and
S = Γ(E') A(E', t) ℓ(t) C(t − μ x(E')); with a constant exposure this is exactly
:mod:`bayeslag.likelihood`.

Per event the λ-independent factors are precomputed in :class:`IRFData`: a set of M lever
values L_im = x(E_im) and weights W_im ≥ 0 with S_i(μ) = Σ_m W_im C(t_i − μ L_im). With
``event_nodes=None`` these are all K true-energy nodes (W_ik = q_k Γ(E_k) A_jk ℓ_j D(E'_i|E_k));
with ``event_nodes=n`` an n-point Gauss rule is built per event for the measure W_ik on the
levers (Stieltjes procedure + Golub–Welsch), exact for polynomials of degree 2n − 1 in x: the
template varies on a time scale σ_t, the measure spreads μ x over ~μ σ_x, and the rule's error
is negligible while μ σ_x ≪ σ_t (validated against the full rule in the tests). Everything is
jnp: jit-able, vmap-able over μ and differentiable.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag.irf.dl3 import read_run_irfs
from bayeslag.irf.exposure import (
    ExposureModel,
    exposure_from_runs,
    log_gauss_legendre,
)
from bayeslag.likelihood import template_density, template_log_density
from bayeslag.physics import delay
from bayeslag.sources import SourceCard, load_source
from bayeslag.sources.numerics import as_arrays

__all__ = [
    "IRFData",
    "IRFSource",
    "IRFSourceModel",
    "clip_exposure",
    "irf_event_data",
    "irf_log_density_mu",
    "irf_neg2_log_likelihood_mu",
    "irf_profile_function",
    "irf_signal_normalisation",
    "irf_signal_normalisation_segments",
    "irf_source",
    "irf_source_from_exposure",
    "segment_edge_weights",
]


class IRFError(ValueError):
    """Bad input to the IRF likelihood builders."""


class IRFSourceModel(NamedTuple):
    """The source with its instrument response as a pytree of float64 arrays.

    Attributes
    ----------
    template : emission-time template C(t)
    spectrum : true-energy spectrum Γ(E), normalised on [E_true_min, E_true_max]
    background_spectra : tuple of spectra g_b(E') on the reconstructed window
    background_fractions : array (B,)
    seg_lo, seg_hi : array (J,) [s]
    seg_live : array (J,)
        Live-time fractions ℓ_j.
    exposure : array (J, K) [m²]
        A_j(E_k) ℓ_j.
    response : array (J, K)
        R_j(E_k).
    nodes, weights : array (K,) [TeV]
        True-energy quadrature.
    t_min, t_max : [s]
    e_min, e_max : [TeV] reconstructed window
    e_ref : [TeV]
    redshift : scalar
    live_time : [s]
        T_live = Σ_j ℓ_j (hi_j − lo_j).
    edge_times : array (U,) [s]
        The distinct segment edges τ_u (a segment's end and the next one's start are one edge).
    edge_weights : array (U, K)
        D_uk = Σ_j ±A_jk ℓ_j R_jk (+ where τ_u ends segment j, − where it starts it), so that
        Σ_j A_jk ℓ_j R_jk [C_int(hi_j − μx_k) − C_int(lo_j − μx_k)]
        = Σ_u D_uk C_int(τ_u − μx_k) with one antiderivative per (edge, node).
    """

    template: Any
    spectrum: Any
    background_spectra: tuple
    background_fractions: Any
    seg_lo: Any
    seg_hi: Any
    seg_live: Any
    exposure: Any
    response: Any
    nodes: Any
    weights: Any
    t_min: Any
    t_max: Any
    e_min: Any
    e_max: Any
    e_ref: Any
    redshift: Any
    live_time: Any
    edge_times: Any
    edge_weights: Any

    @property
    def signal_fraction(self) -> jax.Array:
        """w_s = 1 − Σ_b w_b."""
        return 1.0 - jnp.sum(jnp.asarray(self.background_fractions, jnp.float64))


class IRFData(NamedTuple):
    """Per-event arrays of the IRF likelihood (a pytree); shapes (N,) and (N, M).

    Attributes
    ----------
    time : [s] card time
    energy : [TeV] reconstructed energy
    segment : int segment index
    lever : (N, M) levers x(E_m) = (I+1)/2 (E_m^I − E_ref^I) [TeV^I]
    weight : (N, M) weights W_im (λ-independent)
    mask : bool, False for padding
    """

    time: Any
    energy: Any
    segment: Any
    lever: Any
    weight: Any
    mask: Any


@dataclass(frozen=True, eq=False)
class IRFSource:
    """What :func:`irf_source` builds: the card, the exposure and the likelihood pytree.

    Attributes
    ----------
    card : SourceCard
    exposure : ExposureModel (clipped to the card's window)
    model : IRFSourceModel
    order : int
        The MDR order the levers of :func:`irf_event_data` are built for.
    edisp : bool
        False for the δ dispersion.
    """

    card: SourceCard
    exposure: ExposureModel
    model: IRFSourceModel
    order: int
    edisp: bool

    @property
    def name(self) -> str:
        """The card's name."""
        return self.card.name


# ----------------------------------------------------------------------------------------------
# the likelihood (jnp)


def _lever(energy: jax.Array, model: IRFSourceModel, order: int) -> jax.Array:
    return delay(energy, 1.0, 1.0, order, model.e_ref)


def irf_signal_normalisation(mu: jax.Array, model: IRFSourceModel, order: int) -> jax.Array:
    """N_s(μ) = Σ_k q_k Γ(E_k) Σ_j A_jk ℓ_j R_jk ∫_{seg j} C(t − μ x_k) dt (module doc).

    Evaluated as Σ_k q_k Γ(E_k) Σ_u D_uk C_int(τ_u − μ x_k) on the distinct segment edges
    (:class:`IRFSourceModel`): one antiderivative C_int(t) = ∫_{-∞}^t C per (edge, node)
    instead of a tail-stable two-sided integral per (segment, node), ~4× fewer special-function
    calls for contiguous 60-s segments. The differences lose ~ε Σ|D| C_int / N_s in relative
    precision (≲ 1e-13 while the window holds more than ~1e-3 of the template's mass); a
    result ≤ 0 (the shifted template has left the window) is returned as 0.
    """
    mu = jnp.asarray(mu, jnp.float64)
    nodes = jnp.asarray(model.nodes, jnp.float64)
    dt = mu * _lever(nodes, model, order)
    tau = jnp.asarray(model.edge_times, jnp.float64)[:, None] - dt[None, :]
    cum = model.template.antiderivative(tau)  # (U, K)
    per_node = jnp.sum(model.edge_weights * cum, axis=0)
    norm = jnp.sum(model.weights * model.spectrum.pdf(nodes) * per_node)
    return jnp.maximum(norm, 0.0)


def irf_signal_normalisation_segments(mu: jax.Array, model: IRFSourceModel,
                                      order: int) -> jax.Array:
    """N_s(μ) segment by segment with the tail-stable ``template.integral`` (the reference)."""
    mu = jnp.asarray(mu, jnp.float64)
    nodes = jnp.asarray(model.nodes, jnp.float64)
    dt = mu * _lever(nodes, model, order)
    lo = jnp.asarray(model.seg_lo, jnp.float64)[:, None] - dt[None, :]
    hi = jnp.asarray(model.seg_hi, jnp.float64)[:, None] - dt[None, :]
    mass = model.template.integral(lo, hi)  # (J, K)
    per_node = jnp.sum(model.exposure * model.response * mass, axis=0)
    return jnp.sum(model.weights * model.spectrum.pdf(nodes) * per_node)


def _background(data: IRFData, model: IRFSourceModel) -> jax.Array:
    e = jnp.asarray(data.energy, jnp.float64)
    live = jnp.asarray(model.seg_live, jnp.float64)[data.segment]
    fractions = jnp.asarray(model.background_fractions, jnp.float64).reshape(-1)
    total = jnp.zeros_like(e)
    for b, spec in enumerate(model.background_spectra):
        total = total + fractions[b] * spec.pdf(e)
    return total * live / model.live_time


def irf_log_density_mu(mu: jax.Array, data: IRFData, model: IRFSourceModel, order: int,
                       log_norm: jax.Array | None = None) -> jax.Array:
    """Log p(t_i, E'_i | μ) per event (padding included; mask it yourself), μ = λκ_*(z)."""
    del order  # the levers in ``data`` already carry the order
    if log_norm is None:
        raise IRFError("irf_log_density_mu needs log_norm; use irf_neg2_log_likelihood_mu")
    mu = jnp.asarray(mu, jnp.float64)
    shifted = jnp.asarray(data.time, jnp.float64)[:, None] - mu * data.lever
    gone = log_norm == -jnp.inf
    if not model.background_spectra:
        w = jnp.asarray(data.weight, jnp.float64)
        logw = jnp.where(w > 0, jnp.log(jnp.where(w > 0, w, 1.0)), -jnp.inf)
        logs = jax.nn.logsumexp(logw + template_log_density(model.template, shifted), axis=-1)
        logp = jnp.log(model.signal_fraction) + logs - log_norm
        return jnp.where(gone, -jnp.inf, logp)
    safe = jnp.where(gone, 0.0, log_norm)
    sig = jnp.sum(data.weight * template_density(model.template, shifted), axis=-1)
    sig = model.signal_fraction * sig * jnp.exp(-safe)
    return jnp.log(jnp.where(gone, 0.0, sig) + _background(data, model))


def _density_mu(mu, data, model, order):
    norm = irf_signal_normalisation(mu, model, order)
    log_norm = jnp.where(norm > 0, jnp.log(jnp.where(norm > 0, norm, 1.0)), -jnp.inf)
    return irf_log_density_mu(mu, data, model, order, log_norm)


def irf_neg2_log_likelihood_mu(mu: jax.Array, data: IRFData, model: IRFSourceModel,
                               order: int) -> jax.Array:
    """L_S(μ) = −2 Σ_i log p(t_i, E'_i | μ) over the unmasked events."""
    logp = _density_mu(mu, data, model, order)
    return -2.0 * jnp.sum(jnp.where(data.mask, logp, 0.0), axis=-1)


def irf_profile_function(data: IRFData, model: IRFSourceModel, order: int):
    """μ ↦ L_S(μ) with the λ-independent per-event factors precomputed (the scans' fast path)."""
    t = jnp.asarray(data.time, jnp.float64)[:, None]
    if model.background_spectra:
        bkg = _background(data, model)
        ws = model.signal_fraction

        def f(mu):
            norm = irf_signal_normalisation(mu, model, order)
            gone = norm <= 0.0
            sig = jnp.sum(data.weight * template_density(model.template, t - mu * data.lever),
                          axis=-1)
            p = jnp.where(gone, 0.0, ws * sig / jnp.where(gone, 1.0, norm)) + bkg
            return -2.0 * jnp.sum(jnp.where(data.mask, jnp.log(p), 0.0))

        return f

    def g(mu):
        return irf_neg2_log_likelihood_mu(mu, data, model, order)

    return g


# ----------------------------------------------------------------------------------------------
# builders (numpy)


def clip_exposure(exposure: ExposureModel, t_min: float, t_max: float) -> ExposureModel:
    """The exposure restricted to [t_min, t_max] (segments cut at the edges)."""
    lo = np.maximum(exposure.seg_lo, t_min)
    hi = np.minimum(exposure.seg_hi, t_max)
    keep = hi > lo
    if not np.any(keep):
        raise IRFError(f"no exposure segment overlaps the window [{t_min:g}, {t_max:g}] s "
                       f"(segments span [{exposure.seg_lo.min():g}, {exposure.seg_hi.max():g}]"
                       " s); check the reference time")

    def k(a):
        return None if a is None else np.asarray(a)[keep]

    return ExposureModel(seg_lo=lo[keep], seg_hi=hi[keep], live=exposure.live[keep],
                         aeff=exposure.aeff[keep], nodes=exposure.nodes,
                         weights=exposure.weights, dispersion=exposure.dispersion[keep],
                         dispersions=exposure.dispersions, run=exposure.run[keep],
                         zenith_deg=k(exposure.zenith_deg), reference=exposure.reference,
                         true_range=exposure.true_range)


def _f64(x):
    return jnp.asarray(x, dtype=jnp.float64)


def segment_edge_weights(seg_lo: Any, seg_hi: Any, values: Any
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Distinct edges τ_u of sorted segments and the weights D_uk of :class:`IRFSourceModel`.

    Parameters
    ----------
    seg_lo, seg_hi : array (J,) [s]
        Sorted, non-overlapping segments; an end equal to the next start is one edge.
    values : array (J, K)
        The per-segment factor (A_jk ℓ_j R_jk).

    Returns
    -------
    edge_times : array (U,)
    edge_weights : array (U, K)
    """
    lo = np.asarray(seg_lo, np.float64)
    hi = np.asarray(seg_hi, np.float64)
    v = np.asarray(values, np.float64)
    edges = np.unique(np.concatenate([lo, hi]))
    out = np.zeros((edges.size, v.shape[1]))
    np.add.at(out, np.searchsorted(edges, hi), v)
    np.subtract.at(out, np.searchsorted(edges, lo), v)
    return edges, out


def irf_source_from_exposure(card: SourceCard | str, exposure: ExposureModel, *,
                             order: int = 1) -> IRFSource:
    """The :class:`IRFSource` of a card and an exposure model (the generic builder).

    The true-energy spectrum is the card's spectrum (its index) normalised on the exposure's
    node range; for the δ dispersion (no ``exposure.dispersions``) the nodes must span the
    card's energy window exactly and the card's spectrum is used as it is.
    """
    card = load_source(card)
    exposure = clip_exposure(exposure, card.t_min, card.t_max)
    delta = not exposure.dispersions
    nodes = exposure.nodes
    if delta:
        spectrum = card.spectrum
    else:
        if exposure.true_range is None:
            raise IRFError("the exposure model has a dispersion but no true_range: pass "
                           "true_range= to exposure_from_runs / exposure_from_functions")
        lo, hi = exposure.true_range
        spectrum = card.spectrum._replace(e_min=lo, e_max=hi)
    resp = exposure.response(card.e_min, card.e_max)
    edge_times, edge_weights = segment_edge_weights(exposure.seg_lo, exposure.seg_hi,
                                                    exposure.values * resp)
    live_time = float(np.sum(exposure.live * (exposure.seg_hi - exposure.seg_lo)))
    model = IRFSourceModel(
        template=as_arrays(card.template), spectrum=as_arrays(spectrum),
        background_spectra=tuple(as_arrays(s) for _, _, s in card.backgrounds),
        background_fractions=_f64([f for _, f, _ in card.backgrounds]).reshape(-1),
        seg_lo=_f64(exposure.seg_lo), seg_hi=_f64(exposure.seg_hi),
        seg_live=_f64(exposure.live), exposure=_f64(exposure.values), response=_f64(resp),
        nodes=_f64(nodes), weights=_f64(exposure.weights),
        t_min=_f64(card.t_min), t_max=_f64(card.t_max), e_min=_f64(card.e_min),
        e_max=_f64(card.e_max), e_ref=_f64(card.e_ref), redshift=_f64(card.redshift),
        live_time=_f64(live_time), edge_times=_f64(edge_times),
        edge_weights=_f64(edge_weights))
    return IRFSource(card=card, exposure=exposure, model=model, order=int(order),
                     edisp=not delta)


def irf_source(card: SourceCard | str, runs: Any, *, reference: float,
               e_true_range: tuple[float, float] | None = None, segment_s: float = 60.0,
               num_nodes: int = 288, nodes_per_panel: int = 8, edisp: bool = True,
               zenith_interpolation: bool = True, order: int = 1) -> IRFSource:
    """The :class:`IRFSource` of a card and DL3 runs.

    Parameters
    ----------
    card : SourceCard or name
        Template, spectrum (index; Γ is renormalised on the true-energy range), reconstructed
        window and backgrounds.
    runs : sequence of paths or :class:`bayeslag.irf.dl3.RunIRF`
    reference : float [s]
        Card time t is file time t + ``reference`` (e.g. the first run's TSTART).
    e_true_range : (float, float) [TeV], optional
        Default (E'_min / 2, 2 E'_max); must contain the reconstructed window.
    segment_s : float [s]
        Longest exposure segment.
    num_nodes, nodes_per_panel : int
        True-energy quadrature (composite Gauss–Legendre in log E).
    edisp : bool
        False: the δ dispersion (E' = E, nodes on the reconstructed window).
    zenith_interpolation : bool
        See :mod:`bayeslag.irf.exposure`.
    order : int
        MDR order of the levers.
    """
    from bayeslag.irf.dl3 import RunIRF

    card = load_source(card)
    runs = tuple(runs)
    if not all(isinstance(r, RunIRF) for r in runs):
        runs = read_run_irfs(runs)
    if edisp:
        lo, hi = e_true_range or (0.5 * card.e_min, 2.0 * card.e_max)
        if not (lo <= card.e_min and hi >= card.e_max):
            raise IRFError(f"e_true_range [{lo:g}, {hi:g}] TeV must contain the reconstructed "
                           f"window [{card.e_min:g}, {card.e_max:g}] TeV")
    else:
        if e_true_range is not None:
            raise IRFError("e_true_range is fixed to the card's window for edisp=False")
        lo, hi = card.e_min, card.e_max
    nodes, weights = log_gauss_legendre(lo, hi, num_nodes, nodes_per_panel)
    exposure = exposure_from_runs(runs, nodes, weights, reference=reference,
                                  segment_s=segment_s,
                                  zenith_interpolation=zenith_interpolation,
                                  true_range=(lo, hi))
    if not edisp:
        exposure = dataclasses.replace(exposure, dispersions=())
    return irf_source_from_exposure(card, exposure, order=order)


def gauss_rule_per_event(x: np.ndarray, w: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n-point Gauss rules for the discrete measures Σ_k w_ik δ(x − x_k), one per row of w.

    Stieltjes procedure in a centred, scaled variable, then Golub–Welsch (eigh of the Jacobi
    matrix). Rows with zero mass get zero weights. Returns nodes and weights (N, n).
    """
    w = np.asarray(w, np.float64)
    x = np.broadcast_to(np.asarray(x, np.float64), w.shape)
    mass = w.sum(axis=1)
    ok = mass > 0
    ms = np.where(ok, mass, 1.0)
    mean = (w * x).sum(axis=1) / ms
    var = (w * (x - mean[:, None]) ** 2).sum(axis=1) / ms
    scale = np.sqrt(np.where(var > 0, var, 1.0))
    y = (x - mean[:, None]) / scale[:, None]
    nn = w.shape[0]
    a = np.zeros((nn, n))
    b = np.zeros((nn, n))
    p_prev = np.zeros_like(y)
    p = np.ones_like(y)
    norm_prev = np.ones(nn)
    for j in range(n):
        norm = (w * p * p).sum(axis=1)
        norm_s = np.where(norm > 0, norm, 1.0)
        a[:, j] = (w * y * p * p).sum(axis=1) / norm_s
        if j > 0:
            b[:, j] = norm / norm_prev
        p_next = (y - a[:, j][:, None]) * p - (b[:, j][:, None] * p_prev if j > 0 else 0.0)
        # rescale to avoid overflow; the recurrence coefficients are scale-free ratios
        s = np.sqrt(np.where(norm > 0, norm, 1.0))
        p_prev, p, norm_prev = p / s[:, None], p_next / s[:, None], norm / norm_s
    jac = np.zeros((nn, n, n))
    idx = np.arange(n)
    jac[:, idx, idx] = a
    off = np.sqrt(np.maximum(b[:, 1:], 0.0))
    jac[:, idx[:-1], idx[1:]] = off
    jac[:, idx[1:], idx[:-1]] = off
    vals, vecs = np.linalg.eigh(jac)
    nodes = mean[:, None] + scale[:, None] * vals
    weights = mass[:, None] * vecs[:, 0, :] ** 2
    nodes = np.where(ok[:, None], nodes, mean[:, None])
    weights = np.where(ok[:, None], weights, 0.0)
    return nodes, weights


def irf_event_data(events: Any, source: IRFSource, *, event_nodes: int | None = None,
                   on_outside: str = "raise", pad_to: int | None = None,
                   file_times: bool | None = None) -> IRFData:
    """The :class:`IRFData` of events for an :class:`IRFSource`.

    Parameters
    ----------
    events : :class:`bayeslag.events.EventList` (times since MJDREF + ``meta.timeref_s``,
        converted to card times with the source's reference) or a pair (time, energy) of
        arrays already in card time [s] and reconstructed energy [TeV].
    source : IRFSource
    event_nodes : int or None
        None: every true-energy node per event (exact); n: an n-point Gauss rule per event
        (module doc).
    on_outside : {'raise', 'drop'}
        Events outside the window or outside every exposure segment.
    pad_to : int, optional
    file_times : bool, optional
        Force the interpretation of an EventList's times (default: EventList → file times).
    """
    from bayeslag.events import EventList

    exp, model, card = source.exposure, source.model, source.card
    if isinstance(events, EventList):
        sel = events.selected() if events.mask is not None else events
        t = np.asarray(sel.time, np.float64)
        if file_times is None or file_times:
            t = t + sel.meta.timeref_s - exp.reference
        e = np.asarray(sel.energy, np.float64)
    else:
        t, e = (np.asarray(a, np.float64).reshape(-1) for a in events)
        if t.shape != e.shape:
            raise IRFError(f"time and energy differ in length: {t.size} vs {e.size}")
    seg = exp.segment_of(t)
    inside = ((t >= card.t_min) & (t <= card.t_max) & (e >= card.e_min) & (e <= card.e_max)
              & (seg >= 0))
    n_out = int(np.sum(~inside))
    if n_out:
        if on_outside != "drop":
            raise IRFError(f"{n_out} of {t.size} events lie outside the window of "
                           f"'{card.name}' (t in [{card.t_min:g}, {card.t_max:g}] s, E' in "
                           f"[{card.e_min:g}, {card.e_max:g}] TeV) or outside every GTI "
                           "segment; use on_outside='drop'")
        t, e, seg = t[inside], e[inside], seg[inside]
    if t.size == 0:
        raise IRFError(f"no events inside the window of '{card.name}'")
    order = source.order
    nodes = exp.nodes
    spec = np.asarray(model.spectrum.pdf(jnp.asarray(nodes)))
    expo = np.asarray(model.exposure)  # (J, K), A ℓ
    if source.edisp:
        d = np.empty((t.size, nodes.size))
        for di, disp in enumerate(exp.dispersions):
            rows = np.nonzero(exp.dispersion[seg] == di)[0]
            if rows.size:
                d[rows] = disp.pdf(e[rows, None], nodes[None, :])
        w = exp.weights[None, :] * spec[None, :] * expo[seg] * d
        x = np.asarray(delay(jnp.asarray(nodes), 1.0, 1.0, order, card.e_ref))
        if event_nodes is None:
            lever, weight = np.broadcast_to(x, w.shape).copy(), w
        else:
            lever, weight = gauss_rule_per_event(x, w, int(event_nodes))
    else:
        # δ dispersion: E = E'; A_j(E') by linear interpolation in log E on the nodes
        ln = np.log(nodes)
        a = np.asarray([np.interp(np.log(ei), ln, expo[j]) for ei, j in zip(e, seg,
                                                                               strict=True)])
        g = np.asarray(model.spectrum.pdf(jnp.asarray(e)))
        weight = (g * a)[:, None]
        lever = np.asarray(delay(jnp.asarray(e), 1.0, 1.0, order, card.e_ref))[:, None]
    n = t.size if pad_to is None else int(pad_to)
    if n < t.size:
        raise IRFError(f"pad_to={n} is smaller than the number of events {t.size}")
    m = lever.shape[1]

    def pad(arr, fill):
        out = np.full((n, *arr.shape[1:]), fill, dtype=arr.dtype)
        out[: t.size] = arr
        return out

    mask = np.zeros(n, bool)
    mask[: t.size] = True
    return IRFData(time=jnp.asarray(pad(t, t[0])), energy=jnp.asarray(pad(e, e[0])),
                   segment=jnp.asarray(pad(seg, seg[0])),
                   lever=jnp.asarray(pad(lever, 0.0).reshape(n, m)),
                   weight=jnp.asarray(pad(weight, 0.0).reshape(n, m)),
                   mask=jnp.asarray(mask))
