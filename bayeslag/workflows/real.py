"""The real-data analyses of the README (``bayeslag real``): three sources, six cards.

For each real photon list this workflow

1. builds the source card from the data (:func:`bayeslag.building.build_source`: selection,
   template from a low-energy band, spectrum fit, background from OFF data) and writes it with
   the selected fit-band events (``card.toml``, ``events.csv``); for the H.E.S.S. DL3 runs one
   card and IRF data set per run (:func:`bayeslag.irf.irf_sources_per_run`: each run's own
   exposure-corrected template, effective area along the zenith angle, energy dispersion);
2. computes the frequentist λ_min and 95 % limits of every card
   (:func:`bayeslag.frequentist.lag_limits`; for DL3 data the IRF likelihood) with the profile
   warnings, and writes each profile;
3. computes the exact one-dimensional posterior of λ of every card on a grid
   (:func:`bayeslag.inference.grid_posterior_function`) under one λ prior common to the cards,
   its quantiles and Λ limits, ln Z and ln B against the reference card, with the part of
   ln B that a single source cannot inform, ln(|κ_ref| / |κ_card|), beside it;
4. draws the light curve with its template and the λ posteriors.

``combined`` repeats 2–3 for the three sources together (z = 0.116, 0.903, 4.35), and
``selection`` measures how the GRB 090510 limit depends on the selection (time window,
template band, template method, energy range, ON region). Every folder gets
``provenance.json`` (command, configuration, revision, versions).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import re
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.jsonio import atomic_write_text, provenance, write_json
from bayeslag._internal.outputs import output_folder
from bayeslag.building import BuildConfig, build_source, build_template, write_build
from bayeslag.building.selection import read_source_events
from bayeslag.cards import PAPER_MODELS, load
from bayeslag.compare import (
    ProgressCallback,
    ProgressCounter,
    common_lambda_prior,
    single_source_notes,
)
from bayeslag.events import Selection
from bayeslag.frequentist import lag_limits, lambda_neg2_log_likelihood
from bayeslag.inference import grid_posterior_values
from bayeslag.likelihood import event_data
from bayeslag.numpyro_models.fields import default_lambda_prior
from bayeslag.physics import DEFAULT_COSMOLOGY, PLANCK_ENERGY_GEV, Cosmology, scale_from_lambda
from bayeslag.priors import Prior
from bayeslag.report.folders import write_folder_report
from bayeslag.sources import load_file

__all__ = [
    "GRB080916C",
    "GRB090510",
    "HESS_PKS2155",
    "PARTS",
    "DL3Analysis",
    "LATAnalysis",
    "real_data",
    "selection_variants",
]

#: The parts of the workflow, in the order they run.
PARTS = ("grb090510-lat", "grb080916c-lat", "hess-dr1-pks2155", "combined", "selection")
#: The result folder of each part (inside the output folder).
FOLDERS = {"grb090510-lat": "grb090510-lat", "grb080916c-lat": "grb080916c-lat",
           "hess-dr1-pks2155": "hess-dr1-pks2155", "combined": "combined",
           "selection": "grb090510-selection"}
#: Card the others are compared with (ln B = ln Z_card − ln Z_ref).
REFERENCE_MODEL = "JP"
_GRID = {"sinh": 321, "near": 201}  # posterior scan: wide sinh grid + uniform near the minimum


@dataclass(frozen=True)
class LATAnalysis:
    """A Fermi-LAT photon list and how its card is built (all energies TeV, times s).

    ``reference`` is the GBM trigger in MET; the window and bands are relative to it.
    """

    key: str
    name: str
    title: str
    file: str
    redshift: float
    ra: float
    dec: float
    reference: float
    t_window: tuple[float, float]
    template_band: tuple[float, float]
    fit_band: tuple[float, float]
    template: str = "kde"
    template_options: Mapping[str, Any] = field(default_factory=dict)
    psf_k: float | None = 1.6
    on_radius: float | None = None
    background: str = "annulus"
    spectrum: str = "power_law"


@dataclass(frozen=True)
class DL3Analysis:
    """H.E.S.S. DL3 runs analysed run by run with the instrument response."""

    key: str
    name: str
    title: str
    folder: str
    redshift: float
    ra: float
    dec: float
    on_radius: float
    template_band: tuple[float, float]
    fit_band: tuple[float, float]
    template: str = "kde"
    template_options: Mapping[str, Any] = field(default_factory=dict)
    segment_s: float = 60.0


#: GRB 090510: the paper's burst. Template from the 100 MeV – 1 GeV photons (the standard
#: low-energy band of the LAT analyses), lag fit above 1 GeV, the window of the paper's card.
GRB090510 = LATAnalysis(
    key="grb090510-lat", name="grb090510_lat_data",
    title="GRB 090510, Fermi-LAT photons (card from the data)",
    file="fermi-lat-grbs/GRB090510_LAT_photons.csv", redshift=0.903, ra=333.553,
    dec=-26.5975, reference=263607781.971, t_window=(0.5, 1.45),
    template_band=(1e-4, 1e-3), fit_band=(1e-3, 0.05), template="kde")
#: GRB 080916C: the first 100 s after the trigger.
GRB080916C = LATAnalysis(
    key="grb080916c-lat", name="grb080916c_lat_data",
    title="GRB 080916C, Fermi-LAT photons (card from the data)",
    file="fermi-lat-grbs/GRB080916C_LAT_photons.csv", redshift=4.35, ra=119.847,
    dec=-56.638, reference=243216766.614, t_window=(0.0, 100.0),
    template_band=(1e-4, 1e-3), fit_band=(1e-3, 0.1), template="kde")
#: PKS 2155-304, the 15 DR1 runs of 2006-07-29/30: 0.11° ON region; per run, the template
#: band 0.3–0.8 TeV and the fit band 0.8–10 TeV, each starting at the run's safe threshold
#: (LO_THRES of its effective area) where that is higher; smoothed Bayesian-blocks templates.
HESS_PKS2155 = DL3Analysis(
    key="hess-dr1-pks2155", name="pks2155_dr1",
    title="PKS 2155-304, H.E.S.S. DL3 DR1 runs 33787-33801 (cards from the data)",
    folder="hess-dl3-dr1-pks2155/data", redshift=0.116, ra=329.71666666667,
    dec=-30.225555555556, on_radius=0.11, template_band=(0.3, 0.8), fit_band=(0.8, 10.0),
    template="blocks")


# ----------------------------------------------------------------------------------------------
# building


def _lat_config(a: LATAnalysis) -> BuildConfig:
    sel = Selection(ra_deg=a.ra, dec_deg=a.dec, on_radius_deg=a.on_radius, on_psf_k=a.psf_k,
                    reference_s=a.reference, t_window=a.t_window)
    return BuildConfig(name=a.name, redshift=a.redshift, selection=sel,
                       template_band=a.template_band, fit_band=a.fit_band,
                       template_kind=a.template, template_options=dict(a.template_options),
                       spectrum=a.spectrum, background=a.background, title=a.title)


def build_lat(a: LATAnalysis, data_dir: Path, folder: Path | None = None,
              command: Sequence[str] | None = None) -> tuple[Any, Any, Any]:
    """Build a LAT card from its photon list.

    Returns
    -------
    (BuildResult, SourceCard, EventData)
        The card is written to ``folder/card.toml`` with the events (``events.csv``), or to a
        temporary folder when ``folder`` is None.
    """
    events = read_source_events([data_dir / a.file], time_unit="s", energy_unit="MeV",
                                direction_unit="deg")
    result = build_source(events, _lat_config(a), command=command)
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(tmp) if folder is None else folder
        write_build(result, where / "card.toml", where / "events.csv", overwrite=True)
        card = load_file(where / "card.toml")
        card = dataclasses.replace(card, path="card.toml" if folder is not None else "")
    data = event_data(result.fit_events, card)
    return result, card, data


# ----------------------------------------------------------------------------------------------
# frequentist and Bayesian results per card


def _none(x: Any) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def limits_rows(datasets: Sequence[tuple[Any, Any]], models: Sequence[str],
                cosmo: Cosmology, profiles: Path | None = None, *,
                tick: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """λ_min, the 95 % limits and Λ of each card, with the profile warnings.

    ``profiles``: a folder that receives each card's profile (``profile_CARD.csv``);
    ``tick``: called with ``"limits CARD"`` after each card.
    """
    rows = []
    for m in models:
        t0 = time.perf_counter()
        res = lag_limits(datasets, m, cosmo=cosmo)
        d = res.to_dict()
        row = {k: d[k] for k in ("model", "order", "num_events", "lambda_min",
                                  "lambda_lim_low", "lambda_lim_high",
                                  "Lambda_limit_subluminal_GeV", "Lambda_limit_subluminal_EP",
                                  "Lambda_limit_superluminal_GeV",
                                  "Lambda_limit_superluminal_EP", "minimum_at_scan_edge")}
        row["kappa_star"] = d["kappa_star"]
        row["crossings"] = d.get("crossings", [])
        row["infinite_fraction"] = d.get("infinite_fraction", 0.0)
        row["excludes_zero"] = _excludes_zero(res.lambda_lim_low, res.lambda_lim_high)
        row["notes"] = list(d["notes"])
        row["seconds"] = round(time.perf_counter() - t0, 2)
        rows.append(row)
        if profiles is not None and res.profile is not None:
            lam, val = (np.asarray(x, dtype=np.float64) for x in res.profile.arrays())
            lines = [f"# profile of -2 ln L, card {m} (order {res.order}), sources "
                     f"{', '.join(res.sources)}", f"# num_rows: {lam.size}",
                     f"lambda [s/TeV^{res.order}],neg2logL,delta_neg2logL"]
            lmin = float(np.min(val[np.isfinite(val)])) if np.any(np.isfinite(val)) else 0.0
            lines += [f"{a!r},{b!r},{b - lmin!r}" for a, b in zip(lam.tolist(), val.tolist(),
                                                                   strict=True)]
            atomic_write_text(profiles / f"profile_{m}.csv", "\n".join(lines) + "\n")
        if tick is not None:
            tick(f"limits {m}")
    return rows


def common_prior(datasets: Sequence[tuple[Any, Any]], models: Sequence[str],
                 cosmo: Cosmology) -> Prior:
    """The λ prior of ``bayeslag compare``: uniform on ± the widest default range of the cards.

    One prior for all cards (:func:`bayeslag.compare.common_lambda_prior`): λ means the same
    for every card, and each card's own default width scales as 1/|κ|.
    """
    return common_lambda_prior([load(m) for m in models], _cards(datasets), cosmo)


def _cards(datasets: Sequence[tuple[Any, Any]]) -> list[Any]:
    return [s.card if hasattr(s, "exposure") else s for _, s in datasets]


def _scan_grid(width: float, centre: float, half: float) -> np.ndarray:
    """λ nodes: a sinh grid over ±width (dense near 0) and a uniform one around the minimum."""
    u = np.linspace(-1.0, 1.0, _GRID["sinh"])
    c = 8.0
    wide = width * np.sinh(c * u) / math.sinh(c)
    near = centre + half * np.linspace(-8.0, 8.0, _GRID["near"])
    return np.unique(np.concatenate([wide, near[np.abs(near) <= width]]))


def posterior_rows(datasets: Sequence[tuple[Any, Any]], models: Sequence[str],
                   cosmo: Cosmology, prior: Prior,
                   limits: Sequence[Mapping[str, Any]] | None = None, *,
                   tick: Callable[[str], None] | None = None
                   ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The posterior of λ per card, and ln Z, ln B under one common prior.

    One scan of −2 ln L per card (:func:`_scan_grid`, centred on the frequentist minimum of
    ``limits`` when given) serves two priors (:func:`bayeslag.inference.grid_posterior_values`):
    the card's own default prior (what ``bayeslag fit`` uses; its quantiles and Λ limits are
    reported) and the common ``prior`` (what ``bayeslag compare`` uses; ln Z and ln B).
    ``tick``: called with ``"posterior CARD"`` after each card.
    """
    rows, posts = [], {}
    by_model = {r["model"]: r for r in (limits or ())}
    cards = _cards(datasets)
    for m in models:
        card = load(m)
        t0 = time.perf_counter()
        own = default_lambda_prior(card, cards, cosmo)
        w_own, w_common = float(own.params["high"]), float(prior.params["high"])
        lim = by_model.get(m, {})
        centre = lim.get("lambda_min") or 0.0
        lo, hi = lim.get("lambda_lim_low"), lim.get("lambda_lim_high")
        half = (0.5 * (hi - lo) if lo is not None and hi is not None
                else 0.05 * min(w_own, w_common))
        lam = np.unique(np.concatenate([_scan_grid(max(w_own, w_common), centre, half),
                                        [-w_own, w_own, -w_common, w_common]]))
        neg2 = lambda_neg2_log_likelihood(datasets, m, lam, cosmo=cosmo)
        post = grid_posterior_values(lam, neg2, own, card.order, cosmo.H0)
        common = grid_posterior_values(lam, neg2, prior, card.order, cosmo.H0)
        posts[m] = post
        q05, q50, q95 = (float(x) for x in post.quantile([0.05, 0.5, 0.95]))
        sub = float(scale_from_lambda(q95, card.order, cosmo.H0)) if q95 > 0 else None
        sup = float(scale_from_lambda(q05, card.order, cosmo.H0)) if q05 < 0 else None
        rows.append({"model": m, "order": card.order, "prior_half_width": w_own,
                     "lambda_q05": q05, "lambda_median": q50, "lambda_q95": q95,
                     "Lambda_bayes_subluminal_GeV": sub,
                     "Lambda_bayes_subluminal_EP": None if sub is None else sub
                     / PLANCK_ENERGY_GEV,
                     "Lambda_bayes_superluminal_GeV": sup,
                     "Lambda_bayes_superluminal_EP": None if sup is None else sup
                     / PLANCK_ENERGY_GEV,
                     "mass_beyond_3_intervals": float(np.sum(post.weight[
                         np.abs(post.lam - centre) > 6 * half])),
                     "common_prior_half_width": w_common,
                     "log_evidence": common.log_evidence,
                     "num_nodes": int(lam.size),
                     "seconds": round(time.perf_counter() - t0, 2)})
        if tick is not None:
            tick(f"posterior {m}")
    ref = next((r for r in rows if r["model"] == REFERENCE_MODEL), rows[0])
    for r in rows:
        r["ln_B_vs_" + ref["model"]] = r["log_evidence"] - ref["log_evidence"]
    return rows, posts


