"""The NumPyro model of a lag-redshift card, one or several sources and their priors.

:func:`build_model` returns a :class:`LagModel`, a callable NumPyro model ``model(data)``. Its
only argument is a :class:`ModelData` pytree — the padded event arrays of each source and the
κ_* basis of each source (κ_*(z; θ) = offset + basis @ θ, :func:`bayeslag.physics.kappa_basis`)
— so a new data set of the same shapes reuses the compiled sampler
(``MCMC(..., jit_model_args=True)``, see :func:`bayeslag.inference.sample`).

The likelihood is :mod:`bayeslag.likelihood` (paper eq. realistic_pdf), not a second
implementation: the model adds priors and one ``numpyro.factor("log_likelihood", ...)`` equal to
Σ_S −L_S/2 over the sources. A source without nuisance parameters uses
:func:`bayeslag.likelihood.profile_function` (its λ-independent per-event factors are computed
once per evaluation instead of inside the λ-dependent expression, same value as
:func:`~bayeslag.likelihood.neg2_log_likelihood`); a source with nuisance parameters uses
:func:`~bayeslag.likelihood.neg2_log_likelihood_mu` on its card's
:class:`~bayeslag.sources.SourceModel` with the sampled fields put in by ``_replace``. The
per-event values for ArviZ's ``log_likelihood`` group come from
:func:`~bayeslag.likelihood.per_event_log_density` at each posterior draw
(:meth:`LagModel.pointwise_log_likelihood`), outside the sampler, so that NUTS never carries
(draws × events) arrays.

Sites
-----
``lam``
    λ [s TeV^-I], for a prior on λ (``uniform``, ``normal``, ...).
``log10_Lambda_GeV`` (and deterministic ``lam_abs``, ``sign_log_odds``)
    For the ``loguniform_scale`` prior: log10 of the scale Λ [GeV], uniform, and the sign of λ
    marginalised exactly. NUTS cannot move between two components separated by the gap
    |λ| < λ(Λ_max) around 0 (nor sample a discrete sign), so the model sums the likelihood over
    the two signs with their prior probabilities 1/2::

        p(D | Λ) = ½ L(+|λ(Λ)|) + ½ L(−|λ(Λ)|)      (log-sum-exp, both signs in one vmapped pass)

    and records ``sign_log_odds`` = log L(+|λ|) − log L(−|λ|). After sampling,
    :func:`bayeslag.inference.sample` draws the sign of each draw from its exact conditional
    posterior p(+ | Λ, D) = sigmoid(sign_log_odds), which gives exact joint draws of (Λ, sign)
    and so of λ (``lam`` in the posterior). The sampled coordinate log Λ has a smooth, bounded
    posterior even when the data cannot tell the signs apart. Cost: two likelihood values per
    gradient (one pass over the events).
card parameters (``eta1``, ``eta2``, ``eta3``, ``D_s``, ``C_v``, ...)
    When given a prior; then deterministic ``kappa_star`` (one per source) is recorded. They are
    shared by all sources, as λ is.
``SOURCE.FIELD`` (e.g. ``grb090510_lat.spectrum.index``)
    Per-source nuisance parameters, see :func:`nuisance_fields`.
``tau.SOURCE``, ``lag_mu.SOURCE``, ``tau_mean.CLASS``, ``tau_scale.CLASS``, ``tau_raw.SOURCE``
    Source-intrinsic lags (``[intrinsic]`` of the prior file, ``--intrinsic``): the observed
    intrinsic delay (1+z) τ_S ((E(1+z))^I − (E_ref(1+z))^I) equals the propagation delay of
    μ_int = 2(1+z)^(I+1) τ_S/(I+1), so source S's likelihood is L_S(λκ_S + μ_int,S).
    ``per-source``: τ_S with its own prior; ``hierarchical``: τ_S ~ N(mean_c, scale_c) for the
    source's class c, hyperpriors on mean_c and scale_c. In the default ``aligned`` coordinates
    NUTS samples each source's total lag ``lag_mu.SOURCE`` = λκ_S + μ_int,S (pinned by its
    data) from its conditional prior given λ (and the class hyperparameters) and ``tau.SOURCE``
    is derived; ``non-centred`` samples ``tau_raw.SOURCE`` = ε_S with τ_S = mean_c + scale_c ε_S
    (hierarchical) or ``tau.SOURCE`` directly (per-source).
``SOURCE.template.length_scale``, ``.amplitude``, ``.log_heights_raw``
    A flexible emission profile (``[template.SOURCE] kind = "flexible"``,
    :mod:`bayeslag.numpyro_models.templates`).
"""

from bayeslag.numpyro_models.data import ModelData
from bayeslag.numpyro_models.fields import (
    default_intrinsic_scale,
    default_lambda_prior,
    nuisance_fields,
)
from bayeslag.numpyro_models.grid_functions import lambda_fgh_function, lambda_grid_function
from bayeslag.numpyro_models.model import (
    LIKELIHOODS,
    LagModel,
    build_model,
    interpolated_data,
    model_data,
    prepared_data,
    prepared_data_many,
)

__all__ = [
    "LIKELIHOODS",
    "LagModel",
    "ModelData",
    "build_model",
    "default_intrinsic_scale",
    "default_lambda_prior",
    "interpolated_data",
    "lambda_fgh_function",
    "lambda_grid_function",
    "model_data",
    "nuisance_fields",
    "prepared_data",
    "prepared_data_many",
]
