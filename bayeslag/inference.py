"""NUTS posteriors of a :class:`~bayeslag.numpyro_models.LagModel` as ArviZ DataTrees.

Sampling
--------
:func:`sample` runs numpyro's NUTS (``numpyro.infer.hmc.hmc(potential_fn_gen=..., algo="NUTS")``
with the potential of :func:`numpyro.infer.util.get_potential_fn` in ``dynamic_args`` mode,
i.e. the model's data are arguments, as with ``MCMC(..., jit_model_args=True)``). Initial
values (median of 15 prior draws per site, as :func:`numpyro.infer.init_to_median`; a
non-finite initial log density is an error), warm-up (step size by dual averaging,
mass matrix by Welford; dense when more than one site is sampled) and the draws of one chain
are one jitted function, compiled once per model, sampler configuration and data shapes and
kept in a cache: a second data set of the same shapes reuses it (no retrace, no recompile —
``tests/test_numpyro_models.py`` checks both). ``numpyro.infer.MCMC`` is not used as the
driver because in numpyro 0.22 its collection loop is re-jitted with a fresh static argument
on every ``run()`` and for every chain of a sequential run (measured: 2.8 s of XLA compilation
per chain and run for a 60-event source), which would dominate SBC and study loops.

Chains run ``"parallel"`` (``jax.pmap``, one per device: call
``numpyro.set_host_device_count(n)`` before JAX starts, as the CLI and the benchmark do),
``"sequential"`` (one compiled chain function called per chain) or ``"vectorized"``
(``jax.vmap``). The default is parallel when there are as many devices as chains, else
sequential. A progress bar (tqdm, fed by ``jax.debug.callback`` from inside the loops) shows
warm-up and sampling.

Output
------
An ArviZ DataTree (arviz-base ``from_dict``) with groups ``posterior`` (every site; ``lam``
always present when λ is free; for the ``loguniform_scale`` prior the sign is drawn after
sampling from its exact conditional, see :mod:`bayeslag.numpyro_models`), ``sample_stats``
(``diverging``, ``energy``, ``lp``, ``n_steps``, ``tree_depth``, ``reached_max_treedepth``,
``acceptance_rate``, ``step_size``), ``log_likelihood`` (``events``: log p(t_i, E_i | draw) of
every event of every source, concatenated; ``constant_data.event_source`` names the source of
each; or per source totals ``sources`` when draws × events is large), ``observed_data`` (the
events) and ``constant_data`` (κ_* offset/basis/value per source, redshifts, windows, event
counts), the model description, sampler settings and provenance (command, git revision,
package versions) in the root attributes. :func:`write_posterior` writes it to netCDF
(h5netcdf).

Diagnostics and summaries
-------------------------
:func:`diagnose` calls ``arviz_stats.diagnose`` (divergences, tree-depth saturation, E-BFMI,
bulk/tail ESS ≥ 100 per chain, rank and folded R̂ ≤ 1.01) and reports ``arviz_stats.rhat``,
``ess`` and ``bfmi``; nothing is re-implemented. :func:`lambda_summary` gives the posterior
mean, 68/95 % equal-tailed intervals and one-sided 95 % limits of λ with their Monte Carlo
errors (``arviz_stats.mcse``), and the corresponding limits on Λ.

One-sided limits, definition
    ``lambda_upper95_subluminal`` is the 95 % quantile of the posterior of λ,
    P(λ ≤ λ_up | D) = 0.95; ``lambda_lower95_superluminal`` is its 5 % quantile,
    P(λ ≥ λ_lo | D) = 0.95. Both come from the one posterior under the stated prior — no
    second prior restricted to one sign — so they are the Bayesian counterparts of the
    frequentist λ_lim,high and λ_lim,low of :mod:`bayeslag.frequentist` and reduce to
    sign-conditional limits when the posterior sits on one side. With λ_up > 0 the subluminal
    scale is Λ > (H0 λ_up)^(-1/I), with λ_lo < 0 the superluminal one Λ > (H0 |λ_lo|)^(-1/I)
    (PHYSICS.md); a quantile on the wrong side of 0 gives no limit (None, with a note). The
    sign-conditional quantiles (95 % of λ | λ > 0, 5 % of λ | λ < 0; the limits a prior
    truncated to that sign would give) are reported too, as ``*_given_positive`` /
    ``*_given_negative``.

:func:`grid_posterior` is the exact one-dimensional posterior of a λ-only model on a dense
grid (same likelihood × prior), used to validate NUTS.

CLI
---
:func:`add_fit_arguments` and :func:`cmd_fit` implement ``bayeslag fit``; the work is
:func:`run_fit`, which writes ``posterior.nc``, ``summary.json``, ``provenance.json`` and the
dashboard (:mod:`bayeslag.dashboard`) into the output folder.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import as_key
from bayeslag._internal.jsonio import dumps, provenance, write_json, write_provenance
from bayeslag.cards import DispersionCard, load
from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import LagModel, ModelData, build_model
from bayeslag.physics import DEFAULT_COSMOLOGY, PLANCK_ENERGY_GEV, Cosmology, scale_from_lambda
from bayeslag.priors import PriorConfig, load_priors, parse_lambda_prior
from bayeslag.sources import SourceCard

__all__ = [
    "EXIT_DIAGNOSTICS_FAILED",
    "GridPosterior",
    "SamplerConfig",
    "add_fit_arguments",
    "cmd_fit",
    "diagnose",
    "grid_posterior",
    "lambda_summary",
    "run_fit",
    "sample",
    "sample_batch",
    "summarize",
    "write_posterior",
]

#: Exit status of ``bayeslag fit`` when the diagnostics fail (results are written anyway).
EXIT_DIAGNOSTICS_FAILED = 3
#: Above this many (draws × events) the log_likelihood group holds per-source totals.
POINTWISE_LIMIT = 20_000_000
_SIGN_STREAM = 0x5167  # fold_in data of the key that draws the sign (loguniform_scale prior)


# ----------------------------------------------------------------------------------------------
# the sampler


@dataclass(frozen=True)
class SamplerConfig:
    """NUTS settings (hashable: one compiled chain function per model and config)."""

    num_warmup: int = 1000
    num_samples: int = 1000
    num_chains: int = 4
    chain_method: str = "sequential"
    target_accept_prob: float = 0.8
    max_tree_depth: int = 10
    dense_mass: bool = True
    progress: bool = False
    forward_mode: bool = False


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
            """numpyro's init_to_median: the median of 15 prior draws of each site, mapped to
            the unconstrained space."""
            z = {}
            for k, (name, d) in zip(jax.random.split(key, len(dists)), dists.items(),
                                    strict=True):
                z[name] = inv_transforms[name].inv(jnp.median(d.sample(k, (15,)), axis=0))
            return z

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
            state = init_kernel(initial_z(k_init), warmup,
                                target_accept_prob=config.target_accept_prob,
                                max_tree_depth=config.max_tree_depth, dense_mass=dense,
                                forward_mode_differentiation=config.forward_mode,
                                model_args=(data,), rng_key=k_run)
            valid = jnp.isfinite(state.potential_energy)

            # one loop over warm-up and draws: the NUTS step (and the likelihood and its
            # gradient inside it) is compiled once, not once per phase
            def step(s, i):
                tick(i, rate)
                s = sample_kernel(s, model_args=(data,))
                stats = {"diverging": s.diverging, "energy": s.energy,
                         "potential_energy": s.potential_energy, "num_steps": s.num_steps,
                         "accept_prob": s.accept_prob, "step_size": s.adapt_state.step_size}
                return s, (s.z, stats)

            state, (zs, stats) = jax.lax.scan(step, state, jnp.arange(warmup + draws))
            zs, stats = jax.tree.map(lambda x: x[warmup:], (zs, stats))
            samples = jax.vmap(postprocess_fn_gen(data))(zs)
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
    """0.95 for the sign-marginalised loguniform-scale prior, else numpyro's 0.8."""
    return 0.95 if model.sign_marginalised else 0.8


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
           pointwise: str = "auto", attrs: Mapping[str, Any] | None = None) -> Any:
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
        Target acceptance of the step-size adaptation. Default 0.8, and 0.95 for the
        sign-marginalised ``loguniform_scale`` prior: its posterior in log10 Λ is flat where
        the prior dominates and falls steeply where the data exclude large |λ|, and at 0.8 the
        adapted step size gave divergences there (38 of 4000 transitions for GRB 090510,
        none at 0.95; tests/test_inference.py).
    max_tree_depth, dense_mass
        NUTS settings (dense mass matrix only matters with more than one sampled dimension).
    forward_mode : bool, optional
        Gradients of the potential by forward-mode differentiation (one JVP per sampled
        dimension). Default: on for one sampled dimension, where a JVP costs less than a VJP
        (measured 15–20 % per gradient on the four boosted sources), off otherwise.
    pointwise : {"auto", "event", "source"}
        Per-event log-likelihood values, per-source totals, or events unless draws × events
        exceeds :data:`POINTWISE_LIMIT`.
    attrs : mapping, optional
        Extra root attributes (e.g. provenance); values that are not str/number are JSON-encoded.

    Returns
    -------
    xarray.DataTree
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
    if target_accept_prob is None:
        target_accept_prob = default_target_accept(model)
    config = SamplerConfig(int(num_warmup), int(num_samples), int(num_chains), method,
                           float(target_accept_prob), int(max_tree_depth), bool(dense_mass),
                           bool(progress), bool(forward_mode))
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
        raise RuntimeError("the initial point (prior median) has a non-finite log density; "
                           "check the priors against the data")

    if model.sign_marginalised:
        _draw_sign(samples, k_sign)
    return _datatree(model, data, samples, stats, config, pointwise, wall, attrs)


