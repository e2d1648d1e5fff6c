"""bayeslag: Bayesian tests of modified photon dispersion relations with gamma-ray time lags.

Importing the package turns on JAX's float64 mode (in :mod:`bayeslag._internal.config`, the one
place that does it). The physics layer is importable without numpyro or matplotlib.

Besides the cards and the physics (κ_*, delays, scales), the package offers its main jobs as
functions, so that a notebook needs one import (``import bayeslag as bl``):

* ``bl.simulate(source, model, lam, seed=0)`` (also :func:`simulate_events`) — ``bayeslag
  simulate``;
* ``bl.limits(data, model)`` — ``bayeslag limits`` (one card, or a list of cards at once);
* ``bl.fit(data, model, out_dir=...)`` — ``bayeslag fit``;
* ``bl.compare(data, models)`` (also :func:`compare_models`) — ``bayeslag compare``;
* :func:`reproduce` — ``bayeslag reproduce``.

They import the heavier layers only when called, and take event lists as ``(events, source)``
pairs where ``events`` is an :class:`bayeslag.events.EventList`, a path of an event file, or
:class:`bayeslag.likelihood.EventData`, and ``source`` a source card, its name or its path.
``bl.simulate`` and ``bl.compare`` are the modules :mod:`bayeslag.simulate` and
:mod:`bayeslag.compare` themselves (``bl.simulate.simulate``, ``bl.compare.Comparison``, ...
are unchanged), made callable: calling the module calls :func:`simulate_events` /
:func:`compare_models`. They are resolved on first access (module ``__getattr__``), so
``import bayeslag`` stays light: it loads JAX (for its float64 switch) and the cards and
physics, nothing of the likelihood, numpyro, astropy or the workflows.

Physical values may be astropy Quantities wherever the physics takes a number in a documented
unit (energies in TeV, Λ in GeV, λ in s TeV^-I, H0 in km/s/Mpc, redshift dimensionless); a
Quantity of the wrong dimension is refused naming the argument (:mod:`bayeslag.physics`). A
``cosmo`` may be a :class:`Cosmology` or an astropy ``FlatLambdaCDM``.

The layers themselves (``bayeslag.events``, ``.sources``, ``.likelihood``, ``.frequentist``,
``.numpyro_models``, ``.inference``, ``.evidence``, ``.compare``, ``.study``, ``.report``,
``.workflows``) are the reference API.
"""

from __future__ import annotations

