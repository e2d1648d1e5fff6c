"""Model comparison: evidences and Bayes factors between lag-redshift cards (``bayeslag compare``).

For one data set (one source or several combined) and a list of cards — the first is the
reference — :func:`compare_models` computes ln Z of every card with each requested estimator of
:mod:`bayeslag.evidence` (``quadrature``, ``bridge``, ``nested``), the ln B matrix, ln B per
source (quadrature, for λ-only models), a prior-sensitivity table and the Savage–Dickey
cross-check against the no-lag model. :func:`result_json` is the object ``--json`` prints and
:func:`full_json` everything the report shows; the report itself (Markdown/HTML, plots, tables)
is :func:`bayeslag.report.write_comparison_report`.

The prior
---------
Bayes factors between cards are only meaningful under one prior on the quantity the cards
share: λ = 1/(H0 Λ^I) is defined without reference to κ_*, so one λ prior is one prior on the
scale Λ for every card of the same order. Without ``--prior``/``--lambda-prior`` the comparison
uses one uniform λ prior for all cards, symmetric, with the largest of the cards' default
half-widths (:func:`bayeslag.numpyro_models.default_lambda_prior`), so that no card's likelihood
is cut by it. Cards of different orders I cannot share a λ prior; a comparison across orders
needs a ``loguniform-scale`` prior (on Λ, common to all orders) and is refused otherwise.

Prior sensitivity
-----------------
Each comparison is repeated under alternative λ priors (by default: the configured prior ten
times wider, and, unless it already is one, a log-uniform prior on |Λ| in
[1e-3, 1e3] E_P with either sign), with the first estimator that applies (quadrature for λ-only
models, else bridge sampling). The report states for every card whether the reading of
ln B (:func:`bayeslag.evidence.jeffreys_reading`) changes between priors.

The no-lag model
----------------
``nolag`` (any case) in the model list is the model λ = 0: its evidence is the likelihood at
λ = 0, exactly (no estimator needed).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jsonio import to_plain
from bayeslag.cards import DispersionCard, load
from bayeslag.likelihood import EventData
from bayeslag.physics import DEFAULT_COSMOLOGY, PLANCK_ENERGY_GEV, Cosmology
from bayeslag.priors import Prior, PriorConfig, load_priors, parse_lambda_prior
from bayeslag.sources import SourceCard

__all__ = [
    "METHODS",
    "NO_LAG",
    "Comparison",
    "ProgressCallback",
    "ProgressCounter",
    "common_lambda_prior",
    "compare_models",
    "full_json",
    "reading_changes",
    "result_json",
    "single_source_notes",
]

METHODS = ("quadrature", "bridge", "nested")
NO_LAG = "nolag"

#: ``on_progress(done, total, what)`` of the long functions (:func:`compare_models`,
#: :func:`bayeslag.validation.coverage_and_bias`, :func:`bayeslag.workflows.real.real_data`):
#: called once with ``done = 0`` when the work is planned (``what`` says what it is), then after
#: each finished unit with the count so far and what that unit was; ``done == total`` at the
#: last call. It only observes: the numbers computed are the same with and without it. An
#: exception it raises stops the work and propagates (a result folder being written is then
#: removed, as for any error: :func:`bayeslag._internal.outputs.output_folder`).
ProgressCallback = Callable[[int, int, str], None]


class ProgressCounter:
    """Counts the finished units of a planned computation for an ``on_progress`` callback.

    ``ProgressCounter(callback, total, what)`` calls ``callback(0, total, what)``; each call
    ``counter(what)`` then counts one finished unit. With ``callback=None`` it only counts.
    """

    def __init__(self, callback: ProgressCallback | None, total: int, what: str) -> None:
        if callback is not None and not callable(callback):
            raise ValueError(f"on_progress must be a callable (done, total, what) or None, "
                             f"got {callback!r}")
        self.callback, self.total, self.done = callback, int(total), 0
        if callback is not None:
            callback(0, self.total, what)

    def __call__(self, what: str) -> None:
        """One more unit is finished: ``what`` it was."""
        self.done += 1
        if self.callback is not None:
            self.callback(self.done, self.total, what)


def _is_nolag(name: str) -> bool:
    return str(name).strip().lower() in (NO_LAG, "no-lag", "none")


@dataclass
class Comparison:
    """Everything the comparison report (:func:`bayeslag.report.write_comparison_report`) shows.

    Attributes
    ----------
    reference : str
        The first model of the list; ln B are ``model`` vs ``reference``.
    models : list of str
    methods : list of str
    sources : list of str
    evidence : dict
        ``{(model, method): EvidenceResult}`` for the combined data set.
    per_source : dict
        ``{source: {model: EvidenceResult}}`` (quadrature; λ-only models; only with several
        sources).
    sensitivity : list of dict
        One row per (prior label, model): ``prior``, ``model``, ``method``, ``log_evidence``,
        ``log_evidence_error``, ``log_bayes_factor_vs_reference``, ``reading``.
    savage_dickey : dict
        ``{model: {"log_bayes_factor_nolag_vs_model", "quadrature_value", ...}}`` where it
        applies.
    posteriors : dict
        ``{model: (lam_nodes, density)}`` for the λ posterior plot (exact grid for λ-only
        models, else a histogram of the NUTS draws).
    config : dict
    """

    reference: str
    models: list[str]
    methods: list[str]
    sources: list[str]
    evidence: dict[tuple[str, str], Any]
    per_source: dict[str, dict[str, Any]] = field(default_factory=dict)
    sensitivity: list[dict[str, Any]] = field(default_factory=list)
    savage_dickey: dict[str, dict[str, Any]] = field(default_factory=dict)
    posteriors: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)

    def best_method(self, model: str) -> str:
        """The estimator used for the ln B matrix of one model.

        The first of quadrature, bridge, nested computed for the model (``exact`` for the no-lag
        model).
        """
        for m in ("exact", *METHODS):
            if (model, m) in self.evidence:
                return m
        raise KeyError(model)

    def log_z(self, model: str, method: str | None = None) -> tuple[float, float]:
        """Log evidence ln Z of one model and its error.

        Parameters
        ----------
        model : str
            Name of the model (a card, or the no-lag model).
        method : str, optional
            The estimator; default :meth:`best_method` of the model.

        Returns
        -------
        tuple of float
            (ln Z, its 1-σ error).
        """
        res = self.evidence[(model, method or self.best_method(model))]
        return float(res.log_evidence), float(res.log_evidence_error)

    def log_bayes_factor(self, a: str, b: str) -> tuple[float, float]:
        """The Bayes factor ln B_ab = ln Z_a − ln Z_b and its error.

        The errors of the two (independent) estimates are added in quadrature, each from its
        best estimator.
        """
        za, ea = self.log_z(a)
        zb, eb = self.log_z(b)
        return za - zb, math.hypot(ea, eb)


# ----------------------------------------------------------------------------------------------
# priors


def common_lambda_prior(cards: Sequence[DispersionCard], sources: Sequence[SourceCard],
                        cosmo: Cosmology = DEFAULT_COSMOLOGY) -> Prior:
    """One uniform λ prior for all cards: ± the largest default half-width of the cards."""
    from bayeslag.numpyro_models import default_lambda_prior

    widths = []
    for card in cards:
        try:
            widths.append(float(default_lambda_prior(card, sources, cosmo).params["high"]))
        except ValueError:  # κ_* = 0 for every source under this card
            continue
    if not widths:
        raise ValueError("κ_* = 0 for every source under every card: give a λ prior")
    w = max(widths)
    return Prior("uniform", {"low": -w, "high": w}, origin="compare default", key="lambda")


def _wider(prior: Prior, factor: float = 10.0) -> Prior | None:
    p = dict(prior.params)
    if prior.kind == "uniform":
        c, h = 0.5 * (p["low"] + p["high"]), 0.5 * (p["high"] - p["low"])
        return Prior("uniform", {"low": c - factor * h, "high": c + factor * h},
                     origin=f"{factor:g}x wider", key="lambda")
    if prior.kind == "normal":
        return Prior("normal", {"loc": p["loc"], "scale": factor * p["scale"]},
                     origin=f"{factor:g}x wider", key="lambda")
    if prior.kind == "loguniform_scale":
        lo, hi = p["Lambda_min_GeV"], p["Lambda_max_GeV"]
        return Prior("loguniform_scale", {"Lambda_min_GeV": lo / factor,
                                          "Lambda_max_GeV": hi * factor},
                     origin=f"{factor:g}x wider in Λ", key="lambda")
    return None


SCALE_PRIOR = Prior("loguniform_scale", {"Lambda_min_GeV": 1e-3 * PLANCK_ENERGY_GEV,
                                         "Lambda_max_GeV": 1e3 * PLANCK_ENERGY_GEV},
                    origin="Λ-based", key="lambda")


def _alternative_priors(prior: Prior) -> list[tuple[str, Prior]]:
    out = []
    wide = _wider(prior)
    if wide is not None:
        out.append((f"{wide.describe()} (10x wider)", wide))
    if prior.kind != "loguniform_scale":
        out.append((f"{SCALE_PRIOR.describe()} (log-uniform |Λ| in [1e-3, 1e3] E_P)",
                    SCALE_PRIOR))
    return out


# ----------------------------------------------------------------------------------------------
# the comparison


def _evidence(model: Any, data: Any, method: str, *, seed: int, posterior: Any,
              num_live: int) -> Any:
    from bayeslag.evidence import log_evidence

    kwargs: dict[str, Any] = {"rng_key": seed}
    if method == "bridge":
        kwargs["posterior"] = posterior
    if method == "nested":
        kwargs["num_live"] = num_live
    return log_evidence(model, data, method=method, **kwargs)


def _nolag_evidence(events: Sequence[EventData], sources: Sequence[SourceCard],
                    cosmo: Cosmology) -> Any:
    """Log evidence of λ = 0: Σ_S ln L_S(0), exactly.

    The card is irrelevant: κ_* multiplies 0.
    """
    from bayeslag.evidence import no_lag_log_evidence
    from bayeslag.numpyro_models import build_model

    model = build_model("JP", list(sources), PriorConfig(), cosmo=cosmo)
    return no_lag_log_evidence(model, model.data(list(events)))


def compare_models(events_sources: Sequence[tuple[EventData, SourceCard]],
                   models: Sequence[str | DispersionCard], *,
                   methods: Sequence[str] = METHODS, prior_file: str | Path | None = None,
                   lambda_prior: str | Prior | None = None,
                   alternative_priors: Sequence[tuple[str, Prior]] | None = None,
                   seed: int = 0, num_warmup: int = 1000, num_samples: int = 1000,
                   num_chains: int = 4, num_live: int = 500, per_source: bool = True,
                   progress: bool = False, cosmo: Cosmology = DEFAULT_COSMOLOGY,
                   intrinsic: str | None = None, likelihood: str = "auto",
                   on_progress: ProgressCallback | None = None) -> Comparison:
    """Evidences of several cards for one data set, with the estimators asked for.

    Parameters
    ----------
    events_sources : sequence of (EventData, SourceCard)
    models : card names/paths/cards; ``"nolag"`` for λ = 0. The first is the reference.
    methods : subset of ``("quadrature", "bridge", "nested")``. Quadrature needs a model with
        one (or two) free parameters; where it does not apply it is skipped with a note.
    prior_file, lambda_prior : as ``bayeslag fit``; default :func:`common_lambda_prior`.
    alternative_priors : (label, Prior) pairs for the sensitivity table (default: 10× wider
        and the Λ-based log-uniform prior).
    seed : int
        Seeds NUTS (bridge) and the nested sampler; the same seed gives the same numbers.
    num_warmup, num_samples, num_chains : NUTS settings for bridge sampling.
    num_live : live points of the nested sampler.
    per_source : bool
        Also ln Z per source by quadrature (λ-only models, several sources).
    intrinsic : {"none", "per-source", "hierarchical"}, optional
        Source-intrinsic lags in every card's model (overrides the prior file's mode); each
        card's τ_S posterior is recorded in ``config["intrinsic_tau"]``.
    likelihood : {"auto", "exact", "interpolated"}
        ``auto``: the μ interpolant of each source's likelihood wherever the card parameters
        are fixed (:func:`bayeslag.numpyro_models.prepared_data`), exact otherwise.
    progress : bool
        The NUTS progress bars (bridge sampling, models that are not λ-only).
    on_progress : callable (done, total, what), optional
        :data:`ProgressCallback`, called after each finished unit: the likelihood set-up of a
        prior, each card's NUTS run, each evidence estimate (per card and method, per source,
        per card under each alternative prior). It changes no number; an exception it raises
        propagates.
    """
    from bayeslag.evidence import jeffreys_reading, savage_dickey
    from bayeslag.inference import grid_posterior, sample
    from bayeslag.numpyro_models import build_model

    require_x64()
    methods = list(dict.fromkeys(methods))
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ValueError(f"--evidence: unknown method(s) {bad or methods}; choose from "
                         f"{', '.join(METHODS)}")
    names = [str(m.name if isinstance(m, DispersionCard) else m) for m in models]
    if len(names) < 2:
        raise ValueError("--models: give at least two models (the first is the reference)")
    if len(set(n.lower() for n in names)) != len(names):
        raise ValueError(f"--models: a model is listed twice: {names}")
    cards = {n: (None if _is_nolag(n) else load(m)) for n, m in zip(names, models, strict=True)}
    events = [d for d, _ in events_sources]
    sources = [s for _, s in events_sources]
    base = load_priors(prior_file) if prior_file else PriorConfig()
    if lambda_prior is not None:
        base = base.with_lambda(lambda_prior if isinstance(lambda_prior, Prior)
                                else parse_lambda_prior(lambda_prior))
    real_cards = [c for c in cards.values() if c is not None]
    orders = {c.order for c in real_cards}
    lam_prior = base.lam if base.lam is not None else common_lambda_prior(real_cards, sources,
                                                                          cosmo)
    if len(orders) > 1 and lam_prior.kind != "loguniform_scale":
        raise ValueError(f"--models: cards of different orders {sorted(orders)} share no λ "
                         "prior; use --lambda-prior loguniform-scale:LAMBDA_MIN_GEV:"
                         "LAMBDA_MAX_GEV (a prior on Λ)")
    priors = base.with_lambda(lam_prior).with_intrinsic(intrinsic)
    config = {"intrinsic": priors.intrinsic.mode, "likelihood": likelihood, "models": names,
              "methods": methods, "sources": [s.name for s in sources],
              "lambda_prior": lam_prior.to_dict(), "priors": priors.to_dict(),
              "prior_file": None if prior_file is None else str(prior_file), "seed": seed,
              "num_warmup": num_warmup, "num_samples": num_samples, "num_chains": num_chains,
              "num_live": num_live, "H0": cosmo.H0, "Om0": cosmo.Om0}
    result = Comparison(reference=names[0], models=names, methods=methods,
                        sources=[s.name for s in sources], evidence={}, config=config)
    notes: list[str] = []
    timings: dict[str, float] = {}
    # the plan (models only: cheap, no likelihood evaluated), so that the units are counted
    main_models = _build_models(cards, sources, priors, cosmo)
    source_models = {src.name: {name: build_model(card, [src], priors, cosmo=cosmo)
                                for name, card in cards.items() if card is not None}
                     for src in sources} if per_source and len(sources) > 1 else {}
    def sensitivity_priors() -> list[tuple[str, Any]]:
        out = list(alternative_priors) if alternative_priors is not None else \
            _alternative_priors(lam_prior)
        if len(orders) > 1:
            out = [(label, p) for label, p in out if p.kind == "loguniform_scale"]
        return out

    try:  # for the count only: an invalid alternative is raised in its place, after the
        num_alts = len(sensitivity_priors())  # configured prior's own errors
    except ValueError:
        num_alts = 0
    total = 1  # the likelihood set-up
    for name, card in cards.items():
        if card is None:
            total += 1
            continue
        model = main_models[name]
        total += int("bridge" in methods or not model.is_lambda_only)  # NUTS
        total += sum(1 for m in methods if m != "quadrature" or _quadrature_applies(model))
    num_nolag = sum(1 for c in cards.values() if c is None)
    for row in source_models.values():
        total += num_nolag + sum(1 for m in row.values() if _quadrature_applies(m))
    # per alternative prior: set-up, then quadrature or NUTS + bridge per card (the sites, and
    # so the method, do not depend on the λ prior; its models are built when it comes, so that
    # an error in the configured prior is found first)
    total += num_alts * (1 + sum(1 if _quadrature_applies(m) else 2
                                 for m in main_models.values()))
    tick = ProgressCounter(on_progress, total, f"{len(names)} models, {', '.join(methods)}")
    built = _prepared_models(main_models, events, likelihood)
    tick("likelihood set-up")
    for name, card in cards.items():
        if card is None:
            result.evidence[(name, "exact")] = _nolag_evidence(events, sources, cosmo)
            tick(f"{name}: ln Z (exact)")
            continue
        model, data = built[name]
        posterior = None
        if "bridge" in methods or not model.is_lambda_only:
            t0 = time.perf_counter()
            posterior = sample(model, data, rng_key=seed, num_warmup=num_warmup,
                               num_samples=num_samples, num_chains=num_chains,
                               progress=progress, pointwise="source",
                               target_accept_prob=_target_accept(model))
            timings[f"{name}/nuts"] = time.perf_counter() - t0
            tick(f"{name}: NUTS")
            if model.has_intrinsic:
                taus = {}
                for src in model.source_names:
                    draws = np.asarray(posterior.posterior[f"tau.{src}"]).ravel()
                    taus[src] = {"tau_mean": float(np.mean(draws)),
                                 "tau_ci95": [float(q) for q in
                                              np.quantile(draws, [0.025, 0.975])]}
                result.config.setdefault("intrinsic_tau", {})[name] = taus
        for method in methods:
            if method == "quadrature" and not _quadrature_applies(model):
                notes.append(f"{name}: quadrature skipped ({_num_free(model)} free parameters)")
                continue
            t0 = time.perf_counter()
            result.evidence[(name, method)] = _evidence(model, data, method, seed=seed,
                                                        posterior=posterior, num_live=num_live)
            timings[f"{name}/{method}"] = time.perf_counter() - t0
            tick(f"{name}: ln Z ({method})")
        if model.is_lambda_only:
            grid = grid_posterior(model, data)
            dens = np.gradient(np.cumsum(grid.weight), grid.lam)
            result.posteriors[name] = (grid.lam, dens)
            if lam_prior.kind != "loguniform_scale":
                # each estimate in its own try: a KDE that cannot be made (too few distinct
                # draws, say) does not take the exact quadrature estimate with it
                row = {}
                if posterior is not None:  # the cheap cross-check: a KDE of the draws
                    try:
                        kde = savage_dickey(model, data, posterior, method="kde")
                    except ValueError as exc:
                        notes.append(f"{name}: Savage–Dickey by KDE not applicable ({exc})")
                    else:
                        row["log_bayes_factor_nolag_vs_model_kde"] = kde.log_bayes_factor
                        row["error_kde"] = kde.error
                try:
                    exact = savage_dickey(model, data, method="quadrature")
                except ValueError as exc:
                    notes.append(f"{name}: Savage–Dickey by quadrature not applicable ({exc})")
                else:
                    row["log_bayes_factor_nolag_vs_model_quadrature"] = exact.log_bayes_factor
                    row["log_posterior_density_at_0"] = exact.details[
                        "log_posterior_density_at_0"]
                    row["log_prior_density_at_0"] = exact.details["log_prior_density_at_0"]
                if row:
                    result.savage_dickey[name] = row
        elif posterior is not None and "lam" in posterior.posterior:
            draws = np.asarray(posterior.posterior["lam"]).ravel()
            hist, edges = np.histogram(draws, bins=60, density=True)
            result.posteriors[name] = (0.5 * (edges[1:] + edges[:-1]), hist)
    # ln Z per source (quadrature, λ-only models)
    if source_models:
        for ev, src in events_sources:
            row = {}
            for name, card in cards.items():
                if card is None:
                    row[name] = _nolag_evidence([ev], [src], cosmo)
                    tick(f"{src.name}: ln Z of {name} (exact)")
                    continue
                model = source_models[src.name][name]
                if not _quadrature_applies(model):
                    continue
                row[name] = _evidence(model, model.data([ev]), "quadrature", seed=seed,
                                      posterior=None, num_live=num_live)
                tick(f"{src.name}: ln Z of {name} (quadrature)")
            result.per_source[src.name] = row
    # prior sensitivity
    rows = []
    alts = sensitivity_priors()
    for k, (label, prior) in enumerate([(f"{lam_prior.describe()} (configured)", lam_prior),
                                        *alts]):
        zs = {}
        alt_built = None
        if prior is not lam_prior:
            alt_built = _prepared_models(
                _build_models(cards, sources, priors.with_lambda(prior), cosmo), events,
                likelihood)
            tick(f"prior {k}/{len(alts)}: likelihood set-up")
        for name, card in cards.items():
            if card is None:
                zs[name] = ("exact", result.evidence[(name, "exact")])
                continue
            if prior is lam_prior:
                method = result.best_method(name)
                zs[name] = (method, result.evidence[(name, method)])
                continue
            model, data = alt_built[name]
            if _quadrature_applies(model):
                method, posterior = "quadrature", None
            else:
                method = "bridge"
                posterior = sample(model, data, rng_key=seed, num_warmup=num_warmup,
                                   num_samples=num_samples, num_chains=num_chains,
                                   progress=progress, pointwise="source",
                                   target_accept_prob=_target_accept(model))
                tick(f"prior {k}/{len(alts)}: NUTS of {name}")
            zs[name] = (method, _evidence(model, data, method, seed=seed, posterior=posterior,
                                          num_live=num_live))
            tick(f"prior {k}/{len(alts)}: ln Z of {name} ({method})")
        ref_z = zs[names[0]][1]
        for name in names:
            method, z = zs[name]
            lnb = float(z.log_evidence) - float(ref_z.log_evidence)
            err = math.hypot(float(z.log_evidence_error), float(ref_z.log_evidence_error))
            rows.append({"prior": label, "model": name, "method": method,
                         "log_evidence": float(z.log_evidence),
                         "log_evidence_error": float(z.log_evidence_error),
                         "log_bayes_factor_vs_reference": lnb,
                         "log_bayes_factor_error": err,
                         "reading": jeffreys_reading(-lnb, (names[0], name))
                         if name != names[0] else ""})
    result.sensitivity = rows
    notes.extend(single_source_notes(names, cards, sources, lam_prior, cosmo))
    result.config["notes"] = notes
    result.config["timings_s"] = {k: round(v, 4) for k, v in timings.items()}
    return result


def _build_models(cards: Mapping[str, Any], sources: Any, priors: Any,
                  cosmo: Any) -> dict[str, Any]:
    """Every card's NumPyro model (no likelihood is evaluated: cheap)."""
    from bayeslag.numpyro_models import build_model

    return {name: build_model(card, sources, priors, cosmo=cosmo)
            for name, card in cards.items() if card is not None}


