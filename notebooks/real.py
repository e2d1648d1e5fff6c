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
# # Real data: GRB 090510 (Fermi-LAT) and PKS 2155-304 (H.E.S.S. DL3)
#
# GRB 090510 ($z = 0.903$) is the short burst whose GeV photons gave the first Planck-scale
# limits on a linear energy dependence of the speed of light. Under a modified dispersion
# relation of order $I$ a photon of energy $E$ arrives with the delay
#
# $$\Delta t(E) = \lambda\,\kappa_*(z)\,\frac{I+1}{2}\,\bigl(E^I - E_\mathrm{ref}^I\bigr),
# \qquad \lambda = \frac{1}{H_0\,\Lambda^I},$$
#
# where $\kappa_*(z)$ is the light-distance function of the lag-redshift model (the "card")
# and $\Lambda$ the energy scale, quoted in units of the Planck energy
# $E_\mathrm{P} = 1.22 \times 10^{19}$ GeV. This notebook runs the GRB 090510 part of
# `bayeslag real` through its Python API (`bayeslag.workflows.real.real_data`) on the LAT
# photon list: it
#
# 1. builds the source card from the photons — time window, energy-dependent ON region,
#    a template $C(t)$ of the emission from the 0.1–1 GeV photons, the spectrum of the
#    photons above 1 GeV that the lag is fitted to;
# 2. draws the light curve with its template;
# 3. computes the frequentist limits: $\lambda_\mathrm{min}$ and the 95 % limits where
#    $-2\ln L(\lambda)$ has risen by 3.84, and the limits on $\Lambda$;
# 4. computes the posterior of $\lambda$ exactly, on a grid,
#    $p(\lambda \mid D) \propto L(D \mid \lambda)\,p(\lambda)$, its quantiles, and the
#    evidences and Bayes factors of the cards.
#
# 5. then takes the 2006 flare of the blazar PKS 2155-304 ($z = 0.116$) from the public
#    H.E.S.S. DL3 runs: one card per run from the data with the instrument response in the
#    likelihood, the limits of the runs combined, and their combination with GRB 090510.
#
# The photons are read from `$BAYESLAG_DATA_DIR/fermi-lat-grbs/GRB090510_LAT_photons.csv`
# and `$BAYESLAG_DATA_DIR/hess-dl3-dr1-pks2155/data/*.fits.gz` (default: `shared/data` beside
# the repository); without them the notebook says so and computes nothing.
#
# **Fast mode.** With `BAYESLAG_FAST=1` in the environment (the test suite and CI set it) only
# two cards are analysed, JP (Jacob–Piran) and DSR2, instead of the paper's six. No sampler
# runs here — the posterior is the exact one-dimensional grid posterior, as in `bayeslag
# real` — so there are no sampler diagnostics to fail, and the numbers of JP and DSR2 are
# those of the full run for GRB 090510. For PKS 2155-304 fast mode uses three of the 13
# H.E.S.S. runs that `bayeslag real` analyses (33789–33791, run 33790 among them: the one that
# drives the lag of the combined runs), because building a run's card with its IRFs and
# profiling its likelihood takes tens of seconds per run; the H.E.S.S. limits of fast mode are
# therefore wider than those of the full command (`results/real/hess-dr1-pks2155/`).

# %%
import io
import os
import tempfile
import warnings
from pathlib import Path

# numpyro (imported by bayeslag) imports tqdm.auto, which warns (TqdmWarning) in a Jupyter
# kernel without ipywidgets; nothing here draws a progress bar
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="IProgress not found")
    import tqdm.auto  # noqa: F401

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, Markdown, display

import bayeslag
from bayeslag.cards import PAPER_MODELS
from bayeslag.frequentist import lag_limits_many
from bayeslag.workflows.real import GRB090510, HESS_PKS2155, build_lat, hess_datasets, real_data

