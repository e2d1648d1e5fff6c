"""Tests of bayeslag.physics: κ_*(z) for every card, cosmology, delays and λ ↔ Λ conversions.

References are independent of the code under test: scipy's adaptive quadrature of the formula
of PHYSICS.md (and of the paper's closed integrands, arXiv:2412.16048 sec. II.C), astropy's
comoving distance and units, closed Einstein–de Sitter integrals, and the paper's statements
about fig. Kappa. Every jitted function is compiled once per card and z-shape (module-level
``jax.jit`` objects, shared z grids) to keep the file fast.
"""

from __future__ import annotations

import functools
import math
import subprocess
import sys

import astropy.units as u
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from astropy.cosmology import FlatLambdaCDM
from hypothesis import given, settings
from scipy.integrate import quad
from scipy.optimize import brentq, minimize_scalar

import bayeslag
from bayeslag import cards, physics
from bayeslag.physics import Cosmology

from conftest import PAPER_CARDS

# ----------------------------------------------------------------------------------------------
# shared grids, jitted functions and the scipy reference

#: The four sources of the paper (0.034, 0.116, 0.4245, 0.903) plus z = 2 and z = 5.
Z_GRID = np.array([0.034, 0.116, 0.4245, 0.903, 2.0, 5.0])
OM_DEFAULT = 0.315

#: κ_* tolerance against scipy. physics.py documents 1e-12 relative against scipy (the issue's
#: target is 1e-8); observed ≲ 2e-14. The absolute part covers round-off when DSR2's O(1) terms
#: cancel near its root (z ≈ 0.95), where a relative error is meaningless.
RTOL_KAPPA = 1e-12
ATOL_KAPPA = 1e-14

kappa_jit = jax.jit(physics.kappa_star, static_argnames=("card", "num_nodes"))


@functools.partial(jax.jit, static_argnames=("card",))
def dkappa_dz(z, card, cosmo):
    """dκ_*/dz by autodiff, vectorised over a 1-d z array."""
    return jax.vmap(jax.grad(lambda zz: physics.kappa_star(zz, card, cosmo=cosmo)))(z)


def e_ref(z, om):
    """E(z) = sqrt(Ωm (1+z)^3 + ΩΛ), flat (PHYSICS.md), in plain floats."""
    return math.sqrt(om * (1.0 + z) ** 3 + (1.0 - om))


@functools.cache
def hi_ref(z, om):
    """HI(z) = E(z) ∫_0^z dz'/E by scipy quad (cached: the outer quad revisits the same nodes)."""
    if z == 0.0:
        return 0.0
    # 1e-13 relative is 1e5 below the 1e-8 target and the finest quad accepts (50 eps).
    inner, _ = quad(lambda x: 1.0 / e_ref(x, om), 0.0, z, epsabs=0.0, epsrel=1e-13, limit=200)
    return e_ref(z, om) * inner


def quad_ref(integrand, z, om=OM_DEFAULT):
    """∫_0^z integrand(z', E, HI) dz' by scipy quad, HI by a nested quad.

    epsabs = 1e-15 keeps quad from chasing a relative error where the integral crosses zero
    (DSR2 near z ≈ 0.95); it is 1e3 below the smallest |κ_*| · 1e-8 on the grids used.
    """
    if z == 0.0:
        return 0.0

    def f(x):
        return integrand(x, e_ref(x, om), hi_ref(x, om))

    val, _ = quad(f, 0.0, z, epsabs=1e-15, epsrel=1e-13, limit=200)
    return val


def card_integrand(card, params=None):
    """The integrand of PHYSICS.md from the card's numbers: Σ c_k (1+z)^(m+p) HI^q / E."""
    coeffs = [float(c) for c in card.term_coefficients(params)]
    terms = [(t.m + t.p, t.q) for t in card.terms]

    def f(z, e, hi):
        total = sum(c * (1.0 + z) ** a * hi**q for c, (a, q) in zip(coeffs, terms, strict=True))
        return total / e

    return f


def _u(z, hi):
    return hi / (1.0 + z)


def _dsr_family(eta1, eta2, eta3):
    """The paper's η-form (eq. before DSR1): (1+z)/H · [η1 + η2(1-(1-u)^2) + η3(1-(1-u)^4)]."""

    def f(z, e, hi):
        u_ = _u(z, hi)
        return (1.0 + z) / e * (eta1 + eta2 * (1.0 - (1.0 - u_) ** 2)
                                + eta3 * (1.0 - (1.0 - u_) ** 4))

    return f


#: Closed integrands written directly from the paper (arXiv:2412.16048, sec. II.C, boxed eqs.
#: JP, SpaM, RekaP, CInd, DSR1, DSR2; κ-Poincaré B_-1 = (1+z)^2; JP2 eq. JP2; SpaM2 eq. NewJP2;
#: the mixed-powers model with s = 1, v = 0 at the card defaults D_1 = -C_0 = 1; the DSR
#: family at the card defaults (0, 0, 1)), independently of the cards' term decomposition.
PAPER_INTEGRANDS = {
    "JP": lambda z, e, hi: (1.0 + z) / e,
    "SpaM": lambda z, e, hi: 1.0 / e,
    "RekaP": lambda z, e, hi: 1.0 / ((1.0 + z) * e),
    "CInd": lambda z, e, hi: (2.0 * z + z**2) / ((1.0 + z) * e),
    "DSR1": lambda z, e, hi: (1.0 + z) / e * (1.0 - (1.0 - _u(z, hi)) ** 4),
    "DSR2": lambda z, e, hi: (1.0 + z) / e * (4.0 * (1.0 - (1.0 - _u(z, hi)) ** 2)
                                              - 3.0 * (1.0 - (1.0 - _u(z, hi)) ** 4)),
    "kappa_poincare": lambda z, e, hi: (1.0 + z) ** 2 * (1.0 + z) ** -1 / e,
    "JP2": lambda z, e, hi: (1.0 + z) ** 2 / e,
    "SpaM2": lambda z, e, hi: 1.0 / e,
    "mixed": lambda z, e, hi: (1.0 * (1.0 + z) - 1.0 * (1.0 + z) ** -1) / e,
    "DSR": _dsr_family(0.0, 0.0, 1.0),
}


