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
# # Posteriors of λ for two lag-redshift models
#
# This notebook simulates one GRB 090510 (Fermi-LAT) data set with a lag injected under the
# Jacob–Piran model, fits it with NUTS under two dispersion cards (JP and DSR1), compares the
# posteriors of λ, checks one of them against the exact posterior on a dense grid, and shows
# the diagnostic dashboard that `bayeslag fit` writes. It only calls the public API — the
# functions the CLI uses.
#
# With `BAYESLAG_FAST=1` in the environment (the test suite sets it) the chains are short;
# the numbers are then only illustrative.

# %%
import os
import tempfile
from pathlib import Path

import arviz_plots as azp
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, display

import bayeslag
from bayeslag.inference import fit_summary, grid_posterior, sample
from bayeslag.likelihood import event_data
from bayeslag.numpyro_models import build_model
from bayeslag.priors import PriorConfig, parse_lambda_prior
from bayeslag.report import write_dashboard
from bayeslag.simulate import simulate
from bayeslag.sources import load_source

FAST = os.environ.get("BAYESLAG_FAST") == "1"
SETTINGS = (dict(num_warmup=150, num_samples=150, num_chains=2) if FAST
            else dict(num_warmup=1000, num_samples=1000, num_chains=4))
print(f"bayeslag {bayeslag.__version__}; sampler settings {SETTINGS}")

# %% [markdown]
# ## A simulated data set
#
# One realisation of the GRB 090510 card with its 60 events and an injected JP lag of
# λ = 10 s/TeV (Λ ≈ 3.5 E_P at H0 = 73).

# %%
SOURCE = load_source("grb090510_lat")
LAG = 10.0
batch = simulate(2024, SOURCE, "JP", LAG)
events = event_data(batch.event_list(0), SOURCE)
e_gev = np.asarray(events.energy) * 1e3
print(f"{int(events.mask.sum())} events, E from {e_gev.min():.3g} to {e_gev.max():.3g} GeV")

# %% [markdown]
# ## NUTS fits under two cards
#
# The same prior, normal(0, 40) s/TeV, on λ for both cards. The data fix μ = λ κ_*(z); the
# cards differ through κ_*(0.903), so the posterior of λ is rescaled between them.

# %%
prior = PriorConfig(lam=parse_lambda_prior("normal:0:40"))
fits, summaries = {}, {}
for card in ("JP", "DSR1"):
    model = build_model(card, [SOURCE], prior)
    fits[card] = sample(model, model.data([events]), rng_key=1, **SETTINGS)
    summaries[card] = fit_summary(fits[card])

rows = ["lambda_mean", "lambda_ci95", "lambda_upper95_subluminal",
        "lambda_lower95_superluminal", "Lambda_limit_subluminal_EP",
        "Lambda_limit_superluminal_EP", "diagnostics_ok"]
for card, s in summaries.items():
    print(card, f"κ_* = {s['kappa_star'][SOURCE.name]:.4f}")
    for key in rows:
        value = s[key]
        text = (f"[{value[0]:.3g}, {value[1]:.3g}]" if isinstance(value, list)
                else f"{value:.4g}" if isinstance(value, float) else str(value))
        print(f"    {key:32s} {text}")

# %% [markdown]
# ## The posteriors
#
# `fits` maps card names to DataTrees; arviz-plots overlays them along a "model" dimension.

# %%
pc = azp.plot_dist(fits, var_names=["lam"], backend="matplotlib")
pc.add_legend("model")
plt.show()

# %% [markdown]
# ## Exact check: NUTS against the dense-grid posterior
#
# For a λ-only model the posterior is one-dimensional, and `grid_posterior` computes it from
# the same likelihood × prior on a dense grid.

# %%
model = build_model("JP", [SOURCE], prior)
grid = grid_posterior(model, model.data([events]))
draws = fits["JP"].posterior.lam.values.reshape(-1)
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.hist(draws, bins=30, density=True, color="C0", alpha=0.5, label="NUTS draws")
density = grid.weight / np.gradient(grid.lam)
ax.plot(grid.lam, density, color="k", label="grid posterior")
ax.set_xlim(draws.min() - 5, draws.max() + 5)
ax.axvline(LAG, color="C3", ls=":", label="injected λ")
ax.set_xlabel("λ [s/TeV]")
ax.legend()
plt.show()
for q in (0.05, 0.5, 0.95):
    print(f"quantile {q:.2f}: NUTS {np.quantile(draws, q):8.3f}   "
          f"grid {float(grid.quantile(q)):8.3f}")

# %% [markdown]
# ## The diagnostic dashboard
#
# `write_dashboard` writes the PNGs and `dashboard.html` that `bayeslag fit` produces.

# %%
out = Path(tempfile.mkdtemp(prefix="bayeslag_dashboard_"))
files = write_dashboard(fits["JP"], summaries["JP"], out)
print("wrote", ", ".join(p.name for p in files.values()))
for name in ("trace", "rank", "posterior", "energy"):
    display(Image(filename=str(files[name])))