FAST = os.environ.get("BAYESLAG_FAST") == "1"
MODELS = ["JP", "DSR2"] if FAST else list(PAPER_MODELS)
HESS_RUNS = [33789, 33790, 33791] if FAST else None  # None: every run of the folder
# the data folder: $BAYESLAG_DATA_DIR, else shared/data beside the repository (the folder
# that holds bayeslag/, for an editable install)
DATA_DIR = Path(os.environ.get("BAYESLAG_DATA_DIR")
                or Path(bayeslag.__file__).resolve().parents[2] / "shared" / "data")
PHOTONS = DATA_DIR / GRB090510.file
HAVE_DATA = PHOTONS.is_file()
DL3_RUNS = sorted((DATA_DIR / HESS_PKS2155.folder).glob("*.fits.gz"))
HAVE_HESS = HAVE_DATA and bool(DL3_RUNS)
print(f"bayeslag {bayeslag.__version__}; fast mode: {FAST}; cards {MODELS}")
if HAVE_DATA:
    print(f"photons: {PHOTONS}")
else:
    display(Markdown(
        f"**No data: the analysis is skipped.** The photon list `{PHOTONS}` was not found. "
        "Set `BAYESLAG_DATA_DIR` to the folder that holds `fermi-lat-grbs/` (the Fermi-LAT "
        "photon lists of GRB 090510 and GRB 080916C) and run the notebook again; the cells "
        "below do nothing without it."))

# %% [markdown]
# ## The card from the photons
#
# `real_data(..., parts=["grb090510-lat"])` is `bayeslag real --parts grb090510-lat`: it
# selects the photons, builds the card, computes the limits and posteriors of every card and
# writes the result folder (card, events, tables, profiles, figures, provenance). The
# selection keeps the photons within $[0.5, 1.45]$ s of the GBM trigger and inside an ON
# region that follows the LAT point-spread function, $1.6\,\theta_{68}(E)$ (at most 5°).

# %%
if HAVE_DATA:
    out = Path(tempfile.mkdtemp(prefix="bayeslag_real_"))
    command = ["real", "--parts", GRB090510.key, "--models", ",".join(MODELS)]
    results = real_data(DATA_DIR, out, parts=[GRB090510.key], models=MODELS,
                        command=command)
    res = results[GRB090510.key]
    folder = out / GRB090510.key
    build = res["build"]
    lines = ["| step | criterion | kept |", "|---|---|---|"]
    for step in build["selection_steps"]:
        criterion = step["criterion"].replace("|", "\\|")
        lines.append(f"| {step['selection']} | {criterion} | "
                     f"{step['num_kept']} of {step['num_before']} |")
    display(Markdown("\n".join(lines)))
    print(f"{build['num_template_events']} template photons, {build['num_fit_events']} fit "
          f"photons; spectral index {build['spectral_index']:.2f} ± "
          f"{build['spectral_index_err']:.2f}; background fraction "
          f"{build['background_fraction']:.3f}")
    print("wrote", ", ".join(sorted(p.name for p in folder.iterdir()
                                    if not p.name.startswith("."))))

# %% [markdown]
# ## The light curve
#
# Top: the template-band photons (0.1–1 GeV) and the template $C(t)$ fitted to them (a kernel
# density estimate). Bottom: the energies of the photons above 1 GeV against time. The lag
# fit asks whether these arrive later (or earlier) than $C(t)$ predicts, by an amount that
# grows with $E$.

# %%
if HAVE_DATA:
    display(Image(filename=str(folder / "light_curve.png")))

# %% [markdown]
# ## Frequentist limits
#
# For each card, $\lambda_\mathrm{min}$ maximises the likelihood and the 95 % limits
# $[\lambda_\mathrm{low}, \lambda_\mathrm{high}]$ are where
# $-2\ln L(\lambda) = -2\ln L(\lambda_\mathrm{min}) + 3.84$. The limit on the scale is
# $\Lambda > (H_0\,\lambda_\mathrm{high})^{-1/I}$ for the subluminal sign ($\lambda > 0$) and
# $\Lambda > (H_0\,|\lambda_\mathrm{low}|)^{-1/I}$ for the superluminal one. The likelihood
# depends on $\lambda$ only through $\mu = \lambda\,\kappa_*(z)$, so for one source the cards'
# $\lambda$ limits are one profile rescaled by $1/\kappa_*$.

