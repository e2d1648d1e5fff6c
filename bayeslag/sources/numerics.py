"""Small differentiable ``jax.numpy`` helpers shared by the templates and spectra.

Float64 conversion and uniforms, the series-stable ``expm1(x)/x`` and ``log1p(u·expm1(x))/x``
(exact through x = 0, i.e. index = 1), the power-law integral, tail-stable differences of the
normal CDF, categorical draws (:func:`choose`), exact truncated-normal draws from per-interval
tables, the Gauss–Legendre nodes, and the conversion of card NamedTuples (floats and tuples)
into float64 arrays.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri

__all__ = [
    "SQRT_2PI",
    "as_arrays",
    "choose",
    "exprel",
    "f64",
    "gauss_legendre",
    "log1p_frac",
    "phi_diff",
    "power_integral",
    "sample_gaussian_pieces",
    "uniform",
]

SQRT_2PI = math.sqrt(2.0 * math.pi)
# Below this |x| the Taylor series of expm1(x)/x and log1p(u·expm1(x))/x are used: their
# truncation error is below x^5/720 ≈ 1.4e-18, and the series keeps values and gradients exact
# at x = 0 (index = 1), where autodiff of the closed forms would cancel catastrophically.
_SERIES_EPS = 1e-3


def f64(x: Any) -> jax.Array:
    """``x`` as a float64 array."""
    return jnp.asarray(x, dtype=jnp.float64)


def exprel(x: jax.Array) -> jax.Array:
    """expm1(x)/x, equal to 1 at x = 0, with accurate gradients everywhere."""
    small = jnp.abs(x) < _SERIES_EPS
    xs = jnp.where(small, 1.0, x)
    series = 1.0 + x * (1.0 / 2 + x * (1.0 / 6 + x * (1.0 / 24 + x / 120)))
    return jnp.where(small, series, jnp.expm1(xs) / xs)


def log1p_frac(u: jax.Array, x: jax.Array) -> jax.Array:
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


def power_integral(a: jax.Array, b: jax.Array, index: jax.Array) -> jax.Array:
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
    finite = finite_ratio * exprel(beta * finite_ratio)
    converges = beta < 0.0
    tail = jnp.where(converges, -1.0 / jnp.where(converges, beta, -1.0), jnp.inf)
    value = jnp.exp(beta * jnp.log(lo)) * jnp.where(infinite, tail, finite)
    return jnp.where(b >= a, value, -value)


def phi_diff(z_lo: jax.Array, z_hi: jax.Array) -> jax.Array:
    """Φ(z_hi) − Φ(z_lo) of the standard normal, accurate in both tails (any order of bounds).

    Where both bounds lie in the upper tail Q(z) = Φ(−z) is subtracted instead, so a window
    deep in a tail keeps full relative precision.
    """
    upper = z_lo > 0.0
    return jnp.where(upper, ndtr(-z_lo) - ndtr(-z_hi), ndtr(z_hi) - ndtr(z_lo))


def uniform(key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """Float64 uniforms on [0, 1) of the given shape."""
    return jax.random.uniform(key, shape, dtype=jnp.float64)


def choose(key: jax.Array, weights: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """Indices drawn ∝ ``weights`` (non-negative, 1-D) with one uniform per draw.

    Zero weights are never chosen. For few categories a broadcast comparison is several times
    faster than ``searchsorted`` on CPU.
    """
    cum = jnp.cumsum(weights)
    u = uniform(key, shape) * cum[-1]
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


def sample_gaussian_pieces(key: jax.Array, shape: tuple[int, ...], centers: jax.Array,
                            sigmas: jax.Array, z_lo: jax.Array, z_hi: jax.Array,
                            masses: jax.Array) -> jax.Array:
    """Draw from a mixture of truncated Gaussian pieces: a piece ∝ its mass, then inside it."""
    k_piece, k_draw = jax.random.split(key)
    table = _TruncationTable.of(z_lo, z_hi)  # per piece: Φ is evaluated K times, not per draw
    piece = choose(k_piece, masses, shape)
    z = table.draw(uniform(k_draw, shape), piece)
    return centers[piece] + sigmas[piece] * z


def gauss_legendre(num_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the ``num_nodes``-point Gauss–Legendre rule on [−1, 1]."""
    return np.polynomial.legendre.leggauss(num_nodes)


def as_arrays(nt: Any) -> Any:
    """The same NamedTuple with every field a float64 array (cards hold floats and tuples)."""
    return type(nt)(*(f64(f) for f in nt))

