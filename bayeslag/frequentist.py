"""The paper's frequentist analysis: λ_min and the 95 % limits from L(λ_lim) = L(λ_min) + 3.84.

The likelihood of one source depends on λ only through μ = λ κ_*(z), so each source is profiled
once in μ (model-independent); a card's λ results follow by dividing by its κ_*(z) — with the
two limits swapped where κ_* < 0 (DSR2 below z ≈ 0.95). Combined fits sum L_S(λ κ_S) over
sources and are profiled in λ for each card.

A limit whose crossing does not happen inside the scanned range is reported as ``None``
("unbounded") instead of a number. λ_lim,high > 0 gives the lower limit on Λ for the subluminal
sign (λ > 0), λ_lim,low < 0 the one for the superluminal sign, both through
Λ = (H0 |λ|)^(-1/I) (PHYSICS.md).

Profile diagnostics (:func:`lag_limits`). The profile −2 ln L is kept on the scan grid
(:class:`Profile`, ``LagLimits.profile``) and checked: where it is +∞ or NaN (events the template
makes impossible, e.g. events in empty bins of a tabulated template) the result carries a
WARNING naming the λ ranges and ``infinite_on_scan``; +∞ at λ = 0 is a loud WARNING
(``infinite_at_zero``: a "detection" of λ ≠ 0 there is the template's zeros, not the data);
+∞ everywhere is an error (:class:`ProfileError`). Every crossing of L_min + 3.84 on the scan
is listed (``crossings``); the limits stay the innermost crossings around λ_min, and a
profile that falls back below the threshold beyond a limit gives a WARNING naming where.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.exported import exported_jit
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
    as_cosmology,
    check_kappa,
    kappa_star,
    scale_from_lambda,
)
from bayeslag.sources import SourceCard, SourceModel, load_source
from bayeslag.sources.pulsar import check_H0, no_first_order_note, no_first_order_pulsars

__all__ = [
    "DELTA_95",
    "LagLimits",
    "Profile",
    "ProfileError",
    "combined_profile",
    "infinite_ranges",
    "lag_limits",
    "lag_limits_many",
    "lambda_neg2_log_likelihood",
    "lambda_result",
    "mu_grid",
    "mu_range",
    "profile_scan",
    "scan_warnings",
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
    return profile_search(_profile_fn(data, source, order), grid, delta)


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
    fns = [_profile_fn(d, s, order) for d, s in zip(datas, sources, strict=True)]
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


def _profile_fn(data: Any, source: Any, order: int) -> Any:
    """μ ↦ L_S(μ) of one data set.

    The IRF likelihood for DL3 data with an instrument response
    (:class:`bayeslag.irf.IRFData`), the likelihood of :mod:`bayeslag.likelihood` otherwise.
    """
    irf = sys.modules.get("bayeslag.irf")  # imported lazily: no IRF data without it
    if irf is not None and isinstance(data, irf.IRFData):
        return irf.irf_profile_function(data, source, order)
    return profile_function(data, source, order)


def _card_and_model(source: Any) -> tuple[SourceCard, Any]:
    """The card and the likelihood's model pytree of a dataset's source.

    A name, a card, or an :class:`bayeslag.irf.IRFSource` (whose model carries the exposure
    and the energy dispersion).
    """
    irf = sys.modules.get("bayeslag.irf")
    if irf is not None and isinstance(source, irf.IRFSource):
        return source.card, source.model
    card = load_source(source)
    return card, card.model()


def _source_scan(data: EventData, source: SourceModel, order: int, grid: jax.Array
                 ) -> jax.Array:
    """L_S on the μ grid, point by point (what :func:`profile_search` evaluates first)."""
    return jax.lax.map(_profile_fn(data, source, order), grid)


def _combined_function(datas, sources, kappas, order):
    fns = [_profile_fn(d, s, order) for d, s in zip(datas, sources, strict=True)]
    ks = [jnp.asarray(k, dtype=jnp.float64) for k in kappas]

    def f(lam):
        return sum((fn(lam * k) for fn, k in zip(fns, ks, strict=True)), jnp.asarray(0.0))

    return f


def _combined_scan(datas, sources, kappas, order, grid):
    return jax.lax.map(_combined_function(datas, sources, kappas, order), grid)


def _source_profile_values(data, source, order, grid, delta=DELTA_95):
    # the very search of source_profile, with the grid values it evaluates returned as well
    values = _source_scan(data, source, order, grid)
    return (profile_search(_profile_fn(data, source, order), grid, delta, values=values),
            values)


def _combined_profile_values(datas, sources, kappas, order, grid, delta=DELTA_95):
    values = _combined_scan(datas, sources, kappas, order, grid)
    return (profile_search(_combined_function(datas, sources, kappas, order), grid, delta,
                           values=values), values)


def _source_value(data, source, order, mu):
    return _profile_fn(data, source, order)(mu)


def _combined_value(datas, sources, kappas, order, lam):
    return _combined_function(datas, sources, kappas, order)(lam)


# One compiled function per (data shapes, source structure, order): repeated calls reuse it.
# the single-source search is also kept on disk by the command line (jax.export): a second
# process skips tracing it (bayeslag/_internal/exported.py)
_source_profile_jit = exported_jit(_source_profile_values, static_argnums=(2,))
_combined_profile_jit = jax.jit(_combined_profile_values, static_argnums=(3,))
_source_scan_jit = jax.jit(_source_scan, static_argnums=(2,))
_combined_scan_jit = jax.jit(_combined_scan, static_argnums=(3,))
_source_value_jit = jax.jit(_source_value, static_argnums=(2,))
_combined_value_jit = jax.jit(_combined_value, static_argnums=(3,))


# ----------------------------------------------------------------------------------------------
# the public front door


def _finite_or_none(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


class ProfileError(ValueError):
    """The profile has no finite minimum on the scan: no λ_min and no limits exist."""


@dataclass(frozen=True)
class Profile:
    """−2 ln L on the scan grid, in increasing λ [s TeV^-I].

    ``neg2logL`` may hold +inf or NaN where the events are impossible under the template.
    """

    lam: tuple[float, ...]
    neg2logL: tuple[float, ...]

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid and the values as float64 arrays.

        Returns
        -------
        (ndarray, ndarray)
            λ [s TeV^-I] (increasing) and −2 ln L.
        """
        return np.asarray(self.lam, dtype=np.float64), np.asarray(self.neg2logL,
                                                                  dtype=np.float64)


