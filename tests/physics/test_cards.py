"""Tests of bayeslag.cards: the built-in dispersion cards, user cards, bad cards, parameters,
and that a non-editable install (a wheel) finds the built-in cards."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings

import bayeslag
from bayeslag import cards, physics
from bayeslag.cards import CardError, DispersionCard, Term

from conftest import REPO_ROOT

EXPECTED_CARDS = ("JP", "kappa_poincare", "RekaP", "SpaM", "CInd", "DSR1", "DSR2", "DSR", "mixed",
                  "JP2", "SpaM2")

# ----------------------------------------------------------------------------------------------
# built-in cards


def test_available_lists_the_builtin_cards():
    """available() lists at least the cards of PHYSICS.md's table, each once."""
    names = cards.available()
    assert set(EXPECTED_CARDS) <= set(names)
    assert len(names) == len(set(names))
    assert bayeslag.available() == names


@pytest.mark.parametrize("name", cards.available())
def test_every_builtin_card_parses(name):
    """Each built-in card loads into a DispersionCard with an order, terms and references."""
    card = cards.load(name)
    assert isinstance(card, DispersionCard)
    assert card.name == name
    assert isinstance(card.order, int)
    assert card.order >= 1
    assert card.terms
    assert all(isinstance(t, Term) for t in card.terms)
    assert card.references
    assert all(isinstance(r, str) and r.strip() for r in card.references)
    assert card.title
    assert len(card.defaults) == len(card.parameters)
    assert Path(card.path).is_file()


@pytest.mark.parametrize(("name", "order"), [("JP", 1), ("SpaM", 1), ("RekaP", 1), ("CInd", 1),
                                             ("DSR1", 1), ("DSR2", 1), ("kappa_poincare", 1),
                                             ("DSR", 1), ("mixed", 1), ("JP2", 2), ("SpaM2", 2)])
def test_builtin_orders(name, order):
    """Orders I of PHYSICS.md's table: the quadratic JP and SpaM have I = 2, the rest I = 1."""
    assert cards.load(name).order == order


@pytest.mark.parametrize(("name", "b_m"), [
    ("JP", {1: (1, 0, 0)}),
    ("kappa_poincare", {-1: (1, 2, 0)}),
    ("RekaP", {-1: (1, 0, 0)}),
    ("SpaM", {0: (1, 0, 0)}),
    ("CInd", {1: (1, 0, 0), -1: (-1, 0, 0)}),
    ("DSR1", {0: (4, 0, 1), -1: (-6, 0, 2), -2: (4, 0, 3), -3: (-1, 0, 4)}),
    ("DSR2", {0: (-4, 0, 1), -1: (14, 0, 2), -2: (-12, 0, 3), -3: (3, 0, 4)}),
    ("JP2", {2: (1, 0, 0)}),
    ("SpaM2", {0: (1, 0, 0)}),
])
def test_builtin_b_m_match_physics_table(name, b_m):
    """Non-zero B_m of PHYSICS.md's table as m → (coefficient, p, q); DSR1/DSR2 from the family
    formulas B_0 = 2(η2+2η3)HI, B_-1 = −(η2+6η3)HI², B_-2 = 4η3 HI³, B_-3 = −η3 HI⁴."""
    card = cards.load(name)
    got = {t.m: (c, t.p, t.q) for t, c in zip(card.terms, card.term_coefficients(), strict=True)}
    assert len(got) == len(card.terms)
    assert got == b_m


def test_cards_are_frozen_and_hashable():
    """Cards and their terms are frozen dataclasses usable as static jit arguments / dict keys."""
    card = cards.load("DSR")
    with pytest.raises(dataclasses.FrozenInstanceError):
        card.order = 2  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        card.terms[0].m = 3  # type: ignore[misc]
    table = {cards.load(n): n for n in cards.available()}
    assert len(table) == len(cards.available())
    assert table[cards.load("DSR")] == "DSR"
    assert hash(card) == hash(cards.load("DSR"))


