"""The paper's figures and report: Figs. 2–4 from the study tables, and ``report.md``.

:func:`plot_fig2` (lower limits on Λ per source against redshift and for all sources
combined, frequentist beside Bayesian), :func:`plot_fig3` (λ reconstructed by every card from
the injected sets) and :func:`plot_fig4` (discrimination against the reference card) draw the
aggregated tables of :mod:`bayeslag.study`; :func:`paper_report_markdown` writes the report:
the finding first (combined limits, discrimination, verdicts, the approximate-card caveat),
then each figure with its table and the paper's statements
(:func:`bayeslag.report.paper_checks.paper_checks`), the timings and the provenance.

:func:`rerender_report` (``python -m bayeslag.report.paper DIR ...``) writes a results folder's
figures 2–4, ``tables/checks.json``, ``report.md`` and ``report.html`` again from its stored
tables (``tables/study_summary.json``) without recomputing the study.
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bayeslag.report.markdown import band, code, duration, lambda_unit, prior_text, sig, table
from bayeslag.report.paper_checks import (
    PUBLISHED_FACTOR,
    PUBLISHED_QUADRATIC_LIMITS,
    Check,
    first_row,
    study_order,
)

__all__ = ["fig2_figure", "fig4_figure", "load_tables", "paper_report_markdown", "plot_fig2",
           "plot_fig3", "plot_fig4", "rerender_report", "stored_timings"]

_MARKERS = {"JP": "o", "SpaM": "s", "RekaP": "^", "CInd": "D", "DSR1": "v", "DSR2": "P"}
#: Kass & Raftery (1995) on |ln B| (bayeslag.evidence.jeffreys_reading): 3 strong, 5 very strong
_LNB_LINES = ((3.0, "--", "ln B = 3: strong"), (5.0, "-", "ln B = 5: very strong"))
_SIGMA_LINES = ((3.0, "--", "3σ"), (5.0, "-", "5σ"))


def _style(model: str, i: int) -> dict[str, Any]:
    return {"color": f"C{i % 10}", "marker": _MARKERS.get(model, "o")}


def _source_label(name: str) -> str:
    """Short label of a source card: the part of its title before the first comma."""
    from bayeslag.sources import load_source

    try:
        return load_source(name).title.split(",")[0].strip() or name
    except Exception:  # a label only: fall back to the card name
        return name


def _stat_of(cfg: Mapping[str, Any]) -> str:
    inj = list(cfg.get("injected_statistics") or [])
    return "boosted" if "boosted" in inj else inj[0]


# ----------------------------------------------------------------------------------------------
# figures


def _err(row: Mapping[str, Any], key: str) -> tuple[float, float, float]:
    med = row.get(f"{key}_median", math.nan)
    lo, hi = row.get(f"{key}_q16", math.nan), row.get(f"{key}_q84", math.nan)
    return med, max(med - lo, 0.0) if math.isfinite(lo) else 0.0, \
        max(hi - med, 0.0) if math.isfinite(hi) else 0.0


def plot_fig2(tables: Any, path: str | Path) -> list[Path]:
    """Fig. 2 (:func:`fig2_figure`) saved as PNG and PDF; returns the paths."""
    import matplotlib.pyplot as plt

    from bayeslag.report.figures import save_figure

    fig = fig2_figure(tables)
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def fig2_figure(tables: Any) -> Any:
    """Fig. 2: median subluminal Λ limits [E_P] per source against redshift, and combined.

    One row per statistics (standard, boosted); the frequentist limits (ΔL = 3.84) on the
    left, the Bayesian ones (95 % posterior quantile) on the right. Each half has a panel of
    the sources at their redshifts (log scale) and a narrow panel "all sources combined"
    (the combination has no redshift). Error bars: 16–84 % over realisations; dotted:
    Λ = E_P.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        The study has no no-lag statistics (``--statistics`` empty).
    """
    import matplotlib.pyplot as plt

    import bayeslag.report.figures  # noqa: F401 -- selects the Agg backend
    from bayeslag.sources import load_source

    cfg = tables.config
    stats = [s for s in ("standard", "boosted") if s in cfg["statistics"]]
    if not stats:
        raise ValueError("plot_fig2: the study has no no-lag statistics (its --statistics was "
                         "empty), so there are no limits to draw")
    models, sources = cfg["models"], cfg["sources"]
    z = {s: load_source(s).redshift for s in sources}
    order2 = study_order(cfg) == 2  # Λ₂ in GeV beside the published limits; no E_P line
    unit = "GeV" if order2 else "EP"
    fig, axes = plt.subplots(len(stats), 5, figsize=(12.5, 3.9 * len(stats)), squeeze=False,
                             sharey="row", gridspec_kw={"width_ratios": [4, 1.25, 0.3, 4, 1.25],
                                                        "wspace": 0.06})
    n = len(models)
    for r, stat in enumerate(stats):
        axes[r][2].set_visible(False)
        for c0, (kind, key) in ((0, ("frequentist (ΔL = 3.84)", f"Lambda_subluminal_{unit}")),
                                (3, ("Bayesian (95 % posterior quantile)",
                                     f"Lambda_bayes_subluminal_{unit}"))):
            ax, axc = axes[r][c0], axes[r][c0 + 1]
            for i, m in enumerate(models):
                for a, datas in ((ax, sources), (axc, ["all"])):
                    xs, ys, lo, hi = [], [], [], []
                    for data in datas:
                        row = first_row(tables, injection="none", statistics=stat, data=data,
                                        model=m)
                        if row is None:
                            continue
                        med, el, eh = _err(row, key)
                        if not (math.isfinite(med) and med > 0):
                            continue
                        off = i - (n - 1) / 2
                        xs.append(z[data] * (1 + 0.045 * off) if data != "all" else 0.1 * off)
                        ys.append(med)
                        lo.append(min(el, med * 0.999))
                        hi.append(eh)
                    if xs:
                        a.errorbar(xs, ys, yerr=[lo, hi], ls="none", capsize=2,
                                   label=m if a is ax else None, **_style(m, i))
            for a in (ax, axc):
                if not order2:
                    a.axhline(1.0, color="0.5", lw=0.8, ls=":",
                              label="Λ = E_P" if a is ax else None)
                a.set_yscale("log")
            if order2:
                pub = [(z[s], v["GeV"]) for s, v in PUBLISHED_QUADRATIC_LIMITS.items()
                       if s in z]
                if pub:
                    ax.plot(*zip(*pub, strict=True), ls="none", marker="*", ms=11, mfc="none",
                            color="k", label="published (JP2 convention)")
            ax.set_xscale("log")
            zs = sorted(z.values())
            ax.set_xlim(zs[0] / 1.6, zs[-1] * 1.6)
            ax.set_xticks([z[s] for s in sources],
                          [f"{_source_label(s)}\nz = {z[s]:g}" for s in sources], fontsize=7)
            ax.minorticks_off()
            ax.set_xlabel("source redshift z (log scale)", fontsize=9)
            ax.set_title(f"{'I = 2, ' if order2 else ''}{stat}: {kind}, per source",
                         fontsize=10)
            axc.set_xlim(-0.5, 0.5)
            axc.set_xticks([0.0], ["all sources\ncombined"], fontsize=8)
            axc.tick_params(axis="x", length=0)
            axc.set_title("combined", fontsize=10)
            if c0 == 0:
                ax.set_ylabel("Λ₂ lower limit, subluminal [GeV]" if order2 else
                              "Λ lower limit, subluminal [E_P]")
    axes[0][0].legend(fontsize=7, ncol=2)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.12, top=0.93, hspace=0.45)
    return fig


def plot_fig3(tables: Any, path: str | Path) -> list[Path]:
    """Fig. 3: λ reconstructed by each card from the injected sets (all sources combined).

    Frequentist λ_min and posterior median, medians over realisations with the 16–84 % range;
    dashed: the injected λ, grey: λ = 0.
    """
    import matplotlib.pyplot as plt

    from bayeslag.report.figures import save_figure

    cfg = tables.config
    if not cfg.get("injected_statistics"):
        raise ValueError("plot_fig3: the study has no injected statistics (its "
                         "--injected-statistics was empty)")
    models = cfg["models"]
    stat = _stat_of(cfg)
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
               label=f"injected λ = {sig(cfg['lambda_injected'], 4)} ({cfg['injected_model']})")
    ax.axhline(0.0, color="0.5", lw=0.8, label="λ = 0")
    ax.set_xticks(range(len(models)), models)
    order = study_order(cfg) or 1
    ax.set_ylabel(f"reconstructed λ [s TeV$^{{-{order}}}$]")
    ax.set_title(("I = 2: " if order == 2 else "") + f"λ reconstructed from {stat} "
                 f"{cfg['injected_model']}-injected sets, all sources combined", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def plot_fig4(tables: Any, path: str | Path) -> list[Path]:
    """Fig. 4 (:func:`fig4_figure`) saved as PNG and PDF; returns the paths."""
    import matplotlib.pyplot as plt

    from bayeslag.report.figures import save_figure

    fig = fig4_figure(tables)
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def fig4_figure(tables: Any) -> Any:
    """Fig. 4: discrimination of each card against the reference, AGN / GRB / all sources.

    Left the paper's likelihood-ratio significance (reference lines 3σ and 5σ), right
    ln B(reference vs card) by quadrature (reference lines at 3 and 5, "strong" and "very
    strong" on the Kass & Raftery scale of :func:`bayeslag.evidence.jeffreys_reading`; a
    symmetric-log axis above |ln B| = 10 when some value exceeds 20).
    """
    import matplotlib.pyplot as plt

    import bayeslag.report.figures  # noqa: F401 -- selects the Agg backend

    cfg = tables.config
    if not cfg.get("injected_statistics"):
        raise ValueError("plot_fig4: the study has no injected statistics (its "
                         "--injected-statistics was empty)")
    ref = cfg["reference_model"]
    others = [m for m in cfg["models"] if m != ref]
    stat = _stat_of(cfg)
    groups = [g for g in ("AGN", "GRB", "all")
              if first_row(tables, injection="injected", statistics=stat, data=g, model=ref)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.0))
    for c, (key, label, lines) in enumerate((
            ("lr_significance", f"likelihood-ratio significance vs {ref} [σ]", _SIGMA_LINES),
            ("ln_B", f"ln B({ref} vs card) = ln Z$_{{{ref}}}$ − ln Z$_{{card}}$",
             _LNB_LINES))):
        ax = axes[c]
        top, bottom = 0.0, 0.0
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
                if math.isfinite(med):
                    top, bottom = max(top, med + eh), min(bottom, med - el)
            ax.errorbar(xs, ys, yerr=[lo, hi], ls="none", marker="os^"[g_i % 3], capsize=2,
                        label={"all": "all sources"}.get(g, f"{g} only"))
        for v, ls, text in lines:
            ax.axhline(v, color="C3", ls=ls, lw=0.9, label=text)
        ax.axhline(0, color="0.5", lw=0.8)
        if c == 1 and max(top, -bottom) > 20:
            from matplotlib.ticker import FixedLocator, ScalarFormatter

            ax.set_yscale("symlog", linthresh=10.0, linscale=2.0)
            lo, hi = min(-1.0, 1.3 * bottom), 1.4 * max(top, 6.0)
            ax.set_ylim(lo, hi)
            ticks = [t for t in (-500, -200, -100, -50, -20, -10, -5, -3, 0, 3, 5, 10, 20, 50,
                                 100, 200, 500, 1000) if lo <= t <= hi]
            ax.yaxis.set_major_locator(FixedLocator(ticks))
            ax.yaxis.set_major_formatter(ScalarFormatter())
            ax.yaxis.set_minor_locator(FixedLocator([]))
        ax.set_xticks(range(len(others)), others)
        ax.set_ylabel(label)
        ax.set_title(("I = 2, " if study_order(cfg) == 2 else "")
                     + ("paper: " if c == 0 else "Bayesian: ") + label.split(" = ")[0],
                     fontsize=10)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------------------------
# report: pieces


def _cell(x: Any, paper: bool = False) -> Any:
    """A check's number as shown (the paper's as given, this run's to 3 figures) or text."""
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return f"{x:g}" if paper else sig(x)
    return x