def _kappa_ratio_rows(limits: Sequence[Mapping[str, Any]], post: list[dict[str, Any]]) -> None:
    """ln(|κ_ref| / |κ_card|) per source beside ln B: what a flat common prior alone gives."""
    kap = {r["model"]: r["kappa_star"] for r in limits}
    ref = kap.get(REFERENCE_MODEL)
    for r in post:
        k = kap[r["model"]]
        if ref is not None and len(k) == 1:
            r["ln_kappa_ratio"] = math.log(abs(ref[0]) / abs(k[0]))
        else:
            r["ln_kappa_ratio"] = None


# ----------------------------------------------------------------------------------------------
# output helpers


def _csv_text(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    columns = list(columns or rows[0].keys())
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    buf.write(f"# num_rows: {len(rows)}\n")
    w.writerow(columns)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (repr(r[c]) if isinstance(r[c], float)
                                                  else r[c]) for c in columns])
    return buf.getvalue()


_LIMIT_COLUMNS = ("model", "order", "num_events", "lambda_min", "lambda_lim_low",
                  "lambda_lim_high", "Lambda_limit_subluminal_EP",
                  "Lambda_limit_superluminal_EP", "Lambda_limit_subluminal_GeV",
                  "Lambda_limit_superluminal_GeV", "excludes_zero", "minimum_at_scan_edge",
                  "infinite_fraction")