@pytest.mark.parametrize(("query", "name"), [("jp", "JP"), ("JP", "JP"), ("spam", "SpaM"),
                                             ("SPAM2", "SpaM2"), ("dsr2", "DSR2"),
                                             ("Kappa_Poincare", "kappa_poincare"),
                                             ("kP", "kappa_poincare"),
                                             ("kappa-poincare", "kappa_poincare"),
                                             ("MIXED", "mixed")])
def test_load_is_case_insensitive(query, name):
    """load() matches names and aliases regardless of case."""
    assert cards.load(query) == cards.load(name)
    assert cards.load(query).name == name


def test_load_unknown_name_lists_available():
    """An unknown name raises KeyError naming it and listing the available cards (DESIGN.md)."""
    with pytest.raises(KeyError) as exc:
        cards.load("nope")
    msg = str(exc.value)
    assert "nope" in msg
    for name in cards.available():
        assert name in msg


def test_load_passes_a_card_through():
    """load(card) returns the card itself (functions accept names or cards)."""
    card = cards.load("JP")
    assert cards.load(card) is card


# ----------------------------------------------------------------------------------------------
# user cards

USER_CARD = """\
name = "myJP"
title = "A user card"
order = 1
references = ["a test"]

[parameters]
alpha = 2.0

[[terms]]
m = 1
coefficient = { alpha = 0.5 }
"""


def test_load_user_card_by_path(tmp_path):
    """A card written anywhere loads by Path, by str path and by load_file, like a built-in."""
    path = tmp_path / "my_card.toml"
    path.write_text(USER_CARD)
    card = cards.load(path)
    assert card == cards.load(str(path)) == cards.load_file(path)
    assert card.name == "myJP"
    assert card.order == 1
    assert card.parameters == ("alpha",)
    assert card.defaults == (2.0,)
    assert card.references == ("a test",)
    np.testing.assert_array_equal(card.term_coefficients(), [1.0])
    # coefficient 0.5·α = 1 at the default: the JP integrand, so κ equals JP's
    z = jnp.asarray([0.1, 1.0])
    np.testing.assert_allclose(np.asarray(physics.kappa_star(z, card)),
                               np.asarray(physics.kappa_star(z, cards.load("JP"))), rtol=1e-14)


@pytest.mark.parametrize("name", ["CInd", "mixed"])
def test_copy_of_builtin_card_by_path_is_equal(tmp_path, name):
    """A copy of a built-in card file loaded by path is the same model: all fields but the path
    are equal and κ_* is identical."""
    builtin = cards.load(name)
    path = tmp_path / f"copy_of_{name}.toml"
    shutil.copy(builtin.path, path)
    copy = cards.load(path)
    assert copy.path != builtin.path
    assert dataclasses.replace(copy, path=builtin.path) == builtin
    z = jnp.asarray([0.034, 0.4245, 2.0])
    np.testing.assert_array_equal(np.asarray(physics.kappa_star(z, copy)),
                                  np.asarray(physics.kappa_star(z, builtin)))


def test_load_missing_file(tmp_path):
    """A path that does not exist raises FileNotFoundError naming it."""
    path = tmp_path / "absent.toml"
    with pytest.raises(FileNotFoundError, match=r"absent\.toml"):
        cards.load(path)


# ----------------------------------------------------------------------------------------------
# bad cards: one test per kind, CardError (a ValueError) naming the file and the key


def _write(tmp_path: Path, text: str | bytes) -> Path:
    path = tmp_path / "bad_card.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def _assert_card_error(tmp_path: Path, text: str | bytes, key: str, *fragments: str) -> str:
    path = _write(tmp_path, text)
    with pytest.raises(CardError) as exc:
        cards.load(path)
    err = exc.value
    msg = str(err)
    resolved = str(path.resolve())
    assert resolved in msg
    assert f"'{key}'" in msg
    assert err.key == key
    assert err.path == resolved
    for fragment in fragments:
        assert fragment in msg
    return msg


def test_card_error_is_a_value_error():
    assert issubclass(CardError, ValueError)
    assert bayeslag.CardError is CardError


def test_bad_card_unknown_top_level_key(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\ncolour = "red"\n[[terms]]\nm = 1\n'
                       'coefficient = 1.0\n', "colour", "unknown key", "order")


def test_bad_card_unknown_key_in_term(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[[terms]]\nm = 1\nr = 2\n'
                       'coefficient = 1.0\n', "terms[0].r", "unknown key", "coefficient")


