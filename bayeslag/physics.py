"""Cosmology, the light-distance function κ_*(z) of any dispersion card, delays and λ ↔ Λ.

Everything here is plain ``jax.numpy``: jit-able, differentiable and vectorised. Units inside
(PHYSICS.md): energies in TeV, times in s, H0 in km s^-1 Mpc^-1 (converted once to s^-1 by
:func:`hubble_rate`), redshift dimensionless.

Integrals use fixed-order Gauss–Legendre quadrature on [0, z]. The integrands are analytic on
the real axis; the nearest singularity of 1/E(z) for the default cosmology is at
z ≈ −0.35 ± 1.12i, so a 64-node rule converges to round-off for 0 ≤ z ≲ 20 (tested against
scipy's adaptive quadrature to 1e-12 relative). The nested integral I(z) inside HI(z) terms is
the same rule applied at each outer node. Terms of a card that share an integrand structure share
one integral (:meth:`~bayeslag.cards.DispersionCard.reduced`), so the cost of κ_* grows with
the number of distinct (power of 1+z, power of HI) pairs, not with the number of terms.

Validation. :func:`check_kappa` evaluates κ_* of a card in plain numpy (nothing is compiled)
at the redshifts where a card meets a source and refuses, with a :class:`CardError` naming the
card file and its dominant term, values that are not finite or exceed :data:`KAPPA_MAX` in
magnitude, redshifts outside [0, :data:`Z_MAX`], and (``nonzero=True``, for analyses that
divide by κ_*) |κ_*| < :data:`KAPPA_MIN`. :func:`kappa_star` and :func:`kappa_basis` call it
themselves whenever their inputs are concrete (not traced by ``jax.jit``/``grad``/``vmap``).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.toml import CardError
from bayeslag.cards import DispersionCard

__all__ = [
    "DEFAULT_COSMOLOGY",
    "KAPPA_MAX",
    "KAPPA_MIN",
    "MPC_KM",
    "PLANCK_ENERGY_GEV",
    "Z_MAX",
    "Cosmology",
    "check_kappa",
    "comoving_integral",
    "delay",
    "efunc",
    "hi_function",
    "hubble_rate",
    "intrinsic_delay",
    "intrinsic_mu",
    "kappa_basis",
    "kappa_star",
    "lambda_from_scale",
    "scale_from_lambda",
    "term_integrals",
]

#: One megaparsec in km (IAU 2012/2015: au = 149 597 870.7 km, pc = 648000/π au).
MPC_KM = 3.0856775814913673e19
#: Planck energy [GeV] (PHYSICS.md).
PLANCK_ENERGY_GEV = 1.22089e19
_TEV_PER_GEV = 1e-3

DEFAULT_NUM_NODES = 64

#: Largest redshift of a source (and of :func:`check_kappa`): the 64-node rule is validated to
#: z ≈ 20 (module docstring), well beyond the farthest γ-ray source known (a GRB at z ≈ 9.4).
Z_MAX = 20.0
#: Largest |κ_*| accepted where a card meets a source. The built-in cards reach |κ_*| ≈ 5e3
#: (DSR2 at z = 20); 1e8 leaves four orders of magnitude for other cards and parameter values,
#: and keeps λ·κ_*·E^I, κ_*² (the curvature in λ) and μ/κ_* far inside float64.
KAPPA_MAX = 1e8
#: Smallest |κ_*| accepted where an analysis divides by κ_* (``check_kappa(nonzero=True)``):
#: the smallest physical κ_* is that of an O(z²) card for a Galactic pulsar at 10 pc
#: (z ≈ 2e-9, κ_* ≈ 5e-18); below 1e-30 λ = μ/κ_* is meaningless.
KAPPA_MIN = 1e-30
_CHECK_CHUNK = 256  # redshifts per block of check_kappa's nested rule (256 × 64 × 64 floats)


class Cosmology(NamedTuple):
    """Flat ΛCDM without radiation: E(z) = sqrt(Ωm (1+z)^3 + ΩΛ) (a JAX pytree).

    Attributes
    ----------
    H0 : float [km s^-1 Mpc^-1]
    Om0 : float
        Matter density Ωm.
    Ode0 : float
        Dark-energy density ΩΛ.
    """

    H0: float = 73.0
    Om0: float = 0.315
    Ode0: float = 0.685

    @classmethod
    def flat(cls, H0: float = 73.0, Om0: float = 0.315, Ode0: float | None = None) -> Cosmology:
        """A validated flat cosmology; ΩΛ defaults to 1 − Ωm.

        Raises ``ValueError`` for non-finite or non-positive H0, Ωm outside [0, 1], or
        Ωm + ΩΛ ≠ 1 (the E(z) of PHYSICS.md has no curvature term).
        """
        ode = 1.0 - Om0 if Ode0 is None else Ode0
        if not np.isfinite(H0) or H0 <= 0:
            raise ValueError(f"H0 must be a positive number of km/s/Mpc, got {H0!r}")
        if not (0.0 <= Om0 <= 1.0):
            raise ValueError(f"Om0 must lie in [0, 1], got {Om0!r}")
        if not np.isfinite(ode):
            raise ValueError(f"Ode0 must be a finite number, got {ode!r}")
        if abs(Om0 + ode - 1.0) > 1e-9:
            raise ValueError(f"flat ΛCDM needs Om0 + Ode0 = 1, got {Om0} + {ode} = {Om0 + ode}")
        return cls(float(H0), float(Om0), float(ode))


DEFAULT_COSMOLOGY = Cosmology()


def hubble_rate(H0: float | jax.Array) -> jax.Array:
    """H0 in s^-1 from H0 in km s^-1 Mpc^-1."""
    return jnp.asarray(H0) / MPC_KM


def efunc(z: jax.Array, cosmo: Cosmology = DEFAULT_COSMOLOGY) -> jax.Array:
    """E(z) = H(z)/H0 = sqrt(Ωm (1+z)^3 + ΩΛ)."""
    return jnp.sqrt(cosmo.Om0 * (1.0 + z) ** 3 + cosmo.Ode0)


@functools.lru_cache(maxsize=16)
def _gauss_legendre(num_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    # cached (an eigenvalue problem per call otherwise); read-only so no caller can change it
    x, w = np.polynomial.legendre.leggauss(num_nodes)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def _nodes(z: jax.Array, num_nodes: int) -> tuple[jax.Array, jax.Array]:
    """Nodes z'(..., n) on [0, z] and their weights (..., n) including the Jacobian z/2."""
    x, w = _gauss_legendre(num_nodes)
    z = jnp.asarray(z)[..., None]
    return 0.5 * z * (1.0 + x), 0.5 * z * w


