"""Emission-time templates C(t) built from photon arrival times (e.g. a flare's low energies).

:func:`build_template` turns arrival times on a window [t_min, t_max] into a template that is
continuous and strictly positive over the whole window (a raw histogram has empty bins, where
the likelihood is −2 ln L = ∞), with exact time integrals, in the plain-float form a
:class:`~bayeslag.sources.SourceCard` holds. Three kinds:

``"kde"``
    Gaussian kernel density estimate as :class:`~bayeslag.sources.GaussianPulses` (a Gaussian
    KDE *is* a sum of Gaussians). Bandwidth h by the rules of ``scipy.stats.gaussian_kde``:
    ``"silverman"`` h = (3 n_eff / 4)^(−1/5) σ̂, ``"scott"`` h = n_eff^(−1/5) σ̂ (σ̂ the weighted
    sample standard deviation with ``numpy.cov``'s unbiased weights, n_eff = (Σw)² / Σw²), or a
    number of seconds. Up to :data:`MAX_EXACT_PHOTONS` photons give one kernel each (exact);
    more are merged into bins of width δ = h/4 on a grid from t_min, one Gaussian per non-empty
    bin with the bin's weight, placed at the bin's weighted mean with variance h² + the bin's
    weighted variance (moment matching). That keeps the mean and variance of each bin's kernels
    exactly, so the error is O((δ/h)³) rather than the O((δ/h)²) of linear binning: the first
    neglected (Edgeworth) term is the third cumulant κ₃ of the photons in a bin, |κ₃| ≤
    δ³/(6√3) on an interval of width δ, so each bin's Gaussian is off by at most
    |κ₃|/(6h³) |He₃(z)| ≤ 0.016 (δ/h)³ |z³ − 3z| relative (2.5e-4 |z³ − 3z| at δ = h/4;
    measured 3e-5 relative to scipy at the photons of a two-flare light curve). A flat baseline
    keeps C strictly positive far from every photon: one Gaussian of width 100 × (t_max −
    t_min) at the window centre (flat to 1.3e-5 over the window; the cards allow widths up to
    1e3 × the duration) whose peak is ``baseline`` (default 1e-3) × the mean rate Σw/(t_max −
    t_min). The KDE is not boundary-corrected: kernels of photons near t_min, t_max lose mass
    outside the window (the likelihood normalises C over the window, so only the shape near the
    edges is biased, by the usual KDE edge effect).
``"blocks"``
    ``astropy.stats.bayesian_blocks`` (fitness ``"events"``, false-alarm probability ``p0``) on
    the times → rates counts / width → :class:`~bayeslag.sources.SmoothedBlocks`. The first
    and last blocks are widened to the window edges (their rates are counts over the widened
    width: no photon between t_min and the first photon is information too) and then padded by
    6 smoothing widths beyond it, so that the smoothing does not halve C at t_min and t_max
    (C there is the block rate to 1e-9). ``smoothing`` defaults to half the narrowest block
    (:data:`SMOOTHING_FRACTION`), at least 1e-6 × the window (the card's bound). Every block
    holds at least one photon (astropy puts the edges between distinct photon times), so every
    height is > 0.
``"pulses"``
    Unbinned extended maximum likelihood (Poisson process with rate C(t) ε(t)):
    ln L = Σ_i ln[C(t_i) ε(t_i)] − ∫ C ε dt, with C a sum of K Gaussian (``pulse_shape =
    "gaussian"``) or asymmetric Gaussian (``"asymmetric"``) pulses plus the flat baseline of
    the KDE with its peak b free; K = 1 … ``max_pulses`` chosen by the smallest BIC = −2 ln L +
    n_par ln N (the ladder stops early once the BIC has grown twice in a row). Time is
    rescaled to u = (t − t_min) / (t_max − t_min) for the fit; parameters are the centres
    (bounded to the window), log widths (bounded to [1e-5, 2] × the window), log peak
    heights and log b; L-BFGS-B (scipy) with JAX gradients from two deterministic
    starts per K (the K highest peaks of a half-Silverman KDE with their half-maximum widths;
    for K > 1 the best K−1 solution plus a pulse at the highest KDE peak it does not cover, for
    K = 1 one wide pulse at the median time); the best optimum is kept. 1σ uncertainties
    from the inverse Hessian of −ln L (``jax.hessian``) in the fit parameters, mapped to
    widths and heights by the delta method (σ_x = x σ_ln x); parameters that end on a bound
    are reported with uncertainty NaN and left out of the covariance.

Exposure. ``exposure = (edges, values)`` is the piecewise-constant relative exposure ε(t) of
the template's energy band (0 outside the good-time intervals and outside ``edges``). The
template then estimates the intrinsic emission, rate / exposure: the KDE weights each photon by
1/ε(t_i); the blocks are found in exposure time τ(t) = ∫_{t_min}^t ε (where the observed
photons form a Poisson process of the intrinsic rate) and mapped back, rates = counts / ∫ε over
the block; the pulse fit uses rate C ε as above (∫ C ε = Σ_j ε_j ∫_{segment j} C, exact with
the template's integral). A photon where ε = 0 is an error.

``info`` (the second return value) says how the template was made: ``kind``, ``method``,
``num_photons``, ``t_min``, ``t_max``, ``exposure`` (bool), ``log_likelihood`` (the extended
ln L above of the returned template, in counts/s units), the number of components, and per
kind: ``bandwidth`` [s] and ``bandwidth_rule``, ``bin_width`` [s] (0: unbinned) and
``baseline`` (kde); ``num_blocks``, ``block_edges``, ``block_counts``, ``p0``, ``smoothing``
and ``smoothing_rule`` (blocks); ``num_pulses``, ``pulse_shape``, ``pulses`` (a list of dicts
of each parameter's value and 1σ uncertainty), ``baseline`` and its uncertainty,
``bic_table`` (K, n_params, log_likelihood, bic, converged), ``converged`` (pulses). Values are
plain Python numbers, lists and strings (ready for a card's ``[provenance]`` table).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from astropy.stats import bayesian_blocks
from scipy import optimize

from bayeslag.likelihood import template_log_density
from bayeslag.sources import AsymmetricGaussianPulses, GaussianPulses, SmoothedBlocks
from bayeslag.sources.card import AMPLITUDE_MAX, MAX_PULSES, WIDTH_RANGE

__all__ = [
    "BASELINE_WIDTH",
    "KINDS",
    "MAX_EXACT_PHOTONS",
    "MIN_PHOTONS",
    "SMOOTHING_FRACTION",
    "TemplateBuildError",
    "build_template",
]

#: The kinds :func:`build_template` makes.
KINDS = ("kde", "blocks", "pulses")
#: Fewest photons a template is built from: a pulse fit has 4 parameters for K = 1 and a
#: Bayesian-blocks or KDE estimate from fewer photons is noise.
MIN_PHOTONS = 5
#: Most photons the KDE keeps as one kernel each (one component is left for the baseline, and
#: a card holds at most MAX_PULSES = 1000 pulses); more are merged into bins of width h/4.
MAX_EXACT_PHOTONS = MAX_PULSES - 1
#: Width of the flat baseline Gaussian, in units of the window duration.
BASELINE_WIDTH = 100.0
#: Default smoothing of the blocks, as a fraction of the narrowest block.
SMOOTHING_FRACTION = 0.5
_BIN_FRACTION = 0.25  # KDE bin width / bandwidth when merging
_EDGE_PAD = 6.0  # smoothing widths the outer blocks extend beyond the window
_SIGMA_BOUNDS = (1e-5, 2.0)  # pulse widths / window duration in the fit
_LOG_BOUND = 80.0  # |log| of a peak height (scaled units) in the fit


class TemplateBuildError(ValueError):
    """Bad input to :func:`build_template`: names the argument and the numbers."""


# ----------------------------------------------------------------------------------------------
# input checks


def _check_window(t_min: float, t_max: float) -> tuple[float, float]:
    try:
        lo, hi = float(t_min), float(t_max)
    except (TypeError, ValueError):
        raise TemplateBuildError(f"t_min, t_max: expected numbers, got {t_min!r}, "
                                 f"{t_max!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise TemplateBuildError(f"t_min, t_max: expected finite times, got {lo!r}, {hi!r}")
    if lo >= hi:
        raise TemplateBuildError(f"t_max: expected t_max > t_min, got t_min = {lo!r} s, "
                                 f"t_max = {hi!r} s")
    return lo, hi


def _check_times(times: Any, t_min: float, t_max: float) -> np.ndarray:
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1:
        raise TemplateBuildError(f"times: expected a 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise TemplateBuildError(f"times: {int(np.sum(~np.isfinite(t)))} non-finite values "
                                 f"(first at index {bad}: {float(t[bad])!r})")
    if t.size < MIN_PHOTONS:
        raise TemplateBuildError(f"times: {t.size} photons; at least {MIN_PHOTONS} are needed "
                                 "to build a template")
    outside = (t < t_min) | (t > t_max)
    if np.any(outside):
        raise TemplateBuildError(f"times: {int(np.sum(outside))} of {t.size} lie outside the "
                                 f"window [{t_min!r}, {t_max!r}] s (from {float(t.min())!r} "
                                 f"to {float(t.max())!r} s)")
    return np.sort(t)


def _check_weights(weights: Any, num: int) -> np.ndarray | None:
    if weights is None:
        return None
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (num,):
        raise TemplateBuildError(f"weights: expected shape ({num},) like times, got {w.shape}")
    if not np.all(np.isfinite(w) & (w > 0)):
        bad = int(np.flatnonzero(~(np.isfinite(w) & (w > 0)))[0])
        raise TemplateBuildError(f"weights: expected finite positive weights, got "
                                 f"{float(w[bad])!r} at index {bad}")
    return w


def _check_positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TemplateBuildError(f"{name}: expected a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise TemplateBuildError(f"{name}: expected a finite positive number, got {value!r}")
    return v


class _Exposure:
    """Piecewise-constant relative exposure ε(t) clipped to the window, with τ(t) = ∫ ε."""

    def __init__(self, exposure: Any, t_min: float, t_max: float) -> None:
        try:
            edges, values = exposure
        except (TypeError, ValueError):
            raise TemplateBuildError("exposure: expected a pair (edges, values)") from None
        edges = np.asarray(edges, dtype=np.float64).reshape(-1)
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if edges.size != values.size + 1 or values.size == 0:
            raise TemplateBuildError(f"exposure: expected len(edges) = len(values) + 1 >= 2, "
                                     f"got {edges.size} edges and {values.size} values")
        if not (np.all(np.isfinite(edges)) and np.all(np.isfinite(values))):
            raise TemplateBuildError("exposure: edges and values must be finite")
        if np.any(np.diff(edges) <= 0):
            raise TemplateBuildError("exposure: edges must be strictly increasing")
        if np.any(values < 0):
            raise TemplateBuildError(f"exposure: values must be >= 0, got {float(values.min())!r}")
        # clip to the window and add zero exposure outside the given edges
        cuts = np.unique(np.clip(np.concatenate([[t_min, t_max], edges]), t_min, t_max))
        mids = 0.5 * (cuts[:-1] + cuts[1:])
        self.edges = cuts
        self.values = self._lookup(edges, values, mids)
        if not np.any(self.values > 0):
            raise TemplateBuildError(f"exposure: zero everywhere in the window [{t_min!r}, "
                                     f"{t_max!r}] s")
        self.cum = np.concatenate([[0.0], np.cumsum(self.values * np.diff(cuts))])

    @staticmethod
    def _lookup(edges: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(edges, t, side="right") - 1
        inside = (idx >= 0) & (idx < values.size)
        return np.where(inside, values[np.clip(idx, 0, values.size - 1)], 0.0)

    def at(self, t: np.ndarray) -> np.ndarray:
        """ε(t) (right-continuous; at t_max the last segment's value)."""
        idx = np.clip(np.searchsorted(self.edges, t, side="right") - 1, 0, self.values.size - 1)
        return self.values[idx]

    def tau(self, t: np.ndarray) -> np.ndarray:
        """τ(t) = ∫_{t_min}^t ε [s]."""
        return np.interp(t, self.edges, self.cum)

    def tau_inverse(self, tau: np.ndarray) -> np.ndarray:
        """A t with τ(t) = tau, inside the segments of positive exposure."""
        pos = self.values > 0
        t_lo, t_hi = self.edges[:-1][pos], self.edges[1:][pos]
        c_lo, c_hi = self.cum[:-1][pos], self.cum[1:][pos]
        idx = np.clip(np.searchsorted(c_hi, tau, side="left"), 0, t_lo.size - 1)
        frac = np.clip((tau - c_lo[idx]) / (c_hi[idx] - c_lo[idx]), 0.0, 1.0)
        return t_lo[idx] + frac * (t_hi[idx] - t_lo[idx])

    def between(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """∫_a^b ε for each pair."""
        return self.tau(b) - self.tau(a)

    def segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lo, hi, ε) of the segments with ε > 0."""
        pos = self.values > 0
        return self.edges[:-1][pos], self.edges[1:][pos], self.values[pos]


def _unit_exposure(t_min: float, t_max: float) -> _Exposure:
    return _Exposure(((t_min, t_max), (1.0,)), t_min, t_max)


def _photon_exposure(times: np.ndarray, expo: _Exposure) -> np.ndarray:
    eps = expo.at(times)
    if np.any(eps <= 0):
        i = int(np.flatnonzero(eps <= 0)[0])
        raise TemplateBuildError(f"exposure: {int(np.sum(eps <= 0))} photons arrive where the "
                                 f"exposure is 0 (first at t = {float(times[i])!r} s); check the "
                                 "good-time intervals")
    return eps


# ----------------------------------------------------------------------------------------------
# the extended likelihood of a finished template (reported for every kind)


def _extended_log_likelihood(template: Any, times: np.ndarray, eps: np.ndarray,
                             expo: _Exposure) -> float:
    """Σ ln[C(t_i) ε(t_i)] − Σ_j ε_j ∫_seg_j C (C in counts/s)."""
    model = type(template)(*(jnp.asarray(f, dtype=jnp.float64) for f in template))
    lo, hi, val = expo.segments()
    log_c = template_log_density(model, jnp.asarray(times))
    expected = jnp.sum(jnp.asarray(val) * model.integral(jnp.asarray(lo), jnp.asarray(hi)))
    return float(jnp.sum(log_c) + np.sum(np.log(eps)) - expected)


def _plain(template: Any) -> Any:
    """The template with plain Python floats and tuples (as a card holds)."""
    return type(template)(*(float(f) if np.ndim(f) == 0 else
                            tuple(float(x) for x in np.asarray(f)) for f in template))


# ----------------------------------------------------------------------------------------------
# KDE


def _bandwidth(times: np.ndarray, w: np.ndarray, bandwidth: Any) -> tuple[float, str]:
    n_eff = float(np.sum(w) ** 2 / np.sum(w ** 2))
    if isinstance(bandwidth, str):
        if bandwidth not in ("silverman", "scott"):
            raise TemplateBuildError(f"bandwidth: expected 'silverman', 'scott' or a number of "
                                     f"seconds, got {bandwidth!r}")
        sigma = float(np.sqrt(np.cov(times, aweights=w)))
        if not sigma > 0:
            raise TemplateBuildError(f"bandwidth: the photon times have zero spread (all at "
                                     f"{times[0]!r} s); give a bandwidth in seconds")
        if bandwidth == "silverman":
            factor = (0.75 * n_eff) ** -0.2
            rule = (f"silverman: h = (3 n_eff/4)^(-1/5) sigma = {factor:.6g} x {sigma:.6g} s "
                    f"(n_eff = {n_eff:.6g})")
        else:
            factor = n_eff ** -0.2
            rule = (f"scott: h = n_eff^(-1/5) sigma = {factor:.6g} x {sigma:.6g} s "
                    f"(n_eff = {n_eff:.6g})")
        return factor * sigma, rule
    if isinstance(bandwidth, bool):
        raise TemplateBuildError(f"bandwidth: expected 'silverman', 'scott' or a number of "
                                 f"seconds, got {bandwidth!r}")
    h = _check_positive("bandwidth", bandwidth)
    return h, f"fixed: h = {h:.6g} s"


def _kde_components(times: np.ndarray, w: np.ndarray, h: float,
                    t_min: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(centres, sigmas, weights, bin width): exact kernels or moment-matched bins."""
    if times.size <= MAX_EXACT_PHOTONS:
        uniq, inv = np.unique(times, return_inverse=True)
        weight = np.bincount(inv, weights=w)
        return uniq, np.full(uniq.size, h), weight, 0.0
    delta = _BIN_FRACTION * h
    idx = np.floor((times - t_min) / delta).astype(np.int64)
    uniq, inv = np.unique(idx, return_inverse=True)
    if uniq.size > MAX_EXACT_PHOTONS:
        raise TemplateBuildError(f"bandwidth: h = {h:.6g} s merges the {times.size} photons "
                                 f"into {uniq.size} non-empty bins of width h/4, more than "
                                 f"the {MAX_EXACT_PHOTONS} components a card holds (besides "
                                 "the baseline); give a larger bandwidth")
    weight = np.bincount(inv, weights=w)
    mean = np.bincount(inv, weights=w * times) / weight
    var = np.bincount(inv, weights=w * (times - mean[inv]) ** 2) / weight
    return mean, np.sqrt(h * h + np.maximum(var, 0.0)), weight, delta


def _build_kde(times: np.ndarray, w: np.ndarray, t_min: float, t_max: float, bandwidth: Any,
               baseline: float) -> tuple[GaussianPulses, dict[str, Any]]:
    duration = t_max - t_min
    h, rule = _bandwidth(times, w, bandwidth)
    lo_w, hi_w = WIDTH_RANGE[0] * duration, WIDTH_RANGE[1] * duration
    if not lo_w <= h <= hi_w:
        raise TemplateBuildError(f"bandwidth: h = {h:.6g} s is outside [{lo_w:.6g}, "
                                 f"{hi_w:.6g}] s, the pulse widths a card allows "
                                 f"({WIDTH_RANGE[0]:g} to {WIDTH_RANGE[1]:g} x the window)")
    centre, sigma, weight, delta = _kde_components(times, w, h, t_min)
    means, sigmas = list(centre), list(sigma)
    amps = list(weight / (sigma * math.sqrt(2.0 * math.pi)))
    if baseline > 0:
        means.append(0.5 * (t_min + t_max))
        sigmas.append(BASELINE_WIDTH * duration)
        amps.append(baseline * float(np.sum(w)) / duration)
    amps_arr = np.asarray(amps)
    if np.any(amps_arr < 1.0 / AMPLITUDE_MAX) or np.any(amps_arr > AMPLITUDE_MAX):
        raise TemplateBuildError(f"weights: kernel heights from {amps_arr.min():.3g} to "
                                 f"{amps_arr.max():.3g} leave [1e-30, 1e30], the amplitudes "
                                 "a card allows; rescale the weights")
    template = GaussianPulses(means=tuple(float(x) for x in means),
                              sigmas=tuple(float(x) for x in sigmas),
                              amplitudes=tuple(float(x) for x in amps))
    info = {"method": "gaussian kernel density estimate (sum of Gaussians)",
            "bandwidth": float(h), "bandwidth_rule": rule, "bin_width": float(delta),
            "binning": ("exact: one kernel per distinct photon time" if delta == 0 else
                        "moment-matched bins of width h/4 (one Gaussian per non-empty bin at "
                        "its weighted mean, variance h^2 + the bin's variance)"),
            "num_components": len(means), "num_kernels": int(centre.size),
            "baseline": float(baseline),
            "baseline_rule": (f"Gaussian of width {BASELINE_WIDTH:g} x the window at its "
                              f"centre, peak {baseline:g} x the mean rate")}
    return template, info


# ----------------------------------------------------------------------------------------------
# Bayesian blocks


def _build_blocks(times: np.ndarray, eps: np.ndarray, expo: _Exposure | None, t_min: float,
                  t_max: float, p0: float,
                  smoothing: float | None) -> tuple[SmoothedBlocks, dict[str, Any]]:
    duration = t_max - t_min
    if not 0.0 < p0 < 1.0:
        raise TemplateBuildError(f"p0: expected a false-alarm probability in (0, 1), got {p0!r}")
    if np.unique(times).size < 2:
        raise TemplateBuildError(f"times: all {times.size} photons arrive at "
                                 f"{float(times[0])!r} s; Bayesian blocks need at least two "
                                 "distinct times")
    x = times if expo is None else expo.tau(times)
    edges_x = bayesian_blocks(x, fitness="events", p0=p0)
    inner = edges_x[1:-1]
    inner_t = inner if expo is None else expo.tau_inverse(inner)
    edges = np.concatenate([[t_min], inner_t, [t_max]])
    counts = np.histogram(times, bins=edges)[0]
    if np.any(counts < 1) or np.any(np.diff(edges) <= 0):  # astropy puts edges between photons
        raise RuntimeError(f"a Bayesian block holds no photon (counts {counts.tolist()})")
    width = np.diff(edges) if expo is None else expo.between(edges[:-1], edges[1:])
    heights = counts / width
    raw_widths = np.diff(np.concatenate([[times[0]], inner_t, [times[-1]]]))
    narrowest = float(np.min(np.where(raw_widths > 0, raw_widths, np.inf)))
    lo_s, hi_s = WIDTH_RANGE[0] * duration, WIDTH_RANGE[1] * duration
    if smoothing is None:
        s = max(SMOOTHING_FRACTION * narrowest, lo_s)
        rule = (f"default: {SMOOTHING_FRACTION:g} x the narrowest block ({narrowest:.6g} s), "
                f"at least {WIDTH_RANGE[0]:g} x the window")
    else:
        s = _check_positive("smoothing", smoothing)
        if not lo_s <= s <= hi_s:
            raise TemplateBuildError(f"smoothing: {s!r} s is outside [{lo_s:.6g}, {hi_s:.6g}] "
                                     f"s ({WIDTH_RANGE[0]:g} to {WIDTH_RANGE[1]:g} x the "
                                     "window, the card's bound)")
        rule = f"given: {s:.6g} s"
    padded = edges.copy()
    padded[0] -= _EDGE_PAD * s
    padded[-1] += _EDGE_PAD * s
    template = SmoothedBlocks(edges=tuple(float(e) for e in padded),
                              heights=tuple(float(v) for v in heights), smoothing=float(s))
    info = {"method": "astropy.stats.bayesian_blocks (fitness 'events') smoothed by a Gaussian"
            + ("" if expo is None else ", blocks found in exposure time tau(t) = int eps"),
            "p0": float(p0), "num_blocks": int(heights.size),
            "num_components": int(heights.size),
            "block_edges": [float(e) for e in edges], "block_counts": counts.tolist(),
            "smoothing": float(s), "smoothing_rule": rule,
            "edge_padding": f"outer blocks extend {_EDGE_PAD:g} smoothing widths beyond "
                            "[t_min, t_max]"}
    return template, info


# ----------------------------------------------------------------------------------------------
# pulse fit


def _pulse_template(theta: jax.Array, k: int, asymmetric: bool) -> Any:
    """Template in scaled time u from the fit vector (baseline last, width BASELINE_WIDTH)."""
    mu = theta[:k]
    if asymmetric:
        sr, sd = jnp.exp(theta[k:2 * k]), jnp.exp(theta[2 * k:3 * k])
        amp = jnp.exp(theta[3 * k:4 * k])
    else:
        sr = sd = jnp.exp(theta[k:2 * k])
        amp = jnp.exp(theta[2 * k:3 * k])
    base = jnp.exp(theta[-1:])
    centres = jnp.concatenate([mu, jnp.asarray([0.5])])
    wide = jnp.asarray([BASELINE_WIDTH])
    amps = jnp.concatenate([amp, base])
    if asymmetric:
        return AsymmetricGaussianPulses(centres, jnp.concatenate([sr, wide]),
                                        jnp.concatenate([sd, wide]), amps)
    return GaussianPulses(centres, jnp.concatenate([sr, wide]), amps)


def _make_objective(u: np.ndarray, seg: tuple[np.ndarray, np.ndarray, np.ndarray], k: int,
                    asymmetric: bool) -> tuple[Any, Any]:
    u_j = jnp.asarray(u)
    lo, hi, val = (jnp.asarray(x) for x in seg)

    def neg_log_l(theta: jax.Array) -> jax.Array:
        tpl = _pulse_template(theta, k, asymmetric)
        expected = jnp.sum(val * tpl.integral(lo, hi))
        return expected - jnp.sum(template_log_density(tpl, u_j))

    return jax.jit(jax.value_and_grad(neg_log_l)), jax.jit(jax.hessian(neg_log_l))


def _kde_peaks(u: np.ndarray, w: np.ndarray) -> list[tuple[float, float, float]]:
    """(centre, width, height) of the local maxima of a half-Silverman KDE, highest first."""
    n_eff = float(np.sum(w) ** 2 / np.sum(w ** 2))
    sigma = float(np.sqrt(np.cov(u, aweights=w)))
    h = max(0.5 * (0.75 * n_eff) ** -0.2 * sigma, 1e-4)
    grid = np.linspace(0.0, 1.0, 2001)
    dens = np.zeros_like(grid)
    for chunk in np.array_split(np.arange(u.size), max(1, u.size // 2000)):
        z = (grid[:, None] - u[None, chunk]) / h
        dens += np.sum(w[chunk] * np.exp(-0.5 * z * z), axis=1)
    dens /= h * math.sqrt(2.0 * math.pi)
    is_max = np.r_[False, (dens[1:-1] > dens[:-2]) & (dens[1:-1] >= dens[2:]), False]
    peaks = []
    for i in np.flatnonzero(is_max):
        half = 0.5 * dens[i]
        left = i
        while left > 0 and dens[left] > half:
            left -= 1
        right = i
        while right < grid.size - 1 and dens[right] > half:
            right += 1
        width = max((grid[right] - grid[left]) / 2.3548, h)
        peaks.append((float(grid[i]), float(width), float(dens[i])))
    peaks.sort(key=lambda p: -p[2])
    return peaks or [(float(np.median(u)), 0.25, float(u.size))]


def _theta(mu: Sequence[float], sig: Sequence[float], amp: Sequence[float], base: float,
           asymmetric: bool) -> np.ndarray:
    lo, hi = _SIGMA_BOUNDS
    mu_c = np.clip(np.asarray(mu, dtype=float), 0.0, 1.0)
    ls = np.log(np.clip(np.asarray(sig, dtype=float), lo * 1.01, hi * 0.99))
    la = np.clip(np.log(np.maximum(np.asarray(amp, dtype=float), 1e-30)), -_LOG_BOUND + 1,
                 _LOG_BOUND - 1)
    parts = [mu_c, ls, ls, la] if asymmetric else [mu_c, ls, la]
    return np.concatenate([*parts, [np.clip(math.log(max(base, 1e-30)), -_LOG_BOUND + 1,
                                             _LOG_BOUND - 1)]])


def _bounds(k: int, asymmetric: bool) -> list[tuple[float, float]]:
    ls = (math.log(_SIGMA_BOUNDS[0]), math.log(_SIGMA_BOUNDS[1]))
    la = (-_LOG_BOUND, _LOG_BOUND)
    return ([(0.0, 1.0)] * k + [ls] * (2 * k if asymmetric else k) + [la] * k + [la])


def _unpack(theta: np.ndarray, k: int, asymmetric: bool) -> dict[str, np.ndarray]:
    out = {"mu": theta[:k]}
    if asymmetric:
        out["sr"], out["sd"] = np.exp(theta[k:2 * k]), np.exp(theta[2 * k:3 * k])
        out["amp"] = np.exp(theta[3 * k:4 * k])
    else:
        out["sr"] = out["sd"] = np.exp(theta[k:2 * k])
        out["amp"] = np.exp(theta[2 * k:3 * k])
    out["base"] = np.exp(theta[-1:])
    return out


def _fit_k(u: np.ndarray, seg: tuple[np.ndarray, np.ndarray, np.ndarray], k: int,
           asymmetric: bool, starts: list[np.ndarray]) -> dict[str, Any]:
    value_grad, hessian = _make_objective(u, seg, k, asymmetric)

    scale = 1.0 / u.size  # −ln L / N: gradients O(1), so the first L-BFGS-B step is sane

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        v, g = value_grad(jnp.asarray(x))
        v = float(v) * scale
        if not math.isfinite(v):
            return 1e300, np.zeros_like(x)
        return v, np.asarray(g, dtype=np.float64) * scale

    best = None
    bounds = _bounds(k, asymmetric)
    for x0 in starts:
        res = optimize.minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                                options={"maxiter": 3000, "ftol": 1e-12, "gtol": 1e-7})
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    return {"theta": np.asarray(best.x), "nll": float(best.fun) / scale,
            "converged": bool(best.success), "hessian": hessian}


def _pulse_starts(k: int, peaks: list[tuple[float, float, float]], prev: np.ndarray | None,
                  u: np.ndarray, n: float, asymmetric: bool) -> list[np.ndarray]:
    base = 0.01 * n
    starts = []
    top = [peaks[i % len(peaks)] for i in range(k)]
    starts.append(_theta([p[0] for p in top], [p[1] for p in top],
                         [max(p[2] - base, 0.1 * p[2]) for p in top], base, asymmetric))
    if prev is not None:
        par = _unpack(prev, k - 1, asymmetric)
        used = par["mu"]
        cands = [p for p in peaks if np.all(np.abs(p[0] - used) > 2 * par["sr"])] or peaks
        new = cands[0]
        mu = [*used, new[0]]
        sr = [*par["sr"], new[1]]
        amp = [*par["amp"], max(new[2] * 0.5, 1e-3 * n)]
        if asymmetric:
            sd = [*par["sd"], new[1]]
            x = _theta(mu, sr, amp, float(par["base"][0]), True)
            x[2 * k:3 * k] = np.log(np.clip(sd, _SIGMA_BOUNDS[0] * 1.01,
                                            _SIGMA_BOUNDS[1] * 0.99))
        else:
            x = _theta(mu, sr, amp, float(par["base"][0]), False)
        starts.append(x)
    else:  # K = 1: a pulse holding all photons at their median
        q = np.quantile(u, (np.arange(k) + 0.5) / k)
        sig = np.full(k, 0.25 / k)
        starts.append(_theta(q, sig, n / (k * sig * math.sqrt(2 * math.pi)), base, asymmetric))
    return starts


def _uncertainties(theta: np.ndarray, hess: np.ndarray,
                   bounds: list[tuple[float, float]]) -> np.ndarray:
    """1σ of each fit parameter from the inverse Hessian; NaN for parameters on a bound."""
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    scale = np.maximum(np.abs(hi - lo), 1.0)
    free = (theta - lo > 1e-6 * scale) & (hi - theta > 1e-6 * scale)
    err = np.full(theta.size, np.nan)
    sub = hess[np.ix_(free, free)]
    if sub.size:
        try:
            cov = np.linalg.inv(sub)
            diag = np.diag(cov)
            err[free] = np.where(diag > 0, np.sqrt(np.abs(diag)), np.nan)
        except np.linalg.LinAlgError:
            pass
    return err


def _build_pulses(times: np.ndarray, eps: np.ndarray, expo: _Exposure, t_min: float,
                  t_max: float, max_pulses: int,
                  pulse_shape: str) -> tuple[Any, dict[str, Any]]:
    if isinstance(max_pulses, bool) or not isinstance(max_pulses, int | np.integer) \
            or not 1 <= max_pulses <= MAX_PULSES - 1:
        raise TemplateBuildError(f"max_pulses: expected an integer in [1, {MAX_PULSES - 1}], "
                                 f"got {max_pulses!r}")
    if pulse_shape not in ("gaussian", "asymmetric"):
        raise TemplateBuildError(f"pulse_shape: expected 'gaussian' or 'asymmetric', got "
                                 f"{pulse_shape!r}")
    asym = pulse_shape == "asymmetric"
    duration = t_max - t_min
    n = times.size
    u = (times - t_min) / duration
    lo, hi, val = expo.segments()
    seg = ((lo - t_min) / duration, (hi - t_min) / duration, val)
    peaks = _kde_peaks(u, 1.0 / eps)
    fits = []
    prev = None
    for k in range(1, int(max_pulses) + 1):
        fit = _fit_k(u, seg, k, asym, _pulse_starts(k, peaks, prev, u, n, asym))
        n_par = (4 if asym else 3) * k + 1
        # ln L in seconds: C(t) = C'(u) / D for every photon
        log_l = -fit["nll"] - n * math.log(duration) + float(np.sum(np.log(eps)))
        fit.update(k=k, n_params=n_par, log_l=log_l, bic=-2.0 * log_l + n_par * math.log(n))
        fits.append(fit)
        prev = fit["theta"]
        if len(fits) >= 3 and fits[-1]["bic"] > fits[-2]["bic"] > fits[-3]["bic"]:
            break  # BIC grew twice in a row: more pulses only fit noise
    best = min(fits, key=lambda f: f["bic"])
    k, theta = best["k"], best["theta"]
    hess = np.asarray(best["hessian"](jnp.asarray(theta)))
    err = _uncertainties(theta, hess, _bounds(k, asym))
    par = _unpack(theta, k, asym)
    # back to seconds and counts/s: t = t_min + D u, σ_t = D σ_u, C_t = C_u / D
    mu_t = t_min + duration * par["mu"]
    sr_t, sd_t = duration * par["sr"], duration * par["sd"]
    amp_t, base_t = par["amp"] / duration, float(par["base"][0]) / duration
    e_mu = duration * err[:k]
    if asym:
        e_sr = sr_t * err[k:2 * k]
        e_sd = sd_t * err[2 * k:3 * k]
        e_amp = amp_t * err[3 * k:4 * k]
    else:
        e_sr = e_sd = sr_t * err[k:2 * k]
        e_amp = amp_t * err[2 * k:3 * k]
    e_base = base_t * float(err[-1])
    centre = (t_min + t_max) / 2
    wide = BASELINE_WIDTH * duration
    if asym:
        template = AsymmetricGaussianPulses(
            peaks=(*map(float, mu_t), centre), sigma_rise=(*map(float, sr_t), wide),
            sigma_decay=(*map(float, sd_t), wide), amplitudes=(*map(float, amp_t), base_t))
    else:
        template = GaussianPulses(means=(*map(float, mu_t), centre),
                                  sigmas=(*map(float, sr_t), wide),
                                  amplitudes=(*map(float, amp_t), base_t))
    pulses = []
    for i in range(k):
        entry = {"mean" if not asym else "peak": float(mu_t[i]),
                 ("mean_err" if not asym else "peak_err"): float(e_mu[i])}
        if asym:
            entry.update(sigma_rise=float(sr_t[i]), sigma_rise_err=float(e_sr[i]),
                         sigma_decay=float(sd_t[i]), sigma_decay_err=float(e_sd[i]))
        else:
            entry.update(sigma=float(sr_t[i]), sigma_err=float(e_sr[i]))
        entry.update(amplitude=float(amp_t[i]), amplitude_err=float(e_amp[i]))
        pulses.append(entry)
    info = {"method": "unbinned extended maximum likelihood, L-BFGS-B with JAX gradients; "
                      "K by BIC; 1 sigma from the inverse Hessian",
            "pulse_shape": pulse_shape, "num_pulses": k, "num_components": k + 1,
            "pulses": pulses, "baseline": base_t, "baseline_err": e_base,
            "baseline_rule": f"Gaussian of width {BASELINE_WIDTH:g} x the window at its "
                             "centre, peak fitted",
            "converged": best["converged"],
            "bic_table": [{"num_pulses": f["k"], "n_params": f["n_params"],
                           "log_likelihood": f["log_l"], "bic": f["bic"],
                           "converged": f["converged"]} for f in fits]}
    return template, info


# ----------------------------------------------------------------------------------------------
# the entry point


def build_template(times: Any, kind: str, t_min: float, t_max: float, *,
                   weights: Any = None, exposure: Any = None,
                   bandwidth: str | float = "silverman", max_pulses: int = 6,
                   pulse_shape: str = "gaussian", p0: float = 0.05,
                   smoothing: float | None = None,
                   baseline: float = 1e-3) -> tuple[Any, dict[str, Any]]:
    """An emission-time template C(t) [counts/s] from photon arrival times on [t_min, t_max].

    Parameters
    ----------
    times : array (N,) [s]
        Arrival times, all inside [t_min, t_max], finite, N >= :data:`MIN_PHOTONS`.
    kind : {"kde", "blocks", "pulses"}
        Gaussian KDE (:class:`~bayeslag.sources.GaussianPulses`), smoothed Bayesian blocks
        (:class:`~bayeslag.sources.SmoothedBlocks`) or a fit of pulses
        (:class:`~bayeslag.sources.GaussianPulses` or
        :class:`~bayeslag.sources.AsymmetricGaussianPulses`); see the module docstring.
    t_min, t_max : float [s]
        The window.
    weights : array (N,), optional
        Positive photon weights (``"kde"`` only; e.g. 1/acceptance).
    exposure : (edges, values), optional
        Piecewise-constant relative exposure ε(t) of the template's band ([s] edges, values
        >= 0; 0 outside the edges): the template then estimates rate / exposure.
    bandwidth : "silverman" | "scott" | float [s]
        KDE bandwidth rule (scipy.stats.gaussian_kde's) or the kernel width in seconds.
    max_pulses : int
        Largest K tried by ``"pulses"`` (K = 1 … max_pulses, the smallest BIC wins).
    pulse_shape : {"gaussian", "asymmetric"}
        Pulse shape of ``"pulses"``.
    p0 : float
        False-alarm probability of ``astropy.stats.bayesian_blocks`` (``"blocks"``).
    smoothing : float [s], optional
        Gaussian width of ``"blocks"`` (default half the narrowest block).
    baseline : float
        Peak of the flat baseline of ``"kde"`` as a fraction of the mean rate (>= 0; 0 leaves
        it out, and C may then underflow far from the photons).

    Returns
    -------
    template : GaussianPulses | AsymmetricGaussianPulses | SmoothedBlocks
        With plain float/tuple fields, as :class:`~bayeslag.sources.SourceCard` holds them.
    info : dict
        How it was made (see the module docstring).

    Raises
    ------
    TemplateBuildError
        (a ValueError) for bad input: the message names the argument and the numbers.
    """
    t_min, t_max = _check_window(t_min, t_max)
    if kind not in KINDS:
        raise TemplateBuildError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    t = _check_times(times, t_min, t_max)
    order = np.argsort(np.asarray(times, dtype=np.float64), kind="stable")
    w = _check_weights(weights, t.size)
    if w is not None:
        if kind != "kde":
            raise TemplateBuildError(f"weights: only kind 'kde' takes photon weights, got kind "
                                     f"{kind!r} (use exposure for a time-dependent "
                                     "acceptance)")
        w = w[order]
    base = float(baseline) if isinstance(baseline, int | float) else math.nan
    if isinstance(baseline, bool) or not (math.isfinite(base) and base >= 0):
        raise TemplateBuildError(f"baseline: expected a finite fraction >= 0, got {baseline!r}")
    expo = None if exposure is None else _Exposure(exposure, t_min, t_max)
    eps = np.ones(t.size) if expo is None else _photon_exposure(t, expo)
    if kind == "kde":
        weight = (np.ones(t.size) if w is None else w) / eps
        template, info = _build_kde(t, weight, t_min, t_max, bandwidth, base)
    elif kind == "blocks":
        template, info = _build_blocks(t, eps, expo, t_min, t_max, float(p0), smoothing)
    else:
        template, info = _build_pulses(t, eps, expo or _unit_exposure(t_min, t_max), t_min,
                                       t_max, max_pulses, pulse_shape)
    template = _plain(template)
    like = _extended_log_likelihood(template, t, eps, expo or _unit_exposure(t_min, t_max))
    head = {"kind": kind, "num_photons": int(t.size), "t_min": t_min, "t_max": t_max,
            "exposure": expo is not None, "log_likelihood": like}
    return template, {**head, **info}
