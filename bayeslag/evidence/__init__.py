"""Marginal likelihoods (evidences) of lag models and Bayes factors between models.

The models are :class:`~bayeslag.numpyro_models.LagModel` instances.

ln Z = ln ∫ L(D | θ) p(θ) dθ with every constant included: the priors are normalised
distributions (numpyro's ``log_prob``), the likelihood is the normalised unbinned density of
:mod:`bayeslag.likelihood` (paper eq. realistic_pdf), and the sign-marginalised
``loguniform_scale`` prior carries its ½ per sign. Independent estimators
(:func:`log_evidence`), held against each other by ``tests/evidence/test_evidence.py``:

``"quadrature"`` (ground truth, 1 or 2 scalar dimensions)
    Deterministic quadrature of likelihood × prior in the sampled coordinates (λ; for the
    ``loguniform_scale`` prior log10 Λ with its uniform prior, the two signs summed inside the
    model's likelihood factor; or two scalar sites, e.g. λ and a card or nuisance parameter).
    The region is found around the posterior mass: a coarse scan over the prior's support
    (finite bounds, or its 1e-13 / 1 − 1e-13 quantiles), a safeguarded Newton search for the
    mode (forward-mode derivatives), the posterior scale from the Hessian, then mode ± 8 σ per
    axis joined with every scan point above max − 30 outside it (a second mode or a heavy
    tail) ± one scan spacing, extended until the log
    integrand at every soft end is below max − 30 (a neglected relative tail < 1e-13 per unit
    length of σ) and clipped at the hard prior edges, which are kept exactly. A soft (decaying)
    end uses the trapezoid rule, which converges geometrically for a smooth integrand that
    vanishes at both ends; an axis that ends on a hard edge uses the tanh-sinh rule (double
    exponential; the edge is never evaluated). Both rules are nested: level k + 1 halves the
    step and evaluates only the new nodes. The error is |I_k − I_(k−1)| of the last two levels
    (an over-estimate of the error of I_k for geometrically converging rules); levels are added
    until it is below ``tol`` (default 1e-8 in ln Z) and ``details["converged"]`` says whether
    that happened within ``max_level``. Limits: a mode narrower than the scan spacing and away
    from the highest scan point can be missed (as with any deterministic scan); the scan uses
    32 points per axis (15 in 2-D) by default (``scan``); ``scan=0`` starts Newton from the
    centre of the prior box instead (faster, for posteriors known to be unimodal).
``"bridge"``
    Bridge sampling (Meng & Wong 1996, iterative scheme as in Gronau et al. 2017,
    arXiv:1703.05984, sec. 2–3) from NUTS draws (:func:`bayeslag.inference.sample`, run here
    when ``posterior`` is None): the draws are mapped to numpyro's unconstrained space, the
    first half of every chain fits a multivariate normal proposal, the second half enters the
    iteration. The log posterior is −potential (numpyro's ``potential_energy``: every prior
    ``log_prob``, the likelihood factor and the log-Jacobian of the transforms; checked against
    the sampler's ``lp`` at one draw). The error is the relative mean-square error of
    Frühwirth-Schnatter (2004) as in Gronau et al. eq. 15–17, with the autocorrelation of the
    posterior-draw term from arviz-stats' ESS of that term; ``log_evidence_error`` = √RE² (the
    relative error of Z is the absolute error of ln Z). TOOLING.md measured this estimate
    1.1–1.4× too small on known problems; tests/evidence/test_evidence.py measures it again.
``"laplace"``
    The Laplace approximation in numpyro's unconstrained space: the mode ẑ of the potential U
    (the one bridge sampling uses: priors, likelihood factor and log-Jacobian) by a damped
    Newton iteration with exact derivatives (started from the NUTS draws' median and
    highest-``lp`` draw when ``posterior`` is given, else from the prior median; converged when
    the Hessian H is positive definite and the Newton decrement ∇Uᵀ H⁻¹ ∇U ≤ ``laplace_tol``),
    then ln Z ≈ −U(ẑ) + (d/2) ln 2π − ½ ln det H. Exact for a posterior that is Gaussian in the
    unconstrained coordinates; it has no Monte Carlo error, so ``log_evidence_error`` is None
    (``details["error_note"]``). ``details["second_order_term"]`` is the leading neglected
    (O(1/N)) term of the Laplace series, −⅛ Σ V_iijj + ⅛ Σ_k (Σ_i V_iik)² + 1/12 Σ V_ijk² in
    coordinates where the Hessian is the identity: the size of the approximation's bias (and
    ``log_evidence_second_order`` the estimate with it added). A mode on a prior edge, no
    convergence or an H that is not positive definite raise :class:`LaplaceError`.
``"nested"``
    blackjax nested slice sampling (``blackjax.nss``, Yallup, Kroupa & Handley 2026) on the
    unconstrained space: the prior of a particle is the sum of the prior ``log_prob`` and the
    log-Jacobian, its likelihood the model's likelihood factor; initial live points are prior
    draws. ``num_live`` (default 500) live points, ``num_delete`` replaced per step, the run
    stops when the live points' share of the evidence is below ``termination`` (default 1e-3,
    ln Z_live − ln Z_dead < ln 1e-3), then the final live points are added. ln Z and its error
    are the mean and standard deviation over 200 simulated shrinkage sequences
    (``blackjax.ns.utils.log_weights``: the sampler's own stochastic estimate);
    ``details["error_sqrt_H_over_n"]`` gives the classical √(H/n_live) beside it. The step
    function is compiled once per model, data shapes and settings (a cache).

The no-lag model (λ fixed to 0 and nothing else free) has ln Z = Σ_S log L_S(0) exactly:
:func:`no_lag_log_evidence`, or ``log_evidence(model, data, method="exact")`` with any λ model
of the same sources (only the λ prior differs; the result is the same for every card, since
κ_* does not enter at λ = 0).

Bayes factors: :func:`bayes_factor` (ln B_ab = ln Z_a − ln Z_b, errors added in quadrature,
the two estimates taken as independent), :func:`savage_dickey` (ln B_01 of λ = 0 against the
model's λ prior), :func:`jeffreys_reading` (Kass & Raftery 1995) and
:func:`equivalent_significance` (a labelled convention, see there).
"""

from __future__ import annotations

from bayeslag.evidence.bayes_factors import (
    BayesFactor,
    bayes_factor,
    equivalent_significance,
    jeffreys_reading,
)
from bayeslag.evidence.density_ratio import savage_dickey
from bayeslag.evidence.estimate import log_evidence, no_lag_log_evidence
from bayeslag.evidence.laplace import LaplaceError
from bayeslag.evidence.results import METHODS, EvidenceResult

__all__ = [
    "METHODS",
    "BayesFactor",
    "EvidenceResult",
    "LaplaceError",
    "bayes_factor",
    "equivalent_significance",
    "jeffreys_reading",
    "log_evidence",
    "no_lag_log_evidence",
    "savage_dickey",
]