def comoving_integral(z: jax.Array, cosmo: Cosmology = DEFAULT_COSMOLOGY,
                      num_nodes: int = DEFAULT_NUM_NODES) -> jax.Array:
    """H0 · I(z) = ∫_0^z dz'/E(z') (dimensionless; H0·c⁻¹ × comoving distance)."""
    nodes, weights = _nodes(z, num_nodes)
    return jnp.sum(weights / efunc(nodes, cosmo), axis=-1)


def hi_function(z: jax.Array, cosmo: Cosmology = DEFAULT_COSMOLOGY,
                num_nodes: int = DEFAULT_NUM_NODES) -> jax.Array:
    """HI(z) = H(z) · I(z) = E(z) ∫_0^z dz'/E(z') (dimensionless, paper sec. II.C)."""
    return efunc(z, cosmo) * comoving_integral(z, cosmo, num_nodes)


def term_integrals(z: jax.Array, exponents: tuple[tuple[int, int], ...],
                   cosmo: Cosmology = DEFAULT_COSMOLOGY,
                   num_nodes: int = DEFAULT_NUM_NODES) -> jax.Array:
    """∫_0^z (1+z')^a HI(z')^q / E(z') dz' for each static (a, q) in ``exponents``.

    Returns an array of shape ``z.shape + (len(exponents),)``. Repeated pairs are integrated
    once (the cost grows with the number of distinct pairs).
    """
    z = jnp.asarray(z, dtype=jnp.float64)
    exponents = tuple(exponents)
    position: dict[tuple[int, int], int] = {}
    for e in exponents:
        position.setdefault(e, len(position))
    nodes, weights = _nodes(z, num_nodes)
    inv_e = 1.0 / efunc(nodes, cosmo)
    one_plus = 1.0 + nodes
    hi = hi_function(nodes, cosmo, num_nodes) if any(q for _, q in exponents) else None
    cols = []
    for a, q in position:
        integrand = inv_e * one_plus ** a
        if q:
            integrand = integrand * hi ** q
        cols.append(jnp.sum(weights * integrand, axis=-1))
    out = jnp.stack(cols, axis=-1)
    if len(position) != len(exponents):
        out = out[..., np.asarray([position[e] for e in exponents])]
    return out


