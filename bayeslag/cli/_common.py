"""What the commands share: the user-error type, argument parsing helpers, option groups.

Every command module registers its options with :func:`register`-style functions here
(``add_cosmology_options``, ``add_event_options``) so that an option is defined once.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

__all__ = [
    "MAX_SEED",
    "CLIError",
    "add_cosmology_options",
    "add_event_options",
    "card_for_order",
    "check_counts",
    "check_memory",
    "check_outputs",
    "cli_message",
    "cosmology",
    "csv_list",
    "event_groups",
    "event_source_pairs",
    "expand_events",
    "finite_float",
    "float_list",
    "nonnegative_int",
    "params",
    "parts_list",
    "positive_int",
    "print_json",
    "profile_scan_warnings",
    "read_event_file",
    "read_event_group",
    "seed",
    "set_host_devices",
    "short",
    "table",
    "warn_now",
]


class CLIError(Exception):
    """A user error the CLI reports in one line (exit status 2)."""


#: Seeds are integers in [0, MAX_SEED] (a 63-bit PRNG seed: JAX and NumPy take it exactly).
MAX_SEED = 2**63 - 1


def _integer(text: str) -> int:
    try:
        return int(str(text).strip(), 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    """An argparse type: an integer ≥ 1."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def nonnegative_int(text: str) -> int:
    """An argparse type: an integer ≥ 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def seed(text: str) -> int:
    """An argparse type: a seed, an integer in [0, 2**63 - 1]."""
    value = _integer(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**63 - 1], got {value}")
    return value


def finite_float(text: str) -> float:
    """An argparse type: a finite number (NaN and ±inf refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _available_memory() -> int:
    """Bytes of memory available now (MemAvailable; else all physical memory)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        import os

        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 2**34


def check_memory(num_bytes: float, what: str, advice: str) -> None:
    """Refuse work that needs more than half the available memory (before it starts).

    ``what`` says what would be allocated, ``advice`` which option to lower.
    """
    avail = _available_memory()
    if not math.isfinite(num_bytes) or num_bytes > avail / 2:
        raise CLIError(f"{what} needs about {num_bytes / 2**30:.3g} GiB of memory, more than "
                       f"half of the {avail / 2**30:.3g} GiB available; {advice}")


def float_list(values: Sequence[str] | None) -> list[float]:
    """Numbers from repeated and/or comma-separated option values (finite, else CLIError)."""
    out: list[float] = []
    for v in values or []:
        for part in str(v).split(","):
            part = part.strip()
            if not part:
                continue
            try:
                x = float(part)
            except ValueError:
                raise CLIError(f"expected a number, got {part!r}") from None
            if not math.isfinite(x):
                raise CLIError(f"expected a finite number, got {part!r}")
            out.append(x)
    return out


def csv_list(text: str | None) -> list[str] | None:
    """A comma list as a list of stripped, non-empty strings (None stays None)."""
    if text is None:
        return None
    return [t.strip() for t in str(text).split(",") if t.strip()]


def parts_list(text: str | None, choices: Sequence[str]) -> list[str]:
    """``--parts LIST``: the named parts, each one of ``choices``; at least one.

    Raises
    ------
    CLIError
        Naming the unknown parts (or ``(none)``) and the choices.
    """
    parts = csv_list(text) or []
    bad = [p for p in parts if p not in choices]
    if bad or not parts:
        raise CLIError(f"--parts: unknown part(s) {', '.join(bad) or '(none)'}; choose from "
                       f"{', '.join(choices)}")
    return parts


def params(items: Sequence[str] | None) -> dict[str, float]:
    """``--param NAME=VALUE`` options as a dict."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise CLIError(f"--param expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        (out[name.strip()],) = float_list([value])
    return out


def cosmology(args: argparse.Namespace) -> Any:
    """The flat ΛCDM cosmology of ``--H0``/``--Om0``."""
    from bayeslag.physics import Cosmology

    if not 1 <= args.H0 <= 1000:  # measured values are 67-74; Λ from λ scales as 1/H0
        raise CLIError(f"--H0 must be in [1, 1000] km/s/Mpc, got {args.H0:g}")
    try:
        return Cosmology.flat(H0=args.H0, Om0=args.Om0)
    except ValueError as exc:
        text = str(exc)
        for name in ("H0", "Om0"):
            if text.startswith(name + " "):
                text = "--" + text
        raise CLIError(text) from None


def print_json(obj: Any) -> None:
    """Print one JSON object on one line of stdout (NaN refused)."""
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")


def table(rows: list[list[str]], header: list[str]) -> str:
    """A plain-text table with aligned columns."""
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def short(text: str, width: int = 60) -> str:
    """``text`` cut to ``width`` characters with an ellipsis."""
    return text if len(text) <= width else text[: width - 1] + "…"


def card_for_order(model: str, order: int | None) -> Any:
    """The dispersion card ``model``, or its order-``order`` variant (JP --order 2 → JP2)."""
    from bayeslag.cards import load

    card = load(model)
    if order is None or order == card.order:
        return card
    try:
        alt = load(f"{card.name}{order}")
    except KeyError:
        raise CLIError(f"card '{card.name}' has order {card.order}; no order-{order} variant "
                       f"'{card.name}{order}' exists (write one, see README)") from None
    if alt.order != order:
        raise CLIError(f"card '{alt.name}' has order {alt.order}, not {order}")
    return alt


def check_counts(args: argparse.Namespace, names: Sequence[str], message: str) -> None:
    """``--num-warmup`` may be 0, the other counts must be ≥ 1 (``message`` says so)."""
    for name in names:
        value = getattr(args, name)
        if value < (0 if name == "num_warmup" else 1):
            raise CLIError(message.format(option=f"--{name.replace('_', '-')}", value=value,
                                          bound=">= 0" if name == "num_warmup" else ">= 1"))


def set_host_devices(num_chains: int) -> None:
    """One XLA host device per chain, when JAX's backend has not started yet (else no-op)."""
    try:
        from jax._src import xla_bridge

        started = xla_bridge.backends_are_initialized()
    except (ImportError, AttributeError):  # pragma: no cover - private API moved
        started = True
    if not started and num_chains > 1:
        import numpyro

        numpyro.set_host_device_count(num_chains)


# ----------------------------------------------------------------------------------------------
# option groups


def add_cosmology_options(p: argparse.ArgumentParser) -> None:
    """``--H0`` and ``--Om0`` (flat ΛCDM)."""
    p.add_argument("--H0", type=finite_float, default=73.0, metavar="KM_S_MPC",
                   help="Hubble constant H0 [km/s/Mpc]; λ = 1/(H0 Λ^I), so Λ limits scale "
                   "as H0^(-1/I)")
    p.add_argument("--Om0", type=finite_float, default=0.315, metavar="OMEGA_M",
                   help="matter density Ωm of flat ΛCDM (ΩΛ = 1 − Ωm)")


def add_intrinsic_options(p: argparse.ArgumentParser) -> None:
    """``--intrinsic`` (source-intrinsic lags) and ``--likelihood`` (μ interpolant or exact)."""
    p.add_argument("--intrinsic", choices=("none", "per-source", "hierarchical"), default=None,
                   help="source-intrinsic lags tau_S: none (default), per source with its own "
                        "prior, or hierarchical per source class; default priors in the README "
                        "(Intrinsic lags); overrides the prior file's [intrinsic] mode")
    p.add_argument("--likelihood", choices=("auto", "exact", "interpolated"), default="auto",
                   help="auto (default): the exact-to-1e-3 interpolant of each source's "
                        "likelihood in mu wherever the card parameters are fixed and the "
                        "source's profile is (lambda-only and intrinsic-lag models), exact "
                        "otherwise")


class _OrderedAppend(argparse.Action):
    """``append``, also recording the order of ``--events``/``--source`` (``args.event_order``)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        items = list(getattr(namespace, self.dest, None) or [])
        items.append(values)
        setattr(namespace, self.dest, items)
        order = list(getattr(namespace, "event_order", None) or [])
        order.append((self.dest, values))
        namespace.event_order = order


def add_event_options(p: argparse.ArgumentParser, *, pairs: bool = True) -> None:
    """``--events/--source`` (when ``pairs``) and the options of reading the event files.

    ``--events`` may be a quoted glob pattern, and several ``--events`` may precede one
    ``--source``: they form one source (:func:`event_source_pairs`).
    """
    if pairs:
        p.add_argument("--events", action=_OrderedAppend, metavar="PATH|'GLOB'",
                       help="event file (FITS DL3/FT1, CSV) or a quoted glob pattern; several "
                       "--events before one --source form that source (DL3 runs are "
                       "concatenated); repeat --events ... --source for a combined analysis")
        p.add_argument("--source", action=_OrderedAppend, metavar="NAME|CARD.toml",
                       help="source card of the preceding --events (the same number of "
                       "--events and --source pair them one to one, in order)")
    p.add_argument("--realization", type=int, default=None, metavar="K",
                   help="realisation to analyse in a multi-realisation simulator file "
                   "(required for such a file)")
    p.add_argument("--on-outside", choices=("raise", "drop"), default="raise",
                   help="events outside the source window: error (default) or drop, counted")
    p.add_argument("--on-bad", choices=("raise", "drop"), default="raise",
                   help="rows with NaN/inf times or non-positive energies: error (default) or "
                   "drop, counted")
    p.add_argument("--time-unit", default=None, metavar="UNIT",
                   help="unit of the time column if the file has none (e.g. s)")
    p.add_argument("--energy-unit", default=None, metavar="UNIT",
                   help="unit of the energy column if the file has none (e.g. TeV, MeV)")
    p.add_argument("--direction-unit", default=None, metavar="UNIT",
                   help="unit of the RA/DEC columns of a CSV whose header has none (e.g. deg)")
    # The selection options (--ra/--dec, the ON-region centre and the source position set on
    # files that give none, see read_event_file; --on-region, --reference-time, --t-window,
    # --e-range) are added by the commands with bayeslag.cli._selection.add_selection_options
    # (that module imports this one), and applied through event_source_pairs(select=...).


#: Python-argument hints in library messages and the CLI flags that do the same.
_FLAG_HINTS = (("pass on_bad='drop' to drop them", "pass --on-bad drop to drop them"),
               ("on_outside='drop'", "--on-outside drop"),
               ("pass overwrite=True to replace it", "pass --overwrite to replace it"),
               ("rename it, or pass format= to read_events", "rename it (.fits or .csv)"),
               ("(keep_template_band)", "(--keep-template-band)"))


def cli_message(text: str) -> str:
    """A library message with its Python-argument hints replaced by the CLI flags."""
    for old, new in _FLAG_HINTS:
        text = text.replace(old, new)
    return text


def _position(args: argparse.Namespace) -> tuple[float | None, float | None]:
    ra, dec = getattr(args, "ra", None), getattr(args, "dec", None)
    if (ra is None) != (dec is None):
        raise CLIError(f"--ra and --dec come together: got --ra {ra} and --dec {dec}")
    return ra, dec


def read_event_file(path: str, args: argparse.Namespace) -> Any:
    """Read an event file with the reading options the command has.

    Those are ``--time-unit``, ``--energy-unit``, ``--direction-unit``, ``--on-bad`` and
    ``--ra``/``--dec`` (the source position for a file that gives none).
    """
    from bayeslag.events import read_events
    from bayeslag.events.readwrite import set_source_position

    ra, dec = _position(args)
    try:
        lst = read_events(path, time_unit=getattr(args, "time_unit", None),
                          energy_unit=getattr(args, "energy_unit", None),
                          direction_unit=getattr(args, "direction_unit", None),
                          on_bad=getattr(args, "on_bad", "raise"))
        return lst if ra is None else set_source_position(lst, ra, dec, what="--ra/--dec")
    except ValueError as exc:
        raise CLIError(cli_message(str(exc))) from None


_GLOB_CHARS = ("*", "?", "[")
_FITS_SUFFIXES = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz", ".fts.gz")


def expand_events(pattern: str) -> list[str]:
    """The files of one ``--events`` value: the path itself, or a glob pattern's matches, sorted.

    A value naming an existing path is taken literally (even if it holds glob characters);
    a pattern that matches nothing is a CLIError naming it.
    """
    import glob
    from pathlib import Path

    if not any(c in pattern for c in _GLOB_CHARS) or Path(pattern).exists():
        return [pattern]
    matches = sorted(m for m in glob.glob(pattern, recursive=True) if not Path(m).is_dir())
    if not matches:
        raise CLIError(f"--events {pattern!r}: no file matches this pattern")
    return matches


def event_groups(args: argparse.Namespace) -> list[tuple[list[str], str]]:
    """The ``--events`` values of each ``--source``, in order: ``[(values, source), ...]``.

    The same number of ``--events`` and ``--source`` pair one to one, in order (whatever
    their interleaving: the historical form). Otherwise each ``--source`` takes every
    ``--events`` given since the previous ``--source``: ``--events r1 --events r2 --source S
    --events g --source T`` gives ``[(['r1', 'r2'], 'S'), (['g'], 'T')]``.
    """
    events = list(getattr(args, "events", None) or [])
    sources = list(getattr(args, "source", None) or [])
    if not events:
        raise CLIError("give at least one --events PATH --source NAME pair")
    if len(events) == len(sources):
        return [([e], s) for e, s in zip(events, sources, strict=True)]
    order = list(getattr(args, "event_order", None) or [])
    groups: list[tuple[list[str], str]] = []
    pending: list[str] = []
    for kind, value in order:
        if kind == "events":
            pending.append(value)
        elif not pending:
            raise CLIError(f"--source {value}: no --events before it (give --events PATH ... "
                           "--source NAME for each source; got "
                           f"{len(events)} --events and {len(sources)} --source)")
        else:
            groups.append((pending, value))
            pending = []
    if pending:
        raise CLIError(f"--events {' '.join(pending)}: no --source after it (each group of "
                       "--events ends with the --source it belongs to; got "
                       f"{len(events)} --events and {len(sources)} --source)")
    return groups


def _same_frame(lists: Sequence[Any], paths: Sequence[str]) -> None:
    """Event lists of one source must share their time reference, source name and position."""
    first = lists[0].meta
    for lst, path in zip(lists[1:], paths[1:], strict=True):
        m = lst.meta
        if (m.mjdref is None) != (first.mjdref is None) or (
                m.mjdref is not None and abs(m.mjdref - first.mjdref) * 86400.0 > 1e-6):
            raise CLIError(f"{path}: mjdref {m.mjdref!r} differs from {first.mjdref!r} of "
                           f"{paths[0]}; files of one source must share a time reference")
        for name in ("timesys", "timeref_s", "source"):
            if getattr(m, name) != getattr(first, name):
                raise CLIError(f"{path}: {name} {getattr(m, name)!r} differs from "
                               f"{getattr(first, name)!r} of {paths[0]}; files of one source "
                               "must share it")
        for name in ("ra_obj", "dec_obj"):
            a, b = getattr(m, name), getattr(first, name)
            if (a is None) != (b is None) or (a is not None and abs(a - b) > 1e-6):
                raise CLIError(f"{path}: {name} {a!r} differs from {b!r} of {paths[0]}; "
                               "concatenate files of one source only (or set both with "
                               "--ra/--dec)")
        for col in ("mask", "weight", "realization", "ra", "dec"):
            if (getattr(lst, col) is None) != (getattr(lists[0], col) is None):
                raise CLIError(f"{path}: {'has' if getattr(lst, col) is not None else 'lacks'}"
                               f" a {col} column, {paths[0]} does not")


def _concatenate(lists: Sequence[Any], paths: Sequence[str]) -> Any:
    """One EventList of several files' lists (checked by :func:`_same_frame`)."""
    from dataclasses import replace

    import numpy as np

    from bayeslag.events import EventList

    _same_frame(lists, paths)

    def cat(col: str) -> Any:
        values = [getattr(lst, col) for lst in lists]
        return None if values[0] is None else np.concatenate(values)

    units: list[tuple[str, str]] = []
    for lst in lists:
        units.extend(pair for pair in lst.meta.units_found if pair not in units)
    notes = [f"concatenated {len(lists)} files: " + ", ".join(
        f"{p} ({lst.num_events} events)" for p, lst in zip(paths, lists, strict=True))]
    for p, lst in zip(paths, lists, strict=True):
        notes.extend(f"{p}: {n}" for n in lst.meta.notes)
    meta = replace(lists[0].meta, origin=f"{paths[0]} (+{len(paths) - 1} files)",
                   units_found=tuple(units), notes=tuple(notes), obs_id=None)
    return EventList(time=cat("time"), energy=cat("energy"), mask=cat("mask"),
                     weight=cat("weight"), realization=cat("realization"), meta=meta,
                     ra=cat("ra"), dec=cat("dec"))


def read_event_group(paths: Sequence[str], args: argparse.Namespace) -> Any:
    """One source's EventList from one file or several (the files of its ``--events``).

    Several FITS files are DL3 runs, concatenated by :func:`bayeslag.events.read_dl3_runs`
    (a common MJDREF, OBJECT and position; ordered by TSTART); other files are read one by
    one and concatenated after checking that they share their time reference, source name
    and position. ``--realization`` applies to one file only.
    """
    if len(paths) == 1:
        lst = read_event_file(paths[0], args)
        realization = getattr(args, "realization", None)
        if lst.num_realizations > 1 or (realization is not None
                                        and lst.realization is not None):
            lst = _pick_realization(lst, paths[0], realization)
        elif realization is not None:
            raise CLIError(f"--realization {realization}: {paths[0]} has no realization "
                           "column (it holds one data set)")
        return lst
    if getattr(args, "realization", None) is not None:
        raise CLIError(f"--realization {args.realization}: applies to one event file, not to "
                       f"the {len(paths)} files {paths[0]} ... {paths[-1]} of one source")
    fits = [p.lower().endswith(_FITS_SUFFIXES) for p in paths]
    if all(fits):
        from bayeslag.events import read_dl3_runs
        from bayeslag.events.readwrite import set_source_position

        ra, dec = _position(args)
        try:
            lst = read_dl3_runs(paths, on_bad=getattr(args, "on_bad", "raise"))
            return lst if ra is None else set_source_position(lst, ra, dec, what="--ra/--dec")
        except ValueError as exc:
            raise CLIError(cli_message(str(exc))) from None
    if any(fits):
        raise CLIError(f"the files of one source mix FITS ({paths[fits.index(True)]}) and "
                       f"other formats ({paths[fits.index(False)]}); give one format per "
                       "source")
    lists = [read_event_file(p, args) for p in paths]
    for p, lst in zip(paths, lists, strict=True):
        if lst.num_realizations > 1:
            raise CLIError(f"{p} holds {lst.num_realizations} realisations; files of one "
                           "source are concatenated, so each must hold one data set")
    return _concatenate(lists, paths)


def _check_source_name(lst: Any, card: Any, label: str) -> Any:
    """Refuse events of another source; accept a match through the card's title or aliases.

    Returns the list, with ``meta.source`` set to the card's name (and a note) when the match
    is through the title or an alias, so that the name check of ``event_data`` (the card's
    name as a substring) accepts it too.
    """
    from dataclasses import replace

    from bayeslag._internal.registry import card_matches

    src = lst.meta.source
    if not src:
        return lst
    if not card_matches(card, src):
        known = ", ".join(repr(n) for n in dict.fromkeys([card.name, card.title,
                                                           *card.aliases]) if n)
        raise CLIError(f"{label}: events of source '{src}' cannot be analysed with the source "
                       f"card '{card.name}' (its name, title and aliases: {known}; compared "
                       "ignoring case, spaces, '-' and '_'); pass the matching --source")
    if src != card.name and card.name not in src:
        lst = replace(lst, meta=replace(lst.meta, source=card.name).with_notes(
            f"source name {src!r} of the file matches the card {card.name!r} through its "
            "title or aliases"))
    return lst


def event_source_pairs(args: argparse.Namespace, select: Any = None
                       ) -> list[tuple[Any, Any]]:
    """The (EventData, SourceCard) pairs of ``--events PATH ... --source NAME ...``.

    See :func:`event_groups` for how ``--events`` values are grouped into sources and
    :func:`read_event_group` for how several files of one source are read. ``select``, when
    given, is applied to each source's EventList before its source name and window are checked
    (``select(events, args) -> events``: the commands pass
    :func:`bayeslag.cli._selection.apply_selection_args`).
    """
    from bayeslag.likelihood import event_data
    from bayeslag.sources import load_source

    pairs = []
    for patterns, name in event_groups(args):
        card = load_source(name)
        if card.pulsar is not None and hasattr(args, "H0"):  # z_eff = H0 d/c at --H0
            from bayeslag.sources.pulsar import for_H0

            card = for_H0(card, args.H0)
        paths = [p for pattern in patterns for p in expand_events(pattern)]
        label = paths[0] if len(paths) == 1 else f"{paths[0]} (+{len(paths) - 1} files)"
        lst = read_event_group(paths, args)
        if select is not None:
            lst = select(lst, args)
        lst = _check_source_name(lst, card, label)
        try:
            data = event_data(lst, card, on_outside=args.on_outside)
        except ValueError as exc:
            raise CLIError(f"{label}: {cli_message(str(exc))}") from None
        pairs.append((data, card))
    return pairs


def _label_ranges(labels: Sequence[int]) -> str:
    """``0-4, 7, 9-12`` for sorted distinct integers."""
    parts: list[str] = []
    start = prev = None
    for v in labels:
        if start is None:
            start = prev = v
        elif v == prev + 1:
            prev = v
        else:
            parts.append(f"{start}" if start == prev else f"{start}-{prev}")
            start = prev = v
    if start is not None:
        parts.append(f"{start}" if start == prev else f"{start}-{prev}")
    return ", ".join(parts)


def _pick_realization(lst: Any, path: str, label: int | None) -> Any:
    """The rows of the realisation *labelled* ``label`` (not the label-th one present)."""
    import numpy as np

    labels = np.unique(lst.realization)
    if label is None:
        raise CLIError(f"{path} holds {labels.size} realisations (labels "
                       f"{_label_ranges(labels.tolist())}); choose one with --realization K")
    if label not in set(labels.tolist()):
        raise CLIError(f"--realization {label}: no realisation with that label in {path} "
                       f"(labels present: {_label_ranges(labels.tolist())})")
    for part in lst.split_realizations():
        if int(part.realization[0]) == label:
            return part
    raise CLIError(f"--realization {label}: not found in {path}")  # pragma: no cover


def profile_scan_warnings(pairs: Sequence[tuple[Any, Any]], models: Sequence[Any],
                          params: Any = None, cosmo: Any = None) -> list[str]:
    """WARNING notes of the limits scan of the first usable card (before sampling).

    −2 ln L is evaluated on the scan grid of ``bayeslag limits``
    (:func:`bayeslag.frequentist.profile_scan`, cheap: no search) and checked with
    :func:`bayeslag.frequentist.scan_warnings` (+inf/NaN on part of the scan, at λ = 0). The
    cards are tried in order (``nolag`` skipped) until one can be scanned; each note names it.
    An empty list when the profile is finite everywhere, or no card can be scanned (a card
    whose κ_* is zero at a source, say: the sampler reports that itself).
    """
    from bayeslag.cards import load
    from bayeslag.frequentist import profile_scan, scan_warnings
    from bayeslag.physics import DEFAULT_COSMOLOGY

    for model in models:
        if isinstance(model, str) and model.strip().lower() == "nolag":
            continue
        try:
            card = load(model)
            prof = profile_scan(pairs, card, params=params or None,
                                cosmo=cosmo or DEFAULT_COSMOLOGY)
        except (ValueError, KeyError):
            continue
        return [f"{n} (profile scan of card {card.name} on the grid of bayeslag limits)"
                for n in scan_warnings(prof, card.order)]
    return []


def warn_now(command: str, notes: Sequence[str]) -> None:
    """Print WARNING notes to stderr at once (before a long run), one line each."""
    from bayeslag.cli._progress import write_line

    for note in notes:
        text = note[len("WARNING: "):] if note.startswith("WARNING: ") else note
        write_line(f"bayeslag {command}: warning: {text}", sys.stderr)


def check_outputs(paths: Sequence[Any], overwrite: bool, option: str) -> None:
    """Refuse (before any work) output files that exist, unless ``--overwrite``.

    ``paths`` are every file the command will write for ``option`` (a figure's PNG and PDF and
    its provenance, say), so that none is replaced without being asked.
    """
    from pathlib import Path

    for p in map(Path, paths):
        if p.is_dir():
            raise CLIError(f"{option} {p}: is a folder; give a file name")
        if (p.exists() or p.is_symlink()) and not overwrite:
            raise CLIError(f"{option}: {p} exists; pass --overwrite to replace it (it is "
                           "replaced only once the new file is complete)")
        if not p.parent.is_dir():
            raise CLIError(f"{option} {p}: {p.parent} "
                           + ("is a file, not a folder" if p.parent.exists() else
                              "does not exist"))
