"""Figure and Markdown report of ``bayeslag design`` (issue 17.2)."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag.cards import load
from bayeslag.report.figures import save_figure

__all__ = ["design_markdown", "design_scan_figure"]


def design_scan_figure(result: dict[str, Any], path: str | Path) -> list[Path]:
    """Expected (Asimov) LR significance against the redshift of one added source.

    One panel per unordered pair of cards, both directions (true card first); dotted: the
    observed sources alone. PNG and PDF (``path`` without suffix).
    """
    import matplotlib.pyplot as plt

    scan = result["scan"]
    models = result["config"]["models"]
    pairs = list(itertools.combinations(models, 2))
    ncol = min(5, len(pairs))
    nrow = -(-len(pairs) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.1 * ncol, 2.6 * nrow), squeeze=False,
                             sharex=True)
    rows = scan["rows"]
    base = scan.get("observed_only") or {}
    for ax, (a, b) in zip(axes.ravel(), pairs, strict=False):
        for (t, alt), style in (((a, b), "C0-"), ((b, a), "C3--")):
            pts = [(r["redshift"], r["significance"]) for r in rows
                   if r["true"] == t and r["alternative"] == alt]
            z, s = np.asarray(pts).T
            ax.plot(z, s, style, lw=1.4, label=f"{t} true")
            ref = base.get(f"{t}|{alt}")
            if ref is not None:
                ax.axhline(ref["significance"], color=style[:2], ls=":", lw=0.9)
        ax.set_xscale("log")
        ax.set_title(f"{a} vs {b}", fontsize=9)
        ax.axhline(3.0, color="0.6", lw=0.6)
        ax.legend(fontsize=6, loc="upper left")
    for ax in axes.ravel()[len(pairs):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("redshift of the added source")
    for ax in axes[:, 0]:
        ax.set_ylabel("Fisher LR significance [σ]")
    fig.suptitle(f"Expected discrimination (Fisher path) with {scan['candidate']} "
                 f"({scan['num_events']} events) added (dotted: observed sources alone; "
                 f"grey: 3σ)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def _fmt(x: float) -> str:
    return f"{x:.2f}"


def design_markdown(result: dict[str, Any], record: dict[str, Any]) -> str:
    """``report.md``: the tables of ``design.json`` and how they were made."""
    cfg = result["config"]
    order = load(cfg["models"][0]).order  # the cards share one order (checked by design)
    lines = ["# Planning observations: `bayeslag design`", "",
             f"Command: `{record['command']}`  ", f"git revision: {record['git_revision']}  ",
             f"Injected λ = {cfg['lambda']:.6g} s TeV^-{order} under each true card; prior "
             f"{cfg['prior']}; observed: {', '.join(cfg['observed']) or '(none)'} "
             f"(boost {cfg['observed_boost']:g}); run time {result['wall_s']} s.", "",
             "Asimov: the expected (Asimov) −2 ln L curve of every source by quadrature over "
             "its window, then each card's λ_min and ln Z by the study's stage 2; Fisher: the "
             "same with each curve replaced by its parabola at the injected μ (Fisher "
             "information), the 16–84 % band of ln B from Gaussian realisations of it; "
             "simulated: realisations of the sources and the study's exact μ-grid "
             "likelihoods. Significance: sign(Δ)√|Δ|, Δ = L_B(λ̂_B) − L_A(λ̂_A).", ""]
    for g, block in result["groups"].items():
        title = g if g == "observed" else (f"{g} (z = {block['redshift']:g}, "
                                           f"{block['num_events']} events) added")
        sim = "simulated" in block
        lines += [f"## {title}", "",
                  "| true | alternative | Asimov σ | Asimov ln B | Fisher σ | Fisher ln B "
                  "(16–84 %) |" + (" simulated σ median | simulated ln B mean (16–84 %) |"
                                   if sim else ""),
                  "|---|---|---:|---:|---:|---:|" + ("---:|---:|" if sim else "")]
        for key, v in block["fisher"].items():
            a, b = key.split("|")
            t = v["toys"]["log_bayes_factor"]
            c = block["asimov"][key]
            row = (f"| {a} | {b} | {_fmt(c['significance'])} | {_fmt(c['log_bayes_factor'])} "
                   f"| {_fmt(v['asimov']['significance'])} | "
                   f"{_fmt(v['asimov']['log_bayes_factor'])} ({_fmt(t['q16'])} – "
                   f"{_fmt(t['q84'])}) |")
            if sim:
                s = block["simulated"][key]
                lb = s["log_bayes_factor"]
                row += (f" {_fmt(s['significance']['median'])} | {_fmt(lb['mean'])} "
                        f"({_fmt(lb['q16'])} – {_fmt(lb['q84'])}) |")
            lines.append(row)
        lines.append("")
    scan = result["scan"]
    lines += ["## Where in redshift each pair is easiest to separate", "",
              f"{scan['candidate']} ({scan['num_events']} events) at each redshift of the scan, "
              "added to the observed sources (`fig_design_scan.png`).", "",
              "| true | alternative | best z | Fisher σ there |", "|---|---|---:|---:|"]
    for key, v in scan["best_redshift"].items():
        a, b = key.split("|")
        lines.append(f"| {a} | {b} | {v['redshift']:g} | {_fmt(v['significance'])} |")
    samp = result["sampling"]
    lines += ["", "## Redshift sampling for a fixed total of events", "",
              f"{samp['total_events']} events shared equally by K sources of the scan card, "
              "redshifts from the scan grid; score: the smallest Fisher-path significance over "
              "every ordered pair (maximised).", "",
              "| K | best redshifts | its min σ | limiting pair | log-spaced | its min σ |",
              "|---:|---|---:|---|---|---:|"]
    for k, v in samp["by_num_sources"].items():
        lines.append(f"| {k} | {', '.join(f'{z:g}' for z in v['best_redshifts'])} | "
                     f"{_fmt(v['best_min_significance'])} | {' vs '.join(v['limiting_pair'])} "
                     f"| {', '.join(f'{z:g}' for z in v['log_spaced_redshifts'])} | "
                     f"{_fmt(v['log_spaced_min_significance'])} |")
    lines.append("")
    return "\n".join(lines)