@functools.cache
def paper_ref(name, om=OM_DEFAULT, zs=tuple(Z_GRID)):
    """scipy reference of the paper's closed integrand on a z grid (cached across tests)."""
    return np.array([quad_ref(PAPER_INTEGRANDS[name], z, om) for z in zs])


def assert_kappa_close(actual, expected):
    np.testing.assert_allclose(np.asarray(actual), expected, rtol=RTOL_KAPPA, atol=ATOL_KAPPA)


# ----------------------------------------------------------------------------------------------
# κ_* against scipy for every card


@pytest.mark.parametrize("name", cards.available())
@pytest.mark.parametrize("om", [OM_DEFAULT, 0.3], ids=["paper-cosmology", "H0=67.4-Om0=0.3"])
def test_kappa_matches_scipy_from_card_terms(name, om):
    """κ_* of every built-in card against scipy quad of PHYSICS.md's formula.

    Reference: nested scipy.integrate.quad of Σ c_k (1+z)^(m+p) HI^q / E with
    E = sqrt(Ωm(1+z)^3 + ΩΛ), HI = E ∫_0^z dz'/E, using the card's own numbers
    (card.term_coefficients(), card.terms). Run for the paper's cosmology and for
    Cosmology.flat(67.4, 0.3) (traced through jit as a pytree).
    """
    card = cards.load(name)
    cosmo = physics.DEFAULT_COSMOLOGY if om == OM_DEFAULT else Cosmology.flat(67.4, 0.3)
    integrand = card_integrand(card)
    expected = np.array([quad_ref(integrand, z, om) for z in Z_GRID])
    assert_kappa_close(kappa_jit(jnp.asarray(Z_GRID), card, cosmo=cosmo), expected)


def test_every_builtin_card_has_a_paper_integrand():
    """Guard: a new built-in card must get a closed integrand in PAPER_INTEGRANDS below."""
    assert set(cards.available()) <= set(PAPER_INTEGRANDS)


@pytest.mark.parametrize("name", sorted(PAPER_INTEGRANDS))
def test_kappa_matches_paper_closed_integrand(name):
    """κ_* against scipy quad of the paper's closed integrand, which tests the card decomposition.

    Reference: arXiv:2412.16048 sec. II.C boxed equations (JP: (1+z)/E; SpaM: 1/E;
    RekaP: 1/((1+z)E); CInd: (2z+z²)/((1+z)E); DSR1/DSR2 through (1-(1-HI/(1+z))^k)), the
    κ-Poincaré, quadratic, mixed and DSR-family integrands, integrated by nested scipy quad.
    """
    card = cards.load(name)
    assert_kappa_close(kappa_jit(jnp.asarray(Z_GRID), card, cosmo=physics.DEFAULT_COSMOLOGY),
                       paper_ref(name))


def test_kappa_spam_matches_astropy_comoving_distance():
    """SpaM: κ_* = H0 · D_C / c = D_C / D_H.

    Reference: astropy.cosmology.FlatLambdaCDM(H0=73, Om0=0.315, Tcmb0=0) (no radiation, as
    our E(z)); astropy evaluates D_C independently (elliptic integrals / its own quadrature).
    """
    astro = FlatLambdaCDM(H0=73.0, Om0=0.315, Tcmb0=0.0)
    expected = (astro.comoving_distance(Z_GRID) / astro.hubble_distance).to_value(u.one)
    card = cards.load("SpaM")
    # astropy agrees with scipy to ~4e-14 here; 1e-12 is the module's documented accuracy.
    np.testing.assert_allclose(
        np.asarray(kappa_jit(jnp.asarray(Z_GRID), card, cosmo=physics.DEFAULT_COSMOLOGY)),
        expected, rtol=1e-12)


def test_kappa_does_not_depend_on_h0():
    """κ_* = H0 κ is dimensionless: only Ωm, ΩΛ enter E(z) (PHYSICS.md), so H0 drops out."""
    card = cards.load("DSR1")
    a = kappa_jit(jnp.asarray(Z_GRID), card, cosmo=Cosmology.flat(67.4, 0.3))
    b = kappa_jit(jnp.asarray(Z_GRID), card, cosmo=Cosmology.flat(73.0, 0.3))
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


# ----------------------------------------------------------------------------------------------
# Einstein–de Sitter closed forms