def infinite_ranges(lam: Sequence[float], values: Sequence[float]) -> list[tuple[float, float]]:
    """The runs of consecutive grid points where −2 ln L is not finite (+inf or NaN).

    Parameters
    ----------
    lam : sequence of float
        The scan grid, increasing [s TeV^-I].
    values : sequence of float
        −2 ln L on the grid.

    Returns
    -------
    list of (float, float)
        ``(first, last)`` grid point of each run, in increasing λ (a run of one point gives
        ``(x, x)``); the non-finite region reaches up to the neighbouring finite points.
    """
    lam = np.asarray(lam, dtype=np.float64)
    bad = ~np.isfinite(np.asarray(values, dtype=np.float64))
    out: list[tuple[float, float]] = []
    k, n = 0, bad.size
    while k < n:
        if bad[k]:
            j = k
            while j + 1 < n and bad[j + 1]:
                j += 1
            out.append((float(lam[k]), float(lam[j])))
            k = j + 1
        else:
            k += 1
    return out


def _ranges_text(ranges: Sequence[tuple[float, float]], limit: int = 6) -> str:
    parts = [f"[{a:.6g}, {b:.6g}]" if a != b else f"{a:.6g}" for a, b in ranges[:limit]]
    if len(ranges) > limit:
        parts.append(f"and {len(ranges) - limit} more")
    return ", ".join(parts)


