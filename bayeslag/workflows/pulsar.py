"""``results/pulsar/``: a Crab-like pulsar (MAGIC 2017) reproduced and added to the paper's sources.

Three parts, written by :func:`run_pulsar` into one result folder (``results.json``,
``results.md``, ``results.html``, ``provenance.json``):

``slopes``
    k₁ = dκ_*/dz (0) of every card from its own terms (exact,
    :func:`bayeslag.sources.pulsar.kappa_slope`) against the derivative of
    :func:`bayeslag.physics.kappa_star` at z = 0 (autodiff), κ_*''(0), the pulsar's effective
    κ = k₁ H0 d/c and the delay at 1 TeV for Λ = E_P at two values of H0 (equal: H0 drops out).
``crab``
    The MAGIC Crab set-up (``crab_magic``) simulated without a lag, R realisations, the paper's
    frequentist 95 % limits (:func:`bayeslag.frequentist.study_limits`) for JP (linear) and
    JP2 (quadratic): median Λ limits against the published E_QG,1 > 5.5e17 GeV and
    E_QG,2 > 5.9e10 GeV (subluminal; 4.5e17 and 5.3e10 superluminal), as the median over
    the realisations whose limit is bounded (the study tables' convention) and over all of them
    with an unbounded limit counted as no limit (Λ > 0).
``combination``
    The paper's four sources (standard statistics) with a JP lag injected, with and without the
    pulsar: ln B(JP vs card) by quadrature over a uniform λ prior (the same prior with and
    without the pulsar: 4 × the tightest paper source's lag scale per card) and the paper's
    likelihood-ratio Δ = L_card(λ_min) − L_JP(λ_min), significance sign(Δ)√|Δ|, per
    realisation; each source's exact L_S(μ) on a μ grid is shared by every card through its
    cubic Hermite interpolant (as the study does). Injections: Λ = E_P (the paper's, λ = 34.62
    s/TeV at H0 = 73) and λ = 100 s/TeV (Λ = 0.35 E_P, near the edge of the JP prior, ±122
    s/TeV, set by GRB 090510; the pulsar's own limit, λ ≈ 700 s/TeV, lies outside it).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import chunked, sinh_grid
from bayeslag._internal.jsonio import provenance, write_json, write_provenance
from bayeslag._internal.outputs import output_folder
from bayeslag._internal.rootfind import hermite_interpolant
from bayeslag.cards import PAPER_MODELS
from bayeslag.cards import load as load_card
from bayeslag.frequentist import source_grid_profile, study_limits, study_summary
from bayeslag.likelihood import batch_event_data, mu_range
from bayeslag.physics import (
    PLANCK_ENERGY_GEV,
    Cosmology,
    kappa_star,
    lambda_from_scale,
    lambda_planck,
    scale_from_lambda,
)
from bayeslag.simulate import simulate
from bayeslag.sources import load_source
from bayeslag.sources.pulsar import (
    kappa_curvature,
    kappa_slope,
    pulsar_delay,
    pulsar_kappa,
)
from bayeslag.study.config import PAPER_SOURCES

__all__ = ["PAPER_SOURCES", "PUBLISHED_LIMITS_GEV", "combination", "crab_reproduction",
           "run_pulsar", "slope_table"]

#: MAGIC 2017 (ApJS 232, 9) 95 % CL limits [GeV] (systematics included), by order and side.
PUBLISHED_LIMITS_GEV = {1: {"subluminal": 5.5e17, "superluminal": 4.5e17},
                        2: {"subluminal": 5.9e10, "superluminal": 5.3e10}}
_SLOPE_MODELS = (*PAPER_MODELS, "kappa_poincare", "JP2", "SpaM2")
_TAIL = 30.0  # pass 2 of the quadrature keeps where the posterior exceeds e^-30 of its maximum


def slope_table(pulsar: str = "crab_magic",
                models: Sequence[str] = _SLOPE_MODELS) -> list[dict[str, Any]]:
    """k₁ exact and by autodiff, κ_*''(0), κ_eff and the H0-free delay for each card."""
    card = load_source(pulsar)
    rows = []
    for name in models:
        k1_ad = float(jax.grad(lambda z, m=name: kappa_star(z, m))(jnp.float64(0.0)))
        scale = PLANCK_ENERGY_GEV
        order = load_card(name).order
        delays = {}
        for h0 in (67.4, 73.0):
            cosmo = Cosmology.flat(H0=h0)
            lam = float(lambda_from_scale(scale, order, h0))
            kap = pulsar_kappa(name, card.distance_kpc, cosmo=cosmo)
            delays[h0] = lam * kap * 0.5 * (order + 1) * 1.0  # E = 1 TeV, E_ref = 0
        rows.append({"model": name, "k1_exact": kappa_slope(name), "k1_autodiff": k1_ad,
                     "kappa_second_derivative_0": kappa_curvature(name),
                     "kappa_eff_H0_73": pulsar_kappa(name, card.distance_kpc),
                     "delay_1TeV_Lambda_EP_s": float(pulsar_delay(1.0, scale, name,
                                                                  card.distance_kpc)),
                     "delay_via_lambda_H0_67.4_s": delays[67.4],
                     "delay_via_lambda_H0_73_s": delays[73.0]})
    return rows


def crab_reproduction(pulsar: str = "crab_magic", realizations: int = 50, seed: int = 2026
                      ) -> dict[str, Any]:
    """Median 95 % limits of the pulsar without a lag, linear (JP) and quadratic (JP2)."""
    out: dict[str, Any] = {}
    for order, model in ((1, "JP"), (2, "JP2")):
        t0 = time.perf_counter()
        batch = simulate(seed + order, pulsar, model, 0.0, num_realizations=realizations)
        study = study_limits({pulsar: batch_event_data(batch)}, [model])
        row = study_summary(study)[0]
        per = study.per_source[pulsar][model]
        res: dict[str, Any] = {"model": model, "realizations": realizations}
        for side, key, sign in (("subluminal", "lambda_lim_high", 1.0),
                                ("superluminal", "lambda_lim_low", -1.0)):
            med = row[f"Lambda_{side}_GeV_median"]
            pub = PUBLISHED_LIMITS_GEV[order][side]
            # every realisation: an unbounded λ limit is no limit on Λ (Λ > 0)
            lam = sign * np.asarray(per[key], dtype=np.float64)
            ok = np.isfinite(lam) & (lam > 0)
            scale = np.zeros(lam.shape)
            scale[ok] = np.asarray(scale_from_lambda(lam[ok], order))
            med_all = float(np.median(scale))
            res[side] = {"median_GeV": med, "q16_GeV": row[f"Lambda_{side}_GeV_q16"],
                         "q84_GeV": row[f"Lambda_{side}_GeV_q84"], "published_GeV": pub,
                         "ratio_to_published": med / pub,
                         "within_factor_2": bool(0.5 <= med / pub <= 2.0),
                         "unbounded_fraction": row[f"Lambda_{side}_GeV_unbounded_fraction"],
                         "median_all_GeV": med_all,
                         "ratio_all_to_published": med_all / pub,
                         "within_factor_2_all": bool(0.5 <= med_all / pub <= 2.0)}
        res["wall_s"] = round(time.perf_counter() - t0, 1)
        out[f"order{order}"] = res
    return out


def _grid_profiles(name: str, lam: float, realizations: int, seed: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Simulate ``name`` under JP with λ and its exact L_S(μ), dL_S/dμ on a sinh μ grid."""
    card = load_source(name)
    batch = simulate(seed, name, "JP", lam, num_realizations=realizations)
    data = batch_event_data(batch)
    few = card.num_events <= 1000  # narrow, bumpy likelihoods (GRBs): a dense grid
    grid = sinh_grid(4.05 * mu_range(card, 1), 513 if few else 129, 6.0 if few else 8.0)
    model = card.model()
    fn = jax.jit(jax.vmap(lambda d: source_grid_profile(d, model, 1, grid)))
    values, derivs = chunked(fn, (data,), realizations, min(realizations, 10))
    return np.asarray(grid), np.asarray(values), np.asarray(derivs)


