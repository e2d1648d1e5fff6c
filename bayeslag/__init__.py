"""bayeslag: Bayesian tests of modified photon dispersion relations with gamma-ray time lags.

Importing the package turns on JAX's float64 mode (in :mod:`bayeslag._internal.config`, the one
place that does it). The physics layer is importable without numpyro or matplotlib.

Besides the cards and the physics (κ_*, delays, scales), the package offers its main jobs as
functions: :func:`simulate_events`, :func:`limits`, :func:`fit`, :func:`compare_models` and
:func:`reproduce`. They import the heavier layers only when called, and take event lists as
``(events, source)`` pairs where ``events`` is an :class:`bayeslag.events.EventList`, a path
of an event file, or :class:`bayeslag.likelihood.EventData`, and ``source`` a source card,
its name or its path. The layers themselves (``bayeslag.events``, ``.sources``,
``.likelihood``, ``.frequentist``, ``.numpyro_models``, ``.inference``, ``.evidence``,
``.compare``, ``.study``, ``.report``, ``.workflows``) are the reference API.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bayeslag._internal import config  # noqa: F401  (float64 before anything touches JAX)
from bayeslag._internal.config import Float64Error, require_x64
from bayeslag.cards import CardError, DispersionCard, Term, available, load, load_file
from bayeslag.physics import (
    DEFAULT_COSMOLOGY,
    PLANCK_ENERGY_GEV,
    Cosmology,
    delay,
    kappa_basis,
    kappa_star,
    lambda_from_scale,
    lambda_planck,
    scale_from_lambda,
)

__version__ = "0.1.0"


# ----------------------------------------------------------------------------------------------
# entry points (lazy: importing bayeslag stays light)


def _pairs(data: Sequence[tuple[Any, Any]], *, on_outside: str = "raise"
           ) -> list[tuple[Any, Any]]:
    """(EventData, SourceCard) pairs from (events, source) pairs of lists, paths or data."""
    from bayeslag.events import EventList, read_events
    from bayeslag.likelihood import EventData, event_data
    from bayeslag.sources import load as load_source

    pairs = []
    for events, source in data:
        card = load_source(source)
        if isinstance(events, str | Path):
            events = read_events(events)
        if isinstance(events, EventList):
            events = event_data(events, card, on_outside=on_outside)
        elif not isinstance(events, EventData):
            raise TypeError(f"events must be an EventList, a path or EventData, got "
                            f"{type(events).__name__}")
        pairs.append((events, card))
    if not pairs:
        raise ValueError("give at least one (events, source) pair")
    return pairs


def simulate_events(source: Any, model: Any, lam: float, *, seed: int = 0, **options: Any
                    ) -> Any:
    """Simulate event lists of a source with the lag of a card (:func:`bayeslag.simulate.simulate`).

    Parameters
    ----------
    source : SourceCard, name or path
    model : DispersionCard, name or path
    lam : float
        λ [s TeV^-I]; Δt = λ κ_*(z) (I+1)/2 (E^I − E_ref^I).
    seed : int
        PRNG seed.
    **options
        ``boost``, ``num_realizations``, ``mode``, ``params``, ``cosmo``, ``intrinsic_lag``
        (τ [s TeV^-I] in the source frame).

    Returns
    -------
    SimulatedBatch
    """
    from bayeslag.simulate import simulate

    return simulate(seed, source, model, lam, **options)


def limits(data: Sequence[tuple[Any, Any]], model: Any, *, on_outside: str = "raise",
           **options: Any) -> Any:
    """The paper's frequentist λ_min and 95 % limits (:func:`bayeslag.frequentist.lag_limits`).

    Parameters
    ----------
    data : sequence of (events, source)
        One source or several combined.
    model : DispersionCard, name or path
    on_outside : {"raise", "drop"}
        Events outside a source's window: error, or drop them (counted).
    **options
        ``params``, ``cosmo``.

    Returns
    -------
    LagLimits
    """
    from bayeslag.frequentist import lag_limits

    return lag_limits(_pairs(data, on_outside=on_outside), model, **options)


def fit(data: Sequence[tuple[Any, Any]], model: Any, *, out_dir: str | Path,
        on_outside: str = "raise", **options: Any) -> dict[str, Any]:
    """NUTS posterior of a card, written to ``out_dir`` (:func:`bayeslag.workflows.run_fit`).

    Parameters
    ----------
    data : sequence of (events, source)
        One source or several combined.
    model : DispersionCard, name or path
    out_dir : path
        Folder for ``posterior.nc``, ``summary.json``, ``provenance.json`` and the dashboard.
    on_outside : {"raise", "drop"}
    **options
        As :func:`bayeslag.workflows.run_fit` (priors, sampler settings, cosmology,
        ``intrinsic="per-source"|"hierarchical"``, ``likelihood``).

    Returns
    -------
    dict
        The summary (``summary.json``).
    """
    from bayeslag.workflows import run_fit

    return run_fit(_pairs(data, on_outside=on_outside), model, out_dir=out_dir, **options)


def compare_models(data: Sequence[tuple[Any, Any]], models: Sequence[Any], *,
                   out_dir: str | Path | None = None, on_outside: str = "raise",
                   **options: Any) -> Any:
    """Evidences and Bayes factors between cards (:func:`bayeslag.compare.compare_models`).

    Parameters
    ----------
    data : sequence of (events, source)
    models : sequence of cards, names or paths
        The first is the reference; ``"nolag"`` is λ = 0.
    out_dir : path, optional
        If given, the report is written there (:func:`bayeslag.workflows.run_compare`).
    on_outside : {"raise", "drop"}
    **options
        As :func:`bayeslag.compare.compare_models`.

    Returns
    -------
    Comparison
    """
    pairs = _pairs(data, on_outside=on_outside)
    if out_dir is None:
        from bayeslag.compare import compare_models as compare

        return compare(pairs, models, **options)
    from bayeslag.workflows import run_compare

    return run_compare(pairs, models, out_dir=out_dir, **options)[0]


def reproduce(out_dir: str | Path, **options: Any) -> dict[str, Any]:
    """The paper's study end to end (:func:`bayeslag.workflows.reproduce`)."""
    from bayeslag.workflows import reproduce as run

    return run(out_dir, **options)

__all__ = [
    "DEFAULT_COSMOLOGY",
    "PLANCK_ENERGY_GEV",
    "CardError",
    "Cosmology",
    "DispersionCard",
    "Float64Error",
    "Term",
    "__version__",
    "available",
    "compare_models",
    "delay",
    "fit",
    "kappa_basis",
    "kappa_star",
    "lambda_from_scale",
    "lambda_planck",
    "limits",
    "load",
    "load_file",
    "reproduce",
    "require_x64",
    "scale_from_lambda",
    "simulate_events",
]
