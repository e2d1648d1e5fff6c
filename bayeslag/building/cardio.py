"""Writing a source card (TOML, the format of ``models/sources/*.toml``) from built parts.

:func:`card_dict` assembles the card's tables from plain values; :func:`card_toml` renders
them as TOML text with every string escaped (quotes, backslashes, newlines and control
characters as TOML basic-string escapes; nothing is ever evaluated) and refuses values TOML or
the card parser cannot hold (NaN, ±inf, non-string keys); :func:`write_card` writes the text
atomically (:func:`bayeslag._internal.jsonio.atomic_write_text`) and refuses to replace an
existing file unless asked. :func:`template_table` turns a template NamedTuple into its
``[signal.template]`` table.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.jsonio import atomic_write_text, to_plain

__all__ = ["card_dict", "card_toml", "package_version", "template_table", "toml_plain",
           "toml_string", "write_card"]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
#: Card template kinds of the template classes of bayeslag.sources.templates.
_TEMPLATE_KINDS = {"GaussianPulses": "gaussians", "AsymmetricGaussianPulses":
                   "asymmetric_gaussians", "PowerLawDecay": "power_law_decay",
                   "Tabulated": "tabulated", "SmoothedBlocks": "smoothed_blocks"}


def toml_string(text: str) -> str:
    r"""A TOML basic string (double-quoted) holding ``text`` exactly.

    ``"`` and ``\`` are escaped, as are newlines, tabs and every other control character
    (U+0000–U+001F, U+007F) as ``\uXXXX``; everything else is written as it is (UTF-8).
    """
    out = []
    for ch in str(text):
        code = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ch == "\r":
            out.append("\\r")
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:
            raise ValueError(f"card text holds a lone surrogate U+{code:04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(key: Any) -> str:
    if not isinstance(key, str):
        raise ValueError(f"card keys must be strings, got {type(key).__name__} {key!r}")
    return key if _BARE_KEY.match(key) else toml_string(key)


def _value(value: Any, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where}: {value!r} cannot be written to a card (finite numbers "
                             "only)")
        return repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, Mapping):
        items = [f"{_key(k)} = {_value(v, f'{where}.{k}')}" for k, v in value.items()
                 if v is not None]
        return "{ " + ", ".join(items) + " }" if items else "{}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(_value(v, f"{where}[{i}]") for i, v in enumerate(value)
                               if v is not None) + "]"
    raise ValueError(f"{where}: cannot write a {type(value).__name__} to a card")


def _table(lines: list[str], name: str, table: Mapping[str, Any]) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, Mapping) and v is not None}
    subtables = {k: v for k, v in table.items() if isinstance(v, Mapping)}
    if name:
        lines.append("")
        lines.append(f"[{name}]")
    for k, v in scalars.items():
        lines.append(f"{_key(k)} = {_value(v, f'{name}.{k}' if name else k)}")
    for k, v in subtables.items():
        _table(lines, f"{name}.{_key(k)}" if name else _key(k), v)


def card_toml(card: Mapping[str, Any]) -> str:
    """The TOML text of a card dict (:func:`card_dict`): top-level keys, then the tables.

    ``backgrounds`` (a list of tables) becomes ``[[backgrounds]]`` blocks; any other nested
    dict a ``[table]``; ``None`` values are left out.
    """
    plain = to_plain(dict(card))
    lines: list[str] = []
    top = {k: v for k, v in plain.items()
           if not isinstance(v, dict) and k != "backgrounds" and v is not None}
    for k, v in top.items():
        lines.append(f"{_key(k)} = {_value(v, k)}")
    for k, v in plain.items():
        if isinstance(v, dict) and k != "provenance":
            _table(lines, _key(k), v)
    for i, bg in enumerate(plain.get("backgrounds") or []):
        lines.append("")
        lines.append("[[backgrounds]]")
        for k, v in bg.items():
            if not isinstance(v, dict) and v is not None:
                lines.append(f"{_key(k)} = {_value(v, f'backgrounds[{i}].{k}')}")
        for k, v in bg.items():
            if isinstance(v, dict):
                _table(lines, f"backgrounds.{_key(k)}", v)
    if isinstance(plain.get("provenance"), dict):
        _table(lines, "provenance", plain["provenance"])
    return "\n".join(lines) + "\n"


def template_table(template: Any, info: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``[signal.template]`` table of a template NamedTuple.

    The kind is the card kind of a :mod:`bayeslag.sources.templates` class, else
    ``info['card_kind']``, else the template's ``kind`` attribute; the keys are the
    NamedTuple's fields (as plain floats and lists).
    """
    name = type(template).__name__
    kind = _TEMPLATE_KINDS.get(name) or (info or {}).get("card_kind") or getattr(
        template, "kind", None)
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"template {name}: no card kind known (give info['card_kind'])")
    if not hasattr(template, "_asdict"):
        raise ValueError(f"template {name}: expected a NamedTuple")
    fields = {k: to_plain(np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
              for k, v in template._asdict().items() if k != "kind"}
    return {"kind": kind, **fields}


def card_dict(*, name: str, redshift: float, num_events: int, window: Mapping[str, float],
              template: Mapping[str, Any], spectrum: Mapping[str, Any],
              backgrounds: Sequence[Mapping[str, Any]] = (), e_ref: float = 0.0,
              title: str | None = None, instrument: str = "", note: str = "",
              references: Sequence[str] = (), approximate: bool = False,
              provenance: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A source card as a dict in the order of ``models/sources/*.toml``.

    Returns
    -------
    dict
        Ready for :func:`card_toml`.
    """
    card: dict[str, Any] = {"name": name, "title": title or name}
    if instrument:
        card["instrument"] = instrument
    card.update({"redshift": float(redshift), "num_events": int(num_events),
                 "e_ref": float(e_ref), "approximate": bool(approximate)})
    if note:
        card["note"] = note
    if references:
        card["references"] = list(references)
    card["window"] = {k: float(window[k]) for k in ("t_min", "t_max", "e_min", "e_max")}
    card["signal"] = {"template": dict(template), "spectrum": dict(spectrum)}
    card["backgrounds"] = [dict(b) for b in backgrounds]
    if provenance is not None:
        card["provenance"] = dict(provenance)
    return card


def write_card(card: Mapping[str, Any], path: str | os.PathLike[str], *,
               overwrite: bool = False) -> Path:
    """Write a card dict as TOML, atomically; an existing file only with ``overwrite``.

    Returns
    -------
    Path

    Raises
    ------
    FileExistsError
        ``path`` exists and ``overwrite`` is False.
    """
    p = Path(path)
    if (p.exists() or p.is_symlink()) and not overwrite:
        raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    return atomic_write_text(p, card_toml(card))


def package_version() -> str:
    """The installed bayeslag version ("unknown" in a bare checkout)."""
    try:
        return importlib.metadata.version("bayeslag")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - bare checkout
        return "unknown"


def toml_plain(obj: Any) -> Any:
    """Plain values for TOML: None and non-finite floats dropped, tuples as lists."""
    plain = to_plain(obj, nonfinite_as_none=True)

    def walk(v: Any) -> Any:
        if isinstance(v, dict):
            return {str(k): walk(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [walk(x) for x in v if x is not None]
        return v

    return walk(plain)
