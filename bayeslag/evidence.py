"""Marginal likelihoods (evidences) of a :class:`~bayeslag.numpyro_models.LagModel` and Bayes
factors between models.

ln Z = ln ∫ L(D | θ) p(θ) dθ with every constant included: the priors are normalised
distributions (numpyro's ``log_prob``), the likelihood is the normalised unbinned density of
:mod:`bayeslag.likelihood` (paper eq. realistic_pdf), and the sign-marginalised
``loguniform_scale`` prior carries its ½ per sign. Three independent estimators
(:func:`log_evidence`), held against each other by ``tests/test_evidence.py``:

``"quadrature"`` (ground truth, 1 or 2 scalar dimensions)
    Deterministic quadrature of likelihood × prior in the sampled coordinates (λ; for the
    ``loguniform_scale`` prior log10 Λ with its uniform prior, the two signs summed inside the
    model's likelihood factor; or two scalar sites, e.g. λ and a card or nuisance parameter).
    The region is found around the posterior mass: a coarse scan over the prior's support
    (finite bounds, or its 1e-13 / 1 − 1e-13 quantiles), a safeguarded Newton search for the
    mode (forward-mode derivatives), the posterior scale from the Hessian, then mode ± 8 σ per
    axis joined with every scan point above max − 30 outside it (a second mode or a heavy
    tail) ± one scan spacing, extended until the log
    integrand at every soft end is below max − 30 (a neglected relative tail < 1e-13 per unit
    length of σ) and clipped at the hard prior edges, which are kept exactly. A soft (decaying)
    end uses the trapezoid rule, which converges geometrically for a smooth integrand that
    vanishes at both ends; an axis that ends on a hard edge uses the tanh-sinh rule (double
    exponential; the edge is never evaluated). Both rules are nested: level k + 1 halves the
    step and evaluates only the new nodes. The error is |I_k − I_(k−1)| of the last two levels
    (an over-estimate of the error of I_k for geometrically converging rules); levels are added
    until it is below ``tol`` (default 1e-8 in ln Z) and ``details["converged"]`` says whether
    that happened within ``max_level``. Limits: a mode narrower than the scan spacing and away
    from the highest scan point can be missed (as with any deterministic scan); the scan uses
    32 points per axis (15 in 2-D) by default (``scan``); ``scan=0`` starts Newton from the
    centre of the prior box instead (faster, for posteriors known to be unimodal).
``"bridge"``
    Bridge sampling (Meng & Wong 1996, iterative scheme as in Gronau et al. 2017,
    arXiv:1703.05984, sec. 2–3) from NUTS draws (:func:`bayeslag.inference.sample`, run here
    when ``posterior`` is None): the draws are mapped to numpyro's unconstrained space, the
    first half of every chain fits a multivariate normal proposal, the second half enters the
    iteration. The log posterior is −potential (numpyro's ``potential_energy``: every prior
    ``log_prob``, the likelihood factor and the log-Jacobian of the transforms; checked against
    the sampler's ``lp`` at one draw). The error is the relative mean-square error of
    Frühwirth-Schnatter (2004) as in Gronau et al. eq. 15–17, with the autocorrelation of the
    posterior-draw term from arviz-stats' ESS of that term; ``log_evidence_error`` = √RE² (the
    relative error of Z is the absolute error of ln Z). TOOLING.md measured this estimate
    1.1–1.4× too small on known problems; tests/test_evidence.py measures it again.
``"nested"``
    blackjax nested slice sampling (``blackjax.nss``, Yallup, Kroupa & Handley 2026) on the
    unconstrained space: the prior of a particle is the sum of the prior ``log_prob`` and the
    log-Jacobian, its likelihood the model's likelihood factor; initial live points are prior
    draws. ``num_live`` (default 500) live points, ``num_delete`` replaced per step, the run
    stops when the live points' share of the evidence is below ``termination`` (default 1e-3,
    ln Z_live − ln Z_dead < ln 1e-3), then the final live points are added. ln Z and its error
    are the mean and standard deviation over 200 simulated shrinkage sequences
    (``blackjax.ns.utils.log_weights``: the sampler's own stochastic estimate);
    ``details["error_sqrt_H_over_n"]`` gives the classical √(H/n_live) beside it. The step
    function is compiled once per model, data shapes and settings (a cache).

The no-lag model (λ fixed to 0 and nothing else free) has ln Z = Σ_S log L_S(0) exactly:
:func:`no_lag_log_evidence`, or ``log_evidence(model, data, method="exact")`` with any λ model
of the same sources (only the λ prior differs; the result is the same for every card, since
κ_* does not enter at λ = 0).

Bayes factors: :func:`bayes_factor` (ln B_ab = ln Z_a − ln Z_b, errors added in quadrature,
the two estimates taken as independent), :func:`savage_dickey` (ln B_01 of λ = 0 against the
model's λ prior), :func:`jeffreys_reading` (Kass & Raftery 1995) and
:func:`equivalent_significance` (a labelled convention, see there).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import as_key, seed_int
from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import (
    LagModel,
    ModelData,
    lambda_fgh_function,
    lambda_grid_function,
)

__all__ = [
    "BayesFactor",
    "EvidenceResult",
    "bayes_factor",
    "equivalent_significance",
    "jeffreys_reading",
    "log_evidence",
    "no_lag_log_evidence",
    "savage_dickey",
]

METHODS = ("quadrature", "bridge", "nested", "exact")
_TAIL_LOG = 30.0  # neglected tails: log integrand below max − 30 (e^-30 ≈ 1e-13)
_WIDTH = 8.0  # initial half-width of the region in posterior σ
_T_MAX = 3.5  # tanh-sinh range of t


# ----------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class EvidenceResult:
    """One estimate of the log marginal likelihood ln Z (natural log, every constant included).

    Attributes
    ----------
    method : str
        ``quadrature``, ``bridge``, ``nested`` or ``exact``.
    log_evidence : float
        ln Z.
    log_evidence_error : float
        The estimator's own 1-σ error of ln Z (see :mod:`bayeslag.evidence` for each).
    details : dict
        Method-specific numbers (``time_s``, ``n_evaluations``, ``converged``, ``ess``,
        ``iterations``, ...), JSON-serialisable.
    """

    method: str
    log_evidence: float
    log_evidence_error: float
    details: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict."""
        return {"method": self.method, "log_evidence": self.log_evidence,
                "log_evidence_error": self.log_evidence_error, "details": dict(self.details)}


