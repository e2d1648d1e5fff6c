"""The paper's frequentist analysis: λ_min and the 95 % limits from L(λ_lim) = L(λ_min) + 3.84.

The likelihood of one source depends on λ only through μ = λ κ_*(z), so each source is profiled
once in μ (model-independent); a card's λ results follow by dividing by its κ_*(z) — with the
two limits swapped where κ_* < 0 (DSR2 below z ≈ 0.95). Combined fits sum L_S(λ κ_S) over
sources and are profiled in λ for each card.

A limit whose crossing does not happen inside the scanned range is reported as ``None``
("unbounded") instead of a number. λ_lim,high > 0 gives the lower limit on Λ for the subluminal
sign (λ > 0), λ_lim,low < 0 the one for the superluminal sign, both through
Λ = (H0 |λ|)^(-1/I) (PHYSICS.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import chunked, sinh_grid
from bayeslag._internal.rootfind import (
    ProfileResult,
    hermite_interpolant,
    profile_search,
    values_and_derivatives,
)
from bayeslag.cards import DispersionCard, load
from bayeslag.likelihood import EventData, mu_range, profile_function
from bayeslag.physics import (
    DEFAULT_COSMOLOGY,
    PLANCK_ENERGY_GEV,
    Cosmology,
    check_kappa,
    kappa_star,
    scale_from_lambda,
)
from bayeslag.sources import SourceCard, SourceModel, load_source

__all__ = [
    "DELTA_95",
    "LagLimits",
    "combined_profile",
    "lag_limits",
    "lambda_result",
    "mu_grid",
    "mu_range",
    "source_profile",
]

#: Δ(−2 log L) of a two-sided 95 % interval for one parameter (χ²₁ quantile; paper sec. III.B).
DELTA_95 = 3.84

_GRID_POINTS = 65
_GRID_SPAN = 4.0
_GRID_CONCENTRATION = 6.0
_STUDY_GRID_POINTS = 129
_STUDY_CONCENTRATION = 8.0


def mu_grid(source: SourceCard | SourceModel, order: int, num: int = _GRID_POINTS,
            span: float = _GRID_SPAN, concentration: float = _GRID_CONCENTRATION) -> jax.Array:
    """Scan grid in μ for one source: ±span × :func:`mu_range`, dense near μ = 0."""
    return sinh_grid(span * mu_range(source, order), num, concentration)


def source_profile(data: EventData, source: SourceModel, order: int, grid: jax.Array,
                   delta: float = DELTA_95) -> ProfileResult:
    """Profile of one source in μ: minimum and Δ-crossings (NaN where unbounded). Vmappable."""
    return profile_search(profile_function(data, source, order), grid, delta)


def lambda_result(result_mu: ProfileResult, kappa: jax.Array) -> ProfileResult:
    """Convert a μ profile result to λ = μ/κ; the two limits swap where κ < 0."""
    kappa = jnp.asarray(kappa, dtype=jnp.float64)
    safe = jnp.where(kappa == 0.0, jnp.nan, kappa)
    a = result_mu.x_low / safe
    b = result_mu.x_high / safe
    neg = kappa < 0
    return ProfileResult(
        x_min=result_mu.x_min / safe,
        f_min=result_mu.f_min,
        x_low=jnp.where(neg, b, a),
        x_high=jnp.where(neg, a, b),
        curvature=result_mu.curvature * kappa ** 2,
        at_edge=result_mu.at_edge,
    )


def combined_profile(datas: Sequence[EventData], sources: Sequence[SourceModel],
                     kappas: Sequence[jax.Array], order: int, grid: jax.Array,
                     delta: float = DELTA_95) -> ProfileResult:
    """Profile of L_comb(λ) = Σ_S L_S(λ κ_S) in λ (paper sec. III.B). Vmappable over data."""
    fns = [profile_function(d, s, order) for d, s in zip(datas, sources, strict=True)]
    ks = [jnp.asarray(k, dtype=jnp.float64) for k in kappas]

    def f(lam):
        return sum((fn(lam * k) for fn, k in zip(fns, ks, strict=True)), jnp.asarray(0.0))

    return profile_search(f, grid, delta)


def lambda_grid(sources: Sequence[SourceCard | SourceModel], kappas: Sequence[float],
                order: int, num: int = _GRID_POINTS, span: float = _GRID_SPAN,
                concentration: float = _GRID_CONCENTRATION) -> jax.Array:
    """Scan grid in λ for a combination of sources.

    The tightest source's μ range divided by its |κ| (so that λ κ_S stays inside every source's
    own μ grid).
    """
    widths = [span * mu_range(s, order) / abs(float(k)) for s, k in
              zip(sources, kappas, strict=True) if float(k) != 0.0]
    if not widths:
        raise ValueError("κ_* = 0 for every source: the data cannot constrain λ")
    return sinh_grid(min(widths), num, concentration)


# One compiled function per (data shapes, source structure, order): repeated calls reuse it.
_kappa_jit = jax.jit(kappa_star, static_argnames=("card", "num_nodes"))
_source_profile_jit = jax.jit(source_profile, static_argnums=(2,))
_combined_profile_jit = jax.jit(combined_profile, static_argnums=(3,))


# ----------------------------------------------------------------------------------------------
# the public front door


def _finite_or_none(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class LagLimits:
    """Frequentist result for one dispersion card and one source or a combination.

    λ values in s TeV^-I, Λ in GeV and in units of E_P; ``None`` where unbounded.
    """

    model: str
    order: int
    sources: tuple[str, ...]
    num_events: int
    kappa_star: tuple[float, ...]
    H0: float
    lambda_min: float | None
    lambda_lim_low: float | None
    lambda_lim_high: float | None
    neg2logL_min: float
    Lambda_limit_subluminal_GeV: float | None
    Lambda_limit_superluminal_GeV: float | None
    Lambda_limit_subluminal_EP: float | None
    Lambda_limit_superluminal_EP: float | None
    minimum_at_scan_edge: bool
    notes: tuple[str, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        """The limits as a plain dict (for JSON output).

        Returns
        -------
        dict
            Every field by name (units as in the class docstring), the tuples ``sources``,
            ``kappa_star`` and ``notes`` as lists.
        """
        out = asdict(self)
        out["sources"] = list(self.sources)
        out["kappa_star"] = list(self.kappa_star)
        out["notes"] = list(self.notes)
        return out


def _limits_record(res: ProfileResult, card: DispersionCard, names: Sequence[str],
                   num_events: int, kappas: Sequence[float], H0: float,
                   inner: tuple[float, float] | None = None) -> LagLimits:
    lam_min = _finite_or_none(res.x_min)
    low = _finite_or_none(res.x_low)
    high = _finite_or_none(res.x_high)
    notes = []
    sub = sup = None
    if high is None:
        notes.append("λ_lim,high unbounded: L never rises by 3.84 on the positive side inside "
                     "the scanned range, no subluminal limit")
    elif high > 0:
        sub = float(scale_from_lambda(high, card.order, H0))
    else:
        notes.append("λ_lim,high ≤ 0: the interval excludes every subluminal λ")
    if low is None:
        notes.append("λ_lim,low unbounded: no superluminal limit")
    elif low < 0:
        sup = float(scale_from_lambda(low, card.order, H0))
    else:
        notes.append("λ_lim,low ≥ 0: the interval excludes every superluminal λ")
    if any(k < 0 for k in kappas):
        notes.append("κ_* < 0 for " + ", ".join(n for n, k in zip(names, kappas, strict=True)
                                                 if k < 0)
                     + ": λ > 0 there advances high-energy photons; limits were swapped from μ")
    edge = bool(res.at_edge)
    if edge:
        notes.append("WARNING: the minimum lies at the edge of the scanned range: the result "
                     "is not a measurement; widen the scan (or check the card's κ_* and the "
                     "source's window)")
    if inner is not None:
        lo, hi = min(inner), max(inner)
        for label, value in (("λ_lim,low", low), ("λ_lim,high", high)):
            if value is not None and not lo <= value <= hi:
                notes.append(f"WARNING: {label} = {value:.6g} lies in the outermost cell of the "
                             f"scanned range (inner edges {lo:.6g}, {hi:.6g}): the limit may be "
                             "set by the scan, not by the data")
    return LagLimits(
        model=card.name, order=card.order, sources=tuple(names), num_events=int(num_events),
        kappa_star=tuple(float(k) for k in kappas), H0=float(H0),
        lambda_min=lam_min, lambda_lim_low=low, lambda_lim_high=high,
        neg2logL_min=float(res.f_min),
        Lambda_limit_subluminal_GeV=sub, Lambda_limit_superluminal_GeV=sup,
        Lambda_limit_subluminal_EP=None if sub is None else sub / PLANCK_ENERGY_GEV,
        Lambda_limit_superluminal_EP=None if sup is None else sup / PLANCK_ENERGY_GEV,
        minimum_at_scan_edge=edge, notes=tuple(notes),
    )


def lag_limits(datasets: Sequence[tuple[EventData, SourceCard | str]],
               model: DispersionCard | str,
               params: Mapping[str, float] | Sequence[float] | None = None,
               cosmo: Cosmology = DEFAULT_COSMOLOGY, *, num_grid: int = _GRID_POINTS,
               span: float = _GRID_SPAN) -> LagLimits:
    """λ_min and both 95 % limits for one card, from one source or the combination of several.

    Parameters
    ----------
    datasets : sequence of (EventData, SourceCard or name)
        One entry per source; several entries give the combined result L_comb = Σ L_S.
    model : DispersionCard or name
    params : the card's parameter values (defaults if omitted)
    cosmo : Cosmology
    """
    require_x64()
    card = load(model)
    cards = [load_source(s) for _, s in datasets]
    names = [c.name for c in cards]
    if len(set(names)) != len(names):
        raise ValueError(f"each source may appear once in a combination, got {names}")
    theta = None if params is None else card.parameter_vector(params)
    for c in cards:  # finite, representable and nonzero, before anything is compiled
        check_kappa(card, c.redshift, theta, cosmo, nonzero=True, source=c.name)
    kappas = [float(_kappa_jit(c.redshift, card, theta, cosmo)) for c in cards]
    models = [c.model() for c in cards]
    datas = [d for d, _ in datasets]
    num_events = int(sum(int(jnp.sum(d.mask)) for d in datas))
    if len(datasets) == 1:
        if kappas[0] == 0.0:
            raise ValueError(f"κ_*(z={cards[0].redshift}) = 0 for {card.name}: no constraint")
        grid = mu_grid(cards[0], card.order, num=num_grid, span=span)
        res_mu = _source_profile_jit(datas[0], models[0], card.order, grid)
        res = lambda_result(res_mu, kappas[0])
        inner = (float(grid[1]) / kappas[0], float(grid[-2]) / kappas[0])
    else:
        grid = lambda_grid(cards, kappas, card.order, num=num_grid, span=span)
        res = _combined_profile_jit(datas, models, kappas, card.order, grid)
        inner = (float(grid[1]), float(grid[-2]))
    return _limits_record(res, card, names, num_events, kappas, cosmo.H0, inner)


# ----------------------------------------------------------------------------------------------
# the study over realisations (paper Figs. 2 and 3): vectorised over data sets


@dataclass(frozen=True)
class StudyLimits:
    """Frequentist results of a batch of realisations (arrays of shape (R,), NaN = unbounded).

    ``per_source[source][model]`` and ``combined[model]`` map to dicts with keys
    ``lambda_min``, ``lambda_lim_low``, ``lambda_lim_high``, ``neg2logL_min`` [s TeV^-I].
    """

    sources: tuple[str, ...]
    models: tuple[str, ...]
    kappa: dict[str, dict[str, float]]
    per_source: dict[str, dict[str, dict[str, np.ndarray]]]
    combined: dict[str, dict[str, np.ndarray]]
    order: int
    H0: float


def _as_numpy(res: ProfileResult) -> dict[str, np.ndarray]:
    return {"lambda_min": np.asarray(res.x_min), "lambda_lim_low": np.asarray(res.x_low),
            "lambda_lim_high": np.asarray(res.x_high), "neg2logL_min": np.asarray(res.f_min),
            "at_edge": np.asarray(res.at_edge)}


def source_grid_profile(data: EventData, source: SourceModel, order: int, grid: jax.Array
                        ) -> tuple[jax.Array, jax.Array]:
    """L_S and dL_S/dμ of one source on a μ grid (exact, forward mode). Vmappable."""
    return values_and_derivatives(profile_function(data, source, order), grid)


def _search_interpolated(grids, values, derivs, kappas, lam_grid, delta=DELTA_95):
    """Profile search on Σ_S H_S(λ κ_S), H_S the cubic Hermite interpolant of source S."""
    interps = [hermite_interpolant(g, v, d) for g, v, d in zip(grids, values, derivs,
                                                                strict=True)]

    def f(lam):
        return sum((h(lam * k) for h, k in zip(interps, kappas, strict=True)),
                   jnp.asarray(0.0))

    return profile_search(f, lam_grid, delta)


def study_limits(batches: Mapping[str, EventData], models: Sequence[DispersionCard | str],
                 params: Mapping[str, Any] | None = None,
                 cosmo: Cosmology = DEFAULT_COSMOLOGY, *, combine: bool = True,
                 chunk_size: int = 25, num_grid: int = _STUDY_GRID_POINTS,
                 span: float = _GRID_SPAN,
                 concentration: float = _STUDY_CONCENTRATION) -> StudyLimits:
    """λ_min and both limits for every realisation, every card, each source and combined.

    Parameters
    ----------
    batches : mapping source name → EventData with arrays (R, N) (padded, masked); every
        source must hold the same number R of realisations when ``combine`` is set.
    models : dispersion cards (all of one order)
    params : optional mapping card name → parameter values
    chunk_size : realisations per compiled call (memory ~ chunk × N)

    Each source's exact L_S(μ) and dL_S/dμ are computed once per realisation on a dense grid
    in μ = λκ (model-independent, forward-mode derivatives); every card's single-source and
    combined results are then found on the C¹ cubic Hermite interpolants Σ_S H_S(λ κ_S). The
    interpolation agrees with the exact search of :func:`lag_limits` to ~1e-6 relative
    (tests/likelihood/test_frequentist.py), far below the spread over realisations that the study
    reports. Use :func:`lag_limits` for a single published data set.
    """
    require_x64()
    cards = [load(m) for m in models]
    orders = {c.order for c in cards}
    if len(orders) != 1:
        raise ValueError(f"all cards of a study must share one order, got {sorted(orders)}")
    (order,) = orders
    src_cards = {name: load_source(name) for name in batches}
    params = params or {}
    kappa = {c.name: {s: float(kappa_star(sc.redshift, c, params.get(c.name), cosmo))
                      for s, sc in src_cards.items()} for c in cards}
    nums = {s: int(np.shape(d.time)[0]) for s, d in batches.items()}

    grids, values, derivs = {}, {}, {}
    for s, data in batches.items():
        grid = mu_grid(src_cards[s], order, num=num_grid, span=span,
                       concentration=concentration)
        model = src_cards[s].model()
        fn = jax.jit(jax.vmap(lambda d, m=model, g=grid: source_grid_profile(d, m, order, g)))
        v, d = chunked(fn, (data,), nums[s], chunk_size)
        grids[s], values[s], derivs[s] = grid, jnp.asarray(v), jnp.asarray(d)

    per_source: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    single = jax.jit(jax.vmap(lambda v, d, g: profile_search(hermite_interpolant(g, v, d), g,
                                                             values=v),
                              in_axes=(0, 0, None)))
    for s in batches:
        res_mu = single(values[s], derivs[s], grids[s])
        per_source[s] = {c.name: _as_numpy(lambda_result(res_mu, kappa[c.name][s]))
                         for c in cards}

    combined: dict[str, dict[str, np.ndarray]] = {}
    if combine and len(batches) > 1:
        if len(set(nums.values())) != 1:
            raise ValueError(f"combining needs equal realisation counts per source, got {nums}")
        names = list(batches)
        src_grids = [grids[n] for n in names]
        # κ and the λ grid are arguments, not constants: one compilation serves every card
        fn = jax.jit(jax.vmap(
            lambda vs, ds, k, g: _search_interpolated(src_grids, vs, ds,
                                                      [k[i] for i in range(len(names))], g),
            in_axes=(0, 0, None, None)))
        vals = tuple(values[n] for n in names)
        ders = tuple(derivs[n] for n in names)
        for c in cards:
            ks = tuple(kappa[c.name][s] for s in names)
            lam_grid = lambda_grid([src_cards[s] for s in names], ks, order, num=num_grid,
                                   span=span, concentration=concentration)
            res = fn(vals, ders, jnp.asarray(ks), lam_grid)
            combined[c.name] = _as_numpy(res)
    return StudyLimits(sources=tuple(batches), models=tuple(c.name for c in cards),
                       kappa=kappa, per_source=per_source, combined=combined, order=order,
                       H0=cosmo.H0)


def study_summary(study: StudyLimits) -> list[dict[str, Any]]:
    """Medians and 68 % bands over realisations (what the paper's Figs. 2 and 3 plot).

    One row per (data = source name or "combined", card): λ_min, both limits and the lower
    limits on Λ for each sign [GeV and E_P], as the median and the 16th/84th percentiles over
    realisations, and the fraction of realisations whose limit is unbounded.
    """
    rows = []
    groups = [(s, study.per_source[s]) for s in study.sources]
    if study.combined:
        groups.append(("combined", study.combined))
    for data, per_model in groups:
        for m in study.models:
            r = per_model[m]
            row: dict[str, Any] = {"data": data, "model": m,
                                   "num_realizations": int(r["lambda_min"].size)}
            high, low = r["lambda_lim_high"], r["lambda_lim_low"]
            sub = np.where(high > 0, np.asarray(scale_from_lambda(
                np.where(high > 0, high, 1.0), study.order, study.H0)), np.nan)
            sup = np.where(low < 0, np.asarray(scale_from_lambda(
                np.where(low < 0, low, -1.0), study.order, study.H0)), np.nan)
            for key, values in (("lambda_min", r["lambda_min"]), ("lambda_lim_low", low),
                                ("lambda_lim_high", high), ("Lambda_subluminal_GeV", sub),
                                ("Lambda_superluminal_GeV", sup)):
                finite = values[np.isfinite(values)]
                q = np.percentile(finite, [16, 50, 84]) if finite.size else [np.nan] * 3
                row[f"{key}_q16"], row[f"{key}_median"], row[f"{key}_q84"] = map(float, q)
                row[f"{key}_unbounded_fraction"] = float(1 - finite.size / values.size)
            for side in ("subluminal", "superluminal"):
                for q in ("q16", "median", "q84"):
                    row[f"Lambda_{side}_EP_{q}"] = row[f"Lambda_{side}_GeV_{q}"] / \
                        PLANCK_ENERGY_GEV
            rows.append(row)
    return rows
