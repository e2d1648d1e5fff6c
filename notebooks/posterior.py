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
# A photon of energy $E$ emitted by a source at redshift $z$ arrives, under a modified
# dispersion relation of order $I$, with the delay
#
# $$\Delta t(E) = \lambda\,\kappa_*(z)\,\frac{I+1}{2}\,\bigl(E^I - E_\mathrm{ref}^I\bigr),
# \qquad \lambda = \frac{1}{H_0\,\Lambda^I},$$
#
# where $\Lambda$ is the energy scale of the modification and $\kappa_*(z)$ the dimensionless
# light-distance function of the lag-redshift model (the "card"). This notebook simulates one
# GRB 090510 (Fermi-LAT) data set with a lag injected under the Jacob–Piran model (JP), fits
# it with NUTS under two cards (JP and DSR1), compares the posteriors of $\lambda$, checks one
# of them against the exact posterior on a dense grid, and shows the diagnostic dashboard
# that `bayeslag fit` writes. It only calls the public API — the functions the CLI uses.
#
# **Fast mode.** With `BAYESLAG_FAST=1` in the environment (the test suite and CI set it) each
# fit runs 2 chains × 150 draws after 150 warm-up steps instead of 4 × 1000 after 1000. That
# is too few draws for the convergence checks: they ask for a bulk effective sample size of
# at least 100 per chain and $\hat R \le 1.01$, so in fast mode `diagnostics_ok` is `False`,
# the dashboard flags the fits and the NUTS quantiles carry Monte Carlo errors of several
# s/TeV. The numbers are then only illustrative; the dense-grid posterior does not depend on
# the mode.

# %%
import os
import tempfile
import warnings
from pathlib import Path

# numpyro imports tqdm.auto, which warns (TqdmWarning) in a Jupyter kernel without ipywidgets;
# the fits below draw no progress bar (progress=False is the default of `sample`)
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="IProgress not found")
    import tqdm.auto  # noqa: F401

import arviz_plots as azp
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, Markdown, display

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
print(f"bayeslag {bayeslag.__version__}; fast mode: {FAST}; sampler settings {SETTINGS}")

# %% [markdown]
# ## A simulated data set
#
# One realisation of the GRB 090510 card ($z = 0.903$, 60 events) with an injected JP lag of
# $\lambda = 10\ \mathrm{s\,TeV^{-1}}$, that is $\Lambda \approx 3.5\,E_\mathrm{P}$ at
# $H_0 = 73\ \mathrm{km\,s^{-1}\,Mpc^{-1}}$.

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
# Both cards get the same prior on $\lambda$, $\mathcal N(0, 40^2)$ in s/TeV. The data fix
# only the product $\mu = \lambda\,\kappa_*(z)$; the cards differ through $\kappa_*(0.903)$,
# so the posterior of $\lambda$ of one card is that of the other rescaled by the ratio of
# their $\kappa_*$ (up to the prior, which is wide). The one-sided 95 % limits are the 5 %
# and 95 % quantiles of $\lambda$, and $\Lambda > (H_0\,\lambda_{95})^{-1/I}$.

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
    for problem in s["problems"]:
        print(f"    diagnostics: {problem}")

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
# For a model whose only free parameter is $\lambda$ the posterior is one-dimensional, and
# `grid_posterior` computes $p(\lambda \mid D) \propto L(\lambda)\,p(\lambda)$ from the same
# likelihood and prior on a dense grid.

# %%
model = build_model("JP", [SOURCE], prior)
grid = grid_posterior(model, model.data([events]))
draws = np.asarray(fits["JP"]["posterior"]["lam"]).reshape(-1)
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.hist(draws, bins=30, density=True, color="C0", alpha=0.5, label="NUTS draws")
density = grid.weight / np.gradient(grid.lam)
ax.plot(grid.lam, density, color="k", label="grid posterior")
ax.set_xlim(draws.min() - 5, draws.max() + 5)
ax.axvline(LAG, color="C3", ls=":", label="injected λ")
ax.set_xlabel("λ [s/TeV]")
ax.legend()
plt.show()
QUANTILES = (0.05, 0.5, 0.95)
nuts_q = np.quantile(draws, QUANTILES)
grid_q = np.asarray(grid.quantile(list(QUANTILES)))
for q, a, b in zip(QUANTILES, nuts_q, grid_q, strict=True):
    print(f"quantile {q:.2f}: NUTS {a:8.3f}   grid {b:8.3f}")

# %% [markdown]
# ## The diagnostic dashboard
#
# `write_dashboard` writes the PNGs and `dashboard.html` that `bayeslag fit` produces; the
# images are shown here from their files (embedded in the notebook's outputs).

# %%
out = Path(tempfile.mkdtemp(prefix="bayeslag_dashboard_"))
files = write_dashboard(fits["JP"], summaries["JP"], out)
print("wrote", ", ".join(p.name for p in files.values()))
for name in ("trace", "rank", "posterior", "energy"):
    display(Image(filename=str(files[name])))

# %% [markdown]
# ## Conclusion
#
# The cell below states what this run found, from the numbers computed above.

# %%
jp, dsr1 = summaries["JP"], summaries["DSR1"]
k_jp, k_dsr1 = jp["kappa_star"][SOURCE.name], dsr1["kappa_star"][SOURCE.name]
lo, hi = jp["lambda_ci95"]
worst = float(np.max(np.abs(nuts_q - grid_q)))
ratio = dsr1["lambda_upper95_subluminal"] / jp["lambda_upper95_subluminal"]
diag = ("pass" if jp["diagnostics_ok"] and dsr1["diagnostics_ok"] else
        "fail (" + "; ".join(dict.fromkeys(jp["problems"] + dsr1["problems"])) + ")")
display(Markdown(
    f"* The injected JP lag $\\lambda = {LAG:g}$ s/TeV lies "
    f"{'inside' if lo <= LAG <= hi else 'outside'} the 95 % interval of the JP posterior, "
    f"$[{lo:.1f}, {hi:.1f}]$ s/TeV (mean {jp['lambda_mean']:.1f}, standard deviation "
    f"{jp['lambda_sd']:.1f} s/TeV from {int(events.mask.sum())} photons of one burst).\n"
    f"* The 95 % upper limit on $\\lambda$ is {jp['lambda_upper95_subluminal']:.2f} s/TeV "
    f"under JP and {dsr1['lambda_upper95_subluminal']:.2f} s/TeV under DSR1, ratio "
    f"{ratio:.2f}, against $\\kappa_*^\\mathrm{{JP}}/\\kappa_*^\\mathrm{{DSR1}} = "
    f"{k_jp / k_dsr1:.2f}$: the data constrain $\\mu = \\lambda\\kappa_*$, and the limits on "
    f"$\\Lambda$ are {jp['Lambda_limit_subluminal_EP']:.2f} $E_\\mathrm{{P}}$ (JP) and "
    f"{dsr1['Lambda_limit_subluminal_EP']:.2f} $E_\\mathrm{{P}}$ (DSR1), subluminal.\n"
    f"* NUTS and the exact grid posterior agree to {worst:.2f} s/TeV in the 5 %, 50 % and "
    f"95 % quantiles, with {SETTINGS['num_chains']} × {SETTINGS['num_samples']} draws.\n"
    f"* Sampler diagnostics: {diag}."
    + (" Expected in fast mode: too few draws for the ESS threshold; rerun without "
       "`BAYESLAG_FAST` for trustworthy diagnostics." if FAST else "")))
