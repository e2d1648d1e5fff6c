"""Fault cases for cards and prior files: absurd values end as one clear line, never a wrong result.

Every case writes a small TOML variant into ``tmp_path`` and runs the command a user would
(``bayeslag kappa``, ``simulate``, ``limits`` or ``fit``) in this process. Each bad file must end
as exit status 2 with one stderr line naming the file and the key, before anything is compiled
by JAX/XLA, and without changing any file that existed before. The issue's cases are here:
κ_* ≈ 1e308 (which gave limits ±0 with exit 0), spectral index 1e5 (a floating-point exception
inside XLA's compiler), 20 001 terms (minutes in ``bayeslag kappa``), order 1000
(ZeroDivisionError), TOML nested 10 000 deep (RecursionError) and num_events = 1e12
(OverflowError). Cards exactly at a bound load and give the right κ_* (``.ok()``).

Hypothesis property tests feed random TOML documents (nested tables and arrays of random keys,
ints of any size, floats with nan/inf/huge values, strings) and random mutations of valid cards to
``cards.load_file``, ``sources.load_file`` and ``priors.load_priors``: each returns a valid
object or raises ``CardError``, never another exception.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
import time
from pathlib import Path

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from bayeslag import cards, physics, priors, sources
from bayeslag._internal.toml import CardError
from bayeslag.sources.card import WIDTH_RANGE
from faults.faultkit import assert_unchanged, snapshot

GROUP = "cards and prior files"
pytestmark = pytest.mark.faults

REPO = Path(__file__).resolve().parents[2]
MODELS = REPO / "models"
GRB_CARD = (MODELS / "sources" / "grb090510_lat.toml").read_text()
MKN_CARD = (MODELS / "sources" / "mkn501_magic2005.toml").read_text()
PKS_CARD = (MODELS / "sources" / "pks2155_hess2006.toml").read_text()
GRB190_CARD = (MODELS / "sources" / "grb190114c_magic.toml").read_text()

#: κ_*(0.5) of the built-in JP (B_1 = 1) and SpaM (B_0 = 1) cards.
KAPPA_JP_05 = float(physics.kappa_star(0.5, cards.load("JP")))
KAPPA_SPAM_05 = float(physics.kappa_star(0.5, cards.load("SpaM")))

JP_LIKE = ('name = "mycard"\norder = {order}\n[[terms]]\nm = {m}\np = {p}\nq = {q}\n'
           'coefficient = {c}\n')


def jp_like(order=1, m=1, p=0, q=0, c="1.0") -> str:
    return JP_LIKE.format(order=order, m=m, p=p, q=q, c=c)


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def replaced(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text, old
    return text.replace(old, new, count)


@pytest.fixture
def events(tmp_path) -> Path:
    """A small valid event list of grb090510_lat (window 0.5-1.45 s, 1e-4-0.031 TeV)."""
    rng = np.random.default_rng(1)
    t = rng.uniform(0.55, 1.4, 24)
    e = np.exp(rng.uniform(math.log(1.1e-4), math.log(0.03), 24))
    rows = "\n".join(f"{a:.9f},{b:.9g}" for a, b in zip(t, e, strict=True))
    return write(tmp_path, "grb.csv", f"time [s],energy [TeV]\n{rows}\n")


# ----------------------------------------------------------------------------------------------
# dispersion cards: bayeslag kappa --model CARD.toml --z 0.5


def _many_terms(n: int, coefficient: str = "1e-5") -> str:
    return 'name = "many"\norder = 1\n' + "".join(
        f"[[terms]]\nm = 1\ncoefficient = {coefficient}\n" for _ in range(n))


DISPERSION_CASES = {
    # the issue: κ_* ≈ 1e308 gave limits ±0 (exit 0)
    "kappa_1e308": (jp_like(c="1e308"), "terms[0].coefficient", "outside"),
    "kappa_minus_1e308": (jp_like(c="-1e308"), "terms[0].coefficient", "outside"),
    "coefficient_just_above_bound": (jp_like(c="1000000.5"), "terms[0].coefficient", "outside"),
    "coefficient_inf": (jp_like(c="inf"), "terms[0].coefficient", "finite"),
    "coefficient_nan": (jp_like(c="nan"), "terms[0].coefficient", "finite"),
    "coefficient_1e999": (jp_like(c="1e999"), "terms[0].coefficient", "finite"),
    "coefficient_integer_400_digits": (jp_like(c="9" * 400), "terms[0].coefficient",
                                       "finite"),
    "coefficient_integer_1e30": (jp_like(c="1" + "0" * 30), "terms[0].coefficient", "outside"),
    "factor_1e300": ('name = "mycard"\norder = 1\n[parameters]\neta = 1.0\n[[terms]]\nm = 1\n'
                     'coefficient = { eta = 1e300 }\n', "terms[0].coefficient.eta", "outside"),
    "const_1e7": ('name = "mycard"\norder = 1\n[parameters]\neta = 1.0\n[[terms]]\nm = 1\n'
                  'coefficient = { eta = 1.0, const = 1e7 }\n', "terms[0].coefficient.const",
                  "outside"),
    "default_1e300": ('name = "mycard"\norder = 1\n[parameters]\neta = 1e300\n[[terms]]\nm = 1\n'
                      'coefficient = { eta = 1.0 }\n', "parameters.eta", "outside"),
    "too_many_parameters": ('name = "mycard"\norder = 1\n[parameters]\n'
                            + "".join(f"e{i} = 0.0\n" for i in range(101))
                            + "[[terms]]\nm = 1\ncoefficient = 1.0\n", "parameters",
                            "100 allowed"),
    # the issue: order 1000 gave ZeroDivisionError
    "order_1000": (jp_like(order=1000), "order", "<= 4"),
    "order_5": (jp_like(order=5), "order", "<= 4"),
    "order_0": (jp_like(order=0), "order", ">= 1"),
    "order_negative": (jp_like(order=-3), "order", ">= 1"),
    "order_huge_integer": (jp_like(order="1" + "0" * 30), "order", "<= 4"),
    "order_float": (jp_like(order="1.0"), "order", "integer"),
    "m_11": (jp_like(m=11), "terms[0].m", "<= 10"),
    "m_minus_11": (jp_like(m=-11), "terms[0].m", ">= -10"),
    "p_100": (jp_like(p=100), "terms[0].p", "<= 10"),
    "q_11": (jp_like(q=11), "terms[0].q", "<= 10"),
    "q_negative": (jp_like(q=-1), "terms[0].q", ">= 0"),
    "m_2_to_70": (jp_like(m=2**70), "terms[0].m", "<= 10"),
    "terms_1001": (_many_terms(1001), "terms", "1000 allowed"),
    "second_term_bad": (jp_like() + "[[terms]]\nm = 0\nq = 12\ncoefficient = 1.0\n",
                        "terms[1].q", "<= 10"),
    "not_toml_integer_5000_digits": (jp_like(c="9" * 5000), "<file>", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(DISPERSION_CASES))
def test_bad_dispersion_card_kappa(cli, tmp_path, case):
    """``bayeslag kappa`` with a card outside its bounds: one line naming the file and key."""
    text, key, word = DISPERSION_CASES[case]
    card = write(tmp_path, "mycard.toml", text)
    before = snapshot(tmp_path)
    cli("kappa", "--model", card, "--z", "0.5").error(2, "mycard.toml", f"'{key}'", word)
    assert_unchanged(before, tmp_path)


def test_twenty_thousand_terms_fail_fast(cli, tmp_path):
    """The issue: 20 001 terms made ``bayeslag kappa`` run for minutes; now refused at once."""
    card = write(tmp_path, "mycard.toml", _many_terms(20_001))
    before = snapshot(tmp_path)
    start = time.perf_counter()
    out = cli("kappa", "--model", card, "--z", "0.5")
    elapsed = time.perf_counter() - start
    out.error(2, "mycard.toml", "'terms'", "20001", "1000 allowed")
    assert elapsed < 2.0, elapsed
    assert_unchanged(before, tmp_path)


def test_kappa_out_of_range_at_the_redshift_used(cli, tmp_path):
    """Bounded exponents and coefficients, but κ_*(5) ≈ 3e31: refused at the redshift used,
    naming the dominant term."""
    text = jp_like() + "[[terms]]\nm = 10\np = 10\nq = 10\ncoefficient = 1e6\n"
    card = write(tmp_path, "mycard.toml", text)
    before = snapshot(tmp_path)
    cli("kappa", "--model", card, "--z", "5").error(2, "mycard.toml", "'terms[1].coefficient'",
                                                   "κ_*(z = 5)", "outside")
    assert_unchanged(before, tmp_path)


def test_kappa_out_of_range_through_a_parameter(cli, tmp_path):
    """A parameter value on the command line that makes κ_* absurd is refused, naming it."""
    text = ('name = "mycard"\norder = 1\n[parameters]\neta = 1.0\n[[terms]]\nm = 1\n'
            'coefficient = { eta = 1.0 }\n')
    card = write(tmp_path, "mycard.toml", text)
    cli("kappa", "--model", card, "--z", "0.5", "--param", "eta=1e300").error(
        2, "mycard.toml", "'terms[0].coefficient'", "eta = 1e+300", "outside")


def test_kappa_redshift_beyond_the_validated_range(cli, tmp_path):
    card = write(tmp_path, "mycard.toml", jp_like())
    cli("kappa", "--model", card, "--z", "25").error(2, "z = 25", "outside [0, 20]")


DEEP_CASES = {
    "array_10000": ("a = " + "[" * 10_000 + "]" * 10_000 + "\n", "'<file>'"),
    "inline_table_5000": ("a = " + "{ b = " * 5000 + "1" + " }" * 5000 + "\n", "'<file>'"),
    "table_header_10000": ("[" + ".".join(["a"] * 10_000) + "]\nx = 1\n", "'a'"),
    "dotted_key_10000": (".".join(["a"] * 10_000) + " = 1\n", "'a'"),
    "array_40": ("a = " + "[" * 40 + "]" * 40 + "\n", "'a'"),
}


@pytest.mark.parametrize("case", sorted(DEEP_CASES))
def test_deeply_nested_card(cli, tmp_path, case):
    """The issue: TOML nested 10 000 deep gave RecursionError; now 'nested too deeply'."""
    body, key = DEEP_CASES[case]
    # a key = value body goes first (a top-level key), a [table] header after the card
    card = write(tmp_path, "mycard.toml", jp_like() + body if body.startswith("[")
                 else body + jp_like())
    before = snapshot(tmp_path)
    cli("kappa", "--model", card, "--z", "0.5").error(2, "mycard.toml", key, "nested too deeply")
    assert_unchanged(before, tmp_path)


def test_deeply_nested_source_card(cli, tmp_path):
    card = write(tmp_path, "src.toml", GRB_CARD + "deep = " + "[" * 10_000 + "]" * 10_000 + "\n")
    cli("simulate", "--source", card, "--model", "JP", "--lag", "1", "--out",
        tmp_path / "sim.csv").error(2, "src.toml", "nested too deeply")
    assert not (tmp_path / "sim.csv").exists()


# ----------------------------------------------------------------------------------------------
# dispersion cards at a bound: accepted, and κ_* is right


def _kappa_out(outcome) -> float:
    return float(outcome.stdout.split()[-1])


@pytest.mark.parametrize(("text", "want"), [
    (jp_like(order=4), KAPPA_JP_05),                            # the largest order
    (jp_like(c="1e6"), 1e6 * KAPPA_JP_05),                      # the largest coefficient
    (jp_like(m=10, p=-10), KAPPA_SPAM_05),                      # m, p at their bounds: B_0 = 1
    (_many_terms(1000, "1e-3"), KAPPA_JP_05),                   # the most terms, Σ = B_1 = 1
], ids=["order_4", "coefficient_1e6", "m_p_at_bounds", "terms_1000"])
def test_card_at_a_bound_loads_and_gives_the_right_kappa(cli, tmp_path, text, want):
    card = write(tmp_path, "edge.toml", text)
    start = time.perf_counter()
    out = cli("kappa", "--model", card, "--z", "0.5").ok()
    assert time.perf_counter() - start < 10.0
    assert _kappa_out(out) == pytest.approx(want, rel=1e-9)


def test_card_with_q_10_at_z_20(cli, tmp_path):
    """q = 10 at the largest redshift: κ_* is finite and within the bound."""
    card = write(tmp_path, "edge.toml", jp_like(m=-3, q=10, c="1e-15"))
    out = cli("kappa", "--model", card, "--z", "20", "--json").ok()
    kappa = json.loads(out.stdout)["kappa_star"][0]
    want = 1e-15 * float(physics.term_integrals(np.asarray([20.0]), ((-3, 10),))[0, 0])
    assert math.isfinite(kappa) and abs(kappa) <= physics.KAPPA_MAX
    assert kappa == pytest.approx(want, rel=1e-12)


# ----------------------------------------------------------------------------------------------
# source cards: bayeslag simulate --source CARD.toml (nothing compiled before the check)


def _bg(i: int) -> str:
    return (f'\n[[backgrounds]]\nname = "bg{i}"\nfraction = 0.01\n[backgrounds.spectrum]\n'
            'kind = "power_law"\nindex = 2.0\n')


SOURCE_CASES = {
    # the issue: index 1e5 killed the process with a floating-point exception inside XLA
    "spectral_index_1e5": (replaced(GRB_CARD, "index = 1.6", "index = 1e5"),
                           "signal.spectrum.index", "outside [-10, 10]"),
    "spectral_index_minus_1e5": (replaced(GRB_CARD, "index = 1.6", "index = -1e5"),
                                 "signal.spectrum.index", "outside [-10, 10]"),
    "spectral_index_10_5": (replaced(GRB_CARD, "index = 1.6", "index = 10.5"),
                            "signal.spectrum.index", "outside"),
    "spectral_index_string": (replaced(GRB_CARD, "index = 1.6", 'index = "1e5"'),
                              "signal.spectrum.index", "expected a number"),
    "background_index_1e5": (replaced(MKN_CARD, "index = 2.7", "index = 1e5"),
                             "backgrounds[0].spectrum.index", "outside"),
    "decay_index_1e5": (replaced(GRB190_CARD, "index = 1.51", "index = 1e5"),
                        "signal.template.index", "outside"),
    # the issue: num_events = 1e12 raised OverflowError
    "num_events_1e12": (replaced(GRB_CARD, "num_events = 60", "num_events = 1000000000000"),
                        "num_events", "outside"),
    "num_events_float_1e12": (replaced(GRB_CARD, "num_events = 60", "num_events = 1e12"),
                              "num_events", "integer"),
    "num_events_above_bound": (replaced(GRB_CARD, "num_events = 60",
                                        "num_events = 100000001"), "num_events", "outside"),
    "num_events_zero": (replaced(GRB_CARD, "num_events = 60", "num_events = 0"), "num_events",
                        "positive"),
    "num_events_2_to_80": (replaced(GRB_CARD, "num_events = 60", f"num_events = {2**80}"),
                           "num_events", "outside"),
    "redshift_21": (replaced(GRB_CARD, "redshift = 0.903", "redshift = 21.0"), "redshift",
                    "outside [0, 20]"),
    "redshift_negative": (replaced(GRB_CARD, "redshift = 0.903", "redshift = -0.1"),
                          "redshift", ">= 0"),
    "redshift_nan": (replaced(GRB_CARD, "redshift = 0.903", "redshift = nan"), "redshift",
                     "finite"),
    "redshift_inf": (replaced(GRB_CARD, "redshift = 0.903", "redshift = inf"), "redshift",
                     "finite"),
    "t_max_equals_t_min": (replaced(GRB_CARD, "t_max = 1.45", "t_max = 0.5"), "window.t_max",
                           "t_max > t_min"),
    "t_max_inf": (replaced(GRB_CARD, "t_max = 1.45", "t_max = inf"), "window.t_max", "finite"),
    "t_min_1e13": (replaced(GRB_CARD, "t_min = 0.5", "t_min = -1e13"), "window.t_min",
                   "outside"),
    "window_below_float_resolution": (
        replaced(replaced(GRB_CARD, "t_min = 0.5", "t_min = 1e9"), "t_max = 1.45",
                 "t_max = 1000000000.0000001"), "window.t_max", "float64"),
    "e_min_zero": (replaced(GRB_CARD, "e_min = 1.0e-4", "e_min = 0.0"), "window.e_min",
                   "positive"),
    "e_min_1e-12": (replaced(GRB_CARD, "e_min = 1.0e-4", "e_min = 1e-12"), "window.e_min",
                    "outside"),
    "e_max_1e7": (replaced(GRB_CARD, "e_max = 0.031", "e_max = 1e7"), "window.e_max",
                  "outside"),
    "e_max_below_e_min": (replaced(GRB_CARD, "e_max = 0.031", "e_max = 1e-5"),
                          "window.e_max", "e_max > e_min"),
    "e_ref_at_e_max": (replaced(GRB_CARD, "e_ref = 0.0", "e_ref = 0.031"), "e_ref",
                       "outside"),
    "e_ref_negative": (replaced(GRB_CARD, "e_ref = 0.0", "e_ref = -1.0"), "e_ref", ">= 0"),
    "pulse_centre_outside_window": (replaced(GRB_CARD, "means = [0.80, 0.95]",
                                             "means = [0.80, 2.5]"), "signal.template.means[1]",
                                    "outside"),
    "pulse_width_1e-12": (replaced(GRB_CARD, "sigmas = [0.05, 0.15]", "sigmas = [1e-12, 0.15]"),
                          "signal.template.sigmas[0]", "outside"),
    "pulse_width_1e9": (replaced(GRB_CARD, "sigmas = [0.05, 0.15]", "sigmas = [0.05, 1e9]"),
                        "signal.template.sigmas[1]", "outside"),
    "pulse_width_zero": (replaced(GRB_CARD, "sigmas = [0.05, 0.15]", "sigmas = [0.0, 0.15]"),
                         "signal.template.sigmas[0]", "positive"),
    "amplitude_1e300": (replaced(GRB_CARD, "amplitudes = [1.0, 0.8]",
                                 "amplitudes = [1.0, 1e300]"), "signal.template.amplitudes[1]",
                        "outside"),
    "amplitude_negative": (replaced(GRB_CARD, "amplitudes = [1.0, 0.8]",
                                    "amplitudes = [1.0, -0.8]"),
                           "signal.template.amplitudes[1]", "positive"),
    "pulses_1001": (replaced(replaced(replaced(
        GRB_CARD, "means = [0.80, 0.95]", f"means = [{', '.join(['0.9'] * 1001)}]"),
        "sigmas = [0.05, 0.15]", f"sigmas = [{', '.join(['0.1'] * 1001)}]"),
        "amplitudes = [1.0, 0.8]", f"amplitudes = [{', '.join(['1.0'] * 1001)}]"),
        "signal.template.means", "1000 allowed"),
    "asymmetric_peak_outside": (replaced(PKS_CARD, "peaks = [700.0,", "peaks = [-700.0,"),
                                "signal.template.peaks[0]", "outside"),
    "decay_start_1e-9": (replaced(GRB190_CARD, "t_start = 6.0", "t_start = 1e-9"),
                         "signal.template.t_start", "outside"),
    "decay_start_after_window": (replaced(GRB190_CARD, "t_start = 6.0", "t_start = 5000.0"),
                                 "signal.template.t_start", "after the window ends"),
    "background_fraction_1_5": (replaced(MKN_CARD, "fraction = 0.855", "fraction = 1.5"),
                                "backgrounds[0].fraction", "[0, 1)"),
    "background_fraction_negative": (replaced(MKN_CARD, "fraction = 0.855", "fraction = -0.1"),
                                     "backgrounds[0].fraction", "[0, 1)"),
    "background_fractions_sum_1": (MKN_CARD + _bg(1).replace("0.01", "0.145"), "backgrounds",
                                   "sum to 1"),
    "backgrounds_17": (GRB_CARD + "".join(_bg(i) for i in range(17)), "backgrounds",
                       "16 allowed"),
    "cutoff_e_cut_tiny": (replaced(GRB_CARD, 'kind = "power_law"\nindex = 1.6',
                                   'kind = "power_law_cutoff"\nindex = 1.6\ne_cut = 1e-9'),
                          "signal.spectrum.e_cut", "outside"),
    "cutoff_keeps_no_events": (replaced(GRB_CARD, 'kind = "power_law"\nindex = 1.6',
                                        'kind = "power_law_cutoff"\nindex = -10.0\n'
                                        'e_cut = 1e-4'), "signal.spectrum.e_cut", "keeps only"),
    "table_height_1e300": (replaced(GRB_CARD, 'kind = "gaussians"\nmeans = [0.80, 0.95]         '
                                    '# s\nsigmas = [0.05, 0.15]        # s\namplitudes = [1.0, '
                                    '0.8]      # peak heights',
                                    'kind = "tabulated"\nedges = [0.5, 1.0, 1.45]\n'
                                    'heights = [1.0, 1e300]'),
                           "signal.template.heights[1]", "outside"),
    "table_edge_1e13": (replaced(GRB_CARD, 'kind = "gaussians"\nmeans = [0.80, 0.95]         '
                                 '# s\nsigmas = [0.05, 0.15]        # s\namplitudes = [1.0, '
                                 '0.8]      # peak heights',
                                 'kind = "tabulated"\nedges = [0.5, 1.0, 1e13]\n'
                                 'heights = [1.0, 1.0]'),
                        "signal.template.edges[2]", "outside"),
}


@pytest.mark.parametrize("case", sorted(SOURCE_CASES))
def test_bad_source_card_simulate(cli, tmp_path, case):
    """``bayeslag simulate --source CARD.toml`` with a card outside its bounds: one clear line."""
    text, key, word = SOURCE_CASES[case]
    card = write(tmp_path, "src.toml", text)
    before = snapshot(tmp_path)
    cli("simulate", "--source", card, "--model", "JP", "--lag", "1", "--out",
        tmp_path / "sim.csv").error(2, "src.toml", f"'{key}'", word)
    assert_unchanged(before, tmp_path)
    assert not (tmp_path / "sim.csv").exists()


def test_source_card_at_the_bounds_loads(tmp_path):
    """A source card at its bounds (index ±10, z = 20, widest window, widths at both ends)
    loads; the values are kept as written."""
    text = replaced(GRB_CARD, "index = 1.6", "index = -10.0")
    text = replaced(text, "redshift = 0.903", "redshift = 20.0")
    text = replaced(text, "num_events = 60", "num_events = 100000000")
    text = replaced(text, "e_min = 1.0e-4", "e_min = 1e-9")
    text = replaced(text, "e_max = 0.031", "e_max = 1e6")
    lo, hi = (f * (1.45 - 0.5) for f in WIDTH_RANGE)
    text = replaced(text, "sigmas = [0.05, 0.15]", f"sigmas = [{lo!r}, {hi!r}]")
    text = replaced(text, "means = [0.80, 0.95]", "means = [0.5, 1.45]")
    card = sources.load_file(write(tmp_path, "edge.toml", text))
    assert card.spectrum.index == -10.0 and card.redshift == 20.0
    assert card.num_events == 10**8 and card.template.sigmas == (lo, hi)
    kappa = physics.check_kappa(cards.load("JP"), card.redshift, source=card.name)
    assert kappa == pytest.approx(float(physics.kappa_star(20.0, cards.load("JP"))), rel=1e-12)


def test_builtin_source_cards_still_load(cli):
    """The built-in source cards are inside every bound (``bayeslag sources``)."""
    out = cli("sources", "--json").ok()
    # the paper's four, the GRB 090510 card built from the LAT photons (issue 13) and the
    # MAGIC Crab pulsar (issue 17)
    assert len(json.loads(out.stdout)["sources"]) == 6


# ----------------------------------------------------------------------------------------------
# limits: the κ_* ≈ 1e308 (exit 0 with limits ±0) and a bad source card


def test_limits_kappa_1e308(cli, tmp_path, events):
    card = write(tmp_path, "mycard.toml", jp_like(c="1e308"))
    before = snapshot(tmp_path)
    cli("limits", "--model", card, "--events", events, "--source", "grb090510_lat").error(
        2, "mycard.toml", "'terms[0].coefficient'", "outside")
    assert_unchanged(before, tmp_path)


def test_limits_order_1000(cli, tmp_path, events):
    card = write(tmp_path, "mycard.toml", jp_like(order=1000))
    cli("limits", "--model", card, "--events", events, "--source", "grb090510_lat").error(
        2, "mycard.toml", "'order'", "<= 4")


def test_limits_spectral_index_1e5(cli, tmp_path, events):
    src = write(tmp_path, "src.toml", replaced(GRB_CARD, "index = 1.6", "index = 1e5"))
    before = snapshot(tmp_path)
    cli("limits", "--model", "JP", "--events", events, "--source", src).error(
        2, "src.toml", "'signal.spectrum.index'", "outside")
    assert_unchanged(before, tmp_path)


def test_simulate_with_bad_dispersion_card(cli, tmp_path):
    card = write(tmp_path, "mycard.toml", jp_like(m=50))
    cli("simulate", "--source", "grb090510_lat", "--model", card, "--lag", "1", "--out",
        tmp_path / "sim.csv").error(2, "mycard.toml", "'terms[0].m'")
    assert not (tmp_path / "sim.csv").exists()


# ----------------------------------------------------------------------------------------------
# prior files: bayeslag fit --prior FILE (refused before the model is built or sampled)


LAMBDA_OK = '[lambda]\ndist = "uniform"\nlow = -100.0\nhigh = 100.0\n'

PRIOR_CASES = {
    "low_nan": ('[lambda]\ndist = "uniform"\nlow = nan\nhigh = 1.0\n', "lambda.low", "finite"),
    "low_inf": ('[lambda]\ndist = "uniform"\nlow = -inf\nhigh = 1.0\n', "lambda.low", "finite"),
    "loc_inf": ('[lambda]\ndist = "normal"\nloc = inf\nscale = 1.0\n', "lambda.loc", "finite"),
    "low_equals_high": ('[lambda]\ndist = "uniform"\nlow = 1.0\nhigh = 1.0\n', "lambda.high",
                        "high > low"),
    "low_above_high": ('[lambda]\ndist = "uniform"\nlow = 2.0\nhigh = -2.0\n', "lambda.high",
                       "high > low"),
    "width_overflows": ('[lambda]\ndist = "uniform"\nlow = -1e308\nhigh = 1e308\n',
                        "lambda.high", "overflows"),
    "unknown_distribution": ('[lambda]\ndist = "cauchy"\nloc = 0.0\nscale = 1.0\n', "lambda",
                             "unknown distribution"),
    "unknown_parameter": ('[lambda]\ndist = "normal"\nloc = 0.0\nsigma = 1.0\n',
                          "lambda.sigma", "unknown parameter"),
    "missing_dist": ('[lambda]\nloc = 0.0\nscale = 1.0\n', "lambda.dist", "missing"),
    "unknown_table": (LAMBDA_OK + '[priors]\nx = 1\n', "priors", "unknown table"),
    "unknown_source": (LAMBDA_OK + '[nuisance.nosuch_source]\n"spectrum.index" = 2.0\n',
                       "nuisance.nosuch_source", "not part of this fit"),
    "unknown_nuisance_field": (LAMBDA_OK + '[nuisance.grb090510_lat]\n"spectrum.colour" = 2.0\n',
                               "nuisance.grb090510_lat.spectrum.colour", "no nuisance field"),
    "unknown_card_parameter": (LAMBDA_OK + '[parameters]\neta9 = 1.0\n', "parameters.eta9",
                               "no parameter"),
    "scale_zero": ('[lambda]\ndist = "normal"\nloc = 0.0\nscale = 0.0\n', "lambda.scale",
                   "scale > 0"),
    "truncated_normal_low_nan": ('[lambda]\ndist = "truncated_normal"\nloc = 0.0\nscale = 1.0\n'
                                 'low = nan\n', "lambda.low", "-inf"),
    "truncated_normal_far_away": ('[lambda]\ndist = "truncated_normal"\nloc = 0.0\n'
                                  'scale = 1.0\nlow = 100.0\nhigh = 200.0\n', "lambda.low",
                                  "underflows"),
    "lambda_scale_1e-5_GeV": ('[lambda]\ndist = "loguniform_scale"\nLambda_min_GeV = 1e-5\n'
                              'Lambda_max_GeV = 1e19\n', "lambda.Lambda_min_GeV", "outside"),
    "lambda_scale_1e50_GeV": ('[lambda]\ndist = "loguniform_scale"\nLambda_min_GeV = 1e10\n'
                              'Lambda_max_GeV = 1e50\n', "lambda.Lambda_max_GeV", "outside"),
    "loc_integer_400_digits": (f'[lambda]\ndist = "normal"\nloc = {"9" * 400}\nscale = 1.0\n',
                               "lambda.loc", "finite"),
    "beta_a_zero": (LAMBDA_OK + '[nuisance.grb090510_lat]\n"spectrum.index" = '
                    '{ dist = "beta", a = 0.0, b = 1.0 }\n',
                    "nuisance.grb090510_lat.spectrum.index.a", "a > 0"),
    "vector_lengths_differ": (LAMBDA_OK + '[nuisance.grb090510_lat]\n"template.means" = '
                              '{ dist = "truncated_normal", loc = [0.8, 0.95], scale = 0.02, '
                              'low = [0.5, 0.5, 0.5] }\n',
                              "nuisance.grb090510_lat.template.means.low", "expected 2 values"),
    "title_not_a_string": ('title = 5\n' + LAMBDA_OK, "title", "string"),
    "nested_too_deeply": (LAMBDA_OK + "[nuisance." + ".".join(["a"] * 200) + "]\nx = 1.0\n",
                          "nuisance", "nested too deeply"),
    "array_nested_10000": (LAMBDA_OK + "x = " + "[" * 10_000 + "]" * 10_000 + "\n", "<file>",
                           "nested too deeply"),
    "not_toml": ('[lambda\ndist = "normal"\n', "<file>", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(PRIOR_CASES))
def test_bad_prior_file_fit(cli, tmp_path, events, case):
    """``bayeslag fit --prior FILE`` with a bad prior file: one line naming the file and key."""
    text, key, word = PRIOR_CASES[case]
    prior = write(tmp_path, "myprior.toml", text)
    before = snapshot(tmp_path)
    cli("fit", "--events", events, "--source", "grb090510_lat", "--model", "JP", "--prior",
        prior, "--out", tmp_path / "fit", "--num-warmup", "1", "--num-samples", "2",
        "--num-chains", "2", "--no-progress", "--no-dashboard").error(
        2, "myprior.toml", f"'{key}'", word)
    assert_unchanged(before, tmp_path)
    assert not (tmp_path / "fit").exists()


def test_prior_at_its_bounds_parses(tmp_path):
    """A prior file at its bounds (Λ = 1 and 1e40 GeV, truncation 30 scales away) parses."""
    path = write(tmp_path, "edge.toml", '[lambda]\ndist = "loguniform_scale"\n'
                 'Lambda_min_GeV = 1.0\nLambda_max_GeV = 1e40\n'
                 '[nuisance.grb090510_lat]\n"spectrum.index" = { dist = "truncated_normal", '
                 'loc = 0.0, scale = 1.0, low = 30.0, high = inf }\n')
    cfg = priors.load_priors(path)
    assert cfg.lam.params == {"Lambda_min_GeV": 1.0, "Lambda_max_GeV": 1e40}
    assert cfg.nuisance["grb090510_lat"]["spectrum.index"].params["low"] == 30.0


# ----------------------------------------------------------------------------------------------
# Hypothesis: random TOML documents and random mutations of valid cards


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_value(v) -> str:
    """TOML text of a value (inline tables and arrays; floats as Python writes them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k, ensure_ascii=False)


