"""The ArviZ DataTree of a NUTS run, and its netCDF file.

Groups ``posterior``, ``sample_stats``, ``log_likelihood`` (per event or per source),
``observed_data`` and ``constant_data`` (κ_* per source, redshifts, windows, counts); the model
description, the cards, the sampler settings and the provenance are root attributes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.jsonio import dumps
from bayeslag.cards import DispersionCard
from bayeslag.inference.config import POINTWISE_LIMIT, SamplerConfig
from bayeslag.numpyro_models import LagModel, ModelData
from bayeslag.sources import SourceCard

__all__ = ["build_datatree", "write_posterior"]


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