def _prepared_models(models: Mapping[str, Any], events: Any,
                     likelihood: str) -> dict[str, tuple[Any, Any]]:
    """Every card's model (:func:`_build_models`) with its data, μ interpolants shared.

    Each source's μ interpolant is built once: one interpolant per source serves all the cards
    (:func:`bayeslag.numpyro_models.prepared_data_many`; see compare_models).
    """
    from bayeslag.numpyro_models import prepared_data_many

    prepared = prepared_data_many(list(models.values()),
                                  [m.data(events) for m in models.values()], likelihood)
    return {name: (model, data) for (name, model), (data, _) in
            zip(models.items(), prepared, strict=True)}


def _target_accept(model: Any) -> float | None:
    """0.95 for the hierarchical intrinsic-lag model (README "Intrinsic lags"), else default."""
    return 0.95 if model.intrinsic.mode == "hierarchical" else None


def single_source_notes(names: Sequence[str], cards: Mapping[str, DispersionCard | None],
                        sources: Sequence[SourceCard], prior: Prior,
                        cosmo: Cosmology = DEFAULT_COSMOLOGY) -> list[str]:
    """What a Bayes factor between cards on one source can and cannot say.

    With one source the likelihood depends on λ only through μ = λ κ_*(z): under one λ prior
    wide enough to hold the likelihood, Z_card ≈ (1 / |κ_card|) ∫ L(μ) dμ × the prior density,
    so ln B(card vs reference) → ln(|κ_ref| / |κ_card|) whatever the data. Returns one note
    with these values (empty for several sources, or a prior that is not a λ density).
    """
    from bayeslag.physics import kappa_star

    if len(sources) != 1 or prior.kind not in ("uniform", "normal"):
        return []
    z = float(sources[0].redshift)
    real = [n for n in names if cards.get(n) is not None]  # "nolag" has no κ
    if len(real) < 2:
        return []
    kap = {n: abs(float(kappa_star(z, cards[n], None, cosmo))) for n in real}
    ref = real[0]
    if any(k == 0.0 for k in kap.values()):
        return []
    parts = ", ".join(f"{n} {math.log(kap[ref] / kap[n]):+.3f}" for n in real[1:])
    return [f"one source (z = {z:g}): the cards differ only through κ_*(z), so under one wide "
            f"λ prior ln B(card vs {ref}) tends to ln(|κ_{ref}|/|κ_card|) whatever the data "
            f"({parts}), as far as the likelihood falls to zero inside the prior; a Bayes "
            "factor from one source measures how the prior maps onto μ = λκ, not which card "
            "the data favour; compare cards on sources at several redshifts"]


