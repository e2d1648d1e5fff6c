"""Diagnostic dashboard of a NUTS fit: ArviZ plots as PNGs and one HTML page with the summary.

Plots (arviz-plots, matplotlib backend, :meth:`arviz_plots.PlotCollection.savefig`):

``trace.png``      trace and marginal of every sampled variable (``plot_trace_dist``)
``rank.png``       rank plots per chain (``plot_rank``): flat when the chains mix
``posterior.png``  posterior of λ with the one-sided 95 % limits and the 95 % interval
                   marked (``plot_dist`` + ``add_lines``); of the sampled variables when λ is
                   fixed
``pair.png``       pair plot of all sampled variables, only when there are nuisance or card
                   parameters (``plot_pair``)
``energy.png``     marginal and transition energy, whose mismatch E-BFMI measures
                   (``plot_energy``)
``ess.png``        local ESS (``plot_ess``)

``dashboard.html`` shows them under the summary table (model, priors, λ results, Λ limits,
R̂, ESS, divergences, E-BFMI, diagnostics verdict). The page references the PNGs by relative
path, so the folder can be moved as a whole.
"""

from __future__ import annotations

import html
import json
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from bayeslag._internal.jsonio import atomic_path, atomic_write_text

__all__ = ["plot_dashboard", "write_dashboard"]

_TITLES = {
    "trace": "Trace and marginal posterior",
    "rank": "Rank plots (uniform when chains mix)",
    "posterior": "Posterior with the one-sided 95 % limits (dashed) and the 95 % interval",
    "pair": "Pair plot",
    "energy": "Energy (E-BFMI)",
    "ess": "Local effective sample size",
}


def _variables(tree: Any) -> list[str]:
    from bayeslag.inference import sampled_variables

    names = sampled_variables(tree)
    # λ first; for the loguniform-scale prior log10 Λ is what NUTS moved, λ what is reported
    return sorted(names, key=lambda n: (n != "lam", n != "log10_Lambda_GeV"))