def _theta(card: DispersionCard, params: Mapping[str, float] | Sequence[float] | jax.Array | None
           ) -> jax.Array:
    """Parameter vector in the card's order; traced values pass through untouched."""
    if params is None:
        return jnp.asarray(card.defaults, dtype=jnp.float64)
    if isinstance(params, Mapping):
        unknown = sorted(set(params) - set(card.parameters))
        if unknown:
            raise KeyError(f"card '{card.name}' has no parameter(s) {', '.join(unknown)}; "
                           f"its parameters are: {', '.join(card.parameters) or '(none)'}")
        vals = [jnp.asarray(params.get(p, d), dtype=jnp.float64)
                for p, d in zip(card.parameters, card.defaults, strict=True)]
        return jnp.stack(vals) if vals else jnp.zeros((0,))
    theta = jnp.asarray(params, dtype=jnp.float64).reshape(-1)
    if theta.shape[0] != card.num_parameters:
        raise ValueError(f"card '{card.name}' expects {card.num_parameters} parameter values "
                         f"({', '.join(card.parameters)}), got {theta.shape[0]}")
    return theta


def kappa_basis(z: jax.Array, card: DispersionCard, cosmo: Cosmology = DEFAULT_COSMOLOGY,
                num_nodes: int = DEFAULT_NUM_NODES) -> tuple[jax.Array, jax.Array]:
    """κ_* as a basis linear in the card's parameters: κ_*(z; θ) = offset(z) + basis(z) @ θ.

    Parameters
    ----------
    z : array [dimensionless]
    card : DispersionCard (static)

    Returns
    -------
    offset : array, shape z.shape
        Contribution of the constant parts of the coefficients.
    basis : array, shape z.shape + (card.num_parameters,)
        One function of z per parameter.
    """
    require_x64()
    if _concrete(z, cosmo):
        check_kappa(card, z, cosmo=cosmo, basis=True)
    return _kappa_basis(z, card, cosmo, num_nodes)


def _kappa_basis(z: jax.Array, card: DispersionCard, cosmo: Cosmology, num_nodes: int
                 ) -> tuple[jax.Array, jax.Array]:
    exponents, matrix = card.reduced()
    ints = term_integrals(z, exponents, cosmo, num_nodes)
    full = ints @ jnp.asarray(matrix)
    return full[..., 0], full[..., 1:]


