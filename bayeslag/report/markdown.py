r"""Markdown building blocks shared by the reports: tables, numbers, durations, priors.

Every table a report module writes goes through :func:`table`, which escapes what would break
a GitHub-flavoured Markdown table: a ``|`` inside a cell (written ``\|``; GitHub and
markdown-it otherwise split the cell there, dropping or shifting the cells after it) and a
line break (a table row is one line: breaks become spaces). Numbers are shown with
:func:`sig` (a fixed number of significant figures), ``median [16 %, 84 %]`` bands with
:func:`band`, seconds with :func:`duration` (``1 min 46 s``) and λ priors with
:func:`prior_text` (``λ ~ Uniform(−124, 124) s TeV⁻¹``).

No plotting library, no JAX: importable anywhere below the workflows.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["MINUS", "band", "code", "duration", "escape_cell", "lambda_unit", "prior_text",
           "sig", "table"]

#: U+2212, the minus sign of displayed (not machine-read) formulas such as prior ranges
MINUS = "\u2212"
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def escape_cell(value: Any) -> str:
    r"""One table cell as Markdown text: ``|`` escaped as ``\|``, line breaks as spaces.

    None is shown as an em dash; floats go through :func:`sig`; everything else through
    ``str``. An already escaped ``\|`` is kept as it is (not doubled).
    """
    if value is None:
        return "—"
    if isinstance(value, float):
        return sig(value)
    text = str(value)
    text = re.sub(r"\s*(?:\r\n|\r|\n)\s*", " ", text).strip()
    return re.sub(r"(?<!\\)\|", r"\\|", text)


def table(header: Sequence[Any], rows: Sequence[Sequence[Any]],
          align: Sequence[str] | None = None) -> list[str]:
    """A GitHub-flavoured Markdown table, one string per line (no blank line around it).

    Parameters
    ----------
    header : sequence
        Column titles (at least one).
    rows : sequence of sequences
        Each row as many cells as ``header``; cells are escaped with :func:`escape_cell`.
    align : sequence of {"left", "right", "center", ""}, optional
        Per column; default no alignment marks.

    Returns
    -------
    list of str

    Raises
    ------
    ValueError
        No column, a row of the wrong length (named by its index and first cell), or an
        unknown alignment.
    """
    header = list(header)
    if not header:
        raise ValueError("table: the header has no column")
    marks = {"": "---", "left": ":---", "right": "---:", "center": ":---:"}
    align = [""] * len(header) if align is None else list(align)
    if len(align) != len(header):
        raise ValueError(f"table: {len(align)} alignments for {len(header)} columns")
    bad = [a for a in align if a not in marks]
    if bad:
        raise ValueError(f"table: unknown alignment(s) {bad}; use one of "
                         f"{', '.join(repr(k) for k in marks)}")
    lines = ["| " + " | ".join(escape_cell(h) for h in header) + " |",
             "|" + "|".join(marks[a] for a in align) + "|"]
    for i, row in enumerate(rows):
        row = list(row)
        if len(row) != len(header):
            first = escape_cell(row[0]) if row else "(empty)"
            raise ValueError(f"table: row {i} ({first!r}) has {len(row)} cells, the header "
                             f"{len(header)}")
        lines.append("| " + " | ".join(escape_cell(c) for c in row) + " |")
    return lines


def sig(x: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant figures, trailing zeros kept (``0.130``).

    Integers ≥ 10^digits are shown whole (``1235``) up to 10^6; smaller than 1e-3 or from 1e6
    on in exponent form (``7.58e-4``). None and NaN give an em dash, ±inf ``±∞``; booleans
    ``yes``/``no``; a non-number is returned as text.
    """
    if isinstance(x, bool):
        return "yes" if x else "no"
    if x is None:
        return "—"
    if not isinstance(x, (int, float)):
        try:
            x = float(x)
        except (TypeError, ValueError):
            return str(x)
    if digits < 1:
        raise ValueError(f"sig: digits must be ≥ 1, got {digits}")
    x = float(x)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    if x == 0.0:
        return "0"
    ax = abs(x)
    if ax < 1e-3 or ax >= 1e6:
        mant, exp = f"{x:.{digits - 1}e}".split("e")
        return f"{mant}e{int(exp)}"
    if ax >= 10 ** digits:
        return f"{x:.0f}"
    text = f"{x:#.{digits}g}"
    if "e" in text:  # 999.95 rounds up to 1.00e+03 at 3 digits
        return f"{x:.0f}"
    return text.rstrip(".")


def band(median: Any, low: Any, high: Any, digits: int = 3) -> str:
    """``median [low, high]`` (e.g. a median over realisations and its 16–84 % range)."""
    return f"{sig(median, digits)} [{sig(low, digits)}, {sig(high, digits)}]"


