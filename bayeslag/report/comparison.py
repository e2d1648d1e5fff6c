"""The comparison report of ``bayeslag compare``: Markdown, HTML, tables and plots.

:func:`write_comparison_report` writes, for a :class:`bayeslag.compare.Comparison`, the ln Z
table per estimator, the ln B matrix, the Kass–Raftery reading, ln B per source, the prior
sensitivity, the Savage–Dickey cross-check and the plots of ln B and of the λ posteriors, with
the same numbers as JSON and CSV and the provenance record.

One sign convention throughout the report: ln B(A vs B) = ln Z_A − ln Z_B, every column and
the matrix labelled with its A and B. Where ln B between cards on one source is only the
Occam factor ln(|κ_card|/|κ_ref|) of the common λ prior (:func:`occam_factors`), or a
posterior is piled against a prior edge (:func:`prior_edge_flags`), the report says so next
to the number and in a "Read this first" section; priors are printed as formulas
(:func:`bayeslag.report.markdown.prior_text`).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bayeslag._internal.jsonio import (
    atomic_open,
    atomic_path,
    atomic_write_text,
    to_plain,
    write_provenance,
)
from bayeslag.compare import Comparison, full_json, result_json
from bayeslag.report.html import markdown_to_html
from bayeslag.report.markdown import MINUS, duration, prior_text, sig, table

__all__ = ["occam_factors", "prior_edge_flags", "reading", "write_comparison_report"]


def _order(names: Sequence[str]) -> int | None:
    from bayeslag.cards import load

    for n in names:
        if _is_nolag(n):
            continue
        try:
            return int(load(n).order)
        except Exception:  # the unit only
            return None
    return None


def _is_nolag(name: str) -> bool:
    return str(name).strip().lower() in ("nolag", "no-lag", "none")


def reading(ln_b: float, a: str, b: str) -> str:
    """The Kass & Raftery (1995) reading of ln B(a vs b), as a phrase.

    |ln B| < 1 "not worth more than a bare mention", 1–3 "positive", 3–5 "strong", > 5 "very
    strong" evidence, for ``a`` when ln B > 0, else for ``b`` (the scale of
    :func:`bayeslag.evidence.jeffreys_reading`, their 2 ln B halved).
    """
    x = float(ln_b)
    if not math.isfinite(x):
        return "—"
    fav = a if x > 0 else b
    mag = abs(x)
    if mag < 1:
        return f"evidence for {fav} not worth more than a bare mention"
    label = "positive" if mag < 3 else "strong" if mag < 5 else "very strong"
    return f"{label} evidence for {fav}"


def _kappas(result: Comparison, source: str) -> dict[str, float]:
    """|κ_*(z)| of every card (not the no-lag model) at one source's redshift; {} if unknown."""
    from bayeslag.cards import load
    from bayeslag.physics import Cosmology, kappa_star
    from bayeslag.sources import load_source

    cfg = result.config
    try:
        z = float(load_source(source).redshift)
        cosmo = Cosmology.flat(cfg.get("H0", 73.0), cfg.get("Om0", 0.315))
        return {n: abs(float(kappa_star(z, load(n), None, cosmo))) for n in result.models
                if not _is_nolag(n)}
    except Exception:  # a card or source that no longer loads: no Occam check
        return {}