def _band_row(row: Mapping[str, Any], key: str) -> str:
    return band(row.get(f"{key}_median"), row.get(f"{key}_q16"), row.get(f"{key}_q84"))


def _stat_label(stat: str, cfg: Mapping[str, Any]) -> str:
    if stat == "standard":
        return "standard statistics (the observed numbers of events)"
    if stat == "boosted":
        return f"boosted statistics ({cfg.get('boost', 10):g}× the events)"
    return f"{stat} statistics"


def _data_label(data: str) -> str:
    return {"all": "all sources combined", "AGN": "AGN only", "GRB": "GRBs only"}.get(
        data, data)


def _table_md(tables: Any, injection: str, data: str, keys: Sequence[tuple[str, str]],
              skip: Sequence[str] = ()) -> list[str]:
    cfg = tables.config
    lines: list[str] = []
    stats = cfg["statistics"] if injection == "none" else cfg["injected_statistics"]
    for stat in stats:
        rows = []
        for m in cfg["models"]:
            if m in skip:
                continue
            row = first_row(tables, injection=injection, statistics=stat, data=data, model=m)
            if row is not None:
                rows.append([m, *(_band_row(row, k) for k, _ in keys)])
        if rows:
            lines += [f"{_stat_label(stat, cfg).capitalize()}, {_data_label(data)}:", "",
                      *table(["card", *(title for _, title in keys)], rows), ""]
    return lines


