"""The ``bayeslag fit`` workflow: NUTS posterior of one card, written to one result folder.

:func:`run_fit` builds the NumPyro model of a card and its sources (:mod:`bayeslag.numpyro_models`),
samples it (:func:`bayeslag.inference.sample`), and writes ``posterior.nc``, ``summary.json``,
``provenance.json`` and the dashboard (:func:`bayeslag.report.write_dashboard`).

``posterior.nc`` holds the ArviZ-native DataTree of the run
(:func:`bayeslag.inference.datatree.arviz_datatree`: identifier names, one event dimension per
source, ``units`` on every variable, ``prior`` and ``log_prior`` groups), which ``az.summary``,
``az.loo`` and the arviz-plots functions read as they are; the dashboard draws the same tree.
``summary.json`` keys its parameters by the model's site names (those of the prior files),
which each variable of ``posterior.nc`` keeps in its ``site`` attribute.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bayeslag._internal.config import require_x64
from bayeslag._internal.jsonio import provenance, write_json, write_provenance
from bayeslag._internal.outputs import output_folder
from bayeslag.cards import DispersionCard, load
from bayeslag.inference import sample, summarize, write_posterior
from bayeslag.inference.datatree import PRIOR_DRAWS, arviz_datatree
from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import build_model
from bayeslag.physics import DEFAULT_COSMOLOGY, Cosmology, check_kappa
from bayeslag.priors import Prior, PriorConfig, PriorError, load_priors, parse_lambda_prior
from bayeslag.report.dashboard import write_dashboard
from bayeslag.sources import SourceCard
from bayeslag.sources.pulsar import no_first_order_note, no_first_order_pulsars

__all__ = ["cards_fingerprint", "data_fingerprint", "intrinsic_summary", "merge_priors",
           "prepare_data", "run_fit"]

#: NUTS target acceptance of the hierarchical intrinsic-lag model when none is given: its
#: posterior narrows towards small population scales (measured on the four boosted sources:
#: 2 divergences in 4 × 1000 draws at 0.9, README "Intrinsic lags")
HIERARCHICAL_TARGET_ACCEPT = 0.95


def prepare_data(lag_model: Any, data: Any, likelihood: str = "auto") -> tuple[Any, Any]:
    """The model's data with the μ interpolant where ``likelihood`` asks for it.

    Same as :func:`bayeslag.numpyro_models.prepared_data` (``auto``: the interpolant of
    L_S(μ) wherever the card parameters are fixed, λ-only and intrinsic-lag models alike).

    Returns
    -------
    data, info
        The data to sample and the per-source interpolant info (None when exact).
    """
    from bayeslag.numpyro_models import prepared_data

    return prepared_data(lag_model, data, likelihood)


def intrinsic_summary(lag_model: Any, tree: Any, interp_info: Any = None) -> dict[str, Any]:
    """The summary's ``intrinsic`` entry: the mode and, per source, τ_S's mean and 95 % interval.

    ``tau_mean`` and ``tau_ci95`` [s TeV^-I, source frame] are from the posterior draws of
    ``tau.SOURCE`` (2.5 and 97.5 % quantiles); the class (hierarchical) and the μ
    interpolant's accuracy are recorded when they apply.
    """
    import numpy as np

    out: dict[str, Any] = {"mode": lag_model.intrinsic.mode}
    if lag_model.has_intrinsic:
        out["parameterisation"] = "aligned" if lag_model.aligned else "non-centred"
        out["formula"] = "dt_int(E) = (1+z) tau ((E(1+z))^I - (E_ref(1+z))^I)"
        out["unit"] = f"s/TeV^{lag_model.order} (source frame)"
        post = tree["posterior"]
        sources = {}
        for i, name in enumerate(lag_model.source_names):
            draws = np.asarray(post[f"tau.{name}"].values).reshape(-1)
            entry: dict[str, Any] = {
                "tau_mean": float(np.mean(draws)),
                "tau_ci95": [float(q) for q in np.quantile(draws, [0.025, 0.975])]}
            if lag_model.source_classes:
                entry["class"] = lag_model.source_classes[i]
            sources[name] = entry
        out["sources"] = sources
        if lag_model.intrinsic.mode == "hierarchical":
            pop = {}
            for cls in dict.fromkeys(lag_model.source_classes):
                pop[cls] = {}
                for key in ("mean", "scale"):
                    draws = np.asarray(post[f"tau_{key}.{cls}"].values).reshape(-1)
                    pop[cls][key] = {"mean": float(np.mean(draws)),
                                     "ci95": [float(q) for q in
                                              np.quantile(draws, [0.025, 0.975])]}
            out["population"] = pop
    if interp_info is not None:
        out["likelihood"] = "interpolated"
        out["interpolant"] = {name: info for name, info in
                              zip(lag_model.source_names, interp_info, strict=True)
                              if info is not None}
    return out


def cards_fingerprint(card: DispersionCard | None, sources: Sequence[SourceCard]) -> str:
    """A short hash of the cards' contents (an edited card file makes another run)."""
    import hashlib

    text = repr(card) + "".join(repr(s) for s in sources)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def data_fingerprint(events_sources: Sequence[tuple[EventData, SourceCard]]) -> list[str]:
    """A short hash per data set (card name, times, energies, mask): tells data sets apart."""
    import hashlib

    import numpy as np

    out = []
    for data, card in events_sources:
        h = hashlib.sha256(card.name.encode())
        for arr in (data.time, data.energy, data.mask):
            h.update(np.ascontiguousarray(np.asarray(arr)).tobytes())
        out.append(h.hexdigest()[:16])
    return out


