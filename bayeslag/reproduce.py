"""``bayeslag reproduce``: the paper's simulation study end to end, with its Bayesian counterpart.

:func:`reproduce` runs the study grid of :mod:`bayeslag.study` (chunked, resumable, local or
Dask) and writes, into one directory:

* ``fig1_kappa``: κ_*(z) of the cards (paper Fig. 1);
* ``fig2_limits``: lower limits on Λ (subluminal, from the upper limit on λ) against redshift
  per card, each source and the combination of all, standard and boosted statistics, medians
  over realisations with their 16–84 % spread — the frequentist limit of the paper
  (L(λ_lim) = L_min + 3.84) beside the Bayesian one (95 % posterior quantile of λ, exact
  quadrature) (paper Fig. 2);
* ``fig3_injected``: λ reconstructed by every card from the boosted sets with the JP lag of
  Λ = E_P, all sources combined: frequentist λ_min and posterior median (paper Fig. 3);
* ``fig4_discrimination``: the other cards against JP for AGN only, GRBs only and all sources,
  as the paper's likelihood-ratio significance sign(Δ)√|Δ| and as ln B (quadrature)
  (paper Fig. 4);
* ``tables/``: every number plotted (``study_summary.csv``/``.json``, per-realisation arrays)
  and ``checks.json``;
* ``report.md`` and ``report.html``: next to each figure, what the paper reports and whether
  this run agrees — every statement computed from the tables by :func:`paper_checks`, with the
  criterion it used — and the configuration, command, git revision, versions and seeds.

The study directory (``DIR/study``) holds the chunks; a killed run resumes from them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.jsonio import to_plain
from bayeslag._report import markdown_to_html
from bayeslag.physics import DEFAULT_COSMOLOGY, Cosmology

__all__ = ["QUICK", "Check", "add_reproduce_arguments", "cmd_reproduce", "paper_checks",
           "plot_fig2", "plot_fig3", "plot_fig4", "reproduce"]

#: The ``--quick`` configuration: every source, card and statistics, few realisations.
QUICK = {"realizations": 20, "chunk_size": 10}

_MARKERS = {"JP": "o", "SpaM": "s", "RekaP": "^", "CInd": "D", "DSR1": "v", "DSR2": "P"}


def _style(model: str, i: int) -> dict[str, Any]:
    return {"color": f"C{i % 10}", "marker": _MARKERS.get(model, "o")}


# ----------------------------------------------------------------------------------------------
# figures


def _rows(tables: Any, **where: Any) -> list[dict[str, Any]]:
    return tables.select(**where)


def _one(tables: Any, **where: Any) -> dict[str, Any] | None:
    rows = _rows(tables, **where)
    return rows[0] if rows else None


def _err(row: Mapping[str, Any], key: str) -> tuple[float, float, float]:
    med = row.get(f"{key}_median", math.nan)
    lo, hi = row.get(f"{key}_q16", math.nan), row.get(f"{key}_q84", math.nan)
    return med, max(med - lo, 0.0) if math.isfinite(lo) else 0.0, \
        max(hi - med, 0.0) if math.isfinite(hi) else 0.0


def plot_fig2(tables: Any, path: str | Path) -> list[Path]:
    """Fig. 2: median subluminal Λ limits [E_P] against redshift, per card; rows standard /
    boosted, columns frequentist / Bayesian; the rightmost point is all sources combined."""
    import matplotlib.pyplot as plt

    from bayeslag.plots import save_figure
    from bayeslag.sources import load_source

    cfg = tables.config
    stats = [s for s in ("standard", "boosted") if s in cfg["statistics"]]
    models, sources = cfg["models"], cfg["sources"]
    z = {s: load_source(s).redshift for s in sources}
    z_comb = max(z.values()) * 1.12 + 0.05
    fig, axes = plt.subplots(len(stats), 2, figsize=(10, 3.6 * len(stats)), squeeze=False,
                             sharey="row")
    for r, stat in enumerate(stats):
        for c, (kind, key) in enumerate((("frequentist (ΔL = 3.84)", "Lambda_subluminal_EP"),
                                         ("Bayesian (95 % posterior quantile)",
                                          "Lambda_bayes_subluminal_EP"))):
            ax = axes[r][c]
            for i, m in enumerate(models):
                xs, ys, lo, hi = [], [], [], []
                for data in [*sources, "all"]:
                    row = _one(tables, injection="none", statistics=stat, data=data, model=m)
                    if row is None:
                        continue
                    med, el, eh = _err(row, key)
                    if not (math.isfinite(med) and med > 0):
                        continue
                    x = z.get(data, z_comb)
                    xs.append(x * (1 + 0.025 * (i - len(models) / 2)) if data != "all"
                              else x + 0.012 * (i - len(models) / 2))
                    ys.append(med)
                    lo.append(min(el, med * 0.999))
                    hi.append(eh)
                if xs:
                    ax.errorbar(xs, ys, yerr=[lo, hi], ls="none", capsize=2, label=m,
                                **_style(m, i))
            ax.axvline(0.5 * (max(z.values()) + z_comb), color="0.7", lw=0.8)
            ax.axhline(1.0, color="0.5", lw=0.8, ls=":")
            ax.set_yscale("log")
            ax.set_xlabel("redshift z (rightmost: all sources)")
            ax.set_title(f"{stat}: {kind}", fontsize=10)
            if c == 0:
                ax.set_ylabel("Λ lower limit, subluminal [E_P]")
    axes[0][0].legend(fontsize=8, ncol=2)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def plot_fig3(tables: Any, path: str | Path) -> list[Path]:
    """Fig. 3: λ reconstructed by each card from the boosted injected sets (all sources)."""
    import matplotlib.pyplot as plt

    from bayeslag.plots import save_figure

    cfg = tables.config
    models = cfg["models"]
    stat = "boosted" if "boosted" in cfg["injected_statistics"] else \
        cfg["injected_statistics"][0]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for i, m in enumerate(models):
        row = _one(tables, injection="injected", statistics=stat, data="all", model=m)
        if row is None:
            continue
        for k, (key, label, dx, face) in enumerate((
                ("lambda_min", "frequentist λ_min", -0.12, None),
                ("post_median", "posterior median", 0.12, "none"))):
            med, el, eh = _err(row, key)
            ax.errorbar([i + dx], [med], yerr=[[el], [eh]], capsize=3, ls="none",
                        color=f"C{k}", marker="o", mfc=face,
                        label=label if i == 0 else None)
    ax.axhline(cfg["lambda_injected"], color="C3", ls="--", lw=1,
               label=f"injected λ = {cfg['lambda_injected']:.2f} ({cfg['injected_model']})")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xticks(range(len(models)), models)
    ax.set_ylabel("reconstructed λ [s TeV$^{-1}$]")
    ax.set_title(f"λ reconstructed from {stat} {cfg['injected_model']}-injected sets, all "
                 "sources combined", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def plot_fig4(tables: Any, path: str | Path) -> list[Path]:
    """Fig. 4: discrimination of each card against the reference, AGN / GRB / all sources:
    the paper's likelihood-ratio significance and ln B (quadrature)."""
    import matplotlib.pyplot as plt

    from bayeslag.plots import save_figure

    cfg = tables.config
    ref = cfg["reference_model"]
    others = [m for m in cfg["models"] if m != ref]
    stat = "boosted" if "boosted" in cfg["injected_statistics"] else \
        cfg["injected_statistics"][0]
    groups = [g for g in ("AGN", "GRB", "all")
              if _one(tables, injection="injected", statistics=stat, data=g, model=ref)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for c, (key, label, lines) in enumerate((
            ("lr_significance", f"likelihood-ratio significance vs {ref} [σ]", (3, 5)),
            ("ln_B", f"ln B({ref} vs model)", (3, 5)))):
        ax = axes[c]
        for g_i, g in enumerate(groups):
            xs, ys, lo, hi = [], [], [], []
            for i, m in enumerate(others):
                row = _one(tables, injection="injected", statistics=stat, data=g, model=m)
                if row is None:
                    continue
                med, el, eh = _err(row, key)
                xs.append(i + 0.2 * (g_i - (len(groups) - 1) / 2))
                ys.append(med)
                lo.append(el)
                hi.append(eh)
            ax.errorbar(xs, ys, yerr=[lo, hi], ls="none", marker="os^"[g_i % 3], capsize=2,
                        label=g)
        for v, ls in zip(lines, ("--", "-"), strict=True):
            ax.axhline(v, color="C3", ls=ls, lw=0.9)
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_xticks(range(len(others)), others)
        ax.set_ylabel(label)
        ax.set_title(("paper: " if c == 0 else "Bayesian: ") + label, fontsize=10)
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


# ----------------------------------------------------------------------------------------------
# what the paper says, checked against the tables


class Check(dict):
    """One statement of the paper: ``figure``, ``statement`` (the paper's words), ``paper``
    (its number, if any), ``ours`` (from the tables), ``criterion`` and ``agrees`` (bool, or
    None when the run lacks the data)."""


def _check(figure: str, statement: str, paper: Any, ours: Any, criterion: str,
           agrees: bool | None) -> Check:
    return Check(figure=figure, statement=statement, paper=paper, ours=ours,
                 criterion=criterion, agrees=None if agrees is None else bool(agrees))


def _med(tables: Any, key: str, **where: Any) -> float:
    row = _one(tables, **where)
    return math.nan if row is None else float(row.get(f"{key}_median", math.nan))


def paper_checks(tables: Any) -> list[Check]:
    """The paper's statements next to Figs. 2–4, each evaluated on the tables.

    Criteria (stated in each check): orderings compare medians over realisations; "near" a
    number means within a factor of 2 (our source cards are approximations of the paper's,
    flagged ``approximate`` in the cards); the discrimination strength compares the median
    significance with the paper's 4.3 σ within ± 1 σ.
    """
    from bayeslag.sources import load_source

    cfg = tables.config
    models = list(cfg["models"])
    ref = cfg["reference_model"]
    checks: list[Check] = []
    stats = list(cfg["statistics"])
    srcs = list(cfg["sources"])
    has_all = any(r["data"] == "all" for r in tables.rows)

    # Fig. 2 -- JP systematically highest
    for stat in stats:
        datas = [*srcs, "all"] if has_all else srcs
        wins, total, losers = 0, 0, []
        for d in datas:
            vals = {m: _med(tables, "Lambda_subluminal_EP", injection="none", statistics=stat,
                            data=d, model=m) for m in models}
            finite = {m: v for m, v in vals.items() if math.isfinite(v)}
            if "JP" not in finite or len(finite) < 2:
                continue
            total += 1
            best = max(finite, key=finite.get)
            if best == "JP":
                wins += 1
            else:
                losers.append(f"{d}: {best} {finite[best]:.3g} > JP {finite['JP']:.3g} E_P")
        if total:
            checks.append(_check(
                "Fig. 2", f"JP gives systematically higher Λ limits than the other models "
                f"({stat})", "JP highest", f"JP highest in {wins} of {total} data sets"
                + (f" ({'; '.join(losers)})" if losers else ""),
                "JP's median frequentist subluminal Λ limit is the largest of the cards in "
                "every source and the combination", wins == total))
    # Fig. 2 -- DSR1, DSR2, CInd weaker at low z
    low = min(srcs, key=lambda s: load_source(s).redshift)
    for stat in stats:
        jp = _med(tables, "Lambda_subluminal_EP", injection="none", statistics=stat, data=low,
                  model="JP")
        weaker = {}
        for m in ("DSR1", "DSR2", "CInd"):
            if m in models:
                v = _med(tables, "Lambda_subluminal_EP", injection="none", statistics=stat,
                         data=low, model=m)
                weaker[m] = v
        if weaker and math.isfinite(jp):
            ratios = {m: v / jp for m, v in weaker.items()}
            checks.append(_check(
                "Fig. 2", f"at low redshift DSR1, DSR2 and CInd give significantly lower limits "
                f"than JP ({stat}, {low})", "lower",
                ", ".join(f"{m}/JP = {r:.3g}" for m, r in ratios.items()),
                "each ratio of median limits < 0.8", all(r < 0.8 for r in ratios.values())))
    # Fig. 2 -- combined boosted DSR2 near 0.16 E_P, JP about E_P
    if has_all and "boosted" in stats:
        dsr2 = _med(tables, "Lambda_subluminal_EP", injection="none", statistics="boosted",
                    data="all", model="DSR2")
        jp = _med(tables, "Lambda_subluminal_EP", injection="none", statistics="boosted",
                  data="all", model="JP")
        if math.isfinite(dsr2) and math.isfinite(jp):
            checks.append(_check(
                "Fig. 2", "combined boosted: DSR2 compatible with Λ > 0.16 E_P", 0.16,
                round(dsr2, 4), "within a factor 2 of 0.16 E_P", 0.08 <= dsr2 <= 0.32))
            checks.append(_check(
                "Fig. 2", "combined boosted: JP leads to a bound of the order of E_P", 1.0,
                round(jp, 4), "within a factor 2 of 1 E_P (the paper: 'of the order of')",
                0.5 <= jp <= 2.0))
            checks.append(_check(
                "Fig. 2", "combined boosted: ratio DSR2 / JP of the limits", 0.16,
                round(dsr2 / jp, 4), "within a factor 2 of 0.16", 0.08 <= dsr2 / jp <= 0.32))
    # Figs. 3, 4 -- the paper's statements are about JP-injected sets compared with JP
    inj = cfg.get("injected_statistics") or []
    if inj and (cfg["injected_model"] != "JP" or ref != "JP"):
        stat = "boosted" if "boosted" in inj else inj[0]
        lam0 = float(cfg["lambda_injected"])
        rec = _med(tables, "lambda_min", injection="injected", statistics=stat, data="all",
                   model=cfg["injected_model"])
        checks.append(_check(
            "Fig. 3", f"the injected card ({cfg['injected_model']}) reconstructs the injected "
            "lag (no paper counterpart)", lam0, round(rec, 4),
            "|median λ_min − λ_inj| < 5 % of λ_inj", abs(rec - lam0) < 0.05 * lam0))
        others = [m for m in models if m != ref]
        lnb = {m: _med(tables, "ln_B", injection="injected", statistics=stat, data="all",
                       model=m) for m in others}
        sig = {m: _med(tables, "lr_significance", injection="injected", statistics=stat,
                       data="all", model=m) for m in others}
        checks.append(_check(
            "Fig. 4 (Bayesian)", f"ln B({ref} vs X) > 0 for every other card on "
            f"{cfg['injected_model']}-injected sets (no paper counterpart)", "—",
            ", ".join(f"{m} {v:.2f}" for m, v in lnb.items()), "median ln B > 0",
            all(v > 0 for v in lnb.values())))
        checks.append(_check(
            "Fig. 4", f"the likelihood ratio prefers {ref} to every other card (no paper "
            "counterpart)", "—", ", ".join(f"{m} {v:.2f}σ" for m, v in sig.items()),
            "median significance > 0", all(v > 0 for v in sig.values())))
        return checks
    if inj and has_all:
        stat = "boosted" if "boosted" in inj else inj[0]
        lam0 = float(cfg["lambda_injected"])
        rec = {m: _med(tables, "lambda_min", injection="injected", statistics=stat, data="all",
                       model=m) for m in models}
        if math.isfinite(rec.get("JP", math.nan)):
            checks.append(_check(
                "Fig. 3", "the lag reconstructed with JP corresponds to the injected lag",
                lam0, round(rec["JP"], 4), "|median λ_min − λ_inj| < 5 % of λ_inj",
                abs(rec["JP"] - lam0) < 0.05 * lam0))
        over = [m for m in models if m not in ("JP", "DSR2")]
        if over:
            checks.append(_check(
                "Fig. 3", "a wrong model overestimates λ (all but DSR2)", f"> {lam0:.2f}",
                ", ".join(f"{m} {rec[m]:.3g}" for m in over), "median λ_min > λ_inj for each",
                all(rec[m] > lam0 for m in over)))
        if "DSR2" in models:
            checks.append(_check(
                "Fig. 3", "DSR2 underestimates λ, with the sign inverted", "< 0",
                round(rec["DSR2"], 4), "median λ_min < 0", rec["DSR2"] < 0))
        zero_ok = []
        for m in models:
            row = _one(tables, injection="injected", statistics=stat, data="all", model=m)
            if row is None:
                continue
            lo, hi = row["lambda_lim_low_median"], row["lambda_lim_high_median"]
            zero_ok.append((m, not (lo <= 0.0 <= hi)))
        if zero_ok:
            checks.append(_check(
                "Fig. 3", "no model obtains a lag compatible with zero", "none",
                ", ".join(m for m, ok in zero_ok if not ok) or "none",
                "0 outside the median [λ_lim,low, λ_lim,high] for every card",
                all(ok for _, ok in zero_ok)))
    # Fig. 4 -- discrimination
    if inj:
        stat = "boosted" if "boosted" in inj else inj[0]
        others = [m for m in models if m != ref]
        sig = {(g, m): _med(tables, "lr_significance", injection="injected", statistics=stat,
                            data=g, model=m) for g in ("AGN", "GRB", "all") for m in others}
        if has_all and others:
            top = max(others, key=lambda m: sig[("all", m)])
            checks.append(_check(
                "Fig. 4", "no model is excluded at 5σ with this sample", "< 5σ",
                f"largest median: {top} {sig[('all', top)]:.2f}σ",
                "median significance (all sources) < 5 for every card",
                all(sig[("all", m)] < 5 for m in others)))
        if "DSR2" in others and has_all:
            checks.append(_check(
                "Fig. 4", "DSR2 reaches 4.3σ (strong hint of exclusion)", 4.3,
                round(sig[("all", "DSR2")], 3), "median within ± 1σ of 4.3",
                abs(sig[("all", "DSR2")] - 4.3) <= 1.0))
        if {"RekaP", "SpaM"} <= set(others) and len(others) > 2 and has_all:
            order = sorted(others, key=lambda m: sig[("all", m)])
            checks.append(_check(
                "Fig. 4", "RekaP and SpaM are the most poorly excluded", "RekaP, SpaM lowest",
                ", ".join(f"{m} {sig[('all', m)]:.2f}" for m in order),
                "the two smallest median significances (all sources)",
                set(order[:2]) == {"RekaP", "SpaM"}))
        grb_driven = [m for m in ("DSR2", "RekaP", "SpaM") if m in others]
        if grb_driven and all(np.isfinite(sig.get((g, m), np.nan)) for g in ("AGN", "GRB")
                              for m in grb_driven):
            checks.append(_check(
                "Fig. 4", "for DSR2, RekaP and SpaM the combination is driven by the GRBs",
                "GRB > AGN", ", ".join(f"{m}: GRB {sig[('GRB', m)]:.2f} vs AGN "
                                        f"{sig[('AGN', m)]:.2f}" for m in grb_driven),
                "median significance GRB-only > AGN-only",
                all(sig[("GRB", m)] > sig[("AGN", m)] for m in grb_driven)))
        agn_help = [m for m in ("DSR1", "CInd") if m in others]
        if agn_help and has_all and all(np.isfinite(sig.get(("GRB", m), np.nan))
                                        for m in agn_help):
            checks.append(_check(
                "Fig. 4", "the AGNs clearly help in discriminating DSR1 and CInd", "all > GRB",
                ", ".join(f"{m}: all {sig[('all', m)]:.2f} vs GRB {sig[('GRB', m)]:.2f}"
                          for m in agn_help),
                "median significance all sources > GRB-only",
                all(sig[("all", m)] > sig[("GRB", m)] for m in agn_help)))
        if has_all:
            lnb = {m: _med(tables, "ln_B", injection="injected", statistics=stat, data="all",
                           model=m) for m in others}
            checks.append(_check(
                "Fig. 4 (Bayesian)", f"ln B({ref} vs X) > 0 for every other card: the Bayes "
                "factor favours the injected model (no paper counterpart)", "—",
                ", ".join(f"{m} {v:.2f}" for m, v in lnb.items()), "median ln B > 0",
                all(v > 0 for v in lnb.values())))
    return checks


# ----------------------------------------------------------------------------------------------
# report


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.4g}" if math.isfinite(x) else "—"
    return "—" if x is None else str(x)