def _num_free(model: Any) -> int:
    sites = [s for s in model.sites if not getattr(s, "fixed", False)]
    return len(sites)


def _quadrature_applies(model: Any) -> bool:
    """Quadrature for models with one or two scalar sampled parameters (bayeslag.evidence)."""
    return len(model.sites) <= 2 and all(s.size is None for s in model.sites)


def _as_dict(obj: Any) -> dict[str, Any]:
    if isinstance(obj, Mapping):
        return {k: to_plain(v) for k, v in obj.items()}
    if hasattr(obj, "__dataclass_fields__"):
        return {k: to_plain(getattr(obj, k)) for k in obj.__dataclass_fields__}
    return {"value": to_plain(obj)}


# ----------------------------------------------------------------------------------------------
# outputs


def result_json(result: Comparison) -> dict[str, Any]:
    """The object ``bayeslag compare --json`` prints.

    ``{"reference", "results": [{"model", "method", "log_evidence", "log_evidence_error",
    "log_bayes_factor_vs_reference"}, ...]}`` (ln B of each estimate against the reference
    card's estimate by the same method, or by its best method where the reference lacks that
    method; the no-lag model has method ``exact``).
    """
    ref = result.reference
    rows = []
    for name in result.models:
        for method in ("exact", *result.methods):
            res = result.evidence.get((name, method))
            if res is None:
                continue
            ref_res = result.evidence.get((ref, method)) or \
                result.evidence[(ref, result.best_method(ref))]
            rows.append({"model": name, "method": method,
                         "log_evidence": float(res.log_evidence),
                         "log_evidence_error": float(res.log_evidence_error),
                         "log_bayes_factor_vs_reference":
                             float(res.log_evidence) - float(ref_res.log_evidence)})
    out: dict[str, Any] = {"reference": ref, "results": rows}
    notes = [n for n in result.config.get("notes", []) if n.startswith("one source")]
    if notes:
        out["notes"] = notes
    return out