import importlib
import os
import sys
import types
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bayeslag._internal import config  # noqa: F401  (float64 before anything touches JAX)
from bayeslag._internal.config import Float64Error, require_x64
from bayeslag._internal.quantities import as_value, has_quantity, lag_unit
from bayeslag.cards import CardError, DispersionCard, Term, available, load, load_file
from bayeslag.physics import (
    DEFAULT_COSMOLOGY,
    PLANCK_ENERGY_GEV,
    Cosmology,
    as_cosmology,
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


def _cosmo_option(options: dict[str, Any]) -> dict[str, Any]:
    """``options`` with its ``cosmo`` (if any) checked: a Cosmology or an astropy cosmology."""
    if "cosmo" in options:
        options = {**options, "cosmo": as_cosmology(options["cosmo"])}
    return options


def simulate_events(source: Any, model: Any, lam: Any, *, seed: int = 0, **options: Any
                    ) -> Any:
    """Simulate event lists of a source with the lag of a card (:func:`bayeslag.simulate.simulate`).

    Example: ``batch = bl.simulate("grb090510_lat", "JP", 34.6, seed=1, boost=10)``.

    Parameters
    ----------
    source : SourceCard, name or path
    model : DispersionCard, name or path (or None: no dispersion, ``lam`` = 0)
    lam : float [s TeV^-I] or astropy Quantity (``34.6 * u.s / u.TeV``)
        λ; Δt = λ κ_*(z) (I+1)/2 (E^I − E_ref^I).
    seed : int
        PRNG seed.
    **options
        ``boost``, ``num_realizations``, ``mode``, ``params``, ``cosmo`` (a Cosmology or an
        astropy FlatLambdaCDM), ``intrinsic_lag`` (τ [s TeV^-I] in the source frame, or a
        Quantity).

    Returns
    -------
    SimulatedBatch
    """
    from bayeslag.simulate import simulate

    if has_quantity(lam) or has_quantity(options.get("intrinsic_lag")):
        order = 1 if model is None else load(model).order
        lam = as_value(lam, lag_unit(order), "lam", f"λ of an order-{order} card")
        if "intrinsic_lag" in options:
            options["intrinsic_lag"] = as_value(options["intrinsic_lag"], lag_unit(order),
                                                "intrinsic_lag", f"τ of order {order}")
    return simulate(seed, source, model, lam, **_cosmo_option(options))


def _is_one_card(model: Any) -> bool:
    return isinstance(model, str | os.PathLike | DispersionCard)


def limits(data: Sequence[tuple[Any, Any]], model: Any, *, on_outside: str = "raise",
           **options: Any) -> Any:
    """The paper's frequentist λ_min and 95 % limits, as ``bayeslag limits`` computes them.

    Example: ``bl.limits([("events.csv", "grb090510_lat")], "JP").to_dict()``.

    One card: :func:`bayeslag.frequentist.lag_limits`; a list of cards:
    :func:`bayeslag.frequentist.lag_limits_many` (the likelihood profiled once, as
    ``bayeslag limits --model JP,SpaM``).

    Parameters
    ----------
    data : sequence of (events, source)
        One source or several combined.
    model : DispersionCard, name or path, or a list of them
    on_outside : {"raise", "drop"}
        Events outside a source's window: error, or drop them (counted).
    **options
        ``params`` (the card's parameter values; for a list of cards a mapping card name →
        values), ``cosmo`` (a Cosmology or an astropy FlatLambdaCDM), ``num_grid``, ``span``.

    Returns
    -------
    LagLimits, or a list of LagLimits (one per card, in order) for a list of cards
    """
    from bayeslag.frequentist import lag_limits, lag_limits_many

    pairs = _pairs(data, on_outside=on_outside)
    if _is_one_card(model):
        return lag_limits(pairs, model, **_cosmo_option(options))
    return lag_limits_many(pairs, list(model), **_cosmo_option(options))


def fit(data: Sequence[tuple[Any, Any]], model: Any, *, out_dir: str | Path,
        on_outside: str = "raise", **options: Any) -> dict[str, Any]:
    """NUTS posterior of a card, written to ``out_dir`` (:func:`bayeslag.workflows.run_fit`).

    Example: ``summary = bl.fit([("events.csv", "grb090510_lat")], "JP", out_dir="fit_jp")``.

    Parameters
    ----------
    data : sequence of (events, source)
        One source or several combined.
    model : DispersionCard, name or path
    out_dir : path
        Folder for ``posterior.nc``, ``summary.json``, ``provenance.json`` and the dashboard.
    on_outside : {"raise", "drop"}
    **options
        As :func:`bayeslag.workflows.run_fit` (priors, sampler settings, ``cosmo`` (a
        Cosmology or an astropy FlatLambdaCDM), ``intrinsic="per-source"|"hierarchical"``,
        ``likelihood``).

    Returns
    -------
    dict
        The summary (``summary.json``).
    """
    from bayeslag.workflows import run_fit

    return run_fit(_pairs(data, on_outside=on_outside), model, out_dir=out_dir,
                   **_cosmo_option(options))


def compare_models(data: Sequence[tuple[Any, Any]], models: Sequence[Any], *,
                   out_dir: str | Path | None = None, on_outside: str = "raise",
                   **options: Any) -> Any:
    """Evidences and Bayes factors between cards (:func:`bayeslag.compare.compare_models`).

    Example: ``bl.compare([("events.csv", "grb090510_lat")], ["JP", "DSR2", "nolag"])``.

    Parameters
    ----------
    data : sequence of (events, source)
    models : sequence of cards, names or paths
        The first is the reference; ``"nolag"`` is λ = 0.
    out_dir : path, optional
        If given, the report is written there (:func:`bayeslag.workflows.run_compare`).
    on_outside : {"raise", "drop"}
    **options
        As :func:`bayeslag.compare.compare_models` (``methods``, priors, sampler settings,
        ``cosmo``: a Cosmology or an astropy FlatLambdaCDM, ...).

    Returns
    -------
    Comparison
    """
    pairs = _pairs(data, on_outside=on_outside)
    options = _cosmo_option(options)
    if out_dir is None:
        from bayeslag.compare import compare_models as compare

        return compare(pairs, models, **options)
    from bayeslag.workflows import run_compare

    return run_compare(pairs, models, out_dir=out_dir, **options)[0]


def reproduce(out_dir: str | Path, **options: Any) -> dict[str, Any]:
    """The paper's study end to end (:func:`bayeslag.workflows.reproduce`).

    Example: ``bl.reproduce("results/mine", realizations=10)``.
    """
    from bayeslag.workflows import reproduce as run

    return run(out_dir, **_cosmo_option(options))


# ----------------------------------------------------------------------------------------------
# bl.simulate and bl.compare: the layer modules, callable (resolved lazily)


class _SimulateModule(types.ModuleType):
    """The module :mod:`bayeslag.simulate`, callable as :func:`bayeslag.simulate_events`."""

    def __call__(self, source: Any, model: Any, lam: Any, *, seed: int = 0, **options: Any
                 ) -> Any:
        """Simulate event lists of a source with the lag of a card (``bayeslag simulate``).

        Example: ``batch = bl.simulate("grb090510_lat", "JP", 34.6, seed=1, boost=10)``.

        The same as :func:`bayeslag.simulate_events` (its parameters); the module's own
        function keeps its signature: ``bl.simulate.simulate(seed, source, model, lam)``.
        """
        return simulate_events(source, model, lam, seed=seed, **options)


class _CompareModule(types.ModuleType):
    """The module :mod:`bayeslag.compare`, callable as :func:`bayeslag.compare_models`."""

    def __call__(self, data: Sequence[tuple[Any, Any]], models: Sequence[Any], *,
                 out_dir: str | Path | None = None, on_outside: str = "raise",
                 **options: Any) -> Any:
        """Evidences and Bayes factors between cards (``bayeslag compare``).

        Example: ``bl.compare([("events.csv", "grb090510_lat")], ["JP", "DSR2", "nolag"])``.

        The same as :func:`bayeslag.compare_models` (its parameters); the module's own
        function keeps its signature: ``bl.compare.compare_models(event_data_pairs, models)``.
        """
        return compare_models(data, models, out_dir=out_dir, on_outside=on_outside, **options)


_CALLABLE_LAYERS: dict[str, type[types.ModuleType]] = {
    "simulate": _SimulateModule,
    "compare": _CompareModule,
}


class _Package(types.ModuleType):
    """The class of the ``bayeslag`` module: callable ``simulate``/``compare`` submodules.

    The import system binds a submodule to its package with ``setattr`` whichever import
    loads it (``import bayeslag.simulate``, ``from bayeslag.simulate import ...``); the
    module gets its callable class there.
    """

    def __setattr__(self, name: str, value: Any) -> None:
        kind = _CALLABLE_LAYERS.get(name)
        if (kind is not None and type(value) is types.ModuleType
                and value.__name__ == f"{self.__name__}.{name}"):
            value.__class__ = kind
        super().__setattr__(name, value)


def __getattr__(name: str) -> Any:
    """``bayeslag.simulate`` / ``bayeslag.compare``: the (callable) layer module.

    Imported on first access, so that ``import bayeslag`` does not load the likelihood layers.
    """
    if name in _CALLABLE_LAYERS:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_CALLABLE_LAYERS})


sys.modules[__name__].__class__ = _Package
for _name in _CALLABLE_LAYERS:  # a layer imported before this point (never, normally)
    if f"{__name__}.{_name}" in sys.modules:
        setattr(sys.modules[__name__], _name, sys.modules[f"{__name__}.{_name}"])
del _name

__all__ = [
    "DEFAULT_COSMOLOGY",
    "PLANCK_ENERGY_GEV",
    "CardError",
    "Cosmology",
    "DispersionCard",
    "Float64Error",
    "Term",
    "__version__",
    "as_cosmology",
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
