"""Reconstructing κ_*(z): the coefficients of a card family from many sources (issue 17.1).

The paper's coefficient functions B_m "serve as fitting parameters to find the most suitable
MDR" (sec. II). A family card (``DSR``: η1, η2, η3; ``mixed``: D_s, C_v; the general basis
``models/reconstruct/Bbasis.toml``) has κ_* linear in its coefficients θ,
κ_*(z; θ) = offset(z) + basis(z) · θ (:func:`bayeslag.physics.kappa_basis`), and a source's
likelihood depends on λ and θ only through its lag μ_S = λ κ_*(z_S; θ). So each source's
L_S(μ) = −2 ln L is tabulated once (the μ interpolant,
:mod:`bayeslag.numpyro_models.interpolant`, error ≤ 1e-3 in −2 ln L near its minimum) and a
model over any number of coefficients costs one cubic-Hermite evaluation per source.

The degeneracy of λ and the coefficients' scale
-----------------------------------------------
For a family without constant terms (DSR, mixed, Bbasis) μ_S = λ basis_S · θ is unchanged
under (λ, θ) → (cλ, θ/c): only the products λθ_j are measured, and a posterior over both with
a flat or scale-free prior is a ridge with no mode (improper with flat priors). This module
removes the degeneracy by **putting λ on a fixed scale and sampling the shape**: λ is fixed at
a stated reference ``lam_ref`` (default 34.62 s/TeV, Λ = E_P for JP at H0 = 73) and the
coefficients θ — which then carry the overall scale — are sampled. A value η_j therefore reads
"η_j at Λ = Λ_ref", i.e. the measured λη_j divided by ``lam_ref``: data made with DSR1 at
λ = lam_ref give η ≈ (0, 0, 1), data made with DSR1 at 2 lam_ref give η ≈ (0, 0, 2). We chose
this over fixing one coefficient (it cannot represent the members where that coefficient is 0:
JP is η = (1, 0, 0) in the DSR family) and over normalising κ_*(z_ref) = 1 (it divides by
κ_*(z_ref; θ), which vanishes inside the family: DSR2 crosses zero at z ≈ 0.95). With the
Gaussian prior θ_j ~ N(0, σ_j) the posterior is proper whatever the data — even where the
sources fix fewer combinations than there are coefficients, the unconstrained directions keep
their prior (tested exactly on a Gaussian-in-μ toy).

A fixed card (JP, ..., DSR2) is the same construction with one coefficient: its amplitude
s = λ/λ_ref along the ray κ_* = s κ_card, with the same prior N(0, σ). A fixed card is thus the
family restricted to the ray through its coefficients, and λ of the card is s·λ_ref.

Evidences: one coefficient (the fixed cards) by dense quadrature around the mode (the ground
truth); several by importance sampling from a multivariate Student-t proposal at the Laplace
mode (its error from the weights' variance; the Laplace value is returned beside it).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag.cards import DispersionCard
from bayeslag.numpyro_models.interpolant import (
    MuInterpolant,
    build_interpolant,
    interpolant_value,
)
from bayeslag.physics import DEFAULT_COSMOLOGY, Cosmology, kappa_basis, kappa_star

__all__ = [
    "DEFAULT_COEFFICIENT_SCALE",
    "LAMBDA_REF",
    "ReconstructionError",
    "ShapeModel",
    "card_model",
    "family_model",
    "kappa_curves",
    "log_evidence",
    "log_likelihood",
    "mode",
    "pad_interpolant",
    "sample_posterior",
    "source_interpolant",
    "stack_interpolants",
]

#: λ of the injected Planck-scale lag (JP, Λ = E_P, H0 = 73) [s TeV^-1]: the default scale.
LAMBDA_REF = 34.62
#: Prior standard deviation of every coefficient (and of a fixed card's amplitude s): 3 holds
#: every paper card inside the families within 1.4 σ per coefficient (DSR2's η2 = 4).
DEFAULT_COEFFICIENT_SCALE = 3.0


#: −2 ln L added per squared range length beyond μ_hi on padded nodes (a wall: no support).
_PAD_WALL = 1e6


class ReconstructionError(ValueError):
    """Bad input to a reconstruction (an improper prior, a mismatched mask, NaN)."""


@dataclass(frozen=True)
class ShapeModel:
    """μ_S(θ) = λ_ref · (offset_S + basis_S · θ) with θ ~ N(0, diag(scale²)).

    Attributes
    ----------
    name : str
        The card's name (``DSR``, ``JP``, ...).
    kind : {"family", "card"}
        ``family``: θ are the card's coefficients; ``card``: θ = (s,), the amplitude s = λ/λ_ref
        of a fixed card.
    parameters : tuple of str
    offset : array (S,)
        κ_* of the constant parts of the coefficients at the sources' redshifts.
    basis : array (S, P)
    scale : array (P,)
        Prior standard deviations.
    lam_ref : float [s TeV^-I]
    card : DispersionCard
    redshifts : tuple of float
    """

    name: str
    kind: str
    parameters: tuple[str, ...]
    offset: np.ndarray
    basis: np.ndarray
    scale: np.ndarray
    lam_ref: float
    card: DispersionCard
    redshifts: tuple[float, ...]

    @property
    def num_parameters(self) -> int:
        """P, the number of sampled coefficients."""
        return len(self.parameters)

    def arrays(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(λ_ref · offset, λ_ref · basis, scale) as float64 JAX arrays."""
        return (jnp.asarray(self.lam_ref * self.offset), jnp.asarray(self.lam_ref * self.basis),
                jnp.asarray(self.scale))


