"""Chunk specifications of a study: plain data (picklable, hashable into seeds).

The grid chunks (one source × statistics × injection × block, with the seed :func:`chunk_seed`)
and the analysis chunks (statistics × injection × block, with each group's κ_*, λ scan grid and
prior half-width per card), their file keys and the rows of a block.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayeslag.cards import load
from bayeslag.frequentist import lambda_grid, mu_range
from bayeslag.physics import kappa_star
from bayeslag.sources import load_source
from bayeslag.study.config import FINE_WINDOW, LAMBDA_GRID, LAMBDA_SPAN, MU_SPAN, StudyConfig

__all__ = [
    "analysis_chunk_specs",
    "analysis_key",
    "block_rows",
    "chunk_seed",
    "chunk_specs",
    "grid_chunk_specs",
    "grid_key",
    "kappas",
    "prior_half_width",
]


def chunk_seed(seed: int, source: str, statistics: str, injection: str, block: int) -> int:
    """Deterministic simulation seed of one grid chunk (< 2^62; not the execution order)."""
    text = f"bayeslag.study/{seed}/{source}/{statistics}/{injection}/{block}"
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 2


def grid_key(statistics: str, injection: str, source: str, block: int) -> str:
    """File key of a grid chunk: ``<statistics>-<injection>-<source>-b<block, 5 digits>``."""
    return f"{statistics}-{injection}-{source}-b{block:05d}"


def analysis_key(statistics: str, injection: str, block: int) -> str:
    """File key of an analysis chunk: ``<statistics>-<injection>-b<block, 5 digits>``."""
    return f"{statistics}-{injection}-b{block:05d}"


def block_rows(config: StudyConfig, block: int) -> int:
    """Number of realisations of a block (``chunk_size``, or fewer for the last block)."""
    return min(config.chunk_size, config.realizations - block * config.chunk_size)


def grid_chunk_specs(config: StudyConfig) -> list[dict[str, Any]]:
    """The grid chunk specifications: one per (statistics, injection), source and block.

    Each holds its key, source, boost, injected card and λ [s TeV^-I], seed, the numbers of
    simulated and kept realisations, the μ grid's points and concentration, the order, the
    cosmology and the event-count mode.
    """
    specs = []
    for stat, inj in config.datasets:
        for source in config.sources:
            num, conc, fine = config.grid_spec(source, stat)
            for b in range(config.num_blocks):
                specs.append({
                    "key": grid_key(stat, inj, source, b), "source": source,
                    "boost": 1.0 if stat == "standard" else config.boost,
                    "model": config.injected_model if inj == "injected" else None,
                    "lam": config.lambda_injected if inj == "injected" else 0.0,
                    "seed": chunk_seed(config.seed, source, stat, inj, b),
                    "num_simulated": config.chunk_size, "num_kept": block_rows(config, b),
                    "grid_points": num + fine, "coarse_points": num, "fine_points": fine,
                    "grid_concentration": conc, "fine_window": FINE_WINDOW,
                    "order": config.order, "H0": config.H0, "Om0": config.Om0,
                    "mode": config.mode,
                })
    return specs


def kappas(config: StudyConfig) -> dict[str, dict[str, float]]:
    """κ_*(z) of each source under each card of the study, at the cards' default parameters.

    Parameters
    ----------
    config : StudyConfig
        The study's configuration (cards, sources, cosmology).

    Returns
    -------
    dict of str to dict of str to float
        Card name → source name → κ_*.
    """
    cosmo = config.cosmology
    return {m: {s: float(kappa_star(jnp.float64(load_source(s).redshift), load(m), None,
                                    cosmo))
                for s in config.sources} for m in config.models}


def prior_half_width(config: StudyConfig, model: str, sources: Sequence[str]) -> float:
    """Half-width of the uniform λ prior of one card and data group [s TeV^-I].

    Parameters
    ----------
    config : StudyConfig
        The study's configuration; its ``prior`` is the half-width unless ``"default"``.
    model : str
        Name of the dispersion card.
    sources : sequence of str
        Names of the group's sources.

    Returns
    -------
    float
        ``config.prior``, or the upper bound of
        :func:`bayeslag.numpyro_models.default_lambda_prior` of the card and sources.
    """
    if config.prior != "default":
        return float(config.prior)
    from bayeslag.numpyro_models import default_lambda_prior

    prior = default_lambda_prior(load(model), [load_source(s) for s in sources],
                                 config.cosmology)
    return float(prior.params["high"])


def _analysis_setup(config: StudyConfig) -> dict[str, Any]:
    """Per group and card: κ_S, the λ scan grid and the prior half-width (host side, once)."""
    kappa = kappas(config)
    order = config.order
    groups = {}
    for name, members in config.groups:
        per_model = []
        for m in config.models:
            ks = [kappa[m][s] for s in members]
            if all(k == 0.0 for k in ks):
                raise ValueError(f"κ_* = 0 for every source of {name!r} under {m}")
            w = prior_half_width(config, m, members)
            for s, k in zip(members, ks, strict=True):
                g_half = MU_SPAN * mu_range(load_source(s), order)
                if w * abs(k) > g_half:
                    raise ValueError(
                        f"the λ prior ±{w:g} of {m} reaches μ = {w * abs(k):g} s TeV^-{order} "
                        f"for {s}, beyond its likelihood grid (±{g_half:g}); use a narrower "
                        "prior")
            if len(members) == 1:
                lam_grid = np.zeros(LAMBDA_GRID[0])  # single sources are searched in μ
            else:
                lam_grid = np.asarray(lambda_grid([load_source(s) for s in members], ks, order,
                                                  num=LAMBDA_GRID[0], span=LAMBDA_SPAN,
                                                  concentration=LAMBDA_GRID[1]))
            per_model.append((ks, lam_grid, w))
        groups[name] = {
            "sources": list(members),
            "kappa": np.asarray([p[0] for p in per_model], dtype=np.float64),  # (M, S)
            "lam_grid": np.asarray([p[1] for p in per_model], dtype=np.float64),  # (M, G)
            "half_width": np.asarray([p[2] for p in per_model], dtype=np.float64),  # (M,)
        }
    # every statistics' grids of a source are refined to one node count (one compiled stage 2)
    def total(source: str, statistics: str) -> int:
        coarse, _, fine = config.grid_spec(source, statistics)
        return coarse + fine

    points = {s: max(total(s, st) for st, _ in config.datasets) for s in config.sources}
    return {"models": list(config.models), "groups": groups, "kappa": kappa,
            "quadrature_points": int(config.quadrature_points), "order": order,
            "grid_points": points}


def chunk_specs(config: StudyConfig) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The study's (grid, analysis) chunk specifications: plain dicts, in a fixed order."""
    return grid_chunk_specs(config), analysis_chunk_specs(config)


def analysis_chunk_specs(config: StudyConfig) -> list[dict[str, Any]]:
    """The analysis chunk specifications: one per (statistics, injection) and block.

    Each holds its key, statistics, injection, block, the keys of the grid chunks it reads (per
    source) and the setup shared by all chunks (cards, groups with their κ_*, λ scan grids and
    prior half-widths, quadrature points, order).
    """
    setup = _analysis_setup(config)
    return [{"key": analysis_key(stat, inj, b), "statistics": stat, "injection": inj,
             "block": b, "grid_keys": {s: grid_key(stat, inj, s, b) for s in config.sources},
             **setup}
            for stat, inj in config.datasets for b in range(config.num_blocks)]