EDS = Cosmology.flat(73.0, 1.0)
_S = np.sqrt(1.0 + Z_GRID)  # s = sqrt(1+z); in EdS E = s^3, HI = 2(s^3 - s^2), u = 2(s - 1)
EDS_CLOSED = {
    # ∫ (1+z)^a (1+z)^-1.5 dz in closed form
    "SpaM": 2.0 * (1.0 - 1.0 / _S),
    "JP": 2.0 * (_S - 1.0),
    "RekaP": (2.0 / 3.0) * (1.0 - _S**-3),
    "CInd": 2.0 * (_S - 1.0) - (2.0 / 3.0) * (1.0 - _S**-3),
    "JP2": (2.0 / 3.0) * (_S**3 - 1.0),
    # DSR: with s = sqrt(1+z), dz = 2s ds, (1+z)/E dz = 2 ds and 1 - u = 3 - 2s, so
    # κ = 2 ∫_1^s [η-bracket] ds with ∫_1^s (3-2s')^n ds' = (1 - (3-2s)^(n+1)) / (2(n+1)).
    "DSR1": 2.0 * (_S - 1.0) - (1.0 - (3.0 - 2.0 * _S) ** 5) / 5.0,
    "DSR2": 2.0 * (_S - 1.0) - (4.0 / 3.0) * (1.0 - (3.0 - 2.0 * _S) ** 3)
            + (3.0 / 5.0) * (1.0 - (3.0 - 2.0 * _S) ** 5),
}


@pytest.mark.parametrize("name", sorted(EDS_CLOSED))
def test_kappa_einstein_de_sitter_closed_form(name):
    """κ_* in Einstein–de Sitter (Ωm = 1, ΩΛ = 0, E = (1+z)^1.5) against closed forms.

    Reference: analytic integrals (derived in the comments of EDS_CLOSED): SpaM 2(1-(1+z)^-½),
    JP 2((1+z)^½-1), RekaP (2/3)(1-(1+z)^-3/2), CInd = JP − RekaP, JP2 (2/3)((1+z)^3/2-1),
    DSR1 and DSR2 from HI = 2((1+z)^1.5 − (1+z)) and the paper's (1-(1-HI/(1+z))^k) form.
    """
    card = cards.load(name)
    # closed forms are exact; 1e-12 is the module's documented quadrature accuracy
    # (observed ~4e-15); the absolute part covers DSR2's zero crossing.
    np.testing.assert_allclose(np.asarray(kappa_jit(jnp.asarray(Z_GRID), card, cosmo=EDS)),
                               EDS_CLOSED[name], rtol=1e-12, atol=1e-14)


def test_hi_function_einstein_de_sitter():
    """HI(z) = E ∫dz/E = (1+z)^1.5 · 2(1-(1+z)^-0.5) = 2((1+z)^1.5 − (1+z)) in EdS (analytic)."""
    x = 1.0 + Z_GRID
    # exact closed form; 1e-13 is round-off-level for a 64-node Gauss–Legendre sum (seen 2e-15)
    np.testing.assert_allclose(np.asarray(physics.hi_function(jnp.asarray(Z_GRID), EDS)),
                               2.0 * (x**1.5 - x), rtol=1e-13)


def test_hi_function_matches_scipy_default_cosmology():
    """HI(z) for the paper's cosmology against nested scipy quad (hi_ref)."""
    expected = np.array([hi_ref(float(z), OM_DEFAULT) for z in Z_GRID])
    # scipy at 1e-13 relative; the module documents 1e-12
    np.testing.assert_allclose(np.asarray(physics.hi_function(jnp.asarray(Z_GRID))), expected,
                               rtol=1e-12)


# ----------------------------------------------------------------------------------------------
# identities between cards and limits


@pytest.mark.parametrize("name", cards.available())
def test_kappa_is_zero_at_zero_redshift(name):
    """κ_*(0) = 0 for every card (an integral over an empty interval)."""
    # the grid's shape, so the compiled code of the scipy comparisons is reused
    zeros = jnp.zeros_like(jnp.asarray(Z_GRID))
    out = kappa_jit(zeros, cards.load(name), cosmo=physics.DEFAULT_COSMOLOGY)
    np.testing.assert_array_equal(np.asarray(out), 0.0)


def test_jp_equals_kappa_poincare_at_first_order():
    """JP (B_1 = 1) and κ-Poincaré (B_-1 = (1+z)^2) give the same delay at I = 1 (paper II.C)."""
    jp = np.asarray(kappa_jit(jnp.asarray(Z_GRID), cards.load("JP"),
                              cosmo=physics.DEFAULT_COSMOLOGY))
    kp = np.asarray(kappa_jit(jnp.asarray(Z_GRID), cards.load("kappa_poincare"),
                              cosmo=physics.DEFAULT_COSMOLOGY))
    # same integrand (1+z)/E term by term: only round-off may differ
    np.testing.assert_allclose(kp, jp, rtol=1e-14)


def test_cind_is_z_squared_at_small_z():
    """CInd: κ_* ≈ z² for small z.

    Reference: Taylor expansion of the paper's integrand (2z+z²)/((1+z)E) with
    1/E = 1 − (3/2)Ωm z + ((27/8)Ωm² − (3/2)Ωm) z² + …, which integrates to
    κ/z² = 1 − (1+3Ωm) z/3 + (1 − 1.5Ωm + 6.75Ωm²) z²/4 + O(z³).
    """
    z = 1e-3
    ratio = float(physics.kappa_star(z, cards.load("CInd"))) / z**2
    om = OM_DEFAULT
    # κ/z² → 1: the first correction (1+3Ωm)z/3 = 6.5e-4 at z = 1e-3 stays below 1e-3
    assert abs(ratio - 1.0) < 1e-3
    series = 1.0 - (1.0 + 3.0 * om) * z / 3.0 + (1.0 - 1.5 * om + 6.75 * om**2) * z**2 / 4.0
    # the neglected O(z³) term is ~1e-9 (coefficients of order one); κ has ~1e-13 round-off
    # relative (the two terms of size z cancel to z²)
    assert abs(ratio - series) < 1e-8