def toml_document(d: dict) -> str:
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in d.items())


_KEYS = ["name", "title", "order", "terms", "m", "p", "q", "coefficient", "parameters", "const",
         "eta", "redshift", "num_events", "window", "t_min", "t_max", "e_min", "e_max", "signal",
         "template", "spectrum", "kind", "index", "e_cut", "means", "sigmas", "amplitudes",
         "backgrounds", "fraction", "lambda", "dist", "low", "high", "loc", "scale", "nuisance",
         "e_ref", "t_start", "edges", "heights", "peaks", "sigma_rise", "sigma_decay"]
_key = st.sampled_from(_KEYS) | st.text(st.characters(codec="utf-8", categories=["L", "N"]),
                                        min_size=1, max_size=6)
_scalar = (st.integers(min_value=-(2**70), max_value=2**70)
           | st.integers(min_value=-3, max_value=12)
           | st.floats(allow_nan=True, allow_infinity=True)
           | st.sampled_from([0.0, 1.0, -1.0, 1e5, 1e308, -1e308, 1e-300, 0.5, 20.0, 1e12])
           | st.booleans()
           | st.sampled_from(["gaussians", "power_law", "power_law_cutoff", "tabulated",
                               "power_law_decay", "asymmetric_gaussians", "uniform", "normal",
                               "JP", "x", "__import__('os')"])
           | st.text(st.characters(codec="utf-8", categories=["L", "N", "P", "Zs"]),
                     max_size=8))
