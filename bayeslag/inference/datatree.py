"""The ArviZ DataTrees of a NUTS run, and their netCDF file.

Two trees, one run:

:func:`build_datatree` (what :func:`bayeslag.inference.sample` returns) keys the posterior by
the model's NumPyro site names (``lam``, ``grb090510_lat.spectrum.index``, ``tau.SOURCE``: the
names of the prior files and of ``summary.json``), as the evidence estimators and the
workflows read it. Groups ``posterior``, ``sample_stats``, ``log_likelihood`` (``events``, all
sources concatenated, or per-source totals ``sources``), ``observed_data`` and
``constant_data``.

:func:`arviz_datatree` turns it into the ArviZ-native tree that ``bayeslag fit`` writes to
``posterior.nc`` (format :data:`DATATREE_FORMAT`, root attribute ``bayeslag_datatree``), for
users' own ArviZ code:

* every variable and dimension name is a Python identifier (:func:`variable_name`: the dots
  of the site names become underscores; the site name stays in the variable's ``site``
  attribute and in the root attribute ``variable_sites``), so ``dt.posterior.NAME`` works;
* one dimension per source's events, ``SOURCE_event``, shared by ``observed_data``
  (``SOURCE``: arrival times t_i [s]; ``SOURCE_energy``: energies E_i [TeV]) and
  ``log_likelihood`` (``SOURCE``: ln p(t_i, E_i | θ) per event, or the source's total);
  ``log_likelihood.SOURCE`` is named like its ``observed_data`` counterpart, as ArviZ expects;
* a ``units`` attribute (astropy-parsable: ``s``, ``TeV``, ``s TeV^-1``, ``1`` for
  dimensionless) and a ``long_name`` on every variable of ``posterior``, ``prior``,
  ``log_likelihood``, ``log_prior``, ``observed_data`` and ``constant_data``; log densities
  carry ``units = "1"`` and the units of their density in ``density_units``;
* a ``prior`` group: :data:`PRIOR_DRAWS` draws of the model without its likelihood
  (``numpyro.infer.Predictive``; the key is stream 1 of the fit's seed, stream 0 being NUTS),
  with the posterior's variable names and dimensions (one chain), for
  ``arviz_plots.plot_prior_posterior``;
* a ``log_prior`` group: ln of each sampled site's prior density at every posterior draw (the
  conditional prior for sites whose prior depends on others), for
  ``arviz_stats.psense_summary`` and ``arviz_plots.plot_psense_dist``.
"""

from __future__ import annotations

import json
import keyword
import re
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.jaxtools import as_key
from bayeslag._internal.jsonio import dumps
from bayeslag.cards import DispersionCard
from bayeslag.inference.config import POINTWISE_LIMIT, SamplerConfig
from bayeslag.numpyro_models import LagModel, ModelData, nuisance_fields
from bayeslag.sources import SourceCard

__all__ = ["DATATREE_FORMAT", "PRIOR_DRAWS", "arviz_datatree", "build_datatree", "log_prior_draws",
           "prior_draws", "variable_name", "variable_units", "write_posterior"]


def _jsonable(value: Any) -> Any:
    if isinstance(value, str | int | float | bool | np.integer | np.floating):
        return value
    return dumps(value)


def build_datatree(model: LagModel, data: ModelData, samples: dict, stats: dict,
                   config: SamplerConfig, pointwise: str, wall: float,
                   attrs: Mapping[str, Any] | None) -> Any:
    """The ArviZ DataTree of one NUTS run (see :mod:`bayeslag.inference` for its groups).

    ``samples`` and ``stats`` are ``{name: array (chains, draws, ...)}``; ``pointwise`` is
    ``"auto"``, ``"event"`` or ``"source"``; ``wall`` the sampling wall time [s]; ``attrs``
    extra root attributes (values that are not str/number are JSON-encoded).
    """
    from arviz_base import from_dict

    names = model.source_names
    dims, coords = model.dims()
    posterior = {k: np.asarray(v) for k, v in samples.items()}
    posterior.update(model.derived_draws(posterior))  # τ_S of the intrinsic-lag models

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
    tree = from_dict(
        {"posterior": posterior, "sample_stats": sample_stats, "log_likelihood": log_lik,
         "observed_data": observed, "constant_data": constant},
        dims=dims, coords=coords, attrs={"/": root_attrs, "constant_data": card_attrs},
        check_conventions=False)
    # units and descriptions (attributes only: names and values as before); a variable
    # without known units is left without (arviz_datatree refuses it, tests catch that)
    for name in posterior:
        try:
            tree["posterior"][name].attrs.update(variable_units(model, name))
        except KeyError:
            pass
    return tree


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


