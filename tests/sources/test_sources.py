"""Source cards, emission-time templates and spectra (bayeslag.sources).

Reference values: the card table of the project issue (typed in below), scipy.integrate.quad
of the densities, scipy.stats distributions, and central finite differences for gradients.
Statistical checks (KS tests) state their seed; each uses the threshold p > 1e-3, so a correct
implementation fails a given check for 0.1 % of seeds.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.flatten_util import ravel_pytree
from scipy import integrate, stats

import bayeslag  # noqa: F401  (float64)
from bayeslag.sources import (
    AsymmetricGaussianPulses,
    CardError,
    GaussianPulses,
    PowerLaw,
    PowerLawCutoff,
    PowerLawDecay,
    SourceCard,
    SourceModel,
    Tabulated,
    available_sources,
    load_source,
    load_source_file,
    source_model,
)

from conftest import CARDS, KS_P_MIN, MODELS_DIR

MKN501_PATH = MODELS_DIR / "sources" / "mkn501_magic2005.toml"


def quad(f, a, b, points=()):
    """scipy quad split at ``points`` inside (a, b); tight tolerances (reference values)."""
    edges = [a, *sorted(p for p in points if a < p < b), b]
    total = 0.0
    for lo, hi in itertools.pairwise(edges):
        val, _ = integrate.quad(f, lo, hi, epsabs=0.0, epsrel=1e-13, limit=400)
        total += val
    return total


# ----------------------------------------------------------------------------------------------
# the built-in cards


def test_available_sources_lists_the_builtin_cards():
    # the paper's four cards, the GRB 090510 card built from the LAT photons (issue 13) and
    # the MAGIC Crab pulsar (issue 17)
    assert available_sources() == sorted([*CARDS, "grb090510_lat_data", "crab_magic"])


def test_cards_match_the_issue_table():
    """Every card against the table of the project issue (numbers typed in here)."""
    mkn = load_source("mkn501_magic2005")
    assert (mkn.redshift, mkn.t_min, mkn.t_max, mkn.e_min, mkn.e_max, mkn.num_events) == \
        (0.034, 0.0, 2750.0, 0.15, 12.0, 1491)
    assert mkn.template == GaussianPulses(means=(2004.9,), sigmas=(221.51,), amplitudes=(1.0,))
    assert mkn.spectrum == PowerLaw(2.4, 0.15, 12.0)
    assert mkn.backgrounds == (("baseline", 0.855, PowerLaw(2.7, 0.15, 12.0)),)
    assert mkn.approximate is False and mkn.instrument == "MAGIC"
    refs = " ".join(mkn.references)
    assert "arXiv:2201.02087" in refs and "arXiv:0708.2889" in refs

    pks = load_source("pks2155_hess2006")
    assert (pks.redshift, pks.t_min, pks.t_max, pks.e_min, pks.e_max, pks.num_events) == \
        (0.116, 0.0, 4500.0, 0.25, 4.0, 3500)
    pulses = [(700, 150, 350, 1.0), (1600, 120, 300, 0.6), (2150, 150, 400, 0.7),
              (2900, 120, 300, 0.8), (3500, 150, 450, 0.5)]
    assert pks.template == AsymmetricGaussianPulses(*(tuple(float(p[i]) for p in pulses)
                                                      for i in range(4)))
    assert pks.spectrum == PowerLaw(3.4, 0.25, 4.0)
    assert pks.backgrounds == (("hadrons", 0.03, PowerLaw(3.0, 0.25, 4.0)),)
    assert pks.approximate is True and pks.instrument == "H.E.S.S."
    assert any("ApJ 664" in r for r in pks.references)
    assert any("Astropart. Phys. 34" in r for r in pks.references)

    grb = load_source("grb190114c_magic")
    assert (grb.redshift, grb.t_min, grb.t_max, grb.e_min, grb.e_max, grb.num_events) == \
        (0.4245, 62.0, 1227.0, 0.3, 2.0, 700)
    assert grb.template == PowerLawDecay(index=1.51, t_start=6.0)
    assert grb.spectrum == PowerLaw(4.0, 0.3, 2.0)
    assert grb.backgrounds == (("background", 0.10, PowerLaw(3.0, 0.3, 2.0)),)
    assert grb.approximate is True
    assert sum("Nature 575" in r for r in grb.references) == 2
    assert any("125 (2020) 021301" in r for r in grb.references)

    lat = load_source("grb090510_lat")
    assert (lat.redshift, lat.t_min, lat.t_max, lat.e_min, lat.e_max, lat.num_events) == \
        (0.903, 0.5, 1.45, 1e-4, 0.031, 60)
    assert lat.template == GaussianPulses(means=(0.80, 0.95), sigmas=(0.05, 0.15),
                                          amplitudes=(1.0, 0.8))
    assert lat.spectrum == PowerLaw(1.6, 1e-4, 0.031)
    assert lat.backgrounds == () and lat.signal_fraction == 1.0
    assert lat.approximate is True
    assert any("Nature 462" in r for r in lat.references)
    assert any("87 (2013) 122001" in r for r in lat.references)

    for name in CARDS:
        card = load_source(name)
        assert card.e_ref == 0.0
        assert card.note  # what the values approximate / follow
        if card.approximate:
            assert "pproximat" in card.note


def test_load_by_name_path_and_case():
    card = load_source("mkn501_magic2005")
    assert load_source("MKN501_MAGIC2005") is card  # case-insensitive, cached
    assert load_source(MKN501_PATH) == card
    assert load_source(str(MKN501_PATH)) == card
    assert load_source(card) is card
    assert isinstance(hash(card), int)
    assert isinstance(card, SourceCard)
    assert card.signal_fraction == pytest.approx(0.145, abs=1e-15)


def test_unknown_name_lists_available():
    with pytest.raises(KeyError, match="unknown source 'crab'; available: crab_magic, "
                                       "grb090510_lat, grb090510_lat_data, grb190114c_magic, "
                                       "mkn501_magic2005, pks2155_hess2006"):
        load_source("crab")


def test_missing_file():
    with pytest.raises(FileNotFoundError, match=r"nope\.toml"):
        load_source("/no/such/nope.toml")


def test_model_is_a_float64_pytree():
    card = load_source("pks2155_hess2006")
    model = card.model()
    assert isinstance(model, SourceModel)
    leaves = jax.tree_util.tree_leaves(model)
    assert all(jnp.asarray(x).dtype == jnp.float64 for x in leaves)
    assert float(model.signal_fraction) == pytest.approx(0.97, abs=1e-15)
    assert source_model("pks2155_hess2006").template.peaks.shape == (5,)
    # values are traced, so a jitted function of the model runs with another card's values
    total = jax.jit(lambda m: m.template.integral(m.t_min, m.t_max))
    assert float(total(model)) == pytest.approx(float(card.template.integral(0.0, 4500.0)),
                                                rel=1e-15)


# ----------------------------------------------------------------------------------------------
# bad cards: one test per kind of mistake


def _bad_card(tmp_path: Path, *replacements: tuple[str, str], append: str = "") -> Path:
    text = MKN501_PATH.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "bad.toml"
    path.write_text(text + append)
    return path


BAD_CARDS = {
    "unknown_key": ((('approximate = false', 'approximate = false\ncolour = "red"'),),
                    "colour", "unknown key"),
    "unknown_template_key": ((('amplitudes = [1.0]', 'amplitudes = [1.0]\nwidth = 3'),),
                             "signal.template.width", "unknown key"),
    "missing_key": ((('redshift = 0.034\n', ''),), "redshift", "missing required key"),
    "missing_window_key": ((('t_max = 2750.0   # s\n', ''),), "window.t_max",
                           "missing required key"),
    "wrong_type": ((('num_events = 1491', 'num_events = "many"'),), "num_events",
                   "expected an integer"),
    "wrong_type_list": ((('sigmas = [221.51]', 'sigmas = 221.51'),), "signal.template.sigmas",
                        "expected a non-empty array of numbers"),
    "fraction_out_of_range": ((('fraction = 0.855', 'fraction = 1.2'),),
                              "backgrounds[0].fraction", "expected a fraction in [0, 1)"),
    "fractions_sum_to_one": ((), "backgrounds", "sum to 1.055 >= 1"),
    "sigma_not_positive": ((('sigmas = [221.51]', 'sigmas = [0.0]'),),
                           "signal.template.sigmas[0]", "expected a positive number"),
    "energy_not_positive": ((('e_min = 0.15', 'e_min = -0.15'),), "window.e_min",
                            "expected a positive number"),
    "t_min_not_below_t_max": ((('t_min = 0.0 ', 't_min = 2750.0 '),), "window.t_max",
                              "expected t_max > t_min"),
    "lengths_differ": ((('means = [2004.9]', 'means = [2004.9, 2100.0]'),),
                       "signal.template.sigmas", "expected 2 values (as many as means)"),
    "unknown_template_kind": ((('kind = "gaussians"', 'kind = "lorentzians"'),),
                              "signal.template.kind", "unknown kind 'lorentzians'"),
    "unknown_spectrum_kind": ((('[signal.spectrum]\nkind = "power_law"',
                                '[signal.spectrum]\nkind = "log_parabola"'),),
                              "signal.spectrum.kind", "unknown kind 'log_parabola'"),
    "code_like_number": ((('redshift = 0.034', 'redshift = "__import__(\'os\').getcwd()"'),),
                         "redshift", "looks like code"),
    "code_like_kind": ((('kind = "gaussians"', 'kind = "eval(gaussians)"'),),
                       "signal.template.kind", "looks like code"),
    "not_toml": ((('[window]', '[window'),), "<file>", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_CARDS))
def test_bad_card(tmp_path, case):
    """Each malformed card raises CardError naming the file and the key."""
    replacements, key, message = BAD_CARDS[case]
    append = ""
    if case == "fractions_sum_to_one":
        append = ('\n[[backgrounds]]\nname = "hadrons"\nfraction = 0.2\n'
                  '[backgrounds.spectrum]\nkind = "power_law"\nindex = 3.0\n')
    path = _bad_card(tmp_path, *replacements, append=append)
    with pytest.raises(CardError) as info:
        load_source(path)
    assert info.value.key == key
    assert str(path) in str(info.value)
    assert message in str(info.value)


BOUND_CARDS = {  # issue 12: each bound of the module docstring of bayeslag.sources.card
    "index_1e5": ((('index = 2.4', 'index = 1e5'),), "signal.spectrum.index",
                  "100000.0 is outside [-10, 10]"),
    "background_index": ((('index = 2.7', 'index = -10.5'),), "backgrounds[0].spectrum.index",
                         "is outside [-10, 10]"),
    "num_events_1e12": ((('num_events = 1491', 'num_events = 1000000000000'),), "num_events",
                        "is outside [1, 1e+08]"),
    "redshift_above_20": ((('redshift = 0.034', 'redshift = 20.5'),), "redshift",
                          "is outside [0, 20]"),
    "t_max_beyond_1e12": ((('t_max = 2750.0 ', 't_max = 2e12 '),), "window.t_max", "outside"),
    "e_max_beyond_1e6": ((('e_max = 12.0', 'e_max = 2e6'),), "window.e_max", "outside"),
    "e_min_below_1e-9": ((('e_min = 0.15', 'e_min = 1e-10'),), "window.e_min", "outside"),
    "e_ref_at_e_max": ((('e_ref = 0.0 ', 'e_ref = 12.0 '),), "e_ref", "outside [0, e_max"),
    "mean_outside_window": ((('means = [2004.9]', 'means = [3000.0]'),),
                            "signal.template.means[0]", "outside [0, 2750]"),
    "sigma_too_narrow": ((('sigmas = [221.51]', 'sigmas = [1e-3]'),),
                         "signal.template.sigmas[0]", "outside"),
    "sigma_too_wide": ((('sigmas = [221.51]', 'sigmas = [3e6]'),), "signal.template.sigmas[0]",
                       "outside"),
    "amplitude_too_large": ((('amplitudes = [1.0]', 'amplitudes = [1e31]'),),
                            "signal.template.amplitudes[0]", "outside"),
    "amplitude_too_small": ((('amplitudes = [1.0]', 'amplitudes = [1e-31]'),),
                            "signal.template.amplitudes[0]", "outside"),
    "window_unresolved": ((('t_min = 0.0 ', 't_min = 2749.9999999999995 '),), "window.t_max",
                          "float64 cannot resolve"),
    "cutoff_below_e_min": ((('[signal.spectrum]\nkind = "power_law"\nindex = 2.4',
                             '[signal.spectrum]\nkind = "power_law_cutoff"\nindex = 2.4\n'
                             'e_cut = 0.01'),), "signal.spectrum.e_cut", "outside"),
    "cutoff_keeps_nothing": ((('[signal.spectrum]\nkind = "power_law"\nindex = 2.4',
                               '[signal.spectrum]\nkind = "power_law_cutoff"\nindex = -10.0\n'
                               'e_cut = 0.02'),), "signal.spectrum.e_cut", "keeps only"),
}


@pytest.mark.parametrize("case", sorted(BOUND_CARDS))
def test_card_outside_bounds(tmp_path, case):
    """Each value outside the stated bounds raises CardError naming the file, key and bound."""
    replacements, key, message = BOUND_CARDS[case]
    path = _bad_card(tmp_path, *replacements)
    with pytest.raises(CardError) as info:
        load_source(path)
    assert info.value.key == key
    assert str(path) in str(info.value)
    assert message in str(info.value)


def test_too_many_pulses_and_backgrounds(tmp_path):
    n = 1001
    path = _bad_card(tmp_path, ('means = [2004.9]', f"means = [{', '.join(['2000.0'] * n)}]"),
                     ('sigmas = [221.51]', f"sigmas = [{', '.join(['200.0'] * n)}]"),
                     ('amplitudes = [1.0]', f"amplitudes = [{', '.join(['1.0'] * n)}]"))
    with pytest.raises(CardError, match=r"key 'signal.template.means': 1001 values is more than "
                       r"the 1000 allowed"):
        load_source(path)
    extra = "".join(f'\n[[backgrounds]]\nname = "b{i}"\nfraction = 0.001\n'
                    '[backgrounds.spectrum]\nkind = "power_law"\nindex = 3.0\n'
                    for i in range(16))
    path = _bad_card(tmp_path, append=extra)
    with pytest.raises(CardError, match=r"key 'backgrounds': 17 \[\[backgrounds\]\] is more"):
        load_source(path)


def test_card_exactly_at_the_bounds(tmp_path):
    """Values exactly at the bounds are accepted and kept as written."""
    lo, hi = (f * 2750.0 for f in (1e-6, 1e3))
    path = _bad_card(tmp_path, ('redshift = 0.034', 'redshift = 20.0'),
                     ('num_events = 1491', 'num_events = 100000000'),
                     ('e_min = 0.15', 'e_min = 1e-9'), ('e_max = 12.0', 'e_max = 1e6'),
                     ('index = 2.4', 'index = 10.0'), ('index = 2.7', 'index = -10.0'),
                     ('means = [2004.9]', 'means = [2750.0]'),
                     ('sigmas = [221.51]', f'sigmas = [{hi!r}]'),
                     ('amplitudes = [1.0]', 'amplitudes = [1e30]'))
    card = load_source_file(path)  # not load_source: it caches by path
    assert (card.redshift, card.num_events, card.e_min, card.e_max) == (20.0, 10**8, 1e-9, 1e6)
    assert card.spectrum.index == 10.0 and card.backgrounds[0][2].index == -10.0
    assert card.template == GaussianPulses(means=(2750.0,), sigmas=(hi,), amplitudes=(1e30,))
    path = _bad_card(tmp_path, ('sigmas = [221.51]', f'sigmas = [{lo!r}]'),
                     ('amplitudes = [1.0]', 'amplitudes = [1e-30]'), ('means = [2004.9]',
                                                                     'means = [0.0]'))
    assert load_source_file(path).template.sigmas == (lo,)


@pytest.mark.parametrize(("index", "e_cut", "e_min", "e_max"),
                         [(1.8, 2.0, 0.1, 10.0), (-3.0, 0.5, 0.1, 10.0), (4.0, 0.2, 0.3, 2.0)])
def test_cutoff_acceptance_vs_quad(index, e_cut, e_min, e_max):
    """cutoff_acceptance = ∫E^-γ exp(−(E − e_min)/e_cut) / ∫E^-γ (scipy.integrate.quad)."""
    from bayeslag.sources.spectra import cutoff_acceptance

    num = quad(lambda e: e ** -index * math.exp(-(e - e_min) / e_cut), e_min, e_max)
    den = quad(lambda e: e ** -index, e_min, e_max)
    assert cutoff_acceptance(index, e_cut, e_min, e_max) == pytest.approx(num / den, rel=1e-10)


def test_user_card_by_path(tmp_path):
    path = _bad_card(tmp_path, ('name = "mkn501_magic2005"', 'name = "my_flare"'),
                     ('kind = "gaussians"', 'kind = "tabulated"'),
                     ('means = [2004.9]             # s\nsigmas = [221.51]            # s\n'
                      'amplitudes = [1.0]           # peak heights',
                      'edges = [0.0, 1000.0, 2000.0, 2750.0]\nheights = [1.0, 3.0, 0.5]'))
    card = load_source(path)
    assert card.name == "my_flare" and card.template_kind == "tabulated"
    assert float(card.template.total()) == pytest.approx(1000 + 3000 + 375.0, rel=1e-15)


# ----------------------------------------------------------------------------------------------
# templates: exact antiderivatives


GAUSS = GaussianPulses(means=(0.80, 0.95), sigmas=(0.05, 0.15), amplitudes=(1.0, 0.8))
ASYM = load_source("pks2155_hess2006").template
TABLE = Tabulated(edges=(0.0, 1.0, 2.5, 2.5 + 1e-3, 4.0), heights=(2.0, 0.0, 7.0, 1.5))


def _lower(template) -> float:
    """A finite lower limit below which a template holds < 1e-30 of its mass."""
    if isinstance(template, GaussianPulses):
        return min(m - 13 * s for m, s in zip(template.means, template.sigmas, strict=True))
    if isinstance(template, AsymmetricGaussianPulses):
        return min(p - 13 * s for p, s in zip(template.peaks, template.sigma_rise, strict=True))
    if isinstance(template, PowerLawDecay):
        return float(template.t_start)
    return float(template.edges[0])


def _kinks(template) -> tuple[float, ...]:
    if isinstance(template, GaussianPulses):
        return tuple(template.means)
    if isinstance(template, AsymmetricGaussianPulses):
        return tuple(template.peaks)
    if isinstance(template, PowerLawDecay):
        return (float(template.t_start),)
    return tuple(template.edges)


TEMPLATE_CASES = {
    "gaussians": (GAUSS, [0.5, 0.79, 0.8, 0.95, 1.2, 1.45, 3.0]),
    "asymmetric": (ASYM, [0.0, 650.0, 700.0, 1000.0, 2150.0, 3499.0, 4500.0, 9000.0]),
    "power_law_decay_1.51": (PowerLawDecay(1.51, 6.0), [6.0, 6.5, 62.0, 300.0, 1227.0]),
    "power_law_decay_1": (PowerLawDecay(1.0, 6.0), [6.0, 62.0, 1227.0]),
    "power_law_decay_0.7": (PowerLawDecay(0.7, 6.0), [7.0, 62.0, 1227.0]),
    "tabulated": (TABLE, [0.0, 0.5, 1.7, 2.5, 2.5005, 3.0, 4.0, 5.0]),
}


@pytest.mark.parametrize("case", sorted(TEMPLATE_CASES))
def test_antiderivative_vs_quad(case):
    """antiderivative(t) = ∫_{-∞}^t C against scipy quad of density (relative 1e-10).

    Reference: quad from a lower limit below which a template has < 1e-30 of its mass (13 σ
    for Gaussians; t_start or the first edge otherwise), split at the peaks and edges, with
    epsrel = 1e-13; 1e-10 leaves three orders of magnitude for quad's own error.
    """
    template, times = TEMPLATE_CASES[case]
    density = jax.jit(template.density)
    lower = _lower(template)
    got = np.asarray(jax.jit(template.antiderivative)(jnp.asarray(times)))
    for t, value in zip(times, got, strict=True):
        ref = quad(lambda x: float(density(x)), lower, t, _kinks(template)) if t > lower else 0.0
        assert value == pytest.approx(ref, rel=1e-10, abs=1e-300), (case, t)
    a, b = times[1], times[-2]
    assert float(template.integral(a, b)) == pytest.approx(
        quad(lambda x: float(density(x)), a, b, _kinks(template)), rel=1e-10)
    assert float(template.integral(b, a)) == pytest.approx(-float(template.integral(a, b)),
                                                           rel=1e-15)


@pytest.mark.parametrize("case", sorted(TEMPLATE_CASES))
def test_total_mass(case):
    """integral(−inf, inf) and antiderivative(inf) equal the closed-form total mass.

    Closed forms: Σ a σ √(2π) (Gaussians), Σ a (σ_r + σ_d) √(2π)/2 (asymmetric),
    t_s^(1−α)/(α − 1) for α > 1 and +inf for α ≤ 1 (power law), Σ h Δ (table); relative 1e-14
    is a few ulp of sums of O(10) terms.
    """
    template, _ = TEMPLATE_CASES[case]
    if isinstance(template, GaussianPulses):
        ref = sum(a * s * math.sqrt(2 * math.pi)
                  for s, a in zip(template.sigmas, template.amplitudes, strict=True))
    elif isinstance(template, AsymmetricGaussianPulses):
        ref = sum(a * (r + d) * math.sqrt(2 * math.pi) / 2 for r, d, a in
                  zip(template.sigma_rise, template.sigma_decay, template.amplitudes,
                      strict=True))
    elif isinstance(template, PowerLawDecay):
        idx, ts = template.index, template.t_start
        ref = ts ** (1 - idx) / (idx - 1) if idx > 1 else math.inf
    else:
        ref = sum(h * (b - a) for h, a, b in zip(template.heights, template.edges[:-1],
                                                 template.edges[1:], strict=True))
    assert float(template.total()) == pytest.approx(ref, rel=1e-14)
    assert float(template.antiderivative(jnp.inf)) == pytest.approx(ref, rel=1e-14)
    assert float(template.integral(-jnp.inf, jnp.inf)) == pytest.approx(ref, rel=1e-14)
    assert float(template.antiderivative(-jnp.inf)) == 0.0


def test_gaussian_tail_window_keeps_precision():
    """A window deep in the upper tail: integral vs quad at relative 1e-10.

    Between μ + 9σ and μ + 10σ the antiderivative difference would lose all digits (both are
    1 − 1e-19); the Q = 1 − Φ form keeps them. Reference: scipy quad (epsrel 1e-13).
    """
    g = GaussianPulses(means=(0.0,), sigmas=(2.0,), amplitudes=(1.0,))
    ref = quad(lambda x: math.exp(-0.5 * (x / 2.0) ** 2), 18.0, 20.0)
    assert float(g.integral(18.0, 20.0)) == pytest.approx(ref, rel=1e-10)
    a = AsymmetricGaussianPulses(peaks=(0.0,), sigma_rise=(1.0,), sigma_decay=(2.0,),
                                 amplitudes=(1.0,))
    assert float(a.integral(18.0, 20.0)) == pytest.approx(ref, rel=1e-10)
    ref_left = quad(lambda x: math.exp(-0.5 * x * x), -10.0, -9.0)
    assert float(a.integral(-10.0, -9.0)) == pytest.approx(ref_left, rel=1e-10)


def test_power_law_decay_density_and_index_one():
    """C(t) = t^-α from t_start on, zero before; α = 1 gives log(t/t_s) (exact)."""
    p = PowerLawDecay(1.0, 6.0)
    assert float(p.density(5.9)) == 0.0
    assert float(p.density(8.0)) == pytest.approx(1 / 8.0, rel=1e-15)
    assert float(p.antiderivative(100.0)) == pytest.approx(math.log(100 / 6), rel=1e-15)
    near = PowerLawDecay(1.0 + 1e-9, 6.0)  # continuous through α = 1
    assert float(near.antiderivative(100.0)) == pytest.approx(math.log(100 / 6), rel=1e-8)


# ----------------------------------------------------------------------------------------------
# spectra


SPECTRA = {
    "pl_2.4": PowerLaw(2.4, 0.15, 12.0),
    "pl_1": PowerLaw(1.0, 1e-4, 0.031),
    "pl_0.5": PowerLaw(0.5, 0.3, 2.0),
    "pl_-1": PowerLaw(-1.0, 0.3, 2.0),
    "cutoff": PowerLawCutoff(2.0, 1.5, 0.15, 12.0),
    "cutoff_steep": PowerLawCutoff(4.0, 0.05, 0.3, 2.0),
}


@pytest.mark.parametrize("case", sorted(SPECTRA))
def test_spectrum_pdf_integrates_to_one(case):
    """∫ pdf dE = 1 and cdf(E) = ∫_{e_min}^E pdf against scipy quad (relative 1e-12).

    quad at epsrel 1e-13 on smooth integrands split at log-spaced points; the cutoff rule is
    accurate to ~1e-13 (module comment), so 1e-12 is the claim with a margin.
    """
    spec = SPECTRA[case]
    pdf = jax.jit(spec.pdf)
    e_min, e_max = float(spec.e_min), float(spec.e_max)
    points = tuple(np.geomspace(e_min, e_max, 9)[1:-1])
    assert quad(lambda e: float(pdf(e)), e_min, e_max, points) == pytest.approx(1.0, rel=1e-12)
    for e in np.geomspace(e_min, e_max, 5)[1:-1]:
        ref = quad(lambda x: float(pdf(x)), e_min, e, points)
        assert float(spec.cdf(e)) == pytest.approx(ref, rel=1e-12)
    assert float(spec.cdf(e_min)) == 0.0
    assert float(spec.cdf(e_max)) == pytest.approx(1.0, rel=1e-14)
    assert float(spec.pdf(e_max * 1.01)) == 0.0
    assert float(spec.log_pdf(e_min * 0.99)) == -math.inf


@pytest.mark.parametrize("index", [1.0, 2.0, 4.0])
@pytest.mark.parametrize("cut_factor", [0.1, 1.0, 30.0, 100.0 * 1000])
def test_cutoff_normalisation_vs_quad(index, cut_factor):
    """Normalisation of E^-γ exp(−E/E_cut) on three decades against scipy quad (1e-12).

    E_cut from 0.1 E_min to 100 E_max (E_max = 1000 E_min); quad at epsrel 1e-13 split at
    log-spaced points is the reference.
    """
    e_min, e_max = 0.1, 100.0
    e_cut = cut_factor * e_min
    spec = PowerLawCutoff(index, e_cut, e_min, e_max)
    points = tuple(np.geomspace(e_min, e_max, 13)[1:-1])
    ref = quad(lambda e: e ** -index * math.exp(-e / e_cut), e_min, e_max, points)
    e0 = 0.7
    norm = e0 ** -index * math.exp(-e0 / e_cut) / float(spec.pdf(e0))
    assert norm == pytest.approx(ref, rel=1e-12)


def test_power_law_ppf_inverts_cdf():
    round_trip = jax.jit(lambda s, u: s.cdf(s.ppf(u)))
    for spec in (SPECTRA["pl_2.4"], SPECTRA["pl_1"], SPECTRA["pl_-1"]):
        u = jnp.linspace(0.0, 1.0, 101)
        # round trip through exp/log of ~1e-4..12 TeV: a few ulp
        assert np.allclose(round_trip(spec, u), u, rtol=1e-13, atol=1e-14)


@settings(max_examples=30, deadline=None)
@given(index=st.floats(-3.0, 6.0), u=st.floats(0.0, 1.0),
       log_range=st.floats(0.01, 8.0))
def test_power_law_cdf_ppf_property(index, u, log_range):
    """Property: cdf(ppf(u)) = u for any index (including 1) and range."""
    spec = PowerLaw(index, 0.1, 0.1 * math.exp(log_range))
    assert float(spec.cdf(spec.ppf(u))) == pytest.approx(u, rel=1e-12, abs=1e-13)


@settings(max_examples=30, deadline=None)
@given(mean=st.floats(-5.0, 5.0), sigma=st.floats(0.01, 5.0),
       cuts=st.lists(st.floats(-30.0, 30.0), min_size=3, max_size=3))
def test_integral_additivity_property(mean, sigma, cuts):
    """Property: ∫_a^b + ∫_b^c = ∫_a^c and ∫_a^b ≥ 0 for a ≤ b (both Gaussian templates).

    Tolerance: 1e-12 relative, and 16 ulp of the template's total mass absolute. Each integral
    is a difference of cumulative values of size up to the total mass (√(2π) σ per unit peak,
    ≤ 3 √(π/2) σ here), so a narrow interval near a pulse centre carries a rounding error of a
    few ulp of that mass, far above 1e-12 of its own small value (hypothesis found cuts
    0 < 1e-5 at a centred pulse: 1.4e-16 absolute, 1.4e-11 relative).
    """
    a, b, c = sorted(cuts)
    mass_bound = 3.0 * math.sqrt(math.pi / 2.0) * sigma
    for template in (GaussianPulses((mean,), (sigma,), (1.0,)),
                     AsymmetricGaussianPulses((mean,), (sigma,), (2 * sigma,), (1.0,))):
        ab, bc, ac = (float(template.integral(x, y)) for x, y in ((a, b), (b, c), (a, c)))
        assert ab >= 0.0 and bc >= 0.0
        assert ab + bc == pytest.approx(ac, rel=1e-12, abs=16 * 2.3e-16 * mass_bound)


# ----------------------------------------------------------------------------------------------
# gradients


def _check_grad(f, x, rel_step=1e-6, rtol=1e-6):
    """jax.grad of a scalar f at x (a pytree) against central differences per component.

    Step h = 1e-6 max(|x_i|, 1): truncation O(h²) ~ 1e-12 relative; round-off of the
    difference quotient ~ eps |f| / h, so the absolute tolerance is 100 eps |f| / h (it matters
    only for derivatives that are tiny next to f, e.g. the 1e-8 share of a far pulse) and the
    relative tolerance 1e-6 is conservative. All differences are one vmapped, jitted call.
    """
    flat, unravel = ravel_pytree(x)
    flat = np.asarray(flat, dtype=np.float64)

    def g(v):
        return f(unravel(v))

    size = flat.shape[0]
    steps = rel_step * np.maximum(np.abs(flat), 1.0)
    points = np.concatenate([flat[None], flat + np.diag(steps), flat - np.diag(steps)])
    # one compilation: values and gradients at x and at the 2P shifted points
    values, grads = jax.jit(jax.vmap(jax.value_and_grad(g)))(jnp.asarray(points))
    values, grad = np.asarray(values), np.asarray(grads[0])
    fd = (values[1:size + 1] - values[size + 1:]) / (2 * steps)
    atol = 100 * np.finfo(np.float64).eps * max(abs(values[0]), 1e-300) / steps
    assert np.all(np.abs(grad - fd) <= rtol * np.abs(fd) + atol), (grad, fd)


@pytest.mark.parametrize("case", sorted(TEMPLATE_CASES))
def test_antiderivative_gradients(case):
    """∂ antiderivative / ∂(every field) and ∂/∂t against central finite differences."""
    template, times = TEMPLATE_CASES[case]
    t = times[len(times) // 2] + 0.01  # inside the support, off the kinks/edges
    params = (tuple(jnp.asarray(f, dtype=jnp.float64) for f in template), jnp.float64(t))
    _check_grad(lambda p: type(template)(*p[0]).antiderivative(p[1]), params)
    # the derivative in t is the density
    assert float(jax.grad(template.antiderivative)(jnp.float64(t))) == pytest.approx(
        float(template.density(t)), rel=1e-12)


@pytest.mark.parametrize("case", ["pl_2.4", "pl_1", "cutoff"])  # both branches, both kinds
def test_log_pdf_gradients(case):
    """∂ log_pdf / ∂ index (and ∂/∂ e_cut) against central finite differences."""
    spec = SPECTRA[case]
    energy = float(np.sqrt(spec.e_min * spec.e_max))
    if isinstance(spec, PowerLawCutoff):
        _check_grad(lambda p: spec._replace(index=p[0], e_cut=p[1]).log_pdf(energy),
                    (jnp.float64(spec.index), jnp.float64(spec.e_cut)))
    else:
        _check_grad(lambda v: spec._replace(index=v).log_pdf(energy), jnp.float64(spec.index))


def test_gradient_at_index_one():
    """At α = 1 exactly the series branch gives ∂/∂α ∫_6^100 t^-α = −(ln²100 − ln²6)/2."""
    g = jax.grad(lambda a: PowerLawDecay(a, 6.0).antiderivative(100.0))(1.0)
    assert float(g) == pytest.approx(-(math.log(100) ** 2 - math.log(6) ** 2) / 2, rel=1e-12)
    g = jax.grad(lambda a: PowerLaw(a, 0.1, 10.0).log_pdf(1.0))(1.0)
    # d/dγ [−γ ln E − ln ∫ E^-γ] = −ln E + <ln E> with <ln E> = (ln 0.1 + ln 10)/2 = 0 at γ = 1
    assert float(g) == pytest.approx(0.0, abs=1e-12)


# ----------------------------------------------------------------------------------------------
# sampling and the tabulated template


def _template_cdf(template, lo, hi):
    f_lo, f_hi = float(template.antiderivative(lo)), float(template.antiderivative(hi))
    anti = jax.jit(template.antiderivative)
    return lambda t: (np.asarray(anti(jnp.asarray(t))) - f_lo) / (f_hi - f_lo)


# Gaussian pulses are sampled by the simulator tests (GRB 090510, Mkn 501) and in the far
# tail below; the pure power law by the simulator's energy checks.
SAMPLE_CASES = {
    "asymmetric": (ASYM, 0.0, 4500.0),
    "power_law_decay": (PowerLawDecay(1.51, 6.0), 33.0, 1227.0),
    "power_law_decay_1": (PowerLawDecay(1.0, 6.0), 0.0, 100.0),
    "tabulated": (TABLE, 0.5, 3.9),
}


@pytest.mark.parametrize("case", sorted(SAMPLE_CASES))
def test_template_sample_ks(case):
    """20 000 draws from C restricted to [lo, hi] against the CDF of the antiderivative.

    Seed 11 (jax.random.key); KS p > 1e-3 (false-failure rate 0.1 %).
    """
    template, lo, hi = SAMPLE_CASES[case]
    draw = jax.jit(lambda k: template.sample(k, (20000,), lo, hi))  # one compilation
    x = np.asarray(draw(jax.random.key(11)))
    assert x.min() >= lo and x.max() <= hi
    assert stats.kstest(x, _template_cdf(template, lo, hi)).pvalue > KS_P_MIN


def test_gaussian_far_tail_sample_ks():
    """Draws restricted to [10σ, 11σ] above the mean against scipy.stats.truncnorm.

    jax.random.truncated_normal loses this tail (erf rounds to 1); the reflected ndtr/ndtri
    inverse CDF does not. Seed 12; KS p > 1e-3 (false-failure rate 0.1 %).
    """
    g = GaussianPulses((1.0,), (2.0,), (1.0,))
    x = np.asarray(g.sample(jax.random.key(12), (20000,), 21.0, 23.0))
    ref = stats.truncnorm(10.0, 11.0, loc=1.0, scale=2.0)
    assert stats.kstest(x, ref.cdf).pvalue > KS_P_MIN


@pytest.mark.parametrize("case", ["pl_1", "cutoff_steep"])  # index 1; rejection, low acceptance
def test_spectrum_sample_ks(case):
    """20 000 draws against the spectrum's CDF (itself checked against quad above).

    Seed 13; KS p > 1e-3 (false-failure rate 0.1 %).
    """
    spec = SPECTRA[case]
    x = np.asarray(jax.jit(lambda k: spec.sample(k, (20000,)))(jax.random.key(13)))
    assert x.min() >= spec.e_min and x.max() <= spec.e_max
    cdf = jax.jit(spec.cdf)
    assert stats.kstest(x, lambda e: np.asarray(cdf(jnp.asarray(e)))).pvalue > KS_P_MIN


def test_tabulated_from_times():
    """Heights are counts per second of each bin; the total mass is the number of times."""
    times = np.array([0.1, 0.2, 0.25, 1.5, 2.9, 2.95, 2.99, 3.0])
    table = Tabulated.from_times(times, bins=3, range=(0.0, 3.0))
    assert np.allclose(table.edges, [0.0, 1.0, 2.0, 3.0], rtol=0, atol=1e-15)
    assert np.allclose(table.heights, [3.0, 1.0, 4.0], rtol=1e-15)
    assert float(table.total()) == pytest.approx(len(times), rel=1e-15)
    assert float(table.density(1.2)) == 1.0 and float(table.density(-0.1)) == 0.0
    assert float(table.antiderivative(2.5)) == pytest.approx(3.0 + 1.0 + 2.0, rel=1e-15)
    edges = np.array([0.0, 0.5, 3.0])
    table = Tabulated.from_times(times, bins=edges)
    assert np.allclose(table.heights, [3 / 0.5, 5 / 2.5], rtol=1e-15)
    with pytest.raises(ValueError, match="at least one time"):
        Tabulated.from_times([], bins=3)
