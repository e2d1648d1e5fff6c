"""Figure and report of the κ_*(z) reconstruction (``bayeslag reconstruct``).

Written into results/reconstruct/ by :mod:`bayeslag.workflows.reconstruct`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["kappa_band_figure", "reconstruct_markdown"]


def kappa_band_figure(path: str | Path, panels: Mapping[str, Mapping[str, Any]],
                      title: str = "") -> Path:
    """Posterior bands of κ_*(z) of each family (columns) for each injected card (rows), PNG.

    Parameters
    ----------
    path : output file
    panels : ``{truth: {family: posterior}}``; a posterior holds ``z``, ``band`` (the 2.5, 16,
        50, 84 and 97.5 % quantiles of κ_*(z; θ) over posterior draws, at λ = λ_ref) and
        ``true_kappa`` (the injected card's κ_*(z)).
    title : the sub-sample, for the figure title
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truths = list(panels)
    families = list(next(iter(panels.values())))
    fig, axes = plt.subplots(len(truths), len(families), figsize=(3.3 * len(families),
                                                                  2.3 * len(truths)),
                             squeeze=False, sharex=True)
    for i, truth in enumerate(truths):
        for j, fam in enumerate(families):
            ax = axes[i][j]
            post = panels[truth][fam]
            z = np.asarray(post["z"])
            q = np.asarray(post["band"])
            ax.fill_between(z, q[0], q[4], color="C0", alpha=0.25, lw=0, label="95 %")
            ax.fill_between(z, q[1], q[3], color="C0", alpha=0.45, lw=0, label="68 %")
            ax.plot(z, q[2], color="C0", lw=1.0, label="median")
            ax.plot(z, post["true_kappa"], color="k", ls="--", lw=1.0, label=f"true ({truth})")
            ax.set_title(f"{fam} family, injected {truth}", fontsize=8)
            if j == 0:
                ax.set_ylabel("κ_*(z) at λ = λ_ref")
            if i == len(truths) - 1:
                ax.set_xlabel("z")
            ax.tick_params(labelsize=7)
            if i == 0 and j == 0:
                ax.legend(fontsize=6, loc="upper left")
    if title:
        fig.suptitle(f"posterior of κ_*(z), sources: {title}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _f(x: float, digits: int = 1) -> str:
    return f"{x:.{digits}f}"


def _fraction(rec: Mapping[str, Any]) -> str:
    err = rec.get("mc_error")
    return f"{rec['fraction']:.2f}" + ("" if err is None else f" ± {err:.2f}")


def reconstruct_markdown(results: Mapping[str, Any], record: Mapping[str, Any]) -> str:
    """The Markdown report of a reconstruction run (results.md)."""
    cfg = results["config"]
    truths = list(results["truths"])
    subsets = list(results["subsets"])
    lines = ["# Reconstructing κ_*(z): which card made the lag?", "",
             f"Command: `{record.get('command', '')}`  ",
             f"git revision {record.get('git_revision', '?')}, wall time {results['wall_s']} s",
             "",
             f"Injected λ = {cfg['lam_inj']} s/TeV (= λ_ref, the fixed scale of the "
             f"reconstruction), events ×{cfg['boost']:g}, {cfg['realisations']} realisation(s) "
             f"per injected card, seed {cfg['seed']}. Priors: every fixed card's amplitude "
             f"s = λ/λ_ref and every family coefficient ~ N(0, {cfg['scale']:g}). A card is "
             f"recovered when ln B(truth vs every other fixed card) > {cfg['ln_b_threshold']:g}.",
             "", "## Sub-samples", ""]
    for sub, names in results["subsets"].items():
        zs = [s["redshift"] for s in results["sources"] if s["name"] in names]
        lines.append(f"* `{sub}`: {len(names)} sources, z = "
                     + ", ".join(f"{z:g}" for z in sorted(zs)))
    lines += ["", "## Recovery of the injected card", "",
              "Fraction of realisations with ln B(truth vs every other card) > 3 "
              "(± binomial Monte Carlo error).", "",
              "| injected | " + " | ".join(subsets) + " | synthetic sources needed |",
              "|---|" + "---|" * (len(subsets) + 1)]
    for t in truths:
        rec = results["truths"][t]["recovery"]
        need = results["truths"][t]["sources_needed"]
        lines.append(f"| {t} | " + " | ".join(
            _fraction(rec[s]) for s in subsets)
            + f" | {need if need is not None else '> ' + str(cfg['subsets'][-1])} |")
    lines += ["", "## ln B of each model against the injected card (median over realisations)",
              ""]
    for sub in subsets:
        models = sorted({m for t in truths for m in results["truths"][t]["ln_b_vs_truth"][sub]}
                        | set(truths), key=lambda m: (m not in truths, m))
        lines += [f"### {sub}", "", "| injected | " + " | ".join(models) + " |",
                  "|---|" + "---|" * len(models)]
        for t in truths:
            row = results["truths"][t]["ln_b_vs_truth"][sub]
            lines.append(f"| {t} | " + " | ".join(
                "0" if m == t else _f(row[m]["median"]) for m in models) + " |")
        lines.append("")
    lines += ["## Coefficient posteriors (first realisation)", "",
              "Mean [95 % interval]; from the importance draws of the evidence, "
              "resampled (4000); one injected card is checked against NUTS.", ""]
    for t in truths:
        for sub, fams in results["truths"][t]["runs"][0]["posteriors"].items():
            for fam, post in fams.items():
                parts = []
                for p, c in post["coefficients"].items():
                    s = f"{p} = {c['mean']:.3f} [{c['ci95'][0]:.3f}, {c['ci95'][1]:.3f}]"
                    if "true" in c:
                        s += f" (true {c['true']:g})"
                    parts.append(s)
                lines.append(f"* injected {t}, {sub}, {fam}: " + "; ".join(parts)
                             + f" (importance sampling, ESS {post['ess']:.0f})")
                chk = post.get("nuts_check")
                if chk:
                    lines.append(
                        f"  * NUTS check ({chk['num_chains']} × ({chk['num_warmup']} + "
                        f"{chk['num_samples']})): largest |mean difference| "
                        f"{chk['max_mean_difference_in_sd']:.3f} sd, R̂ max "
                        f"{chk['r_hat_max']:.3f}, ESS min {chk['ess_bulk_min']:.0f}, "
                        f"divergences {chk['divergences']}, {chk['wall_s']} s")
    lines += ["", "## Figures", ""]
    for sub, name in results.get("figures", {}).items():
        lines.append(f"![κ_* bands, {sub}]({name})")
    flagged = [(t, sub, u["realisation"], u["model"]) for t in truths for sub in subsets
               for u in results["truths"][t]["recovery"][sub].get("unreliable_evidences", [])]
    edges = sum(results["truths"][t]["recovery"][sub].get("modes_at_range_edge", 0)
                for t in truths for sub in subsets)
    lines += ["", f"Evidences whose mode reached the edge of an interpolant's μ range: {edges}."]
    lines.append(f"Unreliable family evidences (importance ESS < 100; the recovery counts use "
                 f"only the fixed cards' quadrature evidences): {len(flagged)}"
                 + (": " + "; ".join(f"{m} ({sub}, injected {t}, realisation {r})"
                                     for t, sub, r, m in flagged) if flagged else "."))
    info = results["interpolants"]
    lines += ["", f"Interpolants: at most {info['max_nodes']} nodes, largest midpoint error "
              f"{info['max_error']:.2g} in −2 ln L, {info['unresolved']} unresolved intervals.",
              ""]
    return "\n".join(lines)
