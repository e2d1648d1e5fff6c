"""Reading the event files of one source and cutting them into the template and fit bands.

:func:`read_source_events` expands globs and reads one photon list (CSV, FT1) or several
H.E.S.S./GADF DL3 runs (concatenated by :func:`bayeslag.events.read_dl3_runs`);
:func:`check_bands` refuses overlapping or malformed bands and :func:`split_bands` cuts a
selected list into the template-band and fit-band events, counting each cut. Errors are
:class:`BuildError` (a ``ValueError``) whose ``field`` names the argument at fault, so that a
command line can name its option.
"""

from __future__ import annotations

import glob
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from bayeslag.events import (
    EventList,
    SelectionReport,
    read_dl3_runs,
    read_events,
    select_energy,
)

__all__ = [
    "MIN_FIT_EVENTS",
    "MIN_TEMPLATE_EVENTS",
    "BuildError",
    "SourceEvents",
    "check_bands",
    "expand_paths",
    "read_source_events",
    "split_bands",
    "template_band_edges",
]

#: Fewest template-band events a template is built from.
MIN_TEMPLATE_EVENTS = 5
#: Fewest fit-band events a card is written for (a spectrum is fitted to them).
MIN_FIT_EVENTS = 5

_FITS_SUFFIXES = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz", ".fts.gz")


class BuildError(ValueError):
    """A source card cannot be built as asked; ``field`` names the argument at fault."""

    def __init__(self, message: str, *, field: str = "") -> None:
        self.field = field
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        return (BuildError, (str(self),))


class SourceEvents(NamedTuple):
    """The events of one source as read: the list, and the DL3 run files it came from."""

    events: EventList
    paths: tuple[Path, ...]
    dl3: bool


