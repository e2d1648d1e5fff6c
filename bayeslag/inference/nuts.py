"""The NUTS driver: one jitted chain function per model, configuration and data shapes.

See :mod:`bayeslag.inference` for how sampling is set up (numpyro's ``hmc`` with the model's
data as dynamic arguments, compiled once and cached; parallel, sequential or vectorised chains).
"""

from __future__ import annotations

import ctypes
import os
import sys
import time
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import as_key
from bayeslag.inference.config import SamplerConfig
from bayeslag.inference.datatree import build_datatree
from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import LagModel, ModelData

__all__ = [
    "default_chain_method",
    "default_precondition",
    "default_target_accept",
    "limit_malloc_mmap_threshold",
    "sample",
    "sample_batch",
    "whitening_factor",
]

_SIGN_STREAM = 0x5167  # fold_in data of the key that draws the sign (loguniform_scale prior)


class _Progress:
    """A tqdm bar fed from inside the compiled loops (``jax.debug.callback``)."""

    current: Any = None

    @classmethod
    def tick(cls, amount: Any) -> None:
        if cls.current is not None:
            cls.current.update(int(amount))


def _progress_rate(total: int) -> int:
    return max(1, total // 50)


class _Compiled:
    """The jitted single-chain NUTS run of one model and sampler configuration."""

    def __init__(self, model: LagModel, config: SamplerConfig, data: ModelData) -> None:
        from numpyro.distributions import biject_to
        from numpyro.infer.hmc import hmc
        from numpyro.infer.util import get_potential_fn

        # The latent sites are the model's own (LagModel.sites): their priors give the
        # transforms to the unconstrained space and the initial values, so nothing is
        # evaluated eagerly (numpyro's initialize_model runs the likelihood op by op, seconds).
        dists = {s.name: s.distribution() for s in model.sites}
        inv_transforms = {k: biject_to(d.support) for k, d in dists.items()}
        prototype = {k: jnp.zeros(inv_transforms[k].inverse_shape(d.shape()))
                     for k, d in dists.items()}
        deterministic = model.sign_marginalised or bool(model.parameter_sites)
        potential_fn_gen, postprocess_fn_gen = get_potential_fn(
            model, inv_transforms, replay_model=deterministic, dynamic_args=True)

        def initial_z(key):
            """Initial unconstrained point in the manner of numpyro's ``init_to_median``.

            The median of 15 prior draws of each site, mapped to the unconstrained space.
            """
            z = {}
            for k, (name, d) in zip(jax.random.split(key, len(dists)), dists.items(),
                                    strict=True):
                z[name] = inv_transforms[name].inv(jnp.median(d.sample(k, (15,)), axis=0))
            return z

        precondition = config.precondition
        if precondition:
            # NUTS runs on u with z = z0 + L u (flat z in ravel_pytree's sorted-key order); the
            # map is linear, so the potential needs no Jacobian and its values are unchanged.
            _, unravel = ravel_pytree(prototype)

            def whitened_potential_gen(data, z0, factor):
                potential = potential_fn_gen(data)
                return lambda u: potential(unravel(z0 + factor @ u))

            init_kernel, sample_kernel = hmc(potential_fn_gen=whitened_potential_gen,
                                             algo="NUTS")
            dense = bool(config.dense_mass)
        else:
            init_kernel, sample_kernel = hmc(potential_fn_gen=potential_fn_gen, algo="NUTS")
            names = tuple(sorted(prototype))
            dense = [names] if (config.dense_mass and _num_dims(prototype) > 1) else []
        warmup, draws = config.num_warmup, config.num_samples
        rate = _progress_rate(warmup + draws)
        progress = config.progress

        def tick(i, rate):
            if progress:
                jax.lax.cond(i % rate == rate - 1,
                             lambda: jax.debug.callback(_Progress.tick, rate, ordered=False),
                             lambda: None)

        def chain(rng_key, data):
            k_init, k_run = jax.random.split(rng_key)
            z_init = initial_z(k_init)
            if precondition:
                z0 = ravel_pytree(z_init)[0]
                potential = potential_fn_gen(data)
                hessian = jax.hessian(lambda f: potential(unravel(f)))(z0)
                factor = whitening_factor(hessian)
                args = (data, z0, factor)
                start = jnp.zeros_like(z0)

                def to_z(u):
                    return unravel(z0 + factor @ u)
            else:
                args, start = (data,), z_init

                def to_z(u):
                    return u
            state = init_kernel(start, warmup,
                                target_accept_prob=config.target_accept_prob,
                                max_tree_depth=config.max_tree_depth, dense_mass=dense,
                                forward_mode_differentiation=config.forward_mode,
                                model_args=args, rng_key=k_run)
            valid = jnp.isfinite(state.potential_energy)

            # one loop over warm-up and draws: the NUTS step (and the likelihood and its
            # gradient inside it) is compiled once, not once per phase
            def step(s, i):
                tick(i, rate)
                s = sample_kernel(s, model_args=args)
                stats = {"diverging": s.diverging, "energy": s.energy,
                         "potential_energy": s.potential_energy, "num_steps": s.num_steps,
                         "accept_prob": s.accept_prob, "step_size": s.adapt_state.step_size}
                return s, (s.z, stats)

            state, (zs, stats) = jax.lax.scan(step, state, jnp.arange(warmup + draws))
            zs, stats = jax.tree.map(lambda x: x[warmup:], (zs, stats))
            samples = jax.vmap(lambda u: postprocess_fn_gen(data)(to_z(u)))(zs)
            return samples, stats, valid

        self.chain = chain
        self.config = config
        self.sequential = jax.jit(chain)
        self._vectorized = None
        self._parallel = None

    def run_batch(self, keys: jax.Array, datas: Sequence[ModelData]
                  ) -> tuple[dict, dict, np.ndarray]:
        """One chain per data set, the compiled single-chain function called for each."""
        outs = [self.sequential(k, d) for k, d in zip(keys, datas, strict=True)]
        return jax.tree.map(lambda *xs: jnp.stack(xs), *outs)

    def run(self, keys: jax.Array, data: ModelData, method: str = "sequential"
            ) -> tuple[dict, dict, np.ndarray]:
        if method == "sequential":
            outs = [self.sequential(k, data) for k in keys]
            return jax.tree.map(lambda *xs: jnp.stack(xs), *outs)
        if method == "vectorized":
            if self._vectorized is None:
                self._vectorized = jax.jit(jax.vmap(self.chain, in_axes=(0, None)))
            return self._vectorized(keys, data)
        if self._parallel is None:
            self._parallel = jax.pmap(self.chain, in_axes=(0, None))
        return self._parallel(keys, data)


def _num_dims(tree: Mapping[str, Any]) -> int:
    return int(sum(np.size(v) for v in tree.values()))


def whitening_factor(hessian: Any, rel_floor: float = 1e-10) -> jax.Array:
    """A factor L with L Lᵀ = H⁻¹ for the Hessian H of a potential, made positive definite.

    H = V diag(e) Vᵀ (symmetrised); the factor is V diag(1/√a) with a = max(|e|, rel_floor ·
    max|e|): a direction of negative curvature (an initial point away from the mode) keeps its
    scale instead of breaking the factorisation, and a flat one gets a finite scale. A
    non-finite H (or H = 0) gives the identity. Mapping z = z₀ + L u makes the potential's
    Hessian at z₀ the identity in u, the scale NUTS starts its warm-up with.

    Parameters
    ----------
    hessian : array (n, n)
        Hessian of the potential (negative log density) in the unconstrained space.
    rel_floor : float
        Smallest curvature kept, relative to the largest.

    Returns
    -------
    jax.Array (n, n)
    """
    h = jnp.asarray(hessian, dtype=jnp.float64)
    n = h.shape[-1]
    finite = jnp.all(jnp.isfinite(h))
    h = jnp.where(finite, 0.5 * (h + h.T), jnp.eye(n))
    e, v = jnp.linalg.eigh(h)
    a = jnp.abs(e)
    top = jnp.max(a)
    a = jnp.where(top > 0, jnp.maximum(a, rel_floor * top), 1.0)
    return jnp.where(finite & (top > 0), v / jnp.sqrt(a), jnp.eye(n))


def default_precondition(model: LagModel) -> bool:
    """True when more than one dimension is sampled (see :func:`sample`, ``precondition``)."""
    return sum(1 if s.size is None else s.size for s in model.sites) > 1


_M_MMAP_THRESHOLD = -3  # glibc <malloc.h>
_MMAP_THRESHOLD_BYTES = 65536
_MALLOC_STATE: dict[str, bool | None] = {"set": None}


def limit_malloc_mmap_threshold() -> bool:
    """Fix glibc's mmap threshold at 64 KiB (``mallopt(M_MMAP_THRESHOLD, 65536)``), once.

    Chains in parallel (``jax.pmap`` over host devices) allocate their per-event temporaries
    on one thread per device. glibc raises its mmap threshold dynamically after the first
    large free, so later blocks of 64 KiB–32 MiB come from the per-thread arenas, which are
    not returned to the system before the XLA execution ends: the process grew by
    ~150–180 KB per leapfrog step (22.9 GB for the 13-parameter four-source fit, TOOLING.md
    pitfall 11). A fixed threshold turns the dynamic adjustment off. :func:`sample` calls
    this for ``chain_method="parallel"``. Nothing is done where the C library has no
    ``mallopt`` (not glibc) or when ``MALLOC_MMAP_THRESHOLD_`` is set in the environment (the
    user's choice is kept).

    Returns
    -------
    bool
        Whether the threshold is fixed (by this call, an earlier one, or the environment).
    """
    if _MALLOC_STATE["set"] is None:
        if os.environ.get("MALLOC_MMAP_THRESHOLD_"):
            _MALLOC_STATE["set"] = True
        elif not sys.platform.startswith("linux"):
            _MALLOC_STATE["set"] = False
        else:
            try:
                mallopt = ctypes.CDLL("libc.so.6").mallopt
            except (OSError, AttributeError):
                _MALLOC_STATE["set"] = False
            else:
                mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
                mallopt.restype = ctypes.c_int
                _MALLOC_STATE["set"] = mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES) == 1
    return bool(_MALLOC_STATE["set"])


