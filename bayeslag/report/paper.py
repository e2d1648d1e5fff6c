"""The paper's figures and report: Figs. 2–4 from the study tables, and ``report.md``.

:func:`plot_fig2` (lower limits on Λ against redshift, frequentist beside Bayesian),
:func:`plot_fig3` (λ reconstructed by every card from JP-injected sets) and :func:`plot_fig4`
(discrimination against the reference card) draw the aggregated tables of :mod:`bayeslag.study`;
:func:`paper_report_markdown` writes the report with the paper's statements
(:func:`bayeslag.report.paper_checks.paper_checks`) next to each figure.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bayeslag.report.paper_checks import Check, first_row

__all__ = ["paper_report_markdown", "plot_fig2", "plot_fig3", "plot_fig4"]

_MARKERS = {"JP": "o", "SpaM": "s", "RekaP": "^", "CInd": "D", "DSR1": "v", "DSR2": "P"}


def _style(model: str, i: int) -> dict[str, Any]:
    return {"color": f"C{i % 10}", "marker": _MARKERS.get(model, "o")}


# ----------------------------------------------------------------------------------------------
# figures


def _err(row: Mapping[str, Any], key: str) -> tuple[float, float, float]:
    med = row.get(f"{key}_median", math.nan)
    lo, hi = row.get(f"{key}_q16", math.nan), row.get(f"{key}_q84", math.nan)
    return med, max(med - lo, 0.0) if math.isfinite(lo) else 0.0, \
        max(hi - med, 0.0) if math.isfinite(hi) else 0.0


def plot_fig2(tables: Any, path: str | Path) -> list[Path]:
    """Fig. 2: median subluminal Λ limits [E_P] against redshift, per card.

    Rows standard / boosted, columns frequentist / Bayesian; the rightmost point is all sources
    combined.
    """
    import matplotlib.pyplot as plt

    from bayeslag.report.figures import save_figure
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
                    row = first_row(tables, injection="none", statistics=stat, data=data, model=m)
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

    from bayeslag.report.figures import save_figure

    cfg = tables.config
    models = cfg["models"]
    stat = "boosted" if "boosted" in cfg["injected_statistics"] else \
        cfg["injected_statistics"][0]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for i, m in enumerate(models):
        row = first_row(tables, injection="injected", statistics=stat, data="all", model=m)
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
    """Fig. 4: discrimination of each card against the reference, AGN / GRB / all sources.

    The paper's likelihood-ratio significance and ln B (quadrature).
    """
    import matplotlib.pyplot as plt

    from bayeslag.report.figures import save_figure

    cfg = tables.config
    ref = cfg["reference_model"]
    others = [m for m in cfg["models"] if m != ref]
    stat = "boosted" if "boosted" in cfg["injected_statistics"] else \
        cfg["injected_statistics"][0]
    groups = [g for g in ("AGN", "GRB", "all")
              if first_row(tables, injection="injected", statistics=stat, data=g, model=ref)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for c, (key, label, lines) in enumerate((
            ("lr_significance", f"likelihood-ratio significance vs {ref} [σ]", (3, 5)),
            ("ln_B", f"ln B({ref} vs model)", (3, 5)))):
        ax = axes[c]
        for g_i, g in enumerate(groups):
            xs, ys, lo, hi = [], [], [], []
            for i, m in enumerate(others):
                row = first_row(tables, injection="injected", statistics=stat, data=g, model=m)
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
            row = first_row(tables, injection=injection, statistics=stat, data=data, model=m)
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


def paper_report_markdown(tables: Any, checks: Sequence[Check], figures: Mapping[str, str],
            record: Mapping[str, Any], timings: Mapping[str, Any]) -> str:
    """The Markdown of the ``bayeslag reproduce`` report (``report.md``).

    A header with the run's configuration and how many of the paper's statements agree, then per
    figure its caption, image, the table of medians and 16–84 % ranges and the statements of
    the paper with this run's values, then the timings and the provenance.

    Parameters
    ----------
    tables : StudyTables
        The aggregated study tables (:mod:`bayeslag.study.tables`).
    checks : sequence of Check
        The paper's statements checked against the tables
        (:func:`bayeslag.report.paper_checks.paper_checks`).
    figures : mapping of str to str
        Figure stem (``fig1_kappa``, ``fig2_limits``, ...) → image file name, relative to the
        report; a missing stem links ``<stem>.png``.
    record : mapping
        The provenance record (``command``, ``git_revision``, ``versions``, ...).
    timings : mapping
        Seconds per stage, shown as JSON.

    Returns
    -------
    str
        The report, lines joined by newlines.
    """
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
        f"λ prior: {cfg['prior']} (see `bayeslag.study`).", "",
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