def scan_warnings(profile: Profile, order: int) -> list[str]:
    """The WARNING notes about a non-finite profile (used before sampling by ``fit``/``compare``).

    Parameters
    ----------
    profile : Profile
        −2 ln L on the scan grid (:func:`profile_scan` or ``LagLimits.profile``).
    order : int
        The card's order I (for the unit s/TeV^I in the text).

    Returns
    -------
    list of str
        Empty when −2 ln L is finite on the whole scan; else one note naming the λ ranges and
        the fraction of scan points, and one more if λ = 0 itself is impossible.
    """
    lam, values = profile.arrays()
    ranges = infinite_ranges(lam, values)
    if not ranges:
        return []
    bad = int(np.sum(~np.isfinite(values)))
    notes = [f"WARNING: −2 ln L is +inf/NaN on {bad} of {values.size} scan points "
             f"({100.0 * bad / values.size:.3g} % of the scan): λ in {_ranges_text(ranges)} "
             f"s/TeV^{order}; there the template gives some event zero probability (empty "
             "bins of a tabulated template?), and anything read next to these ranges is set "
             "by the template's zeros, not by the data"]
    zero = np.flatnonzero(lam == 0.0)
    if zero.size and not math.isfinite(float(values[zero[0]])):
        notes.append("WARNING: −2 ln L(λ = 0) = +inf: the events are impossible without a lag "
                     "under this template, so any λ that makes them possible wins by an "
                     "infinite margin; λ ≠ 0 here is NOT a detection. Fix the template (fill or "
                     "smooth its empty bins, or add a background) before reading λ_min or the "
                     "limits")
    return notes


@dataclass(frozen=True)
class LagLimits:
    """Frequentist result for one dispersion card and one source or a combination.

    λ values in s TeV^-I, Λ in GeV and in units of E_P; ``None`` where unbounded.
    ``crossings`` lists every λ where the profile crosses L_min + 3.84 on the scan (the
    limits are the innermost two around λ_min); ``infinite_on_scan`` the ``[first, last]``
    grid points of each run where −2 ln L is +inf or NaN, ``infinite_fraction`` the fraction
    of scan points there, ``infinite_at_zero`` whether λ = 0 itself is impossible. ``profile``
    holds −2 ln L on the grid (not in :meth:`to_dict`: it may hold +inf; write it with
    ``bayeslag limits --profile-out``).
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
    crossings: tuple[float, ...] = field(default=())
    infinite_on_scan: tuple[tuple[float, float], ...] = field(default=())
    infinite_fraction: float = 0.0
    infinite_at_zero: bool = False
    profile: Profile | None = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The limits as a plain dict (for JSON output).

        Returns
        -------
        dict
            Every field by name (units as in the class docstring) except ``profile``, the
            tuples ``sources``, ``kappa_star``, ``notes``, ``crossings`` and
            ``infinite_on_scan`` as lists.
        """
        out = asdict(replace(self, profile=None))
        del out["profile"]
        out["sources"] = list(self.sources)
        out["kappa_star"] = list(self.kappa_star)
        out["notes"] = list(self.notes)
        out["crossings"] = list(self.crossings)
        out["infinite_on_scan"] = [list(r) for r in self.infinite_on_scan]
        return out


def _bisect(f: Any, a: float, b: float, target: float, iterations: int = 200) -> float:
    """The crossing of ``f = target`` in [a, b] by bisection; non-finite counts as above."""
    def above(x: float) -> bool:
        v = float(f(x))
        return not math.isfinite(v) or v >= target

    side_a = above(a)
    for _ in range(iterations):
        m = 0.5 * (a + b)
        if not a < m < b or b - a <= 1e-13 * max(abs(a), abs(b)):
            break
        if above(m) == side_a:
            a = m
        else:
            b = m
    return 0.5 * (a + b)