@dataclass(frozen=True)
class BayesFactor:
    """ln B_ab = ln Z_a − ln Z_b with its propagated error.

    Attributes
    ----------
    log_bayes_factor : float
        ln B_ab (> 0 favours ``model_a``).
    error : float
        1-σ error of ln B_ab.
    model_a, model_b : str
        Names of the two models (numerator, denominator).
    method : str
        How it was computed (``"quadrature - bridge"``, ``"savage_dickey_kde"``, ...).
    details : dict
    """

    log_bayes_factor: float
    error: float
    model_a: str = "a"
    model_b: str = "b"
    method: str = ""
    details: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    @property
    def reading(self) -> str:
        """:func:`jeffreys_reading` of this Bayes factor."""
        return jeffreys_reading(self.log_bayes_factor, (self.model_a, self.model_b))

    def to_dict(self) -> dict[str, Any]:
        return {"log_bayes_factor": self.log_bayes_factor, "error": self.error,
                "model_a": self.model_a, "model_b": self.model_b, "method": self.method,
                "reading": self.reading, "details": dict(self.details)}


# ----------------------------------------------------------------------------------------------
# the log densities


def _as_data(model: LagModel, data: ModelData | Sequence[EventData] | EventData) -> ModelData:
    if isinstance(data, ModelData) or not isinstance(model, LagModel):
        return data  # (duck-typed models, e.g. the toy models of the tests, take any pytree)
    if isinstance(data, EventData):
        data = [data]
    return model.data(list(data))


def _split_log_density(model: LagModel, values: Mapping[str, Any], data: ModelData
                       ) -> tuple[jax.Array, jax.Array]:
    """(log prior, log likelihood) of constrained site values: the sum of the latent sites'
    ``log_prob`` and the sum of the observed (factor) sites of one trace of the model."""
    from numpyro.handlers import substitute, trace

    tr = trace(substitute(model, data=dict(values))).get_trace(data)
    log_prior = jnp.asarray(0.0)
    log_lik = jnp.asarray(0.0)
    for site in tr.values():
        if site["type"] != "sample":
            continue
        lp = jnp.sum(site["fn"].log_prob(site["value"]))
        if site.get("scale") is not None:
            lp = lp * site["scale"]
        if site["is_observed"]:
            log_lik = log_lik + lp
        else:
            log_prior = log_prior + lp
    return log_prior, log_lik


