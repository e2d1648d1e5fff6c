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
``tests/inference/test_numpyro_models.py`` checks both). ``numpyro.infer.MCMC`` is not used as the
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

Modules
-------
``nuts`` (the sampler), ``datatree`` (the DataTree and its netCDF file), ``diagnostics``
(diagnostics and summaries), ``grid`` (the exact grid posterior). ``bayeslag fit`` is the
workflow :func:`bayeslag.workflows.run_fit` and the command :mod:`bayeslag.cli.fit`.
"""
from bayeslag.inference.config import POINTWISE_LIMIT, SamplerConfig
from bayeslag.inference.datatree import arviz_datatree, build_datatree, write_posterior
from bayeslag.inference.diagnostics import (
    diagnose,
    fit_summary,
    lambda_summary,
    sampled_variables,
    summarize,  # noqa: F401  (the old name of fit_summary)
)
from bayeslag.inference.grid import GridPosterior, grid_posterior, grid_posterior_values
from bayeslag.inference.nuts import (
    default_chain_method,
    default_target_accept,
    sample,
    sample_batch,
)

__all__ = [
    "POINTWISE_LIMIT",
    "GridPosterior",
    "SamplerConfig",
    "arviz_datatree",
    "build_datatree",
    "default_chain_method",
    "default_target_accept",
    "diagnose",
    "fit_summary",
    "grid_posterior",
    "grid_posterior_values",
    "lambda_summary",
    "sample",
    "sample_batch",
    "sampled_variables",
    "write_posterior",
]