_values = st.recursive(_scalar, lambda inner: st.lists(inner, max_size=4)
                       | st.dictionaries(_key, inner, max_size=4), max_leaves=20)
_documents = st.dictionaries(_key, _values, max_size=8)
#: Numbers near the valid ranges, so that many mutated cards stay valid and reach the numerics.
_plausible = (st.floats(min_value=-30.0, max_value=30.0) | st.integers(min_value=-12, max_value=12)
              | st.floats(min_value=1e-6, max_value=2.0))

_SETTINGS = settings(max_examples=50, deadline=None,
                     suppress_health_check=[HealthCheck.too_slow])


def _load_or_card_error(loader, text: str):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "random.toml"
        path.write_text(text, encoding="utf-8")
        try:
            return loader(path)
        except CardError as exc:
            assert "random.toml" in str(exc)
            return None


def _dispersion_checked(path):
    card = cards.load_file(path)
    physics.check_kappa(card, [0.0, 0.5, 20.0])
    return card


@_SETTINGS
@given(doc=_documents)
def test_random_documents_as_dispersion_cards(doc):
    """A random TOML document read as a dispersion card: a valid card or a CardError."""
    card = _load_or_card_error(_dispersion_checked, toml_document(doc))
    assert card is None or isinstance(card, cards.DispersionCard)