def _check_common(redshifts: Sequence[float], scale: Any, lam_ref: float, num: int,
                  where: str) -> tuple[np.ndarray, np.ndarray]:
    z = np.asarray(redshifts, dtype=np.float64).reshape(-1)
    if z.size == 0:
        raise ReconstructionError(f"{where}: no source redshifts given")
    if not np.all(np.isfinite(z)) or np.any(z <= 0):
        raise ReconstructionError(f"{where}: redshifts must be finite and > 0, got {z.tolist()}")
    sc = np.broadcast_to(np.asarray(scale, dtype=np.float64), (num,)).copy()
    if not np.all(np.isfinite(sc)) or np.any(sc <= 0):
        raise ReconstructionError(
            f"{where}: the coefficient prior scale must be finite and > 0 (a Gaussian prior "
            f"N(0, scale)); got {sc.tolist()}. A flat (infinite-scale) prior leaves the "
            "posterior improper along the directions the sources do not fix")
    if not (math.isfinite(lam_ref) and lam_ref > 0):
        raise ReconstructionError(f"{where}: lam_ref must be finite and > 0 [s TeV^-I], got "
                                  f"{lam_ref!r}")
    return z, sc


def family_model(card: DispersionCard, redshifts: Sequence[float], *,
                 scale: Any = DEFAULT_COEFFICIENT_SCALE, lam_ref: float = LAMBDA_REF,
                 cosmo: Cosmology = DEFAULT_COSMOLOGY) -> ShapeModel:
    """The reconstruction model of a family card's coefficients at λ = ``lam_ref``.

    Parameters
    ----------
    card : DispersionCard
        A card with free coefficients (``card.parameters`` not empty).
    redshifts : the sources' redshifts
    scale : float or array (P,)
        Prior standard deviation of each coefficient (θ_j ~ N(0, scale_j)).
    lam_ref : float [s TeV^-I]
        The fixed λ that removes the λ-scale degeneracy (module docstring).
    """
    if not card.parameters:
        raise ReconstructionError(f"card '{card.name}' has no free coefficients; use "
                                  "card_model for a fixed card")
    z, sc = _check_common(redshifts, scale, lam_ref, card.num_parameters, f"family {card.name}")
    offset, basis = kappa_basis(jnp.asarray(z), card, cosmo)
    return ShapeModel(card.name, "family", card.parameters, np.asarray(offset),
                      np.asarray(basis).reshape(z.size, -1), sc, float(lam_ref), card,
                      tuple(float(v) for v in z))


def card_model(card: DispersionCard, redshifts: Sequence[float], *,
               scale: float = DEFAULT_COEFFICIENT_SCALE, lam_ref: float = LAMBDA_REF,
               cosmo: Cosmology = DEFAULT_COSMOLOGY) -> ShapeModel:
    """A fixed card as a one-coefficient model: κ_* = s κ_card, s = λ/λ_ref ~ N(0, scale)."""
    z, sc = _check_common(redshifts, scale, lam_ref, 1, f"card {card.name}")
    kappa = np.asarray(kappa_star(jnp.asarray(z), card, cosmo=cosmo))
    return ShapeModel(card.name, "card", ("s",), np.zeros(z.size), kappa.reshape(-1, 1), sc,
                      float(lam_ref), card, tuple(float(v) for v in z))


