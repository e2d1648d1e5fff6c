"""astropy Quantities, card names and astropy cosmologies at the edge of bayeslag.physics.

Issue 16 ("Python API"): every public function of the physics layer that takes a physical
value accepts an astropy Quantity and converts it to the documented unit (PHYSICS.md:
energies in TeV, Λ in GeV, λ in s TeV^-I, H0 in km/s/Mpc, redshift dimensionless), refuses a
Quantity of another dimension naming the argument, and leaves plain numbers (and JAX traced
values) untouched. References: unit factors written out by hand (1 TeV = 1e3 GeV, so a λ in
s GeV^-I is 1e3^I times the same number in s TeV^-I), astropy's constants (the Planck energy
sqrt(ħc⁵/G)) and astropy's analytic distances of a flat ΛCDM without radiation (comoving
distance, lookback time), which are independent of bayeslag's quadrature.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import astropy.constants as const
import astropy.cosmology.units as cu
import astropy.units as u
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from astropy.cosmology import FlatLambdaCDM, FlatwCDM, LambdaCDM, Planck18

from bayeslag import cards, physics
from bayeslag._internal.quantities import as_value, has_quantity, lag_unit
from bayeslag.physics import Cosmology

H0 = 73.0
LAM = 34.6  # s TeV^-1, Λ = E_P for JP at H0 = 73 (PHYSICS.md)

# ----------------------------------------------------------------------------------------------
# the helper


def test_plain_values_pass_through_unchanged():
    """Floats, numpy and JAX arrays are returned as the same object (documented units)."""
    for x in (1.5, 3, np.array([1.0, 2.0]), jnp.array([1.0, 2.0]), [1.0, 2.0], (0.1, 0.2)):
        assert as_value(x, "TeV", "energy") is x
        assert not has_quantity(x)


def test_quantity_converted_to_the_documented_unit_as_float64():
    """1 TeV = 1e3 GeV; a float32 Quantity comes back in float64; lists of Quantities too."""
    assert as_value(1.22e16 * u.TeV, "GeV", "scale_gev") == pytest.approx(1.22e19, rel=1e-15)
    out = as_value(np.array([1.0, 2.0], dtype=np.float32) * u.GeV, "TeV", "energy")
    assert out.dtype == np.float64
    np.testing.assert_allclose(out, [1e-3, 2e-3], rtol=1e-7)  # float32 input: 1e-7
    np.testing.assert_allclose(as_value([1 * u.TeV, 500 * u.GeV], "TeV", "energy"),
                               [1.0, 0.5], rtol=1e-15)
    # λ's unit depends on the order: s TeV^-I
    assert lag_unit(1) == "s TeV^-1" and lag_unit(2) == "s TeV^-2"
    assert as_value(LAM * u.s / u.GeV, lag_unit(1), "lam") == pytest.approx(LAM * 1e3,
                                                                            rel=1e-15)
    assert as_value(LAM * u.s / u.GeV**2, lag_unit(2), "lam") == pytest.approx(LAM * 1e6,
                                                                               rel=1e-15)


def test_redshift_quantity_converted():
    """A dimensionless Quantity and astropy's ``cu.redshift`` give the plain redshift."""
    assert as_value(0.5 * u.one, "", "z") == 0.5
    assert as_value(0.5 * cu.redshift, "", "z") == 0.5
    assert as_value(50 * u.percent, "", "z") == pytest.approx(0.5, rel=1e-15)


@pytest.mark.parametrize(("value", "unit", "name", "pattern"), [
    (1 * u.m, "GeV", "scale_gev", r"scale_gev.*'m'.*length.*'GeV'"),
    (LAM * u.s / u.TeV, "s TeV^-2", "lam", r"lam.*'s / TeV'.*'s / TeV2'"),
    (0.5 * u.s, "", "z", r"z.*'s'.*time.*dimensionless"),
    (70 * u.km, "km / (s Mpc)", "H0", r"H0.*'km'.*'km / \(Mpc s\)'"),
], ids=["length-for-energy", "order-1-lambda-for-order-2", "time-for-redshift", "km-for-H0"])
def test_wrong_dimension_refused_naming_argument_and_units(value, unit, name, pattern):
    """A UnitConversionError (a ValueError) naming the argument, its unit and the expected."""
    with pytest.raises(u.UnitConversionError, match=pattern):
        as_value(value, unit, name)
    with pytest.raises(ValueError, match=name):
        as_value(value, unit, name)


