"""Fixed-iteration, vmappable 1-D minimisation and root finding for smooth profiles.

The frequentist analysis (paper sec. III.B) needs, for a profile f(x) = −2 log L, the minimum
x_min and the two crossings f(x) = f(x_min) + Δ. A coarse grid locates the global basin, then a
safeguarded Newton iteration (bisection whenever a Newton step would leave the bracket) polishes
each point. Everything is jnp with fixed trip counts, so the whole search vmaps over data sets.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class ProfileResult(NamedTuple):
    """Minimum and Δ-crossings of a 1-D profile; a NaN limit means no crossing in the range."""

    x_min: jax.Array
    f_min: jax.Array
    x_low: jax.Array
    x_high: jax.Array
    curvature: jax.Array  # f''(x_min)
    at_edge: jax.Array  # True if the minimum sits on the edge of the scanned range


def _d1_d2(f: Callable[[jax.Array], jax.Array], x: jax.Array):
    """f, f', f'' at x by forward mode (one input: cheaper than reverse mode over many events)."""
    one = jnp.ones_like(x)

    def first(y):
        return jax.jvp(f, (y,), (one,))

    (val, d1), (_, d2) = jax.jvp(first, (x,), (one,))
    return val, d1, d2


def _value_and_derivative(f: Callable[[jax.Array], jax.Array], x: jax.Array):
    return jax.jvp(f, (x,), (jnp.ones_like(x),))


def _minimise_bracketed(f, lo, hi, x0, iterations, xtol=1e-12):
    """Safeguarded Newton on f' in [lo, hi] from x0; stops when the step < xtol·scale.

    Returns (x, f(x), f''(x)) at the point it stops at: the loop evaluates f, f', f'' once per
    point, the last one included, so the program holds one copy of the second-order
    evaluation (the points and the numbers are those of a loop that moves and then evaluates
    its end point once more).
    """
    nan = jnp.full_like(x0, jnp.nan)

    def cond(state):
        return ~state[5]

    def body(state):
        k, lo, hi, x, step, _, _, _ = state
        val, d1, d2 = _d1_d2(f, x)
        # the negation of a loop condition `k < iterations and |step| > tol`: a NaN step
        # (a NaN bracket) stops at once, as that loop did
        stop = (k >= iterations) | ~(jnp.abs(step) > xtol * (jnp.abs(x) + (hi - lo)))
        # keep the bracket on the minimum: f' < 0 means the minimum is to the right
        lo2 = jnp.where(d1 < 0, x, lo)
        hi2 = jnp.where(d1 < 0, hi, x)
        newton = x - d1 / jnp.where(d2 > 0, d2, jnp.inf)
        ok = (d2 > 0) & (newton > lo2) & (newton < hi2) & jnp.isfinite(newton)
        x_new = jnp.where(ok, newton, 0.5 * (lo2 + hi2))
        x_new = jnp.where(d1 == 0, x, x_new)
        return (k + 1, jnp.where(stop, lo, lo2), jnp.where(stop, hi, hi2),
                jnp.where(stop, x, x_new), jnp.where(stop, step, x_new - x), stop, val, d2)

    state = (0, lo, hi, x0, jnp.asarray(jnp.inf, dtype=jnp.float64) * jnp.ones_like(x0),
             jnp.zeros_like(x0, dtype=bool), nan, nan)
    _, _, _, x, _, _, val, d2 = jax.lax.while_loop(cond, body, state)
    return x, val, d2


def _root_bracketed(f, target, lo, hi, f_lo, f_hi, iterations, xtol=1e-12):
    """Root of f(x) − target in [lo, hi] where the sign changes (safeguarded Newton).

    ``f_lo`` and ``f_hi`` are f at the bracket's ends (known to the caller: grid values or the
    minimum), so that the program evaluates f only inside the loop.
    """
    f_lo = f_lo - target
    f_hi = f_hi - target

    def cond(state):
        k, lo, hi, _, x, step = state
        return (k < iterations) & (jnp.abs(step) > xtol * (jnp.abs(x) + (hi - lo)))

    def body(state):
        k, lo, hi, f_lo, x, _ = state
        val, d1 = _value_and_derivative(f, x)
        r = val - target
        same = jnp.sign(r) == jnp.sign(f_lo)
        lo2 = jnp.where(same, x, lo)
        f_lo2 = jnp.where(same, r, f_lo)
        hi2 = jnp.where(same, hi, x)
        newton = x - r / d1
        ok = (newton > lo2) & (newton < hi2) & jnp.isfinite(newton)
        x_new = jnp.where(ok, newton, 0.5 * (lo2 + hi2))
        x_new = jnp.where(r == 0, x, x_new)
        return k + 1, lo2, hi2, f_lo2, x_new, x_new - x

    x0 = 0.5 * (lo + hi)
    state = (0, lo, hi, f_lo, x0, jnp.asarray(jnp.inf, dtype=jnp.float64) * jnp.ones_like(x0))
    root = jax.lax.while_loop(cond, body, state)[4]
    # no sign change in the bracket: there is no crossing to report
    return jnp.where(jnp.sign(f_lo) == jnp.sign(f_hi), jnp.nan, root)


