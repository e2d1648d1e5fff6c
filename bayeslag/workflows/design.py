"""The ``bayeslag design`` workflow: expected discrimination if a candidate source were added.

One folder, written atomically (:func:`bayeslag._internal.outputs.output_folder`):
``design.json`` (per candidate and ordered pair of cards: ln B and the likelihood-ratio
significance on the Asimov data set of the expected likelihood curves (``asimov``), the Fisher
parabola's values with their spread over Gaussian realisations (``fisher``) and, with
``realizations`` > 0, the same from simulated realisations (``simulated``); the redshift scan
and the redshift sampling, both on the Fisher path), ``scan.csv``,
``fig_design_scan.png|pdf``, ``report.md``, ``report.html`` and ``provenance.json``.
The library half is :mod:`bayeslag.study.design`.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.jsonio import atomic_write_text, provenance, write_json
from bayeslag._internal.outputs import output_folder
from bayeslag.physics import DEFAULT_COSMOLOGY, Cosmology
from bayeslag.sources import SourceCard
from bayeslag.study.design import (
    Candidate,
    asimov_discrimination,
    card_kappas,
    fisher_discrimination,
    ordered_pairs,
    redshift_sampling,
    simulated_discrimination,
    source_infos,
    summarise,
)

__all__ = ["DEFAULT_SCAN_Z", "run_design"]

#: Redshifts of the scan of one added source (the issue's 0.03 ≤ z ≤ 4), log-spaced.
DEFAULT_SCAN_Z = tuple(float(f"{z:.3g}") for z in np.geomspace(0.03, 4.0, 16))


def _pair_key(pair: tuple[str, str]) -> str:
    return f"{pair[0]}|{pair[1]}"


def _fisher_block(res: dict[str, Any]) -> dict[str, Any]:
    return {_pair_key(p): {"asimov": v["asimov"], "toys": v["toys"]}
            for p, v in res["pairs"].items()}


def run_design(observed: Sequence[SourceCard], candidates: Sequence[Candidate],
               models: Sequence[str], *, out_dir: str | Path, lam: float,
               observed_boost: float = 1.0, realizations: int = 0, prior: str | float = "default",
               seed: int = 0, num_toys: int = 2000, scan: str | None = None,
               scan_z: Sequence[float] = DEFAULT_SCAN_Z, sampling_events: int | None = None,
               sampling_sources: Sequence[int] = (1, 2, 3, 4),
               cosmo: Cosmology = DEFAULT_COSMOLOGY, command: Sequence[str] | None = None,
               overwrite: bool = False, progress: Any = None) -> dict[str, Any]:
    """Compute the design of the candidates and write the folder ``out_dir``.

    Parameters
    ----------
    observed : source cards already observed (each with ``observed_boost`` × its events)
    candidates : the candidates (cards at their redshift and number of events)
    models : λ-only cards (the paper's six by default in the CLI)
    lam : the injected λ [s TeV^-I] under each true card
    realizations : simulated realisations per true card (0: none)
    prior : ``"default"`` (the study's) or a half-width [s TeV^-I]
    num_toys : Gaussian realisations of the Fisher path's spread
    scan : the candidate whose card is moved over ``scan_z`` (default the first)
    sampling_events : total events of the redshift sampling (default the scan candidate's)
    sampling_sources : the numbers K of sources sharing them
    command : the command line for ``provenance.json``

    Returns
    -------
    dict: what ``design.json`` holds.
    """
    t0 = time.perf_counter()
    if not candidates:
        raise ValueError("no candidates")
    names = [c.name for c in candidates]
    scan_c = candidates[0] if scan is None else next((c for c in candidates if c.name == scan),
                                                      None)
    if scan_c is None:
        raise ValueError(f"scan candidate {scan!r} is not among the candidates: "
                         f"{', '.join(names)}")
    n_sampling = int(sampling_events if sampling_events is not None else
                     scan_c.card.num_events)
    config = {"observed": [s.name for s in observed],
              "observed_paths": [s.path for s in observed],
              "observed_boost": observed_boost,
              "candidates": [{"name": c.name, "card": c.base, "redshift": c.card.redshift,
                              "num_events": c.card.num_events} for c in candidates],
              "models": list(models), "lambda": lam, "realizations": realizations,
              "prior": prior, "seed": seed, "num_toys": num_toys, "scan": scan_c.name,
              "scan_z": [float(z) for z in scan_z], "sampling_events": n_sampling,
              "sampling_sources": [int(k) for k in sampling_sources],
              "H0": cosmo.H0, "Om0": cosmo.Om0}
    obs = [dataclasses.replace(s, num_events=max(1, round(observed_boost * s.num_events)))
           for s in observed]

    def note(text: str) -> None:
        if progress is not None:
            progress(text)

    with output_folder(out_dir, kind="design", config=config, overwrite=overwrite) as out:
        from bayeslag.report.design import design_markdown, design_scan_figure
        from bayeslag.report.html import write_report

        result: dict[str, Any] = {"config": config, "groups": {}}
        # Fisher path: per-event informations of every source at every card's injected μ
        cand_cards = [c.card for c in candidates]
        kap_obs, order = card_kappas(models, obs, cosmo) if obs else (None, None)
        kap_c, order = card_kappas(models, cand_cards, cosmo)
        note("Fisher information of the sources")
        if obs:
            info_obs, rel_obs = source_infos(obs, lam * kap_obs, order)
        else:
            info_obs, rel_obs = np.zeros((len(models), 0)), np.zeros(0)
        info_c, rel_c = source_infos(cand_cards, lam * kap_c, order)
        result["fisher_quadrature_rel_change"] = {
            s.name: float(r) for s, r in zip([*obs, *cand_cards], [*rel_obs, *rel_c],
                                             strict=True)}
        base = fisher_discrimination(obs, models, lam, prior=prior, num_toys=num_toys,
                                     seed=seed, cosmo=cosmo, infos=info_obs) if obs else None
        if base is not None:
            result["groups"]["observed"] = {"fisher": _fisher_block(base)}
        for j, c in enumerate(candidates):
            res = fisher_discrimination(
                [*obs, c.card], models, lam, prior=prior, num_toys=num_toys, seed=seed,
                cosmo=cosmo, infos=np.concatenate([info_obs, info_c[:, j:j + 1]], axis=1))
            result["groups"][c.name] = {"fisher": _fisher_block(res),
                                        "redshift": c.card.redshift,
                                        "num_events": c.card.num_events}
        # Asimov path with the expected likelihood curves (non-quadratic)
        note("Asimov curves")
        curves = asimov_discrimination(obs, candidates, models, lam, prior=prior, cosmo=cosmo,
                                       progress=note)
        for g, pairs in curves.items():
            result["groups"][g]["asimov"] = {_pair_key(p): v for p, v in pairs.items()}
        # simulated path
        if realizations > 0:
            sim = simulated_discrimination(observed, candidates, models, lam,
                                           observed_boost=observed_boost,
                                           realizations=realizations, seed=seed, prior=prior,
                                           cosmo=cosmo, progress=note)
            for g, pairs in sim.items():
                result["groups"][g]["simulated"] = {
                    _pair_key(p): {k: summarise(v) for k, v in q.items()}
                    for p, q in pairs.items()}
        # the scan: the scan candidate's card at every redshift, added to the observed ones
        note("scan over redshift")
        rows = []
        z_arr = np.asarray(scan_z, dtype=np.float64)
        sampling = redshift_sampling(scan_c.card, models, lam, z_arr, n_sampling,
                                     sampling_sources, cosmo=cosmo)
        infos = sampling.pop("infos")  # (M, G): per event, the template at each card's μ(z)
        for g, z in enumerate(z_arr):
            card = dataclasses.replace(scan_c.card, redshift=float(z))
            full = np.concatenate([info_obs, infos[:, g:g + 1]], axis=1)
            res = fisher_discrimination([*obs, card], models, lam, prior=prior, num_toys=2,
                                        seed=seed, cosmo=cosmo, infos=full)
            for p, v in res["pairs"].items():
                rows.append({"redshift": float(z), "true": p[0], "alternative": p[1],
                             **{k: v["asimov"][k] for k in ("delta", "significance",
                                                            "log_bayes_factor")}})
        baseline = ({_pair_key(p): v["asimov"] for p, v in base["pairs"].items()}
                    if base is not None else None)
        result["scan"] = {"candidate": scan_c.name, "num_events": scan_c.card.num_events,
                          "redshifts": z_arr.tolist(), "rows": rows,
                          "observed_only": baseline}
        # where in z each pair is easiest to separate
        best = {}
        for p in ordered_pairs(list(models)):
            sig = [r["significance"] for r in rows if (r["true"], r["alternative"]) == p]
            k = int(np.argmax(sig))
            best[_pair_key(p)] = {"redshift": float(z_arr[k]), "significance": float(sig[k])}
        result["scan"]["best_redshift"] = best
        result["sampling"] = sampling
        result["wall_s"] = round(time.perf_counter() - t0, 1)
        record = provenance(list(command) if command is not None else None, config)
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(out / "scan.csv", buf.getvalue())
        design_scan_figure(result, out / "fig_design_scan")
        write_report(out, design_markdown(result, record), "bayeslag design")  # .md and .html
        write_json(out / "design.json", result)
        write_json(out / "provenance.json", record)
    return result