@pytest.mark.parametrize(("name", "limit"), [("DSR1", 2.0), ("DSR2", -2.0)])
def test_dsr_small_z_limit(name, limit):
    """DSR family: κ_* ≈ (η2 + 2η3) z² at small z; DSR1 (0,0,1) → 2z², DSR2 (0,4,-3) → −2z².

    Reference: the paper's η-form with u = HI/(1+z) = z + O(z²) and (1+z)/E = 1 + O(z): the
    integrand is (2η2 + 4η3) z + O(z²).
    """
    z = 1e-3
    ratio = float(physics.kappa_star(z, cards.load(name))) / z**2
    # the relative O(z) correction has a coefficient of a few (seen 2.5 z): 1e-2 at z = 1e-3
    assert ratio == pytest.approx(limit, rel=1e-2)


def test_mixed_at_defaults_equals_cind():
    """The mixed-powers card at its defaults (D_s = 1, C_v = −1, s = 1, v = 0) is CInd (paper)."""
    z = jnp.asarray(Z_GRID)
    mixed = kappa_jit(z, cards.load("mixed"), cosmo=physics.DEFAULT_COSMOLOGY)
    cind = kappa_jit(z, cards.load("CInd"), cosmo=physics.DEFAULT_COSMOLOGY)
    # same integrand assembled differently (offset + basis @ θ): round-off only
    np.testing.assert_allclose(np.asarray(mixed), np.asarray(cind), rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize(("eta", "other"),
                         [((0.0, 0.0, 1.0), "DSR1"), ((0.0, 4.0, -3.0), "DSR2"),
                          ((1.0, 0.0, 0.0), "JP")])
@pytest.mark.parametrize("form", ["tuple", "dict", "array"])
def test_dsr_family_special_cases(eta, other, form):
    """The DSR card with η = (0,0,1) is DSR1, (0,4,−3) is DSR2, (1,0,0) is JP (paper II.C)."""
    card = cards.load("DSR")
    params = {"tuple": eta, "dict": dict(zip(card.parameters, eta, strict=True)),
              "array": jnp.asarray(eta)}[form]
    z = jnp.asarray(Z_GRID)
    got = kappa_jit(z, card, params, cosmo=physics.DEFAULT_COSMOLOGY)
    want = kappa_jit(z, cards.load(other), cosmo=physics.DEFAULT_COSMOLOGY)
    # identical integrands assembled from different cards: round-off of O(10) terms only
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-12, atol=1e-14)


# ----------------------------------------------------------------------------------------------
# the paper's statements about fig. Kappa (paper.tex, paragraph after eq. DtKappa)


#: One fine grid on (0, 2] (fig. Kappa's range) for all statements: one compile per card.
Z_FINE = np.linspace(0.005, 2.0, 400)


@functools.cache
def _kappa_fine(name):
    return np.asarray(kappa_jit(jnp.asarray(Z_FINE), cards.load(name),
                                cosmo=physics.DEFAULT_COSMOLOGY))


def test_dsr2_negative_below_095():
    """Paper: DSR2 'is the only one that gives negative values for z < 0.95'.

    The root of κ_DSR2 (scipy brentq on kappa_star) lies in [0.9, 1.0]; κ < 0 below it on a
    grid, and the other five paper models are positive on (0, 2].
    """
    card = cards.load("DSR2")
    root = brentq(lambda z: float(kappa_jit(z, card, cosmo=physics.DEFAULT_COSMOLOGY)), 0.5, 1.5,
                  xtol=1e-10)
    assert 0.9 <= root <= 1.0
    k = _kappa_fine("DSR2")
    assert np.all(k[Z_FINE < root - 1e-6] < 0)
    assert np.all(k[Z_FINE > root + 1e-6] > 0)
    for name in PAPER_CARDS[:-1]:
        assert np.all(_kappa_fine(name) > 0), name


def test_dsr2_decreasing_up_to_055():
    """Paper: DSR2 has 'a decreasing trend up to z ≈ 0.55': its minimum lies in [0.5, 0.6]."""
    card = cards.load("DSR2")
    res = minimize_scalar(lambda z: float(kappa_jit(z, card, cosmo=physics.DEFAULT_COSMOLOGY)),
                          bounds=(0.1, 0.9),
                          method="bounded", options={"xatol": 1e-6})
    assert 0.5 <= res.x <= 0.6
    assert np.all(np.diff(_kappa_fine("DSR2")[Z_FINE <= 0.5]) < 0)


def test_low_redshift_ordering():
    """Paper: at z < 0.2, JP, SpaM and RekaP 'give very similar lag-redshift relations, while
    the other models are significantly lower'.

    Made quantitative (checked numerically first): on (0, 0.2], the spread of {JP, SpaM,
    RekaP} is below 20 % of their maximum (seen ≤ 17 %), while max(|CInd|, |DSR1|, |DSR2|) is
    below 40 % of min(JP, SpaM, RekaP) (seen ≤ 37 % at z = 0.2, ≤ 20 % at z = 0.1).
    """
    sel = Z_FINE <= 0.2
    top = np.stack([_kappa_fine(n)[sel] for n in ("JP", "SpaM", "RekaP")])
    low = np.stack([np.abs(_kappa_fine(n)[sel]) for n in ("CInd", "DSR1", "DSR2")])
    assert np.all((top.max(0) - top.min(0)) < 0.2 * top.max(0))
    assert np.all(low.max(0) < 0.4 * top.min(0))
    i = int(np.argmin(np.abs(Z_FINE[sel] - 0.1)))
    assert top[:, i].min() > 2.0 * low[:, i].max()