def kappa_curves(model: ShapeModel, theta: Any, z: Any,
                 cosmo: Cosmology = DEFAULT_COSMOLOGY) -> np.ndarray:
    """κ_*(z; θ) for draws θ (..., P) on a redshift grid z (G,): shape (..., G)."""
    z = jnp.asarray(np.asarray(z, dtype=np.float64))
    theta = np.asarray(theta, dtype=np.float64)
    if model.kind == "card":
        k = np.asarray(kappa_star(z, model.card, cosmo=cosmo))
        return theta[..., :1] * k
    offset, basis = kappa_basis(z, model.card, cosmo)
    return np.asarray(offset) + theta @ np.asarray(basis).T


# ----------------------------------------------------------------------------------------------
# the sources' interpolants


def pad_interpolant(interp: MuInterpolant, size: int) -> MuInterpolant:
    """The interpolant with nodes appended beyond its range up to ``size`` nodes.

    Inside [μ_lo, μ_hi] the padded interpolant is the original one. Beyond μ_hi the original
    continues on a steep wall (no support); the new nodes carry a wall of the same kind —
    the end value and slope continued linearly plus :data:`_PAD_WALL` × (distance / range)² —
    computed in NumPy (no compilation per node count). Stacking interpolants of one size lets
    one compiled function serve every data set.
    """
    x = np.asarray(interp.nodes, dtype=np.float64)
    if x.size > size:
        raise ReconstructionError(f"interpolant has {x.size} nodes, more than the pad size "
                                  f"{size}")
    extra = size - x.size
    y, d = np.asarray(interp.values), np.asarray(interp.slopes)
    if extra:
        width = x[-1] - x[0]
        step = width / (x.size - 1)
        above = step * np.arange(1, extra + 1)
        ys = y[-1] + d[-1] * above + _PAD_WALL * (above / width) ** 2
        ds = d[-1] + 2.0 * _PAD_WALL * above / width**2
        x = np.concatenate([x, x[-1] + above])
        y, d = np.concatenate([y, ys]), np.concatenate([d, ds])
    return MuInterpolant(jnp.asarray(x), jnp.asarray(y), jnp.asarray(d))


def stack_interpolants(interps: Sequence[MuInterpolant], size: int | None = None
                       ) -> MuInterpolant:
    """One :class:`MuInterpolant` with a leading source axis (S, M), padded to one size.

    ``size`` defaults to the next power of two of the largest node count (at least 1024).
    """
    if not interps:
        raise ReconstructionError("no interpolants to stack")
    largest = max(int(np.asarray(i.nodes).size) for i in interps)
    size = size or max(1024, 1 << math.ceil(math.log2(largest)))
    padded = [pad_interpolant(i, size) for i in interps]
    return MuInterpolant(*(jnp.stack([getattr(p, f) for p in padded])
                           for f in MuInterpolant._fields))


def source_interpolant(events: Any, source: Any, order: int, mu_lo: float, mu_hi: float
                       ) -> tuple[MuInterpolant, dict[str, Any]]:
    """L_S(μ) of one source with every field but the lag fixed, on [μ_lo, μ_hi] [s TeV^-I].

    :func:`bayeslag.numpyro_models.interpolant.build_interpolant` on the card's source model;
    its ``info`` reports the node count and the largest midpoint error.
    """
    if not (math.isfinite(mu_lo) and math.isfinite(mu_hi) and mu_hi > mu_lo):
        raise ReconstructionError(f"source '{getattr(source, 'name', source)}': the μ range "
                                  f"must be finite with mu_hi > mu_lo, got [{mu_lo}, {mu_hi}]")
    return build_interpolant(events, source.model(), order, float(mu_lo), float(mu_hi))


# ----------------------------------------------------------------------------------------------
# likelihood, mode, evidence


def _mask(mask: Any, num: int) -> jax.Array:
    if mask is None:
        return jnp.ones(num)
    m = np.asarray(mask, dtype=np.float64).reshape(-1)
    if m.shape != (num,) or not np.all((m == 0) | (m == 1)):
        raise ReconstructionError(f"mask must be {num} values of 0 or 1 (one per source), got "
                                  f"{np.asarray(mask).tolist()}")
    if not m.any():
        raise ReconstructionError("mask selects no source")
    return jnp.asarray(m)


