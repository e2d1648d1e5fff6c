"""Dispersion-model cards: TOML files under ``models/dispersion`` parsed into frozen dataclasses.

A card is data, never code. It holds the order ``I`` of the modified dispersion relation and a
list of terms; each term adds ``coefficient × (1+z)^p × HI(z)^q`` to the coefficient function
``B_m`` of the paper (arXiv:2412.16048, eq. MDRpertGen2), so that the light-distance function is

    κ_*(z) = ∫_0^z Σ_terms coefficient · (1+z')^(m+p) · HI(z')^q / E(z') dz'

(PHYSICS.md). A coefficient is a number or a linear combination of the card's named parameters
(plus an optional constant), e.g. ``coefficient = { eta2 = 2.0, eta3 = 4.0 }``.

Bounds (checked when a card is read; a violation is a :class:`CardError` naming the file and
the key):

* ``order`` I in [1, 4] (:data:`ORDER_RANGE`): the paper's models are I = 1 and 2; up to I = 4
  E^I, Λ^I and λ = 1/(H0 Λ^I) stay inside float64 for every energy a source card allows;
* at most 1000 ``[[terms]]`` (:data:`MAX_TERMS`) and 100 ``[parameters]``
  (:data:`MAX_PARAMETERS`): the built-in cards have at most 5 terms and 3 parameters;
* ``m`` and ``p`` in [-10, 10], ``q`` in [0, 10] (:data:`POWER_RANGE`, :data:`HI_POWER_RANGE`):
  the paper's models use m in [-3, 1] and q ≤ 4; with these bounds (1+z)^(m+p) HI^q stays
  below 1e46 for z ≤ 20, so κ_* of any card is a finite number;
* every coefficient, factor and parameter default within ±1e6 (:data:`COEFFICIENT_MAX`): the
  B_m of the published models are O(1) numbers; 1e6 leaves six orders of magnitude.

Where a card meets a source, :func:`bayeslag.physics.check_kappa` checks κ_* itself at the
redshifts used.

Example card::

    name = "JP"
    title = "Jacob & Piran"
    order = 1
    references = ["T. Jacob and T. Piran, JCAP 01 (2008) 031, arXiv:0712.2170"]

    [[terms]]
    m = 1
    coefficient = 1.0
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal import registry
from bayeslag._internal.toml import (
    CardError,
    as_float,
    check_keys,
    check_range,
    get_int,
    get_references,
    get_str,
    read_toml,
)

__all__ = [
    "COEFFICIENT_MAX",
    "HI_POWER_RANGE",
    "MAX_PARAMETERS",
    "MAX_TERMS",
    "ORDER_RANGE",
    "PAPER_MODELS",
    "POWER_RANGE",
    "CardError",
    "DispersionCard",
    "Term",
    "available",
    "builtin_dirs",
    "load",
    "load_file",
]

#: The six lag-redshift cards the paper compares (its Figs. 1-4), in its order.
PAPER_MODELS = ("JP", "SpaM", "RekaP", "CInd", "DSR1", "DSR2")

_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_CARD_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-.]*$")
_CONST_KEY = "const"

#: Allowed orders I of the MDR (inclusive): I = 1, 2 in the paper; E^I and Λ^I stay finite to 4.
ORDER_RANGE = (1, 4)
#: Most ``[[terms]]`` a card may have (the built-in cards have at most 5).
MAX_TERMS = 1000
#: Most ``[parameters]`` a card may have (the built-in cards have at most 3).
MAX_PARAMETERS = 100
#: Allowed m (index of B_m) and p (power of 1+z inside B_m), inclusive.
POWER_RANGE = (-10, 10)
#: Allowed q (power of HI(z)), inclusive.
HI_POWER_RANGE = (0, 10)
#: Largest |coefficient|, |factor| and |parameter default| of a card.
COEFFICIENT_MAX = 1e6

_TOP_KEYS = {"name", "title", "order", "references", "description", "parameters", "terms",
             "aliases", "paper_label"}
_TERM_KEYS = {"m", "p", "q", "coefficient", "note"}


@dataclass(frozen=True)
class Term:
    """One term of a card: ``(constant + Σ_j factor_j θ_j) × (1+z)^p × HI(z)^q`` added to B_m.

    Attributes
    ----------
    m, p, q : int
        Index of B_m, power of (1+z) inside B_m, power of HI(z) = E(z)·∫_0^z dz'/E(z').
    constant : float
        Numeric part of the coefficient.
    linear : tuple of (str, float)
        Parameter names and their factors in the coefficient.
    """

    m: int
    p: int
    q: int
    constant: float
    linear: tuple[tuple[str, float], ...] = ()

    @property
    def power(self) -> int:
        """Power of (1+z) in the integrand: m from (1+z)^m of eq. kappaB, plus p from B_m."""
        return self.m + self.p


@dataclass(frozen=True)
class DispersionCard:
    """A lag-redshift model: the order I and the terms of its B_m (frozen, hashable).

    Attributes
    ----------
    name : str
        Short name used on the command line (``JP``, ``DSR2``, ...).
    order : int
        Order I of the MDR in 1/Λ (1 linear, 2 quadratic).
    parameters : tuple of str
        Names of the card's free coefficients (empty for fixed models).
    defaults : tuple of float
        Default values of the parameters, used when none are given.
    terms : tuple of Term
    """

    name: str
    title: str
    order: int
    terms: tuple[Term, ...]
    parameters: tuple[str, ...] = ()
    defaults: tuple[float, ...] = ()
    references: tuple[str, ...] = ()
    description: str = ""
    aliases: tuple[str, ...] = ()
    paper_label: str = ""
    path: str = ""

    @property
    def num_parameters(self) -> int:
        """Number of the card's free coefficients, ``len(parameters)``."""
        return len(self.parameters)

    @property
    def exponents(self) -> tuple[tuple[int, int], ...]:
        """Static structure of the integrand: (power of 1+z, power of HI) for each term."""
        return tuple((t.power, t.q) for t in self.terms)

    def reduced(self) -> tuple[tuple[tuple[int, int], ...], np.ndarray]:
        """The distinct integrand structures and the coefficient matrix summed over them.

        Terms with the same (power of 1+z, power of HI) share one integral, so κ_* costs one
        quadrature per distinct pair (at most 21 × 11 of them within the card bounds) however
        many terms a card has.

        Returns
        -------
        exponents : tuple of (int, int)
            The distinct pairs of :attr:`exponents`, in the order they first appear.
        matrix : array (len(exponents), 1 + num_parameters)
            Rows of :meth:`coefficient_matrix` summed per pair (the same matrix when every
            pair is distinct, as in all built-in cards).
        """
        return _reduced(self)

    @property
    def needs_hi(self) -> bool:
        """Whether any term carries a power of HI(z) (some q ≠ 0)."""
        return any(t.q != 0 for t in self.terms)

    def coefficient_matrix(self) -> np.ndarray:
        """Matrix A (num_terms × (1 + num_parameters)): term coefficients = A @ [1, θ]."""
        a = np.zeros((len(self.terms), 1 + self.num_parameters))
        index = {p: i + 1 for i, p in enumerate(self.parameters)}
        for k, term in enumerate(self.terms):
            a[k, 0] = term.constant
            for pname, factor in term.linear:
                a[k, index[pname]] += factor
        return a

    def parameter_vector(self, params: Mapping[str, float] | Sequence[float] | None = None
                         ) -> np.ndarray:
        """The parameter values θ as an array in the card's order (defaults where not given)."""
        if params is None:
            return np.asarray(self.defaults, dtype=np.float64)
        if isinstance(params, Mapping):
            unknown = sorted(set(params) - set(self.parameters))
            if unknown:
                raise KeyError(
                    f"card '{self.name}' has no parameter(s) {', '.join(unknown)}; "
                    f"its parameters are: {', '.join(self.parameters) or '(none)'}")
            return np.asarray([float(params.get(p, d)) for p, d in
                               zip(self.parameters, self.defaults, strict=True)])
        vec = np.asarray(params, dtype=np.float64).reshape(-1)
        if vec.shape != (self.num_parameters,):
            raise ValueError(f"card '{self.name}' expects {self.num_parameters} parameter values "
                             f"({', '.join(self.parameters)}), got {vec.shape[0]}")
        return vec

    def term_coefficients(self, params: Mapping[str, float] | Sequence[float] | None = None
                          ) -> np.ndarray:
        """Numeric coefficient of each term at the given (or default) parameter values."""
        theta = self.parameter_vector(params)
        return self.coefficient_matrix() @ np.concatenate([[1.0], theta])

    def with_parameters(self, **values: float) -> DispersionCard:
        """A copy of the card whose default parameter values are replaced by ``values``."""
        theta = self.parameter_vector(values)
        return _replace(self, defaults=tuple(float(v) for v in theta))

    def b_m_text(self) -> str:
        """Human-readable B_m, e.g. ``B_1 = 1; B_-1 = -1`` (for tables)."""
        parts: dict[int, list[str]] = {}
        for t in self.terms:
            pieces = []
            if t.constant != 0 or not t.linear:
                pieces.append(_fmt(t.constant))
            for pname, factor in t.linear:
                mag = "" if abs(factor) == 1 else f"{_fmt(abs(factor))}·"
                sign = "-" if factor < 0 else "+"
                pieces.append(f"{sign}{mag}{pname}")
            c = " ".join(pieces).lstrip("+")
            c = c.replace(" +", " + ").replace(" -", " - ")
            factors = [f"({c})" if len(pieces) > 1 else c]
            if t.p:
                factors.append(f"(1+z)^{t.p}")
            if t.q:
                factors.append("HI" if t.q == 1 else f"HI^{t.q}")
            parts.setdefault(t.m, []).append("·".join(factors))
        return "; ".join(f"B_{m} = " + " + ".join(v) for m, v in parts.items())