def test_bad_card_unknown_key_in_second_term(tmp_path):
    """The index of the offending term is named."""
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[[terms]]\nm = 1\ncoefficient = 1.0\n'
                       '[[terms]]\nm = 0\ncoef = 1.0\n', "terms[1].coef", "unknown key")


def test_bad_card_missing_order(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\n[[terms]]\nm = 1\ncoefficient = 1.0\n', "order",
                       "missing")


def test_bad_card_missing_coefficient(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[[terms]]\nm = 1\n',
                       "terms[0].coefficient", "missing")


@pytest.mark.parametrize("value", ["1.5", '"1"', "1.0", "true"])
def test_bad_card_non_integer_m(tmp_path, value):
    _assert_card_error(tmp_path, f'name = "x"\norder = 1\n[[terms]]\nm = {value}\n'
                       'coefficient = 1.0\n', "terms[0].m", "integer")


def test_bad_card_non_integer_p(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[[terms]]\nm = 1\np = 0.5\n'
                       'coefficient = 1.0\n', "terms[0].p", "integer")


def test_bad_card_unknown_parameter_in_coefficient(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[parameters]\neta1 = 0.0\n'
                       '[[terms]]\nm = 1\ncoefficient = { eta9 = 1.0 }\n',
                       "terms[0].coefficient.eta9", "unknown parameter", "eta1")


@pytest.mark.parametrize("value", ['"one"', "1.0", "true"])
def test_bad_card_order_wrong_type(tmp_path, value):
    _assert_card_error(tmp_path, f'name = "x"\norder = {value}\n[[terms]]\nm = 1\n'
                       'coefficient = 1.0\n', "order", "integer")


def test_bad_card_order_zero(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 0\n[[terms]]\nm = 1\ncoefficient = 1.0\n',
                       "order", ">= 1")


@pytest.mark.parametrize("value", ["true", "[1.0]", "nan", "inf", '"1.0"'])
def test_bad_card_coefficient_wrong_type(tmp_path, value):
    _assert_card_error(tmp_path, f'name = "x"\norder = 1\n[[terms]]\nm = 1\n'
                       f'coefficient = {value}\n', "terms[0].coefficient", "expected")


def test_bad_card_coefficient_factor_wrong_type(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[parameters]\neta = 1.0\n[[terms]]\n'
                       'm = 1\ncoefficient = { eta = false }\n', "terms[0].coefficient.eta",
                       "number")


@pytest.mark.parametrize("code", ["__import__('os').system('x')", "eval('1')", "2**10",
                                  "lambda: 1", "os.system"])
def test_bad_card_code_like_coefficient(tmp_path, code):
    """Cards are data: a string that looks like code is refused, never evaluated (DESIGN.md)."""
    _assert_card_error(tmp_path, f'name = "x"\norder = 1\n[[terms]]\nm = 1\n'
                       f'coefficient = "{code}"\n', "terms[0].coefficient", "looks like code")


def test_bad_card_code_like_parameter_default(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[parameters]\n'
                       'eta = "__import__(\'os\').getcwd()"\n[[terms]]\nm = 1\n'
                       'coefficient = { eta = 1.0 }\n', "parameters.eta", "looks like code")


def test_bad_card_invalid_toml(tmp_path):
    msg = _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[[terms]\nm = 1\n', "<file>",
                             "not valid TOML")
    assert "line 3" in msg  # tomllib's position of the error is passed on


def test_bad_card_not_utf8(tmp_path):
    """A card that is not UTF-8 is not valid TOML: it too must fail as a CardError naming the file
    (not as a bare UnicodeDecodeError without the file)."""
    _assert_card_error(tmp_path, b'name = "x"\norder = 1\n# caf\xe9\n[[terms]]\nm = 1\n'
                       b'coefficient = 1.0\n', "<file>", "not valid TOML")


@pytest.mark.parametrize("terms", ["terms = []", 'terms = "JP"', "[terms]\nm = 1"])
def test_bad_card_empty_or_non_array_terms(tmp_path, terms):
    _assert_card_error(tmp_path, f'name = "x"\norder = 1\n{terms}\n', "terms", "non-empty")


