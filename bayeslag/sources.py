"""Source cards (TOML data under ``models/sources``) and the jnp math of templates and spectra.

A source card describes one flare or burst the way the paper simulates it (arXiv:2412.16048,
sec. III.A, following Bolmont et al., ApJ 930 (2022) 75): redshift, observation window in time
and energy, the number of events observed, the emission-time template C(t) and the spectrum
Γ_s(E) of the signal, and background components (baseline photons, hadrons) that are flat in
time with their own spectra and a fixed fraction of the observed events. A card is parsed and
validated, never evaluated.

The physics objects are ``NamedTuple`` pytrees with pure ``jax.numpy`` methods, so every field
can become a (nuisance) parameter and be differentiated:

templates (unnormalised emission-time profiles C(t) [arbitrary units])
    :class:`GaussianPulses`, :class:`AsymmetricGaussianPulses`, :class:`PowerLawDecay`,
    :class:`Tabulated`; each has ``density(t)``, ``antiderivative(t)`` = ∫_{-∞}^t C (closed
    form), ``integral(a, b)`` (tail-stable), ``total()`` and ``sample(key, shape, lo, hi)``
    (exact draws from C restricted to [lo, hi]).
spectra (normalised on [e_min, e_max])
    :class:`PowerLaw`, :class:`PowerLawCutoff`; each has ``pdf``, ``log_pdf``, ``cdf`` and
    ``sample(key, shape)`` (exact).

:class:`SourceModel` (built by :meth:`SourceCard.model`) bundles them with the window for the
likelihood of PHYSICS.md (paper eq. realistic_pdf)::

    p(t, E | λ) = w_s Γ_s(E) C(t − Δt(E)) / N_s(λ) + Σ_k w_k Γ_k(E) / (t_max − t_min)
    N_s(λ) = ∫ Γ_s(E) [C_int(t_max − Δt(E)) − C_int(t_min − Δt(E))] dE

The card itself holds the same NamedTuples with plain Python floats and tuples (hashable);
:meth:`SourceCard.model` turns them into float64 arrays.
"""

from __future__ import annotations

import functools
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri

from bayeslag._internal import registry
from bayeslag._internal.toml import (
    CardError,
    as_float,
    check_keys,
    get_float,
    get_int,
    get_references,
    get_str,
    read_toml,
)

__all__ = [
    "AsymmetricGaussianPulses",
    "CardError",
    "GaussianPulses",
    "PowerLaw",
    "PowerLawCutoff",
    "PowerLawDecay",
    "SourceCard",
    "SourceModel",
    "Tabulated",
    "available_sources",
    "load_source",
    "load_source_file",
    "source_model",
]

_SQRT_2PI = math.sqrt(2.0 * math.pi)
# Below this |x| the Taylor series of expm1(x)/x and log1p(u·expm1(x))/x are used: their
# truncation error is below x^5/720 ≈ 1.4e-18, and the series keeps values and gradients exact
# at x = 0 (index = 1), where autodiff of the closed forms would cancel catastrophically.
_SERIES_EPS = 1e-3


# ----------------------------------------------------------------------------------------------
# small numerical helpers (jnp, differentiable)


def _f64(x: Any) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.float64)


def _exprel(x: jax.Array) -> jax.Array:
    """expm1(x)/x, equal to 1 at x = 0, with accurate gradients everywhere."""
    small = jnp.abs(x) < _SERIES_EPS
    xs = jnp.where(small, 1.0, x)
    series = 1.0 + x * (1.0 / 2 + x * (1.0 / 6 + x * (1.0 / 24 + x / 120)))
    return jnp.where(small, series, jnp.expm1(xs) / xs)


def _log1p_frac(u: jax.Array, x: jax.Array) -> jax.Array:
    """log1p(u·expm1(x))/x, equal to u at x = 0 (inverse CDF of a power law in log space).

    log(1 − u + u e^x) is the cumulant generating function of a Bernoulli(u) variable, so the
    series coefficients are its cumulants κ_n / n!.
    """
    small = jnp.abs(x) < _SERIES_EPS
    xs = jnp.where(small, 1.0, x)
    v = u * (1.0 - u)
    k3 = v * (1.0 - 2.0 * u)
    k4 = v * (1.0 - 6.0 * v)
    k5 = k3 * (1.0 - 12.0 * v)
    series = u + x * (v / 2 + x * (k3 / 6 + x * (k4 / 24 + x * k5 / 120)))
    return jnp.where(small, series, jnp.log1p(u * jnp.expm1(xs)) / xs)


def _power_integral(a: jax.Array, b: jax.Array, index: jax.Array) -> jax.Array:
    """∫_a^b t^-index dt for 0 < a, b ≤ inf, exact for index = 1 (log) and continuous through it.

    Written as a^(1−index) · L · exprel((1−index) L) with L = log(b/a), which has no
    cancellation for b ≈ a and no 0/0 at index = 1; b = inf gives a^(1−index)/(index − 1)
    for index > 1 and inf otherwise.
    """
    beta = 1.0 - index
    lo, hi = jnp.minimum(a, b), jnp.maximum(a, b)  # integrate upwards from the finite end
    log_ratio = jnp.log(hi) - jnp.log(lo)
    infinite = jnp.isinf(log_ratio)
    finite_ratio = jnp.where(infinite, 1.0, log_ratio)
    finite = finite_ratio * _exprel(beta * finite_ratio)
    converges = beta < 0.0
    tail = jnp.where(converges, -1.0 / jnp.where(converges, beta, -1.0), jnp.inf)
    value = jnp.exp(beta * jnp.log(lo)) * jnp.where(infinite, tail, finite)
    return jnp.where(b >= a, value, -value)


