"""Bayes factors between two evidences and their readings.

:class:`BayesFactor`, :func:`bayes_factor` (ln B_ab = ln Z_a − ln Z_b, errors added in
quadrature), :func:`jeffreys_reading` (the Kass & Raftery 1995 scale) and
:func:`equivalent_significance` (a Gaussian-equivalent number of σ under a labelled convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from bayeslag.evidence.results import EvidenceResult

__all__ = ["BayesFactor", "bayes_factor", "equivalent_significance", "jeffreys_reading"]


@dataclass(frozen=True)
class BayesFactor:
    """ln B_ab = ln Z_a − ln Z_b with its propagated error.

    Attributes
    ----------
    log_bayes_factor : float
        ln B_ab (> 0 favours ``model_a``).
    error : float or None
        1-σ error of ln B_ab (None when an estimate has none, e.g. a Laplace approximation).
    model_a, model_b : str
        Names of the two models (numerator, denominator).
    method : str
        How it was computed (``"quadrature - bridge"``, ``"savage_dickey_kde"``, ...).
    details : dict
    """

    log_bayes_factor: float
    error: float | None
    model_a: str = "a"
    model_b: str = "b"
    method: str = ""
    details: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    @property
    def reading(self) -> str:
        """:func:`jeffreys_reading` of this Bayes factor."""
        return jeffreys_reading(self.log_bayes_factor, (self.model_a, self.model_b))

    def to_dict(self) -> dict[str, Any]:
        """The Bayes factor as a plain dict (for JSON output).

        Returns
        -------
        dict
            ``log_bayes_factor``, ``error``, ``model_a``, ``model_b``, ``method``, ``reading``
            (:attr:`reading`) and a copy of ``details``.
        """
        return {"log_bayes_factor": self.log_bayes_factor, "error": self.error,
                "model_a": self.model_a, "model_b": self.model_b, "method": self.method,
                "reading": self.reading, "details": dict(self.details)}


def bayes_factor(result_a: EvidenceResult, result_b: EvidenceResult, *, model_a: str = "a",
                 model_b: str = "b") -> BayesFactor:
    """The Bayes factor ln B_ab = ln Z_a − ln Z_b of two evidence estimates.

    Its error is √(σ_a² + σ_b²) (the two estimates independent; for bridge or nested estimates
    from the same draws this is not so — compute them separately); None when either estimate
    has no stated error (``laplace``: an approximation, not a Monte Carlo estimate).
    """
    lnb = result_a.log_evidence - result_b.log_evidence
    if result_a.log_evidence_error is None or result_b.log_evidence_error is None:
        err = None
    else:
        err = float(math.hypot(result_a.log_evidence_error, result_b.log_evidence_error))
    return BayesFactor(float(lnb), err, model_a, model_b,
                       f"{result_a.method} - {result_b.method}")


def jeffreys_reading(ln_b: float, names: tuple[str, str] = ("a", "b")) -> str:
    """The Kass & Raftery (1995, JASA 90, 773, sec. 3.2) reading of ln B_ab.

    On |ln B| (natural log; their 2 ln B scale halved): < 1 "not worth more than a bare
    mention", 1–3 "positive", 3–5 "strong", > 5 "very strong", in favour of ``names[0]``
    when ln B > 0, else ``names[1]``. A convention, not a probability.
    """
    a, b = names
    mag = abs(float(ln_b))
    favoured = a if ln_b > 0 else b
    if mag < 1:
        label = "not worth more than a bare mention"
    elif mag < 3:
        label = "positive"
    elif mag < 5:
        label = "strong"
    else:
        label = "very strong"
    if mag < 1:  # "evidence for X not worth more than a bare mention" reads; the other order not
        return (f"evidence for {favoured} {label} (|ln B| = {mag:.2f}; Kass & Raftery 1995 "
                "scale)")
    return f"{label} evidence for {favoured} (|ln B| = {mag:.2f}; Kass & Raftery 1995 scale)"


def equivalent_significance(ln_b: float, convention: str = "sellke") -> dict[str, Any]:
    """A Gaussian-equivalent significance of ln B, under a stated convention.

    ``"sellke"`` (default): the Sellke, Bayarri & Berger (2001, Am. Stat. 55, 62) calibration.
    For a p-value p < 1/e the Bayes factor against the null is at most B ≤ −1/(e p ln p); the
    p-value equivalent to B is the p solving −e p ln p = 1/B, turned into a two-sided Gaussian
    number of σ. Defined for B > 1 (p < 1/e); at B ≤ 1 the result is 0 σ. Examples:
    B = 2.46 ↔ p = 0.05 (1.96 σ), B = 23.0 ↔ p = 0.0027 (3 σ).

    ``"wilks"``: treats 2 |ln B| as a likelihood-ratio statistic with one degree of freedom
    (χ²₁), σ = √(2 |ln B|). Only a reading aid: a Bayes factor is not a likelihood ratio.

    Returns
    -------
    dict
        ``sigma``, ``p_value`` (two-sided), ``favours`` ("a" if ln B > 0 else "b") and
        ``convention`` (the text of the convention used).
    """
    from scipy import optimize, special

    mag = abs(float(ln_b))
    favours = "a" if ln_b > 0 else "b"
    if convention == "wilks":
        sigma = math.sqrt(2.0 * mag)
        p = float(special.erfc(sigma / math.sqrt(2.0)))
        text = "Wilks-type reading: 2|ln B| ~ chi^2_1, sigma = sqrt(2|ln B|) (a convention)"
    elif convention == "sellke":
        text = ("Sellke-Bayarri-Berger calibration: B = -1/(e p ln p), p two-sided Gaussian "
                "(a convention; a bound, not a frequentist p-value)")
        if mag <= 0.0:
            return {"sigma": 0.0, "p_value": 1.0, "favours": favours, "convention": text}

        # solve ln(-e p ln p) = -ln B for ln p in (-inf, -1)
        def g(lp: float) -> float:
            return 1.0 + lp + math.log(-lp) + mag

        lp = optimize.brentq(g, -mag - 50.0 - 10 * math.log1p(mag), -1.0, xtol=1e-14)
        p = math.exp(lp)
        sigma = float(-special.ndtri(0.5 * p)) if p > 0 else math.inf
    else:
        raise ValueError(f"convention must be 'sellke' or 'wilks', got {convention!r}")
    return {"sigma": float(sigma), "p_value": float(p), "favours": favours,
            "convention": text}