def test_bare_unit_and_mixed_list_refused():
    """A unit without a number, or plain numbers mixed with Quantities, is ambiguous."""
    with pytest.raises(TypeError, match=r"energy is the unit 'TeV' without a number"):
        as_value(u.TeV, "TeV", "energy")
    with pytest.raises(TypeError, match=r"energy mixes astropy Quantities and plain numbers"):
        as_value([1 * u.TeV, 2.0], "TeV", "energy")


def test_plain_calls_never_import_astropy():
    """Plain-number calls of the physics (and import bayeslag) do not load astropy."""
    code = ("import sys, bayeslag as bl; "
            "bl.lambda_from_scale(1e19, 1); bl.scale_from_lambda(34.6, 1); "
            "bl.kappa_star(0.5, 'JP'); bl.delay(1.0, 34.6, 0.5, 1); "
            "bl.Cosmology.flat(70.0, 0.3); "
            "print('astropy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "False"


# ----------------------------------------------------------------------------------------------
# λ ↔ Λ


def test_lambda_from_scale_quantity_equals_float_in_gev():
    """1.22e16 TeV is 1.22e19 GeV: the same λ as the float 1.22e19 (the bug: 1000× off)."""
    a = float(physics.lambda_from_scale(1.22e16 * u.TeV, 1))
    b = float(physics.lambda_from_scale(1.22e19, 1))
    assert a == pytest.approx(b, rel=1e-15)
    assert float(physics.lambda_from_scale(1.22e16 * u.TeV, 2)) == pytest.approx(
        float(physics.lambda_from_scale(1.22e19, 2)), rel=1e-15)


def test_lambda_from_astropy_planck_energy():
    """Λ = sqrt(ħc⁵/G) (astropy constants) gives λ_Planck (E_P = 1.22089e19 GeV, PHYSICS.md)."""
    e_planck = np.sqrt(const.hbar * const.c**5 / const.G).to(u.J)  # in joules: 1.96e9 J
    lam = float(physics.lambda_from_scale(e_planck, 1))
    assert lam == pytest.approx(float(physics.lambda_from_scale(e_planck.to_value(u.GeV), 1)),
                                rel=1e-15)
    assert lam == pytest.approx(physics.lambda_planck(1), rel=1e-5)  # CODATA vs 6 digits
    assert lam == pytest.approx(LAM, rel=2e-3)  # PHYSICS.md: 34.6 s/TeV at H0 = 73


@pytest.mark.parametrize("bad", [1 * u.m, 1 * u.s, 1 * u.one],
                         ids=["length", "time", "dimensionless"])
def test_lambda_from_scale_refuses_non_energy(bad):
    """``lambda_from_scale(1*u.m, 1)`` used to be accepted as 1 GeV."""
    with pytest.raises(u.UnitConversionError, match=r"scale_gev \(the scale Λ\).*'GeV'"):
        physics.lambda_from_scale(bad, 1)


@pytest.mark.parametrize(("order", "factor"), [(1, 1e3), (2, 1e6)])
def test_scale_from_lambda_s_per_gev_vs_s_per_tev(order, factor):
    """λ in s GeV^-I is 1e3^I times the same number in s TeV^-I, so Λ is 1e3 times smaller.

    (Before the fix ``scale_from_lambda(34.6*u.s/u.GeV, 1)`` equalled the s/TeV answer.)
    """
    per_tev = float(physics.scale_from_lambda(LAM * u.s / u.TeV**order, order))
    per_gev = float(physics.scale_from_lambda(LAM * u.s / u.GeV**order, order))
    assert per_tev == pytest.approx(float(physics.scale_from_lambda(LAM, order)), rel=1e-15)
    assert per_gev == pytest.approx(float(physics.scale_from_lambda(LAM * factor, order)),
                                    rel=1e-14)
    assert per_tev / per_gev == pytest.approx(factor ** (1.0 / order), rel=1e-12)


@pytest.mark.parametrize("order", [1, 2])
def test_lambda_scale_round_trip_with_quantities(order):
    """Λ → λ (s TeV^-I) → Quantity → Λ."""
    scale = 3.0e18 * u.GeV
    lam = float(physics.lambda_from_scale(scale, order)) * u.s / u.TeV**order
    assert float(physics.scale_from_lambda(lam, order)) == pytest.approx(3.0e18, rel=1e-12)


def test_scale_from_lambda_refuses_wrong_order_or_dimension():
    """s/TeV is not a λ of order 2; seconds are no λ at all; the message names ``lam``."""
    with pytest.raises(u.UnitConversionError, match=r"lam \(λ of an order-2 card\).*s / TeV2"):
        physics.scale_from_lambda(LAM * u.s / u.TeV, 2)
    with pytest.raises(u.UnitConversionError, match=r"lam .*'s'"):
        physics.scale_from_lambda(LAM * u.s, 1)


def test_h0_quantity_in_any_rate_unit():
    """H0 = 70 km/s/Mpc as a Quantity, or as the same rate in 1/s, equals the float 70."""
    ref = float(physics.scale_from_lambda(LAM, 1, 70.0))
    for h0 in (70 * u.km / u.s / u.Mpc, (70 * u.km / u.s / u.Mpc).to(1 / u.s)):
        assert float(physics.scale_from_lambda(LAM, 1, h0)) == pytest.approx(ref, rel=1e-14)
        assert float(physics.lambda_from_scale(1e19, 1, h0)) == pytest.approx(
            float(physics.lambda_from_scale(1e19, 1, 70.0)), rel=1e-14)
        assert physics.lambda_planck(1, h0) == pytest.approx(physics.lambda_planck(1, 70.0),
                                                             rel=1e-14)
    assert float(physics.hubble_rate(70 * u.km / u.s / u.Mpc)) == pytest.approx(
        (70 * u.km / u.s / u.Mpc).to_value(1 / u.s), rel=1e-14)
    with pytest.raises(u.UnitConversionError, match=r"H0 \(the Hubble constant\).*'km'"):
        physics.lambda_planck(1, 70 * u.km)


# ----------------------------------------------------------------------------------------------
# delays


def test_delay_with_quantities_matches_plain_numbers():
    """Energies in GeV, λ in s/GeV, a dimensionless κ: the same Δt as TeV and s/TeV floats."""
    ref = float(physics.delay(0.3, LAM, 0.5, 1, e_ref=0.1))
    got = float(physics.delay(300 * u.GeV, LAM * 1e-3 * u.s / u.GeV, 0.5 * u.one, 1,
                              e_ref=100 * u.GeV))
    assert got == pytest.approx(ref, rel=1e-14)
    # order 2: s/GeV² is 1e6 × s/TeV²
    ref2 = float(physics.delay(0.3, LAM * 1e6, 0.5, 2))
    assert float(physics.delay(0.3 * u.TeV, LAM * u.s / u.GeV**2, 0.5, 2)) == pytest.approx(
        ref2, rel=1e-14)


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"energy": 1 * u.m}, "energy"),
    ({"lam": LAM * u.s}, "lam"),
    ({"kappa": 0.5 * u.s}, "kappa"),
    ({"e_ref": 1 * u.s}, "e_ref"),
])
def test_delay_refuses_wrong_dimension(kwargs, name):
    args = {"energy": 1.0, "lam": LAM, "kappa": 0.5, "order": 1, **kwargs}
    with pytest.raises(u.UnitConversionError, match=rf"^{name} "):
        physics.delay(**args)