def occam_factors(result: Comparison, source: str | None = None) -> dict[str, dict[str, Any]]:
    """Where ln B between two cards is only the Occam factor of their common λ prior.

    On one source the likelihood depends on λ only through μ = λ κ_*(z), so under one λ prior
    (uniform or normal) wide enough to hold it, Z_card ≈ π(0) ∫ L(μ) dμ / |κ_card| and
    ln B(ref vs card) → ln(|κ_card| / |κ_ref|) whatever the data
    (:func:`bayeslag.compare.single_source_notes`). For each card against the reference:
    that value (``occam``), the computed ln B(ref vs card) (``ln_b``, its ``error``), their
    difference and ``flagged`` = |ln B − occam| ≤ ``tolerance`` = max(3 × error, 0.1).

    ``source`` None: the combined data set, only when it is one source. Empty when it does
    not apply (several sources, a reference without κ, a prior that is no density in λ).
    """
    kind = str((result.config.get("lambda_prior") or {}).get("dist", ""))
    if kind not in ("uniform", "normal", "truncated_normal"):
        return {}
    ref = result.reference
    if source is None:
        if len(result.sources) != 1:
            return {}
        source = result.sources[0]
    kap = _kappas(result, source)
    if ref not in kap or kap[ref] == 0.0:
        return {}
    out = {}
    for m in result.models:
        if m == ref or m not in kap or kap[m] == 0.0:
            continue
        if source == result.sources[0] and len(result.sources) == 1:
            lnb, err = result.log_bayes_factor(ref, m)
        else:
            row = result.per_source.get(source, {})
            if ref not in row or m not in row:
                continue
            lnb = float(row[ref].log_evidence) - float(row[m].log_evidence)
            err = math.hypot(float(row[ref].log_evidence_error or 0.0),
                             float(row[m].log_evidence_error or 0.0))
        occ = math.log(kap[m] / kap[ref])
        tol = max(3.0 * err, 0.1)
        out[m] = {"occam": occ, "ln_b": lnb, "error": err, "difference": lnb - occ,
                  "tolerance": tol, "flagged": abs(lnb - occ) <= tol}
    return out


def prior_edge_flags(result: Comparison) -> dict[str, list[str]]:
    """Cards whose λ posterior is piled against an edge of a bounded λ prior.

    Flagged when the posterior reaches within 1 % of the prior's width of a hard bound with
    a density there ≥ 10 % of its maximum: the prior then cuts the posterior off, and ln Z
    (and every ln B with it) depends on where the bound was put. Returns model → the edges
    ("lower edge λ = −124", ...).
    """
    import numpy as np

    p = result.config.get("lambda_prior") or {}
    lo, hi = p.get("low"), p.get("high")
    if p.get("dist") not in ("uniform", "truncated_normal") or lo is None or hi is None:
        return {}
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        return {}
    width = hi - lo
    out: dict[str, list[str]] = {}
    for name, (x, dens) in result.posteriors.items():
        x, dens = np.asarray(x, dtype=np.float64), np.asarray(dens, dtype=np.float64)
        if x.size < 2 or not np.isfinite(dens).any() or np.nanmax(dens) <= 0:
            continue
        top = float(np.nanmax(dens))
        found = []
        if abs(x[0] - lo) <= 0.01 * width and dens[0] >= 0.1 * top:
            found.append(f"lower edge λ = {_num(lo)}")
        if abs(x[-1] - hi) <= 0.01 * width and dens[-1] >= 0.1 * top:
            found.append(f"upper edge λ = {_num(hi)}")
        if found:
            out[name] = found
    return out


def _num(v: float) -> str:
    return f"{v:g}".replace("-", MINUS)


def _pm(value: Any, error: Any, digits: int = 3) -> str:
    if value is None:
        return "—"
    if error is None or not math.isfinite(float(error)):
        return sig(value, digits + 1)
    return f"{sig(value, digits + 1)} ± {sig(error, 2)}"


_SD_LABELS = {
    "log_bayes_factor_nolag_vs_model_quadrature": "ln B(nolag vs card), quadrature",
    "log_bayes_factor_nolag_vs_model_kde": "ln B(nolag vs card), KDE of the NUTS draws",
    "error_kde": "error of the KDE value",
    "log_posterior_density_at_0": "ln p(λ = 0 | D)",
    "log_prior_density_at_0": "ln π(λ = 0)",
}


