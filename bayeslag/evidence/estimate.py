"""The entry points of the evidence estimators.

:func:`log_evidence` (ln Z of a model for one data set by the chosen estimator) and
:func:`no_lag_log_evidence` (the exact ln Z of the no-lag model, λ = 0).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag.evidence.bridge import bridge_evidence
from bayeslag.evidence.densities import as_data
from bayeslag.evidence.laplace import laplace_evidence
from bayeslag.evidence.nested import nested_evidence
from bayeslag.evidence.quadrature import quadrature_evidence
from bayeslag.evidence.results import METHODS, EvidenceResult
from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import LagModel, ModelData

__all__ = ["log_evidence", "no_lag_log_evidence"]


# the no-lag model


def no_lag_log_evidence(model: LagModel, data: ModelData | Sequence[EventData]
                        ) -> EvidenceResult:
    """Log evidence of the no-lag model: λ = 0, every other parameter at its fixed value.

    There is nothing to integrate, so ln Z = Σ_S log L_S(0) exactly (the normalised
    likelihood at λ = 0). ``model`` supplies the sources and fixed parameters; its λ prior and
    its card are irrelevant (κ_* multiplies λ = 0). Models with sampled card or nuisance
    parameters have a non-trivial no-lag evidence: build ``build_model(card, sources,
    priors.with_lambda("fixed:0"))`` and integrate it with :func:`log_evidence`.
    """
    require_x64()
    data = as_data(model, data)
    extra = [s.name for s in model.sites if s.role not in ("lambda", "log10_Lambda")]
    if extra:
        raise ValueError(f"the no-lag evidence is a single likelihood value only when λ is the "
                         f"only free parameter; this model also samples {', '.join(extra)}: "
                         "build the model with the λ prior 'fixed:0' and call log_evidence")
    t0 = time.perf_counter()
    value = float(np.asarray(model.lambda_log_likelihood(np.zeros(1), data))[0])
    return EvidenceResult("exact", value, 0.0, {"lambda": 0.0, "time_s":
                                                time.perf_counter() - t0})


# ----------------------------------------------------------------------------------------------
# the entry point


def log_evidence(model: LagModel, data: ModelData | Sequence[EventData] | EventData,
                 method: str = "quadrature", *, rng_key: Any = 0, posterior: Any = None,
                 num_live: int = 500, num_delete: int | None = None,
                 num_inner_steps: int | None = None, termination: float = 1e-3,
                 max_dead: int | None = None, num_shrinkage: int = 200,
                 num_warmup: int = 1000, num_samples: int = 1000, num_chains: int = 4,
                 num_proposal: int | None = None, bridge_tol: float = 1e-10,
                 bridge_max_iter: int = 1000, scan: int | None = None, tol: float = 1e-8,
                 max_level: int | None = None, laplace_max_iter: int = 200,
                 laplace_tol: float = 1e-10, laplace_series: bool = True) -> EvidenceResult:
    """The log marginal likelihood ln Z of a model for one data set, with its error.

    Parameters
    ----------
    model : LagModel
        From :func:`bayeslag.numpyro_models.build_model`.
    data : ModelData or EventData (one per source)
    method : {"quadrature", "bridge", "nested", "laplace", "exact"}
        The estimator (see :mod:`bayeslag.evidence`). ``"exact"``: the no-lag model (λ = 0) of the
        model's sources, :func:`no_lag_log_evidence`.
    rng_key : int or PRNG key
        Seed of NUTS and of the bridge proposal draws (bridge), of the initial live points,
        the slice moves and the shrinkage draws (nested).
    posterior : xarray.DataTree, optional
        NUTS draws of this model and data (:func:`bayeslag.inference.sample`) for bridge
        sampling; sampled here with ``num_warmup``, ``num_samples``, ``num_chains`` if None.
        Laplace: the starting points of the mode search (their median and highest-``lp``
        draw; the prior median if None, no sampling).
    num_live, num_delete, num_inner_steps, termination, max_dead, num_shrinkage
        Nested sampling: live points (≥ 500 recommended), points replaced per step (default
        num_live // 20), slice steps per replacement (default max(5, 3 · dim)), stopping
        fraction of the evidence held by the live points, a cap on dead points (default
        200 · num_live) and the number of simulated shrinkage sequences for the error.
    num_warmup, num_samples, num_chains
        NUTS settings when bridge sampling samples the posterior itself.
    num_proposal : int, optional
        Bridge: proposal draws (default: as many as posterior draws in the iteration half).
    bridge_tol, bridge_max_iter
        Bridge: convergence of the iteration in ln Z.
    scan, tol, max_level
        Quadrature: scan points per axis, tolerance on |I_k − I_(k−1)| (ln Z), finest level.
    laplace_max_iter, laplace_tol, laplace_series
        Laplace: Newton iterations per starting point, convergence on the Newton decrement
        ∇Uᵀ H⁻¹ ∇U (nats), and whether to compute the leading neglected term of the Laplace
        series (``details["second_order_term"]``).

    Returns
    -------
    EvidenceResult
        ``log_evidence_error`` is None for ``"laplace"`` (no Monte Carlo error; see its
        ``details["error_note"]``).

    Raises
    ------
    LaplaceError
        ``"laplace"`` without a converged interior mode or with a Hessian that is not positive
        definite there.
    """
    require_x64()
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    data = as_data(model, data)
    if method == "exact":
        return no_lag_log_evidence(model, data)
    if method == "quadrature":
        return quadrature_evidence(model, data, scan=scan, tol=tol, max_level=max_level)
    if method == "laplace":
        return laplace_evidence(model, data, posterior=posterior, max_iter=laplace_max_iter,
                                tol=laplace_tol, series=laplace_series)
    if method == "bridge":
        return bridge_evidence(model, data, rng_key=rng_key, posterior=posterior,
                               num_warmup=num_warmup, num_samples=num_samples,
                               num_chains=num_chains, num_proposal=num_proposal,
                               max_iter=bridge_max_iter, tol=bridge_tol)
    return nested_evidence(model, data, rng_key=rng_key, num_live=num_live,
                           num_delete=num_delete, num_inner_steps=num_inner_steps,
                           termination=termination, max_dead=max_dead,
                           num_shrinkage=num_shrinkage)