def _lambda_note(cfg: Mapping[str, Any]) -> str:
    if cfg.get("injected_lambda") is None:
        return (f"Λ = E_P with H0 = {cfg['H0']:g}; the paper's 36 s/TeV is the H0 = 70 "
                "value")
    if study_order(cfg) == 2:
        from bayeslag.physics import scale_from_lambda
        from bayeslag.study.config import ORDER_DEFAULTS

        scale = float(scale_from_lambda(abs(float(cfg["injected_lambda"])), 2, cfg["H0"]))
        default = ORDER_DEFAULTS[2]["injected_scale_GeV"]
        text = (f"Λ₂ = (H0 λ)^(-1/2) = {sig(scale)} GeV with H0 = {cfg['H0']:g}")
        if abs(scale / default - 1) < 1e-9:
            text += ("; the --order 2 default: of the order of the published quadratic limits "
                     "(0.26e11–1.3e11 GeV), as the paper's Λ = E_P is of the linear ones, and "
                     "several times the boosted combined 95 % limit on λ, so detectable (Λ₂ "
                     f"= E_P would be λ = {sig(_planck_lambda2(cfg['H0']))} s TeV⁻², "
                     "invisible)")
        return text
    return "set by --injected-lambda"


def _planck_lambda2(H0: float) -> float:
    from bayeslag.physics import lambda_planck

    return lambda_planck(2, H0)


def _prior_note(cfg: Mapping[str, Any], order: int | None) -> str:
    prior = cfg.get("prior", "default")
    if prior == "default":
        return ("per card the default uniform prior, ±4 × the λ that moves the "
                "highest-energy photons of the most constraining source by one window "
                "length (`bayeslag.numpyro_models.default_lambda_prior`)")
    w = float(prior)
    return prior_text({"dist": "uniform", "low": -w, "high": w}, order) + " for every card"


def _order(cfg: Mapping[str, Any]) -> int | None:
    from bayeslag.cards import load

    try:
        return int(load(cfg["models"][0]).order)
    except Exception:  # the unit only
        return None


def _approximate_caveat(cfg: Mapping[str, Any]) -> list[str]:
    from bayeslag.sources import load_source

    approx, exact = [], []
    for s in cfg["sources"]:
        try:
            card = load_source(s)
        except Exception:  # a card that no longer loads: say so
            approx.append(f"`{s}` (card not found now)")
            continue
        (approx if card.approximate else exact).append(f"{_source_label(s)} (`{s}`)")
    if not approx:
        return ["> **Source cards.** No source card of this run is flagged `approximate` "
                "(the note of each card says what it follows).", ""]
    text = (f"> **Caveat: approximate source cards.** {', '.join(approx)} "
            f"{'is an approximation' if len(approx) == 1 else 'are approximations'} of the "
            "paper's simulated sources (pulse shapes, spectra and backgrounds chosen to mimic "
            "the published observations, not fitted to them; each card's `note` says what it "
            "approximates)")
    if exact:
        text += (f"; {', '.join(exact)} {'is' if len(exact) == 1 else 'are'} not flagged "
                 "approximate (the note of each card says what it follows)")
    return [text + ". Numbers are therefore expected to differ from the paper's where the "
            "cards do, and a statement that does not agree below may say more about a card "
            "than about the method.", ""]


