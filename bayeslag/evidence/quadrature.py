"""Deterministic quadrature of ln Z, the ground-truth estimator (``method="quadrature"``).

Likelihood × prior is integrated in the sampled coordinates (1 or 2 scalar dimensions): a prior
scan, a safeguarded Newton search for the mode, a region of the posterior mass with negligible
tails, and nested trapezoid / tanh-sinh rules refined until two levels agree (see
:mod:`bayeslag.evidence`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayeslag.evidence.densities import model_densities
from bayeslag.evidence.results import EvidenceResult
from bayeslag.numpyro_models import LagModel, ModelData

__all__ = ["quadrature_evidence"]

_TAIL_LOG = 30.0  # neglected tails: log integrand below max − 30 (e^-30 ≈ 1e-13)
_WIDTH = 8.0  # initial half-width of the region in posterior σ
_T_MAX = 3.5  # tanh-sinh range of t


def _site_bounds(dist: Any) -> tuple[float, float]:
    """Hard bounds of a scalar distribution's support (±inf where open)."""
    support = dist.support
    lo = getattr(support, "lower_bound", -math.inf)
    hi = getattr(support, "upper_bound", math.inf)
    lo = float(np.asarray(lo)) if lo is not None else -math.inf
    hi = float(np.asarray(hi)) if hi is not None else math.inf
    name = type(support).__name__
    if name in ("_UnitInterval",):
        lo, hi = 0.0, 1.0
    return lo, hi


def _scan_bounds(site: Any, dist: Any, hard: tuple[float, float]) -> tuple[float, float]:
    lo, hi = hard
    if math.isfinite(lo) and math.isfinite(hi):
        return lo, hi
    try:
        q = site.prior.scipy().ppf([1e-13, 1.0 - 1e-13])
        qlo, qhi = float(q[0]), float(q[1])
    except (ValueError, AttributeError):
        mean, sd = float(dist.mean), float(np.sqrt(dist.variance))
        qlo, qhi = mean - 8 * sd, mean + 8 * sd
    return (max(lo, qlo) if math.isfinite(lo) else qlo,
            min(hi, qhi) if math.isfinite(hi) else qhi)