_POST_COLUMNS = ("model", "order", "prior_half_width", "lambda_q05", "lambda_median",
                 "lambda_q95", "Lambda_bayes_subluminal_EP", "Lambda_bayes_superluminal_EP",
                 "mass_beyond_3_intervals", "common_prior_half_width", "log_evidence",
                 "ln_B_vs_JP", "ln_kappa_ratio")


def _write_results(folder: Path, limits: list[dict[str, Any]], post: list[dict[str, Any]],
                   posts: Mapping[str, Any], prior: Prior, title: str,
                   notes: Sequence[str] = ()) -> None:
    from bayeslag.report.real import plot_lambda_posteriors

    write_json(folder / "limits.json", {"limits": limits})
    atomic_write_text(folder / "limits.csv", _csv_text(limits, _LIMIT_COLUMNS))
    write_json(folder / "posterior.json",
               {"prior": {"kind": prior.kind, "params": dict(prior.params),
                          "origin": prior.origin},
                "reference_model": REFERENCE_MODEL, "posteriors": post,
                "notes": list(notes)})
    atomic_write_text(folder / "posterior.csv", _csv_text(post, _POST_COLUMNS))
    orders = {r["model"]: r["order"] for r in post}
    marks = {r["model"]: (r["lambda_q05"], r["lambda_q95"]) for r in post}
    plot_lambda_posteriors(folder / "posterior_lambda", posts, orders, title=title, marks=marks)