def _verdicts(checks: Sequence[Check], cfg: Mapping[str, Any]) -> list[str]:
    paper = [c for c in checks if c.get("paper_counterpart", True)]
    extra = [c for c in checks if not c.get("paper_counterpart", True)]
    lines = []
    if paper:
        ok = [c for c in paper if c["agrees"]]
        bad = [c for c in paper if c["agrees"] is False]
        na = [c for c in paper if c["agrees"] is None]
        text = f"**{len(ok)} of {len(paper)} statements of the paper agree with this run**"
        if bad:
            text += f"; {len(bad)} do not: " + "; ".join(
                f"{c['statement']} ({c['figure']})" for c in bad)
        if na:
            text += f"; {len(na)} could not be evaluated (the run lacks the data)"
        lines.append(text + ". Each is computed from the tables with the criterion shown "
                     "next to its figure.")
    elif study_order(cfg) == 2:
        lines.append("**None of the paper's statements applies at I = 2**: the paper analyses "
                     "only I = 1 (its Figs. 2–4); at I = 2 it defines JP2 and SpaM2 (eqs. JP2 "
                     "and NewJP2) and states no result. The checks below are this run's own, "
                     "for the same figures at I = 2, and the limits beside the published "
                     "quadratic ones.")
        if "grb190114c_magic" in cfg["sources"] and cfg.get("injected_model"):
            lines.append("**Caveat for the injected sets (Figs. 3–4):** GRB 190114C's template "
                         "starts abruptly, so at I = 2 and this lag its −2 ln L(μ) jumps "
                         "wherever a photon crosses the start; the study's C¹ interpolant in μ "
                         "smooths the jumps, and the 95 % intervals of GRB 190114C and of the "
                         "combinations that contain it cover the injected λ far less often "
                         "than 95 % (measured against the exact likelihood by "
                         "`benchmarks/order2_cliff.py`; numbers in the README, *The quadratic "
                         "order*). The no-lag limits of Fig. 2 and the published-limit table "
                         "are not affected.")
    else:
        lines.append(f"**None of the paper's statements applies to this run**: the paper's "
                     f"Figs. 3 and 4 concern JP-injected sets compared with JP, this run "
                     f"injects {cfg['injected_model']} and compares with "
                     f"{cfg['reference_model']}"
                     + ("" if cfg["statistics"] else ", and the no-lag study of Fig. 2 was "
                        "not run") + ".")
    if extra:
        held = sum(1 for c in extra if c["agrees"])
        lines.append(f"{len(extra)} further check{'s' if len(extra) != 1 else ''} of this "
                     f"run {'have' if len(extra) != 1 else 'has'} no counterpart in the paper "
                     f"(counted apart): {held} of {len(extra)} "
                     f"{'holds' if held == 1 else 'hold'}.")
    return [" ".join(lines), ""]


def _gev(x: float) -> str:
    """A published limit as given, two figures: ``6.4e10``."""
    return f"{x:.2g}".replace("e+", "e")


def _published_md(tables: Any) -> list[str]:
    """Order 2: Λ₂ per source and combined beside the published quadratic limits."""
    from bayeslag.sources import load_source

    cfg = tables.config
    stats = [s for s in ("standard", "boosted") if s in cfg["statistics"]]
    datas = [*cfg["sources"], *(["all"] if any(r["data"] == "all" for r in tables.rows)
                                else [])]
    keys = ("Lambda_subluminal_GeV", "Lambda_superluminal_GeV", "Lambda_bayes_subluminal_GeV")
    lines = []
    for stat in stats:
        rows = []
        for d in datas:
            pub = PUBLISHED_QUADRATIC_LIMITS.get(d)
            where = (_data_label(d) if d == "all"
                     else f"{_source_label(d)} (z = {load_source(d).redshift:g})")
            for m in cfg["models"]:
                row = first_row(tables, injection="none", statistics=stat, data=d, model=m)
                if row is None:
                    continue
                med = row.get("Lambda_subluminal_GeV_median", math.nan)
                rows.append([where, m, *(_band_row(row, k) for k in keys),
                             f"{_gev(pub['GeV'])} ({pub['who']})" if pub else "—",
                             sig(med / pub["GeV"]) if pub and m == "JP2" else "—"])
        if rows:
            lines += [f"**Λ₂ [GeV] per source and combined beside the published limits**, "
                      f"{_stat_label(stat, cfg)}:", "",
                      *table(["data", "card", "subluminal, frequentist",
                              "superluminal, frequentist", "subluminal, Bayesian 95 %",
                              "published (95 % CL, subluminal)", "JP2 ours / published"],
                             rows), ""]
    if lines:
        present = [(s, v) for s, v in PUBLISHED_QUADRATIC_LIMITS.items() if s in cfg["sources"]]
        if present:
            lines += ["Published limits (lower limits on the quadratic scale, 95 % CL, "
                      "subluminal):", "", *(
                          f"* {v['who']} ({_source_label(s)}): {v['reference']}; {v['what']}. "
                          f"Convention: {v['convention']}." for s, v in present), ""]
        lines += [
            "Convention: Δt = (I+1)/2 · (E_h^I − E_l^I) / Λ^I · κ(z) with the (I+1)/2 = 3/2 "
            "factor (PHYSICS.md, the paper's eq. DT2); the published papers write the "
            "quadratic delay with the same (1+n)/2 factor and the Jacob & Piran distance, so "
            "their E_QG,2 is our Λ₂ of JP2 as it stands (no conversion; their H0 of 70–71 "
            f"km/s/Mpc against our {cfg['H0']:g} moves Λ₂ ∝ H0^(-1/2) by ≈ 2 %, not "
            "corrected). Ours are medians over simulated realisations of cards that "
            "approximate the observations, theirs one limit from the observed data: "
            f"agreement within a factor {PUBLISHED_FACTOR:g} is what the cards allow "
            "(checked under Fig. 2). The paper's third order-2 candidate, the second-order "
            "terms of κ-Poincaré (eq. kappa2: A₂,₂ = 1/12, A₂,₀ = −1/(2a²)), is no card here: "
            "κ-Poincaré has a first-order term, so I = 2 is not its lowest order and the "
            "paper's delay formula (eq. DT2, one order I) does not apply to it; alone, the "
            "two terms would give Σ_m B_m (1+z)^m = (1/12 − 1/2)(1+z)² = −(5/12)(1+z)², "
            "i.e. −5/12 × JP2 (the same redshift shape as JP2, superluminal).", ""]
    return lines