# %%
def fmt(x, spec=".3g"):
    return "unbounded" if x is None else format(x, spec)


if HAVE_DATA:
    limits = {r["model"]: r for r in res["limits"]}
    lines = ["| card | $\\kappa_*$ | $\\lambda_\\mathrm{min}$ [s/TeV] | 95 % limits [s/TeV] | "
             "$\\Lambda$ sub. [$E_\\mathrm{P}$] | $\\Lambda$ sup. [$E_\\mathrm{P}$] | "
             "excludes $\\lambda = 0$ |", "|---|---|---|---|---|---|---|"]
    for m, r in limits.items():
        lines.append(f"| {m} | {r['kappa_star'][0]:.3f} | {fmt(r['lambda_min'])} | "
                     f"[{fmt(r['lambda_lim_low'])}, {fmt(r['lambda_lim_high'])}] | "
                     f"{fmt(r['Lambda_limit_subluminal_EP'])} | "
                     f"{fmt(r['Lambda_limit_superluminal_EP'])} | {r['excludes_zero']} |")
    display(Markdown("\n".join(lines)))
    for m, r in limits.items():
        for note in r["notes"]:
            print(f"{m}: {note}")

    # one source: the likelihood is a function of mu = lambda kappa_*, so against mu the
    # profiles of all cards are one curve
    fig, ax = plt.subplots(figsize=(6.5, 3.5))
    for m in MODELS:
        rows = [line for line in (folder / "profiles" / f"profile_{m}.csv").read_text()
                .splitlines() if line and not line.startswith("#")]
        lam, _, delta = np.loadtxt(rows[1:], delimiter=",", unpack=True)
        ax.plot(lam * limits[m]["kappa_star"][0], delta, label=m, lw=2.5 if m == "JP" else 1.2,
                ls="-" if m == "JP" else "--")
    mu = sorted(x * limits["JP"]["kappa_star"][0] for x in
                (limits["JP"]["lambda_lim_low"], limits["JP"]["lambda_lim_high"])
                if x is not None)
    span = mu[-1] - mu[0] if len(mu) == 2 else 50.0
    ax.set_xlim(mu[0] - span, mu[-1] + span)
    ax.axhline(3.84, color="0.4", ls=":", lw=0.8, label="3.84")
    ax.set_ylim(0, 12)
    ax.set_xlabel("μ = λ κ* [s/TeV]")
    ax.set_ylabel("Δ(−2 ln L)")
    ax.set_title("GRB 090510: likelihood profiles of the cards")
    ax.legend(fontsize=8)
    fig.tight_layout()
    # bayeslag's figure code switches matplotlib to the Agg backend: show the PNG bytes
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=110)
    plt.close(fig)
    display(Image(data=png.getvalue()))

# %% [markdown]
# ## The posterior of λ
#
# Each card's posterior is computed on a grid under its default prior, uniform on
# $\pm W_\mathrm{card}$ with a width that scales as $1/|\kappa_*|$; the one-sided 95 % limits
# are its 5 % and 95 % quantiles, and $\Lambda > (H_0\,\lambda_{95})^{-1/I}$. The evidences
# $Z = \int L\,p\,\mathrm d\lambda$ use one prior common to the cards (uniform on the widest
# default range), and $\ln B = \ln Z_\mathrm{card} - \ln Z_\mathrm{JP}$. Dashed: the 5 % and
# 95 % quantiles.