def _table_md(tables: Any, injection: str, data: str, keys: Sequence[tuple[str, str]]) -> list:
    cfg = tables.config
    lines = []
    stats = cfg["statistics"] if injection == "none" else cfg["injected_statistics"]
    for stat in stats:
        lines += [f"*{stat}, {data}*", "", "| model | " + " | ".join(k for _, k in keys) + " |",
                  "|---|" + "---|" * len(keys)]
        for m in cfg["models"]:
            row = _one(tables, injection=injection, statistics=stat, data=data, model=m)
            if row is None:
                continue
            cells = [f"{_fmt(row[f'{k}_median'])} [{_fmt(row[f'{k}_q16'])}, "
                     f"{_fmt(row[f'{k}_q84'])}]" for k, _ in keys]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _lambda_note(cfg: Mapping[str, Any]) -> str:
    if cfg.get("injected_lambda") is None:
        return ", Λ = E_P; the paper's 36 s/TeV is the H0 = 70 value"
    return ", set by --injected-lambda"


def _report(tables: Any, checks: Sequence[Check], figures: Mapping[str, str],
            record: Mapping[str, Any], timings: Mapping[str, Any]) -> str:
    cfg = tables.config
    by_fig: dict[str, list[Check]] = {}
    for c in checks:
        by_fig.setdefault(c["figure"].split(" ")[0] + " " + c["figure"].split(" ")[1], []
                          ).append(c)
    n_ok = sum(1 for c in checks if c["agrees"])
    lines = [
        "# bayeslag reproduce: the paper's simulation study (arXiv:2412.16048) and its "
        "Bayesian counterpart", "",
        f"Command: `{record.get('command')}`  ",
        f"Revision {record.get('git_revision')}; {cfg['realizations']} realisations per source "
        f"and statistics; seed {cfg['seed']}; chunk size {cfg['chunk_size']}; sources "
        f"{', '.join(cfg['sources'])}; cards {', '.join(cfg['models'])}; H0 = {cfg['H0']}, "
        f"Ωm = {cfg['Om0']}; injected λ = {cfg['lambda_injected']:.4f} s/TeV "
        f"({cfg['injected_model']}{_lambda_note(cfg)}); "
        f"λ prior: {cfg['prior']} (see `bayeslag/study.py`).", "",
        f"**{n_ok} of {len(checks)} statements of the paper agree with this run** (each "
        "computed from the tables with the criterion shown; the source cards are "
        "approximations of the paper's, so numbers are expected to differ where the cards "
        "do).", ""]
    sections = [
        ("Fig. 1", "fig1_kappa", "κ_*(z) of the six cards (paper Fig. 1).", None),
        ("Fig. 2", "fig2_limits",
         "Lower limits on Λ (subluminal) without injected lag: median over realisations and "
         "16–84 % band, per source (at its redshift) and all sources (right); left the "
         "paper's frequentist limits, right the Bayesian 95 % credible limits.",
         ("none", [("Lambda_subluminal_EP", "Λ freq. [E_P]"),
                   ("Lambda_bayes_subluminal_EP", "Λ Bayes [E_P]"),
                   ("Lambda_superluminal_EP", "Λ freq. superluminal [E_P]")])),
        ("Fig. 3", "fig3_injected",
         "λ reconstructed by each card from the boosted sets with the JP lag, all sources.",
         ("injected", [("lambda_min", "λ_min"), ("post_median", "posterior median"),
                       ("lambda_lim_low", "λ_lim,low"), ("lambda_lim_high", "λ_lim,high")])),
        ("Fig. 4", "fig4_discrimination",
         "Discrimination against JP: the paper's likelihood-ratio significance (left) and "
         "ln B (right) for AGN only, GRBs only, all sources.",
         ("injected", [("lr_significance", "LR significance [σ]"), ("ln_B", "ln B(JP vs X)")])),
    ]
    for fig, stem, caption, table in sections:
        lines += [f"## {fig}", "", caption, "", f"![{fig}]({figures.get(stem, stem + '.png')})",
                  ""]
        if table is not None:
            inj, keys = table
            datas = ["all"] if fig != "Fig. 4" else ["AGN", "GRB", "all"]
            for d in datas:
                if any(r["data"] == d for r in tables.rows):
                    lines += _table_md(tables, inj, d, keys)
        cs = [c for c in checks if c["figure"].startswith(fig)]
        if cs:
            lines += ["| paper says | paper | this run | criterion | agrees |",
                      "|---|---|---|---|---|"]
            for c in cs:
                mark = "n/a" if c["agrees"] is None else ("yes" if c["agrees"] else "**no**")
                lines.append(f"| {c['statement']} | {_fmt(c['paper'])} | {_fmt(c['ours'])} | "
                             f"{c['criterion']} | {mark} |")
            lines.append("")
    lines += ["## Timings", "", "```", json.dumps(timings, indent=1), "```", "",
              "## Provenance", "", "Package versions: " + ", ".join(
                  f"{k} {v}" for k, v in (record.get("versions") or {}).items()), "",
              "Tables: `tables/study_summary.csv`, `tables/study_summary.json`, "
              "`tables/checks.json`; configuration: `provenance.json`.", ""]
    return "\n".join(lines)


