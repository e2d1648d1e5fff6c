"""Priors as data: named distributions from a small TOML file or a command-line spec.

Nothing is evaluated: a prior is a distribution name from a fixed list and its numeric
parameters. Errors name the file (or the command-line option) and the key.

Distributions (parameter names in brackets; vector parameters allowed for vector sites):

=====================  ======================================  =====================
``dist``               parameters                              support
=====================  ======================================  =====================
``uniform``            ``low``, ``high``                       [low, high]
``normal``             ``loc``, ``scale``                      ℝ
``truncated_normal``   ``loc``, ``scale``, ``low``?, ``high``? [low, high]
``lognormal``          ``loc``, ``scale`` (of log x)           (0, ∞)
``loguniform``         ``low``, ``high`` (0 < low < high)      [low, high]
``halfnormal``         ``scale``                               [0, ∞)
``beta``               ``a``, ``b``                            [0, 1]
``fixed``              ``value``                               {value} (not sampled)
``loguniform_scale``   ``Lambda_min_GeV``, ``Lambda_max_GeV``  λ only, see below
=====================  ======================================  =====================

``loguniform_scale`` is a prior on the physical scale Λ, the quantity common to all cards:
log Λ uniform on [log Λ_min, log Λ_max] and the sign of λ = ±1/(H0 Λ^I) + or − with
probability 1/2 each. Its density in λ is

    p(λ) = 1 / (2 · I ln(Λ_max/Λ_min) · |λ|)   for λ(Λ_max) ≤ |λ| ≤ λ(Λ_min),

zero in the gap |λ| < λ(Λ_max) around 0 and beyond λ(Λ_min). How the model samples it (the
sign is marginalised exactly) is described in :mod:`bayeslag.numpyro_models`.

Prior file layout (every table optional)::

    [lambda]                      # prior on λ [s TeV^-I]
    dist = "normal"
    loc = 0.0
    scale = 50.0

    [parameters]                  # the dispersion card's own parameters (η1.., D_s, C_v)
    eta3 = { dist = "normal", loc = 1.0, scale = 0.5 }
    eta1 = 0.0                    # a bare number: fixed at that value

    [nuisance.grb090510_lat]      # per source, named fields of its card
    "spectrum.index" = { dist = "normal", loc = 1.6, scale = 0.1 }
    "template.means" = { dist = "normal", loc = [0.80, 0.95], scale = 0.02 }

    [nuisance.mkn501_magic2005.backgrounds.baseline.fraction]   # nested tables work too
    dist = "beta"
    a = 85.5
    b = 14.5

    [intrinsic]                   # source-intrinsic lags (README: "Intrinsic lags")
    mode = "hierarchical"         # "none" (default), "per-source" or "hierarchical"
    [intrinsic.tau]               # per-source mode: τ_S priors [s TeV^-I, source frame]
    grb090510_lat = { dist = "normal", loc = 0.0, scale = 2.0 }
    [intrinsic.classes]           # hierarchical mode: class of a source (default: its card's)
    grb090510_lat_data = "grb"
    [intrinsic.population.grb]    # hyperpriors of a class: τ_S = mean + scale · ε_S
    mean = { dist = "normal", loc = 0.0, scale = 2.0 }
    scale = { dist = "halfnormal", scale = 2.0 }

    [template.grb090510_lat_data] # the emission profile of a source, sampled
    kind = "flexible"             # "card" (default), "sampled" or "flexible"
    num_basis = 24                # flexible: Gaussian basis functions over the window
    length_scale = { dist = "lognormal", loc = -2.0, scale = 0.5 }   # [s], of the GP
    amplitude = { dist = "halfnormal", scale = 2.0 }                 # GP sd of log heights

Parameters not named keep their card values (card defaults for the dispersion parameters).
Which nuisance fields each source has is listed by
:func:`bayeslag.numpyro_models.nuisance_fields`.

Checks (a :class:`PriorError`, a :class:`~bayeslag.CardError`, naming the file or option and
the key): every parameter a finite number (``truncated_normal`` bounds may be −inf/+inf, never
NaN), scales, ``a`` and ``b`` > 0, high > low with high − low finite, a ``truncated_normal``
interval within 30 scales of ``loc`` (:data:`TRUNCATION_SCALES`: farther out its mass
underflows), ``Lambda_min_GeV`` and ``Lambda_max_GeV`` in [1, 1e40] GeV
(:data:`LAMBDA_SCALE_RANGE`: λ = 1/(H0 Λ^I) stays finite and non-zero for every allowed order
I ≤ 4), vectors of at most :data:`MAX_VECTOR` values, string metadata, unknown tables,
distributions and parameters, and nesting (``bayeslag._internal.toml.MAX_DEPTH``). Unknown
card parameters, sources and nuisance fields are refused by
:func:`bayeslag.numpyro_models.build_model`, which knows the card and the sources.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.toml import MAX_DEPTH, CardError, read_toml

__all__ = [
    "DISTRIBUTIONS",
    "INTRINSIC_MODES",
    "INTRINSIC_PARAMETERISATIONS",
    "LAMBDA_SCALE_RANGE",
    "MAX_VECTOR",
    "SOURCE_CLASSES",
    "TEMPLATE_KINDS",
    "TRUNCATION_SCALES",
    "IntrinsicConfig",
    "Prior",
    "PriorConfig",
    "PriorError",
    "TemplateConfig",
    "load_priors",
    "parse_lambda_prior",
    "parse_priors",
]


class PriorError(CardError):
    """A malformed prior: the message names the file (or option) and the key."""


#: Distribution name → (required parameters, optional parameters with defaults).
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], dict[str, float]]] = {
    "uniform": (("low", "high"), {}),
    "normal": (("loc", "scale"), {}),
    "truncated_normal": (("loc", "scale"), {"low": -math.inf, "high": math.inf}),
    "lognormal": (("loc", "scale"), {}),
    "loguniform": (("low", "high"), {}),
    "halfnormal": (("scale",), {}),
    "beta": (("a", "b"), {}),
    "fixed": (("value",), {}),
    "loguniform_scale": (("Lambda_min_GeV", "Lambda_max_GeV"), {}),
}
_ALIASES = {"loguniform-scale": "loguniform_scale", "truncated-normal": "truncated_normal",
            "half_normal": "halfnormal", "log_normal": "lognormal", "log_uniform": "loguniform",
            "delta": "fixed"}
_LAMBDA_ONLY = {"loguniform_scale"}

#: Allowed Λ [GeV] of a ``loguniform_scale`` prior (inclusive): lag analyses probe 1e9 to
#: 1e21 GeV; λ = 1/(H0 Λ^I) stays finite and non-zero over [1, 1e40] GeV for I ≤ 4.
LAMBDA_SCALE_RANGE = (1.0, 1e40)
#: A ``truncated_normal`` interval must come within this many scales of ``loc``.
TRUNCATION_SCALES = 30.0
#: Most values of a vector parameter (the most pulses a source card may have).
MAX_VECTOR = 1000


def _canonical_kind(kind: str) -> str:
    return _ALIASES.get(kind, kind)


@dataclass(frozen=True)
class Prior:
    """One named prior distribution with numeric parameters (data, never code).

    Attributes
    ----------
    kind : str
        A key of :data:`DISTRIBUTIONS`.
    params : dict of str → float or tuple of float
        Its parameters; tuples for vector-valued sites (broadcast against the site's length).
    origin : str
        Where it was defined: the prior file or the command-line option (for messages).
    key : str
        Its key there (``lambda``, ``parameters.eta3``, ...).
    """

    kind: str
    params: dict[str, Any] = field(default_factory=dict, hash=False)
    origin: str = "<prior>"
    key: str = ""

    def __post_init__(self) -> None:
        kind = _canonical_kind(self.kind)
        if kind not in DISTRIBUTIONS:
            raise PriorError(*self._loc(), f"unknown distribution {self.kind!r}; expected one "
                             f"of {', '.join(DISTRIBUTIONS)}")
        object.__setattr__(self, "kind", kind)
        required, optional = DISTRIBUTIONS[kind]
        unknown = sorted(set(self.params) - set(required) - set(optional))
        if unknown:
            raise PriorError(*self._loc(unknown[0]), f"unknown parameter for {kind}; its "
                             f"parameters are {', '.join((*required, *optional))}")
        missing = [p for p in required if p not in self.params]
        if missing:
            raise PriorError(*self._loc(missing[0]), f"missing parameter of {kind} (needs "
                             f"{', '.join(required)})")
        params = {**optional, **self.params}
        for name, value in params.items():
            params[name] = _as_number_or_vector(value, self._loc(name))
        object.__setattr__(self, "params", params)
        self._validate()

    # -- helpers -------------------------------------------------------------------------
    def _loc(self, key: str | None = None) -> tuple[str, str]:
        full = ".".join(k for k in (self.key, key) if k)
        return self.origin, full or "<prior>"

    def _arr(self, name: str) -> np.ndarray:
        return np.asarray(self.params[name], dtype=np.float64)

    def _validate(self) -> None:
        p = {k: self._arr(k) for k in self.params}
        k = self.kind

        def bad(name: str, msg: str) -> PriorError:
            return PriorError(*self._loc(name), msg)

        required, optional = DISTRIBUTIONS[k]
        sizes = {name: p[name].size for name in (*required, *optional) if p[name].ndim}
        if len(set(sizes.values())) > 1:
            first, *rest = sizes
            other = next(n for n in rest if sizes[n] != sizes[first])
            raise bad(other, f"expected {sizes[first]} values (as many as {first}), got "
                      f"{sizes[other]}")
        for name, value in p.items():
            if k == "truncated_normal" and name in ("low", "high"):
                allowed = -math.inf if name == "low" else math.inf
                ok = np.all(np.isfinite(value) | (value == allowed))
                what = f"a number or {'-inf' if name == 'low' else 'inf'}"
            else:
                ok = np.all(np.isfinite(value))
                what = "a finite number"
            if not ok:
                raise bad(name, f"expected {what}, got {self.params[name]!r}")
        if k in ("normal", "truncated_normal", "lognormal", "halfnormal"):
            if np.any(p["scale"] <= 0):
                raise bad("scale", f"expected scale > 0, got {self.params['scale']!r}")
        if k in ("uniform", "loguniform", "truncated_normal"):
            if np.any(p["high"] <= p["low"]):
                raise bad("high", f"expected high > low, got low = {self.params['low']!r}, "
                          f"high = {self.params['high']!r}")
            finite = np.isfinite(p["low"]) & np.isfinite(p["high"])
            with np.errstate(over="ignore"):
                width = np.where(finite, p["high"] - p["low"], 0.0)
            if not np.all(np.isfinite(width)):
                raise bad("high", f"high − low overflows float64 (low = {self.params['low']!r}, "
                          f"high = {self.params['high']!r})")
        if k == "truncated_normal":
            with np.errstate(over="ignore", invalid="ignore"):
                near = np.maximum(p["low"] - p["loc"], p["loc"] - p["high"]) / p["scale"]
            if np.any(near > TRUNCATION_SCALES):
                raise bad("low" if np.any(p["low"] > p["loc"]) else "high",
                          f"the interval [{self.params['low']!r}, {self.params['high']!r}] lies "
                          f"more than {TRUNCATION_SCALES:g} scales from loc = "
                          f"{self.params['loc']!r}: its probability underflows")
        if k == "loguniform" and np.any(p["low"] <= 0):
            raise bad("low", f"expected low > 0 for a log-uniform prior, got "
                      f"{self.params['low']!r}")
        if k == "beta":
            for name in ("a", "b"):
                if np.any(p[name] <= 0):
                    raise bad(name, f"expected {name} > 0, got {self.params[name]!r}")
        if k == "loguniform_scale":
            lo, hi = p["Lambda_min_GeV"], p["Lambda_max_GeV"]
            if lo.ndim or hi.ndim:
                raise bad("Lambda_min_GeV", "expected single numbers")
            if not lo > 0:
                raise bad("Lambda_min_GeV", f"expected Λ_min > 0 GeV, got {float(lo)!r}")
            if not hi > lo:
                raise bad("Lambda_max_GeV", f"expected Λ_max > Λ_min = {float(lo):g} GeV, got "
                          f"{float(hi)!r}")
            a, b = LAMBDA_SCALE_RANGE
            for name, value in (("Lambda_min_GeV", lo), ("Lambda_max_GeV", hi)):
                if not a <= value <= b:
                    raise bad(name, f"{float(value)!r} is outside [{a:g}, {b:g}] GeV: lag "
                              "analyses probe 1e9 to 1e21 GeV, and λ = 1/(H0 Λ^I) must stay "
                              "finite and non-zero")

    # -- properties ----------------------------------------------------------------------
    @property
    def is_fixed(self) -> bool:
        """True for a ``fixed`` prior (a parameter held at a value, not sampled)."""
        return self.kind == "fixed"

    @property
    def size(self) -> int | None:
        """Length of the vector parameters (None when all are scalars)."""
        sizes = {np.size(v) for v in self.params.values() if np.ndim(v)}
        return max(sizes) if sizes else None

    def support(self) -> tuple[float, float]:
        """(lower, upper) bound of the support (the widest over vector parameters)."""
        p = {k: self._arr(k) for k in self.params}
        k = self.kind
        if k in ("uniform", "loguniform", "truncated_normal"):
            return float(np.min(p["low"])), float(np.max(p["high"]))
        if k in ("lognormal",):
            return 0.0, math.inf
        if k == "halfnormal":
            return 0.0, math.inf
        if k == "beta":
            return 0.0, 1.0
        if k == "fixed":
            return float(np.min(p["value"])), float(np.max(p["value"]))
        return -math.inf, math.inf

    def describe(self) -> str:
        """Short text, e.g. ``normal(loc=0, scale=50)``."""
        def fmt(v: Any) -> str:
            if isinstance(v, tuple):
                return "[" + ", ".join(f"{x:g}" for x in v) + "]"
            return f"{v:g}"

        inner = ", ".join(f"{n}={fmt(v)}" for n, v in self.params.items()
                          if not (isinstance(v, float) and math.isinf(v)))
        return f"{self.kind}({inner})"

    def to_dict(self) -> dict[str, Any]:
        """The prior as a plain dict in the form of the prior file.

        Returns
        -------
        dict
            ``{"dist": kind, <parameter>: value, ...}``; infinite bounds are left out and
            vector parameters are lists.
        """
        out: dict[str, Any] = {"dist": self.kind}
        for n, v in self.params.items():
            if isinstance(v, float) and math.isinf(v):
                continue
            out[n] = list(v) if isinstance(v, tuple) else v
        return out

    def check_size(self, size: int | None) -> Prior:
        """Check vector parameters against a site of ``size`` values (None: a scalar site).

        Scalar parameters broadcast. Returns the prior.
        """
        own = self.size
        if own is None:
            return self
        name = next(n for n, v in self.params.items() if np.ndim(v))
        if size is None:
            raise PriorError(*self._loc(name), f"expected a single number: this parameter is "
                             f"a scalar, got {own} values")
        lengths = {np.size(v) for v in self.params.values() if np.ndim(v)}
        if lengths != {size}:
            raise PriorError(*self._loc(name), f"expected {size} values (one per element of "
                             f"the parameter), got {own}")
        return self

    # -- numerics ------------------------------------------------------------------------
    def numpyro(self, size: int | None = None) -> Any:
        """The numpyro distribution (``.to_event(1)`` for a vector site of ``size`` values)."""
        import jax.numpy as jnp
        import numpyro.distributions as dist

        if self.kind in ("fixed", "loguniform_scale"):
            raise ValueError(f"{self.kind} priors are not sampled as a plain distribution")
        p = {k: jnp.asarray(self._arr(k)) for k in self.params}
        if size is not None:
            p = {k: jnp.broadcast_to(v, (size,)) for k, v in p.items()}
        k = self.kind
        if k == "uniform":
            d = dist.Uniform(p["low"], p["high"])
        elif k == "normal":
            d = dist.Normal(p["loc"], p["scale"])
        elif k == "truncated_normal":
            low = None if np.all(np.isinf(self._arr("low"))) else p["low"]
            high = None if np.all(np.isinf(self._arr("high"))) else p["high"]
            d = dist.TruncatedNormal(p["loc"], p["scale"], low=low, high=high)
        elif k == "lognormal":
            d = dist.LogNormal(p["loc"], p["scale"])
        elif k == "loguniform":
            d = dist.LogUniform(p["low"], p["high"])
        elif k == "halfnormal":
            d = dist.HalfNormal(p["scale"])
        elif k == "beta":
            d = dist.Beta(p["a"], p["b"])
        else:  # pragma: no cover - all kinds handled above
            raise AssertionError(k)
        return d.to_event(1) if size is not None else d

    def scipy(self) -> Any:
        """The equivalent frozen ``scipy.stats`` distribution (scalar priors; for checks)."""
        from scipy import stats

        p = {k: float(np.asarray(v)) for k, v in self.params.items() if not np.ndim(v)}
        k = self.kind
        if k == "uniform":
            return stats.uniform(p["low"], p["high"] - p["low"])
        if k == "normal":
            return stats.norm(p["loc"], p["scale"])
        if k == "truncated_normal":
            a = (p["low"] - p["loc"]) / p["scale"]
            b = (p["high"] - p["loc"]) / p["scale"]
            return stats.truncnorm(a, b, loc=p["loc"], scale=p["scale"])
        if k == "lognormal":
            return stats.lognorm(p["scale"], scale=math.exp(p["loc"]))
        if k == "loguniform":
            return stats.loguniform(p["low"], p["high"])
        if k == "halfnormal":
            return stats.halfnorm(scale=p["scale"])
        if k == "beta":
            return stats.beta(p["a"], p["b"])
        raise ValueError(f"no scipy equivalent of a {k} prior")

    def lambda_range(self, order: int, H0: float) -> tuple[float, float]:
        """For ``loguniform_scale``: (|λ| at Λ_max, |λ| at Λ_min) [s TeV^-I]."""
        from bayeslag.physics import lambda_from_scale

        if self.kind != "loguniform_scale":
            raise ValueError("lambda_range is defined for loguniform_scale priors only")
        lo = float(lambda_from_scale(self.params["Lambda_max_GeV"], order, H0))
        hi = float(lambda_from_scale(self.params["Lambda_min_GeV"], order, H0))
        return lo, hi

    def log_pdf_lambda(self, lam: np.ndarray, order: int = 1, H0: float = 73.0) -> np.ndarray:
        """Log density log p(λ) on a grid (numpy; for the exact 1-D checks).

        −inf outside the support.
        """
        lam = np.asarray(lam, dtype=np.float64)
        if self.kind == "fixed":
            raise ValueError("a fixed prior has no density")
        if self.kind == "loguniform_scale":
            lo, hi = self.lambda_range(order, H0)
            a = np.abs(lam)
            inside = (a >= lo) & (a <= hi)
            with np.errstate(divide="ignore"):
                val = -np.log(2.0 * math.log(hi / lo) * a)
            return np.where(inside, val, -np.inf)
        with np.errstate(divide="ignore"):
            return np.asarray(self.scipy().logpdf(lam), dtype=np.float64)


def _as_number_or_vector(value: Any, loc: tuple[str, str]) -> float | tuple[float, ...]:
    def one(v: Any, key: str) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
            text = repr(v)
            text = text if len(text) <= 80 else text[:79] + "…"
            raise PriorError(loc[0], key, f"expected a number, got {type(v).__name__} {text}")
        try:
            return float(v)
        except OverflowError:  # an integer beyond the float range
            raise PriorError(loc[0], key, f"expected a finite number, got an integer of "
                             f"{int(v).bit_length()} bits") from None

    if isinstance(value, list | tuple | np.ndarray):
        vals = list(value)
        if not vals:
            raise PriorError(*loc, "expected a number or a non-empty array of numbers")
        if len(vals) > MAX_VECTOR:
            raise PriorError(*loc, f"{len(vals)} values is more than the {MAX_VECTOR} allowed")
        return tuple(one(v, f"{loc[1]}[{i}]") for i, v in enumerate(vals))
    if isinstance(value, str):
        raise PriorError(*loc, f"expected a number, got the string {value!r}; priors are "
                         "data and are never evaluated")
    out = one(value, loc[1])
    return out


#: Intrinsic-lag models: none; one τ_S per source with its own prior; τ_S from a population
#: per source class (non-centred: τ_S = mean_c + scale_c · ε_S, ε_S ~ N(0, 1)).
INTRINSIC_MODES = ("none", "per-source", "hierarchical")
#: Coordinates NUTS samples the intrinsic lags in: ``aligned`` (each source's total lag
#: μ_S = λκ_S + μ_int,S, which its data pin down, with τ_S derived) or ``non-centred``
#: (ε_S with τ_S = mean_c + scale_c · ε_S). Same model, different geometry (README).
INTRINSIC_PARAMETERISATIONS = ("aligned", "non-centred")
#: Source classes of the hierarchical intrinsic-lag model (a source card's ``class``).
SOURCE_CLASSES = ("agn_flare", "grb", "pulsar")
#: How a source's emission profile enters a fit: the card's (fixed unless nuisance priors
#: sample its fields), every pulse parameter sampled with default priors, or a flexible
#: profile (a Gaussian basis over the window whose log heights have a Gaussian-process prior).
TEMPLATE_KINDS = ("card", "sampled", "flexible")
#: Largest number of basis functions of a flexible template.
MAX_BASIS = 200


@dataclass(frozen=True)
class IntrinsicConfig:
    """Source-intrinsic lags of a fit (the ``[intrinsic]`` table of a prior file).

    Attributes
    ----------
    mode : str
        One of :data:`INTRINSIC_MODES`.
    parameterisation : str
        One of :data:`INTRINSIC_PARAMETERISATIONS`.
    tau : dict of source name → Prior
        Per-source priors on τ_S [s TeV^-I] (``per-source`` mode); sources not named get the
        default of :func:`bayeslag.numpyro_models.default_intrinsic_scale`.
    classes : dict of source name → class
        Class of a source for the ``hierarchical`` mode (default: the card's ``class``).
    population : dict of class → {"mean": Prior, "scale": Prior}
        Hyperpriors per class (``hierarchical``); missing ones get the documented defaults.
    """

    mode: str = "none"
    parameterisation: str = "aligned"
    tau: dict[str, Prior] = field(default_factory=dict, hash=False)
    classes: dict[str, str] = field(default_factory=dict, hash=False)
    population: dict[str, dict[str, Prior]] = field(default_factory=dict, hash=False)

    def to_dict(self) -> dict[str, Any]:
        """The table as a plain dict (for provenance and JSON output)."""
        return {"mode": self.mode, "parameterisation": self.parameterisation,
                "tau": {k: v.to_dict() for k, v in self.tau.items()},
                "classes": dict(self.classes),
                "population": {c: {k: v.to_dict() for k, v in t.items()}
                               for c, t in self.population.items()}}


@dataclass(frozen=True)
class TemplateConfig:
    """How one source's emission profile is sampled (a ``[template.SOURCE]`` table).

    Attributes
    ----------
    kind : str
        One of :data:`TEMPLATE_KINDS`.
    num_basis : int
        Basis functions of a ``flexible`` profile.
    length_scale, amplitude : Prior or None
        Hyperpriors of the flexible profile's Gaussian process (length scale [s], standard
        deviation of the log heights); None: the defaults of
        :mod:`bayeslag.numpyro_models.templates`.
    """

    kind: str = "card"
    num_basis: int = 24
    length_scale: Prior | None = None
    amplitude: Prior | None = None

    def to_dict(self) -> dict[str, Any]:
        """The table as a plain dict."""
        out: dict[str, Any] = {"kind": self.kind}
        if self.kind == "flexible":
            out["num_basis"] = self.num_basis
            for k in ("length_scale", "amplitude"):
                v = getattr(self, k)
                if v is not None:
                    out[k] = v.to_dict()
        return out


def _parse_intrinsic(path: str, raw: Any) -> IntrinsicConfig:
    if not isinstance(raw, dict):
        raise PriorError(path, "intrinsic", "expected a table [intrinsic]")
    allowed = {"mode", "parameterisation", "tau", "classes", "population"}
    for key in raw:
        if key not in allowed:
            raise PriorError(path, f"intrinsic.{key}",
                             f"unknown key; allowed are {', '.join(sorted(allowed))}")
    mode = raw.get("mode", "none")
    if mode not in INTRINSIC_MODES:
        raise PriorError(path, "intrinsic.mode", f"expected one of {', '.join(INTRINSIC_MODES)}, "
                         f"got {mode!r}")
    param = raw.get("parameterisation", "aligned")
    if param not in INTRINSIC_PARAMETERISATIONS:
        raise PriorError(path, "intrinsic.parameterisation", f"expected one of "
                         f"{', '.join(INTRINSIC_PARAMETERISATIONS)}, got {param!r}")
    tau: dict[str, Prior] = {}
    table = raw.get("tau", {})
    if not isinstance(table, dict):
        raise PriorError(path, "intrinsic.tau", "expected a table of source = prior")
    for source, value in table.items():
        prior = _prior_from_value(path, f"intrinsic.tau.{source}", value)
        if prior.kind in _LAMBDA_ONLY or prior.size is not None:
            raise PriorError(path, f"intrinsic.tau.{source}", "expected a scalar prior on τ "
                             "(not loguniform_scale)")
        if prior.is_fixed:
            raise PriorError(path, f"intrinsic.tau.{source}", "expected a distribution: a "
                             "fixed τ is not supported (simulate it, or give a narrow normal)")
        tau[source] = prior
    classes = raw.get("classes", {})
    if not isinstance(classes, dict):
        raise PriorError(path, "intrinsic.classes", "expected a table of source = class")
    for source, cls in classes.items():
        if cls not in SOURCE_CLASSES:
            raise PriorError(path, f"intrinsic.classes.{source}", f"expected one of "
                             f"{', '.join(SOURCE_CLASSES)}, got {cls!r}")
    population: dict[str, dict[str, Prior]] = {}
    table = raw.get("population", {})
    if not isinstance(table, dict):
        raise PriorError(path, "intrinsic.population", "expected tables [intrinsic.population."
                         "CLASS]")
    for cls, hyper in table.items():
        where = f"intrinsic.population.{cls}"
        if cls not in SOURCE_CLASSES:
            raise PriorError(path, where, f"unknown class; expected one of "
                             f"{', '.join(SOURCE_CLASSES)}")
        if not isinstance(hyper, dict):
            raise PriorError(path, where, "expected a table with mean and scale")
        for key in hyper:
            if key not in ("mean", "scale"):
                raise PriorError(path, f"{where}.{key}", "unknown key; allowed are mean, scale")
        population[cls] = {k: _prior_from_value(path, f"{where}.{k}", v)
                           for k, v in hyper.items()}
        for k, prior in population[cls].items():
            if prior.kind in _LAMBDA_ONLY or prior.size is not None:
                raise PriorError(path, f"{where}.{k}", "expected a scalar prior")
            if prior.is_fixed:
                raise PriorError(path, f"{where}.{k}", "expected a distribution, not a fixed "
                                 "value")
        scale = population[cls].get("scale")
        if scale is not None and scale.support()[0] < 0:
            raise PriorError(path, f"{where}.scale", f"{scale.describe()} allows negative "
                             "scales: use halfnormal, lognormal, loguniform or a uniform "
                             "with low >= 0")
    return IntrinsicConfig(mode=mode, parameterisation=param, tau=tau, classes=dict(classes),
                           population=population)


def _parse_template(path: str, source: str, raw: Any) -> TemplateConfig:
    where = f"template.{source}"
    if not isinstance(raw, dict):
        raise PriorError(path, where, "expected a table with key 'kind'")
    allowed = {"kind", "num_basis", "length_scale", "amplitude"}
    for key in raw:
        if key not in allowed:
            raise PriorError(path, f"{where}.{key}",
                             f"unknown key; allowed are {', '.join(sorted(allowed))}")
    kind = raw.get("kind", "card")
    if kind not in TEMPLATE_KINDS:
        raise PriorError(path, f"{where}.kind", f"expected one of {', '.join(TEMPLATE_KINDS)}, "
                         f"got {kind!r}")
    if kind != "flexible":
        extra = sorted(set(raw) - {"kind"})
        if extra:
            raise PriorError(path, f"{where}.{extra[0]}", f"only a flexible template takes "
                             f"{extra[0]}")
        return TemplateConfig(kind=kind)
    num = raw.get("num_basis", 24)
    if isinstance(num, bool) or not isinstance(num, int) or not 2 <= num <= MAX_BASIS:
        raise PriorError(path, f"{where}.num_basis", f"expected an integer in [2, {MAX_BASIS}], "
                         f"got {num!r}")
    hyper = {}
    for key in ("length_scale", "amplitude"):
        if key in raw:
            prior = _prior_from_value(path, f"{where}.{key}", raw[key])
            if prior.kind in _LAMBDA_ONLY or prior.size is not None or (
                    not prior.is_fixed and prior.support()[0] < 0):
                raise PriorError(path, f"{where}.{key}", f"{prior.describe()}: expected a "
                                 "scalar prior on positive values (lognormal, halfnormal, "
                                 "loguniform)")
            if prior.is_fixed:
                raise PriorError(path, f"{where}.{key}", "expected a distribution, not a fixed "
                                 "value (lognormal, halfnormal, loguniform)")
            hyper[key] = prior
    return TemplateConfig(kind="flexible", num_basis=num, **hyper)


@dataclass(frozen=True)
class PriorConfig:
    """All priors of a fit.

    Attributes
    ----------
    lam : Prior or None
        Prior on λ [s TeV^-I]; None: the default of :func:`bayeslag.numpyro_models.build_model`.
    parameters : dict of str → Prior
        Priors on the dispersion card's parameters (``fixed`` holds one at a value).
    nuisance : dict of source name → dict of field → Prior
        Per-source nuisance parameters (fields of the source card).
    intrinsic : IntrinsicConfig
        Source-intrinsic lags (default: none).
    templates : dict of source name → TemplateConfig
        How each source's emission profile is sampled (default: the card's).
    path : str
        The file the priors came from (empty if built in code).
    """

    lam: Prior | None = None
    parameters: dict[str, Prior] = field(default_factory=dict, hash=False)
    nuisance: dict[str, dict[str, Prior]] = field(default_factory=dict, hash=False)
    path: str = ""
    intrinsic: IntrinsicConfig = field(default_factory=IntrinsicConfig, hash=False)
    templates: dict[str, TemplateConfig] = field(default_factory=dict, hash=False)

    def with_intrinsic(self, mode: str | None) -> PriorConfig:
        """A copy whose intrinsic-lag mode is ``mode`` (None keeps the file's)."""
        if mode is None:
            return self
        if mode not in INTRINSIC_MODES:
            raise PriorError("--intrinsic", "intrinsic", f"expected one of "
                             f"{', '.join(INTRINSIC_MODES)}, got {mode!r}")
        return replace(self, intrinsic=replace(self.intrinsic, mode=mode))

    def with_lambda(self, prior: Prior | str | None) -> PriorConfig:
        """A copy whose λ prior is replaced (a spec string is parsed); None keeps it."""
        if prior is None:
            return self
        if isinstance(prior, str):
            prior = parse_lambda_prior(prior)
        return replace(self, lam=prior)

    def to_dict(self) -> dict[str, Any]:
        """The priors as a plain dict (for provenance and JSON output).

        Returns
        -------
        dict
            ``lambda`` (:meth:`Prior.to_dict` or None), ``parameters`` and ``nuisance`` (the
            same per name and per source and field) and ``path``.
        """
        return {
            "lambda": None if self.lam is None else self.lam.to_dict(),
            "parameters": {k: v.to_dict() for k, v in self.parameters.items()},
            "nuisance": {s: {f: p.to_dict() for f, p in fs.items()}
                         for s, fs in self.nuisance.items()},
            "intrinsic": self.intrinsic.to_dict(),
            "templates": {s: t.to_dict() for s, t in self.templates.items()},
            "path": self.path,
        }


def _prior_from_value(path: str, key: str, value: Any) -> Prior:
    if isinstance(value, bool):
        raise PriorError(path, key, f"expected a table with 'dist' or a number, got {value!r}")
    if isinstance(value, int | float):
        return Prior("fixed", {"value": value}, origin=path, key=key)
    if not isinstance(value, dict):
        raise PriorError(path, key, f"expected a table with key 'dist' (one of "
                         f"{', '.join(DISTRIBUTIONS)}) or a number, got "
                         f"{type(value).__name__} {value!r}")
    if "dist" not in value:
        raise PriorError(path, f"{key}.dist", "missing key 'dist' (one of "
                         f"{', '.join(DISTRIBUTIONS)})")
    kind = value["dist"]
    if not isinstance(kind, str):
        raise PriorError(path, f"{key}.dist", f"expected a distribution name, got {kind!r}")
    params = {k: v for k, v in value.items() if k != "dist"}
    return Prior(kind, params, origin=path, key=key)


def _leaves(path: str, table: dict[str, Any], prefix: str, where: str, depth: int = 0
            ) -> list[tuple[str, Prior]]:
    """Flatten nested tables down to prior leaves (tables holding 'dist', or numbers)."""
    if depth > MAX_DEPTH:
        raise PriorError(path, f"{where}{prefix}", f"nested too deeply: more than {MAX_DEPTH} "
                         "levels of tables")
    out = []
    for key, value in table.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict) and "dist" not in value:
            out.extend(_leaves(path, value, name, where, depth + 1))
        else:
            out.append((name, _prior_from_value(path, f"{where}{name}", value)))
    return out