# %%
if HAVE_DATA:
    display(Image(filename=str(folder / "posterior_lambda.png")))
    post = {r["model"]: r for r in res["posterior"]}
    lines = ["| card | prior $\\pm W$ [s/TeV] | $\\lambda_{5\\%}$ | median | "
             "$\\lambda_{95\\%}$ | $\\Lambda$ sub. [$E_\\mathrm{P}$] | "
             "$\\Lambda$ sup. [$E_\\mathrm{P}$] | $\\ln B$ vs JP | "
             "$\\ln(\\lvert\\kappa_\\mathrm{JP}\\rvert/\\lvert\\kappa\\rvert)$ |",
             "|---|---|---|---|---|---|---|---|---|"]
    for m, r in post.items():
        lines.append(f"| {m} | {r['prior_half_width']:.4g} | {r['lambda_q05']:.3g} | "
                     f"{r['lambda_median']:.3g} | {r['lambda_q95']:.3g} | "
                     f"{fmt(r['Lambda_bayes_subluminal_EP'])} | "
                     f"{fmt(r['Lambda_bayes_superluminal_EP'])} | {r['ln_B_vs_JP']:+.3f} | "
                     f"{fmt(r['ln_kappa_ratio'], '+.3f')} |")
    display(Markdown("\n".join(lines)))
    for note in res["notes"]:
        print("note:", note)

# %% [markdown]
# ## H.E.S.S.: PKS 2155-304 from its DL3 runs
#
# The 15 public H.E.S.S. runs of the night of 2006 July 29/30 caught PKS 2155-304 in its July
# 2006 high state. A TeV photon list differs from the LAT's in two ways that the likelihood
# must know: the effective area changes with the zenith angle during each 28-minute run, and
# the energies are reconstructed with a dispersion $D(E' \mid E)$. `hess_datasets` is what
# `bayeslag real --parts hess-dr1-pks2155` builds: per run, the ON photons within 0.11° of the
# source, a template $C(t)$ from the 0.3–0.8 TeV photons corrected by the run's exposure, the
# fit photons at 0.8–10 TeV, a reflected-region background, and the IRF likelihood
#
# $$F_s(E', t; \lambda) = \int \mathrm dE\;\Gamma_s(E)\,A_\mathrm{eff}(E, t)\,
# D(E' \mid E)\,C\bigl(t - \Delta t(E)\bigr),$$
#
# normalised over each run's window. The runs are combined by adding their $-2\ln L$ in the
# one $\lambda$; below, their limits alone and together with GRB 090510, whose
# $\kappa_*(0.903)$ is larger than the blazar's $\kappa_*(0.116)$ under every card. (The
# posteriors, the per-run table and the selection study of the full command are left out here
# for time: `bayeslag real` writes them.)

# %%
if HAVE_HESS:
    hess_sets, hess_runs, hess_info = hess_datasets(HESS_PKS2155, DATA_DIR, None,
                                                    log=lambda line: None, runs=HESS_RUNS)
    print(f"{len(hess_sets)} of {len(DL3_RUNS)} runs analysed (OBS_ID "
          f"{', '.join(str(r) for r in hess_info['runs'])}), {hess_info['num_fit_events']} "
          f"fit-band ON photons; spectrum E^-{hess_info['spectral_index']:.2f}; background "
          f"fraction {hess_info['background_fraction']:.3f}")
    _, grb_card, grb_data = build_lat(GRB090510, DATA_DIR)
    def with_verdict(res):
        # the 95 % interval leaves lambda = 0 out when both of its ends have one sign
        d = res.to_dict()
        lo, hi = d["lambda_lim_low"], d["lambda_lim_high"]
        d["excludes_zero"] = bool((lo is not None and lo > 0) or (hi is not None and hi < 0))
        return d

    # one profile in mu = lambda kappa_* per source, converted to every card
    hess_limits = {m: with_verdict(r) for m, r in
                   zip(MODELS, lag_limits_many(hess_sets, MODELS), strict=True)}
    both_limits = {m: with_verdict(r) for m, r in zip(
        MODELS, lag_limits_many([*hess_sets, (grb_data, grb_card)], MODELS), strict=True)}
    lines = ["| card | data | $\\lambda_\\mathrm{min}$ [s/TeV] | 95 % limits [s/TeV] | "
             "$\\Lambda$ sub. [$E_\\mathrm{P}$] | excludes $\\lambda = 0$ |",
             "|---|---|---|---|---|---|"]
    for m in MODELS:
        for what, r in (("H.E.S.S. runs", hess_limits[m]),
                        ("H.E.S.S. + GRB 090510", both_limits[m])):
            lines.append(f"| {m} | {what} | {fmt(r['lambda_min'])} | "
                         f"[{fmt(r['lambda_lim_low'])}, {fmt(r['lambda_lim_high'])}] | "
                         f"{fmt(r['Lambda_limit_subluminal_EP'])} | {r['excludes_zero']} |")
    display(Markdown("\n".join(lines)))