def _headline(tables: Any, checks: Sequence[Check]) -> list[str]:
    cfg = tables.config
    ref, inj = cfg["reference_model"], cfg["injected_model"]
    order = _order(cfg)
    n = cfg["realizations"]
    lines = ["## Finding", ""]
    stats = [s for s in ("standard", "boosted") if s in cfg["statistics"]]
    has_all = any(r["data"] == "all" for r in tables.rows)
    order2 = order == 2
    unit = "GeV" if order2 else "EP"
    if stats:
        # the combination of all sources; a study without one shows each source
        datas = ["all"] if has_all else list(cfg["sources"])
        rows = []
        for m in cfg["models"]:
            for d in datas:
                cells = []
                for stat in stats:
                    row = first_row(tables, injection="none", statistics=stat, data=d, model=m)
                    for key in (f"Lambda_subluminal_{unit}", f"Lambda_bayes_subluminal_{unit}"):
                        cells.append("—" if row is None else _band_row(row, key))
                rows.append([m if has_all else f"{m}, {d}", *cells])
        header = ["card" if has_all else "card, source",
                  *(f"{s}: {k}" for s in stats for k in ("frequentist", "Bayesian 95 %"))]
        what = (f"**Combined lower limits on Λ** (subluminal; all {len(cfg['sources'])} "
                "sources, no injected lag)" if has_all else
                "**Lower limits on Λ per source** (subluminal, no injected lag; this study "
                "has no combination of sources)")
        if order2:
            lines += [f"{what.replace('Λ', 'Λ₂ (order I = 2)', 1)} in GeV, median [16–84 %] "
                      f"over {n} realisations:", "", *table(header, rows), ""]
            lines += _published_md(tables)
        else:
            lines += [f"{what} in units of the Planck energy E_P = 1.22 × 10¹⁹ GeV, median "
                      f"[16–84 %] over {n} realisations:", "", *table(header, rows), ""]
    else:
        lines += ["**No limits on Λ from this run:** the no-lag study (Fig. 2) was not run "
                  "(`--statistics` was empty).", ""]
    if cfg.get("injected_statistics") and has_all:
        stat = _stat_of(cfg)
        others = [m for m in cfg["models"] if m != ref]
        lnb, lr = [], []
        for m in others:
            row = first_row(tables, injection="injected", statistics=stat, data="all", model=m)
            if row is not None:
                lnb.append(f"{m} {sig(row['ln_B_median'])}")
                lr.append(f"{m} {sig(row['lr_significance_median'])}σ")
        lines += [f"**Discrimination against {ref}** on the {stat} {inj}-injected sets "
                  f"(λ = {sig(cfg['lambda_injected'], 4)} {lambda_unit(order)}), all sources, "
                  f"medians over {n} realisations: ln B({ref} vs card) = ln Z_{ref} − "
                  f"ln Z_card (positive favours {ref}): {', '.join(lnb)}; the paper's "
                  f"likelihood-ratio significance: {', '.join(lr)}.", ""]
    lines += _verdicts(checks, cfg)
    lines += _approximate_caveat(cfg)
    lines += [f"Numbers in brackets: `median [16 %, 84 %]` over the {n} realisations of a data "
              "set, i.e. the median of the per-realisation values and the range holding the "
              "central 68 % of them (their spread, not the error of the median). This run's "
              "numbers are given to three significant figures.", ""]
    return lines


