"""How many digits a number gets: the one rule that the CLI, the reports and the dashboard share.

* :func:`decimals`: the decimal places that show an uncertainty with ``sig`` significant digits
  (the place of a value's last printed digit when the uncertainty sets the digits);
* :func:`significant_figures`: the significant figures of a value printed to that place;
* :func:`format_significant`: a number with a given count of significant figures, fixed
  notation where it shows exactly those digits, else scientific;
* :func:`significant_digits`: the significant digits of a number as printed.

The presentation on top of them differs by where a number is read — the terminal tables of
``bayeslag.cli._format``, the Markdown of ``bayeslag.report.markdown.sig``, the dashboard's
``round_to_mcse`` — but every one of them takes its digit count from here.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["decimals", "finite", "format_significant", "significant_digits",
           "significant_figures"]


def finite(x: Any) -> bool:
    """True for a finite int or float (not a bool, not None)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def decimals(uncertainty: Any, sig: int = 2) -> int | None:
    """Decimal places that show ``uncertainty`` with ``sig`` significant digits.

    Negative for an uncertainty of tens or more (−1: round to tens); None when the uncertainty
    is missing, zero or not finite (the caller then falls back to a fixed number of
    significant digits). An uncertainty that rounds up to the next power of ten (0.0996 with
    two digits is 0.100) gets one place fewer.
    """
    if not finite(uncertainty) or uncertainty <= 0:
        return None
    places = sig - 1 - math.floor(math.log10(uncertainty))
    if round(uncertainty, places) >= 10.0 ** (sig - places):
        places -= 1
    return places


def significant_figures(value: Any, uncertainty: Any, *, sig: int = 2, fallback: int = 3,
                        lowest: int = 1, highest: int = 6) -> int:
    """Significant figures of ``value`` printed to the place of ``uncertainty``'s digit ``sig``.

    The place is :func:`decimals`; the count is kept between ``lowest`` and ``highest``, and is
    ``fallback`` when the value is zero or not finite or the uncertainty is unusable:
    ``significant_figures(868.3, 255.0)`` → 2 (tens: ``870``),
    ``significant_figures(0.0330, 0.0011)`` → 3 (``0.0330``).
    """
    places = decimals(uncertainty, sig)
    if places is None or not finite(value) or value == 0:
        return fallback
    return min(highest, max(lowest, math.floor(math.log10(abs(value))) + places + 1))


def significant_digits(text: str) -> int:
    """Significant digits of a number as printed (``"0.0250"`` → 3, ``"-1.2e+03"`` → 2)."""
    mantissa = text.strip().lstrip("+-").split("e")[0].split("E")[0]
    digits = mantissa.replace(".", "").lstrip("0")
    return max(1, len(digits))


def format_significant(x: float, digits: int) -> str:
    """``x`` with ``digits`` significant digits: ``28``, ``0.025``, ``3.4e+20``, ``2.8e+02``.

    Fixed notation when it shows exactly those digits (1e-4 ≤ |x| < 10^digits), else
    scientific; trailing zeros are kept (``1.0``: two digits).
    """
    if not finite(x):
        return f"{x}"
    n = max(1, int(digits))
    if x == 0:
        return f"{0:.{n - 1}f}"
    rounded = float(f"{x:.{n - 1}e}")  # 9.96 with two digits is 10: its exponent is 1
    e = math.floor(math.log10(abs(rounded)))
    if -4 <= e < n:
        return f"{rounded:.{n - 1 - e}f}"
    return f"{x:.{n - 1}e}"
