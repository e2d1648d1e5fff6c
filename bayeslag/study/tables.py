"""The tables of a finished study (no JAX compilation: cheap).

:func:`aggregate` turns the analysis chunks into :class:`StudyTables` (Λ limits, ln B against
the reference card and the likelihood-ratio significance, per row and per realization), and
:func:`write_tables` writes them as CSV, JSON and npz.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayeslag._internal.jsonio import atomic_open, atomic_savez, atomic_write_text, to_plain
from bayeslag.physics import PLANCK_ENERGY_GEV, scale_from_lambda
from bayeslag.study.config import StudyConfig, StudyIncomplete
from bayeslag.study.specs import analysis_key, kappas
from bayeslag.study.store import chunk_layout, chunk_path, load_chunk, stored_config

__all__ = ["StudyTables", "aggregate", "table_differences", "write_tables"]


@dataclass(frozen=True)
class StudyTables:
    """What a study produced, ready for figures and reports.

    Attributes
    ----------
    config : dict
        The configuration (with its hash).
    rows : list of dict
        One row per (injection, statistics, data = source or combination, model): medians and
        16/84 % percentiles over realisations of the frequentist and Bayesian λ limits and Λ
        limits [GeV, E_P], λ_min, the posterior median, ln B(reference vs model) and the
        likelihood-ratio significance. Keys are documented in :func:`aggregate`.
    per_realization : dict
        ``"<injection>/<statistics>/<data>/<model>/<quantity>"`` → array (R,).
    kappa : dict
        κ_*(z) per model and source.
    """

    config: dict[str, Any]
    rows: list[dict[str, Any]]
    per_realization: dict[str, np.ndarray] = field(repr=False)
    kappa: dict[str, dict[str, float]]

    def select(self, **where: Any) -> list[dict[str, Any]]:
        """Rows whose fields equal the given values, e.g. ``select(model="JP", data="all")``."""
        return [r for r in self.rows if all(r.get(k) == v for k, v in where.items())]


def _band(x: np.ndarray) -> tuple[float, float, float, float]:
    """16 %, 50 %, 84 % percentiles of the finite values and the non-finite fraction."""
    x = np.asarray(x, dtype=np.float64)
    finite = x[np.isfinite(x)]
    if not finite.size:
        return math.nan, math.nan, math.nan, 1.0
    q = np.percentile(finite, [16, 50, 84])
    return float(q[0]), float(q[1]), float(q[2]), float(1 - finite.size / x.size)


def _scale(lam: np.ndarray, positive: bool, order: int, H0: float) -> np.ndarray:
    """Λ [GeV] = (H0 |λ|)^(-1/I) where λ has the given sign; NaN elsewhere (no limit)."""
    lam = np.asarray(lam, dtype=np.float64)
    ok = np.isfinite(lam) & ((lam > 0) if positive else (lam < 0))
    safe = np.where(ok, np.abs(lam), 1.0)
    return np.where(ok, np.asarray(scale_from_lambda(jnp.asarray(safe), order, H0)), np.nan)


def _load_all(out: Path, config: StudyConfig, stat: str, inj: str
              ) -> list[dict[str, np.ndarray]]:
    """The analysis chunks of one dataset, in block order, each checked (StudyCorrupt)."""
    blocks = range(config.num_blocks)
    paths = [chunk_path(out, "analysis", analysis_key(stat, inj, b)) for b in blocks]
    missing = [p for p in paths if not p.exists()]
    if missing:
        raise StudyIncomplete(f"{len(missing)} of {len(paths)} analysis chunks missing in "
                              f"{out} (first: {missing[0].name}); run run_study with the same "
                              "configuration to finish it")
    return [load_chunk(p, config.hash, chunk_layout(config, "analysis", {"block": b}))
            for p, b in zip(paths, blocks, strict=True)]


def aggregate(out_dir: str | Path) -> StudyTables:
    """Tables of a finished study directory (no JAX: cheap).

    Row keys: ``injection``, ``statistics``, ``data`` (source or combination name), ``kind``
    ("source" or "combination"), ``model``, ``num_realizations``, ``lambda_injected``; for each
    quantity Q below ``Q_q16``, ``Q_median``, ``Q_q84`` and ``Q_unbounded_fraction`` (NaN or no
    limit of that sign):

    * frequentist: ``lambda_min``, ``lambda_lim_low``, ``lambda_lim_high`` [s TeV^-I],
      ``Lambda_subluminal_GeV`` / ``_EP`` (from λ_lim,high > 0), ``Lambda_superluminal_GeV`` /
      ``_EP`` (from λ_lim,low < 0);
    * Bayesian: ``post_lower95``, ``post_upper95``, ``post_median`` [s TeV^-I],
      ``Lambda_bayes_subluminal_GeV`` / ``_EP`` (95 % quantile > 0),
      ``Lambda_bayes_superluminal_GeV`` / ``_EP`` (5 % quantile < 0), ``log_evidence``;
    * against ``reference_model`` (JP): ``ln_B`` = ln Z_ref − ln Z_model (positive favours the
      reference), ``lr_delta`` = L_model(λ_min) − L_ref(λ_min) in −2 ln L and
      ``lr_significance`` = sign(Δ) √|Δ| [σ]; with ``lr_significance_ge3_fraction``,
      ``lr_significance_ge5_fraction`` and ``ln_B_gt0_fraction``.
    """
    out = Path(out_dir)
    cfg_path = out / "config.json"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{cfg_path} not found: not a study directory")
    config = stored_config(cfg_path)
    order, H0 = config.order, config.H0
    models = list(config.models)
    ref = models.index(config.reference_model)
    kappa = kappas(config)
    rows: list[dict[str, Any]] = []
    per: dict[str, np.ndarray] = {}
    for stat, inj in config.datasets:
        chunks = _load_all(out, config, stat, inj)
        for name, members in config.groups:
            res = {q: np.concatenate([c[f"{name}/{q}"] for c in chunks])
                   for q in ("lambda_min", "lambda_lim_low", "lambda_lim_high", "neg2logL_min",
                             "post_lower95", "post_median", "post_upper95", "post_mean",
                             "log_evidence", "at_edge", "quad_edge_density")}
            for j, m in enumerate(models):
                q = {k: v[:, j] for k, v in res.items()}
                q["Lambda_subluminal_GeV"] = _scale(q["lambda_lim_high"], True, order, H0)
                q["Lambda_superluminal_GeV"] = _scale(q["lambda_lim_low"], False, order, H0)
                q["Lambda_bayes_subluminal_GeV"] = _scale(q["post_upper95"], True, order, H0)
                q["Lambda_bayes_superluminal_GeV"] = _scale(q["post_lower95"], False, order,
                                                            H0)
                for k in ("Lambda_subluminal", "Lambda_superluminal",
                          "Lambda_bayes_subluminal", "Lambda_bayes_superluminal"):
                    q[f"{k}_EP"] = q[f"{k}_GeV"] / PLANCK_ENERGY_GEV
                q["ln_B"] = res["log_evidence"][:, ref] - q["log_evidence"]
                q["lr_delta"] = q["neg2logL_min"] - res["neg2logL_min"][:, ref]
                q["lr_significance"] = np.sign(q["lr_delta"]) * np.sqrt(np.abs(q["lr_delta"]))
                row: dict[str, Any] = {
                    "injection": inj, "statistics": stat, "data": name,
                    "kind": "source" if len(members) == 1 else "combination",
                    "sources": "+".join(members), "model": m,
                    "num_realizations": int(q["lambda_min"].size),
                    "lambda_injected": config.lambda_injected if inj == "injected" else 0.0,
                    "injected_model": config.injected_model if inj == "injected" else "",
                    "boost": 1.0 if stat == "standard" else config.boost,
                }
                for k in ("lambda_min", "lambda_lim_low", "lambda_lim_high",
                          "Lambda_subluminal_GeV", "Lambda_superluminal_GeV",
                          "Lambda_subluminal_EP", "Lambda_superluminal_EP",
                          "post_lower95", "post_median", "post_upper95", "post_mean",
                          "Lambda_bayes_subluminal_GeV", "Lambda_bayes_superluminal_GeV",
                          "Lambda_bayes_subluminal_EP", "Lambda_bayes_superluminal_EP",
                          "log_evidence", "ln_B", "lr_delta", "lr_significance"):
                    lo, med, hi, unb = _band(q[k])
                    row[f"{k}_q16"], row[f"{k}_median"], row[f"{k}_q84"] = lo, med, hi
                    row[f"{k}_unbounded_fraction"] = unb
                sig, lnb = q["lr_significance"], q["ln_B"]
                row["lr_significance_ge3_fraction"] = float(np.mean(sig >= 3))
                row["lr_significance_ge5_fraction"] = float(np.mean(sig >= 5))
                row["ln_B_gt0_fraction"] = float(np.mean(lnb > 0))
                row["minimum_at_edge_fraction"] = float(np.mean(q["at_edge"] > 0))
                row["quadrature_edge_density_max"] = float(np.max(q["quad_edge_density"]))
                rows.append(row)
                for k, v in q.items():
                    per[f"{inj}/{stat}/{name}/{m}/{k}"] = np.asarray(v)
    return StudyTables(config={"hash": config.hash, **config.to_dict()}, rows=rows,
                       per_realization=per, kappa=kappa)


def write_tables(tables: StudyTables, out_dir: str | Path, stem: str = "study") -> list[Path]:
    """Write the study tables as CSV, JSON and npz; returns the paths.

    The files are ``<stem>_summary.csv``, ``<stem>_summary.json`` (rows, configuration, κ; NaN
    as null) and ``<stem>_per_realization.npz``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{stem}_summary.csv"
    keys: list[str] = []
    for r in tables.rows:
        keys.extend(k for k in r if k not in keys)
    with atomic_open(csv_path, "w") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in tables.rows:
            w.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else
                            repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    json_path = out / f"{stem}_summary.json"
    doc = {"config": tables.config, "kappa_star": tables.kappa,
           "rows": [{k: to_plain(v, nonfinite_as_none=True) for k, v in r.items()}
                    for r in tables.rows]}
    atomic_write_text(json_path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    npz_path = out / f"{stem}_per_realization.npz"
    atomic_savez(npz_path, tables.per_realization)
    return [csv_path, json_path, npz_path]


def _spread_atol(row: Mapping[str, Any], key: str, spread_tol: float) -> float:
    """spread_tol × the 16–84 % half-spread of ``key``'s quantity in a table row (else 0)."""
    if not spread_tol or not isinstance(key, str):
        return 0.0
    for suffix in ("_median", "_q16", "_q84", "_mean"):
        if key.endswith(suffix):
            base = key[: -len(suffix)]
            q16, q84 = row.get(base + "_q16"), row.get(base + "_q84")
            if isinstance(q16, (int, float)) and isinstance(q84, (int, float)) and \
                    math.isfinite(q16) and math.isfinite(q84):
                return spread_tol * abs(q84 - q16) / 2
    return 0.0


def table_differences(new: Any, old: Any, *, rtol: float = 1e-4, atol: float = 1e-6,
                      spread_tol: float = 0.0, path: str = "") -> list[str]:
    """Where two study tables (``study_summary.json`` contents) differ beyond a tolerance.

    Walks both structures in parallel (dicts by key, lists by position): strings, booleans,
    integers and None must be equal; two floats agree when |a − b| ≤ rtol · max(|a|, |b|) +
    atol, and both NaN or equal infinities agree. A key or row present in one only is a
    difference. For the comparison of a new run of ``bayeslag reproduce`` with the committed
    ``results/paper`` (``benchmarks/check_paper_tables.py``): the default rtol = 1e-4 is the
    study's stated interpolation accuracy on the limits (module :mod:`bayeslag.frequentist`,
    ``study_limits``), atol covers quantities whose median is ~0 (ln B of one source, the
    likelihood-ratio Δ at the injected card). ``spread_tol`` > 0 also accepts a summary of a
    per-realisation quantity (``X_median``, ``X_q16``, ``X_q84``, ``X_mean``) within
    spread_tol × half its 16–84 % spread over realisations (``X_q84`` − ``X_q16`` of the old
    row, halved, ≈ σ of X): the scale of the study's own Monte Carlo error (a median of 1000
    realisations is uncertain by ≈ 0.04 σ).

    Returns
    -------
    list of str
        One line per difference, ``PATH: new != old``; empty when they agree.
    """
    out: list[str] = []
    if isinstance(new, dict) and isinstance(old, dict):
        for key in sorted(set(new) | set(old), key=str):
            where = f"{path}.{key}" if path else str(key)
            if key not in new or key not in old:
                out.append(f"{where}: only in {'new' if key in new else 'old'}")
            else:
                out += table_differences(
                    new[key], old[key], rtol=rtol,
                    atol=atol + _spread_atol(old, key, spread_tol), spread_tol=spread_tol,
                    path=where)
        return out
    if isinstance(new, list) and isinstance(old, list):
        if len(new) != len(old):
            return [f"{path}: {len(new)} entries != {len(old)}"]
        for i, (a, b) in enumerate(zip(new, old, strict=True)):
            out += table_differences(a, b, rtol=rtol, atol=atol, spread_tol=spread_tol,
                                     path=f"{path}[{i}]")
        return out
    if isinstance(new, bool) != isinstance(old, bool):
        return [f"{path}: {new!r} != {old!r}"]
    numeric = (int, float)
    if isinstance(new, numeric) and isinstance(old, numeric) and not (
            isinstance(new, bool) or isinstance(old, bool)) and (
            isinstance(new, float) or isinstance(old, float)):
        a, b = float(new), float(old)
        if (math.isnan(a) and math.isnan(b)) or a == b:
            return []
        if math.isfinite(a) and math.isfinite(b) and \
                abs(a - b) <= rtol * max(abs(a), abs(b)) + atol:
            return []
        return [f"{path}: {a!r} != {b!r}"]
    return [] if new == old else [f"{path}: {new!r} != {old!r}"]
