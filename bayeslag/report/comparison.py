"""The comparison report of ``bayeslag compare``: Markdown, HTML, tables and plots.

:func:`write_comparison_report` writes, for a :class:`bayeslag.compare.Comparison`, the ln Z
table per estimator, the ln B matrix, the Kass–Raftery reading, ln B per source, the prior
sensitivity, the Savage–Dickey cross-check and the plots of ln B and of the λ posteriors, with
the same numbers as JSON and CSV and the provenance record.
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

__all__ = ["write_comparison_report"]


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        return f"{x:.{digits}f}" if abs(x) < 1e5 else f"{x:.4g}"
    return str(x)


def _markdown(result: Comparison, full: Mapping[str, Any], images: Mapping[str, str]) -> str:
    ref = result.reference
    lines = [f"# Model comparison: {', '.join(result.models)}", "",
             f"Sources: {', '.join(result.sources)}. Reference model: **{ref}**. "
             f"λ prior: {full['config']['lambda_prior']}.", "",
             "## ln Z per estimator (combined data set)", "",
             "| model | " + " | ".join(["exact", *result.methods]) + " |",
             "|---|" + "---|" * (len(result.methods) + 1)]
    for name in result.models:
        cells = []
        for method in ("exact", *result.methods):
            r = result.evidence.get((name, method))
            cells.append("" if r is None else
                         f"{_fmt(float(r.log_evidence))} ± {_fmt(float(r.log_evidence_error))}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "## ln B matrix (row vs column; each model's first estimator of quadrature, "
              "bridge, nested)", "", "| ln B | " + " | ".join(result.models) + " |",
              "|---|" + "---|" * len(result.models)]
    for a in result.models:
        cells = [f"{_fmt(full['log_bayes_factor_matrix'][a][b]['log_bayes_factor'], 2)} ± "
                 f"{_fmt(full['log_bayes_factor_matrix'][a][b]['error'], 2)}"
                 for b in result.models]
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    lines += ["", "## Reading (Kass & Raftery 1995 scale; a convention, not a probability)", "",
              "| comparison | ln B | reading | equivalent significance [σ] |", "|---|---|---|---|"]
    for r in full["readings"]:
        lines.append(f"| {ref} vs {r['favoured_vs']} | "
                     f"{_fmt(r['log_bayes_factor_reference_vs_model'], 2)} ± "
                     f"{_fmt(r['error'], 2)} | {r['reading']} | "
                     f"{_fmt(r['equivalent_significance_sigma'], 2)} |")
    if result.per_source:
        lines += ["", "## ln B vs the reference per source (quadrature)", "",
                  "| source | " + " | ".join(result.models[1:]) + " |",
                  "|---|" + "---|" * (len(result.models) - 1)]
        for src, row in result.per_source.items():
            if ref not in row:
                continue
            cells = [_fmt(float(row[m].log_evidence) - float(row[ref].log_evidence), 2)
                     if m in row else "" for m in result.models[1:]]
            lines.append(f"| {src} | " + " | ".join(cells) + " |")
    lines += ["", "## Prior sensitivity", "",
              "| prior | model | method | ln Z | ln B vs reference | reading |",
              "|---|---|---|---|---|---|"]
    for row in result.sensitivity:
        lines.append(f"| {row['prior']} | {row['model']} | {row['method']} | "
                     f"{_fmt(row['log_evidence'])} ± {_fmt(row['log_evidence_error'])} | "
                     f"{_fmt(row['log_bayes_factor_vs_reference'], 2)} | {row['reading']} |")
    changed = [m for m, c in full["conclusion_changes_with_prior"].items() if c]
    lines += ["", ("The reading changes with the prior for: " + ", ".join(changed) + "."
                   if changed else "The reading does not change between these priors.")]
    if result.savage_dickey:
        lines += ["", "## Savage–Dickey cross-check (λ = 0 against λ ≠ 0)", "",
                  "| model | " + " | ".join(sorted(next(iter(
                      result.savage_dickey.values())).keys())) + " |"]
        keys = sorted(next(iter(result.savage_dickey.values())).keys())
        lines.append("|---|" + "---|" * len(keys))
        for name, d in result.savage_dickey.items():
            lines.append(f"| {name} | " + " | ".join(_fmt(d.get(k)) for k in keys) + " |")
    notes = full["config"].get("notes") or []
    if notes:
        lines += ["", "Notes: " + "; ".join(notes) + "."]
    lines += ["", "## Figures", ""]
    for label, path in images.items():
        lines.append(f"![{label}]({path})")
    lines += ["", f"Configuration, versions and revision: `provenance.json`. Timings [s]: "
              f"{json.dumps(full['config'].get('timings_s', {}))}", ""]
    return "\n".join(lines)


def _plots(result: Comparison, out: Path) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    images = {}
    others = result.models[1:]
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    width = 0.8 / max(len(result.methods) + 1, 1)
    for j, method in enumerate(("exact", *result.methods)):
        xs, ys, es = [], [], []
        for i, name in enumerate(others):
            res = result.evidence.get((name, method))
            ref = result.evidence.get((result.reference, method)) or result.evidence[
                (result.reference, result.best_method(result.reference))]
            if res is None:
                continue
            xs.append(i + (j - len(result.methods) / 2) * width)
            ys.append(float(ref.log_evidence) - float(res.log_evidence))
            es.append(math.hypot(float(ref.log_evidence_error), float(res.log_evidence_error)))
        if xs:
            ax.bar(xs, ys, width=width, yerr=es, label=method, capsize=2)
    for level in (1.0, 3.0, 5.0):
        ax.axhline(level, color="0.6", lw=0.7, ls="--")
        ax.axhline(-level, color="0.6", lw=0.7, ls="--")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(range(len(others)), others)
    ax.set_ylabel(f"ln B({result.reference} vs model)")
    ax.set_title("Bayes factors (dashed: |ln B| = 1, 3, 5)")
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