def _markdown(result: Comparison, full: Mapping[str, Any], images: Mapping[str, str]) -> str:
    ref = result.reference
    cfg = full["config"]
    order = _order(result.models)
    prior = prior_text(cfg["lambda_prior"], order) if cfg.get("lambda_prior") else "—"
    occam = occam_factors(result)
    edges = prior_edge_flags(result)
    lines = [f"# Model comparison: {', '.join(result.models)}", "",
             f"Sources: {', '.join(result.sources)}. Reference model: **{ref}**. λ prior, the "
             f"same for every card: {prior}.", "",
             "Sign convention, everywhere in this report: **ln B(A vs B) = ln Z_A − ln Z_B**, "
             "positive when the data favour A; every table says which model is A. "
             "(In `evidence.json`, `evidence.csv` and `prior_sensitivity.csv` the column "
             "`log_bayes_factor_vs_reference` is ln B(model vs reference) = ln Z_model − "
             f"ln Z_{ref}, the opposite orientation of the 'vs {ref}' columns here.)", ""]
    flagged = {m: o for m, o in occam.items() if o["flagged"]}
    warn = []
    if flagged:
        src = result.sources[0]
        warn.append(
            f"**One source ({src}): ln B between cards is the prior's Occam factor here.** "
            "The likelihood depends on λ only through λκ_*(z), so under one λ prior "
            f"ln B({ref} vs card) tends to ln(|κ_card|/|κ_{ref}|) whatever the data. This "
            "run's values equal it within max(3 × their error, 0.1): "
            + "; ".join(f"{m}: ln B({ref} vs {m}) = {sig(o['ln_b'])} against "
                        f"ln(|κ_{m}|/|κ_{ref}|) = {sig(o['occam'])}" for m, o in flagged.items())
            + ". These Bayes factors measure how the common prior maps onto λκ, not which "
            "card the data favour: compare cards on sources at several redshifts.")
    elif occam:
        warn.append(
            f"**One source ({result.sources[0]}).** Under one λ prior the Bayes factors "
            f"between cards tend to ln B({ref} vs card) = ln(|κ_card|/|κ_{ref}|) whatever "
            "the data (the likelihood depends on λ only through λκ_*(z)); this run's values "
            "differ from that by more than max(3 × their error, 0.1), so the data do "
            "contribute: " + "; ".join(
                f"{m}: {sig(o['ln_b'])} against {sig(o['occam'])}" for m, o in occam.items())
            + ".")
    if edges:
        warn.append("**Posterior piled at a prior edge:** " + "; ".join(
            f"{m} ({', '.join(e)})" for m, e in edges.items())
            + ". The prior cuts the posterior off there, so ln Z and every Bayes factor of "
            "these cards depend on where the bound was put: widen the prior.")
    if warn:
        lines += ["## Read this first", "", *(f"- {w}" for w in warn), ""]
    methods = ["exact", *result.methods]
    rows = []
    for name in result.models:
        cells = []
        for method in methods:
            r = result.evidence.get((name, method))
            cells.append("" if r is None else _pm(float(r.log_evidence),
                                                  r.log_evidence_error, 5))
        rows.append([name, *cells])
    lines += ["## ln Z per estimator (combined data set)", "", *table(["model", *methods], rows),
              ""]
    matrix = full["log_bayes_factor_matrix"]
    rows = [[f"**{a}**", *(_pm(matrix[a][b]["log_bayes_factor"], matrix[a][b]["error"])
                           if a != b else "0" for b in result.models)]
            for a in result.models]
    lines += ["## ln B matrix", "",
              "Entry in row A, column B: ln B(A vs B) = ln Z_A − ln Z_B (positive favours the "
              "row's model), each model by its first estimator of quadrature, bridge, nested ("
              + ", ".join(f"{m}: {full['matrix_methods'][m]}" for m in result.models) + ").",
              "", *table(["A \\ B", *result.models], rows), ""]
    rows = []
    for r in full["readings"]:
        m = r["favoured_vs"]
        lnb = r["log_bayes_factor_reference_vs_model"]
        text = reading(lnb, ref, m)
        if m in flagged:
            text += (f", but this is the prior's Occam factor ln(|κ_{m}|/|κ_{ref}|) = "
                     f"{sig(flagged[m]['occam'])}, not evidence from the data")
        if m in edges or ref in edges:
            text += "; a posterior is piled at a prior edge (see above)"
        rows.append([f"{ref} vs {m}", _pm(lnb, r["error"]), text,
                     sig(r["equivalent_significance_sigma"])])
    lines += ["## Reading (Kass & Raftery 1995 scale; a convention, not a probability)", "",
              "|ln B| < 1: not worth more than a bare mention; 1–3 positive; 3–5 strong; > 5 "
              "very strong evidence. The equivalent significance is the Sellke, Bayarri & "
              "Berger (2001) calibration (`bayeslag.evidence.equivalent_significance`).", "",
              *table(["comparison (A vs B)", "ln B(A vs B)", "reading",
                      "equivalent significance [σ]"], rows), ""]
    if result.per_source:
        others = [m for m in result.models if m != ref]
        rows, marked = [], False
        for src, row in result.per_source.items():
            if ref not in row:
                continue
            occ = occam_factors(result, src)
            cells = []
            for m in others:
                if m not in row:
                    cells.append("")
                    continue
                v = float(row[ref].log_evidence) - float(row[m].log_evidence)
                cell = sig(v)
                if occ.get(m, {}).get("flagged"):
                    cell += " (Occam)"
                    marked = True
                cells.append(cell)
            rows.append([src, *cells])
        lines += ["## ln B per source (quadrature)", "",
                  *table(["source", *(f"ln B({ref} vs {m})" for m in others)], rows), ""]
        if marked:
            lines += ["(Occam): within max(3 × error, 0.1) of ln(|κ_card|/|κ_"
                      f"{ref}|) at that source's redshift, the value a common λ prior gives "
                      "one source whatever its data (see the sign convention above).", ""]
    rows = []
    for row in result.sensitivity:
        m = row["model"]
        lnb = None if m == ref else -float(row["log_bayes_factor_vs_reference"])
        text = "" if lnb is None else reading(lnb, ref, m)
        kind = str(row["prior"]).split("(")[0].strip()
        if lnb is not None and m in occam and kind in ("uniform", "normal",
                                                       "truncated_normal"):
            tol = max(3.0 * float(row.get("log_bayes_factor_error") or 0.0), 0.1)
            if abs(lnb - occam[m]["occam"]) <= tol:
                text += ", but only the prior's Occam factor (see above)"
        rows.append([prior_text(row["prior"], order), m, row["method"],
                     _pm(row["log_evidence"], row["log_evidence_error"], 5),
                     "0" if lnb is None else _pm(lnb, row.get("log_bayes_factor_error")),
                     text])
    lines += ["## Prior sensitivity", "",
              *table(["prior", "model", "method", "ln Z", f"ln B({ref} vs model)", "reading"],
                     rows)]
    changed = [m for m, c in full["conclusion_changes_with_prior"].items() if c]
    lines += ["", ("The reading changes with the prior for: " + ", ".join(changed) + "."
                   if changed else "The reading does not change between these priors.")]
    if result.savage_dickey:
        keys = sorted({k for d in result.savage_dickey.values() for k in d},
                      key=lambda k: (list(_SD_LABELS).index(k) if k in _SD_LABELS else 99, k))
        rows = [[name, *(sig(d.get(k), 4) if d.get(k) is not None else "—" for k in keys)]
                for name, d in result.savage_dickey.items()]
        lines += ["", "## Savage–Dickey cross-check (λ = 0 against λ ≠ 0)", "",
                  "ln B(nolag vs card) = ln p(λ = 0 | D) − ln π(λ = 0): the posterior density "
                  "of λ at 0 over its prior density, by quadrature and from a KDE of the NUTS "
                  "draws.", "",
                  *table(["card", *(_SD_LABELS.get(k, k) for k in keys)], rows)]
    notes = [n for n in cfg.get("notes") or []
             if not (occam and str(n).startswith("one source"))]  # said above, in one sign
    if notes:
        lines += ["", "## Notes", "", *(f"- {n}." if not n.endswith(".") else f"- {n}"
                                        for n in notes)]
    lines += ["", "## Figures", ""]
    for label, path in images.items():
        lines += [f"![{label}]({path})", ""]
    timings = cfg.get("timings_s") or {}
    lines += ["## Timings and provenance", ""]
    if timings:
        lines += [*table(["step", "time"], [[k, duration(v)] for k, v in timings.items()]), ""]
    lines += ["Configuration, versions and revision: `provenance.json`; every number: "
              "`comparison.json`.", ""]
    return "\n".join(lines)