def _fmt(x: float) -> str:
    return f"{x:g}"


@functools.lru_cache(maxsize=256)
def _reduced(card: DispersionCard) -> tuple[tuple[tuple[int, int], ...], np.ndarray]:
    full = card.coefficient_matrix()
    exps = card.exponents
    position: dict[tuple[int, int], int] = {}
    for e in exps:
        position.setdefault(e, len(position))
    if len(position) == len(exps):
        matrix = full
    else:
        matrix = np.zeros((len(position), full.shape[1]))
        np.add.at(matrix, np.asarray([position[e] for e in exps]), full)
    matrix.setflags(write=False)
    return tuple(position), matrix


def _replace(card: DispersionCard, **changes: Any) -> DispersionCard:
    from dataclasses import replace

    return replace(card, **changes)


# ----------------------------------------------------------------------------------------------
# parsing


def _coefficient_number(path: Path, value: Any, key: str) -> float:
    return check_range(path, key, as_float(path, value, key), -COEFFICIENT_MAX, COEFFICIENT_MAX,
                       "coefficients of B_m are O(1) numbers in every published model")


def _parse_coefficient(path: Path, value: Any, key: str, parameters: tuple[str, ...]
                       ) -> tuple[float, tuple[tuple[str, float], ...]]:
    if isinstance(value, dict):
        constant = 0.0
        linear: list[tuple[str, float]] = []
        if not value:
            raise CardError(path, key, "empty coefficient table; give a number or "
                            "{ parameter = factor, ... }")
        for pname, factor in value.items():
            f = _coefficient_number(path, factor, f"{key}.{pname}")
            if pname == _CONST_KEY:
                constant += f
            elif pname in parameters:
                linear.append((pname, f))
            else:
                raise CardError(path, f"{key}.{pname}",
                                f"unknown parameter '{pname}' in coefficient; the card's "
                                f"[parameters] are: {', '.join(parameters) or '(none)'} "
                                f"(and '{_CONST_KEY}' for a constant part)")
        return constant, tuple(linear)
    return _coefficient_number(path, value, key), ()