def reproduce(out_dir: str | Path, *, realizations: int = 1000, statistics: Sequence[str] =
              ("standard", "boosted"), models: Sequence[str] | None = None,
              sources: Sequence[str] | None = None, seed: int = 20260701,
              chunk_size: int = 50, executor: str = "local", address: str | None = None,
              n_workers: int = 2, progress: bool = True, cosmo: Cosmology = DEFAULT_COSMOLOGY,
              injected_model: str = "JP", reference_model: str | None = None,
              injected_lambda: float | None = None,
              injected_statistics: Sequence[str] = ("boosted",),
              command: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the study and write the figures, tables and report into ``out_dir``.

    Returns a dict with ``checks``, ``files`` and ``timings``.
    """
    from bayeslag._internal.jsonio import provenance, write_provenance
    from bayeslag.plots import PAPER_MODELS, plot_kappa
    from bayeslag.study import PAPER_SOURCES, StudyConfig, aggregate, run_study, write_tables

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    models = tuple(models or PAPER_MODELS)
    config = StudyConfig(realizations=realizations, statistics=tuple(statistics),
                         models=models, sources=tuple(sources or PAPER_SOURCES), seed=seed,
                         chunk_size=chunk_size, H0=cosmo.H0, Om0=cosmo.Om0,
                         injected_model=injected_model, injected_lambda=injected_lambda,
                         injected_statistics=tuple(injected_statistics),
                         reference_model=reference_model or ("JP" if "JP" in models
                                                             else models[0]))
    # provenance of the code that runs (taken before the run: the revision at the start)
    record = provenance(list(command) if command is not None else None,
                        {**config.to_dict(), "hash": config.hash, "executor": executor})
    timings: dict[str, Any] = {}
    t0 = time.perf_counter()
    run_study(config, out / "study", executor=executor, address=address,
              n_workers=n_workers, progress=progress)
    timings["study_s"] = round(time.perf_counter() - t0, 2)
    study_timings = out / "study" / "timings.json"
    if study_timings.exists():
        timings["study_stages"] = json.loads(study_timings.read_text())
    t1 = time.perf_counter()
    tables = aggregate(out / "study")
    files = [str(p) for p in write_tables(tables, out / "tables")]
    figures = {}
    for stem, fn in (("fig2_limits", plot_fig2), ("fig3_injected", plot_fig3),
                     ("fig4_discrimination", plot_fig4)):
        if stem != "fig2_limits" and not config.injected_statistics:
            continue
        if stem == "fig2_limits" and not config.statistics:
            continue
        paths = fn(tables, out / stem)
        figures[stem] = Path(paths[0]).name
        files += [str(p) for p in paths]
    paths = plot_kappa(out / "fig1_kappa", models=[m for m in models if m in PAPER_MODELS]
                       or models, cosmo=cosmo)
    figures["fig1_kappa"] = Path(paths[0]).name
    files += [str(p) for p in paths]
    checks = paper_checks(tables)
    (out / "tables" / "checks.json").write_text(json.dumps(checks, indent=1,
                                                           default=str) + "\n")
    timings["figures_and_tables_s"] = round(time.perf_counter() - t1, 2)
    write_provenance(out / "provenance.json", record=to_plain(record))
    md = _report(tables, checks, figures, record, timings)
    (out / "report.md").write_text(md)
    (out / "report.html").write_text(markdown_to_html(md, "bayeslag reproduce"))
    files += [str(out / "report.md"), str(out / "report.html"), str(out / "provenance.json")]
    return {"checks": checks, "files": files, "timings": timings, "tables": tables}


# ----------------------------------------------------------------------------------------------
# CLI


def _csv(text: str | None) -> list[str] | None:
    if text is None:
        return None
    return [t.strip() for t in str(text).split(",") if t.strip()]


def add_reproduce_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--realizations", type=int, default=None,
                   help="realisations per source and statistics (1000; --quick: "
                   f"{QUICK['realizations']})")
    p.add_argument("--statistics", default="standard,boosted",
                   help="comma list for the no-lag limit study ('' for none)")
    p.add_argument("--injected-model", default="JP",
                   help="card of the injected lag (Λ = E_P) for Figs. 3 and 4 (JP)")
    p.add_argument("--injected-lambda", type=float, default=None, metavar="LAMBDA",
                   help="injected λ [s TeV^-I] (default: Λ = E_P, 34.62 s/TeV at H0 = 73)")
    p.add_argument("--injected-statistics", default="boosted",
                   help="comma list of statistics simulated with the lag ('' for none)")
    p.add_argument("--reference-model", default=None,
                   help="card the others are compared with in Fig. 4 (JP)")
    p.add_argument("--models", default=None, help="comma list of cards (the paper's six)")
    p.add_argument("--sources", default=None, help="comma list of source cards (all four)")
    p.add_argument("--executor", choices=("local", "dask"), default="local")
    p.add_argument("--address", default=None, help="dask scheduler tcp://host:port")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster workers (dask)")
    p.add_argument("--seed", type=int, default=20260701)
    p.add_argument("--chunk-size", type=int, default=None,
                   help=f"realisations per chunk (50; --quick: {QUICK['chunk_size']})")
    p.add_argument("--quick", action="store_true",
                   help="a reduced run (few realisations) that finishes in minutes")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--H0", type=float, default=73.0)
    p.add_argument("--Om0", type=float, default=0.315)
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--json", action="store_true", help="print the checks as one JSON object")
    return p


def cmd_reproduce(args: argparse.Namespace) -> int:
    from bayeslag.cli import CLIError, _cosmology

    realizations = args.realizations if args.realizations is not None else (
        QUICK["realizations"] if args.quick else 1000)
    chunk = args.chunk_size if args.chunk_size is not None else (
        QUICK["chunk_size"] if args.quick else 50)
    if realizations < 1 or chunk < 1:
        raise CLIError("--realizations and --chunk-size must be positive")
    if args.address and args.executor != "dask":
        raise CLIError("--address needs --executor dask")
    res = reproduce(args.out, realizations=realizations, statistics=_csv(args.statistics),
                    injected_model=args.injected_model, injected_lambda=args.injected_lambda,
                    injected_statistics=_csv(args.injected_statistics),
                    reference_model=args.reference_model,
                    models=_csv(args.models), sources=_csv(args.sources), seed=args.seed,
                    chunk_size=min(chunk, realizations), executor=args.executor,
                    address=args.address, n_workers=args.workers,
                    progress=not args.no_progress, cosmo=_cosmology(args),
                    command=getattr(args, "_argv", sys.argv[1:]))
    if args.json:
        print(json.dumps({"checks": res["checks"], "timings": res["timings"]}, default=str))
    else:
        ok = sum(1 for c in res["checks"] if c["agrees"])
        print(f"{ok} of {len(res['checks'])} statements of the paper agree; report: "
              f"{Path(args.out) / 'report.md'}")
        for c in res["checks"]:
            mark = "n/a" if c["agrees"] is None else ("ok " if c["agrees"] else "NO ")
            print(f"  [{mark}] {c['figure']}: {c['statement']} — {c['ours']}")
    return 0