#: Format of :func:`arviz_datatree` (root attribute ``bayeslag_datatree``). The site-named tree
#: of :func:`build_datatree`, which ``posterior.nc`` held before, has no such attribute.
DATATREE_FORMAT = 2
#: Draws in the ``prior`` group: enough to draw a prior density beside the posterior (the
#: median and the 5 % quantile of 500 independent draws of a normal prior have Monte Carlo
#: errors of 0.06 and 0.09 prior standard deviations), cheap next to the fit.
PRIOR_DRAWS = 500
_PRIOR_STREAM = 1  # fold_in data of the fit's key for the prior draws (sample() uses 0 for NUTS)
_LIKELIHOOD_FACTOR = "log_likelihood"  # the model's likelihood factor; other factors are prior
_SAMPLE_DIMS = ("chain", "draw")
_DENSITY_UNITS = "s^-1 TeV^-1"  # of p(t, E): per unit time and energy (PHYSICS.md likelihood)


def variable_name(name: str) -> str:
    """The identifier for a site or dimension name in :func:`arviz_datatree`.

    Every character not allowed in a Python identifier (the dots of the site names) becomes
    ``_``; a name that starts with a digit gets a ``v_`` prefix, a keyword a ``_`` suffix:
    ``grb090510_lat.spectrum.index`` → ``grb090510_lat_spectrum_index``, ``tau.mkn501_magic2005``
    → ``tau_mkn501_magic2005``, ``lam`` → ``lam``.
    """
    out = re.sub(r"\W", "_", str(name), flags=re.ASCII)
    if not out or out[0].isdigit():
        out = "v_" + out
    return out + "_" if keyword.iskeyword(out) else out


def _bracket_units(note: str) -> str:
    found = re.search(r"\[([^\]]+)\]\s*$", note)
    return found.group(1) if found else "1"


