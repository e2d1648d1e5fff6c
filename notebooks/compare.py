# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Bayes factors between lag-redshift models
#
# Under a modified dispersion relation of order $I$ a photon of energy $E$ from redshift $z$
# arrives with the delay $\Delta t = \lambda\,\kappa_*(z)\,\frac{I+1}{2}\,(E^I - E_\mathrm{ref}^I)$,
# $\lambda = 1/(H_0\Lambda^I)$; the lag-redshift models ("cards") differ in $\kappa_*(z)$.
# The Bayes factor of card $a$ against card $b$ is the ratio of their evidences,
#
# $$\ln B_{ab} = \ln Z_a - \ln Z_b, \qquad
# Z = \int L(D \mid \lambda)\,p(\lambda)\,\mathrm d\lambda .$$
#
# This notebook simulates a GRB 090510 data set (Fermi-LAT, $z = 0.903$) and a GRB 190114C
# data set (MAGIC, $z = 0.4245$) with a lag injected under the Jacob–Piran model (JP),
# computes the evidence of several cards (and of the no-lag model, $\lambda = 0$) with the
# estimators of `bayeslag.evidence` — exact quadrature, bridge sampling from the NUTS draws
# and nested sampling — and reads the Bayes factors, per source and combined, their prior
# sensitivity and (where it applies) the Savage–Dickey cross-check. It calls only the public
# API, the functions `bayeslag compare` uses, and writes the same report.
#
# **Fast mode.** With `BAYESLAG_FAST=1` in the environment (the test suite and CI set it) the
# NUTS chains behind bridge sampling are short (2 chains × 300 draws after 200 warm-up steps
# instead of 4 × 1000 after 1000), nested sampling is left out and so is SpaM (each card
# compiles its own sampler). With so few draws the sampler's convergence diagnostics (bulk
# ESS ≥ 100 per chain, $\hat R \le 1.01$) are not met or not reliable, the bridge estimates
# carry larger errors and the Savage–Dickey kernel estimate, where it applies, is rough; the
# quadrature evidences do not depend on the mode. The numbers are then only illustrative.

# %%
import math
import os
import re
import tempfile
import warnings
from pathlib import Path

# numpyro imports tqdm.auto, which warns (TqdmWarning) in a Jupyter kernel without ipywidgets;
# the fits below draw no progress bar (progress=False is the default of `compare_models`)
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="IProgress not found")
    import tqdm.auto  # noqa: F401

from IPython.display import Image, Markdown, display

import bayeslag
from bayeslag.cards import load
from bayeslag.compare import compare_models, result_json
from bayeslag.evidence import jeffreys_reading
from bayeslag.likelihood import event_data
from bayeslag.physics import kappa_star
from bayeslag.report import write_comparison_report
from bayeslag.simulate import simulate
from bayeslag.sources import load_source

FAST = os.environ.get("BAYESLAG_FAST") == "1"
SETTINGS = (dict(num_warmup=200, num_samples=300, num_chains=2) if FAST
            else dict(num_warmup=1000, num_samples=1000, num_chains=4))
METHODS = ["quadrature", "bridge"] if FAST else ["quadrature", "bridge", "nested"]
MODELS = ["JP", "DSR2", "nolag"] if FAST else ["JP", "DSR2", "SpaM", "nolag"]
print(f"bayeslag {bayeslag.__version__}; fast mode: {FAST}; sampler settings {SETTINGS}; "
      f"estimators {METHODS}; models {MODELS}")


def show_report(markdown_file):
    """Display a report's Markdown with its figures: each image link, relative to the report's
    folder, is shown as an embedded PNG (the links would not resolve from this notebook)."""
    folder = Path(markdown_file).parent
    text = Path(markdown_file).read_text()
    image = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)|<img\s[^>]*src=\"([^\"]+)\"[^>]*>")
    pos = 0
    for m in image.finditer(text):
        target = folder / (m.group(1) or m.group(2))
        if not target.is_file():
            continue
        if text[pos:m.start()].strip():
            display(Markdown(text[pos:m.start()]))
        display(Image(filename=str(target)))
        pos = m.end()
    if text[pos:].strip():
        display(Markdown(text[pos:]))


# %% [markdown]
# ## Data: a strong JP lag at two redshifts
#
# $\lambda = 60\ \mathrm{s\,TeV^{-1}}$ ($\Lambda \approx 0.6\,E_\mathrm{P}$ at
# $H_0 = 73\ \mathrm{km\,s^{-1}\,Mpc^{-1}}$), ten times the events of each card ("boosted").
# The data of one source fix only $\mu = \lambda\,\kappa_*(z)$, so a card reproduces the
# lag of one source with $\lambda_\mathrm{card} = \lambda\,\kappa_*^\mathrm{JP}(z) /
# \kappa_*^\mathrm{card}(z)$; the cards are told apart only because that value differs
# between the two redshifts. The cell prints it.

# %%
LAG = 60.0
pairs = []
for name, seed in (("grb090510_lat", 7), ("grb190114c_magic", 8)):
    card = load_source(name)
    batch = simulate(seed, card, "JP", LAG, boost=10)
    pairs.append((event_data(batch.event_list(0), card), card))
    kappa = {m: float(kappa_star(card.redshift, load(m))) for m in MODELS if m != "nolag"}
    needed = ", ".join(f"{m} {LAG * kappa['JP'] / k:.0f}" for m, k in kappa.items())
    print(f"{name} (z = {card.redshift}): {int(pairs[-1][0].mask.sum())} events; "
          f"λ that reproduces its lag [s/TeV]: {needed}")