def kappa_star(z: jax.Array, card: DispersionCard,
               params: Mapping[str, float] | Sequence[float] | jax.Array | None = None,
               cosmo: Cosmology = DEFAULT_COSMOLOGY,
               num_nodes: int = DEFAULT_NUM_NODES) -> jax.Array:
    """Dimensionless light-distance function κ_*(z) = H0 κ(z) (paper eqs. kappaB, DtKappa).

    κ_*(z) = ∫_0^z Σ_m B_m(z') (1+z')^m / E(z') dz'

    Parameters
    ----------
    z : array [dimensionless]
        Redshift(s); any shape.
    card : DispersionCard
        The lag-redshift model (static under jit).
    params : mapping, sequence or array, optional
        Values of the card's parameters (e.g. η1, η2, η3); the card's defaults if omitted.
    cosmo : Cosmology

    Returns
    -------
    array, shape z.shape

    Raises
    ------
    CardError
        For concrete (not traced) inputs where κ_* is not finite or exceeds
        :data:`KAPPA_MAX` (:func:`check_kappa`).
    ValueError
        For a concrete redshift outside [0, :data:`Z_MAX`].
    """
    require_x64()
    if _concrete(z, params, cosmo):
        check_kappa(card, z, params, cosmo)
    theta = _theta(card, params)
    offset, basis = _kappa_basis(z, card, cosmo, num_nodes)
    return offset + basis @ theta


# ----------------------------------------------------------------------------------------------
# validation of κ_* where a card meets a source (plain numpy: nothing is compiled)