def _crossings(lam: np.ndarray, values: np.ndarray, target: float, limits: Sequence[float],
               f: Any) -> list[float]:
    """Every crossing of ``target``: the given limits, and the other grid sign changes refined."""
    above = ~np.isfinite(values) | (values >= target)
    out = list(limits)
    for k in np.flatnonzero(above[:-1] != above[1:]):
        a, b = float(lam[k]), float(lam[k + 1])
        if any(a <= x <= b for x in limits):
            continue  # the limit's own bracket (found by profile_search)
        out.append(_bisect(f, a, b, target))
    return sorted(out)


def _recrossing_notes(crossings: Sequence[float], low: float | None, high: float | None,
                      lam: np.ndarray, values: np.ndarray, f_min: float) -> list[str]:
    """WARNINGs where the profile falls back below L_min + 3.84 beyond a limit."""
    notes = []
    for label, limit, side in (("λ_lim,high", high, 1), ("λ_lim,low", low, -1)):
        if limit is None:
            continue
        beyond = sorted((c for c in crossings if side * (c - limit) > 0), key=lambda c: side * c)
        if not beyond:
            continue
        edge = float(lam[-1] if side > 0 else lam[0])
        pairs = [beyond[i:i + 2] for i in range(0, len(beyond), 2)]
        spans = [(p[0], p[1] if len(p) == 2 else edge) for p in pairs]
        parts = []
        for a, b in spans:
            lo, hi = min(a, b), max(a, b)
            inside = (lam >= lo) & (lam <= hi) & np.isfinite(values)
            depth = (f" (down to L_min + {float(np.min(values[inside])) - f_min:.3g})"
                     if np.any(inside) else "")
            parts.append(f"[{lo:.6g}, {hi:.6g}]{depth}")
        notes.append(f"WARNING: beyond {label} = {limit:.6g} the profile falls back below "
                     f"L_min + {DELTA_95} for λ in {', '.join(parts)}"
                     + (" (up to the scan edge)" if len(beyond) % 2 else "")
                     + ": the 95 % region is not one interval; the reported limit is the "
                     "innermost crossing around λ_min (see 'crossings' and the profile, "
                     "--profile-out)")
    return notes


def _limits_record(res: ProfileResult, card: DispersionCard, names: Sequence[str],
                   num_events: int, kappas: Sequence[float], H0: float,
                   inner: tuple[float, float] | None = None,
                   profile: Profile | None = None, f: Any = None,
                   blind: Sequence[str] = ()) -> LagLimits:
    f_min = float(res.f_min)
    diag: dict[str, Any] = {}
    if profile is not None:
        lam, values = profile.arrays()
        ranges = infinite_ranges(lam, values)
        if not math.isfinite(f_min):
            raise ProfileError(
                f"−2 ln L is +inf/NaN at every one of the {values.size} scanned λ in "
                f"[{lam[0]:.6g}, {lam[-1]:.6g}] s/TeV^{card.order} for {', '.join(names)}: the "
                "events are impossible under the template at every lag (events where the "
                "template is zero, e.g. empty bins of a tabulated template); no λ_min or "
                "limits exist. Fill or smooth the template's empty bins, add a background, "
                "or check the event selection")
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
    if blind:  # pulsars with k₁ = 0: no Λ limit when they are all the sources
        notes.append(no_first_order_note(card.name, blind, len(names), sub, sup))
        if len(blind) == len(names):
            sub = sup = None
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
    if profile is not None:
        scan_notes = scan_warnings(profile, card.order)
        notes.extend(scan_notes)
        crossings = _crossings(lam, values, f_min + DELTA_95,
                               [x for x in (low, high) if x is not None], f)
        notes.extend(_recrossing_notes(crossings, low, high, lam, values, f_min))
        diag = dict(crossings=tuple(crossings), infinite_on_scan=tuple(ranges),
                    infinite_fraction=float(np.mean(~np.isfinite(values))),
                    infinite_at_zero=any("λ = 0" in n for n in scan_notes), profile=profile)
    return LagLimits(
        model=card.name, order=card.order, sources=tuple(names), num_events=int(num_events),
        kappa_star=tuple(float(k) for k in kappas), H0=float(H0),
        lambda_min=lam_min, lambda_lim_low=low, lambda_lim_high=high,
        neg2logL_min=f_min,
        Lambda_limit_subluminal_GeV=sub, Lambda_limit_superluminal_GeV=sup,
        Lambda_limit_subluminal_EP=None if sub is None else sub / PLANCK_ENERGY_GEV,
        Lambda_limit_superluminal_EP=None if sup is None else sup / PLANCK_ENERGY_GEV,
        minimum_at_scan_edge=edge, notes=tuple(notes), **diag,
    )