class _Densities:
    """Jitted log densities of one model (cached per model; data are arguments)."""

    def __init__(self, model: LagModel) -> None:
        from numpyro.distributions import biject_to

        self.model = model
        self.sites = model.sites
        self.dists = {s.name: s.distribution() for s in model.sites}
        self.transforms = {k: biject_to(d.support) for k, d in self.dists.items()}
        self.shapes = {k: tuple(d.shape()) for k, d in self.dists.items()}
        self.sizes = {k: int(np.prod(v)) if v else 1 for k, v in self.shapes.items()}
        self.dim = int(sum(self.sizes.values()))
        self._cache: dict[Any, Callable] = {}

    # flat vector <-> dict of sites
    def unflatten(self, x: jax.Array) -> dict[str, jax.Array]:
        out, i = {}, 0
        for s in self.sites:
            n = self.sizes[s.name]
            out[s.name] = x[i:i + n].reshape(self.shapes[s.name])
            i += n
        return out

    def flatten_draws(self, draws: Mapping[str, np.ndarray], lead: int) -> np.ndarray:
        """(lead..., dim) array from site → (lead..., *shape) draws."""
        cols = []
        for s in self.sites:
            v = np.asarray(draws[s.name], dtype=np.float64)
            cols.append(v.reshape(*v.shape[:lead], self.sizes[s.name]))
        return np.concatenate(cols, axis=-1)

    def constrain(self, z: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(x, log|J|) for an unconstrained flat vector z."""
        zs = self.unflatten(z)
        xs, logj = [], jnp.asarray(0.0)
        for s in self.sites:
            t = self.transforms[s.name]
            x = t(zs[s.name])
            logj = logj + jnp.sum(t.log_abs_det_jacobian(zs[s.name], x))
            xs.append(jnp.reshape(x, (-1,)))
        return jnp.concatenate(xs), logj

    def unconstrain(self, x: np.ndarray) -> np.ndarray:
        """Unconstrained flat vectors (n, dim) of constrained flat vectors (n, dim)."""
        xs = self.unflatten_batch(jnp.asarray(x))
        zs = [jnp.reshape(self.transforms[s.name].inv(xs[s.name]), (x.shape[0], -1))
              for s in self.sites]
        return np.asarray(jnp.concatenate(zs, axis=-1))

    def unflatten_batch(self, x: jax.Array) -> dict[str, jax.Array]:
        out, i = {}, 0
        for s in self.sites:
            n = self.sizes[s.name]
            out[s.name] = x[:, i:i + n].reshape((x.shape[0], *self.shapes[s.name]))
            i += n
        return out

    def split(self, x: jax.Array, data: ModelData) -> tuple[jax.Array, jax.Array]:
        return _split_log_density(self.model, self.unflatten(x), data)

    def log_joint(self, x: jax.Array, data: ModelData) -> jax.Array:
        lp, ll = self.split(x, data)
        return lp + ll

    def potential_lambda(self, z: jax.Array, data: ModelData) -> jax.Array:
        """−(log likelihood + log prior + log|J|) from the model's own pieces (λ-only models;
        equal to :meth:`potential`, checked at one draw by the bridge estimator)."""
        x, logj = self.constrain(z)
        return -(self.log_joint(x, data) + logj)

    def potential(self, z: jax.Array, data: ModelData) -> jax.Array:
        """numpyro's potential energy (−log density in the unconstrained space, Jacobian
        included) of an unconstrained flat vector."""
        from numpyro.infer.util import potential_energy

        return potential_energy(self.model, (data,), {}, self.unflatten(z))

    def prior_log_prob(self, x: jax.Array) -> jax.Array:
        """Σ of the sites' prior ``log_prob`` at a constrained flat vector."""
        xs = self.unflatten(x)
        return sum((jnp.sum(self.dists[s.name].log_prob(xs[s.name])) for s in self.sites),
                   jnp.asarray(0.0))

    def log_likelihood(self, x: jax.Array, data: ModelData) -> jax.Array:
        """The model's likelihood factor(s) at a constrained flat vector."""
        return self.split(x, data)[1]

    def lambda_only_log_joint(self, x: np.ndarray, data: ModelData) -> np.ndarray:
        """Fast path of the log joint for λ-only models on (n, 1) points: the likelihood
        Σ_S log L_S(λ κ_S) mapped over the points in one jitted call (the model's own
        ``log_likelihood``; its λ-independent per-event factors are computed once per batch;
        compiled once for all cards of the same sources and order), the prior from the
        site's distribution; for the ``loguniform_scale`` prior the two signs are summed with
        ½ each, as in the model."""
        model = self.model
        u = np.asarray(x, dtype=np.float64).reshape(-1)
        site = self.sites[0]
        lp = np.asarray(self.dists[site.name].log_prob(jnp.asarray(u)))
        kappas = model.kappas({}, data)
        fn = lambda_grid_function(model)
        if model.sign_marginalised:
            lam_abs = np.asarray(model.lam_abs_from_log10_scale(jnp.asarray(u)))
            both = np.asarray(fn(jnp.concatenate([lam_abs, -lam_abs]), kappas, data))
            ll = np.logaddexp(both[:u.size], both[u.size:]) - math.log(2.0)
        else:
            ll = np.asarray(fn(jnp.asarray(u), kappas, data))
        return lp + ll

    def batched(self, name: str) -> Callable:
        """A jitted map of a per-point function over (n, dim) points."""
        fn = self._cache.get(name)
        if fn is None:
            point = {"log_joint": self.log_joint, "potential": self.potential,
                     "potential_lambda": self.potential_lambda}[name]

            def run(xs, data):
                return jax.lax.map(lambda x: point(x, data), xs,
                                   batch_size=min(16, xs.shape[0]))

            fn = jax.jit(run)
            self._cache[name] = fn
        return fn

    def fgh(self) -> Callable:
        """Jitted (f, ∇f, ∇²f) of the log joint in the constrained coordinates."""
        fn = self._cache.get("fgh")
        if fn is None and self.model.is_lambda_only:
            shared = lambda_fgh_function(self.model)
            d = self.dists[self.sites[0].name]

            def prior(u):
                return d.log_prob(u)

            prior_fgh = jax.jit(lambda u: (prior(u), jax.grad(prior)(u),
                                           jax.grad(jax.grad(prior))(u)))
            model = self.model

            def run(x, data):
                u = x[0]
                a = shared(u, model.kappas({}, data), data)
                b = prior_fgh(u)
                return (a[0] + b[0], jnp.reshape(a[1] + b[1], (1,)),
                        jnp.reshape(a[2] + b[2], (1, 1)))

            self._cache["fgh"] = run
            return run
        if fn is None:
            def run(x, data):
                f = lambda y: self.log_joint(y, data)  # noqa: E731
                return f(x), jax.jacfwd(f)(x), jax.jacfwd(jax.jacfwd(f))(x)

            fn = jax.jit(run)
            self._cache["fgh"] = fn
        return fn


_DENSITIES: dict[int, tuple[LagModel, _Densities]] = {}
def _densities(model: LagModel) -> _Densities:
    entry = _DENSITIES.get(id(model))
    if entry is None or entry[0] is not model:
        entry = (model, _Densities(model))
        _DENSITIES[id(model)] = entry
    return entry[1]