def merge_priors(priors: PriorConfig, params: Mapping[str, float] | None) -> PriorConfig:
    """Card parameter values from ``--param`` become fixed priors (conflicts are errors)."""
    if not params:
        return priors
    merged = dict(priors.parameters)
    for name, value in params.items():
        if name in merged and not merged[name].is_fixed:
            raise PriorError("--param", name, f"parameter '{name}' has a prior "
                             f"({merged[name].describe()}) in {priors.path or 'the priors'}; "
                             "give either a prior or a fixed value")
        merged[name] = Prior("fixed", {"value": float(value)}, origin="--param", key=name)
    from dataclasses import replace

    return replace(priors, parameters=merged)


def _mark_no_first_order(summary: dict[str, Any], card: DispersionCard,
                         sources: Sequence[SourceCard],
                         params: Mapping[str, float] | None) -> None:
    """Pulsars at which the card has k₁ = 0 give no Λ limit (as in ``bayeslag limits``).

    Only for a card whose parameters are all fixed (k₁ is then a number); the λ posterior is
    kept, the Λ limits of a fit whose sources all have k₁ = 0 become None with the note, and
    ``no_first_order_constraint`` lists those sources.
    """
    if any(name not in (params or {}) for name in card.parameters):
        return
    blind = no_first_order_pulsars(card, sources, dict(params or {}) or None)
    if not blind or summary.get("lambda_mean") is None:
        return
    summary["no_first_order_constraint"] = list(blind)
    summary.setdefault("lambda_notes", []).append(no_first_order_note(
        card.name, blind, len(sources), summary.get("Lambda_limit_subluminal_GeV"),
        summary.get("Lambda_limit_superluminal_GeV")))
    if len(blind) == len(sources):
        for key in ("Lambda_limit_subluminal_GeV", "Lambda_limit_superluminal_GeV",
                    "Lambda_limit_subluminal_EP", "Lambda_limit_superluminal_EP"):
            summary[key] = None