_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _compiled(model: LagModel, config: SamplerConfig, data: ModelData) -> _Compiled:
    per_model = _COMPILED.setdefault(model, {})
    shapes = tuple((tuple(np.shape(x)), str(jnp.result_type(x)))
                   for x in jax.tree_util.tree_leaves(data))
    # the single-chain function does not depend on the number of chains nor on how they
    # are run: one entry serves sample() with any num_chains and sample_batch()
    chain_config = replace(config, num_chains=1, chain_method="sequential")
    key = (chain_config, shapes)
    if key not in per_model:
        per_model[key] = _Compiled(model, chain_config, data)
    return per_model[key]


def default_target_accept(model: LagModel) -> float:
    """Target acceptance by model: 0.99, 0.95 or numpyro's 0.8.

    0.99 for the sign-marginalised loguniform-scale prior; 0.95 for the hierarchical
    intrinsic-lag model (its posterior narrows towards small population scales: 2 divergences
    in 4 × 1000 draws of the four boosted sources at 0.9, README "Intrinsic lags"); else 0.8.
    """
    if model.sign_marginalised:
        return 0.99
    return 0.95 if getattr(model, "intrinsic", None) is not None and \
        model.intrinsic.mode == "hierarchical" else 0.8


def default_chain_method(num_chains: int) -> str:
    """``parallel`` when JAX has a device per chain, else ``sequential``."""
    if num_chains > 1 and jax.local_device_count() >= num_chains:
        return "parallel"
    return "sequential"