#: How much lower [in f] a candidate minimum of :func:`profile_search` must be to replace the
#: grid's: far above the ~1e-12 to which both converge on the same basin.
CANDIDATE_MARGIN = 1e-8


def profile_search(f: Callable[[jax.Array], jax.Array], grid: jax.Array, delta: float = 3.84,
                   newton_iterations: int = 40, values: jax.Array | None = None,
                   candidates: jax.Array | None = None) -> ProfileResult:
    """Minimum and Δ-crossings of ``f`` on the range of ``grid`` (sorted, 1-D).

    The grid must resolve the profile's basin (a few points inside the Δ-interval); the refined
    points are exact to the iteration's convergence (~1e-12 relative for smooth profiles).
    A crossing that does not occur inside the grid range is returned as NaN ("unbounded").
    ``values`` may pass f on the grid when it is already known (they must be f's values
    there: the crossings' brackets take their end values from them). Non-finite values count
    as +inf, above every target (a NaN or −inf grid value next to a crossing no longer
    decides the bracket's sign as a fresh evaluation of f there would have).

    ``candidates`` (C, 3): brackets ``[lo, hi, x0]`` where the minimum may also lie, for a
    basin narrower than the grid's cells that is known from elsewhere (a combination of
    sources: each member's own minimum, :mod:`bayeslag.study.analysis`). Each is minimised
    like the grid's best cell (so each bracket must hold one basin, as a grid cell does), and
    one replaces the grid's minimum only where its value is
    lower by more than :data:`CANDIDATE_MARGIN` (so a grid that resolves the basin gives the
    same numbers as without candidates). The crossings are then bracketed from it.

    The program holds f at most three times: the grid scan (unless ``values`` are given), one
    second-order evaluation in the minimiser (the grid's best cell and every candidate are
    minimised side by side, :func:`jax.vmap`) and one first-order evaluation in the root
    finder (both crossings side by side); this keeps the compiled search small, which is
    what a command's stored program costs to load.
    """
    values = jax.lax.map(f, grid) if values is None else values
    values = jnp.where(jnp.isfinite(values), values, jnp.inf)
    n = grid.shape[0]
    i = jnp.argmin(values)
    lo = grid[jnp.maximum(i - 1, 0)]
    hi = grid[jnp.minimum(i + 1, n - 1)]
    if candidates is None:
        x_ref, f_ref, curv = _minimise_bracketed(f, lo, hi, grid[i], newton_iterations)
    else:
        # lanes: the grid's best cell, the best grid point itself (a bracket of one point:
        # f'' there, for when it is the minimum reported) and the candidates
        g_i = grid[i][None]
        xs, fs, cs = jax.vmap(
            lambda a, b, x0: _minimise_bracketed(f, a, b, x0, newton_iterations))(
            jnp.concatenate([lo[None], g_i, candidates[:, 0]]),
            jnp.concatenate([hi[None], g_i, candidates[:, 1]]),
            jnp.concatenate([g_i, g_i, candidates[:, 2]]))
        x_ref, f_ref, curv = xs[0], fs[0], cs[0]
    # never report a refined minimum worse than the best grid point
    better_grid = values[i] < f_ref
    x_min = jnp.where(better_grid, grid[i], x_ref)
    f_min = jnp.minimum(values[i], f_ref)
    took = jnp.asarray(False)
    if candidates is not None:
        curv = jnp.where(better_grid, cs[1], curv)  # f'' at the x_min reported
        for c in range(2, candidates.shape[0] + 2):
            f_c = fs[c]
            take = jnp.isfinite(f_c) & (f_c < f_min - CANDIDATE_MARGIN)
            x_min = jnp.where(take, xs[c], x_min)
            f_min = jnp.where(take, f_c, f_min)
            curv = jnp.where(take, cs[c], curv)
            took = took | take
    target = f_min + delta
    above = values >= target
    # Brackets start at the refined minimum, not at the best grid point: when the interval is
    # narrower than the grid spacing, that grid point may itself lie above the target.
    right = above & (grid > x_min)
    j_r = jnp.where(jnp.any(right), jnp.argmax(right), n - 1)
    below_r = grid[jnp.maximum(j_r - 1, 0)]
    lo_r = jnp.maximum(below_r, x_min)
    f_lo_r = jnp.where(below_r >= x_min, values[jnp.maximum(j_r - 1, 0)], f_min)
    left = above & (grid < x_min)
    j_l = jnp.where(jnp.any(left), n - 1 - jnp.argmax(left[::-1]), 0)
    above_l = grid[jnp.minimum(j_l + 1, n - 1)]
    hi_l = jnp.minimum(above_l, x_min)
    f_hi_l = jnp.where(above_l <= x_min, values[jnp.minimum(j_l + 1, n - 1)], f_min)
    roots = jax.vmap(lambda a, b, fa, fb: _root_bracketed(f, target, a, b, fa, fb,
                                                           newton_iterations))(
        jnp.stack([lo_r, grid[j_l]]), jnp.stack([grid[j_r], hi_l]),
        jnp.stack([f_lo_r, values[j_l]]), jnp.stack([values[j_r], f_hi_l]))
    x_high = jnp.where(jnp.any(right), roots[0], jnp.nan)
    x_low = jnp.where(jnp.any(left), roots[1], jnp.nan)
    return ProfileResult(x_min=x_min, f_min=f_min, x_low=x_low, x_high=x_high, curvature=curv,
                         at_edge=((i == 0) | (i == n - 1)) & ~took)