# ----------------------------------------------------------------------------------------------
# quadrature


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


def _quadrature(model: LagModel, data: ModelData, *, scan: int | None = None,
                tol: float = 1e-8, max_level: int | None = None) -> EvidenceResult:
    t0 = time.perf_counter()
    dens = _densities(model)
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
        raise RuntimeError("the log density is -inf on every point of the prior scan")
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


# ----------------------------------------------------------------------------------------------
# bridge sampling


def _posterior_draws(model: LagModel, data: ModelData, posterior: Any, rng_key: Any,
                     num_warmup: int, num_samples: int, num_chains: int
                     ) -> tuple[Any, float]:
    if posterior is not None:
        return posterior, 0.0
    from bayeslag.inference import sample

    t0 = time.perf_counter()
    dt = sample(model, data, rng_key=rng_key, num_warmup=num_warmup, num_samples=num_samples,
                num_chains=num_chains, progress=False, pointwise="source")
    return dt, time.perf_counter() - t0


def _logmeanexp(x: np.ndarray) -> float:
    top = float(np.max(x))
    return top + math.log(float(np.mean(np.exp(x - top))))


def _ess(values: np.ndarray) -> float:
    """Bulk ESS (arviz-stats) of a (chains, draws) array."""
    import arviz_stats as azs

    if np.ptp(values) == 0:
        return float(values.size)
    return float(np.asarray(azs.ess(np.asarray(values), chain_axis=0, draw_axis=1)))


def _bridge(model: LagModel, data: ModelData, *, rng_key: Any, posterior: Any,
            num_warmup: int, num_samples: int, num_chains: int,
            num_proposal: int | None, max_iter: int, tol: float) -> EvidenceResult:
    t_total = time.perf_counter()
    dens = _densities(model)
    dt, t_nuts = _posterior_draws(model, data, posterior, rng_key, num_warmup, num_samples,
                                  num_chains)
    t0 = time.perf_counter()
    post = dt["posterior"]
    draws = {s.name: np.asarray(post[s.name].values) for s in model.sites}
    x = dens.flatten_draws(draws, lead=2)  # (chains, draws, dim)
    n_chain, n_draw, dim = x.shape
    if n_draw < 20:
        raise ValueError(f"bridge sampling needs ≥ 20 draws per chain, got {n_draw}")
    z = dens.unconstrain(x.reshape(-1, dim)).reshape(n_chain, n_draw, dim)
    half = n_draw // 2
    z_fit = z[:, :half].reshape(-1, dim)
    z_it = z[:, half:]
    n1_chain, n1_draw = z_it.shape[:2]
    z_it = z_it.reshape(-1, dim)
    n1 = len(z_it)
    numpyro_potential = dens.batched("potential")

    def potential(pts: np.ndarray) -> np.ndarray:
        if not model.is_lambda_only:
            return np.asarray(numpyro_potential(jnp.asarray(pts), data))
        # λ-only fast path (model.lambda_log_likelihood), checked below against numpyro
        xs, logj = jax.vmap(dens.constrain)(jnp.asarray(pts))
        return -(dens.lambda_only_log_joint(np.asarray(xs), data) + np.asarray(logj))

    # log posterior (unnormalised) at the iteration draws: the sampler's lp = −potential,
    # checked at one draw against numpyro's potential_energy here
    reference = -float(np.asarray(numpyro_potential(jnp.asarray(z_it[:1]), data))[0])
    fast = -float(potential(z_it[:1])[0])
    if abs(fast - reference) > 1e-8 * max(1.0, abs(reference)):
        raise RuntimeError(f"log posterior mismatch: {fast!r} against numpyro's potential "
                           f"{reference!r}")
    q11 = None
    if "sample_stats" in dt.children and "lp" in dt["sample_stats"].data_vars:
        lp = np.asarray(dt["sample_stats"]["lp"].values)[:, half:].reshape(-1)
        if lp.shape[0] == n1 and abs(reference - lp[0]) <= 1e-8 * max(1.0, abs(reference)):
            q11 = lp
    n_eval = 0
    if q11 is None:
        q11 = -potential(z_it)
        n_eval += n1
    # proposal: multivariate normal fitted to the first halves
    mean = z_fit.mean(axis=0)
    cov = np.atleast_2d(np.cov(z_fit, rowvar=False))
    chol = np.linalg.cholesky(cov + 1e-300 * np.eye(dim))
    n2 = int(num_proposal) if num_proposal is not None else n1
    rng = np.random.default_rng(seed_int(rng_key))
    z_prop = mean + rng.standard_normal((n2, dim)) @ chol.T
    log_det = float(np.sum(np.log(np.diag(chol))))

    def log_g(pts: np.ndarray) -> np.ndarray:
        u = np.linalg.solve(chol, (pts - mean).T).T
        return -0.5 * np.sum(u * u, axis=1) - log_det - 0.5 * dim * math.log(2 * math.pi)

    q21 = -potential(z_prop)
    n_eval += n2
    q12 = log_g(z_it)
    q22 = log_g(z_prop)
    q21 = np.where(np.isnan(q21), -np.inf, q21)
    # effective N1 (bridgesampling's use_neff): median ESS of the iteration draws
    ess_params = [_ess(z_it[:, k].reshape(n1_chain, n1_draw)) for k in range(dim)]
    n1_eff = float(min(np.median(ess_params), n1))
    s1 = n1_eff / (n1_eff + n2)
    s2 = n2 / (n1_eff + n2)
    l1 = q11 - q12  # log ratio at posterior draws
    l2 = q21 - q22  # log ratio at proposal draws
    lstar = float(np.median(l1))
    log_r = 0.0  # log (Z · e^-lstar)
    iterations = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007
        # r_new = mean_g[ l2 / (s1 l2 + s2 r) ] / mean_post[ 1 / (s1 l1 + s2 r) ]
        num = (l2 - lstar) - np.logaddexp(math.log(s1) + l2 - lstar, math.log(s2) + log_r)
        den = -np.logaddexp(math.log(s1) + l1 - lstar, math.log(s2) + log_r)
        new = _logmeanexp(num) - _logmeanexp(den)
        done = abs(new - log_r) < tol
        log_r = new
        if done:
            break
    log_z = log_r + lstar
    # relative mean-square error (Frühwirth-Schnatter 2004; Gronau et al. 2017 eq. 15-17)
    p_g = q21 - log_z  # normalised posterior at proposal draws
    p_p = q11 - log_z
    f1 = np.exp(p_g - np.logaddexp(math.log(s1) + p_g, math.log(s2) + q22))
    f2 = np.exp(q12 - np.logaddexp(math.log(s1) + p_p, math.log(s2) + q12))
    ess_f2 = min(_ess(f2.reshape(n1_chain, n1_draw)), float(n1))
    term1 = float(np.var(f1, ddof=1) / np.mean(f1) ** 2 / n2)
    term2 = float(np.var(f2, ddof=1) / np.mean(f2) ** 2 / ess_f2)
    re2 = term1 + term2
    return EvidenceResult("bridge", float(log_z), float(math.sqrt(re2)), {
        "re2": re2, "re2_proposal_term": term1, "re2_posterior_term": term2,
        "iterations": iterations, "converged": iterations < max_iter, "tol": tol,
        "n_fit": len(z_fit), "n_iteration_draws": n1, "n_proposal": n2,
        "ess_iteration_draws": n1_eff, "ess_f2": ess_f2,
        "n_potential_evaluations": n_eval, "nuts_time_s": t_nuts,
        "time_s": time.perf_counter() - t0,
        "total_time_s": time.perf_counter() - t_total,
        "error_note": "sqrt(RE^2); TOOLING.md measured it 1.1-1.4x too small",
    })