def _group_stats(grids: Sequence[np.ndarray], values: Sequence[np.ndarray],
                 derivs: Sequence[np.ndarray], kappas: Sequence[float], half_width: float,
                 num: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """Per realisation min_λ Σ_S H_S(λκ_S) and ln Z over U(−w, w) (two-pass trapezoid)."""
    ks = jnp.asarray(kappas, dtype=jnp.float64)
    gs = tuple(jnp.asarray(g) for g in grids)

    def f_of(vs, ds):
        interps = [hermite_interpolant(g, v, d) for g, v, d in zip(gs, vs, ds, strict=True)]

        def f(lam):
            total = sum((h(lam * ks[i]) for i, h in enumerate(interps)), jnp.asarray(0.0))
            return jnp.where(jnp.isfinite(total), total, jnp.inf)
        return f

    def one(vs, ds):
        f = f_of(vs, ds)
        x1 = jnp.linspace(-half_width, half_width, num)
        f1 = jax.vmap(f)(x1)
        top = jnp.min(f1)
        keep = -0.5 * (f1 - top) > -_TAIL
        idx = jnp.arange(num)
        a = x1[jnp.maximum(jnp.min(jnp.where(keep, idx, num)) - 1, 0)]
        b = x1[jnp.minimum(jnp.max(jnp.where(keep, idx, -1)) + 1, num - 1)]
        x2 = jnp.linspace(a, b, num)
        f2 = jax.vmap(f)(x2)
        ref = jnp.minimum(jnp.min(f2), top)
        dens = jnp.exp(-0.5 * (f2 - ref))
        mass = jnp.sum(0.5 * (x2[1] - x2[0]) * (dens[1:] + dens[:-1]))
        return ref, -0.5 * ref + jnp.log(mass) - jnp.log(2.0 * half_width)

    fn = jax.jit(jax.vmap(one))
    lmin, log_z = fn(tuple(jnp.asarray(v) for v in values),
                     tuple(jnp.asarray(d) for d in derivs))
    return np.asarray(lmin), np.asarray(log_z)


def _band(x: np.ndarray) -> dict[str, float]:
    q16, q50, q84 = np.percentile(x, [16, 50, 84])
    return {"median": float(q50), "q16": float(q16), "q84": float(q84)}


def combination(pulsar: str = "crab_magic", sources: Sequence[str] = PAPER_SOURCES,
                models: Sequence[str] = PAPER_MODELS, realizations: int = 20, seed: int = 2026,
                injections: dict[str, float] | None = None) -> dict[str, Any]:
    """Discrimination JP vs each card with and without the pulsar, JP lags injected."""
    if injections is None:
        injections = {"Lambda_EP": lambda_planck(1), "lambda_100": 100.0}
    names = [*sources, pulsar]
    cards = {n: load_source(n) for n in names}
    kappa = {m: {n: float(kappa_star(cards[n].redshift, m)) for n in names} for m in models}
    # one prior per card, the same with and without the pulsar: 4 × the tightest paper
    # source's lag scale mu_range/|κ| (the study's default prior for the paper's combination)
    width = {m: 4.0 * min(mu_range(cards[n], 1) / abs(kappa[m][n]) for n in sources)
             for m in models}
    out: dict[str, Any] = {"sources": list(sources), "pulsar": pulsar,
                           "realizations": realizations, "models": list(models),
                           "kappa_star": kappa, "prior_half_width_s_per_TeV": width,
                           "injections": {}}
    for label, lam in injections.items():
        t0 = time.perf_counter()
        prof = {n: _grid_profiles(n, lam, realizations, seed + 17 * i)
                for i, n in enumerate(names)}
        stats: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
        for with_pulsar in (False, True):
            group = names if with_pulsar else list(sources)
            key = "with_pulsar" if with_pulsar else "without_pulsar"
            stats[key] = {m: _group_stats([prof[n][0] for n in group],
                                          [prof[n][1] for n in group],
                                          [prof[n][2] for n in group],
                                          [kappa[m][n] for n in group], width[m])
                          for m in models}
        # the pulsar alone under JP
        alone = _group_stats([prof[pulsar][0]], [prof[pulsar][1]], [prof[pulsar][2]],
                             [kappa["JP"][pulsar]], width["JP"])
        rows = []
        for m in models:
            if m == "JP":
                continue
            row: dict[str, Any] = {"model": m}
            per: dict[str, np.ndarray] = {}
            for key in ("without_pulsar", "with_pulsar"):
                lmin_jp, lz_jp = stats[key]["JP"]
                lmin_m, lz_m = stats[key][m]
                ln_b = lz_jp - lz_m
                delta = lmin_m - lmin_jp
                sig = np.sign(delta) * np.sqrt(np.abs(delta))
                per[key + "_lnB"], per[key + "_sig"] = ln_b, sig
                row[key] = {"ln_B": _band(ln_b), "lr_significance": _band(sig),
                            "ln_B_gt3_fraction": float(np.mean(ln_b > 3.0)),
                            "lr_significance_ge3_fraction": float(np.mean(sig >= 3.0))}
            row["change"] = {"ln_B": _band(per["with_pulsar_lnB"] - per["without_pulsar_lnB"]),
                             "lr_significance": _band(per["with_pulsar_sig"]
                                                      - per["without_pulsar_sig"])}
            rows.append(row)
        out["injections"][label] = {
            "lambda_s_per_TeV": lam, "Lambda_GeV": PLANCK_ENERGY_GEV * lambda_planck(1) / lam,
            "pulsar_alone_JP_vs_no_lag_delta": _band(
                _no_lag(prof[pulsar]) - alone[0]),
            "rows": rows, "wall_s": round(time.perf_counter() - t0, 1)}
    return out


def _no_lag(prof: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """L_S(μ = 0) per realisation (the pulsar under a slope-0 card)."""
    grid, values, _ = prof
    mid = grid.size // 2  # sinh grids are symmetric with an odd number of nodes: grid[mid] = 0
    return values[:, mid]


def _markdown(res: dict[str, Any], record: dict[str, Any]) -> str:
    lines = ["# Pulsars: a MAGIC-like Crab and the slope of κ_* at z = 0", "",
             f"Command: `{record['command']}` (git {record['git_revision']}).", "",
             "## k₁ = dκ_*/dz (0) per card", "",
             "| card | k₁ exact | k₁ autodiff | κ_*''(0) | κ_eff (H0 = 73) | Δt(1 TeV, Λ = E_P) "
             "[s] | via λ, H0 = 67.4 | via λ, H0 = 73 |", "|---|---|---|---|---|---|---|---|"]
    for r in res["slopes"]:
        lines.append(f"| {r['model']} | {r['k1_exact']:g} | {r['k1_autodiff']:.12g} | "
                     f"{r['kappa_second_derivative_0']:.6g} | {r['kappa_eff_H0_73']:.6g} | "
                     f"{r['delay_1TeV_Lambda_EP_s']:.6g} | {r['delay_via_lambda_H0_67.4_s']:.6g}"
                     f" | {r['delay_via_lambda_H0_73_s']:.6g} |")
    if "crab" in res:
        lines += ["", "## MAGIC Crab (P2, E > 400 GeV) without a lag: median 95 % limits", "",
                  "| order | side | median [GeV] | 16-84 % [GeV] | published [GeV] | ratio | "
                  "unbounded | median, all [GeV] | ratio, all |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for key, r in res["crab"].items():
            for side in ("subluminal", "superluminal"):
                s = r[side]
                lines.append(f"| {key[-1]} ({r['model']}) | {side} | {s['median_GeV']:.3g} | "
                             f"{s['q16_GeV']:.3g}-{s['q84_GeV']:.3g} | {s['published_GeV']:.3g}"
                             f" | {s['ratio_to_published']:.2f} | "
                             f"{s['unbounded_fraction']:.2f} | {s['median_all_GeV']:.3g} | "
                             f"{s['ratio_all_to_published']:.2f} |")
    if "combination" in res:
        c = res["combination"]
        lines += ["", f"## The pulsar in a combination ({c['realizations']} realisations, "
                  "paper sources at standard statistics, JP lag injected)", ""]
        for label, inj in c["injections"].items():
            lines += [f"### injection {label} (λ = {inj['lambda_s_per_TeV']:.4g} s/TeV)", "",
                      "| card | ln B(JP vs card) without | with pulsar | change | LR σ without "
                      "| with | change |", "|---|---|---|---|---|---|---|"]
            for r in inj["rows"]:
                w, p, ch = r["without_pulsar"], r["with_pulsar"], r["change"]
                lines.append(f"| {r['model']} | {w['ln_B']['median']:.3g} | "
                             f"{p['ln_B']['median']:.3g} | {ch['ln_B']['median']:+.3g} | "
                             f"{w['lr_significance']['median']:.3g} | "
                             f"{p['lr_significance']['median']:.3g} | "
                             f"{ch['lr_significance']['median']:+.3g} |")
            lines.append("")
    return "\n".join(lines) + "\n"


def run_pulsar(out_dir: str | Path, *, pulsar: str = "crab_magic", realizations: int = 50,
               combination_realizations: int = 20, seed: int = 2026,
               parts: Sequence[str] = ("slopes", "crab", "combination"),
               command: Sequence[str] | None = None, overwrite: bool = False
               ) -> dict[str, Any]:
    """Write ``results.json``, ``results.md`` and ``provenance.json`` into ``out_dir``."""
    require_x64()
    bad = [p for p in parts if p not in ("slopes", "crab", "combination")]
    if bad:
        raise ValueError(f"unknown part(s) {bad}; choose from slopes, crab, combination")
    if realizations < 1 or combination_realizations < 1:
        raise ValueError("realizations must be >= 1")
    card = load_source(pulsar)
    if card.pulsar is None:
        raise ValueError(f"source card '{card.name}' is not a pulsar card (no distance_kpc)")
    cfg = {"pulsar": card.name, "realizations": realizations,
           "combination_realizations": combination_realizations, "seed": seed,
           "parts": list(parts)}
    t0 = time.perf_counter()
    res: dict[str, Any] = {"config": cfg}
    if "slopes" in parts:
        res["slopes"] = slope_table(pulsar)
    if "crab" in parts:
        res["crab"] = crab_reproduction(pulsar, realizations, seed)
    if "combination" in parts:
        res["combination"] = combination(pulsar, realizations=combination_realizations,
                                         seed=seed)
    res["wall_s"] = round(time.perf_counter() - t0, 1)
    record = provenance(list(command) if command is not None else None, cfg)
    from bayeslag.report.html import write_report

    with output_folder(out_dir, kind="pulsar", config=cfg, overwrite=overwrite) as folder:
        write_json(folder / "results.json", _finite(res))
        write_report(folder, _markdown(res, record), "bayeslag pulsar", stem="results")
        write_provenance(folder / "provenance.json", record=record)
    return res


def _finite(obj: Any) -> Any:
    """NaN/inf floats as None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
