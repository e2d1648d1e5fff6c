"""How the commands print numbers and tables for people (the ``--json`` outputs keep every digit).

* :func:`decimals` and :func:`format_group`: a value and the values that go with it (λ_min and
  its limits, a posterior mean and its intervals) rounded to the decimal place of the
  uncertainty's second significant digit, so that the number of digits says how well the value
  is known; fixed notation where it reads well, else one shared power of ten.
* :func:`format_scale`: a limit on the scale Λ in GeV and in units of the Planck energy E_P
  (PHYSICS.md), with as many significant digits as the λ limit it comes from.
* :func:`fit_table`: a text table that fits a terminal width, wrapping the cells of the
  columns that may wrap.
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Mapping, Sequence

from bayeslag._internal.numbers import decimals, format_significant, significant_digits
from bayeslag._internal.numbers import finite as _finite

__all__ = ["SIGMA_PER_HALF_WIDTH_95", "decimals", "fit_table", "format_group",
           "format_scale", "format_significant", "format_value", "short_reference",
           "significant_digits"]

#: Half-width of a 95 % (Δ(−2 ln L) = 3.84) interval in units of σ: 1.96.
SIGMA_PER_HALF_WIDTH_95 = 1.959963984540054

#: Most decimal places printed in fixed notation (finer precision: powers of ten).
_MAX_FIXED_DECIMALS = 6
#: Largest magnitude printed in fixed notation.
_MAX_FIXED = 1e7


def _no_negative_zero(text: str) -> str:
    return text[1:] if text.startswith("-") and not any(c in "123456789" for c in
                                                         text.split("e")[0]) else text


def format_group(values: Sequence[float | None], uncertainty: float | None, *,
                 sig: int = 2, fallback_digits: int = 4, none: str = "unbounded") -> list[str]:
    """``values`` rounded to the decimal place of ``uncertainty``'s ``sig``-th digit.

    All values share that decimal place. Fixed notation when it needs at most six decimals and
    every value is below 1e7 in magnitude, else scientific notation with the power of ten of
    the largest value shared by all (``-2.0e-09``, ``0.1e-09``). Without a usable uncertainty
    each value gets ``fallback_digits`` significant digits. ``None`` values print as ``none``.
    """
    places = decimals(uncertainty, sig)
    finite = [abs(v) for v in values if _finite(v)]
    out: list[str] = []
    if places is None:
        for v in values:
            out.append(none if v is None else f"{v:.{fallback_digits}g}")
        return out
    largest = max([*finite, abs(uncertainty)])
    if places <= _MAX_FIXED_DECIMALS and largest < _MAX_FIXED:
        for v in values:
            if v is None:
                out.append(none)
            elif not _finite(v):
                out.append(f"{v}")
            else:
                text = f"{v:.{places}f}" if places >= 0 else f"{round(v, places):.0f}"
                out.append(_no_negative_zero(text))
        return out
    exponent = math.floor(math.log10(largest))
    mantissa_places = max(0, exponent + places)
    scale = 10.0 ** exponent
    for v in values:
        if v is None:
            out.append(none)
        elif not _finite(v):
            out.append(f"{v}")
        else:
            text = f"{v / scale:.{mantissa_places}f}e{exponent:+03d}"
            out.append(_no_negative_zero(text))
    return out


def format_value(value: float | None, uncertainty: float | None, **kwargs) -> str:
    """One value rounded as :func:`format_group` does."""
    return format_group([value], uncertainty, **kwargs)[0]




def format_scale(gev: float | None, planck_gev: float, digits: int = 3,
                 none: str = "unbounded") -> str:
    """A scale Λ as ``"1.2e+18 GeV (0.098 E_P)"`` with ``digits`` significant digits (2 to 6)."""
    if gev is None or not _finite(gev):
        return none
    n = min(max(2, int(digits)), 6)
    return f"{format_significant(gev, n)} GeV ({format_significant(gev / planck_gev, n)} E_P)"




# ----------------------------------------------------------------------------------------------
# tables that fit a terminal


def _wrap_cell(text: str, width: int, separators: Sequence[str]) -> list[str]:
    """``text`` in lines of at most ``width``, broken after the first separator that helps.

    Pieces are packed greedily after ``separators[0]``; a piece longer than ``width`` is
    broken after the next separator, and so on (words longer than the column are cut).
    """
    if len(text) <= width:
        return [text]
    if not separators:
        return textwrap.wrap(text, width, break_long_words=True,
                             break_on_hyphens=False) or [""]
    pieces = _split_keep(text, separators[0])
    if len(pieces) == 1:
        return _wrap_cell(text, width, separators[1:])
    lines: list[str] = []
    current = ""
    for piece in pieces:
        if len((current + piece).rstrip()) <= width:
            current += piece
            continue
        if current.strip():
            lines.append(current.rstrip())
        current = piece.lstrip()
        if len(current.rstrip()) > width:
            sub = _wrap_cell(current.rstrip(), width, separators[1:])
            lines.extend(sub[:-1])
            current = sub[-1] + (" " if current.endswith(" ") else "")
    if current.strip():
        lines.append(current.rstrip())
    return lines or [""]


def _split_keep(text: str, sep: str) -> list[str]:
    parts = text.split(sep)
    return [p + sep for p in parts[:-1]] + [parts[-1]]


def fit_table(rows: list[list[str]], header: list[str], width: int = 100,
              wrap: Mapping[int, int] | None = None,
              separators: Sequence[str] = ("; ", ", ", " ")) -> str:
    """A plain-text table no wider than ``width`` (as far as the fixed columns allow).

    Columns keep their natural width while the table fits. Otherwise the columns of ``wrap``
    (column index → narrowest width) are narrowed one character at a time, the widest first,
    and their cells wrapped onto continuation lines, broken after ``separators`` where
    possible (the first that helps: ``"; "``, then ``", "``, then spaces).
    """
    ncol = len(header)
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(ncol)]
    mins = {i: max(1, int(m)) for i, m in (wrap or {}).items() if 0 <= i < ncol}
    excess = sum(widths) + 2 * (ncol - 1) - width
    while excess > 0:
        free = [i for i in mins if widths[i] > mins[i]]
        if not free:
            break
        widest = max(free, key=lambda j: widths[j])
        widths[widest] -= 1
        excess -= 1

    def block(cells: list[str]) -> list[str]:
        wrapped = [_wrap_cell(c, widths[i], separators) if i in mins else [c]
                   for i, c in enumerate(cells)]
        lines = []
        for k in range(max(len(w) for w in wrapped)):
            parts = [(w[k] if k < len(w) else "").ljust(widths[i])
                     for i, w in enumerate(wrapped)]
            lines.append("  ".join(parts).rstrip())
        return lines

    lines = block([str(h) for h in header])
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        lines += block([str(c) for c in r])
    return "\n".join(lines)


_AUTHOR = re.compile(r"^(?:[A-Z][a-z]?\.(?:\s*-?[A-Z]\.)*\s+)+(?P<surname>[^\s,]+(?:\s+[^\s,]+)*?)"
                     r"(?P<etal>\s+et al\.)?$")
_ARXIV = re.compile(r"arXiv:\s*(?P<id>[\w./-]+?)(?=[\s,;\]]|$)")


def short_reference(text: str) -> str:
    """A short citation: ``Jacob & Piran, arXiv:0712.2170``, ``Caroff et al., arXiv:...``.

    The leading author names (``X. Surname`` pieces separated by commas and ``and``) give
    the first surname, ``& Second`` for two authors, ``et al.`` for more; the arXiv
    identifier is kept when there is one, else the rest of the reference (journal). A text
    that does not start with author names is returned unchanged.
    """
    text = " ".join(str(text).split())
    pieces = re.split(r",\s+|\s+and\s+", text)
    surnames: list[str] = []
    etal = False
    used = 0
    for piece in pieces:
        m = _AUTHOR.match(piece)
        if not m:
            break
        surnames.append(m.group("surname"))
        used += 1
        if m.group("etal"):
            etal = True
            break
    if not surnames:
        return text
    if etal or len(surnames) > 2:
        who = f"{surnames[0]} et al."
    elif len(surnames) == 2:
        who = f"{surnames[0]} & {surnames[1]}"
    else:
        who = surnames[0]
    arxiv = _ARXIV.search(text)
    if arxiv:
        return f"{who}, arXiv:{arxiv.group('id')}"
    rest = ", ".join(pieces[used:]).strip()
    rest = re.sub(r"\s*\[[^\]]*\]$", "", rest)  # a trailing [BibTeX key]
    return f"{who}, {rest}" if rest else who