@dataclass(frozen=True)
class _Setup:
    card: DispersionCard
    names: list[str]
    kappas: list[float]
    models: list[SourceModel]
    datas: list[EventData]
    grid: jax.Array  # μ for one source, λ for a combination
    num_events: int
    blind: tuple[str, ...] = ()  # pulsars with k₁ = 0 for this card (no first-order lag)


def _setup(datasets: Sequence[tuple[EventData, SourceCard | str]],
           model: DispersionCard | str, params: Mapping[str, float] | Sequence[float] | None,
           cosmo: Cosmology, num_grid: int, span: float,
           cards_models: Sequence[tuple[SourceCard, Any]] | None = None,
           grid: jax.Array | None = None) -> _Setup:
    require_x64()
    card = load(model)
    if cards_models is None:
        cards_models = [_card_and_model(s) for _, s in datasets]
    cards = [c for c, _ in cards_models]
    names = [c.name for c in cards]
    if len(set(names)) != len(names):
        raise ValueError(f"each source may appear once in a combination, got {names}")
    theta = None if params is None else card.parameter_vector(params)
    # finite, representable and nonzero, before anything is compiled; check_kappa's numpy
    # quadrature is the one kappa_star jits (the same nodes), so nothing is compiled per card
    for c in cards:  # a pulsar's z_eff must be made for this H0 (else Λ is silently off)
        check_H0(c, cosmo.H0)
    kappas = [float(check_kappa(card, c.redshift, theta, cosmo, nonzero=True, source=c.name))
              for c in cards]
    datas = [d for d, _ in datasets]
    num_events = int(sum(np.count_nonzero(np.asarray(d.mask)) for d in datas))
    if len(datasets) == 1:
        if kappas[0] == 0.0:
            raise ValueError(f"κ_*(z={cards[0].redshift}) = 0 for {card.name}: no constraint")
        if grid is None:
            grid = mu_grid(cards[0], card.order, num=num_grid, span=span)
    else:
        grid = lambda_grid(cards, kappas, card.order, num=num_grid, span=span)
    blind = no_first_order_pulsars(card, cards, theta)
    return _Setup(card, names, kappas, [m for _, m in cards_models], datas, grid, num_events,
                  blind)