def test_jp_is_largest_up_to_z2():
    """Paper sec. V: 'the time lag for JP is larger than the lags for the other models (fig.
    Kappa)': κ_JP > κ of each of the other five paper models on (0, 2]."""
    jp = _kappa_fine("JP")
    for name in PAPER_CARDS[1:]:
        assert np.all(jp > _kappa_fine(name)), name


# ----------------------------------------------------------------------------------------------
# gradients


@pytest.mark.parametrize("name", ["JP", "CInd", "DSR1", "DSR2"])
def test_grad_z_matches_finite_differences_and_integrand(name):
    """dκ_*/dz by jax.grad against central finite differences and against the integrand.

    References: central differences of kappa_star, and (fundamental theorem of calculus) the
    paper's closed integrand at z with HI from scipy quad.
    """
    card = cards.load(name)
    z = jnp.asarray(Z_GRID)
    cosmo = physics.DEFAULT_COSMOLOGY
    grad = np.asarray(dkappa_dz(z, card, cosmo))
    h = 1e-5
    fd = (np.asarray(kappa_jit(z + h, card, cosmo=cosmo))
          - np.asarray(kappa_jit(z - h, card, cosmo=cosmo))) / (2 * h)
    # truncation h²κ'''/6 ≲ 1e-9 and round-off eps·κ/h ≲ 1e-10 for κ ≲ 15
    np.testing.assert_allclose(grad, fd, rtol=1e-7, atol=1e-9)
    integrand = PAPER_INTEGRANDS[name]
    exact = np.array([integrand(zz, e_ref(zz, OM_DEFAULT), hi_ref(float(zz), OM_DEFAULT))
                      for zz in Z_GRID])
    # the integrand is exact; only quadrature error of HI and round-off remain
    np.testing.assert_allclose(grad, exact, rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize(("name", "theta"), [("DSR", (0.3, 4.0, -3.0)), ("mixed", (1.0, -1.0))])
def test_grad_parameters_matches_finite_differences(name, theta):
    """∂κ_*/∂θ (params as a jnp array) against central finite differences in each θ_j.

    κ_* is linear in θ, so central differences are exact up to round-off eps·κ/h.
    """
    card = cards.load(name)
    z = jnp.asarray(Z_GRID)
    theta = jnp.asarray(theta)
    jac = np.asarray(jax.jit(jax.jacobian(lambda th: physics.kappa_star(z, card, th)))(theta))
    h = 1e-3
    cosmo = physics.DEFAULT_COSMOLOGY
    for j in range(theta.shape[0]):
        step = jnp.zeros_like(theta).at[j].set(h)
        fd = (np.asarray(kappa_jit(z, card, theta + step, cosmo=cosmo))
              - np.asarray(kappa_jit(z, card, theta - step, cosmo=cosmo))) / (2 * h)
        # round-off of κ ~ 1e-15 · O(10) divided by 2h
        np.testing.assert_allclose(jac[:, j], fd, rtol=1e-9, atol=1e-10)


def test_grad_om0_matches_analytic_derivative_spam():
    """∂κ_SpaM/∂Ωm at fixed flatness (ΩΛ = 1 − Ωm) through a traced Cosmology.

    Reference: differentiating under the integral, ∂/∂Ωm ∫dz/E = −∫((1+z)^3 − 1)/(2E^3) dz,
    integrated by scipy quad.
    """
    card = cards.load("SpaM")
    z = jnp.asarray(Z_GRID)

    def k(om):
        return physics.kappa_star(z, card, cosmo=Cosmology(73.0, om, 1.0 - om))

    grad = np.asarray(jax.jit(jax.jacobian(k))(OM_DEFAULT))
    expected = np.array([
        quad(lambda x: -((1 + x) ** 3 - 1) / (2 * e_ref(x, OM_DEFAULT) ** 3), 0, zz,
             epsabs=0.0, epsrel=1e-13)[0] for zz in Z_GRID])
    # scipy at 1e-13; 1e-11 allows the Gauss–Legendre error of a steeper integrand
    np.testing.assert_allclose(grad, expected, rtol=1e-11)


def test_grad_om0_matches_finite_differences_dsr1():
    """∂κ_DSR1/∂Ωm (HI depends on Ωm too) against central differences of the scipy reference.

    Reference: (κ_scipy(Ωm + h) − κ_scipy(Ωm − h)) / 2h with the nested-quad reference.
    """
    card = cards.load("DSR1")
    zs = (0.4245, 2.0)

    def k(om):
        return physics.kappa_star(jnp.asarray(zs), card, cosmo=Cosmology(73.0, om, 1.0 - om))

    grad = np.asarray(jax.jit(jax.jacobian(k))(OM_DEFAULT))
    h = 1e-4
    integrand = PAPER_INTEGRANDS["DSR1"]
    fd = np.array([(quad_ref(integrand, z, OM_DEFAULT + h) - quad_ref(integrand, z, OM_DEFAULT - h))
                   / (2 * h) for z in zs])
    # truncation h²·κ'''(Ωm)/6 ~ 1e-9 and quad noise 1e-13·κ/h ~ 1e-9
    np.testing.assert_allclose(grad, fd, rtol=1e-6)


# ----------------------------------------------------------------------------------------------
# linearity in the coefficients (Hypothesis)

_Z_SMALL = jnp.asarray([0.034, 0.4245, 0.903, 2.0])
_finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)