def _analyse(folder: Path, datasets: Sequence[tuple[Any, Any]], models: Sequence[str],
             cosmo: Cosmology, title: str, log: Callable[[str], None],
             tick: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Limits and posteriors of every card (2 × len(models) ``tick`` calls), written."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "profiles").mkdir(exist_ok=True)
    limits = limits_rows(datasets, models, cosmo, profiles=folder / "profiles", tick=tick)
    text = ", ".join(f"{r['model']} {_fmt(r['Lambda_limit_subluminal_EP'])}" for r in limits)
    log(f"  limits, Λ subluminal [E_P]: {text}")
    prior = common_prior(datasets, models, cosmo)
    post, posts = posterior_rows(datasets, models, cosmo, prior, limits, tick=tick)
    _kappa_ratio_rows(limits, post)
    notes = single_source_notes(list(models), {m: load(m) for m in models}, _cards(datasets),
                                prior, cosmo)
    for note in notes:
        log(f"  note: {note}")
    text = ", ".join(f"{r['model']} {r['ln_B_vs_JP']:+.3f}" for r in post)
    log(f"  ln B against {REFERENCE_MODEL}: {text}")
    _write_results(folder, limits, post, posts, prior, title, notes)
    return {"limits": limits, "posterior": post, "notes": notes,
            "prior": {"kind": prior.kind, "params": dict(prior.params)}}


def _excludes_zero(low: float | None, high: float | None) -> bool:
    """Whether a bounded 3.84 interval [low, high] leaves λ = 0 out."""
    return low is not None and high is not None and not low <= 0.0 <= high


def _run_row(obs_id: Any, likelihood: str, limits: Mapping[str, Any]) -> dict[str, Any]:
    """One row of ``runs_jp.csv`` from a ``LagLimits.to_dict()`` (or a limits row)."""
    return {"obs_id": obs_id, "likelihood": likelihood, "num_events": limits["num_events"],
            "lambda_min": limits["lambda_min"], "lambda_lim_low": limits["lambda_lim_low"],
            "lambda_lim_high": limits["lambda_lim_high"],
            "excludes_zero": _excludes_zero(limits["lambda_lim_low"],
                                            limits["lambda_lim_high"])}


def _fmt(x: float | None) -> str:
    return "unbounded" if x is None else f"{x:.3g}"


# ----------------------------------------------------------------------------------------------
# the parts


def _lat_part(a: LATAnalysis, data_dir: Path, folder: Path, models: Sequence[str],
              cosmo: Cosmology, command: Sequence[str], log: Callable[[str], None],
              tick: Callable[[str], None]) -> tuple[dict[str, Any], tuple[Any, Any]]:
    """The part of a LAT burst: 1 + 2 × len(models) ``tick`` calls."""
    from bayeslag.report.real import plot_template

    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result, card, data = build_lat(a, data_dir, folder, command=command)
    log(f"{a.key}: card {card.name}, {result.num_template_events} template and "
        f"{card.num_events} fit photons ({time.perf_counter() - t0:.1f} s)")
    tick("card")
    tmpl_times = _template_times(a, data_dir)
    fit = result.fit_events
    plot_template(folder / "light_curve", card.model().template, card.t_min, card.t_max,
                  tmpl_times, np.asarray(fit.time), np.asarray(fit.energy), title=a.title,
                  template_band=a.template_band)
    out = _analyse(folder, [(data, card)], models, cosmo, a.title, log, tick)
    out["build"] = result.summary()
    write_json(folder / "provenance.json",
               provenance(list(command), {"analysis": _jsonable(dataclasses.asdict(a)),
                                          "models": list(models), "H0": cosmo.H0,
                                          "Om0": cosmo.Om0}))
    return out, (data, card)


def _template_times(a: LATAnalysis, data_dir: Path) -> np.ndarray:
    from bayeslag.events import apply_selection, select_energy

    events = read_source_events([data_dir / a.file], time_unit="s", energy_unit="MeV",
                                direction_unit="deg").events
    sel = _lat_config(a).selection
    chosen, _ = apply_selection(events, sel)
    band, _ = select_energy(chosen, a.template_band[0], a.template_band[1])
    return np.asarray(band.time)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def safe_thresholds(paths: Sequence[Path]) -> list[float]:
    """Each run's safe energy threshold [TeV]: ``LO_THRES`` of its AEFF header (0 if absent)."""
    from astropy.io import fits

    out = []
    for p in paths:
        header = fits.getheader(p, "AEFF")
        value = header.get("LO_THRES")
        out.append(float(value) if value is not None else 0.0)
    return out


def hess_datasets(a: DL3Analysis, data_dir: Path, folder: Path | None,
                  log: Callable[[str], None], *, runs: Sequence[int] | None = None
                  ) -> tuple[list[tuple[Any, Any]], list[Any], dict[str, Any]]:
    """Per-run IRF data sets of the DL3 runs (and the naive no-IRF ones).

    ``runs``: the OBS_IDs to use (their files ``*_obs_id_0NNNNN.fits.gz``), all runs of the
    folder when None; the spectrum, the background and the thresholds then come from those
    runs alone. An OBS_ID without its file is an error that names it.

    Returns
    -------
    (irf_datasets, runs, info)
        ``irf_datasets``: [(IRFData, IRFSource)] one per run; ``runs``: the
        :class:`bayeslag.irf.RunDataSet` of each run (naive card and data included).
    """
    from bayeslag.building.background import reflected_background
    from bayeslag.building.spectra import fit_spectrum
    from bayeslag.events import apply_selection
    from bayeslag.irf import irf_sources_per_run

    paths = sorted((data_dir / a.folder).glob("*.fits.gz"))
    if not paths:
        raise FileNotFoundError(f"no DL3 runs (*.fits.gz) in {data_dir / a.folder}")
    if runs is not None:
        by_id = {int(m.group(1)): p for p in paths
                 if (m := re.search(r"obs_id_0*(\d+)\.fits\.gz$", p.name))}
        missing = [r for r in runs if int(r) not in by_id]
        if missing or not runs:
            raise FileNotFoundError(
                f"runs {', '.join(map(str, missing)) or '(none given)'}: no file "
                f"*_obs_id_0NNNNN.fits.gz for them in {data_dir / a.folder} (there: "
                f"{', '.join(map(str, sorted(by_id)))})")
        paths = [by_id[int(r)] for r in sorted(set(int(r) for r in runs))]
    events = read_source_events(paths).events
    sel = Selection(ra_deg=a.ra, dec_deg=a.dec, on_radius_deg=a.on_radius)
    on, _ = apply_selection(events, sel)
    t = np.asarray(on.time)
    e = np.asarray(on.energy)
    fit = (e >= a.fit_band[0]) & (e <= a.fit_band[1])
    spec = fit_spectrum(e[fit], a.fit_band[0], a.fit_band[1], "power_law")
    bkg = reflected_background(paths, sel, a.fit_band)
    fraction = float(bkg.fraction) if bkg is not None else 0.0
    bkg_index = (float(bkg.spectrum.index) if bkg is not None and bkg.spectrum is not None
                 else 2.7)

    def builder(times, t_min, t_max, exposure):
        return build_template(times, a.template, t_min, t_max, exposure=exposure,
                              **dict(a.template_options))

    thresholds = safe_thresholds(paths)
    t_mins = [max(a.template_band[0], th) for th in thresholds]
    f_mins = [max(a.fit_band[0], th) for th in thresholds]
    sets = irf_sources_per_run(paths, t, e, fit_band=a.fit_band, template_band=a.template_band,
                               template_builder=builder, spectrum_index=float(spec.index),
                               redshift=a.redshift, background_fraction=fraction,
                               background_index=bkg_index, segment_s=a.segment_s,
                               fit_e_min=f_mins, template_e_min=t_mins,
                               name=a.name, naive=True, on_sparse="skip")
    info = {"num_on_events": int(t.size), "num_fit_events": int(np.sum(fit)),
            "spectral_index": float(spec.index), "spectral_index_err": _none(spec.index_err),
            "background_fraction": fraction, "background_index": bkg_index,
            "runs": [int(s.obs_id) for s in sets],
            "safe_thresholds_tev": dict(zip([p.name for p in paths], thresholds, strict=True)),
            "template_band_tev": list(a.template_band), "fit_band_tev": list(a.fit_band)}
    log(f"{a.key}: {len(sets)} runs, {int(np.sum(fit))} fit-band ON events, index "
        f"{float(spec.index):.3f}, background fraction {fraction:.4f}")
    return [(s.data, s.source) for s in sets], list(sets), info


def _hess_part(a: DL3Analysis, data_dir: Path, folder: Path, models: Sequence[str],
               cosmo: Cosmology, command: Sequence[str], log: Callable[[str], None],
               tick: Callable[[str], None]) -> tuple[dict[str, Any], list[tuple[Any, Any]]]:
    """The DL3 part: 2 + 2 × len(models) ``tick`` calls."""
    folder.mkdir(parents=True, exist_ok=True)
    datasets, sets, info = hess_datasets(a, data_dir, folder, log)
    tick("cards")
    out = _analyse(folder, datasets, models, cosmo, a.title, log, tick)
    # the naive analysis (no IRF: templates without exposure correction), per run and combined
    naive = [(s.naive_data, s.naive_card) for s in sets]
    per_run = []
    for s in sets:
        for label, ds in (("irf", [(s.data, s.source)]),
                          ("naive", [(s.naive_data, s.naive_card)])):
            per_run.append(_run_row(int(s.obs_id), label,
                                    lag_limits(ds, REFERENCE_MODEL, cosmo=cosmo).to_dict()))
    per_run.append(_run_row("all", "naive",
                            lag_limits(naive, REFERENCE_MODEL, cosmo=cosmo).to_dict()))
    tick(f"per-run limits ({REFERENCE_MODEL})")
    # the IRF combination is the reference card's row of the table above (not recomputed)
    per_run.append(_run_row("all", "irf", next(r for r in out["limits"]
                                               if r["model"] == REFERENCE_MODEL)))
    atomic_write_text(folder / "runs_jp.csv", _csv_text(per_run))
    n_irf = sum(1 for r in per_run if r["likelihood"] == "irf" and r["obs_id"] != "all"
                and r["excludes_zero"])
    n_naive = sum(1 for r in per_run if r["likelihood"] == "naive" and r["obs_id"] != "all"
                  and r["excludes_zero"])
    log(f"  per run (JP): the 3.84 interval excludes 0 in {n_irf} of {len(sets)} runs with the "
        f"IRF likelihood, {n_naive} without")
    out["runs"] = per_run
    out["build"] = info
    write_json(folder / "runs.json", {"runs": per_run, "build": info})
    _write_run_cards(folder, sets)
    write_json(folder / "provenance.json",
               provenance(list(command), {"analysis": _jsonable(dataclasses.asdict(a)),
                                          "models": list(models), "H0": cosmo.H0,
                                          "Om0": cosmo.Om0}))
    return out, datasets


def _write_run_cards(folder: Path, sets: Sequence[Any]) -> None:
    """Each run's card (window, template, spectra) and template information, as JSON."""
    runs = []
    for s in sets:
        c = s.source.card
        runs.append({"obs_id": int(s.obs_id), "name": c.name, "reference_s": s.reference,
                     "window": {"t_min": c.t_min, "t_max": c.t_max, "e_min": c.e_min,
                                "e_max": c.e_max},
                     "num_events": c.num_events, "num_template_events": s.num_template,
                     "template_kind": c.template_kind,
                     "template": {k: list(v) if isinstance(v, tuple) else v
                                  for k, v in c.template._asdict().items()},
                     "spectrum": {"kind": c.spectrum_kind, **c.spectrum._asdict()},
                     "backgrounds": [{"name": n, "fraction": f, **b._asdict()}
                                     for n, f, b in c.backgrounds],
                     "template_info": _jsonable(s.template_info)})
    write_json(folder / "run_cards.json", {"runs": runs})


# ----------------------------------------------------------------------------------------------
# the GRB 090510 selection study


def selection_variants(base: LATAnalysis = GRB090510) -> list[tuple[str, LATAnalysis]]:
    """The selections the GRB 090510 study varies, one at a time from ``base``."""
    r = dataclasses.replace
    return [
        ("baseline", base),
        ("window 0-2 s", r(base, t_window=(0.0, 2.0))),
        ("window -1-5 s", r(base, t_window=(-1.0, 5.0))),
        ("template band 0.1-0.3 GeV, fit > 0.3 GeV", r(base, template_band=(1e-4, 3e-4),
                                                       fit_band=(3e-4, 0.05))),
        ("fit band 1-10 GeV", r(base, fit_band=(1e-3, 1e-2))),
        ("fit band > 3 GeV", r(base, fit_band=(3e-3, 0.05))),
        ("template blocks", r(base, template="blocks")),
        ("template pulses", r(base, template="pulses")),
        ("template kde, bandwidth 0.02 s", r(base, template_options={"bandwidth": 0.02})),
        ("template kde, bandwidth 0.1 s", r(base, template_options={"bandwidth": 0.1})),
        ("ON region 1 deg", r(base, psf_k=None, on_radius=1.0)),
    ]


def selection_study(data_dir: Path, cosmo: Cosmology, models: Sequence[str] = ("JP",),
                    log: Callable[[str], None] = print, *,
                    tick: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Λ limits of GRB 090510 for each selection of :func:`selection_variants`.

    ``tick``: called with the variant's label after each variant.
    """
    rows = []
    for label, a in selection_variants():
        try:
            result, card, data = build_lat(a, data_dir)
        except ValueError as exc:
            rows.append({"variant": label, "error": str(exc)})
            log(f"  {label}: {exc}")
            if tick is not None:
                tick(label)
            continue
        for m in models:
            lim = lag_limits([(data, card)], m, cosmo=cosmo)
            prior = common_prior([(data, card)], [m], cosmo)
            post, _ = posterior_rows([(data, card)], [m], cosmo, prior,
                                     [{"model": m, "lambda_min": lim.lambda_min,
                                       "lambda_lim_low": lim.lambda_lim_low,
                                       "lambda_lim_high": lim.lambda_lim_high}])
            rows.append({
                "variant": label, "model": m, "t_window": list(a.t_window),
                "template_band_tev": list(a.template_band), "fit_band_tev": list(a.fit_band),
                "template": a.template + (f" {dict(a.template_options)}"
                                          if a.template_options else ""),
                "on_region": "psf" if a.psf_k else f"{a.on_radius} deg",
                "num_template_events": result.num_template_events,
                "num_fit_events": card.num_events,
                "lambda_min": lim.lambda_min, "lambda_lim_low": lim.lambda_lim_low,
                "lambda_lim_high": lim.lambda_lim_high,
                "Lambda_limit_subluminal_EP": lim.Lambda_limit_subluminal_EP,
                "Lambda_limit_superluminal_EP": lim.Lambda_limit_superluminal_EP,
                "Lambda_bayes_subluminal_EP": post[0]["Lambda_bayes_subluminal_EP"],
                "warnings": sum(1 for n in lim.notes if n.startswith("WARNING")),
            })
            log(f"  {label}: {card.num_events} fit photons, Λ_{m} > "
                f"{_fmt(lim.Lambda_limit_subluminal_EP)} E_P (frequentist), "
                f"{_fmt(post[0]['Lambda_bayes_subluminal_EP'])} E_P (posterior)")
        if tick is not None:
            tick(label)
    return rows


# ----------------------------------------------------------------------------------------------
# the workflow


def real_data(data_dir: str | Path, out_dir: str | Path, *,
              parts: Sequence[str] = PARTS, models: Sequence[str] = PAPER_MODELS,
              cosmo: Cosmology = DEFAULT_COSMOLOGY, command: Sequence[str] | None = None,
              overwrite: bool = False, log: Callable[[str], None] = print,
              on_progress: ProgressCallback | None = None) -> dict[str, Any]:
    """Run the real-data analyses and write one folder per part into ``out_dir``.

    Parameters
    ----------
    data_dir : path
        The folder holding ``fermi-lat-grbs/`` and ``hess-dl3-dr1-pks2155/``.
    out_dir : path
        Parent folder; each part claims its own folder in it (:data:`FOLDERS`,
        :func:`bayeslag._internal.outputs.output_folder`), replaced as a whole when complete.
    parts : names of :data:`PARTS`
        ``combined`` needs the three source parts (they are computed, not read back).
    models : the cards (the paper's six)
    cosmo : Cosmology
    command : the command line, for the provenance
    overwrite : replace a folder that holds another configuration's results
    log : called with each line of what the parts find
    on_progress : callable (done, total, what), optional
        :data:`bayeslag.compare.ProgressCallback`: counts the units (each card built, each
        card's limits and posterior in each part, the per-run limits of the DL3 runs, each
        selection variant). It changes no number; an exception it raises propagates, and the
        part being written is then left out (its folder as it was: each part's folder is
        replaced as a whole when the part is complete).

    Returns
    -------
    dict
        Per part, its results (the JSON written into its folder).
    """
    data_dir = Path(data_dir)
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        raise ValueError(f"unknown part(s) {', '.join(unknown)}; expected some of "
                         f"{', '.join(PARTS)}")
    command = list(command) if command is not None else ["real"]
    config = {"data_dir": str(data_dir), "parts": list(parts), "models": list(models),
              "H0": cosmo.H0, "Om0": cosmo.Om0}
    results: dict[str, Any] = {}
    out = Path(out_dir)

    def claim(part: str) -> Any:
        # one result folder per part, so that parts run apart do not replace each other
        return output_folder(out / FOLDERS[part], kind=f"real-{part}",
                             config={**config, "part": part}, overwrite=overwrite)

    need = set(parts)
    if "combined" in need:
        need |= {"grb090510-lat", "grb080916c-lat", "hess-dr1-pks2155"}
    num_models = len(models)
    total = sum((1 + 2 * num_models) if key in parts else 1
                for key in (GRB090510.key, GRB080916C.key) if key in need)
    if HESS_PKS2155.key in need:
        total += (2 + 2 * num_models) if HESS_PKS2155.key in parts else 1
    total += 2 * num_models if "combined" in parts else 0
    total += len(selection_variants()) if "selection" in parts else 0
    counter = ProgressCounter(on_progress, total, ", ".join(p for p in PARTS if p in parts))

    def ticks(key: str) -> Callable[[str], None]:
        return lambda what: counter(f"{key}: {what}")

    sets: dict[str, list[tuple[Any, Any]]] = {}
    for a in (GRB090510, GRB080916C):
        if a.key not in need:
            continue
        if a.key in parts:
            with claim(a.key) as folder:
                res, ds = _lat_part(a, data_dir, Path(folder), models, cosmo, command, log,
                                    ticks(a.key))
                write_folder_report(Path(folder))  # report.md and report.html
            results[a.key] = res
        else:  # only its data set, for the combination
            _, card, data = build_lat(a, data_dir)
            ds = (data, card)
            counter(f"{a.key}: card")
        sets[a.key] = [ds]
    a3 = HESS_PKS2155
    if a3.key in need:
        if a3.key in parts:
            with claim(a3.key) as folder:
                res, ds3 = _hess_part(a3, data_dir, Path(folder), models, cosmo, command,
                                      log, ticks(a3.key))
                write_folder_report(Path(folder))
            results[a3.key] = res
        else:
            ds3, _, _ = hess_datasets(a3, data_dir, None, log)
            counter(f"{a3.key}: cards")
        sets[a3.key] = ds3
    if "combined" in parts:
        log("combined: the three sources (z = 0.116, 0.903, 4.35)")
        ds = [d for k in ("hess-dr1-pks2155", "grb090510-lat", "grb080916c-lat")
              for d in sets[k]]
        with claim("combined") as folder:
            folder = Path(folder)
            results["combined"] = _analyse(folder, ds, models, cosmo,
                                           "PKS 2155-304 (15 runs) + GRB 090510 + GRB 080916C",
                                           log, ticks("combined"))
            write_json(folder / "provenance.json",
                       provenance(command, {**config, "sources": [c.name for c in _cards(ds)]}))
            write_folder_report(folder)
    if "selection" in parts:
        log("selection: GRB 090510, one selection choice at a time (JP)")
        with claim("selection") as folder:
            folder = Path(folder)
            rows = selection_study(data_dir, cosmo, log=log, tick=ticks("selection"))
            write_json(folder / "selection.json", {"rows": rows})
            atomic_write_text(folder / "selection.csv", _csv_text(
                [r for r in rows if "error" not in r]))
            write_json(folder / "provenance.json",
                       provenance(command, {**config, "variants": [
                           [label, _jsonable(dataclasses.asdict(a))]
                           for label, a in selection_variants()]}))
            write_folder_report(folder)
        results["selection"] = rows
    return results