def _lambda_profile(st: _Setup, values: Any) -> Profile:
    grid = np.asarray(st.grid, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    lam = grid / st.kappas[0] if len(st.datas) == 1 else grid
    order = np.argsort(lam, kind="stable")
    return Profile(lam=tuple(map(float, lam[order])), neg2logL=tuple(map(float, values[order])))


def _lambda_function(st: _Setup) -> Any:
    """λ ↦ −2 ln L (one compiled call per value; for refining extra crossings)."""
    if len(st.datas) == 1:
        k = st.kappas[0]
        return lambda lam: _source_value_jit(st.datas[0], st.models[0], st.card.order,
                                             jnp.asarray(lam * k, dtype=jnp.float64))
    return lambda lam: _combined_value_jit(st.datas, st.models, st.kappas, st.card.order,
                                           jnp.asarray(lam, dtype=jnp.float64))


def profile_scan(datasets: Sequence[tuple[EventData, SourceCard | str]],
                 model: DispersionCard | str,
                 params: Mapping[str, float] | Sequence[float] | None = None,
                 cosmo: Cosmology = DEFAULT_COSMOLOGY, *, num_grid: int = _GRID_POINTS,
                 span: float = _GRID_SPAN) -> Profile:
    """−2 ln L on the scan grid of :func:`lag_limits`, without the search (cheap).

    Parameters
    ----------
    datasets : sequence of (EventData, SourceCard or name)
        One entry per source; several entries give L_comb = Σ L_S.
    model : DispersionCard or name
    params : the card's parameter values (defaults if omitted)
    cosmo : Cosmology
    num_grid, span : the scan grid (as :func:`lag_limits`)

    Returns
    -------
    Profile
        The same grid and values as ``lag_limits(...).profile``; check it with
        :func:`scan_warnings`.
    """
    cosmo = as_cosmology(cosmo)
    st = _setup(datasets, model, params, cosmo, num_grid, span)
    if len(st.datas) == 1:
        values = _source_scan_jit(st.datas[0], st.models[0], st.card.order, st.grid)
    else:
        values = _combined_scan_jit(st.datas, st.models, st.kappas, st.card.order, st.grid)
    return _lambda_profile(st, values)


def lambda_neg2_log_likelihood(datasets: Sequence[tuple[Any, Any]],
                               model: DispersionCard | str, lam: Any,
                               params: Mapping[str, float] | Sequence[float] | None = None,
                               cosmo: Cosmology = DEFAULT_COSMOLOGY) -> np.ndarray:
    """L_comb(λ) = Σ_S L_S(λ κ_S) at the given λ values (the function :func:`lag_limits` scans).

    Parameters
    ----------
    datasets : sequence of (EventData, SourceCard or name) or (IRFData, IRFSource)
        One entry per source; DL3 data sets with an instrument response use the IRF
        likelihood (:mod:`bayeslag.irf`).
    model : DispersionCard or name
    lam : array_like [s TeV^-I]
    params : the card's parameter values (defaults if omitted)
    cosmo : Cosmology

    Returns
    -------
    ndarray
        −2 ln L at each λ (+inf where the data exclude it).
    """
    st = _setup(datasets, model, params, cosmo, 3, _GRID_SPAN)
    grid = jnp.atleast_1d(jnp.asarray(lam, dtype=jnp.float64))
    values = _combined_scan_jit(st.datas, st.models, st.kappas, st.card.order, grid)
    out = np.asarray(values, dtype=np.float64)
    return np.where(np.isnan(out), np.inf, out)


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
    num_grid, span : the scan grid: ``num_grid`` points on ±span × the lag scale

    Returns
    -------
    LagLimits
        With the profile on the grid and its diagnostics (module doc).

    Raises
    ------
    ProfileError
        −2 ln L is +inf/NaN on the whole scan (no λ_min exists).
    """
    cosmo = as_cosmology(cosmo)
    st = _setup(datasets, model, params, cosmo, num_grid, span)
    order = st.card.order
    if len(st.datas) == 1:
        res_mu, values = _source_profile_jit(st.datas[0], st.models[0], order, st.grid)
        res = lambda_result(res_mu, st.kappas[0])
        inner = (float(st.grid[1]) / st.kappas[0], float(st.grid[-2]) / st.kappas[0])
    else:
        res, values = _combined_profile_jit(st.datas, st.models, st.kappas, order, st.grid)
        inner = (float(st.grid[1]), float(st.grid[-2]))
    return _limits_record(res, st.card, st.names, st.num_events, st.kappas, cosmo.H0, inner,
                          profile=_lambda_profile(st, values), f=_lambda_function(st),
                          blind=st.blind)


def lag_limits_many(datasets: Sequence[tuple[EventData, SourceCard | str]],
                    models: Sequence[DispersionCard | str],
                    params: Mapping[str, Mapping[str, float] | Sequence[float]] | None = None,
                    cosmo: Cosmology = DEFAULT_COSMOLOGY, *, num_grid: int = _GRID_POINTS,
                    span: float = _GRID_SPAN) -> list[LagLimits]:
    """:func:`lag_limits` for several cards at once, the likelihood profiled once.

    One source: its profile in μ = λκ_S (scan, minimum and both crossings, searched exactly)
    does not depend on the card, so it is computed once and every card's result is
    ``lambda_result(profile, κ_card)`` — the same numbers as :func:`lag_limits` to rounding.
    Several sources: the combined search in λ depends on each card's ratios κ_S/κ_S', so it is
    made per card, exactly, by one compiled function that takes the κ_S as arguments (one
    compilation serves every card of an order).

    Parameters
    ----------
    datasets : sequence of (EventData, SourceCard or name)
    models : dispersion cards or names (cards of different orders are allowed; each order is
        profiled once)
    params : optional mapping card name → that card's parameter values
    cosmo, num_grid, span : as :func:`lag_limits`

    Returns
    -------
    list of LagLimits
        One per card, in the order of ``models``.
    """
    cosmo = as_cosmology(cosmo)
    cards = [load(m) for m in models]
    names = [c.name for c in cards]
    if len(set(names)) != len(names):
        raise ValueError(f"each card may appear once, got {names}")
    params = dict(params or {})
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise KeyError(f"parameters given for card(s) {', '.join(unknown)} that are not among "
                       f"the models {', '.join(names)}")
    if len(datasets) != 1:
        return [lag_limits(datasets, c, params.get(c.name), cosmo, num_grid=num_grid,
                           span=span) for c in cards]
    out = []
    cache: dict[int, tuple[Any, Any, Any]] = {}  # order → (μ result, μ values, μ grid) in numpy
    cards_models = [_card_and_model(s) for _, s in datasets]
    grids: dict[int, jax.Array] = {}  # order → the μ grid (card-independent)
    for card in cards:
        order = card.order
        if order not in grids:
            grids[order] = mu_grid(cards_models[0][0], order, num=num_grid, span=span)
        st = _setup(datasets, card, params.get(card.name), cosmo, num_grid, span, cards_models,
                    grids[order])
        if order not in cache:
            res_mu, values = _source_profile_jit(st.datas[0], st.models[0], order, st.grid)
            cache[order] = (ProfileResult(*(np.asarray(x) for x in res_mu)),
                            np.asarray(values), np.asarray(st.grid))
        res_mu, values, grid = cache[order]
        k = st.kappas[0]
        res = _lambda_result_np(res_mu, k)
        inner = (float(grid[1]) / k, float(grid[-2]) / k)
        out.append(_limits_record(res, card, st.names, st.num_events, st.kappas, cosmo.H0,
                                  inner, profile=_lambda_profile(st, values),
                                  f=_lambda_function(st), blind=st.blind))
    return out


def _lambda_result_np(res: ProfileResult, kappa: float) -> ProfileResult:
    """:func:`lambda_result` on host numbers (no device round trips); κ ≠ 0."""
    a, b = res.x_low / kappa, res.x_high / kappa
    return ProfileResult(x_min=res.x_min / kappa, f_min=res.f_min,
                         x_low=b if kappa < 0 else a, x_high=a if kappa < 0 else b,
                         curvature=res.curvature * kappa ** 2, at_edge=res.at_edge)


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
    cosmo = as_cosmology(cosmo)
    cards = [load(m) for m in models]
    orders = {c.order for c in cards}
    if len(orders) != 1:
        raise ValueError(f"all cards of a study must share one order, got {sorted(orders)}")
    (order,) = orders
    src_cards = {name: load_source(name) for name in batches}
    for sc in src_cards.values():  # a pulsar's z_eff must be made for this H0
        check_H0(sc, cosmo.H0)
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
