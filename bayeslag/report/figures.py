"""Figures (the only matplotlib user besides the reports). Uses the non-interactive Agg backend."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from bayeslag._internal.jsonio import atomic_path
from bayeslag.cards import PAPER_MODELS, load
from bayeslag.physics import DEFAULT_COSMOLOGY, Cosmology, kappa_star

#: The six models the paper analyses (arXiv:2412.16048, sec. II.C and Fig. 1).

_STYLE = {
    "JP": dict(color="C0", ls="-"),
    "SpaM": dict(color="C1", ls="--"),
    "RekaP": dict(color="C2", ls="-."),
    "CInd": dict(color="C3", ls=":"),
    "DSR1": dict(color="C4", ls="-"),
    "DSR2": dict(color="C5", ls="--"),
}


def save_figure(fig: plt.Figure, path: str | Path) -> list[Path]:
    """Save as PNG and PDF next to each other (the suffix of ``path`` is replaced)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for suffix in (".png", ".pdf"):
        target = path.with_suffix(suffix)
        with atomic_path(target) as tmp:
            fig.savefig(tmp, dpi=150, bbox_inches="tight", format=suffix[1:])
        out.append(target)
    plt.close(fig)
    return out


def plot_kappa(path: str | Path, models: Sequence[str] = PAPER_MODELS,
               cosmo: Cosmology = DEFAULT_COSMOLOGY, z_max: float = 2.0,
               inset_z_max: float = 0.2) -> list[Path]:
    """The paper's Fig. 1: κ_*(z) of the given cards for 0 ≤ z ≤ z_max, low-z inset, identity.

    Returns the paths written (PNG and PDF).
    """
    z = np.linspace(0.0, z_max, 401)
    z_low = np.linspace(0.0, inset_z_max, 201)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    inset = ax.inset_axes((0.08, 0.52, 0.38, 0.42))
    for name in models:
        card = load(name)
        style = _STYLE.get(card.name, {})
        ax.plot(z, np.asarray(kappa_star(z, card, cosmo=cosmo)), label=card.name, **style)
        inset.plot(z_low, np.asarray(kappa_star(z_low, card, cosmo=cosmo)), **style)
    for a, zz in ((ax, z), (inset, z_low)):
        a.plot(zz, zz, color="0.6", lw=0.7, zorder=0)
        a.axhline(0.0, color="0.85", lw=0.5, zorder=0)
    ax.plot([], [], color="0.6", lw=0.7, label=r"$\kappa_* = z$")
    ax.set_xlabel("redshift $z$")
    ax.set_ylabel(r"$\kappa_*(z) = H_0\,\kappa(z)$")
    ax.set_xlim(0, z_max)
    ax.legend(loc="lower right", fontsize=8)
    inset.set_xlim(0, inset_z_max)
    inset.tick_params(labelsize=7)
    ax.set_title(f"H0 = {cosmo.H0:g} km/s/Mpc, Ωm = {cosmo.Om0:g}, ΩΛ = {cosmo.Ode0:g}",
                 fontsize=9)
    return save_figure(fig, path)


def plot_light_curve(events, bin_width_s: float, path: str | Path, *, title: str = "",
                     attribution: str = "") -> list[Path]:
    """Light curve: counts per bin of an event list against time, with Poisson error bars.

    Time in minutes from the first event; empty bins between runs are left out.
    """
    from bayeslag.events import light_curve

    edges, counts = light_curve(events, bin_width_s)
    centres = 0.5 * (edges[:-1] + edges[1:])
    keep = counts > 0
    t0 = edges[0]
    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    ax.errorbar((centres[keep] - t0) / 60.0, counts[keep] / bin_width_s * 60.0,
                yerr=np.sqrt(counts[keep]) / bin_width_s * 60.0, fmt="o", ms=3, lw=0.8)
    ax.set_xlabel("time since first event [min]")
    ax.set_ylabel(f"events per minute ({bin_width_s:g} s bins)")
    if title:
        ax.set_title(title, fontsize=9)
    if attribution:
        fig.text(0.01, -0.02, attribution, fontsize=6, color="0.4")
    return save_figure(fig, path)