@functools.cache
def _dsr_eta2_reference():
    """scipy reference of the η2 part of the DSR family: (1+z)/E · (1 − (1−u)²)."""
    return np.array([quad_ref(_dsr_family(0.0, 1.0, 0.0), float(z)) for z in _Z_SMALL])


@functools.cache
def _basis(name):
    """offset, basis (kappa_basis) and the raw term integrals of a card on _Z_SMALL."""
    card = cards.load(name)
    offset, basis = physics.kappa_basis(_Z_SMALL, card)
    ints = physics.term_integrals(_Z_SMALL, card.exponents)
    return np.asarray(offset), np.asarray(basis), np.asarray(ints)


@settings(max_examples=25, deadline=None)
@given(theta=st.tuples(_finite, _finite, _finite))
def test_kappa_basis_is_linear_dsr(theta):
    """κ_*(z; η) of the DSR card = offset + basis @ η = Σ term_integrals · term coefficients,
    and = η1 κ_JP + η2 κ_η2 + η3 κ_DSR1 (paper's η-form; κ_η2 by scipy, JP and DSR1 by their
    own cards)."""
    card = cards.load("DSR")
    got = np.asarray(kappa_jit(_Z_SMALL, card, jnp.asarray(theta),
                               cosmo=physics.DEFAULT_COSMOLOGY))
    offset, basis, ints = _basis("DSR")
    scale = 1.0 + max(abs(t) for t in theta)
    # same integrals, different summation order: round-off of O(10·|η|) terms
    np.testing.assert_allclose(offset + basis @ np.asarray(theta), got, rtol=1e-12,
                               atol=1e-13 * scale)
    np.testing.assert_allclose(ints @ card.term_coefficients(theta), got, rtol=1e-12,
                               atol=1e-13 * scale)
    eta1, eta2, eta3 = theta
    want = (eta1 * np.asarray(paper_ref("JP", zs=tuple(float(z) for z in _Z_SMALL)))
            + eta2 * _dsr_eta2_reference()
            + eta3 * np.asarray(paper_ref("DSR1", zs=tuple(float(z) for z in _Z_SMALL))))
    # scipy reference at 1e-13 relative per part, module accuracy 1e-12
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-12 * scale)


@settings(max_examples=30, deadline=None)
@given(d_s=_finite, c_v=_finite)
def test_kappa_basis_is_linear_mixed(d_s, c_v):
    """Mixed card: κ_*(D_s, C_v) = D_s κ_JP + C_v κ_RekaP (s = 1, v = 0; paper sec. II.B)."""
    card = cards.load("mixed")
    got = np.asarray(kappa_jit(_Z_SMALL, card, jnp.asarray([d_s, c_v]),
                               cosmo=physics.DEFAULT_COSMOLOGY))
    offset, basis, _ = _basis("mixed")
    np.testing.assert_array_equal(offset, 0.0)  # no constant parts in the mixed card
    zs = tuple(float(z) for z in _Z_SMALL)
    want = d_s * paper_ref("JP", zs=zs) + c_v * paper_ref("RekaP", zs=zs)
    scale = 1.0 + abs(d_s) + abs(c_v)
    # scipy at 1e-13 relative; module accuracy 1e-12
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-13 * scale)
    np.testing.assert_allclose(basis @ np.asarray([d_s, c_v]), got, rtol=1e-12,
                               atol=1e-14 * scale)


def test_kappa_basis_shapes():
    """kappa_basis returns offset of shape z.shape and basis of shape z.shape + (num_params,)."""
    z = jax.ShapeDtypeStruct((2, 3), jnp.float64)
    for name, num in (("DSR", 3), ("mixed", 2), ("JP", 0)):
        offset, basis = jax.eval_shape(lambda zz, n=name: physics.kappa_basis(zz, cards.load(n)), z)
        assert offset.shape == (2, 3)
        assert basis.shape == (2, 3, num)
        assert offset.dtype == basis.dtype == jnp.float64


# ----------------------------------------------------------------------------------------------
# shapes, jit, float64


@pytest.mark.parametrize("name", ["JP", "DSR2"])
def test_kappa_vectorised_over_any_shape(name):
    """kappa_star accepts z of any shape, e.g. (2, 3) or (), and equals the flat evaluation."""
    card = cards.load(name)
    cosmo = physics.DEFAULT_COSMOLOGY
    flat = np.asarray(kappa_jit(jnp.asarray(Z_GRID), card, cosmo=cosmo))
    out = kappa_jit(jnp.asarray(Z_GRID).reshape(2, 3), card, cosmo=cosmo)
    assert out.shape == (2, 3)
    # elementwise the same arithmetic: round-off only
    np.testing.assert_allclose(np.asarray(out).reshape(-1), flat, rtol=1e-14)
    scalar = kappa_jit(jnp.asarray(Z_GRID[3]), card, cosmo=cosmo)
    assert scalar.shape == ()
    np.testing.assert_allclose(float(scalar), flat[3], rtol=1e-14)


def test_kappa_jit_static_card_matches_eager():
    """jax.jit(kappa_star, static_argnames=("card",)) gives the eager result."""
    card = cards.load("CInd")  # no HI: the eager (op-by-op) run stays cheap
    jitted = jax.jit(physics.kappa_star, static_argnames=("card",))
    z = jnp.asarray(Z_GRID)
    np.testing.assert_allclose(np.asarray(jitted(z, card)),
                               np.asarray(physics.kappa_star(z, card)), rtol=1e-14, atol=1e-16)


