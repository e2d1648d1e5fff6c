"""Figures of the real-data analyses (``bayeslag real``): light curve with template, λ posteriors.

:func:`plot_template` draws the template-band photons (histogram), the data-driven template
C(t) normalised to their number, and the fit-band photons' energies against time;
:func:`plot_lambda_posteriors` draws the grid posteriors of λ of several cards, one panel per
card (λ in its own units, s TeV^-I). Both save PNG and PDF (``save_figure``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from bayeslag.report.figures import save_figure  # sets the Agg backend

__all__ = ["plot_lambda_posteriors", "plot_template"]


def plot_template(path: str | Path, template: Any, t_min: float, t_max: float,
                  template_times: np.ndarray, fit_times: np.ndarray, fit_energies: np.ndarray,
                  *, title: str = "", template_band: tuple[float, float] | None = None,
                  attribution: str = "", bins: int = 60) -> list[Path]:
    """The template-band light curve with its template, and the fit-band photons.

    Parameters
    ----------
    path : str or Path
        Output stem (``.png`` and ``.pdf`` are written).
    template : template pytree
        C(t) with ``density`` and ``integral`` (any kind of :mod:`bayeslag.sources`).
    t_min, t_max : float [s]
    template_times : array [s]
        Times of the template-band photons.
    fit_times, fit_energies : arrays [s], [TeV]
        The lag-fit photons.
    title, attribution : str
    template_band : (float, float) [TeV], optional
        For the legend.
    bins : int
        Histogram bins of the template-band photons.

    Returns
    -------
    list of Path
    """
    import jax.numpy as jnp

    t = np.linspace(t_min, t_max, 1200)
    dens = np.asarray(template.density(jnp.asarray(t)))
    mass = float(template.integral(jnp.asarray(t_min), jnp.asarray(t_max)))
    width = (t_max - t_min) / bins
    scale = template_times.size * width / mass if mass > 0 else 0.0
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True,
                                   gridspec_kw={"height_ratios": [3, 2]})
    band = (f" ({template_band[0]:g}–{template_band[1]:g} TeV)" if template_band else "")
    ax1.hist(template_times, bins=bins, range=(t_min, t_max), histtype="step", color="0.3",
             label=f"template-band photons{band}: {template_times.size}")
    ax1.plot(t, dens * scale, color="C0", lw=1.6, label="template C(t), scaled")
    ax1.set_ylabel(f"photons per {width:.3g} s")
    ax1.legend(loc="upper right", fontsize=8)
    if title:
        ax1.set_title(title, fontsize=10)
    ax2.scatter(fit_times, fit_energies, s=9, color="C3",
                label=f"fit-band photons: {fit_times.size}")
    ax2.set_yscale("log")
    ax2.set_xlabel("time after the reference [s]")
    ax2.set_ylabel("energy [TeV]")
    ax2.legend(loc="upper right", fontsize=8)
    ax2.set_xlim(t_min, t_max)
    if attribution:
        fig.text(0.01, 0.005, attribution, fontsize=6, color="0.4")
    fig.tight_layout()
    written = save_figure(fig, path)
    plt.close(fig)
    return written


def plot_lambda_posteriors(path: str | Path, posteriors: Mapping[str, Any],
                           orders: Mapping[str, int], *, title: str = "",
                           marks: Mapping[str, Sequence[float]] | None = None) -> list[Path]:
    """Grid posteriors p(λ | D) of several cards, one panel each.

    Parameters
    ----------
    path : str or Path
        Output stem.
    posteriors : mapping name -> GridPosterior
    orders : mapping name -> order I (for the axis unit)
    title : str
    marks : mapping name -> λ values to mark (e.g. the 5 % and 95 % quantiles)

    Returns
    -------
    list of Path
    """
    names = list(posteriors)
    ncol = 3 if len(names) > 4 else max(len(names), 1)
    nrow = -(-len(names) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.3 * ncol, 2.6 * nrow), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        post = posteriors[name]
        lam, w = np.asarray(post.lam), np.asarray(post.weight)
        dl = np.gradient(lam)
        ax.plot(lam, w / np.where(dl > 0, dl, np.inf), color="C0", lw=1.3)
        for x in (marks or {}).get(name, ()):
            ax.axvline(x, color="C3", lw=0.8, ls="--")
        ax.axvline(0.0, color="0.5", lw=0.6)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(f"λ [s TeV$^{{-{orders[name]}}}$]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_yticks([])
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    written = save_figure(fig, path)
    plt.close(fig)
    return written