# %% [markdown]
# ## Evidences and Bayes factors
#
# The first model is the reference. One uniform prior on $\lambda$, $\mathcal U(-3000, 3000)$
# s/TeV, is shared by all cards ($\lambda = 1/(H_0\Lambda)$ does not depend on the card, so
# this is one prior on $\Lambda$). It holds every value printed above: a narrower prior
# would cut off the DSR2 posterior at its edge, and the Bayes factor would then measure where
# the bound was put (the report flags that case). The report's prior-sensitivity table
# repeats the comparison under a ten times wider uniform prior and a log-uniform prior on
# $\lvert\Lambda\rvert$.

# %%
result = compare_models(pairs, MODELS, methods=METHODS,
                        lambda_prior="uniform:-3000:3000", seed=1, **SETTINGS)
for row in result_json(result)["results"]:
    print(f"{row['model']:6s} {row['method']:10s} ln Z = {row['log_evidence']:12.3f} "
          f"± {row['log_evidence_error']:.3f}   ln B vs JP = "
          f"{row['log_bayes_factor_vs_reference']:8.3f}")
for other in result.models[1:]:
    lnb, err = result.log_bayes_factor("JP", other)
    print(f"ln B(JP vs {other}) = {lnb:.2f} ± {err:.2f}: {jeffreys_reading(lnb, ('JP', other))}")

# %% [markdown]
# ## The report
#
# `write_comparison_report` writes what `bayeslag compare --out DIR` writes: Markdown and HTML
# report, JSON and CSV tables, the $\ln B$ plot and the posterior of $\lambda$ under each card.
# The report is shown below with its figures embedded.

# %%
out = Path(tempfile.mkdtemp(prefix="bayeslag_compare_"))
paths = write_comparison_report(result, out)
print("wrote", ", ".join(sorted(p.name for p in paths.values())))
show_report(paths["markdown"])

# %% [markdown]
# ## Conclusion
#
# The cell below states what this run found, from the numbers computed above.

# %%
ref = result.reference
best = max(result.models, key=lambda m: result.log_z(m)[0])
text = [f"With the injected JP lag $\\lambda = {LAG:g}$ s/TeV the highest evidence is that of "
        f"**{best}** ({'the injected card' if best == ref else 'not the injected card'})."]
for other in result.models[1:]:
    lnb, err = result.log_bayes_factor(ref, other)
    text.append(f"$\\ln B(\\mathrm{{{ref}}}\\ \\mathrm{{vs}}\\ \\mathrm{{{other}}}) = "
                f"{lnb:.2f} \\pm {err:.2g}$: {jeffreys_reading(lnb, (ref, other))}.")
if "DSR2" in result.models and result.per_source:
    one = []
    for src, row in result.per_source.items():
        z = next(c.redshift for _, c in pairs if c.name == src)
        k_ref, k_dsr2 = (float(kappa_star(z, load(m))) for m in (ref, "DSR2"))
        lnb = float(row[ref].log_evidence) - float(row["DSR2"].log_evidence)
        one.append(f"{src} {lnb:+.2f} (against $\\ln\\lvert\\kappa_*^\\mathrm{{DSR2}}/"
                   f"\\kappa_*^\\mathrm{{{ref}}}\\rvert = {math.log(abs(k_dsr2 / k_ref)):+.2f}$)")
    text.append(f"Each source alone gives $\\ln B(\\mathrm{{{ref}}}\\ \\mathrm{{vs}}\\ "
                "\\mathrm{DSR2})$ = " + ", ".join(one) + ": about the log ratio of the cards' "
                "$\\kappa_*$, whatever the lag, because one source fixes only "
                "$\\mu = \\lambda\\kappa_*$ (under a prior wide enough for both cards). The "
                "decision comes from the combination: only JP fits both lags with one "
                "$\\lambda$.")
for method in METHODS[1:]:
    if (ref, method) in result.evidence and (ref, "quadrature") in result.evidence:
        zq, eq = result.log_z(ref, "quadrature")
        zm, em = result.log_z(ref, method)
        text.append(f"{method.capitalize()} against quadrature for {ref}: "
                    f"$\\Delta\\ln Z = {zm - zq:+.3f}$ (stated errors {em:.2g} and {eq:.2g}).")
by_model = {}
for row in result.sensitivity:
    if row["model"] != ref:
        by_model.setdefault(row["model"], []).append(-row["log_bayes_factor_vs_reference"])
for m, values in by_model.items():
    same = len({v > 0 for v in values}) == 1
    text.append(f"Prior sensitivity, $\\ln B(\\mathrm{{{ref}}}\\ \\mathrm{{vs}}\\ "
                f"\\mathrm{{{m}}})$ over the {len(values)} priors: {min(values):.2f} to "
                f"{max(values):.2f}" + (", the same sign under every prior." if same else
                                         ": the sign depends on the prior."))
if result.savage_dickey:
    for m, row in result.savage_dickey.items():
        if "log_bayes_factor_nolag_vs_model_quadrature" in row:
            text.append(f"Savage–Dickey for {m}: $\\ln B$(no lag vs {m}) = "
                        f"{row['log_bayes_factor_nolag_vs_model_quadrature']:.2f} from the "
                        "posterior density at $\\lambda = 0$.")
else:
    text.append("Savage–Dickey does not apply here: the posteriors hold no mass near "
                "$\\lambda = 0$ (the report's notes say so), as expected for a lag this "
                "strong; the no-lag evidence above is exact instead.")
if FAST:
    text.append("Fast mode: short chains, so the bridge estimates are rough; rerun without "
                "`BAYESLAG_FAST` for the full comparison (with SpaM and nested sampling).")
display(Markdown("\n".join(f"* {t}" for t in text)))