def expand_paths(patterns: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Paths from names and glob patterns (``*``, ``?``, ``[...]``), sorted per pattern.

    A name that exists is taken as it is; a pattern that matches nothing is a
    :class:`BuildError`; a path given twice is an error.
    """
    out: list[Path] = []
    for pattern in patterns:
        text = os.fspath(pattern)
        if Path(text).exists() or not glob.has_magic(text):
            out.append(Path(text))
            continue
        matches = sorted(glob.glob(text))
        if not matches:
            raise BuildError(f"no file matches {text!r}", field="events")
        out.extend(Path(m) for m in matches)
    if not out:
        raise BuildError("no event files given", field="events")
    seen: set[str] = set()
    for p in out:
        key = str(p.resolve())
        if key in seen:
            raise BuildError(f"{p} is given twice", field="events")
        seen.add(key)
    return out


def _is_fits(path: Path) -> bool:
    return path.name.lower().endswith(_FITS_SUFFIXES)


def read_source_events(paths: Sequence[str | os.PathLike[str]], *, time_unit: Any = None,
                       energy_unit: Any = None, direction_unit: str | None = None,
                       on_bad: Any = "raise") -> SourceEvents:
    """Read the events of one source: one photon list, or one or more DL3 runs.

    Parameters
    ----------
    paths : sequence of str or Path
        Files or glob patterns (:func:`expand_paths`). Several files must all be DL3 FITS runs
        of one source (concatenated on the files' common time frame, s since MJDREF).
    time_unit, energy_unit : str or astropy unit, optional
        Units of a CSV's columns when its header has none (see :func:`read_events`).
    direction_unit : str, optional
        Unit of a CSV's RA/DEC columns when its header has none (e.g. ``'deg'`` for the
        Fermi-LAT photon lists, whose header is ``ENERGY,TIME,RA,DEC``).
    on_bad : {'raise', 'drop'}

    Returns
    -------
    SourceEvents
    """
    files = expand_paths(paths)
    fits_files = [p for p in files if _is_fits(p)]
    if len(files) > 1:
        if len(fits_files) != len(files):
            others = [str(p) for p in files if not _is_fits(p)]
            raise BuildError("several event files must all be DL3 FITS runs of one source; "
                             f"not FITS: {', '.join(others)}", field="events")
        return SourceEvents(read_dl3_runs(files, on_bad=on_bad), tuple(files), True)
    path = files[0]
    if fits_files:
        from astropy.io import fits

        events = read_events(path, on_bad=on_bad)
        try:
            header = fits.getheader(path, "EVENTS")
        except (OSError, KeyError):
            header = {}
        dl3 = "RA_PNT" in header and "DEC_PNT" in header
        return SourceEvents(events, (path,), dl3)
    events = read_events(path, time_unit=time_unit, energy_unit=energy_unit, on_bad=on_bad,
                         direction_unit=direction_unit)
    return SourceEvents(events, (path,), False)


def _band(value: Any, field: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise BuildError(f"{field}: expected two energies (low, high) [TeV], got {value!r}",
                         field=field) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise BuildError(f"{field}: expected 0 < low < high [TeV], got {lo!r}:{hi!r}",
                         field=field)
    return lo, hi


def check_bands(template_band: Any, fit_band: Any, keep_template_band: bool = False
                ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Validate the template and fit bands [TeV]; overlapping ones are refused.

    Overlapping bands would put the template photons into the lag fit as well (they are
    excluded by default); with ``keep_template_band`` an overlap is allowed and they are kept.

    Returns
    -------
    (template_band, fit_band)
        As float pairs.
    """
    tb = _band(template_band, "template_band")
    fb = _band(fit_band, "fit_band")
    if not keep_template_band and tb[0] < fb[1] and fb[0] < tb[1]:
        raise BuildError(f"template_band {tb[0]!r}:{tb[1]!r} TeV overlaps fit_band "
                         f"{fb[0]!r}:{fb[1]!r} TeV; the template photons are excluded from "
                         "the lag fit, so give disjoint bands (they may touch), or keep them "
                         "in the fit explicitly (keep_template_band)", field="template_band")
    return tb, fb


def template_band_edges(template_band: tuple[float, float], fit_band: tuple[float, float]
                        ) -> tuple[float, float]:
    """The template band's inclusive edges, given the fit band.

    Where the bands touch, the shared edge belongs to the fit band: the template edge moves
    in by one float64 ulp.
    """
    t_lo, t_hi = (float(x) for x in template_band)
    if t_hi == fit_band[0]:
        t_hi = float(np.nextafter(t_hi, 0.0))
    if t_lo == fit_band[1]:
        t_lo = float(np.nextafter(t_lo, math.inf))
    return t_lo, t_hi


def split_bands(events: EventList, template_band: tuple[float, float],
                fit_band: tuple[float, float], *, min_template: int = MIN_TEMPLATE_EVENTS,
                min_fit: int = MIN_FIT_EVENTS
                ) -> tuple[EventList, EventList, list[SelectionReport]]:
    """The template-band and fit-band events of a selected list, each counted.

    A photon on the shared edge of touching bands goes to the fit band only.

    Returns
    -------
    (template_events, fit_events, [template report, fit report])

    Raises
    ------
    BuildError
        Fewer than ``min_template`` / ``min_fit`` events in a band (naming the band, the count
        and the energy range of the events).
    """
    fit, fit_rep = select_energy(events, *fit_band)
    tmpl, tmpl_rep = select_energy(events, *template_band_edges(template_band, fit_band))
    tmpl_rep = SelectionReport("template_band", tmpl_rep.criterion, tmpl_rep.num_before,
                               tmpl_rep.num_kept, tmpl_rep.num_dropped)
    fit_rep = SelectionReport("fit_band", fit_rep.criterion, fit_rep.num_before,
                              fit_rep.num_kept, fit_rep.num_dropped)
    span = (f"the {len(events)} selected events span [{float(events.energy.min())!r}, "
            f"{float(events.energy.max())!r}] TeV")
    if tmpl.num_events < min_template:
        raise BuildError(f"template_band {template_band[0]!r}:{template_band[1]!r} TeV holds "
                         f"{tmpl.num_events} selected events, fewer than the {min_template} a "
                         f"template needs ({span})", field="template_band")
    if fit.num_events < min_fit:
        raise BuildError(f"fit_band {fit_band[0]!r}:{fit_band[1]!r} TeV holds "
                         f"{fit.num_events} selected events, fewer than the {min_fit} a "
                         f"lag fit needs ({span})", field="fit_band")
    return tmpl, fit, [tmpl_rep, fit_rep]