def sample(model: LagModel, data: ModelData | Sequence[EventData], *, rng_key: Any,
           num_warmup: int = 1000, num_samples: int = 1000, num_chains: int = 4,
           chain_method: str | None = None, progress: bool = False,
           target_accept_prob: float | None = None, max_tree_depth: int = 10,
           dense_mass: bool = True, forward_mode: bool | None = None,
           precondition: bool | None = None, pointwise: str = "auto",
           attrs: Mapping[str, Any] | None = None) -> Any:
    """Run NUTS on a model and return the posterior as an ArviZ DataTree.

    Parameters
    ----------
    model : LagModel
        From :func:`bayeslag.numpyro_models.build_model`.
    data : ModelData or sequence of EventData
        The model's argument (``model.data(events)``), or the events (one per source).
    rng_key : int or jax PRNG key
    num_warmup, num_samples, num_chains : int
    chain_method : {"parallel", "sequential", "vectorized"}, optional
        Default: :func:`default_chain_method`.
    progress : bool
        Show a progress bar (stderr).
    target_accept_prob : float, optional
        Target acceptance of the step-size adaptation. Default 0.8, and 0.99 for the
        sign-marginalised ``loguniform_scale`` prior: its posterior in log10 Λ is flat where
        the prior dominates and falls steeply where the data exclude large |λ|, and the
        adapted step size gives divergences there: for GRB 090510 (60 events, Λ in
        [1e16, 1e21] GeV, 2 × (500 + 1500)), 38 of 4000 transitions at 0.8; at 0.95 none for
        19 of 20 seeds but 2 of 3000 for seed 8; at 0.99 none for seeds 8–19, with 1.5× the
        leapfrog steps (tests/inference/test_inference.py).
    max_tree_depth, dense_mass
        NUTS settings (dense mass matrix only matters with more than one sampled dimension).
    forward_mode : bool, optional
        Gradients of the potential by forward-mode differentiation (one JVP per sampled
        dimension). Default: on for one sampled dimension, where a JVP costs less than a VJP
        (measured 15–20 % per gradient on the four boosted sources), off otherwise.
    precondition : bool, optional
        Sample in whitened coordinates u of the unconstrained space, z = z₀ + L u, with z₀ the
        initial point and L Lᵀ the inverse Hessian of the potential there
        (:func:`whitening_factor`; one Hessian per chain, computed inside the compiled chain).
        Warm-up then starts from unit scales that match the posterior instead of numpyro's
        identity mass matrix in z, and the adapted (dense) mass matrix is regularised towards
        the identity in u, not in z. The target distribution is the same (a linear map; the
        potential values are unchanged). Default (:func:`default_precondition`): on when more
        than one dimension is sampled.
    pointwise : {"auto", "event", "source"}
        Per-event log-likelihood values, per-source totals, or events unless draws × events
        exceeds :data:`POINTWISE_LIMIT`.
    attrs : mapping, optional
        Extra root attributes (e.g. provenance); values that are not str/number are JSON-encoded.

    Returns
    -------
    xarray.DataTree
        Named by the model's sites, as the evidence estimators read it (``lam``,
        ``grb090510_lat.spectrum.index``, ``tau.SOURCE``; one ``event`` dimension per source).
        :func:`bayeslag.inference.arviz_datatree` turns it into the ArviZ-native tree
        that ``bayeslag fit`` writes to ``posterior.nc`` (identifier names that survive
        attribute access, one event dimension per source, units, a ``prior`` group).
    """
    require_x64()
    if not isinstance(data, ModelData):
        data = model.data(list(data))
    for name, value in (("num_warmup", num_warmup), ("num_samples", num_samples),
                        ("num_chains", num_chains)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < (
                0 if name == "num_warmup" else 1):
            kind = "non-negative" if name == "num_warmup" else "positive"
            raise ValueError(f"{name} must be a {kind} integer, got {value!r}")
    method = chain_method or default_chain_method(num_chains)
    if method not in ("parallel", "sequential", "vectorized"):
        raise ValueError(f"chain_method must be parallel, sequential or vectorized, got "
                         f"{method!r}")
    if method == "parallel" and jax.local_device_count() < num_chains:
        raise ValueError(f"chain_method='parallel' needs {num_chains} devices, JAX has "
                         f"{jax.local_device_count()}: call numpyro.set_host_device_count("
                         f"{num_chains}) before JAX starts, or use 'sequential'")
    if pointwise not in ("auto", "event", "source"):
        raise ValueError(f"pointwise must be auto, event or source, got {pointwise!r}")
    if forward_mode is None:
        forward_mode = sum(1 if s.size is None else s.size for s in model.sites) == 1
    if precondition is None:
        precondition = default_precondition(model)
    if target_accept_prob is None:
        target_accept_prob = default_target_accept(model)
    config = SamplerConfig(int(num_warmup), int(num_samples), int(num_chains), method,
                           float(target_accept_prob), int(max_tree_depth), bool(dense_mass),
                           bool(progress), bool(forward_mode), bool(precondition))
    if method == "parallel":
        limit_malloc_mmap_threshold()
    key = as_key(rng_key)
    k_chains, k_sign = jax.random.split(jax.random.fold_in(key, 0))
    compiled = _compiled(model, config, data)
    keys = jax.random.split(k_chains, num_chains)

    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=num_chains * (num_warmup + num_samples), desc=f"NUTS {model.card.name}",
                   unit="it", file=sys.stderr, mininterval=0.5)
        _Progress.current = bar
    try:
        samples, stats, valid = compiled.run(keys, data, method)
        samples = jax.tree.map(np.asarray, samples)
        stats = jax.tree.map(np.asarray, stats)
    finally:
        if bar is not None:
            bar.close()
            _Progress.current = None
    wall = time.perf_counter() - t0
    if not np.all(np.asarray(valid)):
        raise ValueError("the initial point (prior median) has a non-finite log density: the "
                         "data exclude it; check the priors against the data (--lambda-prior, "
                         "--prior)")

    if model.sign_marginalised:
        _draw_sign(samples, k_sign)
    return build_datatree(model, data, samples, stats, config, pointwise, wall, attrs)