def _phi_diff(z_lo: jax.Array, z_hi: jax.Array) -> jax.Array:
    """Φ(z_hi) − Φ(z_lo) of the standard normal, accurate in both tails (any order of bounds).

    Where both bounds lie in the upper tail Q(z) = Φ(−z) is subtracted instead, so a window
    deep in a tail keeps full relative precision.
    """
    upper = z_lo > 0.0
    return jnp.where(upper, ndtr(-z_lo) - ndtr(-z_hi), ndtr(z_hi) - ndtr(z_lo))


def _uniform(key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    return jax.random.uniform(key, shape, dtype=jnp.float64)


def choose(key: jax.Array, weights: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """Indices drawn ∝ ``weights`` (non-negative, 1-D) with one uniform per draw.

    Zero weights are never chosen. For few categories a broadcast comparison is several times
    faster than ``searchsorted`` on CPU.
    """
    cum = jnp.cumsum(weights)
    u = _uniform(key, shape) * cum[-1]
    num = weights.shape[-1]
    if num <= 64:
        idx = jnp.sum(u[..., None] >= cum[:-1], axis=-1)
    else:
        idx = jnp.searchsorted(cum, u, side="right")
    return jnp.clip(idx, 0, num - 1)


class _TruncationTable(NamedTuple):
    """Exact standard-normal draws restricted to intervals [z_lo, z_hi] by the inverse CDF.

    Intervals lying mostly in the upper half are reflected into the lower half, where Φ and
    Φ⁻¹ (ndtr, ndtri) keep full relative precision far into the tail (to z ≈ −37, where Φ
    underflows); ``jax.random.truncated_normal`` works with erf and loses the tail beyond ~8σ.
    The per-interval constants are computed once and gathered per draw.
    """

    flip: jax.Array
    a: jax.Array
    b: jax.Array
    pa: jax.Array
    pb: jax.Array

    @classmethod
    def of(cls, z_lo: jax.Array, z_hi: jax.Array) -> _TruncationTable:
        flip = (z_lo + z_hi) > 0.0
        a = jnp.where(flip, -z_hi, z_lo)
        b = jnp.where(flip, -z_lo, z_hi)
        return cls(flip, a, b, ndtr(a), ndtr(b))

    def draw(self, u: jax.Array, index: jax.Array) -> jax.Array:
        """Draws for uniforms ``u`` in the intervals ``index``."""
        t = _TruncationTable(*(f[index] for f in self))
        x = jnp.clip(ndtri(t.pa + u * (t.pb - t.pa)), t.a, t.b)
        return jnp.where(t.flip, -x, x)


def _sample_gaussian_pieces(key: jax.Array, shape: tuple[int, ...], centers: jax.Array,
                            sigmas: jax.Array, z_lo: jax.Array, z_hi: jax.Array,
                            masses: jax.Array) -> jax.Array:
    """Draw from a mixture of truncated Gaussian pieces: a piece ∝ its mass, then inside it."""
    k_piece, k_draw = jax.random.split(key)
    table = _TruncationTable.of(z_lo, z_hi)  # per piece: Φ is evaluated K times, not per draw
    piece = choose(k_piece, masses, shape)
    z = table.draw(_uniform(k_draw, shape), piece)
    return centers[piece] + sigmas[piece] * z


def _gauss_legendre(num_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(num_nodes)


def _as_arrays(nt: Any) -> Any:
    """The same NamedTuple with every field a float64 array (cards hold floats and tuples)."""
    return type(nt)(*(_f64(f) for f in nt))


# ----------------------------------------------------------------------------------------------
# emission-time templates


class GaussianPulses(NamedTuple):
    """Sum of Gaussian pulses C(t) = Σ_k a_k exp(−(t − μ_k)² / 2σ_k²)  (a pytree).

    Attributes
    ----------
    means : array (K,) [s]
    sigmas : array (K,) [s]
        Positive widths.
    amplitudes : array (K,)
        Peak heights (not masses).
    """

    means: Any
    sigmas: Any
    amplitudes: Any

    def _params(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        return _f64(self.means), _f64(self.sigmas), _f64(self.amplitudes)

    def density(self, t: jax.Array) -> jax.Array:
        """C(t), unnormalised (peak heights as given)."""
        mu, sig, amp = self._params()
        z = (_f64(t)[..., None] - mu) / sig
        return jnp.sum(amp * jnp.exp(-0.5 * z * z), axis=-1)

    def _masses(self) -> jax.Array:
        _, sig, amp = self._params()
        return amp * sig * _SQRT_2PI

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C = Σ_k a_k σ_k √(2π) Φ((t − μ_k)/σ_k)  [s × amplitude]."""
        mu, sig, _ = self._params()
        z = (_f64(t)[..., None] - mu) / sig
        return jnp.sum(self._masses() * ndtr(z), axis=-1)

    def integral(self, a: jax.Array, b: jax.Array) -> jax.Array:
        """∫_a^b C, broadcasting; upper-tail windows use Q = 1 − Φ to avoid cancellation."""
        mu, sig, _ = self._params()
        za = (_f64(a)[..., None] - mu) / sig
        zb = (_f64(b)[..., None] - mu) / sig
        return jnp.sum(self._masses() * _phi_diff(za, zb), axis=-1)

    def total(self) -> jax.Array:
        """∫_{-∞}^{∞} C = Σ_k a_k σ_k √(2π)."""
        return jnp.sum(self._masses())

    def sample(self, key: jax.Array, shape: tuple[int, ...], lo: jax.Array,
               hi: jax.Array) -> jax.Array:
        """Exact draws from C restricted to [lo, hi] [s]: a pulse ∝ its mass there, then a
        truncated normal."""
        mu, sig, _ = self._params()
        z_lo = (_f64(lo) - mu) / sig
        z_hi = (_f64(hi) - mu) / sig
        masses = self._masses() * _phi_diff(z_lo, z_hi)
        t = _sample_gaussian_pieces(key, tuple(shape), mu, sig, z_lo, z_hi, masses)
        return jnp.clip(t, lo, hi)  # μ + σ·z can round just outside


class AsymmetricGaussianPulses(NamedTuple):
    """Pulses with different rise and decay widths (a pytree).

    C(t) = Σ_k a_k exp(−(t − p_k)² / 2σ_{r,k}²) for t < p_k and a_k exp(−(t − p_k)² / 2σ_{d,k}²)
    for t ≥ p_k: each pulse is two half-Gaussians joined at its peak.

    Attributes
    ----------
    peaks : array (K,) [s]
    sigma_rise, sigma_decay : array (K,) [s]
    amplitudes : array (K,)
        Peak heights.
    """

    peaks: Any
    sigma_rise: Any
    sigma_decay: Any
    amplitudes: Any

    def _params(self) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        return (_f64(self.peaks), _f64(self.sigma_rise), _f64(self.sigma_decay),
                _f64(self.amplitudes))

    def density(self, t: jax.Array) -> jax.Array:
        """C(t), unnormalised."""
        p, sr, sd, amp = self._params()
        d = _f64(t)[..., None] - p
        sig = jnp.where(d < 0.0, sr, sd)
        z = d / sig
        return jnp.sum(amp * jnp.exp(-0.5 * z * z), axis=-1)

    def _piece_terms(self, a: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Mass of the rising and of the decaying half of each pulse inside [a, b]."""
        p, sr, sd, amp = self._params()
        da = _f64(a)[..., None] - p
        db = _f64(b)[..., None] - p
        # rising half lives on (−∞, p]: clip the bounds there (z ≤ 0, Φ form is accurate)
        rise = _phi_diff(jnp.minimum(da, 0.0) / sr, jnp.minimum(db, 0.0) / sr)
        # decaying half lives on [p, ∞): clip there (z ≥ 0, Q form is accurate)
        decay = _phi_diff(jnp.maximum(da, 0.0) / sd, jnp.maximum(db, 0.0) / sd)
        return amp * sr * _SQRT_2PI * rise, amp * sd * _SQRT_2PI * decay

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C, piecewise closed form (Φ on the rise, Φ − 1/2 on the decay)."""
        p, sr, sd, amp = self._params()
        d = _f64(t)[..., None] - p
        rise = amp * sr * _SQRT_2PI * ndtr(jnp.minimum(d, 0.0) / sr)
        decay = amp * sd * _SQRT_2PI * (ndtr(jnp.maximum(d, 0.0) / sd) - 0.5)
        return jnp.sum(rise + decay, axis=-1)

    def integral(self, a: jax.Array, b: jax.Array) -> jax.Array:
        """∫_a^b C, broadcasting, tail-stable on both halves."""
        rise, decay = self._piece_terms(a, b)
        return jnp.sum(rise + decay, axis=-1)

    def total(self) -> jax.Array:
        """∫ C = Σ_k a_k (σ_r + σ_d) √(2π) / 2."""
        _, sr, sd, amp = self._params()
        return jnp.sum(amp * (sr + sd)) * (0.5 * _SQRT_2PI)

    def sample(self, key: jax.Array, shape: tuple[int, ...], lo: jax.Array,
               hi: jax.Array) -> jax.Array:
        """Exact draws from C restricted to [lo, hi] [s]: one of the 2K half-normal pieces ∝
        its mass there, then a truncated normal inside that piece."""
        p, sr, sd, _ = self._params()
        lo, hi = _f64(lo), _f64(hi)
        rise, decay = self._piece_terms(lo, hi)
        centers = jnp.concatenate([p, p])
        sigmas = jnp.concatenate([sr, sd])
        z_lo = jnp.concatenate([(lo - p) / sr, jnp.maximum(lo - p, 0.0) / sd])
        z_hi = jnp.concatenate([jnp.minimum(hi - p, 0.0) / sr, (hi - p) / sd])
        masses = jnp.concatenate([rise, decay])
        t = _sample_gaussian_pieces(key, tuple(shape), centers, sigmas, z_lo, z_hi, masses)
        return jnp.clip(t, lo, hi)  # μ + σ·z can round just outside


class PowerLawDecay(NamedTuple):
    """Power-law decay C(t) = t^−index for t ≥ t_start, 0 before (a pytree; GRB afterglows).

    Attributes
    ----------
    index : float
        Decay index α (any real; α ≤ 1 has infinite total mass but finite integrals on finite
        windows; α = 1 is handled exactly with logarithms).
    t_start : float [s]
        Start of the emission, > 0 (time after the burst trigger T0).
    """

    index: Any
    t_start: Any

    def density(self, t: jax.Array) -> jax.Array:
        """C(t) = t^−index for t ≥ t_start, else 0."""
        t = _f64(t)
        s = _f64(self.t_start)
        on = t >= s
        ts = jnp.where(on, t, s)
        return jnp.where(on, jnp.exp(-_f64(self.index) * jnp.log(ts)), 0.0)

    def integral(self, a: jax.Array, b: jax.Array) -> jax.Array:
        """∫_a^b C, broadcasting, exact for index = 1 and free of cancellation."""
        s = _f64(self.t_start)
        return _power_integral(jnp.maximum(_f64(a), s), jnp.maximum(_f64(b), s),
                               _f64(self.index))

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C = ∫_{t_start}^{max(t, t_start)} τ^−index dτ (finite for any finite t)."""
        return self.integral(self.t_start, t)

    def total(self) -> jax.Array:
        """∫ C = t_start^(1−α)/(α − 1) for α > 1, +inf otherwise."""
        idx = _f64(self.index)
        s = _f64(self.t_start)
        safe = jnp.where(idx > 1.0, idx, 2.0)
        return jnp.where(idx > 1.0, jnp.exp((1.0 - safe) * jnp.log(s)) / (safe - 1.0), jnp.inf)

    def sample(self, key: jax.Array, shape: tuple[int, ...], lo: jax.Array,
               hi: jax.Array) -> jax.Array:
        """Exact draws from C restricted to [lo, hi] by the inverse CDF in log t [s]."""
        s = _f64(self.t_start)
        a = jnp.maximum(_f64(lo), s)
        b = jnp.maximum(_f64(hi), s)
        log_ratio = jnp.log(b) - jnp.log(a)
        beta = 1.0 - _f64(self.index)
        u = _uniform(key, tuple(shape))
        y = log_ratio * _log1p_frac(u, beta * log_ratio)
        return jnp.clip(a * jnp.exp(y), a, b)


class Tabulated(NamedTuple):
    """Piecewise-constant template: C(t) = heights[j] on [edges[j], edges[j+1]) (a pytree).

    Zero outside [edges[0], edges[-1]). Built by hand or from photon arrival times with
    :meth:`from_times` (e.g. the low-energy photons of a flare, whose lag is negligible).

    Attributes
    ----------
    edges : array (M+1,) [s]
        Strictly increasing bin edges.
    heights : array (M,)
        Non-negative heights (e.g. a rate in counts/s).
    """

    edges: Any
    heights: Any

    @classmethod
    def from_times(cls, times: Any, bins: int | Any = 50,
                   range: tuple[float, float] | None = None) -> Tabulated:
        """Histogram of arrival times as a rate template (heights in counts per second).

        Parameters
        ----------
        times : array [s]
        bins : int or array of edges [s]
            As for ``numpy.histogram``.
        range : (float, float), optional [s]
            Range of the histogram when ``bins`` is an int (default: min and max of times).
        """
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        if times.size == 0:
            raise ValueError("Tabulated.from_times needs at least one time")
        counts, edges = np.histogram(times, bins=bins, range=range)
        widths = np.diff(edges)
        return cls(edges=jnp.asarray(edges), heights=jnp.asarray(counts / widths))

    def _cumulative(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        edges, h = _f64(self.edges), _f64(self.heights)
        cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(h * jnp.diff(edges))])
        return edges, h, cum

    def density(self, t: jax.Array) -> jax.Array:
        """C(t): the height of the bin holding t, 0 outside the table."""
        edges, h = _f64(self.edges), _f64(self.heights)
        t = _f64(t)
        idx = jnp.clip(jnp.searchsorted(edges, t, side="right") - 1, 0, h.shape[0] - 1)
        inside = (t >= edges[0]) & (t < edges[-1])
        return jnp.where(inside, h[idx], 0.0)

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C: cumulative sum of the full bins plus the partial one."""
        edges, h, cum = self._cumulative()
        tc = jnp.clip(_f64(t), edges[0], edges[-1])
        idx = jnp.clip(jnp.searchsorted(edges, tc, side="right") - 1, 0, h.shape[0] - 1)
        return cum[idx] + h[idx] * (tc - edges[idx])

    def integral(self, a: jax.Array, b: jax.Array) -> jax.Array:
        """∫_a^b C, broadcasting."""
        return self.antiderivative(b) - self.antiderivative(a)

    def total(self) -> jax.Array:
        """∫ C = Σ_j heights_j × width_j."""
        return self._cumulative()[2][-1]

    def sample(self, key: jax.Array, shape: tuple[int, ...], lo: jax.Array,
               hi: jax.Array) -> jax.Array:
        """Exact draws from C restricted to [lo, hi] by the inverse of the piecewise-linear
        CDF [s]."""
        edges, h, cum = self._cumulative()
        lo_c = jnp.clip(_f64(lo), edges[0], edges[-1])
        hi_c = jnp.clip(_f64(hi), edges[0], edges[-1])
        f_lo, f_hi = self.antiderivative(lo_c), self.antiderivative(hi_c)
        target = f_lo + _uniform(key, tuple(shape)) * (f_hi - f_lo)
        # side="right": zero-height bins (flat steps of cum) are never chosen
        idx = jnp.clip(jnp.searchsorted(cum, target, side="right") - 1, 0, h.shape[0] - 1)
        h_safe = jnp.where(h[idx] > 0.0, h[idx], 1.0)
        t = edges[idx] + (target - cum[idx]) / h_safe
        return jnp.clip(t, lo_c, hi_c)


Template = GaussianPulses | AsymmetricGaussianPulses | PowerLawDecay | Tabulated


# ----------------------------------------------------------------------------------------------
# spectra


class PowerLaw(NamedTuple):
    """Power-law spectrum dN/dE ∝ E^−index, normalised on [e_min, e_max] (a pytree).

    Attributes
    ----------
    index : float
        Photon index γ (any real; γ = 1 exact).
    e_min, e_max : float [TeV]
    """

    index: Any
    e_min: Any
    e_max: Any

    def _log_norm(self) -> jax.Array:
        beta = 1.0 - _f64(self.index)
        log_lo = jnp.log(_f64(self.e_min))
        width = jnp.log(_f64(self.e_max)) - log_lo
        return beta * log_lo + jnp.log(width) + jnp.log(_exprel(beta * width))

    def log_pdf(self, energy: jax.Array) -> jax.Array:
        """log of the normalised density [log TeV^-1]; −inf outside [e_min, e_max]."""
        e = _f64(energy)
        inside = (e >= _f64(self.e_min)) & (e <= _f64(self.e_max))
        es = jnp.where(inside, e, _f64(self.e_min))
        return jnp.where(inside, -_f64(self.index) * jnp.log(es) - self._log_norm(), -jnp.inf)

    def pdf(self, energy: jax.Array) -> jax.Array:
        """Normalised density [TeV^-1]; 0 outside [e_min, e_max]."""
        return jnp.exp(self.log_pdf(energy))

    def cdf(self, energy: jax.Array) -> jax.Array:
        """P(E' ≤ E)."""
        beta = 1.0 - _f64(self.index)
        log_lo = jnp.log(_f64(self.e_min))
        width = jnp.log(_f64(self.e_max)) - log_lo
        e = jnp.clip(_f64(energy), _f64(self.e_min), _f64(self.e_max))
        y = jnp.log(e) - log_lo
        return (y * _exprel(beta * y)) / (width * _exprel(beta * width))

    def ppf(self, u: jax.Array) -> jax.Array:
        """Inverse CDF [TeV] (exact, also for index = 1)."""
        beta = 1.0 - _f64(self.index)
        log_lo = jnp.log(_f64(self.e_min))
        width = jnp.log(_f64(self.e_max)) - log_lo
        e = jnp.exp(log_lo + width * _log1p_frac(_f64(u), beta * width))
        return jnp.clip(e, _f64(self.e_min), _f64(self.e_max))

    def sample(self, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
        """Exact draws by the inverse CDF [TeV]."""
        return self.ppf(_uniform(key, tuple(shape)))


# Composite Gauss–Legendre rule in log E for the cutoff power law: the integrand
# exp((1−γ)x − e^x/E_cut) is entire, and 8 panels × 32 nodes reach 1e-13 relative accuracy
# against scipy.integrate.quad for E_cut from 0.1 E_min to 100 E_max over 3 decades in energy
# (tests/test_sources.py::test_cutoff_normalisation_vs_quad).
_CUTOFF_PANELS = 8
_CUTOFF_NODES = 32


def _cutoff_integral(log_lo: jax.Array, log_hi: jax.Array, index: jax.Array,
                     e_cut: jax.Array) -> jax.Array:
    """∫_{e^log_lo}^{e^log_hi} E^−γ exp(−E/E_cut) dE by composite Gauss–Legendre in log E."""
    x, w = _gauss_legendre(_CUTOFF_NODES)
    log_lo = log_lo[..., None, None]
    panel = (log_hi[..., None, None] - log_lo) / _CUTOFF_PANELS
    starts = log_lo + panel * jnp.arange(_CUTOFF_PANELS)[:, None]
    nodes = starts + 0.5 * panel * (1.0 + x)
    integrand = jnp.exp((1.0 - index) * nodes - jnp.exp(nodes) / e_cut)
    return jnp.sum(0.5 * panel * w * integrand, axis=(-2, -1))


class PowerLawCutoff(NamedTuple):
    """Cutoff power law dN/dE ∝ E^−index exp(−E/e_cut), normalised on [e_min, e_max].

    The normalisation and CDF use an 8 × 32-node composite Gauss–Legendre rule in log E
    (relative accuracy 1e-13); sampling is exact (rejection from the pure power law).

    Attributes
    ----------
    index : float
    e_cut : float [TeV]
    e_min, e_max : float [TeV]
    """

    index: Any
    e_cut: Any
    e_min: Any
    e_max: Any

    def _norm(self) -> jax.Array:
        return _cutoff_integral(jnp.log(_f64(self.e_min)), jnp.log(_f64(self.e_max)),
                                _f64(self.index), _f64(self.e_cut))

    def log_pdf(self, energy: jax.Array) -> jax.Array:
        """log of the normalised density [log TeV^-1]; −inf outside [e_min, e_max]."""
        e = _f64(energy)
        inside = (e >= _f64(self.e_min)) & (e <= _f64(self.e_max))
        es = jnp.where(inside, e, _f64(self.e_min))
        val = -_f64(self.index) * jnp.log(es) - es / _f64(self.e_cut) - jnp.log(self._norm())
        return jnp.where(inside, val, -jnp.inf)

    def pdf(self, energy: jax.Array) -> jax.Array:
        """Normalised density [TeV^-1]; 0 outside [e_min, e_max]."""
        return jnp.exp(self.log_pdf(energy))

    def cdf(self, energy: jax.Array) -> jax.Array:
        """P(E' ≤ E) by the same quadrature on [e_min, E]."""
        e = jnp.clip(_f64(energy), _f64(self.e_min), _f64(self.e_max))
        log_lo = jnp.broadcast_to(jnp.log(_f64(self.e_min)), e.shape)
        part = _cutoff_integral(log_lo, jnp.log(e), _f64(self.index), _f64(self.e_cut))
        return part / self._norm()

    def sample(self, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
        """Exact draws [TeV]: power-law proposals accepted with probability
        exp(−(E − e_min)/e_cut) ≤ 1, repeated (``lax.while_loop``) until every slot holds an
        accepted draw. The expected number of rounds grows like log(size)/acceptance."""
        shape = tuple(shape)
        proposal = PowerLaw(self.index, self.e_min, self.e_max)
        e_min, e_cut = _f64(self.e_min), _f64(self.e_cut)

        def body(state):
            k, out, done = state
            k, k_e, k_u = jax.random.split(k, 3)
            e = proposal.sample(k_e, shape)
            accept = ~done & (_uniform(k_u, shape) < jnp.exp(-(e - e_min) / e_cut))
            return k, jnp.where(accept, e, out), done | accept

        init = (key, jnp.zeros(shape, jnp.float64), jnp.zeros(shape, bool))
        _, out, _ = jax.lax.while_loop(lambda s: ~jnp.all(s[2]), body, init)
        return out


Spectrum = PowerLaw | PowerLawCutoff


# ----------------------------------------------------------------------------------------------
# the source model pytree (what the likelihood and the simulator consume)


class SourceModel(NamedTuple):
    """A source as a pytree of float64 arrays: template, spectra, fractions and window.

    Attributes
    ----------
    template : GaussianPulses | AsymmetricGaussianPulses | PowerLawDecay | Tabulated
        Emission-time profile C(t) of the signal.
    spectrum : PowerLaw | PowerLawCutoff
        Signal spectrum Γ_s(E), normalised on the energy window.
    background_spectra : tuple of spectra
        Γ_k(E) of each background component (flat in time).
    background_fractions : array (K,)
        w_k: fraction of the observed events in background k.
    t_min, t_max : array [s]
    e_min, e_max : array [TeV]
    e_ref : array [TeV]
        Reference energy of the delay.
    redshift : array
    """

    template: Any
    spectrum: Any
    background_spectra: tuple
    background_fractions: Any
    t_min: Any
    t_max: Any
    e_min: Any
    e_max: Any
    e_ref: Any
    redshift: Any

    @property
    def signal_fraction(self) -> jax.Array:
        """w_s = 1 − Σ_k w_k."""
        return 1.0 - jnp.sum(_f64(self.background_fractions))

    @property
    def duration(self) -> jax.Array:
        """t_max − t_min [s] (the time normalisation N_b of a flat background)."""
        return _f64(self.t_max) - _f64(self.t_min)


# ----------------------------------------------------------------------------------------------
# the card


@dataclass(frozen=True)
class SourceCard:
    """A source as data (frozen, hashable): what the paper's simulation of it needs.

    Attributes
    ----------
    name, title, instrument : str
    redshift : float
    t_min, t_max : float [s]
        Observation window in time.
    e_min, e_max : float [TeV]
        Observation window in energy.
    num_events : int
        Events observed in the window (the "standard" statistics).
    e_ref : float [TeV]
        Reference energy of the delay (0 unless stated).
    template : GaussianPulses | AsymmetricGaussianPulses | PowerLawDecay | Tabulated
        With float/tuple fields.
    spectrum : PowerLaw | PowerLawCutoff
    backgrounds : tuple of (name, fraction, spectrum)
    references : tuple of str
    approximate : bool
        True when the values approximate, rather than follow, the published analysis.
    note : str
        What the values approximate or follow.
    path : str
        The card file.
    """

    name: str
    title: str
    instrument: str
    redshift: float
    t_min: float
    t_max: float
    e_min: float
    e_max: float
    num_events: int
    e_ref: float
    template: Any
    spectrum: Any
    backgrounds: tuple[tuple[str, float, Any], ...] = ()
    references: tuple[str, ...] = ()
    approximate: bool = False
    note: str = ""
    path: str = ""
    aliases: tuple[str, ...] = ()

    @property
    def signal_fraction(self) -> float:
        """w_s = 1 − Σ_k w_k."""
        return 1.0 - sum(f for _, f, _ in self.backgrounds)

    @property
    def background_names(self) -> tuple[str, ...]:
        return tuple(n for n, _, _ in self.backgrounds)

    @property
    def template_kind(self) -> str:
        return _TEMPLATE_KIND_OF[type(self.template)]

    @property
    def spectrum_kind(self) -> str:
        return _SPECTRUM_KIND_OF[type(self.spectrum)]

    def model(self) -> SourceModel:
        """The card as a :class:`SourceModel` pytree of float64 arrays."""
        return SourceModel(
            template=_as_arrays(self.template),
            spectrum=_as_arrays(self.spectrum),
            background_spectra=tuple(_as_arrays(s) for _, _, s in self.backgrounds),
            background_fractions=jnp.asarray([f for _, f, _ in self.backgrounds],
                                             dtype=jnp.float64).reshape(-1),
            t_min=_f64(self.t_min), t_max=_f64(self.t_max),
            e_min=_f64(self.e_min), e_max=_f64(self.e_max),
            e_ref=_f64(self.e_ref), redshift=_f64(self.redshift),
        )


def source_model(card: SourceCard | str | Path) -> SourceModel:
    """The :class:`SourceModel` pytree of a card (object, built-in name or path)."""
    return load_source(card).model()


# ----------------------------------------------------------------------------------------------
# parsing

_CARD_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-.]*$")
_TOP_KEYS = {"name", "title", "instrument", "redshift", "num_events", "e_ref", "approximate",
             "note", "references", "aliases", "window", "signal", "backgrounds"}
_TOP_REQUIRED = {"name", "redshift", "num_events", "window", "signal"}
_WINDOW_KEYS = {"t_min", "t_max", "e_min", "e_max"}
_SIGNAL_KEYS = {"template", "spectrum"}
_BACKGROUND_KEYS = {"name", "fraction", "spectrum"}

_TEMPLATE_KEYS: dict[str, tuple[str, ...]] = {
    "gaussians": ("means", "sigmas", "amplitudes"),
    "asymmetric_gaussians": ("peaks", "sigma_rise", "sigma_decay", "amplitudes"),
    "power_law_decay": ("index", "t_start"),
    "tabulated": ("edges", "heights"),
}
_TEMPLATE_KIND_OF = {GaussianPulses: "gaussians", AsymmetricGaussianPulses: "asymmetric_gaussians",
                     PowerLawDecay: "power_law_decay", Tabulated: "tabulated"}
_SPECTRUM_KEYS: dict[str, tuple[str, ...]] = {
    "power_law": ("index",),
    "power_law_cutoff": ("index", "e_cut"),
}
_SPECTRUM_KIND_OF = {PowerLaw: "power_law", PowerLawCutoff: "power_law_cutoff"}


def _get_table(path: Path, table: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    if key not in table:
        raise CardError(path, f"{where}{key}", "missing required table")
    value = table[key]
    if not isinstance(value, dict):
        raise CardError(path, f"{where}{key}", f"expected a table [{where}{key}], got "
                        f"{type(value).__name__}")
    return value


def _get_float_list(path: Path, table: dict[str, Any], key: str, where: str
                    ) -> tuple[float, ...]:
    value = table[key]
    if not isinstance(value, list) or not value:
        raise CardError(path, f"{where}{key}", "expected a non-empty array of numbers, got "
                        f"{type(value).__name__} {value!r}")
    return tuple(as_float(path, v, f"{where}{key}[{i}]") for i, v in enumerate(value))


def _require_positive(path: Path, values: tuple[float, ...] | float, key: str,
                      what: str = "positive") -> None:
    vals = values if isinstance(values, tuple) else (values,)
    for i, v in enumerate(vals):
        if not v > 0.0:
            suffix = f"[{i}]" if isinstance(values, tuple) else ""
            raise CardError(path, f"{key}{suffix}", f"expected a {what} number, got {v!r}")


def _get_kind(path: Path, table: dict[str, Any], where: str, kinds: dict[str, Any]) -> str:
    kind = get_str(path, table, "kind", where, code_check=True)
    if kind not in kinds:
        raise CardError(path, f"{where}kind", f"unknown kind {kind!r}; expected one of "
                        f"{', '.join(kinds)}")
    return kind


def _parse_template(path: Path, table: dict[str, Any], t_min: float, t_max: float) -> Any:
    where = "signal.template."
    kind = _get_kind(path, table, where, _TEMPLATE_KEYS)
    keys = _TEMPLATE_KEYS[kind]
    check_keys(path, table, where, {"kind", *keys}, {"kind", *keys})
    if kind == "power_law_decay":
        index = get_float(path, table, "index", where)
        t_start = get_float(path, table, "t_start", where)
        _require_positive(path, t_start, f"{where}t_start")
        if t_start >= t_max:
            raise CardError(path, f"{where}t_start", f"the emission starts at {t_start} s, "
                            f"after the window ends (t_max = {t_max} s)")
        return PowerLawDecay(index=index, t_start=t_start)
    lists = {k: _get_float_list(path, table, k, where) for k in keys}
    if kind == "tabulated":
        edges, heights = lists["edges"], lists["heights"]
        if len(edges) != len(heights) + 1:
            raise CardError(path, f"{where}heights", f"expected len(edges) − 1 = "
                            f"{len(edges) - 1} heights, got {len(heights)}")
        if any(b <= a for a, b in itertools.pairwise(edges)):
            raise CardError(path, f"{where}edges", "expected strictly increasing edges")
        if any(h < 0 for h in heights) or not any(h > 0 for h in heights):
            raise CardError(path, f"{where}heights", "expected non-negative heights, "
                            "at least one positive")
        if edges[0] >= t_max or edges[-1] <= t_min:
            raise CardError(path, f"{where}edges", f"the table [{edges[0]}, {edges[-1]}] s "
                            f"does not overlap the window [{t_min}, {t_max}] s")
        return Tabulated(edges=edges, heights=heights)
    lengths = {k: len(v) for k, v in lists.items()}
    if len(set(lengths.values())) != 1:
        first = keys[0]
        for k in keys[1:]:
            if lengths[k] != lengths[first]:
                raise CardError(path, f"{where}{k}", f"expected {lengths[first]} values (as "
                                f"many as {first}), got {lengths[k]}")
    for k in keys[1:]:  # widths and amplitudes; means/peaks may be any real
        _require_positive(path, lists[k], f"{where}{k}")
    if kind == "gaussians":
        return GaussianPulses(means=lists["means"], sigmas=lists["sigmas"],
                              amplitudes=lists["amplitudes"])
    return AsymmetricGaussianPulses(peaks=lists["peaks"], sigma_rise=lists["sigma_rise"],
                                    sigma_decay=lists["sigma_decay"],
                                    amplitudes=lists["amplitudes"])


def _parse_spectrum(path: Path, table: dict[str, Any], where: str, e_min: float,
                    e_max: float) -> Any:
    kind = _get_kind(path, table, where, _SPECTRUM_KEYS)
    keys = _SPECTRUM_KEYS[kind]
    check_keys(path, table, where, {"kind", *keys}, {"kind", *keys})
    index = get_float(path, table, "index", where)
    if kind == "power_law":
        return PowerLaw(index=index, e_min=e_min, e_max=e_max)
    e_cut = get_float(path, table, "e_cut", where)
    _require_positive(path, e_cut, f"{where}e_cut")
    return PowerLawCutoff(index=index, e_cut=e_cut, e_min=e_min, e_max=e_max)


def _parse_source(path: Path, data: dict[str, Any]) -> SourceCard:
    check_keys(path, data, "", _TOP_KEYS, _TOP_REQUIRED)
    name = get_str(path, data, "name")
    if not _CARD_NAME.match(name):
        raise CardError(path, "name", f"card name {name!r} must start with a letter and "
                        "contain only letters, digits, '_', '-' and '.'")
    redshift = get_float(path, data, "redshift")
    if redshift < 0.0:
        raise CardError(path, "redshift", f"expected a redshift >= 0, got {redshift}")
    num_events = get_int(path, data, "num_events")
    if num_events < 1:
        raise CardError(path, "num_events", f"expected a positive integer, got {num_events}")
    e_ref = get_float(path, data, "e_ref", default=0.0)
    if e_ref < 0.0:
        raise CardError(path, "e_ref", f"expected a reference energy >= 0 TeV, got {e_ref}")
    approximate = data.get("approximate", False)
    if not isinstance(approximate, bool):
        raise CardError(path, "approximate", f"expected true or false, got {approximate!r}")

    window = _get_table(path, data, "window", "")
    check_keys(path, window, "window.", _WINDOW_KEYS, _WINDOW_KEYS)
    t_min, t_max, e_min, e_max = (get_float(path, window, k, "window.")
                                  for k in ("t_min", "t_max", "e_min", "e_max"))
    if t_min >= t_max:
        raise CardError(path, "window.t_max", f"expected t_max > t_min, got t_min = {t_min} s, "
                        f"t_max = {t_max} s")
    _require_positive(path, e_min, "window.e_min")
    if e_min >= e_max:
        raise CardError(path, "window.e_max", f"expected e_max > e_min, got e_min = {e_min} "
                        f"TeV, e_max = {e_max} TeV")

    signal = _get_table(path, data, "signal", "")
    check_keys(path, signal, "signal.", _SIGNAL_KEYS, _SIGNAL_KEYS)
    template = _parse_template(path, _get_table(path, signal, "template", "signal."),
                               t_min, t_max)
    spectrum = _parse_spectrum(path, _get_table(path, signal, "spectrum", "signal."),
                               "signal.spectrum.", e_min, e_max)

    raw_bgs = data.get("backgrounds", [])
    if not isinstance(raw_bgs, list):
        raise CardError(path, "backgrounds", "expected an array of tables [[backgrounds]]")
    backgrounds: list[tuple[str, float, Any]] = []
    for i, raw in enumerate(raw_bgs):
        where = f"backgrounds[{i}]."
        if not isinstance(raw, dict):
            raise CardError(path, f"backgrounds[{i}]", "expected a table with keys name, "
                            "fraction and [spectrum]")
        check_keys(path, raw, where, _BACKGROUND_KEYS, _BACKGROUND_KEYS)
        bg_name = get_str(path, raw, "name", where, code_check=True)
        if bg_name in (b[0] for b in backgrounds):
            raise CardError(path, f"{where}name", f"duplicate background name {bg_name!r}")
        fraction = get_float(path, raw, "fraction", where)
        if not 0.0 <= fraction < 1.0:
            raise CardError(path, f"{where}fraction", f"expected a fraction in [0, 1), got "
                            f"{fraction}")
        bg_spec = _parse_spectrum(path, _get_table(path, raw, "spectrum", where),
                                  f"{where}spectrum.", e_min, e_max)
        backgrounds.append((bg_name, fraction, bg_spec))
    total = sum(b[1] for b in backgrounds)
    if total >= 1.0:
        raise CardError(path, "backgrounds", f"background fractions sum to {total:g} >= 1; "
                        "the signal fraction 1 − Σ fractions must be positive")

    aliases = data.get("aliases", [])
    if not isinstance(aliases, list) or not all(isinstance(a, str) for a in aliases):
        raise CardError(path, "aliases", "expected a list of strings")
    return SourceCard(
        name=name,
        title=get_str(path, data, "title", default=name),
        instrument=get_str(path, data, "instrument", default="", code_check=True),
        redshift=redshift,
        t_min=t_min, t_max=t_max, e_min=e_min, e_max=e_max,
        num_events=num_events,
        e_ref=e_ref,
        template=template,
        spectrum=spectrum,
        backgrounds=tuple(backgrounds),
        references=get_references(path, data),
        approximate=approximate,
        note=get_str(path, data, "note", default=""),
        path=str(path),
        aliases=tuple(aliases),
    )


def load_source_file(path: str | Path) -> SourceCard:
    """Parse and validate one source card file (anywhere on disk)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"source card file not found: {path}")
    return _parse_source(path, read_toml(path))


@functools.cache
def _load_cached(path: str) -> SourceCard:
    return load_source_file(path)


def available_sources() -> list[str]:
    """Names of the built-in source cards, in a stable order (sorted by file name)."""
    return registry.canonical_names("sources")


def load_source(name_or_path: str | Path | SourceCard) -> SourceCard:
    """Load a source card by built-in name (case-insensitive) or by file path.

    Raises
    ------
    KeyError
        For an unknown name; the message lists the available names.
    CardError
        For a malformed card; the message names the file and the key.
    """
    if isinstance(name_or_path, SourceCard):
        return name_or_path
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or registry.looks_like_path(text):
        return _load_cached(str(Path(text).resolve()))
    return _load_cached(str(registry.lookup("sources", text)))
