"""Stage 1 of the study: simulate grid chunks and compute their likelihood grids.

Simulate one grid chunk (:func:`chunk_events`) and compute each realization's exact
L_S(μ) = −2 ln L_S and dL_S/dμ on the source's fixed sinh-spaced μ grid
(:func:`source_mu_grid`, :func:`grid_chunk`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from functools import cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import chunked, sinh_grid
from bayeslag.frequentist import mu_range, source_grid_profile
from bayeslag.likelihood import EventData
from bayeslag.physics import Cosmology
from bayeslag.sources import load_source
from bayeslag.study.config import INNER_BATCH, MU_SPAN

__all__ = ["chunk_events", "grid_chunk", "source_mu_grid"]


def source_mu_grid(source: str, order: int, num: int, concentration: float) -> np.ndarray:
    """The study's μ grid of a source [s TeV^-I].

    ±4.05 × :func:`bayeslag.frequentist.mu_range`, sinh spacing.
    """
    return np.asarray(sinh_grid(MU_SPAN * mu_range(load_source(source), order), num,
                                 concentration))


@cache
def _grid_fn(source: str, order: int) -> Callable:
    model = load_source(source).model()

    return jax.jit(jax.vmap(lambda d, g: source_grid_profile(d, model, order, g),
                            in_axes=(0, None)))


def chunk_events(spec: Mapping[str, Any]) -> EventData:
    """The simulated events of one grid chunk, EventData (R, N).

    The realisations behind its likelihood grids (e.g. to rerun a realisation with NUTS).
    """
    from bayeslag.simulate import simulate

    cosmo = Cosmology.flat(spec["H0"], spec["Om0"])
    batch = simulate(int(spec["seed"]), spec["source"], spec["model"], float(spec["lam"]),
                     boost=float(spec["boost"]), num_realizations=int(spec["num_simulated"]),
                     mode=spec["mode"], cosmo=cosmo)
    keep = int(spec["num_kept"])
    return EventData(jnp.asarray(batch.time[:keep]), jnp.asarray(batch.energy[:keep]),
                     jnp.asarray(batch.mask[:keep]))


def grid_chunk(spec: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Stage 1 for one chunk: simulate, then L_S(μ) and dL_S/dμ on the μ grid (exact).

    Parameters
    ----------
    spec : mapping
        One entry of the study's grid specifications (source, boost, model, lam [s TeV^-I],
        seed, num_simulated, num_kept, grid_points, grid_concentration, order, H0, Om0, mode).

    Returns
    -------
    dict with ``grid`` (n_mu,) [s TeV^-I], ``values`` and ``derivatives`` (R, n_mu) float64
    [−2 ln L and its μ derivative], ``num_events`` (R,) and ``seconds`` (simulation, grid).
    """
    require_x64()
    t0 = time.perf_counter()
    data = chunk_events(spec)
    keep = int(spec["num_kept"])
    t1 = time.perf_counter()
    grid = source_mu_grid(spec["source"], int(spec["order"]), int(spec["grid_points"]),
                          float(spec["grid_concentration"]))
    fn = _grid_fn(spec["source"], int(spec["order"]))
    g = jnp.asarray(grid)
    values, derivs = chunked(lambda d: fn(d, g), (data,), keep,
                              min(INNER_BATCH, int(spec["num_simulated"])))
    t2 = time.perf_counter()
    return {"grid": grid, "values": np.asarray(values, dtype=np.float64),
            "derivatives": np.asarray(derivs, dtype=np.float64),
            "num_events": np.asarray(np.sum(data.mask, axis=1), dtype=np.int64),
            "seconds": np.asarray([t1 - t0, t2 - t1])}