def _timings_md(timings: Mapping[str, Any]) -> list[str]:
    if not timings:
        return ["The timings of this run were not recorded.", ""]
    rows: list[list[str]] = []
    labels = {"wall_grid_stage_s": "simulation + likelihood grids, wall time",
              "wall_analysis_stage_s": "cards: limits, posteriors, ln Z, wall time",
              "chunk_simulate_s": "simulation, summed over chunks",
              "chunk_grid_s": "likelihood grids, summed over chunks",
              "chunk_analysis_s": "cards, summed over chunks"}
    runs = list((timings.get("study_stages") or {}).get("runs") or [])
    if "study_s" in timings:
        rows.append(["study, wall time of the command that wrote this report",
                     duration(timings["study_s"])])
    total = 0.0
    notes = []
    for i, run in enumerate(runs, start=1):
        prefix = f"run {i}: " if len(runs) > 1 else "study: "
        what = ", ".join(x for x in (
            f"{run['executor']} executor" if "executor" in run else "",
            f"{run['grid_chunks']} grid and {run.get('analysis_chunks', 0)} analysis chunks "
            "computed" if "grid_chunks" in run else "",
            "did not finish" if run.get("complete") is False else "") if x)
        if what:
            notes.append(f"{prefix.removesuffix(': ')} {what}" if len(runs) > 1 else what)
        total += sum(float(run.get(k, 0.0)) for k in ("wall_grid_stage_s",
                                                      "wall_analysis_stage_s"))
        for key, label in labels.items():
            if key in run:
                rows.append([prefix + label, duration(run[key])])
        for key, v in run.items():
            if key.endswith("_s") and key not in labels and isinstance(v, (int, float)):
                rows.append([prefix + key.removesuffix("_s").replace("_", " "), duration(v)])
    for key, v in timings.items():
        if key not in ("study_s", "study_stages") and isinstance(v, (int, float)):
            label = {"figures_and_tables_s": "tables and figures"}.get(
                key, key.removesuffix("_s").replace("_", " "))
            rows.append([label, duration(v)])
    lines = [*table(["stage", "time"], rows), ""]
    text = ("Wall time is elapsed time; 'summed over chunks' adds the time of every chunk "
            "over the parallel workers, so it can exceed the wall time.")
    if notes:
        text += " " + "; ".join(notes).capitalize() + "."
    if len(runs) > 1 or (runs and "study_s" in timings
                         and total > 1.5 * float(timings["study_s"]) + 1.0):
        text += (f" The study took {duration(total)} of wall time over {len(runs)} "
                 f"run{'s' if len(runs) != 1 else ''}; the command that wrote this report "
                 "resumed it from the chunks the earlier runs had stored.")
    return [*lines, text, ""]


# ----------------------------------------------------------------------------------------------
# report


