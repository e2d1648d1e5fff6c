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
    "event_source_pairs",
    "finite_float",
    "float_list",
    "nonnegative_int",
    "params",
    "positive_int",
    "print_json",
    "read_event_file",
    "seed",
    "set_host_devices",
    "short",
    "table",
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
    p.add_argument("--H0", type=finite_float, default=73.0, help="Hubble constant [km/s/Mpc] (73)")
    p.add_argument("--Om0", type=finite_float, default=0.315, help="matter density (0.315); flat")


def add_event_options(p: argparse.ArgumentParser, *, pairs: bool = True) -> None:
    """``--events/--source`` pairs (when ``pairs``) and the options of reading them."""
    if pairs:
        p.add_argument("--events", action="append", metavar="PATH",
                       help="event file (FITS DL3/FT1, CSV); repeat with --source for a "
                       "combined analysis")
        p.add_argument("--source", action="append", metavar="NAME|CARD.toml",
                       help="source card of the preceding --events")
    p.add_argument("--realization", type=int, default=None,
                   help="realisation to analyse in a multi-realisation simulator file")
    p.add_argument("--on-outside", choices=("raise", "drop"), default="raise",
                   help="events outside the source window: error (default) or drop, counted")
    p.add_argument("--on-bad", choices=("raise", "drop"), default="raise",
                   help="rows with NaN/inf times or non-positive energies: error (default) or "
                   "drop, counted")
    p.add_argument("--time-unit", default=None,
                   help="unit of the time column if the file has none")
    p.add_argument("--energy-unit", default=None,
                   help="unit of the energy column if the file has none")


#: Python-argument hints in library messages and the CLI flags that do the same.
_FLAG_HINTS = (("pass on_bad='drop' to drop them", "pass --on-bad drop to drop them"),
               ("on_outside='drop'", "--on-outside drop"),
               ("pass overwrite=True to replace it", "pass --overwrite to replace it"),
               ("rename it, or pass format= to read_events", "rename it (.fits or .csv)"))


def cli_message(text: str) -> str:
    """A library message with its Python-argument hints replaced by the CLI flags."""
    for old, new in _FLAG_HINTS:
        text = text.replace(old, new)
    return text


def read_event_file(path: str, args: argparse.Namespace) -> Any:
    """Read an event file with the ``--time-unit``/``--energy-unit`` options."""
    from bayeslag.events import read_events

    try:
        return read_events(path, time_unit=getattr(args, "time_unit", None),
                           energy_unit=getattr(args, "energy_unit", None),
                           on_bad=getattr(args, "on_bad", "raise"))
    except ValueError as exc:
        raise CLIError(cli_message(str(exc))) from None


def event_source_pairs(args: argparse.Namespace) -> list[tuple[Any, Any]]:
    """The (EventData, SourceCard) pairs of ``--events PATH --source NAME ...``."""
    from bayeslag.likelihood import event_data
    from bayeslag.sources import load_source

    events = args.events or []
    sources = args.source or []
    if not events:
        raise CLIError("give at least one --events PATH --source NAME pair")
    if len(events) != len(sources):
        raise CLIError(f"--events and --source come in pairs: got {len(events)} --events and "
                       f"{len(sources)} --source")
    pairs = []
    for path, name in zip(events, sources, strict=True):
        card = load_source(name)
        lst = read_event_file(path, args)
        if lst.num_realizations > 1 or (args.realization is not None
                                        and lst.realization is not None):
            lst = _pick_realization(lst, path, args.realization)
        elif args.realization is not None:
            raise CLIError(f"--realization {args.realization}: {path} has no realization "
                           "column (it holds one data set)")
        try:
            data = event_data(lst, card, on_outside=args.on_outside)
        except ValueError as exc:
            raise CLIError(f"{path}: {cli_message(str(exc))}") from None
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
