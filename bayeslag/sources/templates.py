"""Emission-time templates C(t): unnormalised profiles [arbitrary units] as jnp pytrees.

:class:`GaussianPulses`, :class:`AsymmetricGaussianPulses`, :class:`PowerLawDecay`,
:class:`Tabulated` and :class:`SmoothedBlocks` are ``NamedTuple`` pytrees with pure
``jax.numpy`` methods, so every field can become a (nuisance) parameter and be
differentiated. Each has ``density(t)``, ``antiderivative(t)`` = ∫_{-∞}^t C (closed form),
``integral(a, b)`` (tail-stable), ``total()`` and ``sample(key, shape, lo, hi)`` (exact
draws from C restricted to [lo, hi]);
:class:`SmoothedBlocks` (a Bayesian-blocks light curve convolved with a Gaussian, the template
built from photon times) also has a log-space ``log_density``. :data:`Template` is their union.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import log_ndtr, ndtr

from bayeslag.sources.numerics import (
    SQRT_2PI,
    choose,
    f64,
    log1p_frac,
    phi_diff,
    power_integral,
    sample_gaussian_pieces,
    uniform,
)

__all__ = [
    "AsymmetricGaussianPulses",
    "GaussianPulses",
    "PowerLawDecay",
    "SmoothedBlocks",
    "Tabulated",
    "Template",
    "smoothed_step_tail",
]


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
        return f64(self.means), f64(self.sigmas), f64(self.amplitudes)

    def density(self, t: jax.Array) -> jax.Array:
        """C(t), unnormalised (peak heights as given)."""
        mu, sig, amp = self._params()
        z = (f64(t)[..., None] - mu) / sig
        return jnp.sum(amp * jnp.exp(-0.5 * z * z), axis=-1)

    def _masses(self) -> jax.Array:
        _, sig, amp = self._params()
        return amp * sig * SQRT_2PI

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C = Σ_k a_k σ_k √(2π) Φ((t − μ_k)/σ_k)  [s × amplitude]."""
        mu, sig, _ = self._params()
        z = (f64(t)[..., None] - mu) / sig
        return jnp.sum(self._masses() * ndtr(z), axis=-1)

    def integral(self, a: jax.Array, b: jax.Array) -> jax.Array:
        """∫_a^b C, broadcasting; upper-tail windows use Q = 1 − Φ to avoid cancellation."""
        mu, sig, _ = self._params()
        za = (f64(a)[..., None] - mu) / sig
        zb = (f64(b)[..., None] - mu) / sig
        return jnp.sum(self._masses() * phi_diff(za, zb), axis=-1)

    def total(self) -> jax.Array:
        """∫_{-∞}^{∞} C = Σ_k a_k σ_k √(2π)."""
        return jnp.sum(self._masses())

    def sample(self, key: jax.Array, shape: tuple[int, ...], lo: jax.Array,
               hi: jax.Array) -> jax.Array:
        """Exact draws from C restricted to [lo, hi] [s].

        A pulse is chosen ∝ its mass there, then a truncated normal drawn.
        """
        mu, sig, _ = self._params()
        z_lo = (f64(lo) - mu) / sig
        z_hi = (f64(hi) - mu) / sig
        masses = self._masses() * phi_diff(z_lo, z_hi)
        t = sample_gaussian_pieces(key, tuple(shape), mu, sig, z_lo, z_hi, masses)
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
        return (f64(self.peaks), f64(self.sigma_rise), f64(self.sigma_decay),
                f64(self.amplitudes))

    def density(self, t: jax.Array) -> jax.Array:
        """C(t), unnormalised."""
        p, sr, sd, amp = self._params()
        d = f64(t)[..., None] - p
        sig = jnp.where(d < 0.0, sr, sd)
        z = d / sig
        return jnp.sum(amp * jnp.exp(-0.5 * z * z), axis=-1)

    def _piece_terms(self, a: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Mass of the rising and of the decaying half of each pulse inside [a, b]."""
        p, sr, sd, amp = self._params()
        da = f64(a)[..., None] - p
        db = f64(b)[..., None] - p
        # rising half lives on (−∞, p]: clip the bounds there (z ≤ 0, Φ form is accurate)
        rise = phi_diff(jnp.minimum(da, 0.0) / sr, jnp.minimum(db, 0.0) / sr)
        # decaying half lives on [p, ∞): clip there (z ≥ 0, Q form is accurate)
        decay = phi_diff(jnp.maximum(da, 0.0) / sd, jnp.maximum(db, 0.0) / sd)
        return amp * sr * SQRT_2PI * rise, amp * sd * SQRT_2PI * decay

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C, piecewise closed form (Φ on the rise, Φ − 1/2 on the decay)."""
        p, sr, sd, amp = self._params()
        d = f64(t)[..., None] - p
        rise = amp * sr * SQRT_2PI * ndtr(jnp.minimum(d, 0.0) / sr)
        decay = amp * sd * SQRT_2PI * (ndtr(jnp.maximum(d, 0.0) / sd) - 0.5)
        return jnp.sum(rise + decay, axis=-1)

    def integral(self, a: jax.Array, b: jax.Array) -> jax.Array:
        """∫_a^b C, broadcasting, tail-stable on both halves."""
        rise, decay = self._piece_terms(a, b)
        return jnp.sum(rise + decay, axis=-1)

    def total(self) -> jax.Array:
        """∫ C = Σ_k a_k (σ_r + σ_d) √(2π) / 2."""
        _, sr, sd, amp = self._params()
        return jnp.sum(amp * (sr + sd)) * (0.5 * SQRT_2PI)

    def sample(self, key: jax.Array, shape: tuple[int, ...], lo: jax.Array,
               hi: jax.Array) -> jax.Array:
        """Exact draws from C restricted to [lo, hi] [s].

        One of the 2K half-normal pieces is chosen ∝ its mass there, then a truncated normal
        drawn inside that piece.
        """
        p, sr, sd, _ = self._params()
        lo, hi = f64(lo), f64(hi)
        rise, decay = self._piece_terms(lo, hi)
        centers = jnp.concatenate([p, p])
        sigmas = jnp.concatenate([sr, sd])
        z_lo = jnp.concatenate([(lo - p) / sr, jnp.maximum(lo - p, 0.0) / sd])
        z_hi = jnp.concatenate([jnp.minimum(hi - p, 0.0) / sr, (hi - p) / sd])
        masses = jnp.concatenate([rise, decay])
        t = sample_gaussian_pieces(key, tuple(shape), centers, sigmas, z_lo, z_hi, masses)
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
        t = f64(t)
        s = f64(self.t_start)
        on = t >= s
        ts = jnp.where(on, t, s)
        return jnp.where(on, jnp.exp(-f64(self.index) * jnp.log(ts)), 0.0)

    def integral(self, a: jax.Array, b: jax.Array) -> jax.Array:
        """∫_a^b C, broadcasting, exact for index = 1 and free of cancellation."""
        s = f64(self.t_start)
        return power_integral(jnp.maximum(f64(a), s), jnp.maximum(f64(b), s),
                               f64(self.index))

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C = ∫_{t_start}^{max(t, t_start)} τ^−index dτ (finite for any finite t)."""
        return self.integral(self.t_start, t)

    def total(self) -> jax.Array:
        """∫ C = t_start^(1−α)/(α − 1) for α > 1, +inf otherwise."""
        idx = f64(self.index)
        s = f64(self.t_start)
        safe = jnp.where(idx > 1.0, idx, 2.0)
        return jnp.where(idx > 1.0, jnp.exp((1.0 - safe) * jnp.log(s)) / (safe - 1.0), jnp.inf)

    def sample(self, key: jax.Array, shape: tuple[int, ...], lo: jax.Array,
               hi: jax.Array) -> jax.Array:
        """Exact draws from C restricted to [lo, hi] by the inverse CDF in log t [s]."""
        s = f64(self.t_start)
        a = jnp.maximum(f64(lo), s)
        b = jnp.maximum(f64(hi), s)
        log_ratio = jnp.log(b) - jnp.log(a)
        beta = 1.0 - f64(self.index)
        u = uniform(key, tuple(shape))
        y = log_ratio * log1p_frac(u, beta * log_ratio)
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
        edges, h = f64(self.edges), f64(self.heights)
        cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(h * jnp.diff(edges))])
        return edges, h, cum

    def density(self, t: jax.Array) -> jax.Array:
        """C(t): the height of the bin holding t, 0 outside the table."""
        edges, h = f64(self.edges), f64(self.heights)
        t = f64(t)
        idx = jnp.clip(jnp.searchsorted(edges, t, side="right") - 1, 0, h.shape[0] - 1)
        inside = (t >= edges[0]) & (t < edges[-1])
        return jnp.where(inside, h[idx], 0.0)

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C: cumulative sum of the full bins plus the partial one."""
        edges, h, cum = self._cumulative()
        tc = jnp.clip(f64(t), edges[0], edges[-1])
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
        """Exact draws from C restricted to [lo, hi] [s].

        By the inverse of the piecewise-linear CDF.
        """
        edges, h, cum = self._cumulative()
        lo_c = jnp.clip(f64(lo), edges[0], edges[-1])
        hi_c = jnp.clip(f64(hi), edges[0], edges[-1])
        f_lo, f_hi = self.antiderivative(lo_c), self.antiderivative(hi_c)
        target = f_lo + uniform(key, tuple(shape)) * (f_hi - f_lo)
        # side="right": zero-height bins (flat steps of cum) are never chosen
        idx = jnp.clip(jnp.searchsorted(cum, target, side="right") - 1, 0, h.shape[0] - 1)
        h_safe = jnp.where(h[idx] > 0.0, h[idx], 1.0)
        t = edges[idx] + (target - cum[idx]) / h_safe
        return jnp.clip(t, lo_c, hi_c)


# The smoothed-step tail g(x) = G(−x) = ∫_{-∞}^{−x} Φ = φ(x) − x Q(x) (x ≥ 0), with
# G(z) = z Φ(z) + φ(z): below _G_SWITCH the direct form (its cancellation costs ≤ 4e-14
# relative there), above it the continued fraction of the Mills ratio Q/φ = 1/(x + U_1),
# U_n = n/(x + U_{n+1}), which gives g = φ U_1/(x + U_1) without cancellation; _G_TERMS terms
# reach 6e-15 relative at x = 4 and better beyond (checked against scipy quad).
_G_SWITCH = 4.0
_G_TERMS = 32
_INV_SQRT_2PI = 1.0 / SQRT_2PI
# bisection steps of the smoothed-blocks sampler: the bracket [lo, hi] shrinks to 2^-64 of
# its width, below float64 resolution of any time in it
_BISECT_STEPS = 64


def smoothed_step_tail(x: jax.Array) -> jax.Array:
    """g(x) = ∫_x^∞ Q(v) dv = φ(x) − x Q(x) for x ≥ 0, with full relative precision in the tail.

    Q = 1 − Φ. ``x`` must be ≥ 0 (callers pass |z|); underflows to 0 beyond x ≈ 38.
    """
    x = f64(x)
    phi = jnp.exp(-0.5 * x * x) * _INV_SQRT_2PI
    direct = phi - x * ndtr(-x)
    xs = jnp.where(x >= _G_SWITCH, x, _G_SWITCH)  # keeps the unused branch finite
    u = jnp.zeros_like(xs)
    for n in range(_G_TERMS, 1, -1):
        u = n / (xs + u)
    u1 = 1.0 / (xs + u)
    tail = phi * u1 / (xs + u1)
    return jnp.where(x >= _G_SWITCH, tail, direct)


def _log1mexp(x: jax.Array) -> jax.Array:
    """log(1 − e^x) for x < 0, accurate for x near 0 and very negative."""
    return jnp.where(x > -math.log(2.0), jnp.log(-jnp.expm1(x)), jnp.log1p(-jnp.exp(x)))


class SmoothedBlocks(NamedTuple):
    """Blocks of constant rate convolved with a Gaussian of width ``smoothing`` (a pytree).

    C(t) = Σ_k h_k [Φ((t − a_k)/s) − Φ((t − b_k)/s)] with blocks [a_k, b_k] = [edges[k],
    edges[k+1]] (a Bayesian-blocks light curve, continuous and strictly positive everywhere).
    With G(z) = z Φ(z) + φ(z) = z⁺ + g(|z|) the antiderivative is

        A(t) = Σ_k h_k [clip(t, a_k, b_k) − a_k + s (g(|z_a|) − g(|z_b|))]

    (:func:`smoothed_step_tail` for g), so windows far from every edge keep full relative
    precision: the linear part is the exact overlap of the window with the block, and only the
    small, positive tails g enter as differences.

    Attributes
    ----------
    edges : array (K+1,) [s]
        Strictly increasing block edges.
    heights : array (K,)
        Non-negative block heights (e.g. a rate in counts/s), at least one positive.
    smoothing : float [s]
        Width s > 0 of the Gaussian.
    """

    edges: Any
    heights: Any
    smoothing: Any

    def _params(self) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        edges = f64(self.edges)
        return edges[:-1], edges[1:], f64(self.heights), f64(self.smoothing)

    def density(self, t: jax.Array) -> jax.Array:
        """C(t) = Σ_k h_k [Φ(z_a) − Φ(z_b)] (upper-tail windows use Q = 1 − Φ)."""
        a, b, h, s = self._params()
        t = f64(t)[..., None]
        return jnp.sum(h * phi_diff((t - b) / s, (t - a) / s), axis=-1)

    def log_density(self, t: jax.Array) -> jax.Array:
        """Log C(t) in log space (log Φ differences, log-sum-exp over blocks): finite far out."""
        a, b, h, s = self._params()
        t = f64(t)[..., None]
        za, zb = (t - a) / s, (t - b) / s  # za > zb
        upper = (za + zb) > 0.0
        # upper: log[Q(zb) − Q(za)]; lower: log[Φ(za) − Φ(zb)]; unused branches get safe inputs
        ua, ub = jnp.where(upper, za, 1.0), jnp.where(upper, zb, 0.0)
        la, lb = jnp.where(upper, 0.0, za), jnp.where(upper, -1.0, zb)
        log_up = log_ndtr(-ub) + _log1mexp(log_ndtr(-ua) - log_ndtr(-ub))
        log_lo = log_ndtr(la) + _log1mexp(log_ndtr(lb) - log_ndtr(la))
        pos = h > 0.0
        log_h = jnp.where(pos, jnp.log(jnp.where(pos, h, 1.0)), -jnp.inf)
        return jax.nn.logsumexp(log_h + jnp.where(upper, log_up, log_lo), axis=-1)

    def _block_integrals(self, lo: jax.Array, hi: jax.Array) -> jax.Array:
        """∫_lo^hi of each block's term, shape (..., K) (signed: hi < lo gives minus)."""
        a, b, h, s = self._params()
        lo, hi = f64(lo)[..., None], f64(hi)[..., None]
        overlap = jnp.clip(hi, a, b) - jnp.clip(lo, a, b)
        g = smoothed_step_tail
        tails = (g(jnp.abs(hi - a) / s) - g(jnp.abs(lo - a) / s)
                 - g(jnp.abs(hi - b) / s) + g(jnp.abs(lo - b) / s))
        return h * (overlap + s * tails)

    def antiderivative(self, t: jax.Array) -> jax.Array:
        """∫_{-∞}^t C = Σ_k h_k [clip(t, a_k, b_k) − a_k + s (g(|z_a|) − g(|z_b|))]."""
        a, b, h, s = self._params()
        t = f64(t)[..., None]
        g = smoothed_step_tail
        per = jnp.clip(t, a, b) - a + s * (g(jnp.abs(t - a) / s) - g(jnp.abs(t - b) / s))
        return jnp.sum(h * per, axis=-1)

    def integral(self, a: jax.Array, b: jax.Array) -> jax.Array:
        """∫_a^b C, broadcasting; per block the exact overlap plus tail differences."""
        return jnp.sum(self._block_integrals(a, b), axis=-1)

    def total(self) -> jax.Array:
        """∫ C = Σ_k h_k (b_k − a_k) (the smoothing conserves mass)."""
        _, _, h, _ = self._params()
        return jnp.sum(h * jnp.diff(f64(self.edges)))

    def sample(self, key: jax.Array, shape: tuple[int, ...], lo: jax.Array,
               hi: jax.Array) -> jax.Array:
        """Exact draws from C restricted to [lo, hi] [s] (lo, hi finite scalars).

        A block is chosen ∝ its exact mass in [lo, hi]; inside it the block's own CDF on
        [lo, hi] (the closed-form integral, monotone) is inverted by 64 bisection steps, which
        shrink the bracket to 2^-64 of the window, below float64 resolution: inversion, not
        rejection, so there is no acceptance loop and no loss far in the tails.
        """
        a, b, h, s = self._params()
        lo, hi = f64(lo), f64(hi)
        k_block, k_u = jax.random.split(key)
        masses = self._block_integrals(lo, hi)
        block = choose(k_block, masses, tuple(shape))
        ak, bk = a[block], b[block]
        g = smoothed_step_tail
        g_lo = g(jnp.abs(lo - ak) / s) - g(jnp.abs(lo - bk) / s)

        def partial_mass(t: jax.Array) -> jax.Array:  # ∫_lo^t of the block's term / h_k
            return (jnp.clip(t, ak, bk) - jnp.clip(lo, ak, bk)
                    + s * (g(jnp.abs(t - ak) / s) - g(jnp.abs(t - bk) / s) - g_lo))

        target = uniform(k_u, tuple(shape)) * (masses[block] / h[block])

        def step(_: int, bracket: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
            left, right = bracket
            mid = 0.5 * (left + right)
            below = partial_mass(mid) < target
            return jnp.where(below, mid, left), jnp.where(below, right, mid)

        start = (jnp.full(tuple(shape), lo), jnp.full(tuple(shape), hi))
        left, right = jax.lax.fori_loop(0, _BISECT_STEPS, step, start)
        return jnp.clip(0.5 * (left + right), lo, hi)


Template = (GaussianPulses | AsymmetricGaussianPulses | PowerLawDecay | Tabulated
            | SmoothedBlocks)