def test_intrinsic_delay_and_mu_with_quantities():
    """τ in s/GeV (1e3 × s/TeV), E in GeV, z as a redshift Quantity."""
    ref = float(physics.intrinsic_delay(0.2, 2.0, 0.5, 1, e_ref=0.05))
    got = float(physics.intrinsic_delay(200 * u.GeV, 2e-3 * u.s / u.GeV, 0.5 * cu.redshift, 1,
                                        e_ref=50 * u.GeV))
    assert got == pytest.approx(ref, rel=1e-14)
    assert float(physics.intrinsic_mu(2e-3 * u.s / u.GeV, 0.5, 1)) == pytest.approx(
        float(physics.intrinsic_mu(2.0, 0.5, 1)), rel=1e-14)
    with pytest.raises(u.UnitConversionError, match=r"^tau "):
        physics.intrinsic_mu(2.0 * u.s / u.TeV, 0.5, 2)
    with pytest.raises(u.UnitConversionError, match=r"^z "):
        physics.intrinsic_delay(1.0, 2.0, 0.5 * u.m, 1)


# ----------------------------------------------------------------------------------------------
# κ_*: redshift Quantities and card names


def test_kappa_star_takes_a_card_name_or_path():
    """``kappa_star(0.5, "JP")`` loads the card as bayeslag.cards.load does."""
    card = cards.load("JP")
    ref = float(physics.kappa_star(0.5, card))
    assert float(physics.kappa_star(0.5, "JP")) == ref
    assert float(physics.kappa_star(0.5, "jp")) == ref  # names are case-insensitive
    assert card.path and float(physics.kappa_star(0.5, card.path)) == ref
    off, basis = physics.kappa_basis(0.5, "DSR")
    off_c, basis_c = physics.kappa_basis(0.5, cards.load("DSR"))
    np.testing.assert_array_equal(np.asarray(basis), np.asarray(basis_c))
    assert float(off) == float(off_c)
    assert float(physics.check_kappa("JP", 0.5)) == pytest.approx(ref, rel=1e-13)
    with pytest.raises(KeyError, match=r"unknown model 'NoSuchCard'.*JP"):
        physics.kappa_star(0.5, "NoSuchCard")
    with pytest.raises(TypeError, match="card must be a DispersionCard"):
        physics.kappa_star(0.5, 3)