@_SETTINGS
@given(doc=_documents)
def test_random_documents_as_source_cards(doc):
    card = _load_or_card_error(sources.load_file, toml_document(doc))
    assert card is None or isinstance(card, sources.SourceCard)


@_SETTINGS
@given(doc=_documents)
def test_random_documents_as_prior_files(doc):
    cfg = _load_or_card_error(priors.load_priors, toml_document(doc))
    assert cfg is None or isinstance(cfg, priors.PriorConfig)


def _paths(d, prefix=()):
    """Every (path to a value) of a nested dict/list document."""
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        out.append((*prefix, k))
        if isinstance(v, dict | list) and v:
            out.extend(_paths(v, (*prefix, k)))
    return out


def _mutate(doc, path, value):
    target = doc
    for k in path[:-1]:
        target = target[k]
    target[path[-1]] = value


_DSR = {"name": "DSRx", "order": 1, "parameters": {"eta1": 0.0, "eta2": 0.0, "eta3": 1.0},
        "terms": [{"m": 1, "coefficient": {"eta1": 1.0}},
                  {"m": 0, "q": 1, "coefficient": {"eta2": 2.0, "eta3": 4.0}},
                  {"m": -1, "q": 2, "coefficient": {"eta2": -1.0, "eta3": -6.0}},
                  {"m": -2, "p": 1, "q": 3, "coefficient": 4.0}]}