def hermite_interpolant(grid: jax.Array, values: jax.Array, derivatives: jax.Array
                        ) -> Callable[[jax.Array], jax.Array]:
    """Piecewise cubic Hermite interpolant through (grid, values, derivatives); NaN outside.

    C¹, exact for cubics; the error on a smooth f is ≤ h⁴ max|f⁗| / 384 per interval.
    """
    n = grid.shape[0]

    def interp(x):
        j = jnp.clip(jnp.searchsorted(grid, x, side="right") - 1, 0, n - 2)
        x0, x1 = grid[j], grid[j + 1]
        h = x1 - x0
        s = (x - x0) / h
        h00 = (1 + 2 * s) * (1 - s) ** 2
        h10 = s * (1 - s) ** 2
        h01 = s * s * (3 - 2 * s)
        h11 = s * s * (s - 1)
        val = (h00 * values[j] + h10 * h * derivatives[j] + h01 * values[j + 1]
               + h11 * h * derivatives[j + 1])
        inside = (x >= grid[0]) & (x <= grid[-1])
        return jnp.where(inside, val, jnp.nan)

    return interp


def hermite_refine(grid: np.ndarray, values: np.ndarray, derivatives: np.ndarray, num: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same cubic Hermite interpolant on ``num`` ≥ n nodes (NumPy, float64).

    Nodes are added inside the widest cells (each original cell cut into equal parts), with
    the interpolant's own value and derivative there (the basis of :func:`hermite_interpolant`):
    a cubic restricted to a sub-cell is the Hermite cubic of its ends, so the interpolant is
    unchanged (to rounding). ``values`` and ``derivatives`` are (R, n), one row per function.
    """
    n = grid.shape[0]
    if num <= n:
        return grid, values, derivatives
    width = np.diff(grid)
    parts = np.ones(n - 1, dtype=np.int64)
    for _ in range(num - n):
        parts[np.argmax(width / parts)] += 1
    cell = np.repeat(np.arange(n - 1), parts)
    k = np.concatenate([np.arange(p) for p in parts])
    s = k / parts[cell]  # position in the original cell, 0 at its start
    x = np.append(grid[cell] + s * width[cell], grid[-1])
    h = width[cell]
    v0, v1 = values[:, cell], values[:, cell + 1]
    d0, d1 = derivatives[:, cell] * h, derivatives[:, cell + 1] * h
    h00, h10 = (1 + 2 * s) * (1 - s) ** 2, s * (1 - s) ** 2
    h01, h11 = s * s * (3 - 2 * s), s * s * (s - 1)
    val = h00 * v0 + h10 * d0 + h01 * v1 + h11 * d1
    # d/dx = (1/h) d/ds
    dv = ((6 * s * s - 6 * s) * v0 + (3 * s * s - 4 * s + 1) * d0 + (6 * s - 6 * s * s) * v1
          + (3 * s * s - 2 * s) * d1) / h
    # at the original nodes (s = 0) keep the stored numbers exactly
    at_node = k == 0
    val = np.where(at_node, v0, val)
    dv = np.where(at_node, derivatives[:, cell], dv)
    val = np.concatenate([val, values[:, -1:]], axis=1)
    dv = np.concatenate([dv, derivatives[:, -1:]], axis=1)
    return x, val, dv


def values_and_derivatives(f: Callable[[jax.Array], jax.Array], grid: jax.Array
                           ) -> tuple[jax.Array, jax.Array]:
    """Values and derivatives (f, f') on a grid by forward mode, one grid point at a time.

    Memory ~ one evaluation.
    """
    return jax.lax.map(lambda x: _value_and_derivative(f, x), grid)