def sample_batch(model: LagModel, datas: Sequence[ModelData], *, rng_key: Any,
                 num_warmup: int = 300, num_samples: int = 300,
                 target_accept_prob: float | None = None, max_tree_depth: int = 10,
                 dense_mass: bool = True, forward_mode: bool | None = None
                 ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One NUTS chain for each of many data sets of the same shapes (SBC, coverage studies).

    The compiled single-chain function of :func:`sample` is called once per data set (JAX's
    asynchronous dispatch keeps the host out of the way) and no DataTree is built. Measured
    alternatives were slower: a vmapped batch builds its NUTS trees in lockstep and evaluates
    both branches of every ``cond`` (3.4× slower for 10 fits of the 2-parameter GRB 090510
    model), and ``lax.map`` over the chains inside one jit ran 2× slower than this loop.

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
    if target_accept_prob is None:
        target_accept_prob = default_target_accept(model)
    config = SamplerConfig(int(num_warmup), int(num_samples), 1, "sequential",
                           float(target_accept_prob), int(max_tree_depth), bool(dense_mass),
                           False, bool(forward_mode))
    key = as_key(rng_key)
    k_chains, k_sign = jax.random.split(jax.random.fold_in(key, 0))
    compiled = _compiled(model, config, datas[0])
    samples, stats, valid = compiled.run_batch(jax.random.split(k_chains, len(datas)), datas)
    samples = jax.tree.map(np.asarray, samples)
    if not np.all(np.asarray(valid)):
        raise RuntimeError("the initial point (prior median) has a non-finite log density "
                           "for some data sets")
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


# ----------------------------------------------------------------------------------------------
# the DataTree


def _jsonable(value: Any) -> Any:
    if isinstance(value, str | int | float | bool | np.integer | np.floating):
        return value
    return dumps(value)


def _datatree(model: LagModel, data: ModelData, samples: dict, stats: dict,
              config: SamplerConfig, pointwise: str, wall: float,
              attrs: Mapping[str, Any] | None) -> Any:
    from arviz_base import from_dict

    names = model.source_names
    dims, coords = model.dims()
    posterior = {k: np.asarray(v) for k, v in samples.items()}

    n_steps = stats["num_steps"].astype(np.int64)
    tree_depth = np.floor(np.log2(np.maximum(n_steps, 1))).astype(np.int64) + 1
    sample_stats = {
        "diverging": stats["diverging"].astype(bool),
        "energy": stats["energy"],
        "lp": -stats["potential_energy"],
        "n_steps": n_steps,
        "tree_depth": tree_depth,
        "reached_max_treedepth": tree_depth >= config.max_tree_depth,
        "acceptance_rate": stats["accept_prob"],
        "step_size": stats["step_size"],
    }

    masks = [np.asarray(e.mask, dtype=bool) for e in data.events]
    counts = [int(m.sum()) for m in masks]
    num_draws = config.num_chains * config.num_samples
    per = pointwise
    if per == "auto":
        per = "event" if num_draws * sum(counts) <= POINTWISE_LIMIT else "source"
    flat = {k: v.reshape((num_draws, *v.shape[2:])) for k, v in posterior.items()}
    values = model.pointwise_log_likelihood(flat, data, per=per)
    shape = (config.num_chains, config.num_samples)
    if per == "event":
        log_lik = {"events": np.concatenate(values, axis=1).reshape(*shape, -1)}
        dims["events"] = ["event"]
        coords["event"] = np.arange(sum(counts))
    else:
        log_lik = {"sources": np.stack(values, axis=1).reshape(*shape, -1)}
        dims["sources"] = ["source"]

    coords["source"] = list(names)
    observed = {}
    for name, events, mask in zip(names, data.events, masks, strict=True):
        observed[f"{name}.time"] = np.asarray(events.time)[mask]
        observed[f"{name}.energy"] = np.asarray(events.energy)[mask]
        dims[f"{name}.time"] = [f"{name}.event"]
        dims[f"{name}.energy"] = [f"{name}.event"]
    theta = np.asarray(model.theta({}))
    kappa_fixed = np.asarray(data.kappa_offset) + np.asarray(data.kappa_basis) @ theta
    constant = {
        "kappa_offset": np.asarray(data.kappa_offset),
        "kappa_basis": np.asarray(data.kappa_basis).reshape(len(names), -1),
        "kappa_star_at_card_values": kappa_fixed,
        "redshift": np.asarray([s.redshift for s in model.sources]),
        "num_events": np.asarray(counts, dtype=np.int64),
        "t_min": np.asarray([s.t_min for s in model.sources]),
        "t_max": np.asarray([s.t_max for s in model.sources]),
        "e_min": np.asarray([s.e_min for s in model.sources]),
        "e_max": np.asarray([s.e_max for s in model.sources]),
        "e_ref": np.asarray([s.e_ref for s in model.sources]),
        "event_source": np.asarray([n for n, c in zip(names, counts, strict=True)
                                    for _ in range(c)]),
    }
    for k in ("kappa_offset", "kappa_star_at_card_values", "redshift", "num_events", "t_min",
              "t_max", "e_min", "e_max", "e_ref"):
        dims[k] = ["source"]
    dims["kappa_basis"] = ["source", "card_parameter"]
    coords["card_parameter"] = list(model.card.parameters) or ["none"]
    if not model.card.parameters:
        constant["kappa_basis"] = np.zeros((len(names), 1))
    dims["event_source"] = ["event_all"]
    coords["event_all"] = np.arange(sum(counts))

    root_attrs = {
        "model": dumps(model.describe()),
        "dispersion_card": dumps(_card_record(model.card)),
        "source_cards": dumps([_source_record(s) for s in model.sources]),
        "sampler": json.dumps(asdict(config)),
        "sampling_wall_time_s": float(wall),
        "log_likelihood_per": per,
    }
    for k, v in (attrs or {}).items():
        root_attrs[k] = _jsonable(v)
    card_attrs = {k: root_attrs[k] for k in ("dispersion_card", "source_cards")}
    return from_dict(
        {"posterior": posterior, "sample_stats": sample_stats, "log_likelihood": log_lik,
         "observed_data": observed, "constant_data": constant},
        dims=dims, coords=coords, attrs={"/": root_attrs, "constant_data": card_attrs},
        check_conventions=False)


def _card_record(card: DispersionCard) -> dict[str, Any]:
    return {"name": card.name, "title": card.title, "order": card.order,
            "parameters": dict(zip(card.parameters, card.defaults, strict=True)),
            "b_m": card.b_m_text(), "references": list(card.references), "path": card.path}


def _source_record(card: SourceCard) -> dict[str, Any]:
    return {"name": card.name, "title": card.title, "instrument": card.instrument,
            "redshift": card.redshift, "window": [card.t_min, card.t_max, card.e_min,
                                                  card.e_max],
            "template": card.template_kind, "spectrum": card.spectrum_kind,
            "backgrounds": [[n, f] for n, f, _ in card.backgrounds],
            "approximate": card.approximate, "path": card.path}


def write_posterior(dt: Any, path: str | Path) -> Path:
    """Write a DataTree to netCDF (h5netcdf engine)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dt.to_netcdf(path, engine="h5netcdf")
    return path


# ----------------------------------------------------------------------------------------------
# diagnostics and summaries


def sampled_variables(dt: Any) -> list[str]:
    """Posterior variables that diagnostics are computed for: the sampled sites and λ."""
    model = json.loads(dt.attrs["model"])
    names = list(model["sites"])
    if "lam" in dt["posterior"].data_vars and "lam" not in names:
        names.append("lam")
    return names


def _per_var(ds: Any, reduce: str) -> dict[str, float]:
    out = {}
    for name, da in ds.data_vars.items():
        vals = np.asarray(da.values, dtype=np.float64)
        v = float(np.nanmax(vals) if reduce == "max" else np.nanmin(vals))
        out[str(name)] = v
    return out


def diagnose(dt: Any, var_names: Sequence[str] | None = None) -> dict[str, Any]:
    """Convergence diagnostics through arviz-stats.

    ``diagnostics_ok`` is the negation of ``arviz_stats.diagnose``'s ``has_errors``: no
    divergences, no transition at the maximum tree depth, E-BFMI ≥ 0.3 in every chain, bulk
    ESS ≥ 100 per chain and ESS/draws ≥ 0.001 for every variable, rank-normalised and folded
    R̂ ≤ 1.01. Values of R̂ (max over elements), bulk and tail ESS (min) per variable and
    E-BFMI per chain come from ``arviz_stats.rhat``, ``ess`` and ``bfmi``.
    """
    import arviz_stats as azs

    names = list(var_names) if var_names is not None else sampled_variables(dt)
    with warnings.catch_warnings():
        # arviz-stats 1.3.3 reads DataTree.ds inside diagnose, deprecated in xarray 2026.12
        # (FutureWarning, no effect on the result)
        warnings.filterwarnings("ignore", message="DataTree.ds is deprecated",
                                category=FutureWarning)
        has_errors, detail = azs.diagnose(dt, var_names=names, show_diagnostics=False,
                                          return_diagnostics=True)
    rhat = _per_var(azs.rhat(dt, var_names=names).dataset, "max")
    ess_bulk = _per_var(azs.ess(dt, var_names=names, method="bulk").dataset, "min")
    ess_tail = _per_var(azs.ess(dt, var_names=names, method="tail").dataset, "min")
    bfmi = np.asarray(azs.bfmi(dt)["energy"].values, dtype=np.float64).reshape(-1)
    problems = []
    div = detail.get("divergent", {}).get("n_divergent", 0)
    if div:
        problems.append(f"{div} divergent transitions")
    depth = detail.get("treedepth", {}).get("n_max", 0)
    if depth:
        problems.append(f"{depth} transitions at the maximum tree depth")
    failed = detail.get("bfmi", {}).get("failed_chains", [])
    if failed:
        problems.append(f"E-BFMI < 0.3 in chains {failed}")
    num_chains = int(dt["posterior"].sizes["chain"])
    low = [n for n, v in ess_bulk.items() if v < 100 * num_chains]
    low += [n for n in detail.get("ess", {}).get("bad_params", []) if n not in low]
    if low:
        problems.append(f"ESS below {100 * num_chains} for {', '.join(low)}")
    bad = detail.get("rhat", {}).get("bad_params", [])
    if bad:
        problems.append(f"R-hat above 1.01 for {', '.join(bad)}")
    if has_errors and not problems:
        problems.append("arviz_stats.diagnose reported a problem")
    return {
        "diagnostics_ok": not has_errors,
        "r_hat": rhat, "ess_bulk": ess_bulk, "ess_tail": ess_tail,
        "divergences": int(div), "tree_depth_saturated": int(depth),
        "bfmi": [float(b) for b in bfmi],
        "problems": problems,
    }


def _opt(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def lambda_summary(dt: Any, *, order: int | None = None, H0: float | None = None,
                   var_name: str = "lam") -> dict[str, Any]:
    """Posterior summary of λ: mean, 68/95 % intervals, one-sided 95 % limits and Λ limits.

    Definitions in the module docstring (limits from the 5 % and 95 % quantiles of the full
    posterior of λ). Intervals are equal-tailed (``arviz_stats.eti``); Monte Carlo standard
    errors of the two limit quantiles from ``arviz_stats.mcse(method="quantile")``.
    Λ [GeV] and in units of E_P = 1.22089e19 GeV.
    """
    import arviz_stats as azs

    model = json.loads(dt.attrs["model"])
    order = int(order if order is not None else model["order"])
    H0 = float(H0 if H0 is not None else model["H0"])
    da = dt["posterior"][var_name]
    lam = np.asarray(da.values, dtype=np.float64).reshape(-1)
    eti68 = np.asarray(azs.eti(da, prob=0.68).values, dtype=np.float64)
    eti95 = np.asarray(azs.eti(da, prob=0.95).values, dtype=np.float64)
    up = float(np.quantile(lam, 0.95))
    lo = float(np.quantile(lam, 0.05))
    mcse_up = float(azs.mcse(da, method="quantile", prob=0.95).values)
    mcse_lo = float(azs.mcse(da, method="quantile", prob=0.05).values)
    notes = []
    sub = sup = None
    if up > 0:
        sub = float(scale_from_lambda(up, order, H0))
    else:
        notes.append("the 95 % quantile of λ is ≤ 0: no subluminal limit on Λ")
    if lo < 0:
        sup = float(scale_from_lambda(lo, order, H0))
    else:
        notes.append("the 5 % quantile of λ is ≥ 0: no superluminal limit on Λ")
    pos, neg = lam[lam > 0], lam[lam < 0]
    up_pos = float(np.quantile(pos, 0.95)) if pos.size >= 20 else None
    lo_neg = float(np.quantile(neg, 0.05)) if neg.size >= 20 else None
    out = {
        "lambda_mean": float(np.mean(lam)),
        "lambda_sd": float(np.std(lam, ddof=1)) if lam.size > 1 else None,
        "lambda_median": float(np.median(lam)),
        "lambda_ci68": [float(eti68[0]), float(eti68[1])],
        "lambda_ci95": [float(eti95[0]), float(eti95[1])],
        "lambda_upper95_subluminal": up,
        "lambda_lower95_superluminal": lo,
        "lambda_upper95_mcse": _opt(mcse_up),
        "lambda_lower95_mcse": _opt(mcse_lo),
        "Lambda_limit_subluminal_GeV": sub,
        "Lambda_limit_superluminal_GeV": sup,
        "Lambda_limit_subluminal_EP": None if sub is None else sub / PLANCK_ENERGY_GEV,
        "Lambda_limit_superluminal_EP": None if sup is None else sup / PLANCK_ENERGY_GEV,
        "lambda_fraction_positive": float(np.mean(lam > 0)),
        "lambda_upper95_given_positive": up_pos,
        "lambda_lower95_given_negative": lo_neg,
        "lambda_unit": f"s TeV^-{order}",
        "lambda_notes": notes,
    }
    return out


def summarize(dt: Any, *, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The fit summary (the ``summary.json`` of ``bayeslag fit``)."""
    import arviz_stats as azs

    model = json.loads(dt.attrs["model"])
    sampler = json.loads(dt.attrs["sampler"])
    const = dt["constant_data"]
    kappa = dict(zip(model["sources"], np.asarray(
        const["kappa_star_at_card_values"].values).tolist(), strict=True))
    out: dict[str, Any] = {
        "model": model["model"], "order": model["order"], "sources": model["sources"],
        "num_events": dict(zip(model["sources"], np.asarray(
            const["num_events"].values).astype(int).tolist(), strict=True)),
        "H0": model["H0"], "Om0": model["Om0"],
        "kappa_star": kappa,
        "lambda_prior": model["lambda_prior_text"],
        "sign_marginalised": model["sign_marginalised"],
        "priors": model["sites"],
    }
    lam_keys = ("lambda_mean", "lambda_ci68", "lambda_ci95", "lambda_upper95_subluminal",
                "lambda_lower95_superluminal", "Lambda_limit_subluminal_GeV",
                "Lambda_limit_superluminal_GeV")
    if "lam" in dt["posterior"].data_vars:
        out.update(lambda_summary(dt))
        card_params = set(json.loads(dt.attrs["dispersion_card"])["parameters"])
        if any(k < 0 for k in kappa.values()) and not card_params & set(model["sites"]):
            out["lambda_notes"].append(
                "κ_* < 0 for " + ", ".join(k for k, v in kappa.items() if v < 0)
                + ": λ > 0 advances high-energy photons there (the sign convention of λ is "
                "kept, as in bayeslag.frequentist)")
    else:
        out.update({k: None for k in lam_keys})
        out["lambda_notes"] = ["λ is fixed in this fit"]
    params = {}
    for name in sampled_variables(dt):
        da = dt["posterior"][name]
        e68 = np.asarray(azs.eti(da, prob=0.68).values, dtype=np.float64)
        e95 = np.asarray(azs.eti(da, prob=0.95).values, dtype=np.float64)
        params[name] = {"mean": np.asarray(da.mean(("chain", "draw")).values).tolist(),
                        "sd": np.asarray(da.std(("chain", "draw")).values).tolist(),
                        "ci68": e68.tolist(), "ci95": e95.tolist()}
    out["parameters"] = params
    out.update(diagnose(dt))
    out.update({"num_chains": sampler["num_chains"], "num_warmup": sampler["num_warmup"],
                "num_samples": sampler["num_samples"], "chain_method": sampler["chain_method"],
                "sampling_wall_time_s": float(dt.attrs["sampling_wall_time_s"]),
                "log_likelihood_per": dt.attrs["log_likelihood_per"]})
    if extra:
        out.update(extra)
    return out


# ----------------------------------------------------------------------------------------------
# exact 1-D posterior on a grid


@dataclass(frozen=True)
class GridPosterior:
    """A one-dimensional posterior of λ on a dense grid (exact up to the grid spacing).

    Attributes
    ----------
    lam : ndarray (G,)
        Sorted λ nodes [s TeV^-I].
    weight : ndarray (G,)
        Posterior probability mass of each node (sums to 1; trapezoid weights × density).
    log_evidence : float
        log ∫ L(λ) p(λ) dλ (the one-dimensional quadrature of TOOLING.md).
    """

    lam: np.ndarray
    weight: np.ndarray
    log_evidence: float

    def cdf(self, x: Any) -> np.ndarray:
        """P(λ ≤ x | D), linear between nodes."""
        c = np.cumsum(self.weight)
        mid = c - 0.5 * self.weight
        return np.interp(x, self.lam, mid, left=0.0, right=1.0)

    def quantile(self, q: Any) -> np.ndarray:
        """Inverse of :meth:`cdf`."""
        c = np.cumsum(self.weight)
        mid = c - 0.5 * self.weight
        return np.interp(q, mid, self.lam)

    def mean(self) -> float:
        return float(np.sum(self.weight * self.lam))

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """Exact draws from the linear-CDF grid posterior (inverse CDF)."""
        return self.quantile(rng.uniform(size=size))


def grid_posterior(model: LagModel, data: ModelData | Sequence[EventData], *,
                   num: int = 4001, coarse: int = 801, tail: float = 1e-13) -> GridPosterior:
    """Exact posterior of λ on a dense grid, for a model whose only free parameter is λ.

    Two passes: a coarse grid over the prior's support (±12 σ for a normal prior) locates
    the region where the posterior exceeds ``tail`` × its maximum; ``num`` nodes then cover it.
    For the ``loguniform_scale`` prior the grid is uniform in log10 Λ for each sign, where the
    prior is uniform; node masses include the Jacobian, so the result is a distribution in λ.
    """
    require_x64()
    if not isinstance(data, ModelData):
        data = model.data(list(data))
    if not model.is_lambda_only:
        raise ValueError("grid_posterior needs a model whose only free parameter is λ")
    prior = model.lambda_prior

    def ll_fn(lam):
        return model.lambda_log_likelihood(lam, data)

    if model.sign_marginalised:
        lo = math.log10(prior.params["Lambda_min_GeV"])
        hi = math.log10(prior.params["Lambda_max_GeV"])

        def branch_logp(u):
            lam_abs = np.asarray(model.lam_abs_from_log10_scale(jnp.asarray(u)))
            lp_pos = np.asarray(ll_fn(jnp.asarray(lam_abs)))
            lp_neg = np.asarray(ll_fn(jnp.asarray(-lam_abs)))
            return lam_abs, lp_pos, lp_neg

        u = np.linspace(lo, hi, coarse)
        _, a, b = branch_logp(u)
        m = np.maximum(a, b)
        keep = np.flatnonzero(m - m.max() > math.log(tail))
        u_lo = u[max(keep[0] - 1, 0)]
        u_hi = u[min(keep[-1] + 1, u.size - 1)]
        u = np.linspace(u_lo, u_hi, num)
        lam_abs, a, b = branch_logp(u)
        du = np.full(num, (u_hi - u_lo) / (num - 1))
        du[0] *= 0.5
        du[-1] *= 0.5
        log_w_prior = np.log(du) - math.log(hi - lo) - math.log(2.0)  # ½ per sign
        logs = np.concatenate([a + log_w_prior, b + log_w_prior])
        lam = np.concatenate([lam_abs, -lam_abs])
    else:
        if prior.kind == "normal":
            loc, scale = float(prior.params["loc"]), float(prior.params["scale"])
            lo, hi = loc - 12 * scale, loc + 12 * scale
        else:
            lo, hi = prior.support()
            if not (math.isfinite(lo) and math.isfinite(hi)):
                q = prior.scipy().ppf([1e-12, 1 - 1e-12])
                lo, hi = max(lo, float(q[0])), min(hi, float(q[1]))
        g = np.linspace(lo, hi, coarse)
        lp = np.asarray(ll_fn(jnp.asarray(g))) + prior.log_pdf_lambda(g, model.order,
                                                                      model.cosmo.H0)
        keep = np.flatnonzero(lp - lp.max() > math.log(tail))
        g_lo, g_hi = g[max(keep[0] - 1, 0)], g[min(keep[-1] + 1, g.size - 1)]
        lam = np.linspace(g_lo, g_hi, num)
        lp = np.asarray(ll_fn(jnp.asarray(lam))) + prior.log_pdf_lambda(lam, model.order,
                                                                        model.cosmo.H0)
        dl = np.full(num, (g_hi - g_lo) / (num - 1))
        dl[0] *= 0.5
        dl[-1] *= 0.5
        logs = lp + np.log(dl)
    order_idx = np.argsort(lam, kind="stable")
    lam, logs = lam[order_idx], logs[order_idx]
    top = float(np.max(logs))
    w = np.exp(logs - top)
    total = float(np.sum(w))
    return GridPosterior(lam=lam, weight=w / total, log_evidence=top + math.log(total))


# ----------------------------------------------------------------------------------------------
# the fit command


def _merge_priors(priors: PriorConfig, params: Mapping[str, float] | None) -> PriorConfig:
    """Card parameter values from ``--param`` become fixed priors (conflicts are errors)."""
    from bayeslag.priors import Prior, PriorError

    if not params:
        return priors
    merged = dict(priors.parameters)
    for name, value in params.items():
        if name in merged and not merged[name].is_fixed:
            raise PriorError("--param", name, f"parameter '{name}' has a prior "
                             f"({merged[name].describe()}) in {priors.path or 'the priors'}; "
                             "give either a prior or a fixed value")
        merged[name] = Prior("fixed", {"value": float(value)}, origin="--param", key=name)
    return PriorConfig(lam=priors.lam, parameters=merged, nuisance=priors.nuisance,
                       path=priors.path)


def run_fit(events_sources: Sequence[tuple[EventData, SourceCard]],
            model: DispersionCard | str | Path, *, prior_file: str | Path | None = None,
            lambda_prior: str | None = None, out_dir: str | Path, num_warmup: int = 1000,
            num_samples: int = 1000, num_chains: int = 4, seed: int = 0,
            accept_failed_diagnostics: bool = False, progress: bool = True,
            params: Mapping[str, float] | None = None,
            cosmo: Cosmology = DEFAULT_COSMOLOGY, chain_method: str | None = None,
            pointwise: str = "auto", dashboard: bool = True,
            command: Sequence[str] | None = None) -> dict[str, Any]:
    """Fit one card to one or several sources with NUTS and write the results.

    Writes into ``out_dir``: ``posterior.nc`` (the DataTree, :func:`sample`),
    ``summary.json`` (:func:`summarize`: at least ``model``, ``sources``, ``lambda_mean``,
    ``lambda_ci68``, ``lambda_ci95``, ``lambda_upper95_subluminal``,
    ``lambda_lower95_superluminal``, ``Lambda_limit_subluminal_GeV``,
    ``Lambda_limit_superluminal_GeV``, ``r_hat``, ``ess_bulk``, ``ess_tail``, ``divergences``,
    ``diagnostics_ok``), ``provenance.json`` and the dashboard (``dashboard.html`` and PNGs).

    Parameters
    ----------
    events_sources : sequence of (EventData, SourceCard)
    model : dispersion card, name or path
    prior_file : path of a prior TOML file (:mod:`bayeslag.priors`), optional
    lambda_prior : λ prior spec (``uniform:LOW:HIGH``, ``normal:MU:SIGMA``,
        ``loguniform-scale:LAMBDA_MIN_GEV:LAMBDA_MAX_GEV``); overrides the file's
    out_dir : output folder
    num_warmup, num_samples, num_chains, seed : sampler settings
    accept_failed_diagnostics : bool
        Recorded in the summary (the CLI then exits 0 although the diagnostics failed).
    progress : bool
        Progress bar on stderr.
    params : card parameter values held fixed (``--param NAME=VALUE``)

    Returns
    -------
    dict
        The summary.
    """

    require_x64()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    card = load(model)
    priors = load_priors(prior_file) if prior_file else PriorConfig()
    priors = priors.with_lambda(parse_lambda_prior(lambda_prior) if lambda_prior else None)
    priors = _merge_priors(priors, params)
    sources = [s for _, s in events_sources]
    lag_model = build_model(card, sources, priors, cosmo=cosmo)
    data = lag_model.data([d for d, _ in events_sources])
    config = {"model": card.name, "sources": [s.name for s in sources],
              "prior_file": None if prior_file is None else str(prior_file),
              "lambda_prior": lambda_prior, "params": dict(params or {}),
              "num_warmup": num_warmup, "num_samples": num_samples, "num_chains": num_chains,
              "seed": seed, "H0": cosmo.H0, "Om0": cosmo.Om0, "chain_method": chain_method,
              "pointwise": pointwise, "priors": lag_model.priors.to_dict(),
              "accept_failed_diagnostics": accept_failed_diagnostics}
    record = provenance(list(command) if command is not None else None, config)
    dt = sample(lag_model, data, rng_key=seed, num_warmup=num_warmup, num_samples=num_samples,
                num_chains=num_chains, chain_method=chain_method, progress=progress,
                pointwise=pointwise, attrs={"provenance": record})
    summary = summarize(dt, extra={"seed": seed,
                                   "accepted_failed_diagnostics": bool(accept_failed_diagnostics),
                                   "posterior_file": "posterior.nc"})
    write_posterior(dt, out / "posterior.nc")
    write_provenance(out / "provenance.json", record=record)
    if dashboard:
        from bayeslag.dashboard import write_dashboard

        files = write_dashboard(dt, summary, out)
        summary["dashboard"] = {k: Path(v).name for k, v in files.items()}
    write_json(out / "summary.json", summary)
    return summary


def add_fit_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``bayeslag fit`` (for ``bayeslag.cli`` to register)."""
    p = parser
    p.add_argument("--events", action="append", metavar="PATH",
                   help="event file (FITS DL3/FT1, CSV); repeat with --source for a combined fit")
    p.add_argument("--source", action="append", metavar="NAME|CARD.toml",
                   help="source card of the preceding --events")
    p.add_argument("--model", required=True, metavar="NAME|CARD.toml",
                   help="dispersion card (JP, SpaM, RekaP, CInd, DSR1, DSR2, DSR, mixed, ...)")
    p.add_argument("--prior", metavar="FILE", default=None,
                   help="prior TOML file: [lambda], [parameters], [nuisance.SOURCE]")
    p.add_argument("--lambda-prior", metavar="SPEC", default=None,
                   help="uniform:LOW:HIGH | normal:MU:SIGMA | "
                   "loguniform-scale:LAMBDA_MIN_GEV:LAMBDA_MAX_GEV | fixed:VALUE "
                   "(λ in s/TeV^I; overrides the file's [lambda])")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="hold a card parameter at a value, e.g. eta3=1")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--num-warmup", type=int, default=1000)
    p.add_argument("--num-samples", type=int, default=1000)
    p.add_argument("--num-chains", type=int, default=4)
    p.add_argument("--chain-method", choices=("parallel", "sequential", "vectorized"),
                   default=None, help="default: parallel when there is a device per chain")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--pointwise", choices=("auto", "event", "source"), default="auto",
                   help="log_likelihood group per event or per source (auto: by size)")
    p.add_argument("--accept-failed-diagnostics", action="store_true",
                   help=f"exit 0 even if the diagnostics fail (else exit "
                   f"{EXIT_DIAGNOSTICS_FAILED}; results are written in both cases)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-dashboard", action="store_true", help="skip the PNG/HTML dashboard")
    p.add_argument("--realization", type=int, default=None,
                   help="realisation to analyse in a multi-realisation simulator file")
    p.add_argument("--on-outside", choices=("raise", "drop"), default="raise",
                   help="events outside the source window: error (default) or drop")
    p.add_argument("--time-unit", default=None)
    p.add_argument("--energy-unit", default=None)
    p.add_argument("--H0", type=float, default=73.0, help="Hubble constant [km/s/Mpc] (73)")
    p.add_argument("--Om0", type=float, default=0.315, help="matter density (0.315); flat")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    return p


def _set_host_devices(num_chains: int) -> None:
    """One XLA host device per chain, when JAX's backend has not started yet (else no-op)."""
    try:
        from jax._src import xla_bridge

        started = xla_bridge.backends_are_initialized()
    except (ImportError, AttributeError):  # pragma: no cover - private API moved
        started = True
    if not started and num_chains > 1:
        import numpyro

        numpyro.set_host_device_count(num_chains)


def cmd_fit(args: argparse.Namespace) -> int:
    """``bayeslag fit``: NUTS posterior of one card for one or several sources.

    Exit status 0 on success, :data:`EXIT_DIAGNOSTICS_FAILED` when the diagnostics fail and
    ``--accept-failed-diagnostics`` is not given (the results are written in both cases).
    """
    _set_host_devices(int(args.num_chains))
    from bayeslag.cli import CLIError, _cosmology, _event_source_pairs, _params

    for name in ("num_warmup", "num_samples", "num_chains"):
        value = getattr(args, name)
        if value < (0 if name == "num_warmup" else 1):
            raise CLIError(f"--{name.replace('_', '-')} must be "
                           f"{'>= 0' if name == 'num_warmup' else '>= 1'}, got {value}")
    pairs = _event_source_pairs(args)
    summary = run_fit(pairs, args.model, prior_file=args.prior, lambda_prior=args.lambda_prior,
                      out_dir=args.out, num_warmup=args.num_warmup,
                      num_samples=args.num_samples, num_chains=args.num_chains, seed=args.seed,
                      accept_failed_diagnostics=args.accept_failed_diagnostics,
                      progress=not args.no_progress, params=_params(args.param) or None,
                      cosmo=_cosmology(args), chain_method=args.chain_method,
                      pointwise=args.pointwise, dashboard=not args.no_dashboard)
    if args.json:
        print(dumps(summary))
    else:
        _print_summary(summary, Path(args.out))
    if not summary["diagnostics_ok"]:
        print("bayeslag fit: diagnostics failed: " + "; ".join(summary["problems"])
              + ("" if args.accept_failed_diagnostics else
                 " (use --accept-failed-diagnostics to accept the run)"), file=sys.stderr)
        if not args.accept_failed_diagnostics:
            return EXIT_DIAGNOSTICS_FAILED
    return 0


def _print_summary(summary: Mapping[str, Any], out: Path) -> None:
    def fmt(x: Any) -> str:
        if x is None:
            return "none"
        if isinstance(x, list | tuple):
            return "[" + ", ".join(fmt(v) for v in x) + "]"
        return f"{x:.6g}" if isinstance(x, float) else str(x)

    unit = summary.get("lambda_unit", "s/TeV^I")
    print(f"model {summary['model']} (order {summary['order']}), sources: "
          f"{', '.join(summary['sources'])}; λ prior {summary['lambda_prior']}")
    if summary.get("lambda_mean") is not None:
        print(f"  lambda mean = {fmt(summary['lambda_mean'])} {unit}, 68 % "
              f"{fmt(summary['lambda_ci68'])}, 95 % {fmt(summary['lambda_ci95'])}")
        print(f"  lambda < {fmt(summary['lambda_upper95_subluminal'])} (95 %), "
              f"Lambda > {fmt(summary['Lambda_limit_subluminal_GeV'])} GeV subluminal")
        print(f"  lambda > {fmt(summary['lambda_lower95_superluminal'])} (95 %), "
              f"Lambda > {fmt(summary['Lambda_limit_superluminal_GeV'])} GeV superluminal")
    for name, p in summary.get("parameters", {}).items():
        if name != "lam":
            print(f"  {name}: mean {fmt(p['mean'])}, 95 % {fmt(p['ci95'])}")
    print(f"  R-hat max {fmt(max(summary['r_hat'].values()))}, ESS bulk min "
          f"{fmt(min(summary['ess_bulk'].values()))}, divergences {summary['divergences']}, "
          f"diagnostics {'ok' if summary['diagnostics_ok'] else 'FAILED'}")
    print(f"  wrote {out / 'posterior.nc'}, {out / 'summary.json'}"
          + (f", {out / 'dashboard.html'}" if "dashboard" in summary else ""))
