"""Spectra Γ(E) normalised on [e_min, e_max] as jnp pytrees.

:class:`PowerLaw` (closed form, exact also for index = 1) and :class:`PowerLawCutoff`
(normalisation and CDF by a composite Gauss–Legendre rule in log E, exact sampling by
rejection from the pure power law) are ``NamedTuple`` pytrees with pure ``jax.numpy``
methods ``pdf``, ``log_pdf``, ``cdf`` and ``sample(key, shape)``; :data:`Spectrum` is their
union. :func:`cutoff_acceptance` (plain numpy, for validating cards) is the fraction of
power-law proposals the cutoff's rejection sampler keeps.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag.sources.numerics import exprel, f64, gauss_legendre, log1p_frac, uniform

__all__ = [
    "PowerLaw",
    "PowerLawCutoff",
    "Spectrum",
    "cutoff_acceptance",
]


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
        beta = 1.0 - f64(self.index)
        log_lo = jnp.log(f64(self.e_min))
        width = jnp.log(f64(self.e_max)) - log_lo
        return beta * log_lo + jnp.log(width) + jnp.log(exprel(beta * width))

    def log_pdf(self, energy: jax.Array) -> jax.Array:
        """Logarithm of the normalised density [log TeV^-1]; −inf outside [e_min, e_max]."""
        e = f64(energy)
        inside = (e >= f64(self.e_min)) & (e <= f64(self.e_max))
        es = jnp.where(inside, e, f64(self.e_min))
        return jnp.where(inside, -f64(self.index) * jnp.log(es) - self._log_norm(), -jnp.inf)

    def pdf(self, energy: jax.Array) -> jax.Array:
        """Normalised density [TeV^-1]; 0 outside [e_min, e_max]."""
        return jnp.exp(self.log_pdf(energy))

    def cdf(self, energy: jax.Array) -> jax.Array:
        """P(E' ≤ E)."""
        beta = 1.0 - f64(self.index)
        log_lo = jnp.log(f64(self.e_min))
        width = jnp.log(f64(self.e_max)) - log_lo
        e = jnp.clip(f64(energy), f64(self.e_min), f64(self.e_max))
        y = jnp.log(e) - log_lo
        return (y * exprel(beta * y)) / (width * exprel(beta * width))

    def ppf(self, u: jax.Array) -> jax.Array:
        """Inverse CDF [TeV] (exact, also for index = 1)."""
        beta = 1.0 - f64(self.index)
        log_lo = jnp.log(f64(self.e_min))
        width = jnp.log(f64(self.e_max)) - log_lo
        e = jnp.exp(log_lo + width * log1p_frac(f64(u), beta * width))
        return jnp.clip(e, f64(self.e_min), f64(self.e_max))

    def sample(self, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
        """Exact draws by the inverse CDF [TeV]."""
        return self.ppf(uniform(key, tuple(shape)))


# Composite Gauss–Legendre rule in log E for the cutoff power law: the integrand
# exp((1−γ)x − e^x/E_cut) is entire, and 8 panels × 32 nodes reach 1e-13 relative accuracy
# against scipy.integrate.quad for E_cut from 0.1 E_min to 100 E_max over 3 decades in energy
# (tests/sources/test_sources.py::test_cutoff_normalisation_vs_quad).
_CUTOFF_PANELS = 8
_CUTOFF_NODES = 32


def _cutoff_integral(log_lo: jax.Array, log_hi: jax.Array, index: jax.Array,
                     e_cut: jax.Array) -> jax.Array:
    """∫_{e^log_lo}^{e^log_hi} E^−γ exp(−E/E_cut) dE by composite Gauss–Legendre in log E."""
    x, w = gauss_legendre(_CUTOFF_NODES)
    log_lo = log_lo[..., None, None]
    panel = (log_hi[..., None, None] - log_lo) / _CUTOFF_PANELS
    starts = log_lo + panel * jnp.arange(_CUTOFF_PANELS)[:, None]
    nodes = starts + 0.5 * panel * (1.0 + x)
    integrand = jnp.exp((1.0 - index) * nodes - jnp.exp(nodes) / e_cut)
    return jnp.sum(0.5 * panel * w * integrand, axis=(-2, -1))


def cutoff_acceptance(index: float, e_cut: float, e_min: float, e_max: float,
                      panels: int = 64) -> float:
    """Mean acceptance exp(−(E − e_min)/e_cut) of :meth:`PowerLawCutoff.sample`'s proposals.

    The ratio ∫ E^−γ exp(−(E − e_min)/e_cut) dE / ∫ E^−γ dE over [e_min, e_max], by a
    composite Gauss–Legendre rule in log E evaluated in log space (plain numpy, nothing is
    compiled; no overflow for any index and window a card allows). The sampler needs about
    log(size)/acceptance rounds.
    """
    x, w = gauss_legendre(_CUTOFF_NODES)
    lo, hi = math.log(e_min), math.log(e_max)
    h = (hi - lo) / panels
    nodes = (lo + h * np.arange(panels))[:, None] + 0.5 * h * (1.0 + x)
    log_pl = (1.0 - index) * nodes
    with np.errstate(over="ignore", under="ignore"):
        log_cut = log_pl - (np.exp(nodes) - e_min) / e_cut
    shift = float(np.max(log_pl))
    return float(np.sum(w * np.exp(log_cut - shift)) / np.sum(w * np.exp(log_pl - shift)))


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
        return _cutoff_integral(jnp.log(f64(self.e_min)), jnp.log(f64(self.e_max)),
                                f64(self.index), f64(self.e_cut))

    def log_pdf(self, energy: jax.Array) -> jax.Array:
        """Logarithm of the normalised density [log TeV^-1]; −inf outside [e_min, e_max]."""
        e = f64(energy)
        inside = (e >= f64(self.e_min)) & (e <= f64(self.e_max))
        es = jnp.where(inside, e, f64(self.e_min))
        val = -f64(self.index) * jnp.log(es) - es / f64(self.e_cut) - jnp.log(self._norm())
        return jnp.where(inside, val, -jnp.inf)

    def pdf(self, energy: jax.Array) -> jax.Array:
        """Normalised density [TeV^-1]; 0 outside [e_min, e_max]."""
        return jnp.exp(self.log_pdf(energy))

    def cdf(self, energy: jax.Array) -> jax.Array:
        """P(E' ≤ E) by the same quadrature on [e_min, E]."""
        e = jnp.clip(f64(energy), f64(self.e_min), f64(self.e_max))
        log_lo = jnp.broadcast_to(jnp.log(f64(self.e_min)), e.shape)
        part = _cutoff_integral(log_lo, jnp.log(e), f64(self.index), f64(self.e_cut))
        return part / self._norm()

    def sample(self, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
        """Exact draws [TeV] by rejection from power-law proposals.

        Proposals are accepted with probability exp(−(E − e_min)/e_cut) ≤ 1, repeated
        (``lax.while_loop``) until every slot holds an accepted draw. The expected number of
        rounds grows like log(size)/acceptance.
        """
        shape = tuple(shape)
        proposal = PowerLaw(self.index, self.e_min, self.e_max)
        e_min, e_cut = f64(self.e_min), f64(self.e_cut)

        def body(state):
            k, out, done = state
            k, k_e, k_u = jax.random.split(k, 3)
            e = proposal.sample(k_e, shape)
            accept = ~done & (uniform(k_u, shape) < jnp.exp(-(e - e_min) / e_cut))
            return k, jnp.where(accept, e, out), done | accept

        init = (key, jnp.zeros(shape, jnp.float64), jnp.zeros(shape, bool))
        _, out, _ = jax.lax.while_loop(lambda s: ~jnp.all(s[2]), body, init)
        return out


Spectrum = PowerLaw | PowerLawCutoff