def variable_units(model: LagModel, name: str) -> dict[str, str]:
    """Attributes of a posterior variable given by its site name: ``units``, ``long_name``.

    ``name`` is a sampled site, ``lam`` (also when derived), ``lam_abs``, ``sign_log_odds``,
    ``kappa_star`` or a derived ``tau.SOURCE``; per-source variables also get ``source``, the
    population sites of the hierarchical model ``class``.

    Units follow PHYSICS.md: λ, μ and τ_S in s TeV^-I (I the card's order), times in s,
    energies in TeV, ``1`` for dimensionless quantities (κ_*, card coefficients, indices,
    fractions, log10 Λ/GeV, standardised coordinates).
    """
    lam = f"s TeV^-{model.order}"
    sites = {s.name: s for s in model.sites}
    site = sites.get(name)
    if site is None:
        if name == "lam":
            return {"units": lam, "long_name": "lag parameter lambda = 1/(H0 Lambda^I), sign "
                    "drawn after sampling from its conditional posterior"}
        if name == "lam_abs":
            return {"units": lam, "long_name": "|lambda| = 1/(H0 Lambda^I)"}
        if name == "sign_log_odds":
            return {"units": "1", "long_name": "ln L(+|lambda|) - ln L(-|lambda|)"}
        if name == "kappa_star":
            return {"units": "1", "long_name": "dimensionless light distance kappa_*(z) = "
                    "H0 kappa(z) of each source"}
        if name.startswith("tau.") and name[4:] in model.source_names:
            return {"units": lam, "long_name": f"intrinsic lag coefficient tau_S of {name[4:]} "
                    "(source frame)", "source": name[4:]}
        raise KeyError(f"no units known for posterior variable {name!r}")
    src = model.sources[site.source].name if site.source >= 0 else None
    extra = {"source": src} if src else {}
    role = site.role
    if role == "lambda":
        out = {"units": lam, "long_name": "lag parameter lambda = 1/(H0 Lambda^I)"}
    elif role == "log10_Lambda":
        out = {"units": "1", "long_name": "log10 of the scale Lambda in GeV"}
    elif role == "parameter":
        out = {"units": "1", "long_name": f"coefficient {name} of card {model.card.name}"}
    elif role == "nuisance":
        note = nuisance_fields(model.sources[site.source])[site.field].note
        out = {"units": _bracket_units(note), "long_name": f"{src}: {site.field}, {note}"}
    elif role == "tau":
        out = {"units": lam, "long_name": f"intrinsic lag coefficient tau_S of {src} "
               "(source frame)"}
    elif role == "tau_raw":
        out = {"units": "1", "long_name": f"standardised intrinsic lag of {src}, tau_S = "
               "tau_mean + tau_scale * tau_raw"}
    elif role == "lag_mu":
        out = {"units": lam, "long_name": f"total lag coefficient mu_S = lambda kappa_S + "
               f"mu_int,S of {src}"}
    elif role in ("tau_mean", "tau_scale"):
        what = "mean" if role == "tau_mean" else "scale"
        out = {"units": lam, "long_name": f"population {what} of tau_S in class {site.field} "
               "(source frame)", "class": site.field}
    elif role == "template_hyper":
        unit = "s" if site.field == "length_scale" else "1"
        out = {"units": unit, "long_name": f"{src}: flexible profile {site.field}"}
    elif role == "template_raw":
        out = {"units": "1", "long_name": f"{src}: standardised log heights of the flexible "
               "profile"}
    else:  # pragma: no cover - every role of LagModel is listed above
        raise AssertionError(role)
    return {**out, **extra}


_PRIOR_FNS: dict[tuple[int, int], tuple[LagModel, Any]] = {}
_LOG_PRIOR_FNS: dict[int, tuple[LagModel, Any]] = {}


def _prior_terms(model: LagModel, values: Mapping[str, Any], data: ModelData
                 ) -> tuple[dict[str, Any], Any]:
    """The log prior density of each sampled site at ``values``, and the model's constraints.

    The conditional density where a site's prior depends on others; the constraints are the
    sum of the model's factors other than the likelihood (``fraction_constraint``; 0 without
    any). One draw, traced.
    """
    import jax.numpy as jnp
    from numpyro import handlers

    tr = handlers.trace(handlers.substitute(model, data=dict(values))).get_trace(data)
    terms: dict[str, Any] = {}
    constraint = jnp.asarray(0.0)
    for name, site in tr.items():
        if site["type"] != "sample":
            continue
        if site["is_observed"]:
            if name != _LIKELIHOOD_FACTOR:
                constraint = constraint + jnp.sum(site["fn"].log_prob(site["value"]))
            continue
        terms[name] = site["fn"].log_prob(site["value"])
    return terms, constraint