def _loglike(theta: jax.Array, offset: jax.Array, basis: jax.Array, interps: MuInterpolant,
             mask: jax.Array) -> jax.Array:
    mu = offset + basis @ theta
    values = jax.vmap(interpolant_value)(interps, mu)
    return -0.5 * jnp.sum(mask * values)


def _logprior(theta: jax.Array, scale: jax.Array) -> jax.Array:
    return jnp.sum(jax.scipy.stats.norm.logpdf(theta, 0.0, scale))


def _check_shapes(model: ShapeModel, interps: MuInterpolant) -> None:
    s = np.asarray(interps.nodes).shape
    if len(s) != 2 or s[0] != model.basis.shape[0]:
        raise ReconstructionError(
            f"model {model.name} has {model.basis.shape[0]} sources but the stacked "
            f"interpolants have shape {s} (stack one per source, in the model's order)")


def log_likelihood(model: ShapeModel, theta: Any, interps: MuInterpolant,
                   mask: Any = None) -> float:
    """Σ_S ln L_S(μ_S(θ)) over the sources selected by ``mask`` (every constant included)."""
    _check_shapes(model, interps)
    theta = jnp.asarray(np.asarray(theta, dtype=np.float64).reshape(model.num_parameters))
    if not bool(jnp.all(jnp.isfinite(theta))):
        raise ReconstructionError(f"theta must be finite, got {np.asarray(theta).tolist()}")
    offset, basis, _ = model.arrays()
    return float(_loglike(theta, offset, basis, interps, _mask(mask, model.basis.shape[0])))


def _potential(theta, offset, basis, scale, interps, mask):
    return -(_loglike(theta, offset, basis, interps, mask) + _logprior(theta, scale))


_STEPS = jnp.asarray([1.0, 0.5, 0.25, 0.1, 0.03, 0.01, 0.0])


@jax.jit
def _newton(offset, basis, scale, interps, mask):
    """Mode of the log posterior: Gauss–Newton start, then damped Newton with a step search."""
    hess_fn = jax.hessian(_potential)
    grad_fn = jax.grad(_potential)
    # start: each source's interpolant minimum μ̂_S with its curvature, weighted least squares
    k = jnp.argmin(interps.values, axis=1)
    mu_hat = jnp.take_along_axis(interps.nodes, k[:, None], axis=1)[:, 0]
    curv = jax.vmap(jax.grad(jax.grad(interpolant_value, argnums=1), argnums=1))(interps,
                                                                                  mu_hat)
    w = mask * jnp.clip(curv, 1e-12, None) / 2.0
    a = basis.T @ (w[:, None] * basis) + jnp.diag(1.0 / scale**2)
    theta0 = jnp.linalg.solve(a, basis.T @ (w * (mu_hat - offset)))

    def body(_, theta):
        g = grad_fn(theta, offset, basis, scale, interps, mask)
        h = hess_fn(theta, offset, basis, scale, interps, mask)
        lam_min = jnp.min(jnp.linalg.eigvalsh(h))
        shift = jnp.where(lam_min > 0, 0.0, -lam_min + 1.0 / jnp.max(scale) ** 2)
        step = -jnp.linalg.solve(h + shift * jnp.eye(h.shape[0]), g)
        cand = theta[None, :] + _STEPS[:, None] * step[None, :]
        vals = jax.vmap(lambda t: _potential(t, offset, basis, scale, interps, mask))(cand)
        vals = jnp.where(jnp.isfinite(vals), vals, jnp.inf)
        return cand[jnp.argmin(vals)]

    theta = jax.lax.fori_loop(0, 60, body, theta0)
    g = grad_fn(theta, offset, basis, scale, interps, mask)
    h = hess_fn(theta, offset, basis, scale, interps, mask)
    return theta, g, h, _potential(theta, offset, basis, scale, interps, mask)


def mode(model: ShapeModel, interps: MuInterpolant, mask: Any = None) -> dict[str, Any]:
    """The posterior mode θ̂, the Hessian of −ln(prior × likelihood) there and its gradient."""
    _check_shapes(model, interps)
    offset, basis, scale = model.arrays()
    theta, g, h, u = _newton(offset, basis, scale, interps, _mask(mask, model.basis.shape[0]))
    return {"theta": np.asarray(theta), "gradient": np.asarray(g), "hessian": np.asarray(h),
            "potential": float(u)}