def _axis_rule(lo: float, hi: float, hard_lo: bool, hard_hi: bool, level: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the nested 1-D rule at ``level`` (16 · 2^level intervals).

    Trapezoid on [lo, hi] when neither end is a hard edge, else tanh-sinh on t ∈ [−3.5, 3.5]
    (x = c + w tanh(π/2 sinh t)); interior nodes only (m − 1 of them). Nodes of level k are a
    subset of those of level k + 1.
    """
    m = 16 * 2 ** level
    if not (hard_lo or hard_hi):
        # the two end nodes are left out: the log integrand there is below max − 30
        x = np.linspace(lo, hi, m + 1)[1:-1]
        return x, np.full(m - 1, (hi - lo) / m)
    t = np.linspace(-_T_MAX, _T_MAX, m + 1)[1:-1]  # end weights ~1e-21 of the width: left out
    h = 2.0 * _T_MAX / m
    c, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    s = 0.5 * math.pi * np.sinh(t)
    x = c + half * np.tanh(s)
    w = h * half * 0.5 * math.pi * np.cosh(t) / np.cosh(s) ** 2
    # keep the nodes strictly inside (tanh rounds to ±1 near the ends; their weight is tiny)
    x = np.clip(x, lo + 1e-15 * (hi - lo), hi - 1e-15 * (hi - lo))
    return x, w


def _newton(fgh: Callable, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            step0: np.ndarray, max_iter: int = 60) -> tuple[np.ndarray, float, np.ndarray,
                                                            np.ndarray, int]:
    """Safeguarded Newton ascent of f inside the box [lo, hi] (hard bounds, inset)."""
    finite = np.isfinite(lo) & np.isfinite(hi)
    inset = 1e-12 * np.where(finite, np.abs(np.where(finite, hi - lo, 1.0)), 1.0)
    lo_in = np.where(np.isfinite(lo), lo, -np.inf) + np.where(np.isfinite(lo), inset, 0.0)
    hi_in = np.where(np.isfinite(hi), hi, np.inf) - np.where(np.isfinite(hi), inset, 0.0)
    x = np.clip(np.asarray(x0, dtype=np.float64), lo_in, hi_in)
    f, g, H = (np.asarray(v, dtype=np.float64) for v in fgh(x))
    n_eval = 1
    for _ in range(max_iter):
        try:
            neg_def = bool(np.all(np.linalg.eigvalsh(-H) > 0))
        except np.linalg.LinAlgError:
            neg_def = False
        step = -np.linalg.solve(H, g) if neg_def else np.sign(g) * step0
        # components pushing against an active bound are dropped
        at_lo = (x <= lo_in) & (step < 0)
        at_hi = (x >= hi_in) & (step > 0)
        step = np.where(at_lo | at_hi, 0.0, step)
        if not np.any(step):
            break
        accepted = False
        for _ in range(40):
            x_new = np.clip(x + step, lo_in, hi_in)
            f_new, g_new, H_new = (np.asarray(v, dtype=np.float64) for v in fgh(x_new))
            n_eval += 1
            if np.isfinite(f_new) and f_new >= f - 1e-12 * max(1.0, abs(f)):
                accepted = True
                break
            step = 0.5 * step
        if not accepted:
            break
        moved = np.abs(x_new - x)
        x, f, g, H = x_new, float(f_new), g_new, H_new
        scale = np.sqrt(np.abs(np.diag(np.linalg.pinv(-H)))) if neg_def else step0
        if np.all(moved <= 1e-9 * np.maximum(scale, 1e-300)):
            break
    return x, float(f), g, H, n_eval


def quadrature_evidence(model: LagModel, data: ModelData, *, scan: int | None = None,
                        tol: float = 1e-8, max_level: int | None = None) -> EvidenceResult:
    """Log evidence by deterministic quadrature (``log_evidence(..., method="quadrature")``)."""
    t0 = time.perf_counter()
    dens = model_densities(model)
    d = dens.dim
    if d > 2 or any(s.size is not None for s in model.sites):
        raise ValueError(f"quadrature needs 1 or 2 scalar sampled parameters; this model has "
                         f"{d} ({', '.join(s.name for s in model.sites)}): use bridge or nested")
    if max_level is None:
        max_level = 7 if d == 1 else 4
    if scan is None:
        scan = 32 if d == 1 else 15
    logf_batch = dens.batched("log_joint")
    fgh_jit = dens.fgh()

    def fgh(x: np.ndarray) -> tuple:
        return fgh_jit(jnp.asarray(x, dtype=jnp.float64), data)

    n_eval = 0

    fast = model.is_lambda_only

    def logf(points: np.ndarray) -> np.ndarray:
        nonlocal n_eval
        n = len(points)
        n_eval += n
        # pad to a power of two (≥ 16 unless tiny) so that few shapes are compiled
        size = n if n <= 2 else max(16, 1 << (n - 1).bit_length())
        if size > n:
            points = np.concatenate([points, np.repeat(points[-1:], size - n, axis=0)])
        if fast:
            out = dens.lambda_only_log_joint(points, data)
        else:
            out = np.asarray(logf_batch(jnp.asarray(points, dtype=jnp.float64), data))
        out = out[:n]
        return np.where(np.isnan(out), -np.inf, out)

    hard = np.array([_site_bounds(dens.dists[s.name]) for s in model.sites])
    box = np.array([_scan_bounds(s, dens.dists[s.name], tuple(hard[i]))
                    for i, s in enumerate(model.sites)])
    # 1. coarse scan (nodes strictly inside the support); scan = 0: the centre of the box only
    if scan > 0:
        axes = [np.linspace(b[0], b[1], scan + 2)[1:-1] for b in box]
        spacing = np.array([a[1] - a[0] for a in axes])
    else:
        axes = [np.array([0.5 * (b[0] + b[1])]) for b in box]
        spacing = (box[:, 1] - box[:, 0]) / 8.0
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
    f_scan = logf(grid)
    if not np.any(np.isfinite(f_scan)):
        raise ValueError("the log density is -inf on every point of the prior scan: the data "
                         "exclude the whole prior range; check the λ prior (--lambda-prior, "
                         "--prior)")
    i_best = int(np.argmax(f_scan))
    # 2. mode
    x_hat, f_hat, g, H, n_newton = _newton(fgh, grid[i_best], hard[:, 0], hard[:, 1], spacing)
    n_eval += n_newton
    f_hat = max(f_hat, float(f_scan[i_best]))
    # 3. scale
    try:
        neg_def = bool(np.all(np.linalg.eigvalsh(-H) > 0))
    except np.linalg.LinAlgError:
        neg_def = False
    sigma = np.sqrt(np.diag(np.linalg.inv(-H))) if neg_def else spacing.copy()
    with np.errstate(divide="ignore"):
        sigma = np.minimum(sigma, np.where(np.abs(g) > 0, 1.0 / np.abs(g), np.inf))
    sigma = np.minimum(sigma, box[:, 1] - box[:, 0])
    sigma = np.where(np.isfinite(sigma) & (sigma > 0), sigma, spacing)
    # 4. region: mode ± 8σ joined with every scan point above max − 30 outside it (a second
    # mode or a heavy tail), plus one scan spacing
    lo = x_hat - _WIDTH * sigma
    hi = x_hat + _WIDTH * sigma
    above = grid[f_scan > f_hat - _TAIL_LOG]
    outside = above[np.any((above < lo) | (above > hi), axis=1)]
    if len(outside):
        lo = np.minimum(lo, outside.min(axis=0) - spacing)
        hi = np.maximum(hi, outside.max(axis=0) + spacing)
    lo = np.maximum(lo, hard[:, 0])
    hi = np.minimum(hi, hard[:, 1])
    # 5. extend soft ends until the log integrand there is below max − 30
    extensions = 0
    for _ in range(40):
        changed = False
        for k in range(d):
            for side in (0, 1):
                edge = lo[k] if side == 0 else hi[k]
                if edge == hard[k, side]:
                    continue
                if d == 1:
                    pts = np.array([[edge]])
                else:
                    other = 1 - k
                    line = np.linspace(lo[other], hi[other], 16)
                    line = np.clip(line, hard[other, 0] + 1e-12 * abs(hi[other] - lo[other]),
                                   hard[other, 1] - 1e-12 * abs(hi[other] - lo[other]))
                    pts = np.empty((16, 2))
                    pts[:, k] = edge
                    pts[:, other] = line
                fe = logf(pts)
                f_hat = max(f_hat, float(np.max(fe)))
                if np.max(fe) > f_hat - _TAIL_LOG:
                    step = 2.0 * sigma[k] * 2.0 ** extensions
                    if side == 0:
                        lo[k] = max(lo[k] - step, hard[k, 0])
                    else:
                        hi[k] = min(hi[k] + step, hard[k, 1])
                    changed = True
        if not changed:
            break
        extensions += 1
    hard_lo = lo == hard[:, 0]
    hard_hi = hi == hard[:, 1]
    # 6. nested rules, levels until |I_k − I_(k−1)| < tol
    seen: dict[tuple, float] = {}
    estimates = []
    for level in range(max_level + 1):
        rules = [_axis_rule(lo[k], hi[k], bool(hard_lo[k]), bool(hard_hi[k]), level)
                 for k in range(d)]
        nodes = np.stack(np.meshgrid(*[r[0] for r in rules], indexing="ij"),
                         axis=-1).reshape(-1, d)
        weights = np.ones(len(nodes))
        for w in np.meshgrid(*[r[1] for r in rules], indexing="ij"):
            weights = weights * w.reshape(-1)
        # evaluate only new nodes (index keys of the finest level are exact integers)
        scale = 2 ** (max_level - level)
        idx = np.stack(np.meshgrid(*[(np.arange(len(r[0])) + 1) * scale for r in rules],
                                   indexing="ij"), axis=-1).reshape(-1, d)
        keys = [tuple(i) for i in idx]
        new = [j for j, key in enumerate(keys) if key not in seen]
        if new:
            vals = logf(nodes[new])
            for j, v in zip(new, vals, strict=True):
                seen[keys[j]] = float(v)
        f = np.array([seen[key] for key in keys])
        with np.errstate(divide="ignore"):
            terms = f + np.log(weights)
        top = float(np.max(terms))
        estimates.append(top + math.log(float(np.sum(np.exp(terms - top)))))
        f_hat = max(f_hat, float(np.max(f)))
        if level >= 1 and abs(estimates[-1] - estimates[-2]) < tol:
            break
    error = abs(estimates[-1] - estimates[-2])
    converged = error < tol
    # rounding floor: the sum of many terms is not exact to better than ~1e-13 relative
    error = max(error, 1e-13 * max(1.0, abs(estimates[-1])))
    # the ends of the region must be negligible (relative to the peak)
    return EvidenceResult("quadrature", float(estimates[-1]), float(error), {
        "converged": bool(converged), "levels": len(estimates), "tol": tol,
        "estimates": [float(e) for e in estimates],
        "n_evaluations": int(n_eval), "n_nodes": len(seen),
        "region": [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)],
        "hard_edges": [[bool(a), bool(b)] for a, b in zip(hard_lo, hard_hi, strict=True)],
        "mode": [float(v) for v in x_hat], "sigma": [float(v) for v in sigma],
        "coordinates": [s.name for s in model.sites],
        "log_joint_max": float(f_hat), "tail_log_threshold": -_TAIL_LOG,
        "time_s": time.perf_counter() - t0,
    })

