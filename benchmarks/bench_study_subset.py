"""NUTS and nested sampling on a documented subset of a finished study, against its quadrature.

The study (``bayeslag reproduce``) computes every posterior by exact quadrature on Hermite
interpolants of per-source likelihood grids. This script takes the first ``--realizations``
realisations of one data set of a finished study directory, re-simulates exactly those events
(``bayeslag.study.chunk_events``: the chunk seeds are stored in the configuration), and runs on
each, with the same card and the same uniform prior:

* NUTS (``bayeslag.inference.sample``, 4 chains × (1000 + 1000)) on the exact likelihood:
  the 5 % and 95 % posterior quantiles of λ against the study's ``post_lower95`` /
  ``post_upper95``, in units of the quantiles' Monte Carlo standard errors (arviz-stats);
* nested sampling (``bayeslag.evidence``, blackjax nss, ``--num-live`` live points): ln Z
  against the study's ``log_evidence`` in units of the stated error;
* the exact quadrature of ``bayeslag.evidence`` (no interpolation) as the third number.

Defaults: GRB 090510, standard statistics, no lag, JP and DSR2 (the subset the README cites;
nested sampling on the boosted four-source combination is too slow for a study, see
benchmarks/README.md). Writes JSON to ``--output``.

Usage::

    .venv/bin/python benchmarks/bench_study_subset.py --study results-dir/study \
        [--source grb090510_lat] [--statistics standard] [--models JP DSR2] \
        [--realizations 3] [--output benchmarks/results/study_subset.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpyro

numpyro.set_host_device_count(4)

import arviz_stats as azs  # noqa: E402
import jax  # noqa: E402
import numpy as np  # noqa: E402

import bayeslag  # noqa: E402
from bayeslag._internal.jsonio import provenance  # noqa: E402
from bayeslag.evidence import log_evidence  # noqa: E402
from bayeslag.inference import sample  # noqa: E402
from bayeslag.likelihood import EventData  # noqa: E402
from bayeslag.numpyro_models import build_model  # noqa: E402
from bayeslag.priors import Prior, PriorConfig  # noqa: E402
from bayeslag.study import StudyConfig, chunk_specs  # noqa: E402
from bayeslag.study.specs import grid_key, prior_half_width  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", type=Path, required=True)
    p.add_argument("--source", default="grb090510_lat")
    p.add_argument("--statistics", default="standard")
    p.add_argument("--injection", default="none")
    p.add_argument("--models", nargs="+", default=["JP", "DSR2"])
    p.add_argument("--realizations", type=int, default=3)
    p.add_argument("--num-live", type=int, default=500)
    p.add_argument("--no-nested", action="store_true")
    p.add_argument("--output", type=Path, default=Path("benchmarks/results/study_subset.json"))
    args = p.parse_args(argv)

    config = StudyConfig.from_dict(json.loads((args.study / "config.json").read_text()))
    per = np.load(args.study.parent / "tables" / "study_per_realization.npz")
    grid_specs, _ = chunk_specs(config)
    wanted = grid_key(args.statistics, args.injection, args.source, 0)
    spec = next(s for s in grid_specs if s["key"] == wanted)
    from bayeslag.study import chunk_events

    batch = chunk_events(spec)
    rows = []
    for model_name in args.models:
        w = prior_half_width(config, model_name, [args.source])
        prior = PriorConfig(lam=Prior("uniform", {"low": -w, "high": w}, key="lambda"))
        model = build_model(model_name, [args.source], prior, cosmo=config.cosmology)
        key = f"{args.injection}/{args.statistics}/{args.source}/{model_name}"
        for i in range(args.realizations):
            ev = EventData(batch.time[i], batch.energy[i], batch.mask[i])
            data = model.data([ev])
            row = {"model": model_name, "realization": i, "prior_half_width": w,
                   "study_post_lower95": float(per[f"{key}/post_lower95"][i]),
                   "study_post_upper95": float(per[f"{key}/post_upper95"][i]),
                   "study_log_evidence": float(per[f"{key}/log_evidence"][i])}
            t0 = time.perf_counter()
            dt = sample(model, data, rng_key=100 + i, num_warmup=1000, num_samples=1000,
                        num_chains=4, pointwise="source")
            row["nuts_s"] = time.perf_counter() - t0
            lam = dt.posterior.lam
            for q, name in ((0.05, "lower95"), (0.95, "upper95")):
                v = float(np.quantile(lam.values, q))
                se = float(azs.mcse(lam, method="quantile", prob=q).values)
                row[f"nuts_post_{name}"] = v
                row[f"nuts_post_{name}_mcse"] = se
                row[f"nuts_post_{name}_z"] = (v - row[f"study_post_{name}"]) / se
            t0 = time.perf_counter()
            quad = log_evidence(model, data, "quadrature")
            row["quadrature_exact_log_evidence"] = quad.log_evidence
            row["quadrature_exact_s"] = time.perf_counter() - t0
            row["study_minus_exact_log_evidence"] = row["study_log_evidence"] - quad.log_evidence
            if not args.no_nested:
                t0 = time.perf_counter()
                nest = log_evidence(model, data, "nested", rng_key=200 + i,
                                    num_live=args.num_live)
                row["nested_log_evidence"] = nest.log_evidence
                row["nested_error"] = nest.log_evidence_error
                row["nested_s"] = time.perf_counter() - t0
                row["nested_z"] = (nest.log_evidence - quad.log_evidence) / \
                    nest.log_evidence_error
            rows.append(row)
            print(json.dumps(row), flush=True)
    out = {"rows": rows, "study": str(args.study), "study_hash": config.hash,
           "machine": {"cpus": os.cpu_count(), "load_average": list(os.getloadavg()),
                       "jax": jax.__version__, "bayeslag": bayeslag.__version__},
           "provenance": provenance(["python", *sys.argv], vars(args) | {
               "study": str(args.study), "output": str(args.output)})}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=1, default=str) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