# ----------------------------------------------------------------------------------------------
# nested sampling


class _NestedRunner:
    """The jitted blackjax NSS pieces of one model and settings (data are arguments)."""

    def __init__(self, dens: _Densities, num_live: int, num_delete: int,
                 num_inner_steps: int, steps_per_call: int) -> None:
        import blackjax

        self.dens = dens
        self.num_live = num_live

        def build(data):
            def logprior(z):
                x, logj = dens.constrain(z)
                return dens.prior_log_prob(x) + logj

            def loglik(z):
                x, _ = dens.constrain(z)
                return dens.log_likelihood(x, data)

            return blackjax.nss(logprior_fn=logprior, loglikelihood_fn=loglik,
                                num_inner_steps=num_inner_steps, num_delete=num_delete)

        def init(key, data):
            algo = build(data)
            keys = jax.random.split(key, len(dens.sites))
            cols = []
            for k, s in zip(keys, dens.sites, strict=True):
                x = dens.dists[s.name].sample(k, (num_live,))
                zs = dens.transforms[s.name].inv(x)
                cols.append(jnp.reshape(zs, (num_live, -1)))
            z0 = jnp.concatenate(cols, axis=-1)
            return algo.init(z0)

        def steps(state, key, data):
            algo = build(data)

            def one(s, k):
                s, info = algo.step(k, s)
                return s, info.particles

            state, dead = jax.lax.scan(one, state, jax.random.split(key, steps_per_call))
            return state, dead

        self.init = jax.jit(init)
        self.steps = jax.jit(steps)


_NESTED: dict[Any, tuple[LagModel, _NestedRunner]] = {}