def _plots(result: Comparison, out: Path) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    images = {}
    others = result.models[1:]
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    methods = ("exact", *result.methods)
    avail = {name: [m for m in methods if (name, m) in result.evidence] for name in others}
    width = 0.8 / max(max((len(v) for v in avail.values()), default=1), 1)
    labelled: set[str] = set()
    for i, name in enumerate(others):
        for k, method in enumerate(avail[name]):
            res = result.evidence[(name, method)]
            ref = result.evidence.get((result.reference, method)) or result.evidence[
                (result.reference, result.best_method(result.reference))]
            x = i + (k - (len(avail[name]) - 1) / 2) * width
            ax.bar([x], [float(ref.log_evidence) - float(res.log_evidence)], width=width,
                   yerr=[math.hypot(float(ref.log_evidence_error or 0.0),
                                    float(res.log_evidence_error or 0.0))],
                   color=f"C{methods.index(method)}", capsize=2,
                   label=None if method in labelled else method)
            labelled.add(method)
    occ = occam_factors(result)
    first = True
    for i, name in enumerate(others):
        if name in occ:
            ax.plot([i], [occ[name]["occam"]], ls="none", marker="D", ms=7, mfc="white",
                    zorder=5, color="C3", label=(f"prior alone: ln(|κ_card|/|κ_{result.reference}|)"
                                       if first else None))
            first = False
    for level in (1.0, 3.0, 5.0):
        ax.axhline(level, color="0.6", lw=0.7, ls="--")
        ax.axhline(-level, color="0.6", lw=0.7, ls="--")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(range(len(others)), others)
    ax.set_ylabel(f"ln B({result.reference} vs model)")
    ax.set_title(f"ln B({result.reference} vs model) = ln Z$_{{{result.reference}}}$ − "
                 "ln Z$_{model}$ (dashed: |ln B| = 1, 3, 5)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(out / "log_bayes_factors.png") as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    images["ln B of the reference against each model"] = "log_bayes_factors.png"
    if result.posteriors:
        fig, ax = plt.subplots(figsize=(6.5, 3.6))
        for name, (x, y) in result.posteriors.items():
            ax.plot(x, y, label=name)
        ax.set_xlabel("λ [s TeV$^{-I}$]")
        ax.set_ylabel("posterior density")
        ax.set_title("Posterior of λ under each card")
        ax.legend(fontsize=8)
        fig.tight_layout()
        with atomic_path(out / "lambda_posteriors.png") as tmp:
            fig.savefig(tmp, dpi=120, format="png")
        plt.close(fig)
        images["posterior of λ under each card"] = "lambda_posteriors.png"
    return images


def write_comparison_report(result: Comparison, out_dir: str | Path,
                 command: Sequence[str] | None = None) -> dict[str, Path]:
    """Write the comparison report and its tables, plots and provenance into ``out_dir``.

    The files are ``report.md``, ``report.html``, ``comparison.json`` (everything),
    ``evidence.json`` (the ``--json`` object), ``evidence.csv``, ``prior_sensitivity.csv``, the
    plots and ``provenance.json``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    full = full_json(result)
    images = _plots(result, out)
    paths = {"comparison": out / "comparison.json", "evidence": out / "evidence.json",
             "markdown": out / "report.md", "html": out / "report.html",
             "evidence_csv": out / "evidence.csv", "sensitivity_csv": out / "prior_sensitivity.csv",
             "provenance": out / "provenance.json"}
    atomic_write_text(paths["comparison"], json.dumps(full, indent=2, default=to_plain) + "\n")
    atomic_write_text(paths["evidence"], json.dumps(result_json(result), indent=2) + "\n")
    with atomic_open(paths["evidence_csv"], "w") as f:
        w = csv.DictWriter(f, fieldnames=["model", "method", "log_evidence",
                                          "log_evidence_error", "log_bayes_factor_vs_reference"])
        w.writeheader()
        w.writerows(result_json(result)["results"])
    with atomic_open(paths["sensitivity_csv"], "w") as f:
        w = csv.DictWriter(f, fieldnames=list(result.sensitivity[0]) if result.sensitivity
                           else ["prior"])
        w.writeheader()
        w.writerows(result.sensitivity)
    md = _markdown(result, full, images)
    atomic_write_text(paths["markdown"], md)
    atomic_write_text(paths["html"],
                      markdown_to_html(md, f"bayeslag compare: {', '.join(result.models)}"))
    write_provenance(paths["provenance"], list(command) if command is not None else None,
                     to_plain(result.config))
    for label, name in images.items():
        paths[label] = out / name
    return paths