def test_kappa_jit_cosmology_is_traced_not_retraced():
    """A Cosmology passed to a jitted kappa_star is traced: a new Ωm reuses the compiled code."""
    card = cards.load("SpaM")
    traces = []

    @jax.jit
    def f(z, cosmo):
        traces.append(1)
        return physics.kappa_star(z, card, cosmo=cosmo)

    z = jnp.asarray(Z_GRID)
    a = f(z, Cosmology.flat(73.0, 0.315))
    b = f(z, Cosmology.flat(67.4, 0.3))
    assert len(traces) == 1
    assert not np.allclose(np.asarray(a), np.asarray(b))


def test_float64_mode_and_dtype():
    """Importing bayeslag enables jax_enable_x64; κ_* is float64 even for float32 input."""
    assert jax.config.read("jax_enable_x64")
    card = cards.load("JP")
    assert physics.kappa_star(0.5, card).dtype == jnp.float64
    assert physics.kappa_star(np.float32(0.5), card).dtype == jnp.float64
    assert physics.kappa_star(np.asarray([0.5], dtype=np.float32), card).dtype == jnp.float64


def test_require_x64_raises_when_disabled():
    """bayeslag.require_x64 (and kappa_star) raise Float64Error when jax_enable_x64 is off."""
    card = cards.load("JP")
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(bayeslag.Float64Error, match="jax_enable_x64"):
            bayeslag.require_x64()
        with pytest.raises(bayeslag.Float64Error):
            physics.kappa_star(0.5, card)
    finally:
        jax.config.update("jax_enable_x64", True)
    bayeslag.require_x64()
    assert issubclass(bayeslag.Float64Error, RuntimeError)


def test_physics_import_does_not_pull_numpyro_or_matplotlib():
    """Layering (DESIGN.md): importing bayeslag.physics in a fresh interpreter imports neither
    numpyro nor matplotlib."""
    code = ("import sys, bayeslag.physics; "
            "print(sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('numpyro', 'matplotlib')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "[]"


# ----------------------------------------------------------------------------------------------
# cosmology


def test_cosmology_defaults_are_the_papers():
    """Defaults H0 = 73, Ωm = 0.315, ΩΛ = 0.685 (PHYSICS.md; paper sec. II.D, PDG 2024)."""
    assert tuple(physics.DEFAULT_COSMOLOGY) == (73.0, 0.315, 0.685)
    assert tuple(Cosmology.flat()) == (73.0, 0.315, 0.685)
    assert Cosmology.flat(67.4, 0.3).Ode0 == pytest.approx(0.7, abs=1e-15)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"H0": 73.0, "Om0": 0.3, "Ode0": 0.6}, "Om0 \\+ Ode0"),
    ({"H0": -73.0, "Om0": 0.3}, "H0"),
    ({"H0": 0.0, "Om0": 0.3}, "H0"),
    ({"H0": math.inf, "Om0": 0.3}, "H0"),
    ({"H0": math.nan, "Om0": 0.3}, "H0"),
    ({"H0": 73.0, "Om0": math.nan}, "Om0"),
    ({"H0": 73.0, "Om0": 0.3, "Ode0": math.nan}, "Ode0"),
    ({"H0": 73.0, "Om0": -0.1}, "Om0"),
    ({"H0": 73.0, "Om0": 1.5}, "Om0"),
], ids=["not-flat", "negative-H0", "zero-H0", "inf-H0", "nan-H0", "nan-Om0", "nan-Ode0",
        "negative-Om0", "Om0-above-1"])
def test_cosmology_flat_rejects_bad_values(kwargs, match):
    """Cosmology.flat refuses non-flat, non-positive or non-finite input (ValueError)."""
    with pytest.raises(ValueError, match=match):
        Cosmology.flat(**kwargs)


def test_cosmology_is_a_pytree():
    """Cosmology is a JAX pytree with three leaves (H0, Ωm, ΩΛ)."""
    leaves = jax.tree_util.tree_leaves(Cosmology.flat(67.4, 0.3))
    assert len(leaves) == 3
    doubled = jax.tree_util.tree_map(lambda x: 2 * x, Cosmology.flat(67.4, 0.3))
    assert isinstance(doubled, Cosmology)
    assert doubled.H0 == pytest.approx(134.8)


def test_efunc_matches_astropy():
    """E(z) against astropy FlatLambdaCDM(H0=73, Om0=0.315, Tcmb0=0).efunc."""
    astro = FlatLambdaCDM(H0=73.0, Om0=0.315, Tcmb0=0.0)
    # the same closed expression: round-off only
    np.testing.assert_allclose(np.asarray(physics.efunc(jnp.asarray(Z_GRID))),
                               astro.efunc(Z_GRID), rtol=1e-14)


# ----------------------------------------------------------------------------------------------
# delays


_energy = st.floats(min_value=1e-3, max_value=1e2)
# magnitudes bounded away from zero (or exactly zero): XLA on CPU flushes subnormal results,
# Python does not, and that difference is not what these tests are about
_lam = st.just(0.0) | st.floats(1e-3, 1e3) | st.floats(-1e3, -1e-3)
_kap = st.just(0.0) | st.floats(1e-4, 20.0) | st.floats(-5.0, -1e-4)