def _nested(model: LagModel, data: ModelData, *, rng_key: Any, num_live: int,
            num_delete: int | None, num_inner_steps: int | None, termination: float,
            max_dead: int | None, num_shrinkage: int) -> EvidenceResult:
    from blackjax.ns.base import NSInfo
    from blackjax.ns.utils import log_weights

    t0 = time.perf_counter()
    dens = _densities(model)
    d = dens.dim
    if num_live < 500:
        import warnings

        warnings.warn(f"num_live = {num_live} < 500: nested-sampling errors of ln Z grow as "
                      "sqrt(H / num_live)", stacklevel=3)
    num_delete = int(num_delete or max(1, num_live // 20))
    num_inner_steps = int(num_inner_steps or max(5, 3 * d))
    steps_per_call = max(1, num_live // num_delete // 2)
    key = (id(model), num_live, num_delete, num_inner_steps, steps_per_call)
    entry = _NESTED.get(key)
    if entry is None or entry[0] is not model:
        entry = (model, _NestedRunner(dens, num_live, num_delete, num_inner_steps,
                                      steps_per_call))
        _NESTED[key] = entry
    runner = entry[1]
    k_init, k_run, k_w = jax.random.split(as_key(rng_key), 3)
    state = runner.init(k_init, data)
    if not np.all(np.isfinite(np.asarray(state.particles.loglikelihood))):
        bad = int(np.sum(~np.isfinite(np.asarray(state.particles.loglikelihood))))
        if bad == num_live:
            raise RuntimeError("every initial live point has a non-finite log-likelihood")
    dead = []
    n_dead = 0
    max_dead = int(max_dead or 200 * num_live)
    call = 0
    log_frac = math.log(termination)
    while True:
        state, particles = runner.steps(state, jax.random.fold_in(k_run, call), data)
        call += 1
        dead.append(particles)
        n_dead += steps_per_call * num_delete
        logz = float(state.integrator.logZ)
        logz_live = float(state.integrator.logZ_live)
        if logz_live - logz < log_frac or n_dead >= max_dead:
            break
    flat = jax.tree.map(lambda *xs: jnp.concatenate(
        [x.reshape((-1, *x.shape[2:])) for x in xs], axis=0), *dead)
    allp = jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=0), flat, state.particles)
    info = NSInfo(allp, None)
    logw = np.asarray(log_weights(k_w, info, shape=num_shrinkage))  # (n, num_shrinkage)
    top = np.max(logw, axis=0)
    logz_draws = top + np.log(np.sum(np.exp(logw - top), axis=0))
    logz_mean = float(np.mean(logz_draws))
    logz_sd = float(np.std(logz_draws, ddof=1))
    # information H = ∫ p(θ|D) ln(L/Z) dθ from the mean weights, and the classical error
    lw_mean = np.log(np.mean(np.exp(logw - top), axis=1)) + np.mean(top)
    w = np.exp(lw_mean - np.max(lw_mean))
    w = w / w.sum()
    ll = np.asarray(allp.loglikelihood)
    info_h = float(np.sum(w * (ll - logz_mean)))
    return EvidenceResult("nested", logz_mean, logz_sd, {
        "num_live": num_live, "num_delete": num_delete, "num_inner_steps": num_inner_steps,
        "termination_live_fraction": termination,
        "terminated": bool(logz_live - logz < log_frac),
        "final_live_fraction": math.exp(logz_live - logz),
        "n_dead": int(n_dead), "iterations": int(call * steps_per_call),
        "information_H": info_h,
        "error_sqrt_H_over_n": math.sqrt(max(info_h, 0.0) / num_live),
        "num_shrinkage_draws": num_shrinkage,
        "time_s": time.perf_counter() - t0,
    })


# ----------------------------------------------------------------------------------------------
# the no-lag model


def no_lag_log_evidence(model: LagModel, data: ModelData | Sequence[EventData]
                        ) -> EvidenceResult:
    """ln Z of the no-lag model: λ = 0, every other parameter at its fixed value.

    There is nothing to integrate, so ln Z = Σ_S log L_S(0) exactly (the normalised
    likelihood at λ = 0). ``model`` supplies the sources and fixed parameters; its λ prior and
    its card are irrelevant (κ_* multiplies λ = 0). Models with sampled card or nuisance
    parameters have a non-trivial no-lag evidence: build ``build_model(card, sources,
    priors.with_lambda("fixed:0"))`` and integrate it with :func:`log_evidence`.
    """
    require_x64()
    data = _as_data(model, data)
    extra = [s.name for s in model.sites if s.role not in ("lambda", "log10_Lambda")]
    if extra:
        raise ValueError(f"the no-lag evidence is a single likelihood value only when λ is the "
                         f"only free parameter; this model also samples {', '.join(extra)}: "
                         "build the model with the λ prior 'fixed:0' and call log_evidence")
    t0 = time.perf_counter()
    value = float(np.asarray(model.lambda_log_likelihood(np.zeros(1), data))[0])
    return EvidenceResult("exact", value, 0.0, {"lambda": 0.0, "time_s":
                                                time.perf_counter() - t0})


# ----------------------------------------------------------------------------------------------
# the entry point


def log_evidence(model: LagModel, data: ModelData | Sequence[EventData] | EventData,
                 method: str = "quadrature", *, rng_key: Any = 0, posterior: Any = None,
                 num_live: int = 500, num_delete: int | None = None,
                 num_inner_steps: int | None = None, termination: float = 1e-3,
                 max_dead: int | None = None, num_shrinkage: int = 200,
                 num_warmup: int = 1000, num_samples: int = 1000, num_chains: int = 4,
                 num_proposal: int | None = None, bridge_tol: float = 1e-10,
                 bridge_max_iter: int = 1000, scan: int | None = None, tol: float = 1e-8,
                 max_level: int | None = None) -> EvidenceResult:
    """The log marginal likelihood ln Z of a model for one data set, with its error.

    Parameters
    ----------
    model : LagModel
        From :func:`bayeslag.numpyro_models.build_model`.
    data : ModelData or EventData (one per source)
    method : {"quadrature", "bridge", "nested", "exact"}
        The estimator (module docstring). ``"exact"``: the no-lag model (λ = 0) of the
        model's sources, :func:`no_lag_log_evidence`.
    rng_key : int or PRNG key
        Seed of NUTS and of the bridge proposal draws (bridge), of the initial live points,
        the slice moves and the shrinkage draws (nested).
    posterior : xarray.DataTree, optional
        NUTS draws of this model and data (:func:`bayeslag.inference.sample`) for bridge
        sampling; sampled here with ``num_warmup``, ``num_samples``, ``num_chains`` if None.
    num_live, num_delete, num_inner_steps, termination, max_dead, num_shrinkage
        Nested sampling: live points (≥ 500 recommended), points replaced per step (default
        num_live // 20), slice steps per replacement (default max(5, 3 · dim)), stopping
        fraction of the evidence held by the live points, a cap on dead points (default
        200 · num_live) and the number of simulated shrinkage sequences for the error.
    num_warmup, num_samples, num_chains
        NUTS settings when bridge sampling samples the posterior itself.
    num_proposal : int, optional
        Bridge: proposal draws (default: as many as posterior draws in the iteration half).
    bridge_tol, bridge_max_iter
        Bridge: convergence of the iteration in ln Z.
    scan, tol, max_level
        Quadrature: scan points per axis, tolerance on |I_k − I_(k−1)| (ln Z), finest level.

    Returns
    -------
    EvidenceResult
    """
    require_x64()
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    data = _as_data(model, data)
    if method == "exact":
        return no_lag_log_evidence(model, data)
    if method == "quadrature":
        return _quadrature(model, data, scan=scan, tol=tol, max_level=max_level)
    if method == "bridge":
        return _bridge(model, data, rng_key=rng_key, posterior=posterior,
                       num_warmup=num_warmup, num_samples=num_samples, num_chains=num_chains,
                       num_proposal=num_proposal, max_iter=bridge_max_iter, tol=bridge_tol)
    return _nested(model, data, rng_key=rng_key, num_live=num_live, num_delete=num_delete,
                   num_inner_steps=num_inner_steps, termination=termination,
                   max_dead=max_dead, num_shrinkage=num_shrinkage)


# ----------------------------------------------------------------------------------------------
# Bayes factors


def bayes_factor(result_a: EvidenceResult, result_b: EvidenceResult, *, model_a: str = "a",
                 model_b: str = "b") -> BayesFactor:
    """ln B_ab = ln Z_a − ln Z_b, error √(σ_a² + σ_b²) (the two estimates independent; for
    bridge or nested estimates from the same draws this is not so — compute them separately).
    """
    lnb = result_a.log_evidence - result_b.log_evidence
    err = math.hypot(result_a.log_evidence_error, result_b.log_evidence_error)
    return BayesFactor(float(lnb), float(err), model_a, model_b,
                       f"{result_a.method} - {result_b.method}")


def jeffreys_reading(ln_b: float, names: tuple[str, str] = ("a", "b")) -> str:
    """The Kass & Raftery (1995, JASA 90, 773, sec. 3.2) reading of ln B_ab.

    On |ln B| (natural log; their 2 ln B scale halved): < 1 "not worth more than a bare
    mention", 1–3 "positive", 3–5 "strong", > 5 "very strong", in favour of ``names[0]``
    when ln B > 0, else ``names[1]``. A convention, not a probability.
    """
    a, b = names
    mag = abs(float(ln_b))
    favoured = a if ln_b > 0 else b
    if mag < 1:
        label = "not worth more than a bare mention"
    elif mag < 3:
        label = "positive"
    elif mag < 5:
        label = "strong"
    else:
        label = "very strong"
    return f"{label} evidence for {favoured} (|ln B| = {mag:.2f}; Kass & Raftery 1995 scale)"


def equivalent_significance(ln_b: float, convention: str = "sellke") -> dict[str, Any]:
    """A Gaussian-equivalent significance of ln B, under a stated convention.

    ``"sellke"`` (default): the Sellke, Bayarri & Berger (2001, Am. Stat. 55, 62) calibration.
    For a p-value p < 1/e the Bayes factor against the null is at most B ≤ −1/(e p ln p); the
    p-value equivalent to B is the p solving −e p ln p = 1/B, turned into a two-sided Gaussian
    number of σ. Defined for B > 1 (p < 1/e); at B ≤ 1 the result is 0 σ. Examples:
    B = 2.46 ↔ p = 0.05 (1.96 σ), B = 23.0 ↔ p = 0.0027 (3 σ).

    ``"wilks"``: treats 2 |ln B| as a likelihood-ratio statistic with one degree of freedom
    (χ²₁), σ = √(2 |ln B|). Only a reading aid: a Bayes factor is not a likelihood ratio.

    Returns
    -------
    dict
        ``sigma``, ``p_value`` (two-sided), ``favours`` ("a" if ln B > 0 else "b") and
        ``convention`` (the text of the convention used).
    """
    from scipy import optimize, special

    mag = abs(float(ln_b))
    favours = "a" if ln_b > 0 else "b"
    if convention == "wilks":
        sigma = math.sqrt(2.0 * mag)
        p = float(special.erfc(sigma / math.sqrt(2.0)))
        text = "Wilks-type reading: 2|ln B| ~ chi^2_1, sigma = sqrt(2|ln B|) (a convention)"
    elif convention == "sellke":
        text = ("Sellke-Bayarri-Berger calibration: B = -1/(e p ln p), p two-sided Gaussian "
                "(a convention; a bound, not a frequentist p-value)")
        if mag <= 0.0:
            return {"sigma": 0.0, "p_value": 1.0, "favours": favours, "convention": text}

        # solve ln(-e p ln p) = -ln B for ln p in (-inf, -1)
        def g(lp: float) -> float:
            return 1.0 + lp + math.log(-lp) + mag

        lp = optimize.brentq(g, -mag - 50.0 - 10 * math.log1p(mag), -1.0, xtol=1e-14)
        p = math.exp(lp)
        sigma = float(-special.ndtri(0.5 * p)) if p > 0 else math.inf
    else:
        raise ValueError(f"convention must be 'sellke' or 'wilks', got {convention!r}")
    return {"sigma": float(sigma), "p_value": float(p), "favours": favours,
            "convention": text}


def savage_dickey(model: LagModel, data: ModelData | Sequence[EventData], posterior: Any = None,
                  *, method: str = "kde", rng_key: Any = 0, num_warmup: int = 1000,
                  num_samples: int = 1000, num_chains: int = 4) -> BayesFactor:
    """Savage–Dickey density ratio: ln B_01 of the no-lag model (λ = 0) against the model.

    ln B_01 = ln p(λ = 0 | D) − ln p(λ = 0) for a λ-only model whose prior density at 0 is
    finite and positive (uniform containing 0, normal, truncated normal): the nested no-lag
    model has the same (fixed) other parameters.

    Parameters
    ----------
    method : {"kde", "quadrature"}
        ``"kde"``: posterior density at 0 from a Gaussian kernel density estimate of the NUTS
        draws of λ (``posterior``, sampled if None), bandwidth by Silverman's rule with the ESS
        as sample size, reflected at a hard prior edge at 0; the error is the KDE's
        standard deviation √(R(K) p̂ / (n_eff h)) / p̂ (variance only: the bias h² p''/2 is
        not included). ``"quadrature"``: p(0 | D) = L(0) p(0) / Z with Z from
        :func:`log_evidence` (exact in 1-D; then ln B_01 = ln L(0) − ln Z identically, the
        quadrature Bayes factor against :func:`no_lag_log_evidence`).

    Raises
    ------
    ValueError
        For the ``loguniform_scale`` prior (its density vanishes on a gap around λ = 0: the
        no-lag model is not nested in it with a finite density) or a prior with zero density
        at 0, and for models with other free parameters.
    """
    require_x64()
    data = _as_data(model, data)
    prior = model.lambda_prior
    if model.sign_marginalised:
        raise ValueError("Savage-Dickey needs a λ prior with finite, positive density at λ = 0; "
                         "the loguniform_scale prior is zero on |λ| < λ(Λ_max) (the no-lag "
                         "model is its limit Λ_max → ∞, not a point of it): compare the "
                         "evidences with log_evidence and no_lag_log_evidence instead")
    if not model.is_lambda_only:
        raise ValueError("Savage-Dickey here needs a model whose only free parameter is λ")
    log_p0 = float(prior.log_pdf_lambda(np.zeros(1), model.order, model.cosmo.H0)[0])
    if not np.isfinite(log_p0):
        raise ValueError(f"the λ prior {prior.describe()} has zero density at λ = 0")
    if method == "quadrature":
        q = log_evidence(model, data, "quadrature")
        ll0 = float(np.asarray(model.lambda_log_likelihood(np.zeros(1), data))[0])
        return BayesFactor(ll0 - q.log_evidence, q.log_evidence_error, "no lag",
                           model.card.name, "savage_dickey_quadrature",
                           {"log_posterior_density_at_0": ll0 + log_p0 - q.log_evidence,
                            "log_prior_density_at_0": log_p0})
    if method != "kde":
        raise ValueError(f"method must be 'kde' or 'quadrature', got {method!r}")
    dt, _ = _posterior_draws(model, data, posterior, rng_key, num_warmup, num_samples,
                             num_chains)
    lam = np.asarray(dt["posterior"]["lam"].values, dtype=np.float64)
    n_eff = min(_ess(lam.reshape(lam.shape[0], -1)), float(lam.size))
    flat = lam.reshape(-1)
    sd = float(np.std(flat, ddof=1))
    iqr = float(np.subtract(*np.percentile(flat, [75, 25])))
    spread = min(sd, iqr / 1.349) if iqr > 0 else sd
    h = 0.9 * spread * n_eff ** -0.2
    lo, hi = prior.support()
    dens0 = float(np.mean(np.exp(-0.5 * (flat / h) ** 2))) / (h * math.sqrt(2 * math.pi))
    reflected = lo == 0.0 or hi == 0.0
    if reflected:  # reflection at a hard edge at 0: the mirrored kernel doubles the density
        dens0 *= 2.0
    if dens0 <= 0:
        raise ValueError("no posterior draws near λ = 0 (the KDE density is 0): use "
                         "method='quadrature'")
    rk = 1.0 / (2.0 * math.sqrt(math.pi))
    rel = math.sqrt(rk / (n_eff * h * dens0)) if not reflected else math.sqrt(
        2 * rk / (n_eff * h * dens0))
    return BayesFactor(math.log(dens0) - log_p0, rel, "no lag", model.card.name,
                       "savage_dickey_kde",
                       {"log_posterior_density_at_0": math.log(dens0),
                        "log_prior_density_at_0": log_p0, "bandwidth": h, "ess": n_eff,
                        "reflected_at_edge": reflected,
                        "error_note": "KDE variance only; its bias (h^2 p''(0)/2) is not "
                                      "included"})