def prior_draws(model: LagModel, data: ModelData, *, rng_key: Any,
                num_draws: int = PRIOR_DRAWS) -> dict[str, np.ndarray]:
    """Draws of the model's prior (``numpyro.infer.Predictive``, no posterior samples).

    The likelihood factor plays no part in them.

    Returns ``{name: array (M, ...)}`` by site name: the sampled sites, ``kappa_star`` (card
    parameters sampled), ``lam_abs`` and the signed ``lam`` (sign-marginalised prior: the sign
    is + or − with prior probability ½, as in the model) and the derived ``tau.SOURCE``. Draws
    that a constraint factor of the model excludes (``fraction_constraint``: a non-positive
    signal fraction) are dropped, so M ≤ ``num_draws``. One jitted function per model and
    ``num_draws``: the likelihood's values are not returned, so XLA drops their computation.
    """
    import jax
    from numpyro.infer import Predictive

    num = int(num_draws)
    if num < 1:
        raise ValueError(f"num_draws must be a positive integer, got {num_draws!r}")
    sites = [s.name for s in model.sites]
    returned = sites + (["kappa_star"] if model.parameter_sites else []) + (
        ["lam_abs"] if model.sign_marginalised else [])
    entry = _PRIOR_FNS.get((id(model), num))
    if entry is None or entry[0] is not model:
        predictive = Predictive(model, num_samples=num, return_sites=returned, parallel=True)

        def draw(key, d):
            out = predictive(key, d)
            constraint = jax.vmap(lambda v: _prior_terms(model, v, d)[1])(
                {k: out[k] for k in sites})
            return out, constraint

        entry = (model, jax.jit(draw))
        _PRIOR_FNS[(id(model), num)] = entry
    key = jax.random.fold_in(as_key(rng_key), _PRIOR_STREAM)
    k_draw, k_sign = jax.random.split(key)
    out, constraint = entry[1](k_draw, data)
    keep = np.isfinite(np.asarray(constraint))
    draws = {k: np.asarray(v)[keep] for k, v in out.items()}
    if model.sign_marginalised:
        sign = np.where(np.asarray(jax.random.bernoulli(k_sign, 0.5, (num,)))[keep], 1.0, -1.0)
        draws["lam"] = sign * draws["lam_abs"]
    draws.update(model.derived_draws(draws))
    return {k: np.asarray(v, dtype=np.float64) for k, v in draws.items()}