def test_kappa_star_redshift_quantities():
    """Dimensionless and ``cu.redshift`` Quantities (scalar or list) give the plain κ_*."""
    ref = np.asarray(physics.kappa_star(np.array([0.1, 0.5]), "SpaM"))
    np.testing.assert_array_equal(np.asarray(physics.kappa_star([0.1, 0.5] * u.one, "SpaM")),
                                  ref)
    np.testing.assert_array_equal(
        np.asarray(physics.kappa_star([0.1 * cu.redshift, 0.5 * cu.redshift], "SpaM")), ref)
    np.testing.assert_array_equal(np.asarray(physics.comoving_integral(0.5 * u.one)),
                                  np.asarray(physics.comoving_integral(0.5)))
    with pytest.raises(u.UnitConversionError, match=r"^z \(the redshift, dimensionless\)"):
        physics.kappa_star(0.5 * u.s, "JP")
    with pytest.raises(u.UnitConversionError, match=r"^z "):
        physics.check_kappa("JP", 1 * u.m)


def test_functions_still_trace_under_jit_and_vmap():
    """Plain arrays through jit/vmap/grad give the eager numbers (nothing to convert)."""
    lam = jnp.array([10.0, 34.6, 100.0])
    np.testing.assert_allclose(np.asarray(jax.jit(physics.scale_from_lambda, static_argnums=1)(
        lam, 1)), np.asarray(physics.scale_from_lambda(lam, 1)), rtol=1e-15)
    np.testing.assert_allclose(
        np.asarray(jax.vmap(lambda s: physics.lambda_from_scale(s, 1))(jnp.array([1e18, 1e19]))),
        np.asarray(physics.lambda_from_scale(np.array([1e18, 1e19]), 1)), rtol=1e-15)
    d = jax.vmap(physics.delay, in_axes=(0, None, None, None))(jnp.array([0.1, 1.0]), LAM,
                                                                  0.5, 1)
    np.testing.assert_allclose(np.asarray(d), [LAM * 0.5 * 0.1, LAM * 0.5], rtol=1e-15)
    f = jax.jit(physics.kappa_star, static_argnames=("card",))
    z = jnp.array([0.1, 0.5])
    np.testing.assert_allclose(np.asarray(f(z, card="JP")),
                               np.asarray(physics.kappa_star(z, "JP")), rtol=1e-15)
    g = jax.grad(lambda zz: physics.kappa_star(zz, "SpaM"))(0.5)
    assert float(g) == pytest.approx(1.0 / float(physics.efunc(0.5)), rel=1e-12)
    # a traced Cosmology is not checked (its leaves are tracers)
    k = jax.jit(lambda om: physics.kappa_star(0.5, "JP", cosmo=Cosmology(H0, om, 1.0 - om)))
    assert float(k(0.3)) == pytest.approx(
        float(physics.kappa_star(0.5, "JP", cosmo=Cosmology.flat(H0, 0.3))), rel=1e-14)