def parse_priors(data: dict[str, Any], path: str | Path = "<priors>") -> PriorConfig:
    """A :class:`PriorConfig` from the parsed TOML of a prior file."""
    path = str(path)
    allowed = {"lambda", "parameters", "nuisance", "intrinsic", "template", "title", "note",
               "references"}
    for key in data:
        if key not in allowed:
            raise PriorError(path, key, f"unknown table; allowed are {', '.join(sorted(allowed))}")
    for key in ("title", "note"):
        if key in data and not isinstance(data[key], str):
            raise PriorError(path, key, f"expected a string, got {type(data[key]).__name__}")
    refs = data.get("references", [])
    if not isinstance(refs, str) and not (isinstance(refs, list)
                                          and all(isinstance(r, str) for r in refs)):
        raise PriorError(path, "references", "expected a string or a list of strings")
    lam = None
    if "lambda" in data:
        lam = _prior_from_value(path, "lambda", data["lambda"])
        if lam.size is not None:
            raise PriorError(path, "lambda", "λ is a single number: give scalar parameters")
    params: dict[str, Prior] = {}
    raw = data.get("parameters", {})
    if not isinstance(raw, dict):
        raise PriorError(path, "parameters", "expected a table [parameters]")
    for name, value in raw.items():
        prior = _prior_from_value(path, f"parameters.{name}", value)
        if prior.kind in _LAMBDA_ONLY:
            raise PriorError(path, f"parameters.{name}.dist",
                             f"{prior.kind} is a prior on λ only")
        params[name] = prior
    nuisance: dict[str, dict[str, Prior]] = {}
    raw = data.get("nuisance", {})
    if not isinstance(raw, dict):
        raise PriorError(path, "nuisance", "expected tables [nuisance.SOURCE]")
    for source, fields in raw.items():
        if not isinstance(fields, dict):
            raise PriorError(path, f"nuisance.{source}", "expected a table of fields")
        leaves = _leaves(path, fields, "", f"nuisance.{source}.")
        for fname, prior in leaves:
            if prior.kind in _LAMBDA_ONLY:
                raise PriorError(path, f"nuisance.{source}.{fname}.dist",
                                 f"{prior.kind} is a prior on λ only")
        nuisance[source] = dict(leaves)
    intrinsic = _parse_intrinsic(path, data["intrinsic"]) if "intrinsic" in data else \
        IntrinsicConfig()
    raw = data.get("template", {})
    if not isinstance(raw, dict):
        raise PriorError(path, "template", "expected tables [template.SOURCE]")
    templates = {source: _parse_template(path, source, value) for source, value in raw.items()}
    return PriorConfig(lam=lam, parameters=params, nuisance=nuisance, path=path,
                       intrinsic=intrinsic, templates=templates)