@jax.jit
def _scan_1d(offset, basis, scale, interps, mask):
    """Log posterior on 4001 points over ±8 prior sd of the one coefficient."""
    x = jnp.linspace(-8.0, 8.0, 4001) * scale[0]
    f = -jax.vmap(lambda t: _potential(t[None], offset, basis, scale, interps, mask))(x)
    return x, jnp.where(jnp.isfinite(f), f, -jnp.inf)


@jax.jit
def _trapezoid_1d(lo, hi, offset, basis, scale, interps, mask):
    def lnz(n):
        x = jnp.linspace(lo, hi, n)
        f = -jax.vmap(lambda t: _potential(t[None], offset, basis, scale, interps, mask))(x)
        wts = jnp.ones(n).at[0].set(0.5).at[-1].set(0.5) * (x[1] - x[0])
        return jax.nn.logsumexp(f + jnp.log(wts))

    return lnz(1601), lnz(801)


def _quadrature_1d(offset, basis, scale, interps, mask) -> tuple[float, float]:
    """The log evidence of one coefficient and its error.

    A scan over ±8 prior sd finds where the posterior is (every mode), then trapezoid rules
    of 1601 and 801 points over the region within 60 of the maximum log density (widened by
    two scan steps).
    """
    x, f = (np.asarray(a) for a in _scan_1d(offset, basis, scale, interps, mask))
    inside = np.flatnonzero(f > f.max() - 60.0)
    step = x[1] - x[0]
    lo, hi = x[inside[0]] - 2 * step, x[inside[-1]] + 2 * step
    fine, coarse = _trapezoid_1d(lo, hi, offset, basis, scale, interps, mask)
    return float(fine), abs(float(fine - coarse))


@functools.partial(jax.jit, static_argnames="num_draws")
def _importance(key, theta_hat, cov, offset, basis, scale, interps, mask, num_draws):
    dim = theta_hat.shape[0]
    df = 5.0
    chol = jnp.linalg.cholesky(cov)
    k1, k2 = jax.random.split(key)
    zn = jax.random.normal(k1, (num_draws, dim))
    chi = jax.random.chisquare(k2, df, (num_draws,))
    draws = theta_hat + (zn @ chol.T) / jnp.sqrt(chi / df)[:, None]
    # log density of the multivariate Student-t proposal
    sol = jax.scipy.linalg.solve_triangular(chol, (draws - theta_hat).T, lower=True)
    maha = jnp.sum(sol**2, axis=0)
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diag(chol)))
    logq = (jax.scipy.special.gammaln((df + dim) / 2) - jax.scipy.special.gammaln(df / 2)
            - 0.5 * dim * jnp.log(df * jnp.pi) - 0.5 * logdet
            - 0.5 * (df + dim) * jnp.log1p(maha / df))
    logp = -jax.vmap(lambda t: _potential(t, offset, basis, scale, interps, mask))(draws)
    logw = jnp.where(jnp.isfinite(logp), logp - logq, -jnp.inf)
    return logw, draws


