"""Shared helpers for validating TOML cards: errors name the file, the key and what was expected."""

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


class CardError(ValueError):
    """A card file is malformed: the message names the file, the key and what was expected."""

    def __init__(self, path: Path | str, key: str, message: str) -> None:
        self.path = str(path)
        self.key = key
        super().__init__(f"{path}: key '{key}': {message}")


def read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise CardError(path, "<file>", f"not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise CardError(path, "<file>", f"not valid TOML: not UTF-8 text ({exc})") from None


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
                        f"expected a string, got {type(value).__name__} {value!r}")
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
                        f"expected an integer, got {type(value).__name__} {value!r}")
    return value


def as_float(path: Path, value: Any, key: str) -> float:
    if isinstance(value, str):
        if _CODE_LIKE.search(value):
            raise CardError(path, key, f"value {value!r} looks like code; cards are data and "
                            "are never evaluated; write a number")
        raise CardError(path, key, f"expected a number, got the string {value!r}")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CardError(path, key, f"expected a number, got {type(value).__name__} {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise CardError(path, key, f"expected a finite number, got {value!r}")
    return out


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
