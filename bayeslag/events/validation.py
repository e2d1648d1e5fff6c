"""Validation of an event list, and the parsing of the scalar and window arguments.

:func:`validate` checks every row for values the likelihood cannot use (NaN or infinite
columns, non-positive energies, events outside a time or energy window) and raises or drops
them with a counted note; it warns with :class:`EnergyUnitWarning` when the median energy is
outside [``ENERGY_WARN_LOW_TEV``, ``ENERGY_WARN_HIGH_TEV``] (see :mod:`bayeslag.events`).
:func:`scalar_value` and :func:`fmt_float` read float-or-Quantity arguments and write floats
in messages for the selections and summaries too.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Literal

import astropy.units as u
import numpy as np

from bayeslag.events.errors import EnergyUnitWarning, EventListError, origin_path

__all__ = [
    "ENERGY_WARN_HIGH_TEV",
    "ENERGY_WARN_LOW_TEV",
    "OnBad",
    "fmt_float",
    "scalar_value",
    "validate",
]

#: Median energy [TeV] above which a list is suspected to be in GeV/MeV (1 PeV).
ENERGY_WARN_HIGH_TEV = 1e3
#: Median energy [TeV] below which a list is suspected to be mislabelled (10 MeV).
ENERGY_WARN_LOW_TEV = 1e-5

OnBad = Literal["raise", "drop"]


def _plural(n: int, word: str = "event") -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def fmt_float(x: float) -> str:
    """A float as written in notes and messages (its repr, all digits)."""
    return repr(float(x))


def _window(value: Any, unit: u.UnitBase, what: str) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise EventListError(f"{what} must be a pair (low, high), got {value!r}") from None
    lo_f = scalar_value(lo, unit, f"{what}[0]", allow_none=True)
    hi_f = scalar_value(hi, unit, f"{what}[1]", allow_none=True)
    lo_f = -math.inf if lo_f is None else lo_f
    hi_f = math.inf if hi_f is None else hi_f
    if not lo_f <= hi_f:
        raise EventListError(f"{what} has low {lo_f!r} > high {hi_f!r}")
    return lo_f, hi_f


def scalar_value(value: Any, unit: u.UnitBase, what: str, *, allow_none: bool = False
                 ) -> float | None:
    """A float [unit] from a float or a Quantity (None where allowed); NaN is an error."""
    if value is None:
        if allow_none:
            return None
        raise EventListError(f"{what}: a value is required")
    if isinstance(value, u.Quantity):
        try:
            out = float(value.to_value(unit))
        except u.UnitConversionError:
            raise EventListError(f"{what}: unit {value.unit} is not convertible to "
                                 f"{unit}") from None
    elif isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise EventListError(f"{what}: expected a number [{unit}] or a Quantity, got "
                             f"{type(value).__name__} {value!r}")
    else:
        out = float(value)
    if math.isnan(out):
        raise EventListError(f"{what}: got NaN")
    return out


def validate(events: Any, *, t_window: tuple[Any, Any] | None = None,
             e_window: tuple[Any, Any] | None = None, on_bad: OnBad = "raise") -> Any:
    """Check an event list for values the likelihood cannot use; raise or drop them, counted.

    Checks all rows (mask-False padding included): NaN or infinite times, energies, weights
    and directions; zero or negative energies; events outside ``t_window`` [s, the list's frame]
    or ``e_window`` [TeV] (inclusive bounds; floats or Quantities; None for an open side).
    An empty list (no rows, or no mask-True rows) is always an error. Finally warns with
    :class:`EnergyUnitWarning` when the median energy is outside
    [``ENERGY_WARN_LOW_TEV``, ``ENERGY_WARN_HIGH_TEV``] (module doc).

    Parameters
    ----------
    events : EventList
        (Typed ``Any``: this module sits below :mod:`bayeslag.events.container`, whose
        conversions validate what they build, and so does not import it.)
    t_window : (float, float) [s] or None
    e_window : (float, float) [TeV] or None
    on_bad : {'raise', 'drop'}
        ``'raise'``: an :class:`EventListError` that says how many events and which column;
        ``'drop'``: the bad events are removed and each reason is counted in ``meta.notes``.

    Returns
    -------
    EventList
        ``events`` itself when nothing is wrong, else the filtered copy (``on_bad='drop'``).
    """
    if on_bad not in ("raise", "drop"):
        raise ValueError(f"on_bad must be 'raise' or 'drop', got {on_bad!r}")
    where = origin_path(events.meta)
    if len(events) == 0 or events.num_events == 0:
        extra = "" if len(events) == 0 else f" (none of its {len(events)} rows has mask True)"
        raise EventListError(f"event list is empty{extra}", path=where)
    tw = _window(t_window, u.s, "t_window")
    ew = _window(e_window, u.TeV, "e_window")

    checks: list[tuple[str, str, np.ndarray]] = []
    columns = [("time", events.time), ("energy", events.energy), ("weight", events.weight),
               ("ra", events.ra), ("dec", events.dec)]
    for name, arr in columns:
        if arr is None:
            continue
        checks.append((f"NaN {name}", name, np.isnan(arr)))
        checks.append((f"infinite {name}", name, np.isinf(arr)))
    checks.append(("zero or negative energy", "energy", events.energy <= 0))
    if tw is not None:
        checks.append((f"time outside [{fmt_float(tw[0])}, {fmt_float(tw[1])}] s", "time",
                       (events.time < tw[0]) | (events.time > tw[1])))
    if ew is not None:
        checks.append((f"energy outside [{fmt_float(ew[0])}, {fmt_float(ew[1])}] TeV", "energy",
                       (events.energy < ew[0]) | (events.energy > ew[1])))

    out = events
    if on_bad == "raise":
        problems = [(label, col, int(np.count_nonzero(bad))) for label, col, bad in checks]
        problems = [p for p in problems if p[2]]
        if problems:
            text = "; ".join(f"{_plural(n)} with {label} (column '{col}')"
                             for label, col, n in problems)
            cols = {p[1] for p in problems}
            raise EventListError(f"{text}; fix the input or pass on_bad='drop' to drop them "
                                 "with a counted note", path=where,
                                 column=cols.pop() if len(cols) == 1 else None)
    else:
        dropped = np.zeros(len(events), dtype=bool)
        notes = []
        for label, _col, bad in checks:
            new = int(np.count_nonzero(bad & ~dropped))
            if new:
                notes.append(f"dropped {_plural(new)} with {label}")
                dropped |= bad
        if notes:
            out = events._take(~dropped, *notes)
            if len(out) == 0 or out.num_events == 0:
                raise EventListError("event list is empty after " + "; ".join(notes),
                                     path=where)

    energies = out.energy if out.mask is None else out.energy[out.mask]
    with np.errstate(over="ignore"):  # two middle values near the float64 maximum
        median = float(np.median(energies))
    if median > ENERGY_WARN_HIGH_TEV:
        warnings.warn(
            f"{where or 'event list'}: median energy {median:.3g} TeV is above "
            f"{ENERGY_WARN_HIGH_TEV:g} TeV (1 PeV); the energies look like GeV or MeV values "
            "labelled TeV: check the unit of the energy column", EnergyUnitWarning,
            stacklevel=2)
    elif median < ENERGY_WARN_LOW_TEV:
        warnings.warn(
            f"{where or 'event list'}: median energy {median:.3g} TeV is below "
            f"{ENERGY_WARN_LOW_TEV:g} TeV (10 MeV); the energies look like TeV or GeV values "
            "labelled MeV or eV: check the unit of the energy column", EnergyUnitWarning,
            stacklevel=2)
    return out
