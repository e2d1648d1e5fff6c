"""The result of one evidence estimate and the names of the estimators.

:class:`EvidenceResult` (ln Z, its error and the estimator's details) and :data:`METHODS`, the
names of the estimators of :func:`bayeslag.evidence.log_evidence`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["METHODS", "EvidenceResult"]

METHODS = ("quadrature", "bridge", "nested", "laplace", "exact")


@dataclass(frozen=True)
class EvidenceResult:
    """One estimate of the log marginal likelihood ln Z (natural log, every constant included).

    Attributes
    ----------
    method : str
        ``quadrature``, ``bridge``, ``nested``, ``laplace`` or ``exact``.
    log_evidence : float
        ln Z.
    log_evidence_error : float or None
        The estimator's own 1-σ error of ln Z (see :mod:`bayeslag.evidence` for each); None for
        ``laplace``, an approximation without a Monte Carlo error (its ``details`` say what its
        bias is of the order of).
    details : dict
        Method-specific numbers (``time_s``, ``n_evaluations``, ``converged``, ``ess``,
        ``iterations``, ...), JSON-serialisable.
    """

    method: str
    log_evidence: float
    log_evidence_error: float | None
    details: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict."""
        return {"method": self.method, "log_evidence": self.log_evidence,
                "log_evidence_error": self.log_evidence_error, "details": dict(self.details)}