def load_priors(path: str | Path) -> PriorConfig:
    """Read a prior file (TOML, layout in the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"prior file not found: {path}")
    try:
        data = read_toml(path)
    except CardError as exc:
        raise PriorError(exc.path, exc.key, str(exc).split(": ", 2)[-1]) from None
    return parse_priors(data, path)


_SPEC_HELP = ("expected uniform:LOW:HIGH, normal:MU:SIGMA, "
              "loguniform-scale:LAMBDA_MIN_GEV:LAMBDA_MAX_GEV or fixed:VALUE")


def parse_lambda_prior(spec: str, option: str = "--lambda-prior") -> Prior:
    """A λ prior from a command-line spec.

    ``uniform:LOW:HIGH`` and ``normal:MU:SIGMA`` are priors on λ [s TeV^-I];
    ``loguniform-scale:LAMBDA_MIN_GEV:LAMBDA_MAX_GEV`` is log-uniform in |Λ| [GeV] with either
    sign equally probable; ``fixed:VALUE`` holds λ (e.g. to fit the card's parameters).
    """
    parts = [p.strip() for p in str(spec).split(":")]
    kind = _canonical_kind(parts[0].lower()) if parts else ""
    names = {"uniform": ("low", "high"), "normal": ("loc", "scale"),
             "loguniform_scale": ("Lambda_min_GeV", "Lambda_max_GeV"), "fixed": ("value",)}
    if kind not in names:
        raise PriorError(option, "<spec>", f"unknown λ prior {spec!r}; {_SPEC_HELP}")
    if len(parts) - 1 != len(names[kind]):
        raise PriorError(option, "<spec>", f"{spec!r}: {kind} takes {len(names[kind])} "
                         f"number(s); {_SPEC_HELP}")
    values = []
    for name, text in zip(names[kind], parts[1:], strict=True):
        try:
            values.append(float(text))
        except ValueError:
            raise PriorError(option, name, f"{spec!r}: expected a number for {name}, got "
                             f"{text!r}") from None
    return Prior(kind, dict(zip(names[kind], values, strict=True)), origin=option)