def paper_report_markdown(tables: Any, checks: Sequence[Check], figures: Mapping[str, str],
                          record: Mapping[str, Any], timings: Mapping[str, Any]) -> str:
    """The Markdown of the ``bayeslag reproduce`` report (``report.md``).

    The finding first (combined Λ limits in E_P, discrimination against the reference card,
    how many of the paper's statements agree — checks without a paper counterpart counted
    apart — and the approximate-card caveat), then the run's configuration, per figure its
    caption, image, the tables of medians [16–84 %] and the paper's statements with this
    run's values, then the timings (human-readable) and the provenance. Every table goes
    through :func:`bayeslag.report.markdown.table` (``|`` in a cell escaped).

    Parameters
    ----------
    tables : StudyTables
        The aggregated study tables (:mod:`bayeslag.study.tables`).
    checks : sequence of Check
        The paper's statements checked against the tables
        (:func:`bayeslag.report.paper_checks.paper_checks`).
    figures : mapping of str to str
        Figure stem (``fig1_kappa``, ``fig2_limits``, ...) → image file name, relative to the
        report. A stem left out was not drawn: its section says so (and why) instead of
        linking a missing image.
    record : mapping
        The provenance record (``command``, ``git_revision``, ``versions``, ...).
    timings : mapping
        Seconds per stage (``study_s``, ``study_stages`` = the study's ``timings.json``,
        ``figures_and_tables_s``, ...).

    Returns
    -------
    str
        The report, lines joined by newlines.
    """
    cfg = tables.config
    ref, inj = cfg["reference_model"], cfg["injected_model"]
    order = _order(cfg)
    unit = lambda_unit(order)
    inj_stats = list(cfg.get("injected_statistics") or [])
    stat = _stat_of(cfg) if inj_stats else ""
    lines = ["# bayeslag reproduce: the paper's simulation study (arXiv:2412.16048) and its "
             "Bayesian counterpart", ""]
    lines += _headline(tables, checks)
    command = record.get("command")
    lines += [
        "## This run", "",
        f"Command: {code(command) if command else '(not recorded)'}  ",
        f"Revision {record.get('git_revision') or '(not recorded)'}; {cfg['realizations']} "
        f"realisations per source and statistics; seed {cfg['seed']}; chunk size "
        f"{cfg['chunk_size']}; sources {', '.join(cfg['sources'])}; cards "
        f"{', '.join(cfg['models'])}; reference card {ref}; H0 = {cfg['H0']:g} km/s/Mpc, "
        f"Ωm = {cfg['Om0']:g}; no-lag statistics: "
        f"{', '.join(cfg['statistics']) or 'none (not run)'}; injected: "
        + (f"{', '.join(inj_stats)} sets with the {inj} lag λ = "
           f"{sig(cfg['lambda_injected'], 6)} {unit} ({_lambda_note(cfg)})" if inj_stats
           else "none (not run)")
        + f"; λ prior: {_prior_note(cfg, order)}.", ""]
    order2 = order == 2
    if order2:
        fig2_caption = (
            "Lower limits on Λ₂ (order I = 2; subluminal, from the upper limit on λ "
            f"[{unit}]) in GeV without injected lag, per card: median over realisations with "
            "the 16–84 % range as error bars, for each source at its redshift (log scale) "
            "and, in the narrow panels marked 'all sources combined', for the combination of "
            "all sources. Left the frequentist limits (L(λ_lim) = L_min + 3.84, the paper's "
            "method at I = 2), right the Bayesian 95 % posterior quantile. Top row standard, "
            "bottom row boosted statistics; open stars: the published quadratic limits for "
            "the same sources (table under Finding).")
        fig2_keys = [("Lambda_subluminal_GeV", "Λ₂ freq. [GeV]"),
                     ("Lambda_bayes_subluminal_GeV", "Λ₂ Bayes [GeV]"),
                     ("Lambda_superluminal_GeV", "Λ₂ freq. superluminal [GeV]")]
    else:
        fig2_caption = (
            "Lower limits on Λ (subluminal, from the upper limit on λ) without injected lag, "
            "per card: median over realisations with the 16–84 % range as error bars, for "
            "each source at its redshift (log scale) and, in the narrow panels marked 'all "
            "sources combined', for the combination of all sources (which has no redshift). "
            "Left the paper's frequentist limits (L(λ_lim) = L_min + 3.84), right the "
            "Bayesian 95 % posterior quantile. Top row standard, bottom row boosted "
            "statistics; dotted line Λ = E_P.")
        fig2_keys = [("Lambda_subluminal_EP", "Λ freq. [E_P]"),
                     ("Lambda_bayes_subluminal_EP", "Λ Bayes [E_P]"),
                     ("Lambda_superluminal_EP", "Λ freq. superluminal [E_P]")]
    sections = [
        ("Fig. 1", "fig1_kappa", "κ_*(z) of the cards (paper Fig. 1): the light-distance "
         "function that multiplies λ in the lag of each card.", None, None),
        ("Fig. 2", "fig2_limits", fig2_caption, ("none", fig2_keys),
         None if cfg["statistics"] else "the no-lag study was not run (`--statistics` was "
         "empty), so there are no limits to show."),
        ("Fig. 3", "fig3_injected",
         ("Order I = 2: " if order2 else "")
         + f"λ reconstructed by each card from the {stat} sets with the {inj} lag "
         f"(λ = {sig(cfg['lambda_injected'], 4)} {unit}), all sources combined: the "
         "frequentist λ_min (filled) and the posterior median (open), median over "
         f"realisations with the 16–84 % range. Dashed line: the injected λ; grey: λ = 0.",
         ("injected", [("lambda_min", "λ_min"), ("post_median", "posterior median"),
                       ("lambda_lim_low", "λ_lim,low"), ("lambda_lim_high", "λ_lim,high")]),
         None if inj_stats else "the injected study was not run (`--injected-statistics` "
         "was empty)."),
        ("Fig. 4", "fig4_discrimination",
         ("Order I = 2: " if order2 else "")
         + f"Discrimination of each card against {ref} on the {stat} {inj}-injected sets, for "
         "AGN only, GRBs only and all sources. Left the paper's likelihood-ratio "
         f"significance sign(Δ)√|Δ| with Δ = L_card(λ_min) − L_{ref}(λ_min) in −2 ln L "
         "(reference lines: dashed 3σ, solid 5σ); right the Bayes factor "
         f"ln B({ref} vs card) = ln Z_{ref} − ln Z_card by exact quadrature, positive "
         f"favouring {ref} (reference lines: dashed ln B = 3 'strong', solid ln B = 5 'very "
         "strong' evidence on the Kass & Raftery 1995 scale of "
         "`bayeslag.evidence.jeffreys_reading`; the axis turns logarithmic above 10 when "
         "values exceed 20).",
         ("injected", [("lr_significance", "LR significance [σ]"),
                       ("ln_B", f"ln B({ref} vs card)")]),
         None if inj_stats else "the injected study was not run (`--injected-statistics` "
         "was empty)."),
    ]
    for fig, stem, caption, tab, not_run in sections:
        lines += [f"## {fig}", ""]
        if not_run is not None:
            lines += [f"Not drawn: {not_run}", ""]
            continue
        lines += [caption, ""]
        if stem in figures:
            lines += [f"![{fig}]({figures[stem]})", ""]
        else:
            lines += ["(The figure was not written for this report.)", ""]
        if tab is not None:
            injection, keys = tab
            datas = ["all"] if fig != "Fig. 4" else ["AGN", "GRB", "all"]
            for d in datas:
                if any(r["data"] == d for r in tables.rows):
                    lines += _table_md(tables, injection, d, keys,
                                       skip=(ref,) if fig == "Fig. 4" else ())
        cs = [c for c in checks if c["figure"].startswith(fig)]
        if cs:
            rows = []
            for c in cs:
                mark = "n/a" if c["agrees"] is None else ("yes" if c["agrees"] else "**no**")
                expected = _cell(c["paper"], paper=True)
                if not c.get("paper_counterpart", True) and expected != "—":
                    expected = f"none (expected: {expected})"
                rows.append([c["statement"], expected, _cell(c["ours"]), c["criterion"],
                             mark])
            lines += [*table(["statement (the paper's words unless marked)", "paper",
                              "this run", "criterion", "agrees"], rows), ""]
    lines += ["## Timings", "", *_timings_md(timings),
              "## Provenance", "", "Package versions: " + (", ".join(
                  f"{k} {v}" for k, v in (record.get("versions") or {}).items())
                  or "(not recorded)"), "",
              "Tables: `tables/study_summary.csv`, `tables/study_summary.json`, "
              "`tables/checks.json`; configuration: `provenance.json`. This report and "
              "Figs. 2–4 can be written again from the stored tables, without recomputing "
              "the study: `python -m bayeslag.report.paper DIR`.", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# re-rendering a results folder from its stored tables


def load_tables(folder: str | Path) -> Any:
    """The stored study tables of a ``bayeslag reproduce`` results folder.

    Reads ``tables/study_summary.json`` (rows, configuration, κ; null as NaN) and, where
    present, ``tables/study_per_realization.npz``. ``folder`` may also be the ``tables``
    folder itself.

    Returns
    -------
    StudyTables

    Raises
    ------
    FileNotFoundError
        No ``study_summary.json`` there.
    ValueError
        The file lacks ``config`` or ``rows``.
    """
    import numpy as np

    from bayeslag.study.tables import StudyTables

    folder = Path(folder)
    tdir = folder / "tables" if (folder / "tables").is_dir() else folder
    path = tdir / "study_summary.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: {folder} is not a results folder of "
                                "bayeslag reproduce (no tables/study_summary.json)")
    doc = json.loads(path.read_text(encoding="utf-8"))
    missing = [k for k in ("config", "rows") if k not in doc]
    if missing:
        raise ValueError(f"{path}: missing {', '.join(missing)}: not a study summary")
    rows = [{k: (math.nan if v is None else v) for k, v in r.items()} for r in doc["rows"]]
    per: dict[str, Any] = {}
    npz = tdir / "study_per_realization.npz"
    if npz.is_file():
        with np.load(npz, allow_pickle=False) as f:
            per = {k: np.asarray(f[k]) for k in f.files}
    return StudyTables(config=dict(doc["config"]), rows=rows, per_realization=per,
                       kappa=dict(doc.get("kappa_star") or {}))