elif HAVE_DATA:
    display(Markdown(f"**No H.E.S.S. runs under `{DATA_DIR / HESS_PKS2155.folder}`**: this "
                     "part is skipped."))

# %% [markdown]
# ## Conclusion
#
# The cell below states what this run found, from the numbers computed above. For
# comparison, the published linear, subluminal 95 % limits from this burst are
# $\Lambda > 1.2\,E_\mathrm{P}$ (Abdo et al. 2009, from the 31 GeV photon with the most
# conservative emission start) and $\Lambda > 7.6\,E_\mathrm{P}$ (Vasileiou et al. 2013, the
# most stringent of their methods); the simulations of this burst in the seed paper
# (arXiv:2412.16048, sec. IV.A) gave $\Lambda < E_\mathrm{P}$ in all models.

# %%
# the published linear, subluminal 95 % limits quoted above [E_P]
PUBLISHED_EP = {"Abdo et al. (2009)": 1.2, "Vasileiou et al. (2013)": 7.6}
if HAVE_DATA:
    jp, jp_post = limits["JP"], post["JP"]
    text = [
        f"* {build['num_fit_events']} photons between {1e3 * GRB090510.fit_band[0]:g} and "
        f"{1e3 * GRB090510.fit_band[1]:g} GeV in $[{GRB090510.t_window[0]:g}, "
        f"{GRB090510.t_window[1]:g}]$ s after the trigger carry the lag; the template comes "
        f"from {build['num_template_events']} photons at "
        f"{1e3 * GRB090510.template_band[0]:g}–{1e3 * GRB090510.template_band[1]:g} GeV.",
        f"* JP: $\\lambda_\\mathrm{{min}} = {jp['lambda_min']:.2f}$ s/TeV, 95 % limits "
        f"$[{fmt(jp['lambda_lim_low'], '.2f')}, {fmt(jp['lambda_lim_high'], '.2f')}]$ s/TeV: "
        + ("no lag is detected (the interval contains $\\lambda = 0$)"
           if not jp["excludes_zero"] else "the interval excludes $\\lambda = 0$")
        + f"; $\\Lambda > {fmt(jp['Lambda_limit_subluminal_EP'])}\\,E_\\mathrm{{P}}$ "
        f"(subluminal) and $> {fmt(jp['Lambda_limit_superluminal_EP'])}\\,E_\\mathrm{{P}}$ "
        "(superluminal), frequentist.",
        f"* JP posterior: 95 % of it lies below $\\lambda = {jp_post['lambda_q95']:.2f}$ s/TeV, "
        f"so $\\Lambda > {fmt(jp_post['Lambda_bayes_subluminal_EP'])}\\,E_\\mathrm{{P}}$ "
        f"(subluminal; {fmt(jp_post['Lambda_bayes_superluminal_EP'])} $E_\\mathrm{{P}}$ "
        f"superluminal) under the uniform prior on ±{jp_post['prior_half_width']:.4g} s/TeV.",
    ]
    bounded = [m for m in MODELS if limits[m]["Lambda_limit_subluminal_EP"] is not None]
    if len(bounded) > 1:
        lo_m = min(bounded, key=lambda m: limits[m]["Lambda_limit_subluminal_EP"])
        hi_m = max(bounded, key=lambda m: limits[m]["Lambda_limit_subluminal_EP"])
        text.append(f"* Across the {len(MODELS)} cards the frequentist subluminal limits range "
                    f"from {fmt(limits[lo_m]['Lambda_limit_subluminal_EP'])} "
                    f"$E_\\mathrm{{P}}$ ({lo_m}) to "
                    f"{fmt(limits[hi_m]['Lambda_limit_subluminal_EP'])} $E_\\mathrm{{P}}$ "
                    f"({hi_m}): one profile in $\\mu = \\lambda\\kappa_*$, rescaled by each "
                    "card's $\\kappa_*(0.903)$.")
    for m in MODELS[1:]:
        r = post[m]
        text.append(f"* $\\ln B(\\mathrm{{{m}}}\\ \\mathrm{{vs}}\\ \\mathrm{{JP}}) = "
                    f"{r['ln_B_vs_JP']:+.2f}$, of the size of $\\ln(|\\kappa_\\mathrm{{JP}}|/"
                    f"|\\kappa_\\mathrm{{{m}}}|) = {fmt(r['ln_kappa_ratio'], '+.2f')}$, the "
                    "value one source gives under a wide common prior whatever the data: it "
                    "measures how the prior maps onto $\\mu$, and one burst cannot tell the "
                    "cards apart.")
    ours = jp["Lambda_limit_subluminal_EP"]
    if ours is not None:
        against = " and ".join(f"{'above' if ours > v else 'below'} the {v:g} "
                               f"$E_\\mathrm{{P}}$ of {who}" for who, v in PUBLISHED_EP.items())
        text.append(f"* Against the published limits: the JP limit here, {ours:.2f} "
                    f"$E_\\mathrm{{P}}$, is {against}; it rests on "
                    f"{build['num_fit_events']} photons of one selection (how it moves with the "
                    "selection is the `selection` part of `bayeslag real`).")
    if HAVE_HESS:
        h, hb = hess_limits["JP"], both_limits["JP"]
        text.append(
            f"* PKS 2155-304, {len(hess_sets)} H.E.S.S. runs with the IRF likelihood"
            + (" (fast mode: three of the 13 of the full command)" if FAST else "") + ", JP: "
            f"$\\lambda_\\mathrm{{min}} = {fmt(h['lambda_min'])}$ s/TeV, 95 % limits "
            f"$[{fmt(h['lambda_lim_low'])}, {fmt(h['lambda_lim_high'])}]$ s/TeV"
            + ("; no lag is detected." if not h["excludes_zero"] else
               "; the interval leaves $\\lambda = 0$ out. "
               + ("That is not taken for a propagation effect: GRB 090510 alone excludes "
                  f"$\\lambda = {fmt(h['lambda_min'])}$ s/TeV (its interval above), and the "
                  "most likely cause is the flare's own spectral evolution, which a model "
                  "with one constant spectrum can only read as a lag (README, *Results on "
                  "real photons*)."
                  if not (jp["lambda_lim_low"] or -np.inf) <= h["lambda_min"]
                  <= (jp["lambda_lim_high"] or np.inf) else
                  "GRB 090510's interval contains that value too.")))
        text.append(
            f"* H.E.S.S. runs and GRB 090510 together, JP: 95 % limits "
            f"$[{fmt(hb['lambda_lim_low'], '.2f')}, {fmt(hb['lambda_lim_high'], '.2f')}]$ "
            f"s/TeV, $\\Lambda > {fmt(hb['Lambda_limit_subluminal_EP'])}\\,E_\\mathrm{{P}}$ "
            f"(subluminal) against {fmt(jp['Lambda_limit_subluminal_EP'])} $E_\\mathrm{{P}}$ from "
            "the burst alone: "
            + ("the combination " + ("still contains" if not hb["excludes_zero"] else
                                     "excludes") + " $\\lambda = 0$, and the burst, "
               "at the larger $\\kappa_*$, sets the limit.")
        )
    display(Markdown("\n".join(text)))
else:
    display(Markdown(f"No data under `{DATA_DIR}`: nothing was computed."))
