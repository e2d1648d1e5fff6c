"""DL3-like simulated data: lagged emission seen through a time-dependent instrument response.

The setup (:class:`DL3LikeSetup`): a source card (template, spectrum index, reconstructed
window, background), good-time intervals with a gap, a live-time fraction, a zenith-like
threshold that moves through the window,

    A(E, t) = A0 (1 − exp(−(E / E_th(t))^k)),   E_th(t) linear from e_th[0] to e_th[1] [TeV],

and a Gaussian migration in ln E (σ = 0.1: a 10 % resolution). The exposure is taken constant
inside each segment of at most ``segment_s`` seconds (A at the segment's mid time), exactly as
the likelihood models it, so the simulation draws from the likelihood's own density:

* signal: (E, τ) from Γ(E) C(τ) (exact samplers of the spectrum on the true-energy range and of
  the template on a range wide enough for every shift), t = τ + μ x(E), accepted with
  probability A_j(t)(E) ℓ_j / max(A ℓ) (0 outside the segments) — exact rejection sampling —,
  then E' ~ D(E' | E) and the event kept if E' lies in the reconstructed window;
* background: a segment chosen ∝ its live time, t uniform in it, E' from the card's
  background spectrum (flat in live time, the likelihood's background choice).

The draws are exact (no grid): the only approximation is the one the model makes (A constant
over a segment), which the simulation shares with the likelihood.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import numpy as np

from bayeslag.irf.exposure import GaussianLogDispersion, exposure_from_functions, log_gauss_legendre
from bayeslag.irf.likelihood import IRFSource, irf_source_from_exposure
from bayeslag.physics import delay
from bayeslag.sources import SourceCard, load_source

__all__ = [
    "DL3LikeSetup",
    "SimulatedIRFEvents",
    "dl3_like_setup",
    "simulate_dl3_like",
]


class SimulationError(ValueError):
    """Bad simulation options."""


@dataclass(frozen=True)
class DL3LikeSetup:
    """A DL3-like instrument for a source card (see the module doc).

    Attributes
    ----------
    card : SourceCard
    gti : tuple of (start, stop) [s]
    a0 : float [m²]
    e_th : (float, float) [TeV] threshold at t_min and at t_max
    k : float
        Sharpness of the threshold.
    sigma : float
        Migration width in ln E.
    live : float
        Live-time fraction.
    segment_s : float [s]
    e_true_range : (float, float) [TeV]
    """

    card: SourceCard
    gti: tuple[tuple[float, float], ...]
    a0: float = 1.0e5
    e_th: tuple[float, float] = (0.2, 0.6)
    k: float = 3.0
    sigma: float = 0.1
    live: float = 0.95
    segment_s: float = 60.0
    e_true_range: tuple[float, float] = (0.1, 8.0)

    def threshold(self, t: Any) -> np.ndarray:
        """E_th(t) [TeV], linear in t across the window."""
        c = self.card
        f = (np.asarray(t, np.float64) - c.t_min) / (c.t_max - c.t_min)
        return self.e_th[0] + (self.e_th[1] - self.e_th[0]) * f

    def aeff(self, e_true: Any, t: Any) -> np.ndarray:
        """A(E, t) [m²]."""
        e = np.asarray(e_true, np.float64)
        return self.a0 * -np.expm1(-(e / self.threshold(t)) ** self.k)

    def dispersion(self) -> GaussianLogDispersion | None:
        """The migration (None for σ = 0: δ dispersion)."""
        return GaussianLogDispersion(self.sigma) if self.sigma > 0 else None

    def irf_source(self, *, num_nodes: int = 288, nodes_per_panel: int = 8,
                   edisp: bool = True, order: int = 1) -> IRFSource:
        """The :class:`IRFSource` the likelihood analyses these data with."""
        c = self.card
        if edisp and self.sigma > 0:
            lo, hi = self.e_true_range
            disp = self.dispersion()
        else:
            lo, hi, disp = c.e_min, c.e_max, None
        nodes, weights = log_gauss_legendre(lo, hi, num_nodes, nodes_per_panel)
        ex = exposure_from_functions(np.asarray(self.gti), self.aeff, nodes, weights,
                                     live=self.live, dispersion=disp,
                                     segment_s=self.segment_s, true_range=(lo, hi))
        return irf_source_from_exposure(c, ex, order=order)


def dl3_like_setup(card: SourceCard | str, *, gap: tuple[float, float] | None = None,
                   **kwargs: Any) -> DL3LikeSetup:
    """A :class:`DL3LikeSetup` for a card with one gap (default: 8 % of the window at 45 %).

    Other keyword arguments are the fields of :class:`DL3LikeSetup`.
    """
    card = load_source(card)
    d = card.t_max - card.t_min
    g = gap or (card.t_min + 0.45 * d, card.t_min + 0.53 * d)
    if not card.t_min < g[0] < g[1] < card.t_max:
        raise SimulationError(f"gap {g} must lie inside the window [{card.t_min:g}, "
                              f"{card.t_max:g}] s")
    lo, hi = kwargs.get("e_true_range", (0.1, 8.0))
    if not (lo <= card.e_min and hi >= card.e_max):
        raise SimulationError(f"e_true_range [{lo:g}, {hi:g}] TeV must contain the window "
                              f"[{card.e_min:g}, {card.e_max:g}] TeV")
    return DL3LikeSetup(card=card, gti=((card.t_min, g[0]), (g[1], card.t_max)), **kwargs)


@dataclass(frozen=True)
class SimulatedIRFEvents:
    """Simulated events (card times, reconstructed and true energies, class labels)."""

    time: np.ndarray
    energy: np.ndarray
    true_energy: np.ndarray
    is_signal: np.ndarray


def simulate_dl3_like(seed: int, setup: DL3LikeSetup, mu: float, num_events: int, *,
                      order: int = 1) -> SimulatedIRFEvents:
    """Draw ``num_events`` events (signal and background in the card's fractions).

    Parameters
    ----------
    seed : int
    setup : DL3LikeSetup
    mu : float [s TeV^-I]
        Injected μ = λ κ_*(z).
    num_events : int
        Events in the window; round(w_b N) background, the rest signal.
    order : int
    """
    if num_events < 1:
        raise SimulationError(f"num_events must be >= 1, got {num_events}")
    c = setup.card
    rng = np.random.default_rng(seed)
    key = jax.random.PRNGKey(seed)
    n_bkg = [round(f * num_events) for _, f, _ in c.backgrounds]
    n_sig = num_events - sum(n_bkg)
    seg = np.asarray([(a, b) for a, b in _segments(setup)])
    mid = 0.5 * (seg[:, 0] + seg[:, 1])
    lo_e, hi_e = setup.e_true_range
    spec = c.spectrum._replace(e_min=lo_e, e_max=hi_e)
    x_lo = float(delay(lo_e, 1.0, 1.0, order, c.e_ref))
    x_hi = float(delay(hi_e, 1.0, 1.0, order, c.e_ref))
    shifts = (mu * x_lo, mu * x_hi)
    tau_lo, tau_hi = c.t_min - max(shifts), c.t_max - min(shifts)
    # the acceptance bound max_j,E A ℓ: A ≤ a0, ℓ = live
    a_max = setup.a0
    disp = setup.dispersion()
    out_t, out_e, out_true = [], [], []
    got = 0
    while got < n_sig:
        key, k1, k2 = jax.random.split(key, 3)
        n = max(4 * (n_sig - got), 1000)
        e = np.asarray(spec.sample(k1, (n,)))
        tau = np.asarray(c.template.sample(k2, (n,), tau_lo, tau_hi))
        t = tau + mu * np.asarray(delay(e, 1.0, 1.0, order, c.e_ref))
        j = np.searchsorted(seg[:, 0], t, side="right") - 1
        jc = np.clip(j, 0, seg.shape[0] - 1)
        inseg = (j >= 0) & (t <= seg[jc, 1])
        a = np.where(inseg, setup.aeff(e, mid[jc]), 0.0)
        keep = rng.random(n) < a / a_max
        e, t = e[keep], t[keep]
        er = disp.sample(rng, e) if disp is not None else e.copy()
        win = (er >= c.e_min) & (er <= c.e_max)
        e, t, er = e[win], t[win], er[win]
        take = min(e.size, n_sig - got)
        out_t.append(t[:take])
        out_e.append(er[:take])
        out_true.append(e[:take])
        got += take
    labels = [np.ones(n_sig, bool)]
    live_w = seg[:, 1] - seg[:, 0]
    for (_, _, bspec), nb in zip(c.backgrounds, n_bkg, strict=True):
        key, kb = jax.random.split(key)
        j = rng.choice(seg.shape[0], size=nb, p=live_w / live_w.sum())
        t = seg[j, 0] + rng.random(nb) * live_w[j]
        eb = np.asarray(bspec.sample(kb, (nb,)))
        out_t.append(t)
        out_e.append(eb)
        out_true.append(np.full(nb, np.nan))
        labels.append(np.zeros(nb, bool))
    return SimulatedIRFEvents(time=np.concatenate(out_t), energy=np.concatenate(out_e),
                              true_energy=np.concatenate(out_true),
                              is_signal=np.concatenate(labels))


def _segments(setup: DL3LikeSetup):
    from bayeslag.irf.exposure import segment_edges

    return segment_edges(np.asarray(setup.gti, np.float64), setup.segment_s)
