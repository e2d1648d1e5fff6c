"""Name and path lookup of the built-in TOML cards (dispersion models and sources).

A card is found by its ``name`` (or one of its ``aliases``), case-insensitively, among the
``*.toml`` files of ``models/<kind>/``; anything that looks like a path is a path.

:func:`card_matches` tells whether an event list's source name (a DL3 ``OBJECT``, a CSV
``# source:`` line) names a card: through the card's name, title or aliases, compared after
:func:`normalise_name` (case, spaces, '-' and '_' ignored), so that the H.E.S.S. ``OBJECT``
'PKS 2155-304' matches the card ``pks2155_hess2006`` that lists it as an alias.
"""

from __future__ import annotations

import functools
from pathlib import Path

from bayeslag._internal.toml import CardError, read_toml

__all__ = [
    "builtin_dirs",
    "canonical_names",
    "card_matches",
    "looks_like_path",
    "lookup",
    "normalise_name",
    "registry",
    "resolve",
]

_PACKAGE_DIR = Path(__file__).resolve().parents[1]


def builtin_dirs(kind: str) -> list[Path]:
    """Folders holding the built-in cards of one kind (``dispersion`` or ``sources``).

    In a wheel the cards are shipped inside the package (``bayeslag/_builtin_models``); in a
    source checkout or an editable install they are the repository's top-level ``models/``.
    """
    candidates = [_PACKAGE_DIR / "_builtin_models" / kind, _PACKAGE_DIR.parent / "models" / kind]
    return [c for c in candidates if c.is_dir()]


@functools.cache
def registry(kind: str) -> dict[str, Path]:
    """Map of every name and alias of the built-in cards of ``kind`` to its file."""
    reg: dict[str, Path] = {}
    for folder in builtin_dirs(kind):
        for f in sorted(folder.glob("*.toml")):
            data = read_toml(f)
            name = data.get("name", f.stem)
            if not isinstance(name, str):
                raise CardError(f, "name", "expected a string")
            reg.setdefault(name, f)
            for alias in data.get("aliases", []) or []:
                reg.setdefault(str(alias), f)
        if reg:
            break  # the first folder found wins: never mix a wheel's cards with a checkout's
    return reg


def canonical_names(kind: str) -> list[str]:
    """The cards' own names (not their aliases), in a stable order (sorted by file name)."""
    reg = registry(kind)
    names = []
    for name, f in reg.items():
        if read_toml(f).get("name") == name:
            names.append(name)
    return names


def looks_like_path(name: str) -> bool:
    """Whether a ``--model``/``--source`` value is a file path rather than a card name."""
    return name.endswith(".toml") or "/" in name or "\\" in name


def lookup(kind: str, name: str) -> Path:
    """The file of the built-in card ``name`` (exact, then case-insensitive match).

    Raises
    ------
    KeyError
        For an unknown name; the message lists the available names.
    """
    reg = registry(kind)
    if name in reg:
        return reg[name]
    folded = {k.lower(): v for k, v in reg.items()}
    if name.lower() in folded:
        return folded[name.lower()]
    raise KeyError(f"unknown {'model' if kind == 'dispersion' else 'source'} '{name}'; "
                   f"available: {', '.join(canonical_names(kind))} "
                   "(or give the path of a .toml card)")


def resolve(kind: str, name_or_path: str | Path) -> str:
    """The absolute path of a card given by built-in name (:func:`lookup`) or by file path.

    Raises
    ------
    KeyError
        For an unknown name; the message lists the available names.
    """
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or looks_like_path(text):
        return str(Path(text).resolve())
    return str(lookup(kind, text))


_IGNORED_IN_NAMES = str.maketrans("", "", " \t-_")


def normalise_name(name: str) -> str:
    """A source name for comparison: case-folded, with spaces, tabs, '-' and '_' removed.

    'PKS 2155-304', 'pks2155_304' and 'PKS2155-304' all give 'pks2155304'.
    """
    return str(name).casefold().translate(_IGNORED_IN_NAMES)


def card_matches(card: object, name: str) -> bool:
    """Whether the source name ``name`` of an event list names ``card``.

    ``card`` is anything with ``name`` and optionally ``title`` and ``aliases`` (a source
    card). True when ``name``, normalised (:func:`normalise_name`), equals the card's name,
    title or one of its aliases normalised, or contains the card's normalised name (the rule
    before aliases existed: a list of source 'grb090510_lat (simulated)' belongs to the card
    'grb090510_lat'). An empty ``name`` matches nothing (callers skip the check for lists
    without a source name).
    """
    key = normalise_name(name)
    if not key:
        return False
    card_name = normalise_name(getattr(card, "name", ""))
    candidates = [card_name, normalise_name(getattr(card, "title", "") or "")]
    candidates += [normalise_name(a) for a in getattr(card, "aliases", ()) or ()]
    return key in {c for c in candidates if c} or (bool(card_name) and card_name in key)
