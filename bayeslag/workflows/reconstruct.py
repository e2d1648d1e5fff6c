"""``bayeslag reconstruct``: which dispersion relation made a detected lag (results/reconstruct/).

For each of the paper's cards (JP, SpaM, RekaP, CInd, DSR1, DSR2) as the truth, a lag
λ = ``lam_inj`` (34.62 s/TeV: Λ = E_P for JP at H0 = 73) is injected into boosted simulations
of the four paper sources (×10 events) and of a synthetic sample of GRB-like sources spread over
0.03 ≤ z ≤ 4 (``models/reconstruct/synthetic_sample.toml``, ×10 events). Each source's
−2 ln L(μ) is tabulated once per realisation (:mod:`bayeslag.inference.reconstruct`), and on
it:

* the evidence of every fixed card (amplitude s = λ/λ_ref ~ N(0, σ), quadrature) and of every
  family (DSR: η1, η2, η3; mixed: D_s, C_v; the general basis Bbasis: b1, b0, bm1, h1, h2;
  coefficients ~ N(0, σ) at λ = λ_ref, importance sampling), on nested sub-samples: the paper's
  four sources, the first N of the synthetic sample for each N of ``subsets`` (every prefix
  spreads over the whole redshift range), and the four plus all synthetic ones;
* "recovered": ln B(truth vs every other fixed card) > 3; its fraction over the realisations,
  with the binomial Monte Carlo error sqrt(p(1 − p)/R), and the smallest N of the synthetic
  sample at which it reaches 90 %;
* on the first realisation, the posteriors of each family's coefficients on the paper sample
  and on the whole synthetic sample, and their posterior band of κ_*(z) against the true
  curve (``kappa_bands_*.png``). The draws are the evidence's importance draws, resampled by
  weight (their ESS is reported); for one injected card (DSR1) NUTS runs on the same
  posteriors and its means are compared with them (NUTS costs 10–20 s per posterior here,
  importance sampling milliseconds once compiled).

λ is put on a fixed scale (λ_ref = ``lam_inj``) and the coefficients carry the overall scale:
the degeneracy λ ↔ scale of the coefficients is removed that way (module docstring of
:mod:`bayeslag.inference.reconstruct`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jsonio import provenance, write_json, write_provenance
from bayeslag._internal.outputs import output_folder
from bayeslag._internal.toml import CardError, check_keys, get_references, get_str, read_toml

__all__ = ["BBASIS_CARD", "SAMPLE_FILE", "load_sample", "run_reconstruct"]

from bayeslag._internal.registry import builtin_dirs

# the built-in folder models/reconstruct (in a wheel: bayeslag/_builtin_models/reconstruct)
_MODELS_DIR = next(iter(builtin_dirs("reconstruct")),
                   Path(__file__).resolve().parents[2] / "models" / "reconstruct")
#: The general B_m basis card (kept outside models/dispersion: load it by path).
BBASIS_CARD = str(_MODELS_DIR / "Bbasis.toml")
#: The synthetic sample: sixteen GRB-like sources over 0.03 ≤ z ≤ 4.
SAMPLE_FILE = str(_MODELS_DIR / "synthetic_sample.toml")
DEFAULT_FAMILIES = ("DSR", "mixed", "Bbasis")
#: ln B above which a card counts as preferred (Kass & Raftery 1995: "strong" from 3).
LN_B_THRESHOLD = 3.0
#: Importance-sampling evidences with a smaller effective sample size are flagged unreliable
#: (the mode search ended on a kink of an interpolant, the proposal missed the posterior).
MIN_ESS = 100.0
#: Fraction of realisations in which the truth must be preferred to every other card.
RECOVERY_FRACTION = 0.9


def load_sample(path: str | Path = SAMPLE_FILE) -> tuple[list[Any], dict[str, Any]]:
    """The source cards of a sample file: a template card and a list of redshifts.

    Keys: ``name``, ``description``, ``references``, ``source`` (a source card name or a path
    relative to the sample file), ``redshifts`` (the order in which sources enter the nested
    sub-samples). Each source is the template with ``name = synth_z<z>`` and its redshift.

    Raises
    ------
    CardError
        A missing or malformed key (the file and the key named).
    """
    from bayeslag.physics import Z_MAX
    from bayeslag.sources import load_source

    path = Path(path)
    data = read_toml(path)
    check_keys(path, data, "", {"name", "description", "references", "source", "redshifts"},
               {"name", "source", "redshifts"})
    name = get_str(path, data, "name")
    source = get_str(path, data, "source", code_check=True)
    refs = get_references(path, data)
    zs = data.get("redshifts")
    if not isinstance(zs, list) or not zs:
        raise CardError(path, "redshifts", "expected a non-empty list of redshifts")
    out = []
    for k, z in enumerate(zs):
        if isinstance(z, bool) or not isinstance(z, int | float) or not math.isfinite(z) \
                or not 0 < z <= Z_MAX:
            raise CardError(path, f"redshifts[{k}]",
                            f"expected a number in (0, {Z_MAX}], got {z!r}")
    if len(set(zs)) != len(zs):
        raise CardError(path, "redshifts", "each redshift may appear once")
    candidate = path.parent / source
    try:
        template = load_source(candidate if candidate.is_file() else source)
    except KeyError as err:
        raise CardError(path, "source", str(err)) from None
    for z in zs:
        out.append(dataclasses.replace(template, name=f"synth_z{z:g}", redshift=float(z),
                                       aliases=()))
    return out, {"name": name, "path": str(path), "template": template.name,
                 "redshifts": [float(z) for z in zs], "references": list(refs),
                 "description": str(data.get("description", ""))}


def _mu_range(source: Any, kappas: Sequence[float], lam_ref: float) -> tuple[float, float]:
    """The μ range [s TeV^-I] of a source's interpolant: every card's lag with room.

    From −λ_ref·max|κ| to 3 λ_ref·max|κ| (max over the truths' κ_*(z_S)), widened by 5 % of
    the lag that moves the highest-energy photons by one window: the fixed cards' amplitude
    then reaches s ≈ 3 for the card with the largest κ_* and more for the others, far beyond
    where any posterior of these data sits (the workflow counts modes that reach the edge).
    """
    from bayeslag.likelihood import mu_range

    m = max(abs(k) for k in kappas)
    pad = 0.05 * mu_range(source, 1)
    return -lam_ref * m - pad, 3.0 * lam_ref * m + pad


def _truth_coefficients(family: Any, truth: Any, z_grid: np.ndarray) -> list[float] | None:
    """θ with κ_*(z; θ) = κ_truth(z) within 1e-9, if the family holds the card (else None)."""
    import jax.numpy as jnp

    from bayeslag.physics import kappa_basis, kappa_star

    offset, basis = (np.asarray(a) for a in kappa_basis(jnp.asarray(z_grid), family))
    target = np.asarray(kappa_star(jnp.asarray(z_grid), truth)) - offset
    theta, *_ = np.linalg.lstsq(basis, target, rcond=None)
    if np.max(np.abs(basis @ theta - target)) > 1e-9:
        return None
    return [float(round(t, 9)) + 0.0 for t in theta]


def _binomial(k: int, n: int) -> dict[str, float]:
    p = k / n
    return {"fraction": p, "count": k, "realisations": n,
            "mc_error": math.sqrt(p * (1 - p) / n) if n > 1 else None}


def run_reconstruct(out_dir: str | Path, *, truths: Sequence[str] | None = None,
                    families: Sequence[str] = DEFAULT_FAMILIES, realisations: int = 4,
                    seed: int = 2026, lam_inj: float | None = None, boost: float = 10.0,
                    sample: str | Path = SAMPLE_FILE, subsets: Sequence[int] = (2, 4, 8, 16),
                    scale: float | None = None, num_warmup: int = 400, num_samples: int = 600,
                    num_chains: int = 2, quick: bool = False,
                    command: Sequence[str] | None = None, overwrite: bool = False,
                    on_step: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the reconstruction study and write ``out_dir`` atomically.

    The folder gets results.json, results.md and results.html, the κ_* band figures and
    provenance.json.

    Parameters
    ----------
    out_dir : path
        The result folder (``results/reconstruct``).
    truths : the injected cards (default the paper's six)
    families : family cards (names or paths; ``Bbasis`` is :data:`BBASIS_CARD`)
    realisations : int
        Realisations per truth (each: every source simulated afresh).
    seed : int
    lam_inj : float [s TeV^-1]
        Injected λ, also λ_ref of the reconstruction (default 34.62).
    boost : float
        Events ×boost for every source (the paper's boosted sets: 10).
    sample : the synthetic sample file (:func:`load_sample`)
    subsets : the N of the nested synthetic sub-samples (each ≤ the sample's size)
    scale : prior standard deviation σ of every coefficient and amplitude (default 3)
    num_warmup, num_samples, num_chains : NUTS for the bands (first realisation)
    quick : one realisation, two truths (JP, DSR1), subsets (2, 16), short chains
    command : the command line for provenance.json
    overwrite : replace a folder holding another run's results
    on_step : called with a short text before each (truth, realisation)

    Returns
    -------
    dict
        What results.json holds.
    """
    import jax.numpy as jnp

    from bayeslag.cards import PAPER_MODELS, load
    from bayeslag.inference import reconstruct as rc
    from bayeslag.likelihood import EventData
    from bayeslag.physics import kappa_star
    from bayeslag.report.html import write_report
    from bayeslag.report.reconstruct import kappa_band_figure, reconstruct_markdown
    from bayeslag.simulate import simulate
    from bayeslag.sources import load_source
    from bayeslag.study.config import PAPER_SOURCES

    require_x64()
    lam_inj = rc.LAMBDA_REF if lam_inj is None else float(lam_inj)
    scale = rc.DEFAULT_COEFFICIENT_SCALE if scale is None else float(scale)
    truths = list(truths or (("JP", "DSR1") if quick else PAPER_MODELS))
    if quick:
        realisations, subsets = 1, (2, 16)
        num_warmup, num_samples = 200, 300
    if isinstance(realisations, bool) or not isinstance(realisations, int) or realisations < 1:
        raise ValueError(f"realisations must be a positive integer, got {realisations!r}")
    if not (math.isfinite(lam_inj) and lam_inj > 0):
        raise ValueError(f"lam_inj must be finite and > 0 [s/TeV], got {lam_inj!r}")
    if not (math.isfinite(boost) and boost > 0):
        raise ValueError(f"boost must be finite and > 0, got {boost!r}")
    if num_chains < 2:
        raise ValueError(f"num_chains must be >= 2 (R-hat needs two chains), got {num_chains}")
    truth_cards = [load(t) for t in truths]  # KeyError naming the unknown card
    for c in truth_cards:
        if c.parameters or c.order != 1:
            raise ValueError(f"truth '{c.name}' must be a fixed first-order card (no free "
                             "coefficients)")
    family_cards = [load(BBASIS_CARD if f == "Bbasis" else f) for f in families]
    for c in family_cards:
        if not c.parameters or c.order != 1:
            raise ValueError(f"family '{c.name}' must be a first-order card with free "
                             "coefficients")
    synth, sample_info = load_sample(sample)
    subsets = sorted({int(n) for n in subsets})
    if not subsets or subsets[0] < 1 or subsets[-1] > len(synth):
        raise ValueError(f"subsets must lie in 1..{len(synth)} (the sample's size), got "
                         f"{list(subsets)}")
    paper = [load_source(s) for s in PAPER_SOURCES]
    sources = paper + synth
    zs = [s.redshift for s in sources]
    num_paper = len(paper)
    masks: dict[str, np.ndarray] = {}
    masks["paper"] = np.r_[np.ones(num_paper), np.zeros(len(synth))]
    for n in subsets:
        masks[f"synthetic{n}"] = np.r_[np.zeros(num_paper), np.ones(n),
                                       np.zeros(len(synth) - n)]
    masks[f"paper+synthetic{len(synth)}"] = np.ones(len(sources))
    band_subsets = ("paper", f"synthetic{subsets[-1]}")

    cfg = {"truths": truths, "families": [c.name for c in family_cards],
           "realisations": realisations, "seed": seed, "lam_inj": lam_inj, "lam_ref": lam_inj,
           "boost": boost, "sample": sample_info, "subsets": list(subsets), "scale": scale,
           "num_warmup": num_warmup, "num_samples": num_samples, "num_chains": num_chains,
           "quick": quick, "ln_b_threshold": LN_B_THRESHOLD,
           "recovery_fraction": RECOVERY_FRACTION, "paper_sources": list(PAPER_SOURCES)}
    t_start = time.perf_counter()
    kappa_all = {c.name: [float(kappa_star(jnp.float64(z), c)) for z in zs]
                 for c in truth_cards}
    ranges = [_mu_range(src, [kappa_all[c][i] for c in kappa_all], lam_inj)
              for i, src in enumerate(sources)]
    fixed = [rc.card_model(c, zs, scale=scale, lam_ref=lam_inj) for c in truth_cards]
    fam_models = [rc.family_model(c, zs, scale=scale, lam_ref=lam_inj) for c in family_cards]
    models = fixed + fam_models
    names = [m.name for m in models]
    lo_mu, hi_mu = (np.array([rg[k] for rg in ranges]) for k in (0, 1))
    width_mu = hi_mu - lo_mu
    # the NUTS cross-check of the importance-sampled posteriors: one injected card
    nuts_truth = "DSR1" if "DSR1" in truths else truths[0]
    z_grid = {"paper": np.linspace(0.0, 1.0, 51),
              band_subsets[1]: np.linspace(0.0, 4.0, 81)}

    with output_folder(out_dir, kind="reconstruct", config=cfg, overwrite=overwrite) as out:
        per_truth: dict[str, Any] = {}
        timing = {"simulate_s": 0.0, "interpolants_s": 0.0, "evidence_s": 0.0, "nuts_s": 0.0}
        interp_info: list[dict[str, Any]] = []
        for ti, truth in enumerate(truth_cards):
            runs = []
            for r in range(realisations):
                if on_step is not None:
                    on_step(f"{truth.name} realisation {r + 1}/{realisations}")
                interps = []
                for i, src in enumerate(sources):
                    t0 = time.perf_counter()
                    batch = simulate(seed + 100_000 * ti + 1000 * r + i, src, truth, lam_inj,
                                     boost=boost)
                    ev = EventData(batch.time[0], batch.energy[0], batch.mask[0])
                    t1 = time.perf_counter()
                    it, info = rc.source_interpolant(ev, src, 1, *ranges[i])
                    timing["simulate_s"] += t1 - t0
                    timing["interpolants_s"] += time.perf_counter() - t1
                    interps.append(it)
                    interp_info.append({"truth": truth.name, "realisation": r,
                                        "source": src.name, "num_nodes": info["num_nodes"],
                                        "max_error": info["max_error"],
                                        "unresolved": info["unresolved"]})
                stacked = rc.stack_interpolants(interps)
                table: dict[str, Any] = {}
                t0 = time.perf_counter()
                weighted: dict[tuple[str, str], Any] = {}
                for sub, mask in masks.items():
                    row = {}
                    for m in models:
                        keep = r == 0 and sub in band_subsets and m.kind == "family"
                        ev_ = rc.log_evidence(m, stacked, mask, rng_key=seed + r,
                                              return_draws=keep)
                        if keep:
                            weighted[(sub, m.name)] = (ev_.pop("draws"), ev_.pop("weights"),
                                                       ev_["ess"])
                        mu = np.asarray(ev_["mu_at_mode"])
                        edge = bool(np.any((mask > 0) & ((mu < lo_mu + 0.02 * width_mu)
                                                         | (mu > hi_mu - 0.02 * width_mu))))
                        row[m.name] = {"log_evidence": ev_["log_evidence"],
                                       "log_evidence_error": ev_["log_evidence_error"],
                                       "method": ev_["method"], "laplace": ev_["laplace"],
                                       "ess": ev_["ess"], "mode": ev_["mode"],
                                       "mode_at_range_edge": edge,
                                       "reliable": ev_["method"] == "quadrature"
                                       or ev_["ess"] >= MIN_ESS}
                    table[sub] = row
                run: dict[str, Any] = {"realisation": r, "evidence": table}
                timing["evidence_s"] += time.perf_counter() - t0
                t0 = time.perf_counter()
                if r == 0:
                    run["posteriors"] = {}
                    for sub in band_subsets:
                        run["posteriors"][sub] = {}
                        for fm, fc in zip(fam_models, family_cards, strict=True):
                            draws, wts, ess = weighted[(sub, fm.name)]
                            rng = np.random.default_rng(seed + ti)
                            pick = rng.choice(wts.size, size=4000, p=wts)
                            post = _posterior_summary(fm, fc, truth, draws[pick], z_grid[sub])
                            post["sampler"] = "importance"
                            post["ess"] = ess
                            if sub == band_subsets[-1] and truth.name == nuts_truth:
                                post["nuts_check"] = _nuts_check(
                                    rc, fm, stacked, masks[sub], draws[pick], seed + ti,
                                    num_warmup, num_samples, num_chains)
                            run["posteriors"][sub][fm.name] = post
                timing["nuts_s"] += time.perf_counter() - t0
                runs.append(run)
            per_truth[truth.name] = {"runs": runs,
                                     **_summaries(truth.name, runs, masks, names,
                                                  [c.name for c in truth_cards],
                                                  [c.name for c in family_cards], subsets)}
        results = {"config": cfg, "truths": per_truth,
                   "sources": [{"name": s.name, "redshift": s.redshift,
                                "num_events": round(boost * s.num_events),
                                "mu_range": list(ranges[i])} for i, s in enumerate(sources)],
                   "subsets": {k: [sources[i].name for i in np.flatnonzero(v)]
                               for k, v in masks.items()},
                   "interpolants": {"max_nodes": max(d["num_nodes"] for d in interp_info),
                                    "max_error": max(d["max_error"] for d in interp_info),
                                    "unresolved": sum(d["unresolved"] for d in interp_info)},
                   "sources_needed": {t: per_truth[t]["sources_needed"] for t in per_truth}}
        results["wall_s"] = round(time.perf_counter() - t_start, 1)
        results["timing"] = {k: round(v, 1) for k, v in timing.items()}
        record = provenance(list(command) if command is not None else None, cfg)
        figures = {}
        for sub in band_subsets:
            name = f"kappa_bands_{sub}.png"
            kappa_band_figure(out / name, {t: per_truth[t]["runs"][0]["posteriors"][sub]
                                           for t in per_truth}, title=sub)
            figures[sub] = name
        results["figures"] = figures
        write_json(out / "results.json", results)
        write_report(out, reconstruct_markdown(results, record), "Reconstructing κ_*(z)",
                     stem="results")
        write_provenance(out / "provenance.json", record=record)
    return results


def _posterior_summary(fm: Any, fc: Any, truth: Any, draws: np.ndarray, z: np.ndarray
                       ) -> dict[str, Any]:
    """Coefficient intervals, the κ_*(z) band and the truth, from posterior draws (N, P)."""
    import jax.numpy as jnp

    from bayeslag.inference import reconstruct as rc
    from bayeslag.physics import kappa_star

    curves = rc.kappa_curves(fm, draws, z)
    q = np.quantile(curves, [0.025, 0.16, 0.5, 0.84, 0.975], axis=0)
    true_theta = _truth_coefficients(fc, truth, np.linspace(0.05, 4.0, 40))
    coeffs = {}
    for j, p in enumerate(fm.parameters):
        d = draws[:, j]
        ci95 = np.quantile(d, [0.025, 0.975]).tolist()
        coeffs[p] = {"mean": float(d.mean()), "sd": float(d.std()),
                     "ci68": np.quantile(d, [0.16, 0.84]).tolist(), "ci95": ci95}
        if true_theta is not None:
            coeffs[p]["true"] = true_theta[j]
            coeffs[p]["true_inside_ci95"] = bool(ci95[0] <= true_theta[j] <= ci95[1])
    return {"coefficients": coeffs, "true_in_family": true_theta is not None,
            "z": z.tolist(), "band": q.tolist(),
            "true_kappa": np.asarray(kappa_star(jnp.asarray(z), truth)).tolist()}


def _nuts_check(rc: Any, fm: Any, stacked: Any, mask: np.ndarray, is_draws: np.ndarray,
                seed: int, num_warmup: int, num_samples: int, num_chains: int
                ) -> dict[str, Any]:
    """NUTS on the same posterior: means and sds against the importance-sampled ones."""
    t0 = time.perf_counter()
    post = rc.sample_posterior(fm, stacked, mask, rng_key=seed, num_warmup=num_warmup,
                               num_samples=num_samples, num_chains=num_chains)
    nuts = post["draws"].reshape(-1, fm.num_parameters)
    sd = is_draws.std(axis=0)
    return {"num_warmup": num_warmup, "num_samples": num_samples, "num_chains": num_chains,
            "r_hat_max": float(max(post["r_hat"])), "ess_bulk_min": float(min(post["ess_bulk"])),
            "divergences": post["divergences"], "nuts_mean": nuts.mean(axis=0).tolist(),
            "nuts_sd": nuts.std(axis=0).tolist(), "importance_mean": is_draws.mean(0).tolist(),
            "importance_sd": sd.tolist(),
            "max_mean_difference_in_sd": float(np.max(np.abs(nuts.mean(0) - is_draws.mean(0))
                                                      / sd)),
            "wall_s": round(time.perf_counter() - t0, 1)}


def _summaries(truth: str, runs: list[dict[str, Any]], masks: dict[str, np.ndarray],
               names: list[str], cards: list[str], families: list[str],
               subsets: Sequence[int]) -> dict[str, Any]:
    """Per sub-sample: ln B of every model against the truth, and the recovery fraction."""
    out: dict[str, Any] = {"ln_b_vs_truth": {}, "recovery": {}}
    for sub in masks:
        lnz = np.array([[run["evidence"][sub][n]["log_evidence"] for n in names]
                        for run in runs])
        ln_b = lnz - lnz[:, [names.index(truth)]]
        out["ln_b_vs_truth"][sub] = {
            n: {"median": float(np.median(ln_b[:, k])), "min": float(ln_b[:, k].min()),
                "max": float(ln_b[:, k].max()), "values": ln_b[:, k].tolist()}
            for k, n in enumerate(names) if n != truth}
        others = [names.index(c) for c in cards if c != truth]
        won = [bool(np.all(-ln_b[i, others] > LN_B_THRESHOLD)) for i in range(len(runs))]
        out["recovery"][sub] = _binomial(sum(won), len(runs))
        edge = sum(run["evidence"][sub][n]["mode_at_range_edge"] for run in runs for n in names)
        out["recovery"][sub]["modes_at_range_edge"] = int(edge)
        out["recovery"][sub]["unreliable_evidences"] = [
            {"realisation": run["realisation"], "model": n}
            for run in runs for n in names if not run["evidence"][sub][n]["reliable"]]
    needed = None
    for n in subsets:
        if out["recovery"][f"synthetic{n}"]["fraction"] >= RECOVERY_FRACTION:
            needed = n
            break
    out["sources_needed"] = needed
    return out
