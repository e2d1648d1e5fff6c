"""The paper's frequentist limits (L(λ_lim) = L(λ_min) + 3.84) with the IRF likelihood.

Mirrors :func:`bayeslag.frequentist.lag_limits` (same scan grid construction, the same
:func:`bayeslag._internal.rootfind.profile_search`) and returns a plain dict with the keys of
``LagLimits.to_dict()``. Several IRF sources (e.g. groups of runs) combine by summing
L_S(λ κ_S); runs with different IRFs already combine inside one source through its segments.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp

from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import sinh_grid
from bayeslag._internal.rootfind import profile_search
from bayeslag.cards import load
from bayeslag.irf.likelihood import IRFData, IRFSource, irf_profile_function
from bayeslag.physics import (
    DEFAULT_COSMOLOGY,
    PLANCK_ENERGY_GEV,
    Cosmology,
    check_kappa,
    delay,
    kappa_star,
    scale_from_lambda,
)

__all__ = ["DELTA_95", "irf_lag_limits", "irf_mu_range"]

DELTA_95 = 3.84
_GRID_POINTS = 65
_GRID_SPAN = 4.0
_GRID_CONCENTRATION = 6.0


def irf_mu_range(source: IRFSource, order: int) -> float:
    """μ [s TeV^-I] that moves a photon at the window's top reconstructed energy by the window."""
    c = source.card
    return float(c.t_max - c.t_min) / abs(float(delay(c.e_max, 1.0, 1.0, order, c.e_ref)))


def _none(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _search(datas, models, kappas, order, grid):
    fns = [irf_profile_function(d, m, order) for d, m in zip(datas, models, strict=True)]

    def f(lam):
        return sum((fn(lam * k) for fn, k in zip(fns, kappas, strict=True)),
                   jnp.asarray(0.0))

    return profile_search(f, grid, DELTA_95)


_search_jit = jax.jit(_search, static_argnums=(3,))


def irf_lag_limits(datasets: Sequence[tuple[IRFData, IRFSource]], model_card: Any,
                   params: Mapping[str, float] | Sequence[float] | None = None,
                   cosmo: Cosmology = DEFAULT_COSMOLOGY, *, num_grid: int = _GRID_POINTS,
                   span: float = _GRID_SPAN) -> dict[str, Any]:
    """λ_min and both 95 % limits with the IRF likelihood, one source or a combination.

    Parameters
    ----------
    datasets : sequence of (IRFData, IRFSource)
    model_card : DispersionCard or name
    params : the card's parameter values (defaults if omitted)
    cosmo : Cosmology
    num_grid, span : scan grid (as in bayeslag.frequentist)

    Returns
    -------
    dict
        The keys of ``bayeslag.frequentist.LagLimits.to_dict()`` (λ in s TeV^-I, Λ in GeV
        and E_P, None where unbounded).
    """
    require_x64()
    card = load(model_card)
    sources = [s for _, s in datasets]
    names = [s.name for s in sources]
    if len(set(names)) != len(names):
        raise ValueError(f"each source may appear once in a combination, got {names}")
    for s in sources:
        if s.order != card.order:
            raise ValueError(f"source '{s.name}' was built for order {s.order}, the card "
                             f"{card.name} has order {card.order}")
    theta = None if params is None else card.parameter_vector(params)
    for s in sources:
        check_kappa(card, s.card.redshift, theta, cosmo, nonzero=True, source=s.name)
    kappas = [float(kappa_star(s.card.redshift, card, theta, cosmo)) for s in sources]
    widths = [span * irf_mu_range(s, card.order) / abs(k) for s, k in
              zip(sources, kappas, strict=True)]
    grid = sinh_grid(min(widths), num_grid, _GRID_CONCENTRATION)
    datas = [d for d, _ in datasets]
    res = _search_jit(datas, [s.model for s in sources], jnp.asarray(kappas), card.order, grid)
    lam_min, low, high = _none(res.x_min), _none(res.x_low), _none(res.x_high)
    notes: list[str] = []
    sub = sup = None
    if high is None:
        notes.append("λ_lim,high unbounded: L never rises by 3.84 on the positive side inside "
                     "the scanned range, no subluminal limit")
    elif high > 0:
        sub = float(scale_from_lambda(high, card.order, cosmo.H0))
    else:
        notes.append("λ_lim,high ≤ 0: the interval excludes every subluminal λ")
    if low is None:
        notes.append("λ_lim,low unbounded: no superluminal limit")
    elif low < 0:
        sup = float(scale_from_lambda(low, card.order, cosmo.H0))
    else:
        notes.append("λ_lim,low ≥ 0: the interval excludes every superluminal λ")
    edge = bool(res.at_edge)
    if edge:
        notes.append("WARNING: the minimum lies at the edge of the scanned range")
    notes.append("instrument response included (bayeslag.irf)")
    return {
        "model": card.name, "order": card.order, "sources": names,
        "num_events": int(sum(int(jnp.sum(d.mask)) for d in datas)),
        "kappa_star": kappas, "H0": float(cosmo.H0),
        "lambda_min": lam_min, "lambda_lim_low": low, "lambda_lim_high": high,
        "neg2logL_min": float(res.f_min),
        "Lambda_limit_subluminal_GeV": sub, "Lambda_limit_superluminal_GeV": sup,
        "Lambda_limit_subluminal_EP": None if sub is None else sub / PLANCK_ENERGY_GEV,
        "Lambda_limit_superluminal_EP": None if sup is None else sup / PLANCK_ENERGY_GEV,
        "minimum_at_scan_edge": edge, "notes": notes,
    }