def plot_dashboard(tree: Any, summary: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The dashboard's PlotCollections, keyed by plot name (nothing written)."""
    import arviz_plots as azp

    names = _variables(tree)
    out: dict[str, Any] = {}
    with warnings.catch_warnings():
        # matplotlib's tight/constrained layout may warn for crowded small panels; cosmetic
        warnings.filterwarnings("ignore", category=UserWarning, module="matplotlib")
        # arviz-plots 1.3.2 calls xarray APIs deprecated in xarray 2026.12 (same results)
        warnings.filterwarnings("ignore", category=FutureWarning,
                                message=r"(Dataset\.to_array|DataTree\.ds) is deprecated")
        out["trace"] = azp.plot_trace_dist(tree, var_names=names, backend="matplotlib")
        out["rank"] = azp.plot_rank(tree, var_names=names, backend="matplotlib")
        focus = ["lam"] if "lam" in names else names
        pc = azp.plot_dist(tree, var_names=focus, backend="matplotlib")
        if summary is not None and summary.get("lambda_upper95_subluminal") is not None \
                and "lam" in focus:
            marks = [summary["lambda_lower95_superluminal"],
                     summary["lambda_upper95_subluminal"]]
            azp.add_lines(pc, values=marks, visuals={"ref_line": {"linestyle": "--",
                                                                   "color": "C3"}})
        out["posterior"] = pc
        if len(names) > 1:
            out["pair"] = azp.plot_pair(tree, var_names=names, backend="matplotlib")
        out["energy"] = azp.plot_energy(tree, backend="matplotlib")
        out["ess"] = azp.plot_ess(tree, var_names=names, backend="matplotlib")
    return out


def _save(pc: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        pc.savefig(tmp, dpi=90, format="png")
    fig = pc.get_viz("figure")
    fig = getattr(fig, "item", lambda: fig)() if not hasattr(fig, "savefig") else fig
    plt.close(fig)


def _fmt(x: Any) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.6g}"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    if isinstance(x, dict):
        return ", ".join(f"{k}: {_fmt(v)}" for k, v in x.items())
    return str(x)


_ROWS = (
    ("model", "model"), ("sources", "sources"), ("num_events", "events"),
    ("kappa_star", "κ_* (card values)"), ("lambda_prior", "λ prior"),
    ("lambda_mean", "λ mean"), ("lambda_ci68", "λ 68 % interval"),
    ("lambda_ci95", "λ 95 % interval"),
    ("lambda_upper95_subluminal", "λ 95 % upper limit (subluminal)"),
    ("lambda_lower95_superluminal", "λ 95 % lower limit (superluminal)"),
    ("Lambda_limit_subluminal_GeV", "Λ > [GeV], subluminal"),
    ("Lambda_limit_superluminal_GeV", "Λ > [GeV], superluminal"),
    ("Lambda_limit_subluminal_EP", "Λ > [E_P], subluminal"),
    ("Lambda_limit_superluminal_EP", "Λ > [E_P], superluminal"),
    ("r_hat", "R̂ (max)"), ("ess_bulk", "bulk ESS (min)"), ("ess_tail", "tail ESS (min)"),
    ("divergences", "divergences"), ("tree_depth_saturated", "at max tree depth"),
    ("bfmi", "E-BFMI per chain"), ("diagnostics_ok", "diagnostics ok"),
    ("problems", "problems"), ("num_chains", "chains"), ("num_warmup", "warm-up / chain"),
    ("num_samples", "draws / chain"), ("sampling_wall_time_s", "sampling time [s]"),
)


def _html(summary: Mapping[str, Any], images: Mapping[str, str]) -> str:
    rows = "\n".join(
        f"<tr><th>{html.escape(label)}</th><td>{html.escape(_fmt(summary.get(key)))}</td></tr>"
        for key, label in _ROWS if key in summary)
    params = summary.get("parameters", {})
    prow = "\n".join(
        f"<tr><td>{html.escape(n)}</td><td>{html.escape(_fmt(p.get('mean')))}</td>"
        f"<td>{html.escape(_fmt(p.get('sd')))}</td><td>{html.escape(_fmt(p.get('ci95')))}</td>"
        "</tr>" for n, p in params.items())
    ok = summary.get("diagnostics_ok")
    verdict = ("<p class='ok'>Diagnostics passed.</p>" if ok else
               "<p class='bad'>Diagnostics FAILED: "
               + html.escape("; ".join(summary.get("problems", []))) + "</p>")
    figs = "\n".join(
        f"<figure><img src='{html.escape(src)}' alt='{html.escape(name)}'>"
        f"<figcaption>{html.escape(_TITLES.get(name, name))}</figcaption></figure>"
        for name, src in images.items())
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in summary.get("lambda_notes", []))
    raw = html.escape(json.dumps(summary, indent=2, default=str))
    title = f"bayeslag fit: {summary.get('model', '')} — {', '.join(summary.get('sources', []))}"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 70em; }}
table {{ border-collapse: collapse; margin-bottom: 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }}
th {{ background: #f4f4f4; }}
.ok {{ color: #176117; font-weight: bold; }} .bad {{ color: #a11; font-weight: bold; }}
figure {{ margin: 1em 0; }} img {{ max-width: 100%; border: 1px solid #eee; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
{verdict}
<h2>Summary</h2>
<table>
{rows}
</table>
<h2>Sampled variables</h2>
<table><tr><th>variable</th><th>mean</th><th>sd</th><th>95 % interval</th></tr>
{prow}
</table>
{"<ul>" + notes + "</ul>" if notes else ""}
<h2>Diagnostics</h2>
{figs}
<details><summary>summary.json</summary><pre>{raw}</pre></details>
</body></html>
"""


def write_dashboard(tree: Any, summary: Mapping[str, Any], out_dir: str | Path) -> dict[str, Path]:
    """Write the dashboard PNGs and ``dashboard.html`` into ``out_dir``.

    Returns
    -------
    dict of name → path
        ``trace``, ``rank``, ``posterior``, ``energy``, ``ess`` (and ``pair`` when there is
        more than one sampled variable) PNGs, and ``html``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    for name, pc in plot_dashboard(tree, summary).items():
        path = out / f"{name}.png"
        _save(pc, path)
        files[name] = path
    page = out / "dashboard.html"
    atomic_write_text(page, _html(summary, {k: v.name for k, v in files.items()}))
    files["html"] = page
    return files
