"""Selection options shared by the commands that read events (``events``, ``source build``).

Two lines wire them into a command::

    add_selection_options(p)                      # in register()
    events = apply_selection_args(events, args)   # after reading the events

``--ra/--dec`` (ON centre, default the file's source position), ``--on-region DEG|psf[:K]``
(fixed radius, or the energy-dependent LAT region min(r_max, K θ68(E)), K = 1.6 by default),
``--on-region-max DEG`` (r_max of the PSF region, 5°), ``--reference-time T`` (seconds in
the file's time frame, e.g. a Fermi MET trigger time, or ``mjd:X`` in the file's time
system), ``--t-window LO:HI`` (s relative to the reference; write ``--t-window=-1:5`` when LO
is negative) and ``--e-range LO:HI`` (TeV). With a selection the times become relative to the
reference time. Errors are :class:`~bayeslag.cli._common.CLIError` naming the option.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from bayeslag.cli._common import CLIError, cli_message, finite_float

__all__ = ["OPTION_OF_FIELD", "add_selection_options", "apply_selection_args",
           "parse_range", "selection_cli_error", "selection_from_args"]

#: The option of each :class:`bayeslag.events.Selection` field (for error messages).
OPTION_OF_FIELD = {"ra_deg": "--ra", "dec_deg": "--dec", "on_radius_deg": "--on-region",
                   "on_psf_k": "--on-region", "on_radius_max_deg": "--on-region-max",
                   "reference_s": "--reference-time", "reference_mjd": "--reference-time",
                   "t_window": "--t-window", "e_range_tev": "--e-range"}
_DEST = {"--ra": "ra", "--dec": "dec", "--on-region": "on_region",
         "--on-region-max": "on_region_max", "--reference-time": "reference_time",
         "--t-window": "t_window", "--e-range": "e_range"}


def parse_range(text: str | None, option: str, unit: str) -> tuple[float, float] | None:
    """``LO:HI`` as two finite numbers with LO < HI (None stays None); else CLIError."""
    if text is None:
        return None
    parts = str(text).split(":")
    if len(parts) != 2:
        raise CLIError(f"{option} expects LO:HI [{unit}], got {text!r}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise CLIError(f"{option} expects LO:HI [{unit}] with numbers, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise CLIError(f"{option} expects finite numbers, got {text!r}")
    if not lo < hi:
        raise CLIError(f"{option} {text}: LO {lo:g} must be below HI {hi:g} {unit}")
    return lo, hi


def add_selection_options(p: argparse.ArgumentParser) -> None:
    """Add ``--ra --dec --on-region --on-region-max --reference-time --t-window --e-range``."""
    g = p.add_argument_group("selection")
    g.add_argument("--ra", type=finite_float, default=None, metavar="DEG",
                   help="ON-region centre RA [deg] (default: the file's source position)")
    g.add_argument("--dec", type=finite_float, default=None, metavar="DEG",
                   help="ON-region centre Dec [deg]")
    g.add_argument("--on-region", default=None, metavar="DEG|psf[:K]",
                   help="keep events within DEG of the centre, or within the approximate "
                   "Fermi-LAT Pass 8 PSF radius min(r_max, K·θ68(E)) (psf: K = 1.6, ~95 %%)")
    g.add_argument("--on-region-max", type=finite_float, default=None, metavar="DEG",
                   help="largest radius of --on-region psf (default 5 deg)")
    g.add_argument("--reference-time", default=None, metavar="T|mjd:X",
                   help="reference time: seconds in the file's time frame (e.g. a GBM "
                   "trigger MET) or mjd:X (in the file's time system); --t-window and the "
                   "output times are relative to it")
    g.add_argument("--t-window", default=None, metavar="LO:HI",
                   help="time window [s] relative to the reference (a negative LO works: "
                   "--t-window -1:5)")
    g.add_argument("--e-range", default=None, metavar="LO:HI", help="energy range [TeV]")


def _on_region(text: str | None) -> tuple[float | None, float | None]:
    """(fixed radius, PSF K) of ``--on-region``."""
    if text is None:
        return None, None
    t = str(text).strip()
    if t.lower() == "psf" or t.lower().startswith("psf:"):
        from bayeslag.events.selection import LAT_PSF_K

        if ":" not in t:
            return None, LAT_PSF_K
        try:
            k = float(t.split(":", 1)[1])
        except ValueError:
            raise CLIError(f"--on-region expects DEG or psf[:K], got {text!r}") from None
        if not (math.isfinite(k) and k > 0):
            raise CLIError(f"--on-region {text}: K must be a positive number, got {k:g}")
        return None, k
    try:
        radius = float(t)
    except ValueError:
        raise CLIError(f"--on-region expects DEG or psf[:K], got {text!r}") from None
    if not (math.isfinite(radius) and 0 < radius <= 180):
        raise CLIError(f"--on-region {text}: the radius must be in (0, 180] deg")
    return radius, None


def _reference(text: str | None) -> tuple[float | None, float | None]:
    """(seconds, MJD) of ``--reference-time``."""
    if text is None:
        return None, None
    t = str(text).strip()
    is_mjd = t.lower().startswith("mjd:")
    try:
        value = float(t[4:] if is_mjd else t)
    except ValueError:
        raise CLIError(f"--reference-time expects seconds in the file's time frame or "
                       f"mjd:X, got {text!r}") from None
    if not math.isfinite(value):
        raise CLIError(f"--reference-time expects a finite number, got {text!r}")
    return (None, value) if is_mjd else (value, None)


def selection_from_args(args: argparse.Namespace) -> Any:
    """The :class:`bayeslag.events.Selection` of the options, or None when none is given."""
    from bayeslag.events import Selection, SelectionError

    ra, dec = getattr(args, "ra", None), getattr(args, "dec", None)
    radius, k = _on_region(getattr(args, "on_region", None))
    r_max = getattr(args, "on_region_max", None)
    ref_s, ref_mjd = _reference(getattr(args, "reference_time", None))
    window = parse_range(getattr(args, "t_window", None), "--t-window", "s")
    e_range = parse_range(getattr(args, "e_range", None), "--e-range", "TeV")
    if (ra is None) != (dec is None):
        raise CLIError("give --ra and --dec together")
    if r_max is not None and k is None:
        raise CLIError(f"--on-region-max {r_max:g} applies to --on-region psf[:K] only")
    if all(v is None for v in (ra, radius, k, ref_s, ref_mjd, window, e_range)):
        return None
    kwargs: dict[str, Any] = {}
    if r_max is not None:
        kwargs["on_radius_max_deg"] = r_max
    try:
        return Selection(ra_deg=ra, dec_deg=dec, on_radius_deg=radius, on_psf_k=k,
                         reference_s=ref_s, reference_mjd=ref_mjd, t_window=window,
                         e_range_tev=e_range, **kwargs)
    except SelectionError as exc:
        raise selection_cli_error(exc, args) from None


def selection_cli_error(exc: Any, args: argparse.Namespace) -> CLIError:
    """A CLIError naming the option of a SelectionError's field and the value given."""
    option = OPTION_OF_FIELD.get(getattr(exc, "field", ""), "")
    if not option:
        return CLIError(cli_message(str(exc)))
    value = getattr(args, _DEST[option], None)
    shown = f"{option} {value}" if value is not None else option
    return CLIError(f"{shown}: {cli_message(str(exc))}")


def apply_selection_args(events: Any, args: argparse.Namespace,
                         reports: list[Any] | None = None) -> Any:
    """``events`` selected by the options (unchanged when none is given).

    The selection reports are appended to ``reports`` when a list is given.
    """
    from bayeslag.events import SelectionError, apply_selection

    selection = selection_from_args(args)
    if selection is None:
        return events
    try:
        out, reps = apply_selection(events, selection)
    except SelectionError as exc:
        raise selection_cli_error(exc, args) from None
    if reports is not None:
        reports.extend(reps)
    return out
