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
# This notebook simulates a GRB 090510 data set and a Mkn 501 data set with a lag injected under
# the Jacob–Piran model (JP), computes the evidence of several cards (and of the no-lag model)
# with the three estimators of `bayeslag.evidence` — exact quadrature, bridge sampling from the
# NUTS draws and nested sampling — and reads the Bayes factors, their prior sensitivity and the
# Savage–Dickey cross-check. It calls only the public API, the functions `bayeslag compare`
# uses, and writes the same report.
#
# With `BAYESLAG_FAST=1` in the environment (the test suite sets it) the chains are short,
# nested sampling is left out and so is SpaM (each card compiles its own sampler); the numbers
# are then only illustrative.

# %%
import os
import tempfile
from pathlib import Path

from IPython.display import Image, Markdown, display

import bayeslag
from bayeslag.compare import compare_models, result_json
from bayeslag.evidence import jeffreys_reading
from bayeslag.likelihood import event_data
from bayeslag.report import write_comparison_report
from bayeslag.simulate import simulate
from bayeslag.sources import load_source

FAST = os.environ.get("BAYESLAG_FAST") == "1"
SETTINGS = (dict(num_warmup=200, num_samples=300, num_chains=2) if FAST
            else dict(num_warmup=1000, num_samples=1000, num_chains=4))
METHODS = ["quadrature", "bridge"] if FAST else ["quadrature", "bridge", "nested"]
MODELS = ["JP", "DSR2", "nolag"] if FAST else ["JP", "DSR2", "SpaM", "nolag"]
print(f"bayeslag {bayeslag.__version__}; sampler settings {SETTINGS}; estimators {METHODS}; "
      f"models {MODELS}")

# %% [markdown]
# ## Data: a strong JP lag
#
# λ = 60 s/TeV (Λ ≈ 0.6 E_P at H0 = 73), ten times the events of each card ("boosted").

# %%
LAG = 60.0
pairs = []
for name, seed in (("grb090510_lat", 7), ("mkn501_magic2005", 8)):
    card = load_source(name)
    batch = simulate(seed, card, "JP", LAG, boost=10)
    pairs.append((event_data(batch.event_list(0), card), card))
    print(f"{name}: {int(pairs[-1][0].mask.sum())} events")

# %% [markdown]
# ## Evidences and Bayes factors
#
# The first model is the reference. One uniform λ prior is shared by all cards (λ = 1/(H0 Λ)
# does not depend on the card, so this is one prior on Λ).

# %%
result = compare_models(pairs, MODELS, methods=METHODS,
                        lambda_prior="uniform:-300:300", seed=1, **SETTINGS)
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
# report, JSON and CSV tables, the ln B plot and the posterior of λ under each card.

# %%
out = Path(tempfile.mkdtemp(prefix="bayeslag_compare_"))
paths = write_comparison_report(result, out)
print("wrote", ", ".join(sorted(p.name for p in paths.values())))
display(Markdown(paths["markdown"].read_text()))
display(Image(filename=str(out / "log_bayes_factors.png")))
display(Image(filename=str(out / "lambda_posteriors.png")))
