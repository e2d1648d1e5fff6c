"""Units at the edges of an event list: parsing, checking and converting column units.

Column units come from FITS ``TUNIT``/header keywords or CSV headers, or from the readers'
``time_unit=``/``energy_unit=`` options; :func:`parse_unit` reads one (FITS format first, then
astropy's generic format) and checks its kind, :func:`resolve_unit` reconciles the file with
the option, and :func:`convert` turns values into s, TeV or deg (an exact integer ratio is
applied as a division, so that the result is correctly rounded).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import astropy.units as u
import numpy as np
from astropy.utils.exceptions import AstropyWarning

from bayeslag.events.errors import EventListError

__all__ = ["convert", "parse_unit", "resolve_unit"]


def parse_unit(text: str | u.UnitBase, *, path: Any, column: str, kind: str) -> u.UnitBase:
    """A column unit (FITS format first, then generic), checked to be of ``kind``."""
    if isinstance(text, u.UnitBase):
        unit = text
    else:
        s = str(text).strip()
        unit = None
        # FITS units first (TUNIT strings), then astropy's generic format; deprecation
        # warnings of either parser say nothing about the data and are not passed on.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AstropyWarning)
            for fmt in ("fits", None):
                try:
                    unit = u.Unit(s, format=fmt, parse_strict="raise")
                    break
                except (ValueError, TypeError, KeyError, ArithmeticError, RecursionError):
                    continue
        if unit is None:
            shown = s if len(s) <= 40 else s[:39] + "…"
            raise EventListError(f"unknown unit {shown!r}", path=path, column=column)
    if not isinstance(unit, u.UnitBase):  # dex(TeV), mag, ...: values are not proportional
        raise EventListError(f"unit {unit.to_string()!r} is logarithmic; give the column in a "
                             "linear unit", path=path, column=column)
    targets = {"time": u.s, "energy": u.TeV, "angle": u.deg,
               "dimensionless": u.dimensionless_unscaled}
    if not unit.is_equivalent(targets[kind]):
        what = "dimensionless" if kind == "dimensionless" else f"a unit of {kind}"
        raise EventListError(f"unit {unit.to_string()!r} is not {what}", path=path,
                             column=column)
    factor = float(unit.to(targets[kind]))
    if not (math.isfinite(factor) and factor > 0):  # '1e400 TeV', '-1 TeV'
        raise EventListError(f"unit {unit.to_string()!r} has a scale that is not a positive "
                             "finite number", path=path, column=column)
    return unit


def resolve_unit(found: str | None, option: str | u.UnitBase | None, *, path: Any,
                 column: str, kind: str, option_name: str, hint: str
                 ) -> tuple[u.UnitBase, str]:
    """The unit of a column from the file and from an option; conflicting or missing → error."""
    f = parse_unit(found, path=path, column=column, kind=kind) if found else None
    o = parse_unit(option, path=path, column=column, kind=kind) if option is not None else None
    if f is not None and o is not None and f != o:
        raise EventListError(f"the file gives unit {f.to_string()!r} but {option_name}="
                             f"{o.to_string()!r}; remove the option or fix the file",
                             path=path, column=column)
    unit = f if f is not None else o
    if unit is None:
        raise EventListError(f"no unit for this column: {hint} or pass {option_name}=...",
                             path=path, column=column)
    return unit, "file" if f is not None else option_name


def convert(values: np.ndarray, unit: u.UnitBase, target: u.UnitBase) -> np.ndarray:
    """Values in ``unit`` converted to ``target`` ([unit] → [target]).

    An exact integer ratio is applied as such (a division by it, for correct rounding).
    """
    if unit == target:
        return values
    inverse = float(target.to(unit))
    # values beyond float64 become ±inf, which validation reports (no overflow warning here)
    with np.errstate(over="ignore", under="ignore"):
        if inverse > 1 and inverse.is_integer():
            return values / inverse
        return values * float(unit.to(target))
