"""An exact-to-tolerance interpolant of one source's likelihood L_S(μ) (the fast path).

A source whose emission profile, spectra and background fractions are fixed has a likelihood
that depends on every lag parameter only through μ = λκ_*(z) + μ_int (propagation plus
intrinsic lag, :func:`bayeslag.physics.intrinsic_mu`). :func:`build_interpolant` tabulates
L_S(μ) = −2 ln L and its derivative on adaptively refined nodes (exact values from
:func:`bayeslag.likelihood.profile_function`) and :func:`interpolant_value` evaluates the
piecewise cubic Hermite interpolant: a sampler then pays microseconds per source and
evaluation instead of a pass over the events.

Error bound. Refinement bisects every interval whose midpoint value differs from the
interpolant by more than ``tol``/2 (where L_S is within ``focus`` of its minimum) or more than
``tol_far``/2 × (L_S − min L_S) (elsewhere), until no interval does (intervals narrower than
1e-7 of the range are left: there L_S(μ) jumps, as it does where an event crosses a step of
the template, and their number and total width are reported); the largest midpoint error of
the last check is
returned as ``max_error`` (the cubic Hermite error is O(h⁴) and peaks near the midpoint; a
denser check found the largest error of an interval up to 1.4 × its midpoint error, hence the
factor 1/2: the error stays below ``tol``). Outside
[μ_lo, μ_hi] the interpolant continues linearly with the end slope plus a steep quadratic wall,
which a sampler treats as no support: the range is chosen from the priors so that it holds
all but a negligible prior mass (:meth:`bayeslag.numpyro_models.LagModel.mu_ranges`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag.likelihood import EventData, profile_function
from bayeslag.sources import SourceModel

__all__ = ["InterpolantError", "MuInterpolant", "build_interpolant", "function_interpolant",
           "interpolant_value"]


class InterpolantError(ValueError):
    """The μ interpolant cannot be built on the requested range.

    The likelihood is infinite on too much of it, or it would need too many nodes: use the
    exact likelihood there (``likelihood="auto"`` does).
    """

#: Tolerance in −2 ln L near the minimum (within ``focus``): 1e-3, i.e. 5e-4 in ln L, far below
#: the Monte Carlo error of any posterior quantile or evidence estimate.
DEFAULT_TOL = 1e-3
#: Relative tolerance where L_S exceeds its minimum by more than ``focus`` (the likelihood is
#: below e^-100 of its maximum there): error ≤ this × (L_S − min L_S).
DEFAULT_TOL_FAR = 1e-3
DEFAULT_FOCUS = 200.0
_MAX_NODES = 1 << 14
#: Intervals narrower than this fraction of the range are not split further: L_S(μ) jumps
#: where an event crosses a step of the template (a power-law start, a table edge), which no
#: smooth interpolant follows; such intervals are counted in ``info["unresolved"]``.
_MIN_WIDTH = 1e-7
_CHUNK = 64  # μ points per call of the compiled evaluator
_WALL = 1e6  # −2 ln L added per squared range length outside [μ_lo, μ_hi]
#: Refinement target as a fraction of tol: an interval's midpoint error understates its largest
#: error by up to 1.4× where L⁽⁴⁾ varies inside it (GRB 090510: 1.05e-3 at tol 1e-3, measured
#: with 64 points per interval; tests/numpyro_models/test_intrinsic.py)
_SAFETY = 0.5


class MuInterpolant(NamedTuple):
    """Nodes, values and slopes of a piecewise cubic Hermite interpolant of L_S(μ) (a pytree).

    Attributes
    ----------
    nodes : array (M,) [s TeV^-I]
    values : array (M,)
        L_S(μ) = −2 ln L at the nodes.
    slopes : array (M,)
        dL_S/dμ at the nodes.
    """

    nodes: Any
    values: Any
    slopes: Any


def interpolant_value(interp: MuInterpolant, mu: jax.Array) -> jax.Array:
    """L_S(μ) from the interpolant (jit-able, differentiable; scalar or array μ)."""
    x = jnp.asarray(interp.nodes)
    y = jnp.asarray(interp.values)
    d = jnp.asarray(interp.slopes)
    mu = jnp.asarray(mu, dtype=jnp.float64)
    lo, hi = x[0], x[-1]
    inside = jnp.clip(mu, lo, hi)
    k = jnp.clip(jnp.searchsorted(x, inside, side="right") - 1, 0, x.shape[0] - 2)
    h = x[k + 1] - x[k]
    s = (inside - x[k]) / h
    s2, s3 = s * s, s * s * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = -2 * s3 + 3 * s2
    h11 = s3 - s2
    value = h00 * y[k] + h10 * h * d[k] + h01 * y[k + 1] + h11 * h * d[k + 1]
    below, above = mu - lo, mu - hi
    width = hi - lo
    wall = jnp.where(mu < lo, d[0] * below + _WALL * (below / width) ** 2, 0.0) + jnp.where(
        mu > hi, d[-1] * above + _WALL * (above / width) ** 2, 0.0)
    return value + wall


def _hermite_np(x: np.ndarray, y: np.ndarray, d: np.ndarray, mu: np.ndarray) -> np.ndarray:
    k = np.clip(np.searchsorted(x, mu, side="right") - 1, 0, x.size - 2)
    h = x[k + 1] - x[k]
    s = (mu - x[k]) / h
    return ((2 * s**3 - 3 * s**2 + 1) * y[k] + (s**3 - 2 * s**2 + s) * h * d[k]
            + (-2 * s**3 + 3 * s**2) * y[k + 1] + (s**3 - s**2) * h * d[k + 1])


_EVALUATORS: dict[Any, Any] = {}


def _evaluator(source: SourceModel, order: int, data: EventData) -> Any:
    def value_and_slope(mu, d, src):
        f = profile_function(d, src, order)
        return jax.value_and_grad(f)(mu)

    key = (order, jax.tree_util.tree_structure(source),
           tuple(np.shape(x) for x in jax.tree_util.tree_leaves((data, source))))
    fn = _EVALUATORS.get(key)
    if fn is None:
        fn = jax.jit(lambda mus, d, src: jax.lax.map(
            lambda m: value_and_slope(m, d, src), mus, batch_size=8))
        _EVALUATORS[key] = fn
    return fn


def build_interpolant(data: EventData, source: SourceModel, order: int, mu_lo: float,
                      mu_hi: float, *, tol: float = DEFAULT_TOL,
                      tol_far: float = DEFAULT_TOL_FAR, focus: float = DEFAULT_FOCUS,
                      num_start: int = 129) -> tuple[MuInterpolant, dict[str, Any]]:
    """Tabulate L_S(μ) on [μ_lo, μ_hi] to a stated accuracy (see the module docstring).

    Parameters
    ----------
    data : EventData
        One source's events (1-D, padded and masked).
    source : SourceModel
        The source with every field fixed.
    order : int
        Order I of the lag.
    mu_lo, mu_hi : float [s TeV^-I]
        Range of μ the interpolant must cover.
    tol, tol_far, focus : float
        Midpoint tolerance in −2 ln L within ``focus`` of the minimum, and relative tolerance
        (of L_S − min L_S) elsewhere.
    num_start : int
        Nodes of the first, uniform grid.

    Returns
    -------
    interp : MuInterpolant
    info : dict
        ``num_nodes``, ``max_error`` (largest midpoint error of the last check, in −2 ln L,
        over the resolved intervals within ``focus`` of the minimum), ``max_error_far``,
        ``unresolved`` (intervals at the smallest width still above tolerance: jumps of L_S),
        ``unresolved_width`` (their total width [s TeV^-I]), ``mu_range`` and ``rounds``.

    Raises
    ------
    ValueError
        When L_S is infinite on part of the range (the lag moves the whole emission out of the
        window there) and the finite part does not hold the minimum, or when refinement would
        need more than 16 384 nodes.
    """
    fn = _evaluator(source, order, data)

    def evaluate(mus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _chunked(lambda m: tuple(np.asarray(a) for a in fn(jnp.asarray(m), data,
                                                                    source)), mus)

    return _refine(evaluate, mu_lo, mu_hi, tol, tol_far, focus, num_start)


def function_interpolant(neg2_log_likelihood: Any, mu_lo: float, mu_hi: float, *,
                         tol: float = DEFAULT_TOL, tol_far: float = DEFAULT_TOL_FAR,
                         focus: float = DEFAULT_FOCUS, num_start: int = 129
                         ) -> tuple[MuInterpolant, dict[str, Any]]:
    """:func:`build_interpolant` for any function μ ↦ L_S(μ) (an IRF likelihood, a sum of runs).

    ``neg2_log_likelihood`` maps a 1-D NumPy array of μ [s TeV^-I] to −2 ln L there. The slopes
    at the nodes are central differences with step 1e-7 × the range (their error enters the
    interpolant at O(step²), far below ``tol``); the midpoint check is the same, against the
    function's own values.
    """
    step = 1e-7 * (mu_hi - mu_lo)

    def values_and_slopes(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = np.asarray(neg2_log_likelihood(np.concatenate([m, m - step, m + step])),
                       dtype=np.float64)
        return v[:_CHUNK], (v[2 * _CHUNK:] - v[_CHUNK:2 * _CHUNK]) / (2.0 * step)

    def evaluate(mus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _chunked(values_and_slopes, mus)

    return _refine(evaluate, mu_lo, mu_hi, tol, tol_far, focus, num_start)


def _chunked(call: Any, mus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(values, slopes) of ``call`` over ``mus`` in fixed-size calls of :data:`_CHUNK` points.

    One shape per call, so a jitted function compiles once whatever the number of points; the
    last chunk is padded with its final point and the padding dropped.
    """
    n = mus.size
    size = -(-n // _CHUNK) * _CHUNK
    padded = np.concatenate([mus, np.full(size - n, mus[-1])])
    parts = [call(padded[k:k + _CHUNK]) for k in range(0, size, _CHUNK)]
    return (np.concatenate([p[0] for p in parts])[:n],
            np.concatenate([p[1] for p in parts])[:n])


def _refine(evaluate: Any, mu_lo: float, mu_hi: float, tol: float, tol_far: float,
            focus: float, num_start: int) -> tuple[MuInterpolant, dict[str, Any]]:
    if not (np.isfinite(mu_lo) and np.isfinite(mu_hi) and mu_hi > mu_lo):
        raise InterpolantError(f"interpolant range must be finite with mu_hi > mu_lo, got "
                         f"[{mu_lo}, {mu_hi}]")
    x = np.linspace(mu_lo, mu_hi, num_start)
    y, d = evaluate(x)
    finite = np.isfinite(y) & np.isfinite(d)
    if not finite.all():
        # keep the contiguous finite stretch around the minimum; beyond it the likelihood is 0
        if not finite.any():
            raise InterpolantError(f"the likelihood is infinite on the whole range [{mu_lo:g}, "
                             f"{mu_hi:g}] s TeV^-I")
        best = int(np.nanargmin(np.where(finite, y, np.inf)))
        lo = best
        while lo > 0 and finite[lo - 1]:
            lo -= 1
        hi = best
        while hi < x.size - 1 and finite[hi + 1]:
            hi += 1
        x, y, d = x[lo:hi + 1], y[lo:hi + 1], d[lo:hi + 1]
        if x.size < 3:
            raise InterpolantError("the likelihood is finite on too small a part of the range "
                             f"[{mu_lo:g}, {mu_hi:g}] s TeV^-I to interpolate")
    rounds = 0
    err_near = err_far = 0.0
    min_width = _MIN_WIDTH * (x[-1] - x[0])
    while True:
        rounds += 1
        mid = 0.5 * (x[:-1] + x[1:])
        ym, dm = evaluate(mid)
        approx = _hermite_np(x, y, d, mid)
        err = np.abs(ym - approx)
        err = np.where(np.isfinite(err), err, np.inf)
        lowest = np.minimum(np.minimum(y[:-1], y[1:]), ym)
        near = lowest <= np.min(y) + focus
        bad = np.where(near, err > _SAFETY * tol,
                       err > _SAFETY * tol_far * (lowest - np.min(y)))
        narrow = (x[1:] - x[:-1]) < min_width
        resolved = ~(bad & narrow)
        err_near = float(np.max(err[near & resolved], initial=0.0))
        err_far = float(np.max((err / np.maximum(lowest - np.min(y), 1e-300))[~near],
                               initial=0.0))
        bad = bad & ~narrow
        if not bad.any():
            break
        if x.size + int(bad.sum()) > _MAX_NODES:
            raise InterpolantError(f"the likelihood interpolant needs more than {_MAX_NODES} nodes "
                             f"on [{mu_lo:g}, {mu_hi:g}] s TeV^-I (largest midpoint error "
                             f"{err_near:.3g}); use the exact likelihood")
        broken = ~(np.isfinite(ym) & np.isfinite(dm))
        if broken.any():
            # L_S is infinite inside an interval (the whole emission leaves the window there):
            # keep the nodes on the minimum's side of the nearest such interval on each side
            best = int(np.argmin(y))
            left = np.flatnonzero(broken[:best])
            right = np.flatnonzero(broken[best:]) + best
            lo = int(left[-1]) + 1 if left.size else 0
            hi = int(right[0]) if right.size else x.size - 1
            if hi - lo < 2:
                raise InterpolantError("the likelihood is finite on too small a part of the range "
                                 f"[{mu_lo:g}, {mu_hi:g}] s TeV^-I to interpolate")
            x, y, d = x[lo:hi + 1], y[lo:hi + 1], d[lo:hi + 1]
            continue
        keep = bad
        x = np.concatenate([x, mid[keep]])
        y = np.concatenate([y, ym[keep]])
        d = np.concatenate([d, dm[keep]])
        order_ = np.argsort(x)
        x, y, d = x[order_], y[order_], d[order_]
    unresolved = ~resolved
    info = {"num_nodes": int(x.size), "max_error": err_near, "max_error_far": err_far,
            "unresolved": int(unresolved.sum()),
            "unresolved_width": float(np.sum((x[1:] - x[:-1])[unresolved])),
            "mu_range": [float(x[0]), float(x[-1])], "rounds": rounds}
    return MuInterpolant(jnp.asarray(x), jnp.asarray(y), jnp.asarray(d)), info