def _get_bounded_int(path: Path, table: dict[str, Any], key: str, where: str,
                     bounds: tuple[int, int], what: str, default: int | None = None) -> int:
    value = get_int(path, table, key, where, default=default)
    lo, hi = bounds
    if not lo <= value <= hi:
        raise CardError(path, f"{where}{key}", f"expected {key if key != 'order' else 'order I'} "
                        f">= {lo} and <= {hi} ({what}), got {value}")
    return value


def _parse_dispersion(path: Path, data: dict[str, Any]) -> DispersionCard:
    check_keys(path, data, "", _TOP_KEYS, {"name", "order", "terms"})
    name = get_str(path, data, "name")
    if not _CARD_NAME.match(name):
        raise CardError(path, "name", f"card name {name!r} must start with a letter and "
                        "contain only letters, digits, '_', '-' and '.'")
    order = _get_bounded_int(path, data, "order", "", ORDER_RANGE,
                             "an integer; the paper's models have I = 1 or 2")

    raw_params = data.get("parameters", {})
    if not isinstance(raw_params, dict):
        raise CardError(path, "parameters",
                        "expected a table of parameter names and default values")
    if len(raw_params) > MAX_PARAMETERS:
        raise CardError(path, "parameters", f"{len(raw_params)} parameters is more than the "
                        f"{MAX_PARAMETERS} allowed")
    params: list[str] = []
    defaults: list[float] = []
    for pname, default in raw_params.items():
        if not _IDENT.match(pname) or pname == _CONST_KEY:
            raise CardError(path, f"parameters.{pname}",
                            f"parameter names must be identifiers other than '{_CONST_KEY}'")
        params.append(pname)
        defaults.append(_coefficient_number(path, default, f"parameters.{pname}"))
    parameters = tuple(params)

    raw_terms = data["terms"]
    if not isinstance(raw_terms, list) or not raw_terms:
        raise CardError(path, "terms", "expected a non-empty array of tables [[terms]]")
    if len(raw_terms) > MAX_TERMS:
        raise CardError(path, "terms", f"{len(raw_terms)} [[terms]] is more than the "
                        f"{MAX_TERMS} allowed (the built-in cards have at most 5)")
    terms = []
    for i, raw in enumerate(raw_terms):
        where = f"terms[{i}]."
        if not isinstance(raw, dict):
            raise CardError(path, f"terms[{i}]", "expected a table with keys m, p, q, coefficient")
        check_keys(path, raw, where, _TERM_KEYS, {"m", "coefficient"})
        m = _get_bounded_int(path, raw, "m", where, POWER_RANGE, "the index of B_m")
        p = _get_bounded_int(path, raw, "p", where, POWER_RANGE, "the power of 1+z in B_m",
                             default=0)
        q = _get_bounded_int(path, raw, "q", where, HI_POWER_RANGE, "the power of HI(z)",
                             default=0)
        constant, linear = _parse_coefficient(path, raw["coefficient"], f"{where}coefficient",
                                              parameters)
        if "note" in raw:
            get_str(path, raw, "note", where)
        terms.append(Term(m=m, p=p, q=q, constant=constant, linear=linear))

    aliases = data.get("aliases", [])
    if not isinstance(aliases, list) or not all(isinstance(a, str) for a in aliases):
        raise CardError(path, "aliases", "expected a list of strings")
    return DispersionCard(
        name=name,
        title=get_str(path, data, "title", default=name),
        order=order,
        terms=tuple(terms),
        parameters=parameters,
        defaults=tuple(defaults),
        references=get_references(path, data),
        description=get_str(path, data, "description", default=""),
        aliases=tuple(aliases),
        paper_label=get_str(path, data, "paper_label", default=""),
        path=str(path),
    )


def load_file(path: str | Path) -> DispersionCard:
    """Parse and validate one dispersion card file (anywhere on disk)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"dispersion card file not found: {path}")
    return _parse_dispersion(path, read_toml(path))


# ----------------------------------------------------------------------------------------------
# built-in registry (bayeslag._internal.registry)


def builtin_dirs(kind: str) -> list[Path]:
    """Folders holding the built-in cards of one kind (``dispersion`` or ``sources``)."""
    return registry.builtin_dirs(kind)


def available() -> list[str]:
    """Names of the built-in dispersion cards, in a stable order (sorted by file name)."""
    return registry.canonical_names("dispersion")


@functools.cache
def _load_cached(path: str) -> DispersionCard:
    return load_file(path)


def load(name: str | Path) -> DispersionCard:
    """Load a dispersion card by built-in name (case-insensitive) or by file path.

    Raises
    ------
    KeyError
        For an unknown name; the message lists the available names.
    CardError
        For a malformed card; the message names the file and the key.
    """
    if isinstance(name, DispersionCard):
        return name
    return _load_cached(registry.resolve("dispersion", name))