def sample_batch(model: LagModel, datas: Sequence[ModelData], *, rng_key: Any,
                 num_warmup: int = 300, num_samples: int = 300,
                 target_accept_prob: float | None = None, max_tree_depth: int = 10,
                 dense_mass: bool = True, forward_mode: bool | None = None,
                 precondition: bool | None = None
                 ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One NUTS chain for each of many data sets of the same shapes (SBC, coverage studies).

    The compiled single-chain function of :func:`sample` is called once per data set (JAX's
    asynchronous dispatch keeps the host out of the way) and no DataTree is built. Measured
    alternatives were slower: a vmapped batch builds its NUTS trees in lockstep and evaluates
    both branches of every ``cond`` (3.4× slower for 10 fits of the 2-parameter GRB 090510
    model), and ``lax.map`` over the chains inside one jit ran 2× slower than this loop.
    The settings are those of :func:`sample` (``precondition`` included).

    Returns
    -------
    samples : dict site → array (B, num_samples, ...)
        Posterior draws of each data set (for the sign-marginalised model with ``lam`` drawn
        as in :func:`sample`).
    diverging : array (B, num_samples) bool
    """
    require_x64()
    datas = list(datas)
    if forward_mode is None:
        forward_mode = sum(1 if s.size is None else s.size for s in model.sites) == 1
    if precondition is None:
        precondition = default_precondition(model)
    if target_accept_prob is None:
        target_accept_prob = default_target_accept(model)
    config = SamplerConfig(int(num_warmup), int(num_samples), 1, "sequential",
                           float(target_accept_prob), int(max_tree_depth), bool(dense_mass),
                           False, bool(forward_mode), bool(precondition))
    key = as_key(rng_key)
    k_chains, k_sign = jax.random.split(jax.random.fold_in(key, 0))
    compiled = _compiled(model, config, datas[0])
    samples, stats, valid = compiled.run_batch(jax.random.split(k_chains, len(datas)), datas)
    samples = jax.tree.map(np.asarray, samples)
    if not np.all(np.asarray(valid)):
        raise ValueError("the initial point (prior median) has a non-finite log density "
                         "for some data sets; check the priors against the data")
    if model.sign_marginalised:
        _draw_sign(samples, k_sign)
    return samples, np.asarray(stats["diverging"])


def _draw_sign(samples: dict[str, np.ndarray], key: jax.Array) -> None:
    """λ = sign × |λ| with the sign drawn from its exact conditional posterior."""
    log_odds = samples["sign_log_odds"]
    u = np.asarray(jax.random.uniform(jax.random.fold_in(key, _SIGN_STREAM), log_odds.shape,
                                      dtype=jnp.float64))
    p_pos = 1.0 / (1.0 + np.exp(-np.clip(log_odds, -700, 700)))
    samples["lam"] = np.where(u < p_pos, 1.0, -1.0) * samples["lam_abs"]