def full_json(result: Comparison) -> dict[str, Any]:
    """Everything the comparison report shows, as one JSON object.

    :func:`result_json`, the ln B matrix, the readings, ln B per source, the prior sensitivity,
    Savage–Dickey, details and config.
    """
    from bayeslag.evidence import equivalent_significance, jeffreys_reading

    out = result_json(result)
    matrix = {}
    for a in result.models:
        matrix[a] = {}
        for b in result.models:
            lnb, err = result.log_bayes_factor(a, b)
            matrix[a][b] = {"log_bayes_factor": lnb, "error": err}
    readings = []
    for name in result.models[1:]:
        lnb, err = result.log_bayes_factor(result.reference, name)
        sig = equivalent_significance(lnb)
        readings.append({"favoured_vs": name, "log_bayes_factor_reference_vs_model": lnb,
                         "error": err,
                         "reading": jeffreys_reading(lnb, (result.reference, name)),
                         "equivalent_significance_sigma": sig["sigma"],
                         "significance_convention": sig["convention"]})
    out.update({
        "matrix_methods": {m: result.best_method(m) for m in result.models},
        "log_bayes_factor_matrix": matrix, "readings": readings,
        "per_source": {s: {m: {"log_evidence": float(r.log_evidence),
                               "log_evidence_error": float(r.log_evidence_error),
                               "method": r.method} for m, r in row.items()}
                       for s, row in result.per_source.items()},
        "prior_sensitivity": result.sensitivity,
        "conclusion_changes_with_prior": reading_changes(result),
        "savage_dickey": result.savage_dickey,
        "details": {f"{m}/{meth}": _as_dict(getattr(r, "details", {}))
                    for (m, meth), r in result.evidence.items()},
        "config": result.config,
    })
    return out


def reading_changes(result: Comparison) -> dict[str, bool]:
    """Per model, whether the Jeffreys reading of ln B vs the reference changes between priors.

    The reading's words (band and favoured card), not its text: the text carries |ln B|, which
    differs between priors even where the reading does not.
    """
    by_model: dict[str, set[str]] = {}
    for row in result.sensitivity:
        if row["model"] == result.reference:
            continue
        words = row["reading"].split(" (|ln B|")[0]
        by_model.setdefault(row["model"], set()).add(words)
    return {m: len(r) > 1 for m, r in by_model.items()}