def log_evidence(model: ShapeModel, interps: MuInterpolant, mask: Any = None, *,
                 rng_key: Any = 0, num_draws: int = 8192, return_draws: bool = False
                 ) -> dict[str, Any]:
    """The log evidence ln Z = ln ∫ N(θ; 0, scale²) Π_S L_S(μ_S(θ)) dθ, with its error.

    One coefficient: a scan over ±8 prior standard deviations, then trapezoid rules of 1601
    and 801 points over the region within 60 of the largest log density; error
    |ln Z(1601) − ln Z(801)|. Several: importance sampling from a Student-t
    (5 degrees of freedom) with the Laplace covariance widened by 1.5², error the delta-method
    standard error sqrt(var(w)/N)/mean(w); ``laplace`` gives the Laplace approximation.

    With ``return_draws`` (several coefficients) the importance draws and their normalised
    weights are returned too (``draws`` (N, P), ``weights`` (N,)): weighted, they are draws of
    the posterior (Monte Carlo error set by ``ess``).

    Returns
    -------
    dict
        ``log_evidence``, ``log_evidence_error``, ``method``, ``laplace`` (None where the
        Hessian at the mode is not positive definite), ``mode`` (θ̂),
        ``ess`` (importance sampling), ``mu_at_mode`` (per source [s TeV^-I]).
    """
    found = mode(model, interps, mask)
    offset, basis, scale = model.arrays()
    m = _mask(mask, model.basis.shape[0])
    h, theta = found["hessian"], found["theta"]
    dim = model.num_parameters
    sign, logdet = np.linalg.slogdet(h)
    laplace = (-found["potential"] + 0.5 * dim * math.log(2 * math.pi) - 0.5 * logdet
               if sign > 0 else float("nan"))
    mu_mode = np.asarray(offset + basis @ jnp.asarray(theta))
    out: dict[str, Any] = {"laplace": float(laplace) if sign > 0 else None,
                           "mode": theta.tolist(),
                           "mu_at_mode": mu_mode.tolist()}
    if dim == 1:
        lnz, err = _quadrature_1d(offset, basis, scale, interps, m)
        out.update(log_evidence=lnz, log_evidence_error=err, method="quadrature", ess=None)
        return out
    # proposal covariance: the inverse Hessian, its eigenvalues kept ≥ the prior's precision
    # bound where the mode search ended off a clean maximum (a kink of an interpolant)
    evals, evecs = np.linalg.eigh(0.5 * (h + h.T))
    evals = np.maximum(evals, 1.0 / float(np.max(model.scale)) ** 2)
    cov = (evecs / evals) @ evecs.T * 1.5**2
    key = jax.random.PRNGKey(rng_key) if isinstance(rng_key, int) else rng_key
    logw, draws = _importance(key, jnp.asarray(theta), jnp.asarray(cov), offset, basis,
                              scale, interps, m, int(num_draws))
    logw = np.asarray(logw)
    top = logw.max()
    w = np.exp(logw - top)
    mean = w.mean()
    out.update(log_evidence=float(top + math.log(mean)),
               log_evidence_error=float(w.std() / math.sqrt(w.size) / mean),
               method="importance", ess=float(w.sum() ** 2 / (w**2).sum()))
    if return_draws:
        out.update(draws=np.asarray(draws), weights=w / w.sum())
    return out


# ----------------------------------------------------------------------------------------------
# NUTS


_SAMPLERS: dict[Any, Any] = {}


def _numpyro_model(offset, basis, scale, interps, mask):
    import numpyro
    import numpyro.distributions as dist

    theta = numpyro.sample("theta", dist.Normal(0.0, scale).to_event(1))
    numpyro.factor("log_likelihood", _loglike(theta, offset, basis, interps, mask))


def sample_posterior(model: ShapeModel, interps: MuInterpolant, mask: Any = None, *,
                     rng_key: int = 0, num_warmup: int = 500, num_samples: int = 1000,
                     num_chains: int = 2) -> dict[str, Any]:
    """NUTS draws of θ (numpyro; sequential chains) and their convergence diagnostics.

    Returns
    -------
    dict
        ``draws`` (chains, samples, P), ``r_hat`` (split R̂) and ``ess_bulk`` per coefficient
        (numpyro.diagnostics), ``divergences``.
    """
    from numpyro.infer import MCMC, NUTS

    _check_shapes(model, interps)
    offset, basis, scale = model.arrays()
    m = _mask(mask, model.basis.shape[0])
    start = mode(model, interps, mask)["theta"]
    # one MCMC object per shape and setting: run() with new arrays reuses its compiled
    # sampler (jit_model_args=True), a new object would trace and compile it again (~20 s)
    key = (tuple(basis.shape), tuple(np.shape(interps.nodes)), num_warmup, num_samples,
           num_chains)
    mcmc = _SAMPLERS.get(key)
    if mcmc is None:
        mcmc = MCMC(NUTS(_numpyro_model, dense_mass=True), num_warmup=num_warmup,
                    num_samples=num_samples, num_chains=num_chains,
                    chain_method="sequential", progress_bar=False, jit_model_args=True)
        _SAMPLERS[key] = mcmc
    init = {"theta": jnp.broadcast_to(jnp.asarray(start), (num_chains, start.size))}
    mcmc.run(jax.random.PRNGKey(rng_key), offset, basis, scale, interps, m,
             init_params=init if num_chains > 1 else {"theta": jnp.asarray(start)},
             extra_fields=("diverging",))
    draws = np.asarray(mcmc.get_samples(group_by_chain=True)["theta"])
    div = int(np.asarray(mcmc.get_extra_fields()["diverging"]).sum())
    from numpyro.diagnostics import effective_sample_size, split_gelman_rubin

    r_hat = np.atleast_1d(split_gelman_rubin(draws))
    ess = np.atleast_1d(effective_sample_size(draws))
    return {"draws": draws, "r_hat": r_hat.tolist(), "ess_bulk": ess.tolist(),
            "divergences": div}