def duration(seconds: Any) -> str:
    """Seconds as people read them: ``4.5 s``, ``45 s``, ``1 min 46 s``, ``2 h 05 min``.

    Raises
    ------
    ValueError
        A negative or non-finite number of seconds.
    """
    s = float(seconds)
    if not math.isfinite(s) or s < 0:
        raise ValueError(f"duration: expected a finite number of seconds ≥ 0, got {seconds!r}")
    if s < 10:
        return f"{sig(s, 2)} s"
    if s < 59.5:
        return f"{s:.0f} s"
    if s < 3600 - 0.5:
        m, r = divmod(round(s), 60)
        return f"{m} min {r} s" if r else f"{m} min"
    h, r = divmod(round(s / 60), 60)
    return f"{h} h {r:02d} min"


def code(text: Any) -> str:
    """Inline code: the text in a backtick fence longer than any backtick run inside it."""
    text = re.sub(r"\s*(?:\r\n|\r|\n)\s*", " ", str(text))
    runs = [len(m) for m in re.findall(r"`+", text)]
    fence = "`" * (max(runs, default=0) + 1)
    pad = " " if text.startswith("`") or text.endswith("`") else ""
    return f"{fence}{pad}{text}{pad}{fence}"


def lambda_unit(order: int | None) -> str:
    """The unit of λ for cards of order I: ``s TeV⁻¹``, ``s TeV⁻²``; ``s TeV⁻ᴵ`` when None."""
    if order is None:
        return "s TeV⁻ᴵ"
    return "s TeV" + f"-{int(order)}".translate(_SUPERSCRIPT)


def _num(v: Any) -> str:
    """A prior parameter: ``g`` format with the true minus sign."""
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_num(x) for x in v) + "]"
    try:
        text = f"{float(v):g}"
    except (TypeError, ValueError):
        return str(v)
    return text.replace("-", MINUS)


def prior_text(prior: Mapping[str, Any] | str, order: int | None = None) -> str:
    """A λ prior as people write it.

    Parameters
    ----------
    prior : mapping or str
        ``{"dist": kind, <parameter>: value, ...}`` (:meth:`bayeslag.priors.Prior.to_dict`,
        ``kind`` also accepted for ``dist``), or the text of
        :meth:`bayeslag.priors.Prior.describe` (``uniform(low=-124, high=124)``, optionally
        followed by `` (label)``, kept as a remark).
    order : int, optional
        The cards' order I (the unit of λ).

    Returns
    -------
    str
        E.g. ``λ ~ Uniform(−124, 124) s TeV⁻¹``, ``λ ~ Normal(μ = 0, σ = 50) s TeV⁻¹``,
        ``|Λ| ~ LogUniform(0.001, 1000) E_P, either sign of λ``. Unknown kinds are shown as
        ``λ ~ kind(name = value, ...)``; text that is not of the ``describe`` form is returned
        unchanged.
    """
    remark = ""
    if isinstance(prior, str):
        m = re.fullmatch(r"\s*(\w+)\((.*?)\)\s*(?:\((.*)\))?\s*", prior)
        if m is None:
            return prior
        params: dict[str, Any] = {}
        for part in filter(None, (p.strip() for p in m.group(2).split(","))):
            if "=" not in part:
                return prior
            k, v = part.split("=", 1)
            try:
                params[k.strip()] = float(v)
            except ValueError:
                return prior
        kind, remark = m.group(1), (m.group(3) or "")
    else:
        params = {k: v for k, v in prior.items() if k not in ("dist", "kind")}
        kind = str(prior.get("dist", prior.get("kind", "")))
        if not kind:
            raise ValueError(f"prior_text: no 'dist' in {dict(prior)!r}")
    unit = lambda_unit(order)
    kind = kind.replace("-", "_")
    p = params
    if kind == "uniform" and {"low", "high"} <= set(p):
        text = f"λ ~ Uniform({_num(p['low'])}, {_num(p['high'])}) {unit}"
    elif kind == "normal" and {"loc", "scale"} <= set(p):
        text = f"λ ~ Normal(μ = {_num(p['loc'])}, σ = {_num(p['scale'])}) {unit}"
    elif kind == "truncated_normal" and {"loc", "scale"} <= set(p):
        lo, hi = p.get("low", -math.inf), p.get("high", math.inf)
        text = (f"λ ~ Normal(μ = {_num(p['loc'])}, σ = {_num(p['scale'])}) truncated to "
                f"[{_num(lo) if math.isfinite(float(lo)) else MINUS + '∞'}, "
                f"{_num(hi) if math.isfinite(float(hi)) else '∞'}] {unit}")
    elif kind == "loguniform_scale" and {"Lambda_min_GeV", "Lambda_max_GeV"} <= set(p):
        from bayeslag.physics import PLANCK_ENERGY_GEV

        lo = float(p["Lambda_min_GeV"]) / PLANCK_ENERGY_GEV
        hi = float(p["Lambda_max_GeV"]) / PLANCK_ENERGY_GEV
        text = f"|Λ| ~ LogUniform({_num(lo)}, {_num(hi)}) E_P, either sign of λ"
        if remark.startswith("log-uniform"):  # the label of compare's Λ-based prior: said
            remark = ""
    else:
        inner = ", ".join(f"{k} = {_num(v)}" for k, v in p.items())
        text = f"λ ~ {kind}({inner})"
    return f"{text} ({remark})" if remark else text
