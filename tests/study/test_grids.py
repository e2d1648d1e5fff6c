"""Stage 1's two-stage μ grid: where the fine nodes go, that refining a grid leaves its
interpolant unchanged, and the two-stage interpolant against the exact likelihood."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayeslag._internal.rootfind import hermite_interpolant
from bayeslag.likelihood import EventData, profile_function
from bayeslag.sources import load_source
from bayeslag.study import StudyConfig, chunk_events, grid_chunk
from bayeslag.study.analysis import refine_grid
from bayeslag.study.grids import fine_nodes
from bayeslag.study.specs import grid_chunk_specs


def _parabola(x, centres, curvature=1.0):
    """L = curvature (x − c)², its derivative, one row per centre."""
    c = np.asarray(centres)[:, None]
    return curvature * (x[None, :] - c) ** 2, 2 * curvature * (x[None, :] - c)


def test_fine_nodes_cover_every_realisations_window_and_nothing_far():
    coarse = np.sinh(np.linspace(-3, 3, 21))  # sparse away from 0, as the study's sinh grids
    v, d = _parabola(coarse, [4.0, 5.0], curvature=4.0)
    fine = fine_nodes(coarse, v, d, 16, window=30.0)
    # L < min + 30 ⇔ |x − c| < √7.5 = 2.74: the union is [1.26, 7.74] (parabolas: the coarse
    # Hermite interpolant is exact), widened by one of 32 sub-points per coarse cell
    assert fine.shape == (16,) and np.all(np.diff(fine) > 0)
    assert 1.0 < fine[0] < 1.26 + 0.5 and 7.74 - 0.5 < fine[-1] < 8.0
    assert not np.isin(fine, coarse).any()
    # no finite row: the whole grid
    bad = np.full_like(v, np.nan)
    whole = fine_nodes(coarse, bad, d, 8, window=30.0)
    assert coarse[0] < whole[0] < whole[-1] < coarse[-1]
    assert whole[0] - coarse[0] < (coarse[-1] - coarse[0]) / 8


def test_a_fine_node_on_a_coarse_node_is_moved():
    coarse = np.linspace(-4.0, 4.0, 9)  # bracket [−4, 4]: 8 cells' midpoints are ±0.5, ±1.5…
    v = np.zeros((1, 9))
    v[0, [0, 8]] = 100.0  # window 30: nodes 1..7 inside, bracket widened to the whole grid
    fine = fine_nodes(coarse, v, np.zeros_like(v), 4, window=30.0)  # midpoints ±1, ±3: ties
    assert np.min(np.abs(fine[:, None] - coarse[None, :])) > 0.1


def test_refine_grid_keeps_the_interpolant():
    rng = np.random.default_rng(7)
    grid = np.sort(rng.uniform(-5.0, 5.0, 30))
    v, d = rng.normal(size=(3, 30)), rng.normal(size=(3, 30))
    x, vv, dd = refine_grid(grid, v, d, 101)
    assert x.shape == (101,) and vv.shape == dd.shape == (3, 101)
    assert np.all(np.diff(x) > 0) and np.isin(grid, x).all()
    q = jnp.linspace(grid[0], grid[-1], 4001)
    for r in range(3):
        a = jax.vmap(hermite_interpolant(jnp.asarray(grid), jnp.asarray(v[r]),
                                         jnp.asarray(d[r])))(q)
        b = jax.vmap(hermite_interpolant(jnp.asarray(x), jnp.asarray(vv[r]),
                                         jnp.asarray(dd[r])))(q)
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=0, atol=1e-12)
    same = refine_grid(grid, v, d, 30)
    assert same[0] is grid and same[1] is v


@pytest.mark.slow  # ~7 s; run by .ci/run (the default run stays inside 5 minutes)
def test_two_stage_grid_matches_the_exact_likelihood():
    """GRB 090510 boosted ×10 with the JP Planck lag (seed of the study's first chunk): the
    stage-1 grid (65 sinh + 65 fine nodes) is the exact L_S at its nodes, and its Hermite
    interpolant is within 1e-3 of the exact L_S wherever L_S < L_min + 4 (where the 3.84
    limits are found; measured 1.9e-5, benchmarks/study_grid_accuracy.py)."""
    src = "grb090510_lat"
    cfg = StudyConfig(realizations=4, chunk_size=4, sources=(src,), statistics=(),
                      injected_statistics=("boosted",))
    spec = grid_chunk_specs(cfg)[0]
    assert spec["coarse_points"] == 65 and spec["fine_points"] == 65
    res = grid_chunk(spec)
    events = chunk_events(spec)
    model = load_source(src).model()
    exact = jax.jit(lambda data, xs: jax.lax.map(
        lambda x: profile_function(data, model, 1)(x), xs, batch_size=128))
    grid = res["grid"]
    assert grid.shape == (130,) and np.all(np.diff(grid) > 0)
    for r in range(4):
        data = EventData(*(a[r] for a in events))
        np.testing.assert_allclose(res["values"][r, ::13],
                                   np.asarray(exact(data, jnp.asarray(grid[::13]))),
                                   rtol=1e-12, atol=1e-9)
        i = int(np.argmin(res["values"][r]))
        x = np.linspace(grid[max(i - 8, 0)], grid[min(i + 8, grid.size - 1)], 801)
        f = np.asarray(exact(data, jnp.asarray(x)))
        h = jax.vmap(hermite_interpolant(jnp.asarray(grid), jnp.asarray(res["values"][r]),
                                         jnp.asarray(res["derivatives"][r])))(jnp.asarray(x))
        sel = f < np.nanmin(f) + 4.0
        assert sel.sum() > 50  # the 3.84 interval is resolved by the reference nodes
        assert np.max(np.abs(np.asarray(h)[sel] - f[sel])) < 1e-3
