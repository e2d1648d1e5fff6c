"""Shared helpers for validating TOML cards: errors name the file, the key and what was expected.

:func:`read_toml` is the one place a card, source card or prior file is read: besides invalid
TOML and non-UTF-8 text it refuses documents nested deeper than :data:`MAX_DEPTH` arrays and
tables (``tomllib`` itself recurses on nested arrays and inline tables, and dotted keys build
arbitrarily deep tables without recursing), so every later walk of card data is bounded.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

# Strings that look like code: cards are data and are never evaluated, so such a value is
# almost certainly a mistake (or an attack) and is refused with a clear message.
_CODE_LIKE = re.compile(
    r"(__\w+__|\bimport\b|\blambda\b|\beval\b|\bexec\b|\bos\.|\bsys\.|\bopen\(|[()\[\]{};]|\*\*)"
)


#: Deepest nesting of arrays and tables a card or prior file may have. The deepest legitimate
#: document (a prior file's ``[nuisance.SOURCE.backgrounds.NAME.fraction]``) has 5 levels.
MAX_DEPTH = 32


class CardError(ValueError):
    """A card file is malformed: the message names the file, the key and what was expected."""

    def __init__(self, path: Path | str, key: str, message: str) -> None:
        self.path = str(path)
        self.key = key
        super().__init__(f"{path}: key '{key}': {message}")


def read_toml(path: Path) -> dict[str, Any]:
    """The parsed TOML document of ``path``; :class:`CardError` (key ``<file>``) if unreadable.

    Raises
    ------
    CardError
        For invalid TOML, text that is not UTF-8, or nesting deeper than :data:`MAX_DEPTH`
        ("nested too deeply"; ``tomllib``'s own ``RecursionError`` included).
    """
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise CardError(path, "<file>", f"not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise CardError(path, "<file>", f"not valid TOML: not UTF-8 text ({exc})") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits (int() refuses it)
        raise CardError(path, "<file>", f"not valid TOML ({exc})") from None
    except RecursionError:
        raise CardError(path, "<file>", f"nested too deeply: more than {MAX_DEPTH} levels of "
                        "arrays or tables (tomllib ran out of recursion)") from None
    check_depth(path, data)
    return data


def check_depth(path: Path | str, data: Any, max_depth: int = MAX_DEPTH) -> None:
    """Refuse ``data`` nested deeper than ``max_depth`` dicts and lists (iterative, no recursion).

    Raises
    ------
    CardError
        Naming the outermost key of the too-deep branch, "nested too deeply".
    """
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    while stack:
        value, depth, top = stack.pop()
        if depth > max_depth:
            raise CardError(path, top or "<file>", f"nested too deeply: more than {max_depth} "
                            "levels of arrays or tables")
        if isinstance(value, dict):
            stack.extend((v, depth + 1, top or str(k)) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, depth + 1, top) for v in value)


def check_keys(path: Path, table: dict[str, Any], where: str, allowed: set[str],
               required: set[str]) -> None:
    for key in table:
        if key not in allowed:
            raise CardError(path, f"{where}{key}",
                            f"unknown key; allowed keys are {', '.join(sorted(allowed))}")
    for key in sorted(required):
        if key not in table:
            raise CardError(path, f"{where}{key}", "missing required key")


def get_str(path: Path, table: dict[str, Any], key: str, where: str = "",
            default: str | None = None, code_check: bool = False) -> str:
    if key not in table:
        if default is None:
            raise CardError(path, f"{where}{key}", "missing required key")
        return default
    value = table[key]
    if not isinstance(value, str):
        raise CardError(path, f"{where}{key}",
                        f"expected a string, got {type(value).__name__} {_short_repr(value)}")
    if code_check and _CODE_LIKE.search(value):
        raise CardError(path, f"{where}{key}",
                        f"value {value!r} looks like code; cards are data and are never evaluated")
    return value


def get_int(path: Path, table: dict[str, Any], key: str, where: str = "",
            default: int | None = None) -> int:
    if key not in table:
        if default is None:
            raise CardError(path, f"{where}{key}", "missing required key")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise CardError(path, f"{where}{key}",
                        f"expected an integer, got {type(value).__name__} {_short_repr(value)}")
    return value


def as_float(path: Path, value: Any, key: str) -> float:
    if isinstance(value, str):
        if _CODE_LIKE.search(value):
            raise CardError(path, key, f"value {value!r} looks like code; cards are data and "
                            "are never evaluated; write a number")
        raise CardError(path, key, f"expected a number, got the string {value!r}")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CardError(path, key, f"expected a number, got {type(value).__name__} "
                        f"{_short_repr(value)}")
    try:
        out = float(value)
    except OverflowError:  # an integer beyond the float range (TOML integers are unbounded here)
        raise CardError(path, key, f"expected a finite number, got an integer of "
                        f"{value.bit_length()} bits") from None
    if not math.isfinite(out):
        raise CardError(path, key, f"expected a finite number, got {value!r}")
    return out


def check_range(path: Path | str, key: str, value: float, low: float, high: float,
                why: str = "", *, closed: tuple[bool, bool] = (True, True)) -> float:
    """``value`` if it lies in the interval (closed ends per ``closed``), else :class:`CardError`.

    The message reads ``VALUE is outside [LOW, HIGH]`` plus ``why`` (the reason for the bound).
    """
    lo_ok = value >= low if closed[0] else value > low
    hi_ok = value <= high if closed[1] else value < high
    if not (lo_ok and hi_ok):
        interval = f"{'[' if closed[0] else '('}{low:g}, {high:g}{']' if closed[1] else ')'}"
        raise CardError(path, key, f"{value!r} is outside {interval}" + (f": {why}" if why
                                                                         else ""))
    return value


def check_length(path: Path | str, key: str, value: list[Any], maximum: int, what: str) -> None:
    """:class:`CardError` if the array ``value`` has more than ``maximum`` entries."""
    if len(value) > maximum:
        raise CardError(path, key, f"{len(value)} {what} is more than the {maximum} allowed")


def _short_repr(value: Any, width: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= width else text[: width - 1] + "…"


def get_float(path: Path, table: dict[str, Any], key: str, where: str = "",
              default: float | None = None) -> float:
    if key not in table:
        if default is None:
            raise CardError(path, f"{where}{key}", "missing required key")
        return default
    return as_float(path, table[key], f"{where}{key}")


def get_references(path: Path, table: dict[str, Any], key: str = "references") -> tuple[str, ...]:
    value = table.get(key, [])
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise CardError(path, key, "expected a string or a list of strings")
    return tuple(value)