_SOURCE = {"name": "src", "redshift": 0.903, "num_events": 60, "e_ref": 0.0,
           "window": {"t_min": 0.5, "t_max": 1.45, "e_min": 1e-4, "e_max": 0.031},
           "signal": {"template": {"kind": "gaussians", "means": [0.8, 0.95],
                                   "sigmas": [0.05, 0.15], "amplitudes": [1.0, 0.8]},
                      "spectrum": {"kind": "power_law_cutoff", "index": 1.6, "e_cut": 0.01}},
           "backgrounds": [{"name": "b", "fraction": 0.1,
                            "spectrum": {"kind": "power_law", "index": 2.0}}]}

_PRIORS = {"lambda": {"dist": "truncated_normal", "loc": 0.0, "scale": 1.0, "low": -1.0},
           "parameters": {"eta3": {"dist": "normal", "loc": 1.0, "scale": 0.5}, "eta1": 0.0},
           "nuisance": {"src": {"spectrum.index": {"dist": "beta", "a": 2.0, "b": 3.0},
                                "template.means": {"dist": "uniform", "low": [0.1, 0.2],
                                                   "high": [0.5, 0.6]}}}}


@_SETTINGS
@given(data=st.data())
def test_mutated_valid_cards(data):
    """One value of a valid dispersion card, source card or prior file replaced by a random
    value (or a random key added): a valid object or a CardError, never another exception."""
    base, loader = data.draw(st.sampled_from([(_DSR, _dispersion_checked),
                                              (_SOURCE, sources.load_file),
                                              (_PRIORS, priors.load_priors)]))
    doc = json.loads(json.dumps(base))
    for _ in range(data.draw(st.integers(1, 3))):
        if data.draw(st.booleans()):
            path = data.draw(st.sampled_from(_paths(doc)))
        else:
            parent = data.draw(st.sampled_from([(), *[p for p in _paths(doc) if isinstance(
                _get(doc, p), dict)]]))
            path = (*parent, data.draw(_key))
        _mutate(doc, path, data.draw(_plausible | _values))
    out = _load_or_card_error(loader, toml_document(doc))
    assert out is None or isinstance(out, cards.DispersionCard | sources.SourceCard
                                     | priors.PriorConfig)


def _get(doc, path):
    for k in path:
        doc = doc[k]
    return doc
