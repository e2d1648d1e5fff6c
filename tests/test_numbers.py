"""The one digit rule (bayeslag._internal.numbers) that the CLI, the reports and the dashboard
share: hand-worked cases, and the agreement of the digit count with what the CLI prints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayeslag._internal.numbers import (
    decimals,
    format_significant,
    significant_digits,
    significant_figures,
)
from bayeslag.cli._format import format_value


@pytest.mark.parametrize("u, sig, places", [
    (0.0312, 2, 3),    # 0.031
    (255.0, 2, -1),    # 260: tens
    (0.0996, 2, 2),    # rounds up to 0.10: one place fewer than 0.0996's 3
    (1.0, 1, 0),
    (0.096, 1, 1),     # 0.1
    (None, 2, None), (0.0, 2, None), (-1.0, 2, None), (math.nan, 2, None),
])
def test_decimals_by_hand(u, sig, places):
    assert decimals(u, sig) == places


@pytest.mark.parametrize("value, u, n", [
    (868.3, 255.0, 2),      # 870
    (0.0330, 0.0011, 3),    # 0.0330
    (4.03e17, 1e15, 4),     # 4.030e17 to the 1e14 place
    (1.0e9, 1e-6, 6),       # capped at 6
    (0.001, 10.0, 1),       # at least 1
    (0.0, 1.0, 3), (5.0, None, 3), (math.inf, 1.0, 3),  # fallback
])
def test_significant_figures_by_hand(value, u, n):
    assert significant_figures(value, u) == n


def test_significant_figures_is_what_the_cli_prints():
    """For values a few uncertainties wide (no cap reached) the digit count equals the
    significant digits of ``format_value``'s text: one rule, two presentations (seeded draws,
    deterministic)."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        u = float(10.0 ** rng.uniform(-4, -0.5))  # decimals >= 1: no trailing zeros of an integer
        value = float(u * rng.uniform(3, 900))
        text = format_value(value, u)
        assert significant_digits(text) == significant_figures(value, u, highest=99), \
            (value, u, text)


def test_format_significant_by_hand():
    assert format_significant(28.0, 2) == "28"
    assert format_significant(0.025, 2) == "0.025"
    assert format_significant(3.4e20, 2) == "3.4e+20"
    assert format_significant(9.96, 2) == "10"
    assert format_significant(1.0, 2) == "1.0"
    assert format_significant(0.0, 3) == "0.00"