@settings(max_examples=50, deadline=None)
@given(energy=_energy, lam=_lam, kappa=_kap, order=st.sampled_from([1, 2]))
def test_delay_zero_when_lambda_or_kappa_zero(energy, lam, kappa, order):
    """Δt = λ κ (I+1)/2 (E^I − E_ref^I) is zero for λ = 0, κ = 0 (zero coefficients), E = E_ref."""
    assert float(physics.delay(energy, 0.0, kappa, order)) == 0.0
    assert float(physics.delay(energy, lam, 0.0, order)) == 0.0
    # as arrays (as event energies are): with a Python float, Python's pow and XLA's x*x may
    # round E² differently by one ulp, leaving a ~1e-12 s residual
    e = jnp.asarray(energy)
    assert float(physics.delay(e, lam, kappa, order, e_ref=e)) == 0.0


@settings(max_examples=50, deadline=None)
@given(energy=_energy, e_ref=_energy, lam=_lam, kappa=_kap)
def test_delay_formula_orders_and_reference_energy(energy, e_ref, lam, kappa):
    """PHYSICS.md: Δt(E) = λ κ_* (I+1)/2 (E^I − E_ref^I): factor 1 at I = 1, 3/2 at I = 2, and
    the reference energy subtracts its own delay."""
    d1 = float(physics.delay(energy, lam, kappa, 1))
    # the same three products in another order: a few ulp (abs=0: no hidden absolute slack)
    assert d1 == pytest.approx(lam * kappa * energy, rel=1e-14, abs=0.0)
    d2 = float(physics.delay(energy, lam, kappa, 2))
    assert d2 == pytest.approx(1.5 * lam * kappa * energy**2, rel=1e-14, abs=0.0)
    scale = abs(lam * kappa) * (energy + e_ref + 1.5 * (energy**2 + e_ref**2))
    for order in (1, 2):
        with_ref = float(physics.delay(energy, lam, kappa, order, e_ref=e_ref))
        diff = float(physics.delay(energy, lam, kappa, order)) - float(
            physics.delay(e_ref, lam, kappa, order))
        # two rounded products subtracted: error relative to their size, not to the difference
        assert with_ref == pytest.approx(diff, rel=1e-12, abs=1e-14 * scale)


def test_delay_vectorised_over_energies():
    """delay broadcasts over an energy array and a z-array of κ values."""
    energy = jnp.asarray([0.1, 1.0, 10.0])
    kappa = jnp.asarray([[0.1], [1.0]])
    out = physics.delay(energy, 2.0, kappa, 1)
    assert out.shape == (2, 3)
    np.testing.assert_allclose(np.asarray(out), 2.0 * np.asarray(kappa) * np.asarray(energy),
                               rtol=1e-15)


# ----------------------------------------------------------------------------------------------
# λ ↔ Λ conversions and constants


def test_mpc_km_matches_astropy():
    """MPC_KM against astropy.units: u.Mpc.to(u.km) (IAU 2012/2015 definitions)."""
    # both follow from the exact au and pc definitions: one ulp
    assert physics.MPC_KM == pytest.approx(u.Mpc.to(u.km), rel=1e-15)


def test_lambda_planck_values():
    """λ for Λ = E_P = 1.22089e19 GeV: 34.6 s/TeV at H0 = 73 (PHYSICS.md), ≈ 36 s/TeV at
    H0 = 70 (the paper's injected lag), and exactly 1/(H0 E_P) by astropy.units."""
    assert physics.PLANCK_ENERGY_GEV == 1.22089e19
    lam73 = bayeslag.lambda_planck(1, H0=73.0)
    lam70 = bayeslag.lambda_planck(1, H0=70.0)
    assert isinstance(lam73, float)
    assert abs(lam73 - 34.6) < 0.05  # PHYSICS.md quotes three significant figures
    assert abs(lam70 - 36.0) < 0.5  # the paper quotes two significant figures
    for order, unit in ((1, u.s / u.TeV), (2, u.s / u.TeV**2)):
        for h0 in (70.0, 73.0):
            expected = (1.0 / ((h0 * u.km / u.s / u.Mpc)
                               * (physics.PLANCK_ENERGY_GEV * u.GeV) ** order)).to_value(unit)
            # the same arithmetic in a different order: a few ulp
            assert bayeslag.lambda_planck(order, H0=h0) == pytest.approx(expected, rel=1e-13)


@settings(max_examples=25, deadline=None)
@given(log_scale=st.floats(min_value=10.0, max_value=22.0), order=st.sampled_from([1, 2]),
       h0=st.floats(min_value=50.0, max_value=90.0))
def test_lambda_scale_round_trip(log_scale, order, h0):
    """scale_from_lambda(lambda_from_scale(Λ)) = Λ for I = 1, 2 and λ < 0 gives the same Λ."""
    scale = 10.0**log_scale
    lam = physics.lambda_from_scale(scale, order, H0=h0)
    assert float(lam) > 0
    # a power and its inverse root: a few ulp
    assert float(physics.scale_from_lambda(lam, order, H0=h0)) == pytest.approx(scale, rel=1e-13)
    assert float(physics.scale_from_lambda(-lam, order, H0=h0)) == pytest.approx(scale, rel=1e-13)
    assert float(physics.lambda_from_scale(physics.scale_from_lambda(lam, order, H0=h0), order,
                                           H0=h0)) == pytest.approx(float(lam), rel=1e-13)


def test_scale_from_zero_lambda_is_infinite():
    """λ = 0 (no lag) corresponds to Λ = +∞ (documented in scale_from_lambda)."""
    assert float(physics.scale_from_lambda(0.0, 1)) == math.inf
    assert float(physics.scale_from_lambda(0.0, 2)) == math.inf