def run_fit(events_sources: Sequence[tuple[EventData, SourceCard]],
            model: DispersionCard | str | Path, *, prior_file: str | Path | None = None,
            lambda_prior: str | None = None, out_dir: str | Path, num_warmup: int = 1000,
            num_samples: int = 1000, num_chains: int = 4, seed: int = 0,
            accept_failed_diagnostics: bool = False, progress: bool = True,
            params: Mapping[str, float] | None = None,
            cosmo: Cosmology = DEFAULT_COSMOLOGY, chain_method: str | None = None,
            pointwise: str = "auto", dashboard: bool = True,
            command: Sequence[str] | None = None, overwrite: bool = False,
            scan_notes: Sequence[str] = (), intrinsic: str | None = None,
            likelihood: str = "auto", target_accept_prob: float | None = None,
            prior_draws: int | None = PRIOR_DRAWS) -> dict[str, Any]:
    """Fit one card to one or several sources with NUTS and write the results.

    Writes into ``out_dir``: ``posterior.nc`` (the ArviZ-native DataTree of :func:`sample`'s
    draws, :func:`~bayeslag.inference.datatree.arviz_datatree`),
    ``summary.json`` (:func:`summarize`: at least ``model``, ``sources``, ``lambda_mean``,
    ``lambda_ci68``, ``lambda_ci95``, ``lambda_upper95_subluminal``,
    ``lambda_lower95_superluminal``, ``Lambda_limit_subluminal_GeV``,
    ``Lambda_limit_superluminal_GeV``, ``r_hat``, ``ess_bulk``, ``ess_tail``, ``divergences``,
    ``diagnostics_ok``), ``provenance.json`` and the dashboard (``dashboard.html`` and PNGs),
    each atomically.

    Parameters
    ----------
    events_sources : sequence of (EventData, SourceCard)
    model : dispersion card, name or path
    prior_file : path of a prior TOML file (:mod:`bayeslag.priors`), optional
    lambda_prior : λ prior spec (``uniform:LOW:HIGH``, ``normal:MU:SIGMA``,
        ``loguniform-scale:LAMBDA_MIN_GEV:LAMBDA_MAX_GEV``); overrides the file's
    out_dir : output folder
    num_warmup, num_samples, num_chains, seed : sampler settings
    accept_failed_diagnostics : bool
        Recorded in the summary (the CLI then exits 0 although the diagnostics failed).
    progress : bool
        Progress bar on stderr.
    params : card parameter values held fixed (``--param NAME=VALUE``)
    overwrite : bool
        Replace ``out_dir`` when it holds another run's results (as a whole, once this run is
        complete); without it such a folder is refused before sampling starts. A rerun of the
        same configuration on the same data replaces its own results.
    scan_notes : sequence of str
        WARNING notes of the profile scan made before sampling
        (:func:`bayeslag.frequentist.scan_warnings`); recorded as the summary's
        ``profile_warnings`` when there are any (the key is absent otherwise).
    intrinsic : {"none", "per-source", "hierarchical"}, optional
        Source-intrinsic lags (overrides the prior file's ``[intrinsic] mode``).
    likelihood : {"auto", "exact", "interpolated"}
        The μ interpolant or the exact likelihood (:func:`prepare_data`).
    target_accept_prob : float, optional
        NUTS target acceptance (default: the sampler's; :data:`HIERARCHICAL_TARGET_ACCEPT`
        for the hierarchical model).
    prior_draws : int or None
        Draws of the ``prior`` group of ``posterior.nc`` (key: stream 1 of ``seed``); None:
        no prior group (and no prior–posterior plot).

    Returns
    -------
    dict
        The summary.
    """
    require_x64()
    card = load(model)
    priors = load_priors(prior_file) if prior_file else PriorConfig()
    priors = priors.with_lambda(parse_lambda_prior(lambda_prior) if lambda_prior else None)
    priors = merge_priors(priors, params).with_intrinsic(intrinsic)
    sources = [s for _, s in events_sources]
    if all(name in (params or {}) for name in card.parameters):
        # κ_* is fixed: a card that predicts no lag at a source cannot constrain λ there
        for src in sources:
            check_kappa(card, src.redshift, dict(params or {}) or None, cosmo, nonzero=True,
                        source=src.name)
    lag_model = build_model(card, sources, priors, cosmo=cosmo)
    data = lag_model.data([d for d, _ in events_sources])
    if target_accept_prob is None and lag_model.intrinsic.mode == "hierarchical":
        target_accept_prob = HIERARCHICAL_TARGET_ACCEPT
    config = {"model": card.name, "sources": [s.name for s in sources],
              "prior_file": None if prior_file is None else str(prior_file),
              "lambda_prior": lambda_prior, "params": dict(params or {}),
              "num_warmup": num_warmup, "num_samples": num_samples, "num_chains": num_chains,
              "seed": seed, "H0": cosmo.H0, "Om0": cosmo.Om0, "chain_method": chain_method,
              "pointwise": pointwise, "priors": lag_model.priors.to_dict(),
              "accept_failed_diagnostics": accept_failed_diagnostics,
              "intrinsic": lag_model.intrinsic.mode, "likelihood": likelihood,
              "target_accept_prob": target_accept_prob}
    record = provenance(list(command) if command is not None else None, config)
    # what makes the results: a rerun of it (even with another --accept-failed-diagnostics,
    # which changes only the exit status) replaces its own folder; anything else is another run
    claim = {**{k: v for k, v in config.items() if k != "accept_failed_diagnostics"},
             "data": data_fingerprint(events_sources), "dashboard": dashboard,
             "cards": cards_fingerprint(card, sources)}
    with output_folder(out_dir, kind="fit", config=claim, overwrite=overwrite) as out:
        data, interp_info = prepare_data(lag_model, data, likelihood)
        tree = sample(lag_model, data, rng_key=seed, num_warmup=num_warmup,
                      num_samples=num_samples, num_chains=num_chains,
                      chain_method=chain_method, progress=progress, pointwise=pointwise,
                      target_accept_prob=target_accept_prob, attrs={"provenance": record})
        extra: dict[str, Any] = {"seed": seed,
                                 "accepted_failed_diagnostics": bool(accept_failed_diagnostics),
                                 "posterior_file": "posterior.nc"}
        if scan_notes:
            extra["profile_warnings"] = list(scan_notes)
        summary = summarize(tree, extra=extra)
        _mark_no_first_order(summary, card, sources, params)
        summary["intrinsic"] = intrinsic_summary(lag_model, tree, interp_info)
        native = arviz_datatree(tree, lag_model, data, rng_key=seed,
                                num_prior_draws=prior_draws)
        write_posterior(native, out / "posterior.nc")
        write_provenance(out / "provenance.json", record=record)
        if dashboard:
            files = write_dashboard(native, summary, out)
            summary["dashboard"] = {k: Path(v).name for k, v in files.items()}
        write_json(out / "summary.json", summary)
    return summary
