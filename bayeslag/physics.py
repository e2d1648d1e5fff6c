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

Units at the edge. Every public function that takes a physical value also accepts an astropy
``Quantity`` and converts it to the documented unit
(:func:`bayeslag._internal.quantities.as_value`): energies to TeV, the scale Λ to GeV, λ and
τ to s TeV^-I (I the order), H0 to km s^-1 Mpc^-1, redshifts and κ_* to dimensionless
numbers. A Quantity of another dimension is refused with an
``astropy.units.UnitConversionError`` (a ``ValueError``) naming the argument. Plain numbers
are taken to be in the documented units and pass through untouched (nothing imports astropy
for them, and ``jax.jit``/``vmap``/``grad`` trace exactly as before; convert Quantities before
a jitted call, JAX itself would drop their units). Cards may be given by name (``"JP"``) or
path wherever a :class:`~bayeslag.cards.DispersionCard` is expected, and an astropy
``FlatLambdaCDM`` wherever a :class:`Cosmology` is (:meth:`Cosmology.from_astropy`).

Validation. :func:`check_kappa` evaluates κ_* of a card in plain numpy (nothing is compiled)
at the redshifts where a card meets a source and refuses, with a :class:`CardError` naming the
card file and its dominant term, values that are not finite or exceed :data:`KAPPA_MAX` in
magnitude, redshifts outside [0, :data:`Z_MAX`], and (``nonzero=True``, for analyses that
divide by κ_*) |κ_*| < :data:`KAPPA_MIN`. :func:`kappa_star` and :func:`kappa_basis` call it
themselves whenever their inputs are concrete (not traced by ``jax.jit``/``grad``/``vmap``).
"""

from __future__ import annotations

import functools
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.quantities import KM_S_MPC, as_value, lag_unit
from bayeslag._internal.toml import CardError
from bayeslag.cards import DispersionCard, load

__all__ = [
    "DEFAULT_COSMOLOGY",
    "KAPPA_MAX",
    "KAPPA_MIN",
    "MPC_KM",
    "PLANCK_ENERGY_GEV",
    "Z_MAX",
    "Cosmology",
    "as_card",
    "as_cosmology",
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
    "lambda_planck",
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

    Build one with :meth:`flat` (validated; H0 may be an astropy Quantity) or convert an
    astropy cosmology with :meth:`from_astropy`. The plain constructor ``Cosmology(H0, Om0,
    Ode0)`` does not check its values, because JAX rebuilds pytrees with tracers, gradients
    and placeholders as leaves; every function of this module checks a concrete Cosmology
    where it is used (:func:`as_cosmology`) and refuses, with a ``ValueError`` naming the
    field, a non-positive or non-finite H0, Ωm outside [0, 1], a non-finite ΩΛ or
    Ωm + ΩΛ ≠ 1 (the E(z) of PHYSICS.md has no curvature term).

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
    def flat(cls, H0: Any = 73.0, Om0: Any = 0.315, Ode0: Any = None) -> Cosmology:
        """A validated flat cosmology; ΩΛ defaults to 1 − Ωm.

        Parameters
        ----------
        H0 : float [km s^-1 Mpc^-1] or astropy Quantity (any unit of 1/time)
        Om0, Ode0 : float (dimensionless; Ode0 = 1 − Om0 if omitted)

        Raises
        ------
        ValueError
            For non-finite or non-positive H0, Ωm outside [0, 1], a non-finite ΩΛ, or
            Ωm + ΩΛ ≠ 1; a Quantity H0 that is not a rate (``UnitConversionError``).
        TypeError
            For a value that is not a real number (a string, a bool, None, ...).
        """
        h0 = _real_scalar(as_value(H0, KM_S_MPC, "H0", "the Hubble constant"), "H0")
        om = _real_scalar(as_value(Om0, "", "Om0"), "Om0")
        ode = 1.0 - om if Ode0 is None else _real_scalar(as_value(Ode0, "", "Ode0"), "Ode0")
        _check_cosmology_values(h0, om, ode)
        return cls(h0, om, ode)

    @classmethod
    def from_astropy(cls, cosmo: Any) -> Cosmology:
        """The flat ΛCDM of an astropy cosmology (a ``FlatLambdaCDM``, or flat ``LambdaCDM``).

        E.g. ``Cosmology.from_astropy(FlatLambdaCDM(H0=70, Om0=0.3, Tcmb0=0))``. H0 and Ωm
        are taken over and ΩΛ = 1 − Ωm: bayeslag's E(z) has no radiation and no neutrino term
        (PHYSICS.md). If the astropy cosmology has radiation or neutrinos (Tcmb0 > 0, so
        Ogamma0 + Onu0 > 0) they are ignored, their density goes to ΩΛ, and a ``UserWarning``
        says so with the largest relative difference of E(z) from astropy's on
        0 ≤ z ≤ :data:`Z_MAX` (for Planck18, whose Onu0 includes a 0.06 eV neutrino:
        −0.1 % at z = 0.5, −0.17 % at z = 1, −0.5 % at z = 20). With Tcmb0 = 0 the two
        E(z) agree to round-off.

        Raises
        ------
        TypeError
            For an object that is not an astropy cosmology.
        ValueError
            For a curved cosmology (Ω_k ≠ 0) or dark energy that is not a cosmological
            constant (w ≠ −1, e.g. ``FlatwCDM``).
        """
        module = type(cosmo).__module__ or ""
        if not module.startswith("astropy.cosmology"):
            raise TypeError(f"Cosmology.from_astropy needs an astropy cosmology "
                            f"(astropy.cosmology.FlatLambdaCDM), got {type(cosmo).__name__}")
        from astropy.cosmology import LambdaCDM

        kind = type(cosmo).__name__
        name = f"astropy cosmology {cosmo.name} ({kind})" if cosmo.name else f"astropy {kind}"
        if not isinstance(cosmo, LambdaCDM):
            raise ValueError(f"{name} has dark energy other than a "
                             "cosmological constant; bayeslag's E(z) is flat ΛCDM (w = −1): "
                             "give a FlatLambdaCDM")
        if abs(float(cosmo.Ok0)) > 1e-9:
            raise ValueError(f"{name} is curved (Ok0 = {float(cosmo.Ok0):g}); bayeslag's E(z) "
                             "is flat: give a FlatLambdaCDM")
        h0 = float(cosmo.H0.to_value(KM_S_MPC))
        om = float(cosmo.Om0)
        radiation = float(cosmo.Ogamma0) + float(cosmo.Onu0)
        if radiation > 0.0:
            zs = np.linspace(0.0, Z_MAX, 401)
            ours = np.sqrt(om * (1.0 + zs) ** 3 + (1.0 - om))
            worst = float(np.max(np.abs(ours / np.asarray(cosmo.efunc(zs)) - 1.0)))
            warnings.warn(f"{name} has radiation/neutrinos (Tcmb0 = {cosmo.Tcmb0}, "
                          f"Ogamma0 + Onu0 = {radiation:.3g}); bayeslag's flat ΛCDM ignores "
                          f"them and uses H0 = {h0:g}, Om0 = {om:g}, Ode0 = 1 - Om0 = "
                          f"{1.0 - om:g}: E(z) differs from astropy's by up to {worst:.2g} "
                          f"(relative) for z <= {Z_MAX:g}", UserWarning, stacklevel=2)
        return cls.flat(h0, om)


def _real_scalar(x: Any, name: str) -> float:
    """``x`` as a Python float, or TypeError naming ``name`` (strings, bools, None refused)."""
    if isinstance(x, str | bytes | bool | np.bool_) or x is None:
        raise TypeError(f"{name} must be a real number, got {type(x).__name__} {x!r}")
    try:
        value = np.asarray(x)
        if value.ndim or not np.isrealobj(value) or value.dtype.kind not in "iuf":
            raise TypeError
        return float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {type(x).__name__} {x!r}") from None


def _check_cosmology_values(H0: Any, Om0: Any, Ode0: Any, where: str = "") -> None:
    """ValueError naming the field for a cosmology outside flat ΛCDM (any array shapes)."""
    h0, om, ode = (np.asarray(v, dtype=np.float64) for v in (H0, Om0, Ode0))
    if not np.all(np.isfinite(h0) & (h0 > 0.0)):
        raise ValueError(f"{where}H0 must be a positive, finite number of km/s/Mpc, got {H0!r}")
    if not np.all((om >= 0.0) & (om <= 1.0)):
        raise ValueError(f"{where}Om0 must lie in [0, 1], got {Om0!r}")
    if not np.all(np.isfinite(ode)):
        raise ValueError(f"{where}Ode0 must be a finite number, got {Ode0!r}")
    if np.any(np.abs(om + ode - 1.0) > 1e-9):
        raise ValueError(f"flat ΛCDM needs {where}Om0 + {where}Ode0 = 1, got {om} + {ode} = "
                         f"{om + ode} (bayeslag's E(z) has no curvature term)")


DEFAULT_COSMOLOGY = Cosmology()


def as_cosmology(cosmo: Any, name: str = "cosmo") -> Cosmology:
    """``cosmo`` as a checked :class:`Cosmology` (what every function here does with it).

    A traced Cosmology (inside ``jax.jit``/``grad``/``vmap``) is returned untouched. A
    concrete one has its Quantity fields converted (H0 to km/s/Mpc) and its values checked
    as by :meth:`Cosmology.flat`; an astropy cosmology is converted by
    :meth:`Cosmology.from_astropy` (with its warning if it has radiation).

    Raises
    ------
    ValueError
        For values outside flat ΛCDM (the message names ``cosmo.H0``, ``cosmo.Om0``, ...).
    TypeError
        For anything else (a dict, a tuple, a string, None, ...).
    """
    if cosmo is DEFAULT_COSMOLOGY:
        return cosmo
    if isinstance(cosmo, Cosmology):
        if all(type(v) is float for v in cosmo):  # the common case, checked in plain Python
            h0, om, ode = cosmo
            if (math.isfinite(h0) and h0 > 0.0 and 0.0 <= om <= 1.0 and math.isfinite(ode)
                    and abs(om + ode - 1.0) <= 1e-9):
                return cosmo
        if not _concrete(cosmo):
            return cosmo
        fields = (as_value(cosmo.H0, KM_S_MPC, f"{name}.H0", "the Hubble constant"),
                  as_value(cosmo.Om0, "", f"{name}.Om0"), as_value(cosmo.Ode0, "", f"{name}.Ode0"))
        for field, value in zip(cosmo._fields, fields, strict=True):
            if isinstance(value, str | bytes | bool | np.bool_) or value is None:
                raise TypeError(f"{name}.{field} must be a real number, got "
                                f"{type(value).__name__} {value!r}")
            try:
                np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise TypeError(f"{name}.{field} must be a real number, got "
                                f"{type(value).__name__} {value!r}") from None
        _check_cosmology_values(*fields, where=f"{name}.")
        if any(a is not b for a, b in zip(fields, cosmo, strict=True)):
            cosmo = Cosmology(*fields)
        return cosmo
    if (type(cosmo).__module__ or "").startswith("astropy.cosmology"):
        return Cosmology.from_astropy(cosmo)
    raise TypeError(f"{name} must be a bayeslag Cosmology (e.g. Cosmology.flat(H0=70, Om0=0.3)) "
                    f"or an astropy FlatLambdaCDM, got {type(cosmo).__name__}")


def as_card(card: Any, name: str = "card") -> DispersionCard:
    """A :class:`~bayeslag.cards.DispersionCard` from a card, a built-in name or a path.

    Names and paths go through :func:`bayeslag.cards.load` (a KeyError listing the built-in
    names for an unknown one); anything else is a TypeError.
    """
    if isinstance(card, DispersionCard):
        return card
    if isinstance(card, str | os.PathLike):
        return load(card)
    raise TypeError(f"{name} must be a DispersionCard, a built-in card name (e.g. 'JP') or the "
                    f"path of a card file, got {type(card).__name__}")


def _z(z: Any, name: str = "z") -> Any:
    return as_value(z, "", name, "the redshift, dimensionless")


def hubble_rate(H0: float | jax.Array) -> jax.Array:
    """H0 in s^-1 from H0 in km s^-1 Mpc^-1 (or an astropy Quantity of a rate)."""
    return jnp.asarray(as_value(H0, KM_S_MPC, "H0", "the Hubble constant")) / MPC_KM


def efunc(z: jax.Array, cosmo: Cosmology = DEFAULT_COSMOLOGY) -> jax.Array:
    """E(z) = H(z)/H0 = sqrt(Ωm (1+z)^3 + ΩΛ)."""
    return _efunc(_z(z), as_cosmology(cosmo))


def _efunc(z: jax.Array, cosmo: Cosmology) -> jax.Array:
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
    return _comoving_integral(_z(z), as_cosmology(cosmo), num_nodes)


def _comoving_integral(z: jax.Array, cosmo: Cosmology, num_nodes: int) -> jax.Array:
    nodes, weights = _nodes(z, num_nodes)
    return jnp.sum(weights / _efunc(nodes, cosmo), axis=-1)


def hi_function(z: jax.Array, cosmo: Cosmology = DEFAULT_COSMOLOGY,
                num_nodes: int = DEFAULT_NUM_NODES) -> jax.Array:
    """HI(z) = H(z) · I(z) = E(z) ∫_0^z dz'/E(z') (dimensionless, paper sec. II.C)."""
    return _hi_function(_z(z), as_cosmology(cosmo), num_nodes)


def _hi_function(z: jax.Array, cosmo: Cosmology, num_nodes: int) -> jax.Array:
    return _efunc(z, cosmo) * _comoving_integral(z, cosmo, num_nodes)


def term_integrals(z: jax.Array, exponents: tuple[tuple[int, int], ...],
                   cosmo: Cosmology = DEFAULT_COSMOLOGY,
                   num_nodes: int = DEFAULT_NUM_NODES) -> jax.Array:
    """∫_0^z (1+z')^a HI(z')^q / E(z') dz' for each static (a, q) in ``exponents``.

    Returns an array of shape ``z.shape + (len(exponents),)``. Repeated pairs are integrated
    once (the cost grows with the number of distinct pairs).
    """
    return _term_integrals(_z(z), exponents, as_cosmology(cosmo), num_nodes)


def _term_integrals(z: jax.Array, exponents: tuple[tuple[int, int], ...], cosmo: Cosmology,
                    num_nodes: int) -> jax.Array:
    z = jnp.asarray(z, dtype=jnp.float64)
    exponents = tuple(exponents)
    position: dict[tuple[int, int], int] = {}
    for e in exponents:
        position.setdefault(e, len(position))
    nodes, weights = _nodes(z, num_nodes)
    inv_e = 1.0 / _efunc(nodes, cosmo)
    one_plus = 1.0 + nodes
    hi = _hi_function(nodes, cosmo, num_nodes) if any(q for _, q in exponents) else None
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
    card : DispersionCard (static), or a built-in card name or card file path
    cosmo : Cosmology (or an astropy FlatLambdaCDM)

    Returns
    -------
    offset : array, shape z.shape
        Contribution of the constant parts of the coefficients.
    basis : array, shape z.shape + (card.num_parameters,)
        One function of z per parameter.
    """
    require_x64()
    z, card, cosmo = _z(z), as_card(card), as_cosmology(cosmo)
    if _concrete(z, cosmo):
        _check_kappa(card, z, None, cosmo, basis=True)
    return _kappa_basis(z, card, cosmo, num_nodes)


def _kappa_basis(z: jax.Array, card: DispersionCard, cosmo: Cosmology, num_nodes: int
                 ) -> tuple[jax.Array, jax.Array]:
    exponents, matrix = card.reduced()
    ints = _term_integrals(z, exponents, cosmo, num_nodes)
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
        Redshift(s); any shape (or a dimensionless astropy Quantity).
    card : DispersionCard, or a built-in card name (``"JP"``) or card file path
        The lag-redshift model (static under jit).
    params : mapping, sequence or array, optional
        Values of the card's parameters (e.g. η1, η2, η3); the card's defaults if omitted.
    cosmo : Cosmology (or an astropy FlatLambdaCDM, :meth:`Cosmology.from_astropy`)

    Returns
    -------
    array, shape z.shape

    Raises
    ------
    CardError
        For concrete (not traced) inputs where κ_* is not finite or exceeds
        :data:`KAPPA_MAX` (:func:`check_kappa`).
    ValueError
        For a concrete redshift outside [0, :data:`Z_MAX`], a Quantity z that is not
        dimensionless (``UnitConversionError``), or a concrete cosmology outside flat ΛCDM.
    KeyError
        For an unknown card name (the message lists the built-in names).

    Examples
    --------
    >>> round(float(kappa_star(0.5, "JP")), 4)  # doctest: +SKIP
    0.5433
    """
    require_x64()
    z, card, cosmo = _z(z), as_card(card), as_cosmology(cosmo)
    if _concrete(z, params, cosmo):
        _check_kappa(card, z, params, cosmo)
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
    card : DispersionCard, or a built-in card name or card file path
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
    return _check_kappa(as_card(card), _z(z), params, as_cosmology(cosmo), nonzero=nonzero,
                        basis=basis, source=source)


def _check_kappa(card: DispersionCard, z: Any, params: Any, cosmo: Cosmology, *,
                 nonzero: bool = False, basis: bool = False, source: str = "") -> np.ndarray:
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
    energy = as_value(energy, "TeV", "energy", "the photon energy")
    lam = as_value(lam, lag_unit(order), "lam", f"λ of an order-{order} card")
    kappa = as_value(kappa, "", "kappa", "κ_*, dimensionless")
    e_ref = as_value(e_ref, "TeV", "e_ref", "the reference energy")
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
    energy = as_value(energy, "TeV", "energy", "the photon energy")
    tau = as_value(tau, lag_unit(order), "tau", f"the intrinsic lag of order {order}")
    e_ref = as_value(e_ref, "TeV", "e_ref", "the reference energy")
    stretch = 1.0 + jnp.asarray(_z(z))
    return stretch * tau * ((energy * stretch) ** order - (jnp.asarray(e_ref) * stretch) ** order)


def intrinsic_mu(tau: jax.Array, z: jax.Array, order: int) -> jax.Array:
    """The propagation lag μ = λκ_* [s TeV^-I] that equals an intrinsic lag τ of the same order.

    Δt_int(E) = μ_int (I+1)/2 (E^I − E_ref^I) with μ_int = 2 (1+z)^(I+1) τ / (I+1), so a source's
    total lag is that of :func:`delay` at μ = λκ_*(z) + μ_int: the likelihood needs no new
    function, only a shifted μ.
    """
    tau = as_value(tau, lag_unit(order), "tau", f"the intrinsic lag of order {order}")
    return 2.0 * (1.0 + jnp.asarray(_z(z))) ** (order + 1) * jnp.asarray(tau) / (order + 1)


def lambda_from_scale(scale_gev: float | jax.Array, order: int, H0: float = 73.0) -> jax.Array:
    """λ = 1 / (H0 Λ^I) [s TeV^-I] for a scale Λ [GeV] (positive: the subluminal sign).

    Parameters
    ----------
    scale_gev : float or array [GeV], or an astropy Quantity of energy
        The scale Λ (e.g. ``1.22e19`` or ``1.22e16 * u.TeV``).
    order : int
        Order I of the MDR.
    H0 : float [km s^-1 Mpc^-1], or an astropy Quantity of a rate

    Raises
    ------
    astropy.units.UnitConversionError
        (a ``ValueError``) for a Quantity Λ that is not an energy or H0 that is not a rate.
    """
    scale = as_value(scale_gev, "GeV", "scale_gev", "the scale Λ")
    scale_tev = jnp.asarray(scale) * _TEV_PER_GEV
    return 1.0 / (hubble_rate(H0) * scale_tev ** order)


def scale_from_lambda(lam: float | jax.Array, order: int, H0: float = 73.0) -> jax.Array:
    """Λ = (H0 |λ|)^(-1/I) [GeV] for a lag parameter λ [s TeV^-I]; λ = 0 gives +inf.

    ``lam`` may be an astropy Quantity of unit time / energy^I (``34.6 * u.s / u.TeV``;
    ``34.6 * u.s / u.GeV`` is 1000 times that for I = 1) and ``H0`` one of a rate; a Quantity
    of another dimension (e.g. s/TeV for I = 2) is refused with an
    ``astropy.units.UnitConversionError`` (a ``ValueError``) naming the argument.

    Concrete (not traced) input is computed in numpy and returned as a numpy value (the same
    float64 formula, without a device round trip); traced input stays in JAX.
    """
    lam = as_value(lam, lag_unit(order), "lam", f"λ of an order-{order} card")
    H0 = as_value(H0, KM_S_MPC, "H0", "the Hubble constant")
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
    """λ for Λ = E_P (34.6 s/TeV for I = 1 and H0 = 73; the paper's 36 s/TeV is H0 = 70).

    ``H0`` in km s^-1 Mpc^-1 or an astropy Quantity of a rate.
    """
    return float(lambda_from_scale(PLANCK_ENERGY_GEV, order, H0))