def log_prior_draws(model: LagModel, data: ModelData,
                    samples: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The log prior density of each sampled site at every draw of ``samples``.

    ``samples`` is {site: array (M, ...)}; the density is the conditional one where a site's
    prior depends on others (``lag_mu.SOURCE`` given λ), summed over the elements of vector
    sites. Returns {site: array (M,)}.
    """
    import jax
    import jax.numpy as jnp

    entry = _LOG_PRIOR_FNS.get(id(model))
    if entry is None or entry[0] is not model:
        def terms(values, d):
            return jax.lax.map(lambda v: _prior_terms(model, v, d)[0], values, batch_size=256)

        entry = (model, jax.jit(terms))
        _LOG_PRIOR_FNS[id(model)] = entry
    values = {s.name: jnp.asarray(samples[s.name], dtype=jnp.float64) for s in model.sites}
    return {k: np.asarray(v, dtype=np.float64) for k, v in entry[1](values, data).items()}


def _check_unique(names: Mapping[str, str], where: str) -> None:
    seen: dict[str, str] = {}
    for old, new in names.items():
        if new in seen and seen[new] != old:
            raise ValueError(f"{where}: {seen[new]!r} and {old!r} both become {new!r}; rename "
                             "one of them (a source card or a class)")
        seen[new] = old


def _with_attrs(ds: Any, attrs: Mapping[str, Mapping[str, str]]) -> Any:
    ds = ds.copy()  # new variables (data shared): the input tree keeps its attributes
    for name, extra in attrs.items():
        ds[name].attrs.update(dict(extra))
    return ds


def arviz_datatree(tree: Any, model: LagModel, data: ModelData, *, rng_key: Any = 0,
                   num_prior_draws: int | None = PRIOR_DRAWS) -> Any:
    """The ArviZ-native DataTree of a run (what ``posterior.nc`` holds; module docstring).

    Parameters
    ----------
    tree : xarray.DataTree
        From :func:`bayeslag.inference.sample` with this ``model`` and ``data``.
    model, data
        The model and the data that were sampled (for the prior draws, the log prior and the
        units).
    rng_key : int or key
        The fit's seed; the prior draws use its stream 1 (``jax.random.fold_in(key, 1)``), so a
        fit and its prior group are reproducible from the one seed.
    num_prior_draws : int or None
        Draws of the ``prior`` group (:func:`prior_draws`); None: no ``prior`` group.
    """
    import xarray as xr

    post = tree["posterior"].to_dataset()
    var_map = {str(n): variable_name(n) for n in post.data_vars}
    dim_map = {str(d): variable_name(d) for d in post.dims if d not in _SAMPLE_DIMS}
    _check_unique({**var_map, **dim_map}, "posterior names")
    var_attrs = {var_map[n]: {**variable_units(model, n), "site": n} for n in post.data_vars}
    post = _with_attrs(post.rename({k: v for k, v in {**var_map, **dim_map}.items() if k != v}),
                       var_attrs)

    names = model.source_names
    src_var = {n: variable_name(n) for n in names}
    _check_unique(src_var, "source names")
    const_old = tree["constant_data"].to_dataset()
    counts = [int(c) for c in np.asarray(const_old["num_events"].values)]

    # log_likelihood: one variable per source, named as its observed_data counterpart
    ll_old = tree["log_likelihood"].to_dataset()
    per = "event" if "events" in ll_old.data_vars else "source"
    ll_vars = {}
    start = 0
    for i, (name, count) in enumerate(zip(names, counts, strict=True)):
        v = src_var[name]
        if per == "event":
            da = ll_old["events"].isel(event=slice(start, start + count))
            da = da.drop_vars("event", errors="ignore").rename(event=f"{v}_event")
            da = da.assign_coords({f"{v}_event": np.arange(count)})
            long = (f"ln p(t_i, E_i | theta) of each event of {name} (paper eq. "
                    "realistic_pdf)")
        else:
            da = ll_old["sources"].isel(source=i).drop_vars("source", errors="ignore")
            long = (f"ln L_S(theta) = sum over the {count} events of {name} of "
                    "ln p(t_i, E_i | theta)")
        start += count
        da.attrs = {"units": "1", "density_units": _DENSITY_UNITS + (
            "" if per == "event" else " per event"), "long_name": long, "source": name}
        ll_vars[v] = da
    log_lik = xr.Dataset(ll_vars, attrs=dict(ll_old.attrs))

    # observed_data: arrival times under the source's name, energies beside them
    obs_old = tree["observed_data"].to_dataset()
    obs_vars = {}
    for name, count in zip(names, counts, strict=True):
        v = src_var[name]
        dim = f"{v}_event"
        coord = {dim: np.arange(count)}
        obs_vars[v] = xr.DataArray(np.asarray(obs_old[f"{name}.time"].values), dims=[dim],
                                   coords=coord, attrs={
                                       "units": "s", "long_name": f"arrival time t_i of each "
                                       f"event of {name}", "source": name})
        obs_vars[f"{v}_energy"] = xr.DataArray(
            np.asarray(obs_old[f"{name}.energy"].values), dims=[dim], coords=coord,
            attrs={"units": "TeV", "long_name": f"energy E_i of each event of {name}",
                   "source": name})
    _check_unique({k: k for k in obs_vars}, "observed names")
    observed = xr.Dataset(obs_vars, attrs=dict(obs_old.attrs))

    const = const_old.drop_vars(["event_source", "event_all"], errors="ignore")
    const_units = {
        "kappa_offset": ("1", "kappa_* of each source at card parameters 0 (kappa_* = offset "
                         "+ basis . theta)"),
        "kappa_basis": ("1", "d kappa_* / d theta of each source and card parameter"),
        "kappa_star_at_card_values": ("1", "kappa_* of each source at the card's (or fixed) "
                                      "parameter values"),
        "redshift": ("1", "redshift z of each source"),
        "num_events": ("1", "number of events of each source in its window"),
        "t_min": ("s", "start of each source's time window"),
        "t_max": ("s", "end of each source's time window"),
        "e_min": ("TeV", "lower end of each source's energy window"),
        "e_max": ("TeV", "upper end of each source's energy window"),
        "e_ref": ("TeV", "reference energy E_ref of each source's lag"),
    }
    const = _with_attrs(const, {k: {"units": u, "long_name": d}
                                for k, (u, d) in const_units.items() if k in const.data_vars})

    groups = {"posterior": post}
    if num_prior_draws:
        groups["prior"] = _prior_dataset(model, data, post, var_map, rng_key,
                                         int(num_prior_draws))
    groups["sample_stats"] = tree["sample_stats"].to_dataset()
    groups["log_likelihood"] = log_lik
    groups["log_prior"] = _log_prior_dataset(model, data, tree["posterior"].to_dataset(),
                                             post, var_map)
    groups["observed_data"] = observed
    groups["constant_data"] = const
    for name, ds in groups.items():
        missing = [v for v in ds.data_vars if name != "sample_stats" and "units" not in
                   ds[v].attrs]
        if missing:  # pragma: no cover - every variable above gets its units
            raise AssertionError(f"{name}: no units for {missing}")
    root = dict(tree.attrs)
    root["bayeslag_datatree"] = DATATREE_FORMAT
    root["variable_sites"] = json.dumps({v: k for k, v in var_map.items()})
    return xr.DataTree.from_dict({"/": xr.Dataset(attrs=root), **groups})


def _prior_dataset(model: LagModel, data: ModelData, post: Any, var_map: Mapping[str, str],
                   rng_key: Any, num: int) -> Any:
    import xarray as xr

    draws = prior_draws(model, data, rng_key=rng_key, num_draws=num)
    out = {}
    for site, values in draws.items():
        v = var_map.get(site)
        if v is None:  # e.g. sign_log_odds is not drawn (it depends on the data)
            continue
        dims = list(_SAMPLE_DIMS) + list(post[v].dims[2:])
        coords = {d: post[d].values for d in dims[2:] if d in post.coords}
        out[v] = xr.DataArray(np.asarray(values)[None], dims=dims, coords=coords,
                              attrs=dict(post[v].attrs))
    m = next(iter(out.values())).shape[1]
    return xr.Dataset(out, coords={"chain": [0], "draw": np.arange(m)}, attrs={
        "inference_library": "numpyro", "description":
        "numpyro.infer.Predictive of the model without its likelihood; key "
        f"jax.random.fold_in(seed, {_PRIOR_STREAM}); draws excluded by a constraint factor "
        f"dropped ({m} of {num} kept)"})


def _log_prior_dataset(model: LagModel, data: ModelData, post_sites: Any, post: Any,
                       var_map: Mapping[str, str]) -> Any:
    import xarray as xr

    nc, nd = post.sizes["chain"], post.sizes["draw"]
    flat = {s.name: np.asarray(post_sites[s.name].values).reshape(
        (nc * nd, *post_sites[s.name].shape[2:])) for s in model.sites}
    terms = log_prior_draws(model, data, flat)
    out = {}
    for site, values in terms.items():
        v = var_map[site]
        units = post[v].attrs["units"]
        out[v] = xr.DataArray(values.reshape(nc, nd), dims=list(_SAMPLE_DIMS), attrs={
            "units": "1", "density_units": "1" if units == "1" else f"({units})^-1",
            "long_name": f"ln prior density of {site} at each posterior draw", "site": site})
    return xr.Dataset(out, coords={"chain": post["chain"].values, "draw": post["draw"].values})


def write_posterior(tree: Any, path: str | Path) -> Path:
    """Write a DataTree to netCDF (h5netcdf engine), atomically (complete or not at all).

    The file is built in memory and then written through
    :func:`bayeslag._internal.jsonio.atomic_open`, so HDF5 never writes to the disk itself: a
    full disk or a read-only folder is a plain ``OSError`` at the write, and ``path`` keeps its
    old content (or stays absent).
    """
    import io

    from bayeslag._internal.jsonio import atomic_open

    path = Path(path)
    buf = io.BytesIO()
    tree.to_netcdf(buf, engine="h5netcdf")
    with atomic_open(path, "wb") as fh:
        fh.write(buf.getbuffer())
    return path