def stored_timings(folder: str | Path) -> dict[str, Any]:
    """The timings of a results folder's run, from what it stored.

    ``tables/timings.json`` where it exists; else the JSON block under "## Timings" of a
    report written before reports had a timings table; else only the study's
    ``study/timings.json`` (as ``study_stages``). Empty when none is there.
    """
    folder = Path(folder)
    path = folder / "tables" / "timings.json"
    if path.is_file():
        return json.loads(path.read_text(encoding="utf-8"))
    report = folder / "report.md"
    if report.is_file():
        m = re.search(r"^## Timings\s*\n+```[^\n]*\n(.*?)\n```", report.read_text(
            encoding="utf-8"), flags=re.S | re.M)
        if m:
            try:
                return json.loads(m.group(1))
            except json.JSONDecodeError:
                pass
    study = folder / "study" / "timings.json"
    if study.is_file():
        return {"study_stages": json.loads(study.read_text(encoding="utf-8"))}
    return {}


def rerender_report(folder: str | Path, *, draw: bool = True) -> list[Path]:
    """Write a ``bayeslag reproduce`` folder's report again from its stored tables.

    Re-evaluates the paper's statements on ``tables/study_summary.json`` (writing
    ``tables/checks.json``), redraws Figs. 2–4 (``draw``; those the study has data for; Fig. 1
    is drawn only where it is missing), keeps the timings it finds (:func:`stored_timings`,
    then saved as ``tables/timings.json``) and the provenance record, and writes
    ``report.md`` and ``report.html``. Nothing of the study is recomputed.

    Returns
    -------
    list of Path
        The files written.
    """
    from bayeslag._internal.jsonio import atomic_write_text
    from bayeslag.report.html import write_report
    from bayeslag.report.paper_checks import paper_checks

    folder = Path(folder)
    tables = load_tables(folder)
    cfg = tables.config
    timings = stored_timings(folder)
    written: list[Path] = []
    checks = paper_checks(tables)
    written.append(atomic_write_text(folder / "tables" / "checks.json",
                                     json.dumps(checks, indent=1, default=str) + "\n"))
    if timings:
        written.append(atomic_write_text(folder / "tables" / "timings.json",
                                         json.dumps(timings, indent=1) + "\n"))
    figures: dict[str, str] = {}
    for stem, fn, needs in (("fig2_limits", plot_fig2, "statistics"),
                            ("fig3_injected", plot_fig3, "injected_statistics"),
                            ("fig4_discrimination", plot_fig4, "injected_statistics")):
        if not cfg.get(needs):
            continue
        if draw:
            paths = fn(tables, folder / stem)
            written += paths
            figures[stem] = Path(paths[0]).name
        elif (folder / f"{stem}.png").is_file():
            figures[stem] = f"{stem}.png"
    if not (folder / "fig1_kappa.png").is_file():
        from bayeslag.cards import PAPER_MODELS
        from bayeslag.physics import Cosmology
        from bayeslag.report.figures import plot_kappa

        models = [m for m in cfg["models"] if m in PAPER_MODELS] or list(cfg["models"])
        written += plot_kappa(folder / "fig1_kappa", models=models,
                              cosmo=Cosmology.flat(cfg["H0"], cfg["Om0"]))
    figures["fig1_kappa"] = "fig1_kappa.png"
    prov = folder / "provenance.json"
    record = json.loads(prov.read_text(encoding="utf-8")) if prov.is_file() else {}
    md = paper_report_markdown(tables, checks, figures, record, timings)
    written += list(write_report(folder, md, "bayeslag reproduce"))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bayeslag.report.paper DIR [DIR ...]``: :func:`rerender_report` each folder."""
    args = list(sys.argv[1:] if argv is None else argv)
    draw = "--no-figures" not in args
    folders = [a for a in args if a != "--no-figures"]
    if not folders or any(a.startswith("-") for a in folders):
        print("usage: python -m bayeslag.report.paper [--no-figures] DIR [DIR ...]  (results "
              "folders of bayeslag reproduce)", file=sys.stderr)
        return 2
    for f in folders:
        try:
            paths = rerender_report(f, draw=draw)
        except (FileNotFoundError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(f"{f}: wrote {', '.join(str(Path(p).name) for p in paths)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