# ----------------------------------------------------------------------------------------------
# Cosmology


def test_cosmology_flat_takes_a_quantity_h0():
    assert Cosmology.flat(70 * u.km / u.s / u.Mpc, 0.3) == Cosmology.flat(70.0, 0.3)
    with pytest.raises(u.UnitConversionError, match=r"^H0 "):
        Cosmology.flat(70 * u.km, 0.3)


@pytest.mark.parametrize("kwargs", [{"H0": "70"}, {"H0": True}, {"H0": None},
                                    {"Om0": "0.3"}, {"Om0": [0.3, 0.4]}, {"Ode0": "0.7"}],
                         ids=["str-H0", "bool-H0", "None-H0", "str-Om0", "list-Om0", "str-Ode0"])
def test_cosmology_flat_refuses_foreign_values(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(TypeError, match=rf"^{name} must be a real number"):
        Cosmology.flat(**{"H0": 70.0, "Om0": 0.3, **kwargs})


@pytest.mark.parametrize(("cosmo", "pattern"), [
    (Cosmology(-70.0), r"cosmo\.H0 must be a positive"),
    (Cosmology(0.0), r"cosmo\.H0 must be a positive"),
    (Cosmology(float("nan")), r"cosmo\.H0 must be a positive"),
    (Cosmology(70.0, float("nan"), 0.7), r"cosmo\.Om0 must lie in \[0, 1\]"),
    (Cosmology(70.0, 0.3, float("nan")), r"cosmo\.Ode0 must be a finite"),
    (Cosmology(70.0, 0.3, 0.3), r"flat ΛCDM needs cosmo\.Om0 \+ cosmo\.Ode0 = 1"),
    (Cosmology(70.0, 1.3, -0.3), r"cosmo\.Om0 must lie"),
], ids=["negative-H0", "zero-H0", "nan-H0", "nan-Om0", "nan-Ode0", "not-flat", "Om0>1"])
def test_cosmology_built_directly_is_checked_where_used(cosmo, pattern):
    """``Cosmology(...)`` does not validate (a pytree); every physics function using it does."""
    for call in (lambda: physics.kappa_star(0.5, "JP", cosmo=cosmo),
                 lambda: physics.comoving_integral(0.5, cosmo),
                 lambda: physics.check_kappa("JP", 0.5, cosmo=cosmo),
                 lambda: physics.as_cosmology(cosmo)):
        with pytest.raises(ValueError, match=pattern):
            call()


@pytest.mark.parametrize("foreign", [{"H0": 70.0}, (70.0, 0.3, 0.7), "Planck18", None, 70.0],
                         ids=["dict", "tuple", "str", "None", "float"])
def test_foreign_cosmology_refused(foreign):
    with pytest.raises(TypeError, match=r"cosmo must be a bayeslag Cosmology .* got "
                                        + type(foreign).__name__):
        physics.kappa_star(0.5, "JP", cosmo=foreign)


def test_cosmology_with_quantity_fields_is_converted():
    c = physics.as_cosmology(Cosmology(70 * u.km / u.s / u.Mpc, 0.3, 0.7))
    assert c == Cosmology(70.0, 0.3, 0.7) and type(c.H0) is not u.Quantity
    with pytest.raises(u.UnitConversionError, match=r"^cosmo\.H0 "):
        physics.as_cosmology(Cosmology(70 * u.km, 0.3, 0.7))


def test_from_astropy_without_radiation_is_our_flat_cosmology():
    """FlatLambdaCDM(70, 0.3, Tcmb0=0) → Cosmology.flat(70, 0.3) exactly, without a warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = Cosmology.from_astropy(FlatLambdaCDM(H0=70, Om0=0.3, Tcmb0=0))
        direct = physics.as_cosmology(FlatLambdaCDM(H0=70, Om0=0.3, Tcmb0=0))
    assert c == Cosmology.flat(70.0, 0.3) == direct


def test_astropy_cosmology_gives_astropy_distances():
    """κ-relevant distances of FlatLambdaCDM(70, 0.3, Tcmb0=0) (astropy's analytic formulas:
    comoving distance and lookback time) equal ours for Cosmology.flat(70, 0.3) to 1e-10.

    SpaM: κ_* = H0 ∫dz/H = H0 D_C / c; RekaP: κ_* = H0 ∫dz/((1+z)H) = H0 t_lookback.
    """
    astro = FlatLambdaCDM(H0=70, Om0=0.3, Tcmb0=0)
    ours = Cosmology.flat(70.0, 0.3)
    z = np.array([0.034, 0.116, 0.4245, 0.903, 2.0, 5.0])
    h0 = astro.H0.to_value(1 / u.s)
    d_c = (astro.comoving_distance(z) * astro.H0 / const.c).to_value(u.one)
    t_l = astro.lookback_time(z).to_value(u.s) * h0
    for cosmo in (ours, astro):  # ours, and the astropy object given directly
        np.testing.assert_allclose(np.asarray(physics.comoving_integral(z, cosmo)), d_c,
                                   rtol=1e-10)
        np.testing.assert_allclose(np.asarray(physics.kappa_star(z, "SpaM", cosmo=cosmo)), d_c,
                                   rtol=1e-10)
        np.testing.assert_allclose(np.asarray(physics.kappa_star(z, "RekaP", cosmo=cosmo)), t_l,
                                   rtol=1e-10)
        np.testing.assert_allclose(np.asarray(physics.efunc(z, cosmo)), astro.efunc(z),
                                   rtol=1e-14)
    for name in ("JP", "DSR1", "CInd"):  # the converted cosmology is ours, number for number
        np.testing.assert_array_equal(np.asarray(physics.kappa_star(z, name, cosmo=astro)),
                                      np.asarray(physics.kappa_star(z, name, cosmo=ours)))


def test_from_astropy_with_radiation_warns_and_ignores_it():
    """Planck18 (Tcmb0 = 2.7255 K, a 0.06 eV neutrino): H0 and Ωm kept, ΩΛ = 1 − Ωm, a note."""
    with pytest.warns(UserWarning, match=r"Planck18.*radiation/neutrinos.*ignores them"):
        c = Cosmology.from_astropy(Planck18)
    assert c.H0 == pytest.approx(Planck18.H0.to_value(u.km / u.s / u.Mpc), rel=1e-15)
    assert c.Om0 == Planck18.Om0 and c.Ode0 == pytest.approx(1.0 - Planck18.Om0, abs=1e-15)
    with pytest.warns(UserWarning, match="radiation"):
        physics.kappa_star(0.5, "JP", cosmo=Planck18)


@pytest.mark.parametrize(("astro", "pattern"), [
    (LambdaCDM(H0=70, Om0=0.3, Ode0=0.6, Tcmb0=0), "curved"),
    (FlatwCDM(H0=70, Om0=0.3, w0=-0.9, Tcmb0=0), "cosmological constant"),
], ids=["curved", "w0=-0.9"])
def test_from_astropy_refuses_what_flat_lcdm_cannot_hold(astro, pattern):
    with pytest.raises(ValueError, match=pattern):
        Cosmology.from_astropy(astro)


def test_from_astropy_refuses_foreign_objects():
    with pytest.raises(TypeError, match=r"needs an astropy cosmology.*got Cosmology"):
        Cosmology.from_astropy(Cosmology())
