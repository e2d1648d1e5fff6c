"""Figures of the intrinsic-lag study (``bayeslag intrinsic``, results/intrinsic/)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["joint_scatter"]


def joint_scatter(path: str | Path, panels: Sequence[tuple[str, np.ndarray, np.ndarray]],
                  xlabel: str, ylabel: str) -> Path:
    """Posterior draws of two quantities, one panel per fit (PNG).

    Parameters
    ----------
    path : output file
    panels : (title, x draws, y draws) per panel
    xlabel, ylabel : axis labels with units
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8), squeeze=False)
    for ax, (title, x, y) in zip(axes[0], panels, strict=True):
        ax.plot(x, y, ".", ms=1.5, alpha=0.35)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