def test_bad_card_term_not_a_table(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\nterms = [1, 2]\n', "terms[0]", "table")


def test_bad_card_negative_q(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[[terms]]\nm = 0\nq = -1\n'
                       'coefficient = 1.0\n', "terms[0].q", "q >= 0")


def test_bad_card_empty_coefficient_table(tmp_path):
    _assert_card_error(tmp_path, 'name = "x"\norder = 1\n[[terms]]\nm = 0\ncoefficient = {}\n',
                       "terms[0].coefficient", "empty")


@pytest.mark.parametrize(("block", "key"), [("[parameters]\nconst = 1.0", "parameters.const"),
                                            ('[parameters]\n"eta-1" = 1.0', "parameters.eta-1"),
                                            ("parameters = 3", "parameters")])
def test_bad_card_bad_parameters(tmp_path, block, key):
    _assert_card_error(tmp_path, f'name = "x"\norder = 1\n{block}\n[[terms]]\nm = 0\n'
                       'coefficient = 1.0\n', key)


@pytest.mark.parametrize(("line", "key"), [("references = 5", "references"),
                                           ('aliases = "kP"', "aliases"),
                                           ("description = 5", "description"),
                                           ("title = 1", "title")])
def test_bad_card_wrong_type_metadata(tmp_path, line, key):
    _assert_card_error(tmp_path, f'name = "x"\norder = 1\n{line}\n[[terms]]\nm = 0\n'
                       'coefficient = 1.0\n', key)


@pytest.mark.parametrize("name", ['"__import__(os)"', '"1JP"', "3"])
def test_bad_card_bad_name(tmp_path, name):
    _assert_card_error(tmp_path, f'name = {name}\norder = 1\n[[terms]]\nm = 0\n'
                       'coefficient = 1.0\n', "name")


# ----------------------------------------------------------------------------------------------
# bounds (issue 12): order, terms, exponents, coefficients; κ_* where a card meets a source


def _card_text(order=1, m=1, p=0, q=0, c="1.0", extra=""):
    return (f'name = "x"\norder = {order}\n{extra}[[terms]]\nm = {m}\np = {p}\nq = {q}\n'
            f"coefficient = {c}\n")


@pytest.mark.parametrize(("kwargs", "key", "fragment"), [
    ({"order": 5}, "order", "<= 4"),
    ({"order": 1000}, "order", "<= 4"),
    ({"m": 11}, "terms[0].m", "<= 10"),
    ({"m": -11}, "terms[0].m", ">= -10"),
    ({"p": 11}, "terms[0].p", "<= 10"),
    ({"q": 11}, "terms[0].q", "<= 10"),
    ({"c": "1e308"}, "terms[0].coefficient", "outside [-1e+06, 1e+06]"),
    ({"c": "-1000000.000001"}, "terms[0].coefficient", "outside"),
    ({"c": "9" * 400}, "terms[0].coefficient", "finite"),
    ({"c": "{ eta = 1e7 }", "extra": "[parameters]\neta = 1.0\n"}, "terms[0].coefficient.eta",
     "outside"),
    ({"c": "{ eta = 1.0 }", "extra": "[parameters]\neta = -2e6\n"}, "parameters.eta",
     "outside"),
])
def test_bad_card_outside_bounds(tmp_path, kwargs, key, fragment):
    _assert_card_error(tmp_path, _card_text(**kwargs), key, fragment)


def test_bad_card_too_many_terms_and_parameters(tmp_path):
    many = 'name = "x"\norder = 1\n' + "[[terms]]\nm = 1\ncoefficient = 1.0\n" * 1001
    _assert_card_error(tmp_path, many, "terms", "1001", "1000 allowed")
    params = "[parameters]\n" + "".join(f"e{i} = 0.0\n" for i in range(101))
    _assert_card_error(tmp_path, _card_text(extra=params), "parameters", "100 allowed")


def test_card_exactly_at_the_bounds(tmp_path):
    """order 4, |m|, |p| = 10, q = 10, coefficient ±1e6 and 1000 terms are accepted."""
    text = (_card_text(order=4, m=10, p=-10, c="1e6")
            + "[[terms]]\nm = -10\np = 10\nq = 10\ncoefficient = -1e6\n"
            + "[[terms]]\nm = 1\ncoefficient = 0.5\n" * (cards.MAX_TERMS - 2))
    card = cards.load_file(_write(tmp_path, text))
    assert card.order == 4 and len(card.terms) == cards.MAX_TERMS
    assert card.exponents[:3] == ((0, 0), (0, 10), (1, 0))


def test_bounds_are_stated():
    assert cards.ORDER_RANGE == (1, 4) and cards.MAX_TERMS == 1000
    assert cards.POWER_RANGE == (-10, 10) and cards.HI_POWER_RANGE == (0, 10)
    assert cards.COEFFICIENT_MAX == 1e6 and cards.MAX_PARAMETERS == 100
    for name in cards.available():  # every built-in card is well inside them
        card = cards.load(name)
        assert card.order <= 2 and len(card.terms) <= 5
        assert np.all(np.abs(card.coefficient_matrix()) <= 14.0)


def test_reduced_sums_terms_with_the_same_integrand():
    """Terms sharing (power of 1+z, power of HI) share one integral: the reduced matrix sums
    their rows, and κ_* equals the sum over the full list of terms."""
    terms = (Term(m=1, p=0, q=0, constant=0.25), Term(m=0, p=1, q=0, constant=0.5),
             Term(m=-1, p=0, q=0, constant=2.0), Term(m=1, p=0, q=0, constant=0.25))
    card = DispersionCard(name="dup", title="dup", order=1, terms=terms)
    exps, matrix = card.reduced()
    assert exps == ((1, 0), (-1, 0))
    np.testing.assert_array_equal(matrix, [[1.0], [2.0]])
    z = np.asarray([0.1, 0.9, 3.0])
    full = np.asarray(physics.term_integrals(z, card.exponents)) @ card.term_coefficients()
    want = (np.asarray(physics.kappa_star(z, cards.load("JP")))
            + 2.0 * np.asarray(physics.kappa_star(z, cards.load("RekaP"))))
    np.testing.assert_allclose(np.asarray(physics.kappa_star(z, card)), full, rtol=1e-14)
    np.testing.assert_allclose(full, want, rtol=1e-14)
    builtin = cards.load("DSR")  # distinct pairs: the matrix itself
    np.testing.assert_array_equal(builtin.reduced()[1], builtin.coefficient_matrix())


def test_kappa_cost_is_linear_in_the_number_of_terms():
    """20 001 terms (built in code, beyond the file bound) cost no more than a few distinct
    integrals: κ_* of 20 001 copies of B_1 = 1e-5 is 0.20001 κ_JP, in well under a second."""
    import time

    card = DispersionCard(name="many", title="many", order=1,
                          terms=(Term(m=1, p=0, q=0, constant=1e-5),) * 20_001)
    z = np.asarray([0.5])
    physics.kappa_star(z, cards.load("JP")).block_until_ready()  # warm the op cache
    start = time.perf_counter()
    value = float(physics.kappa_star(z, card)[0])
    assert time.perf_counter() - start < 1.0
    assert value == pytest.approx(0.20001 * float(physics.kappa_star(0.5, cards.load("JP"))),
                                  rel=1e-12)


def test_check_kappa_refuses_absurd_values_at_the_redshift_used(tmp_path):
    """κ_*(5) ≈ 3e31 of a card inside every static bound is refused where it is used, naming
    the dominant term; --param values are checked too; check_kappa returns κ_* otherwise."""
    path = _write(tmp_path, _card_text() + "[[terms]]\nm = 10\np = 10\nq = 10\n"
                  "coefficient = 1e6\n")
    card = cards.load_file(path)
    np.testing.assert_allclose(physics.check_kappa(card, [0.0, 1e-3]),
                               np.asarray(physics.kappa_star(np.asarray([0.0, 1e-3]), card)),
                               rtol=1e-12)
    for call in (lambda: physics.check_kappa(card, 5.0, source="far"),
                 lambda: physics.kappa_star(5.0, card),
                 lambda: physics.kappa_basis(np.asarray([5.0]), card)):
        with pytest.raises(CardError, match=r"key 'terms\[1\]\.coefficient': κ_\*\(z = 5\)") as e:
            call()
        assert str(path) in str(e.value) and "outside [-1e+08, 1e+08]" in str(e.value)
    dsr = cards.load("DSR")
    with pytest.raises(CardError, match=r"eta3 = 1e\+300"):
        physics.kappa_star(0.5, dsr, {"eta3": 1e300})
    with pytest.raises(ValueError, match=r"z = 21 .* outside \[0, 20\]"):
        physics.check_kappa(dsr, [0.5, 21.0])
    with pytest.raises(ValueError, match=r"z = nan"):
        physics.check_kappa(dsr, float("nan"))


def test_check_kappa_nonzero_for_analyses_that_divide():
    """nonzero=True refuses |κ_*| < KAPPA_MIN (κ_* = 0 at z = 0, or a card of zeros)."""
    jp = cards.load("JP")
    assert physics.check_kappa(jp, 0.0) == 0.0
    with pytest.raises(CardError, match=r"key 'terms': κ_\*\(z = 0\) = 0 .*predicts no lag"):
        physics.check_kappa(jp, [0.5, 0.0], nonzero=True, source="here")
    assert physics.check_kappa(jp, 2e-9, nonzero=True) == pytest.approx(2e-9, rel=1e-6)


def test_kappa_checks_skip_traced_inputs():
    """Under jit/grad the check cannot see values and is skipped (the card's static bounds
    still hold); the jitted result equals the eager one."""
    card = cards.load("DSR2")
    z = jnp.asarray([0.1, 0.5, 2.0])
    eager = np.asarray(physics.kappa_star(z, card))
    jitted = np.asarray(jax.jit(physics.kappa_star, static_argnames=("card",))(z, card))
    np.testing.assert_allclose(jitted, eager, rtol=1e-14)
    assert np.isfinite(float(jax.grad(lambda zz: physics.kappa_star(zz, card))(0.5)))


# ----------------------------------------------------------------------------------------------
# parameters


def test_parameter_vector_defaults_and_mapping():
    """parameter_vector: defaults when None, a mapping fills missing names with defaults, a
    sequence is taken in the card's order."""
    card = cards.load("DSR")
    assert card.parameters == ("eta1", "eta2", "eta3")
    np.testing.assert_array_equal(card.parameter_vector(), [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(card.parameter_vector({"eta2": 4.0}), [0.0, 4.0, 1.0])
    np.testing.assert_array_equal(card.parameter_vector((1.0, 2.0, 3.0)), [1.0, 2.0, 3.0])
    assert cards.load("JP").parameter_vector().shape == (0,)


def test_parameter_vector_unknown_name_raises_keyerror():
    """An unknown parameter name raises KeyError naming the card's parameters."""
    card = cards.load("DSR")
    with pytest.raises(KeyError) as exc:
        card.parameter_vector({"eta4": 1.0})
    msg = str(exc.value)
    assert "eta4" in msg
    for p in card.parameters:
        assert p in msg
    with pytest.raises(KeyError, match="eta4"):
        card.with_parameters(eta4=1.0)
    with pytest.raises(KeyError, match=r"\(none\)"):
        cards.load("JP").with_parameters(eta1=1.0)
    with pytest.raises(KeyError, match="eta1"):
        # eval_shape: the parameter check runs at trace time, no need to integrate
        jax.eval_shape(lambda: physics.kappa_star(0.5, card, {"eta4": 1.0}))


def test_parameter_vector_wrong_length():
    with pytest.raises(ValueError, match="3 parameter values"):
        cards.load("DSR").parameter_vector((1.0, 2.0))


def test_with_parameters_changes_defaults_only():
    """with_parameters returns a new card with new defaults; the original is unchanged."""
    card = cards.load("DSR")
    new = card.with_parameters(eta2=4.0, eta3=-3.0)
    assert new.defaults == (0.0, 4.0, -3.0)
    assert card.defaults == (0.0, 0.0, 1.0)
    assert new != card
    assert new.terms == card.terms
    np.testing.assert_array_equal(new.term_coefficients(), card.term_coefficients((0, 4, -3)))


def test_term_coefficients_dsr2_and_mixed_match_their_cards():
    """DSR family at (0, 4, −3) has DSR2's terms; mixed at its defaults has CInd's (two
    independent card files)."""
    dsr, dsr2 = cards.load("DSR"), cards.load("DSR2")
    keep = dsr.term_coefficients((0.0, 4.0, -3.0)) != 0
    np.testing.assert_array_equal(dsr.term_coefficients((0.0, 4.0, -3.0))[keep],
                                  dsr2.term_coefficients())
    assert tuple(np.asarray(dsr.exponents)[keep].tolist()) == tuple(map(list, dsr2.exponents))
    mixed, cind = cards.load("mixed"), cards.load("CInd")
    np.testing.assert_array_equal(mixed.term_coefficients(), cind.term_coefficients())
    assert mixed.exponents == cind.exponents


@settings(max_examples=50, deadline=None)
@given(eta=st.tuples(*[st.floats(-100, 100, allow_nan=False)] * 3))
def test_dsr_term_coefficients_follow_physics_table(eta):
    """DSR family (PHYSICS.md): B_1 = η1, B_0 = 2(η2+2η3)HI, B_-1 = −(η2+6η3)HI²,
    B_-2 = 4η3 HI³, B_-3 = −η3 HI⁴, as (power of 1+z, power of HI) = (m, q)."""
    eta1, eta2, eta3 = eta
    card = cards.load("DSR")
    assert card.exponents == ((1, 0), (0, 1), (-1, 2), (-2, 3), (-3, 4))
    want = [eta1, 2 * (eta2 + 2 * eta3), -(eta2 + 6 * eta3), 4 * eta3, -eta3]
    # a 5×4 matrix product of small integers with η: round-off relative to |η|
    np.testing.assert_allclose(card.term_coefficients(eta), want, rtol=1e-14,
                               atol=1e-13 * (1 + max(map(abs, eta))))
    np.testing.assert_allclose(card.term_coefficients(dict(zip(card.parameters, eta,
                                                               strict=True))), want,
                               rtol=1e-14, atol=1e-13 * (1 + max(map(abs, eta))))


def test_coefficient_matrix_and_b_m_text():
    """coefficient_matrix: terms = A @ [1, θ]; b_m_text renders B_m (CInd: 'B_1 = 1; B_-1 = -1')."""
    mixed = cards.load("mixed")
    np.testing.assert_array_equal(mixed.coefficient_matrix(), [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    assert cards.load("CInd").b_m_text() == "B_1 = 1; B_-1 = -1"
    assert "HI^4" in cards.load("DSR1").b_m_text()
    assert cards.load("JP").needs_hi is False
    assert cards.load("DSR2").needs_hi is True


# ----------------------------------------------------------------------------------------------
# a non-editable install


def test_wheel_ships_and_finds_builtin_cards(tmp_path):
    """A wheel built from the checkout carries the cards (bayeslag/_builtin_models/dispersion)
    and, imported from the unzipped wheel outside the checkout, lists and loads them from
    there (pyproject.toml force-include; cards.builtin_dirs)."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "--quiet", "-w", str(wheel_dir), str(REPO_ROOT)], check=True, timeout=300,
                   capture_output=True)
    (wheel,) = wheel_dir.glob("bayeslag-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        for card in EXPECTED_CARDS:
            assert f"bayeslag/_builtin_models/dispersion/{card}.toml" in names
        site = tmp_path / "site"
        zf.extractall(site)
    code = ("import bayeslag, bayeslag.cards as c; print(bayeslag.__file__); "
            "print(','.join(bayeslag.available())); print(bayeslag.load('DSR2').path)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    run = tmp_path / "elsewhere"
    run.mkdir()
    out = subprocess.run([sys.executable, "-c", code], cwd=run, env=env, capture_output=True,
                         text=True, check=True, timeout=120)
    init_file, listed, dsr2_path = out.stdout.strip().splitlines()
    assert Path(init_file).resolve().is_relative_to(site.resolve())
    assert set(EXPECTED_CARDS) <= set(listed.split(","))
    assert Path(dsr2_path).resolve().is_relative_to(
        (site / "bayeslag" / "_builtin_models" / "dispersion").resolve())