def _concrete(*values: object) -> bool:
    """True when no leaf of ``values`` is a JAX tracer (the values are known now)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(values))


def _term_integrals_np(z: np.ndarray, exponents: tuple[tuple[int, int], ...], cosmo: Cosmology,
                       num_nodes: int = DEFAULT_NUM_NODES) -> np.ndarray:
    """:func:`term_integrals` in numpy for a 1-d ``z`` (shape (len(z), len(exponents)))."""
    x, w = _gauss_legendre(num_nodes)
    om, ode = float(cosmo.Om0), float(cosmo.Ode0)

    def e_of(zz: np.ndarray) -> np.ndarray:
        return np.sqrt(om * (1.0 + zz) ** 3 + ode)

    nodes = 0.5 * z[:, None] * (1.0 + x)
    weights = 0.5 * z[:, None] * w
    inv_e = 1.0 / e_of(nodes)
    hi = None
    if any(q for _, q in exponents):
        hi = np.empty_like(nodes)
        for i in range(0, len(z), _CHECK_CHUNK):  # the nested rule: (chunk, n, n) at a time
            outer = nodes[i:i + _CHECK_CHUNK]
            inner = 0.5 * outer[..., None] * (1.0 + x)
            hi[i:i + _CHECK_CHUNK] = e_of(outer) * np.sum(0.5 * outer[..., None] * w
                                                          / e_of(inner), axis=-1)
    cols = []
    for a, q in exponents:
        integrand = inv_e * (1.0 + nodes) ** a
        if q:
            integrand = integrand * hi ** q
        cols.append(np.sum(weights * integrand, axis=-1))
    return np.stack(cols, axis=-1)


def check_kappa(card: DispersionCard, z: float | Sequence[float] | np.ndarray,
                params: Mapping[str, float] | Sequence[float] | np.ndarray | None = None,
                cosmo: Cosmology = DEFAULT_COSMOLOGY, *, nonzero: bool = False,
                basis: bool = False, source: str = "") -> np.ndarray:
    """Check κ_*(z) of a card at the redshifts where it is used; returns κ_* (numpy).

    Evaluated in plain numpy (the quadrature of :func:`term_integrals`), so a bad card is
    refused before anything is compiled by JAX/XLA. Called by :func:`kappa_star` and
    :func:`kappa_basis` whenever their inputs are concrete; call it yourself before a jitted
    evaluation (where z is traced), with ``nonzero=True`` where an analysis divides by κ_*.

    Parameters
    ----------
    card : DispersionCard
    z : float or array [dimensionless]
        Redshift(s), each finite and in [0, :data:`Z_MAX`].
    params : mapping or sequence, optional
        The card's parameter values (its defaults if omitted).
    cosmo : Cosmology
    nonzero : bool
        Also require |κ_*(z)| >= :data:`KAPPA_MIN` (for analyses that divide by κ_*).
    basis : bool
        Check the offset and each parameter's basis function of :func:`kappa_basis` (per
        unit parameter value) instead of κ_* at ``params``.
    source : str
        Name of the source the redshifts belong to (for the message).

    Returns
    -------
    numpy array, shape of ``z``
        κ_*(z) (the offset of :func:`kappa_basis` when ``basis``).

    Raises
    ------
    ValueError
        For a redshift that is not finite or outside [0, :data:`Z_MAX`].
    CardError
        Naming the card file and its dominant term (``terms[k].coefficient``) where κ_* is not
        finite or |κ_*| > :data:`KAPPA_MAX`, or (``nonzero``) naming ``terms`` where
        |κ_*| < :data:`KAPPA_MIN`.
    """
    zs = np.asarray(z, dtype=np.float64)
    flat = zs.reshape(-1)
    at = f" (the redshift of source '{source}')" if source else ""
    bad = flat[~(np.isfinite(flat) & (flat >= 0.0) & (flat <= Z_MAX))]
    if bad.size:
        raise ValueError(f"redshift z = {bad[0]:g}{at} is outside [0, {Z_MAX:g}]: κ_* of "
                         f"card '{card.name}' is computed (and source cards are accepted) only "
                         "there")
    exponents, matrix = card.reduced()
    first_term = {e: k for k, e in reversed(list(enumerate(card.exponents)))}
    path = card.path or f"<card {card.name}>"
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        ints = _term_integrals_np(flat, exponents, cosmo)
        if basis:
            # (z, distinct pair, column): the offset and one basis function per parameter
            parts = ints[:, :, None] * matrix[None, :, :]
            names = ["", *(f" for parameter {p} = 1" for p in card.parameters)]
        else:
            if params is not None and not isinstance(params, Mapping):
                params = np.asarray(params, dtype=np.float64).reshape(-1)
            theta = np.asarray(card.parameter_vector(params), dtype=np.float64)
            coefficients = matrix @ np.concatenate([[1.0], theta])
            parts = (ints * coefficients)[:, :, None]
            shown = ", ".join(f"{p} = {v:g}" for p, v in zip(card.parameters, theta,
                                                             strict=True))
            names = [f" with {shown}" if shown else ""]
        values = np.sum(parts, axis=1)
    for col, label in enumerate(names):
        vals, contrib = values[:, col], parts[:, :, col]
        wrong = ~np.isfinite(vals) | (np.abs(vals) > KAPPA_MAX) | ~np.all(np.isfinite(contrib),
                                                                          axis=1)
        if np.any(wrong):
            i = int(np.argmax(wrong))
            mag = np.where(np.isfinite(contrib[i]), np.abs(contrib[i]), np.inf)
            k = first_term[exponents[int(np.argmax(mag))]]
            raise CardError(path, f"terms[{k}].coefficient",
                            f"κ_*(z = {flat[i]:g}){label} = {vals[i]:.6g}{at} is outside "
                            f"[-{KAPPA_MAX:g}, {KAPPA_MAX:g}]: the card is not a physical "
                            f"light-distance function there (the built-in cards have "
                            f"|κ_*| < 5e3 for z <= {Z_MAX:g}); this term dominates")
        if nonzero and not basis:
            small = np.abs(vals) < KAPPA_MIN
            if np.any(small):
                i = int(np.argmax(small))
                raise CardError(path, "terms", f"κ_*(z = {flat[i]:g}){label} = {vals[i]:.3g}"
                                f"{at}: |κ_*| < {KAPPA_MIN:g}, the card predicts no lag there "
                                "and λ = μ/κ_* is undefined")
    return values[:, 0].reshape(zs.shape)


def delay(energy: jax.Array, lam: jax.Array, kappa: jax.Array, order: int,
          e_ref: float | jax.Array = 0.0) -> jax.Array:
    """Arrival delay Δt(E) = λ · κ_*(z) · (I+1)/2 · (E^I − E_ref^I)  [s].

    Parameters
    ----------
    energy : array [TeV]
    lam : float or array [s TeV^-I]
        Lag parameter λ = 1/(H0 Λ^I); λ > 0 is subluminal for κ_* > 0.
    kappa : float or array
        κ_*(z) of the source.
    order : int
        Order I of the MDR (static).
    e_ref : float [TeV]
        Reference energy; 0 unless the source card says otherwise.
    """
    factor = 0.5 * (order + 1)
    return lam * kappa * factor * (energy ** order - jnp.asarray(e_ref) ** order)


def intrinsic_delay(energy: jax.Array, tau: jax.Array, z: jax.Array, order: int,
                    e_ref: float | jax.Array = 0.0) -> jax.Array:
    """Observed source-intrinsic delay Δt_int(E) = (1+z) τ ((E(1+z))^I − (E_ref(1+z))^I)  [s].

    The source delays the emission of a photon of rest-frame energy E(1+z) by
    τ ((E(1+z))^I − (E_ref(1+z))^I) in its own frame; the observer sees that delay stretched
    by (1+z) (PHYSICS.md, "Source-intrinsic lags"). For I = 1 it is τ (1+z)² (E − E_ref).

    Parameters
    ----------
    energy : array [TeV]
        Observed energy.
    tau : float or array [s TeV^-I]
        Intrinsic lag coefficient in the source frame; τ > 0 delays high energies.
    z : float or array
        Redshift of the source.
    order : int
        Power I of the energy dependence (static; the propagation order unless chosen otherwise).
    e_ref : float [TeV]
        Observed reference energy (the source card's ``e_ref``).
    """
    stretch = 1.0 + jnp.asarray(z)
    return stretch * tau * ((energy * stretch) ** order - (jnp.asarray(e_ref) * stretch) ** order)


def intrinsic_mu(tau: jax.Array, z: jax.Array, order: int) -> jax.Array:
    """The propagation lag μ = λκ_* [s TeV^-I] that equals an intrinsic lag τ of the same order.

    Δt_int(E) = μ_int (I+1)/2 (E^I − E_ref^I) with μ_int = 2 (1+z)^(I+1) τ / (I+1), so a source's
    total lag is that of :func:`delay` at μ = λκ_*(z) + μ_int: the likelihood needs no new
    function, only a shifted μ.
    """
    return 2.0 * (1.0 + jnp.asarray(z)) ** (order + 1) * jnp.asarray(tau) / (order + 1)


def lambda_from_scale(scale_gev: float | jax.Array, order: int, H0: float = 73.0) -> jax.Array:
    """λ = 1 / (H0 Λ^I) [s TeV^-I] for a scale Λ [GeV] (positive: the subluminal sign)."""
    scale_tev = jnp.asarray(scale_gev) * _TEV_PER_GEV
    return 1.0 / (hubble_rate(H0) * scale_tev ** order)


def scale_from_lambda(lam: float | jax.Array, order: int, H0: float = 73.0) -> jax.Array:
    """Λ = (H0 |λ|)^(-1/I) [GeV] for a lag parameter λ [s TeV^-I]; λ = 0 gives +inf.

    Concrete (not traced) input is computed in numpy and returned as a numpy value (the same
    float64 formula, without a device round trip); traced input stays in JAX.
    """
    if _concrete(lam, H0):
        with np.errstate(divide="ignore"):
            rate = np.asarray(H0, dtype=np.float64) / MPC_KM
            lam_abs = np.abs(np.asarray(lam, dtype=np.float64))
            return (rate * lam_abs) ** (-1.0 / order) / _TEV_PER_GEV
    lam = jnp.abs(jnp.asarray(lam, dtype=jnp.float64))
    with np.errstate(divide="ignore"):
        scale_tev = (hubble_rate(H0) * lam) ** (-1.0 / order)
    return scale_tev / _TEV_PER_GEV


def lambda_planck(order: int = 1, H0: float = 73.0) -> float:
    """λ for Λ = E_P (34.6 s/TeV for I = 1 and H0 = 73; the paper's 36 s/TeV is H0 = 70)."""
    return float(lambda_from_scale(PLANCK_ENERGY_GEV, order, H0))
