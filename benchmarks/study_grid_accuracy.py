"""Interpolation error of the study's stage-1 μ grids against the exact likelihood.

For each source, boosted, at λ = 0 and at the injected JP Planck lag, a few realisations of the
study's own grid chunks (:func:`bayeslag.study.grid_chunk`, the same specifications, seeds and
code as ``bayeslag reproduce``) are compared with the exact L_S(μ) = −2 ln L_S
(:func:`bayeslag.likelihood.profile_function`): the exact L on 2001 uniform nodes over the
whole span locates the region L < L_min + 60 (the posterior's e^-30 region of the
quadrature), 2001 more uniform nodes over that region give the reference, and the error is
the largest |H_S − L_S| there, H_S the study's cubic Hermite interpolant; also the largest
inside L < L_min + 4 (what the 3.84 limits see) and the largest weighted by the posterior
density, |H_S − L_S| exp(−(L_S − L_S,min)/2) (what the quantiles and ln Z see). Also printed:
the grid points per realisation and the stage-1 seconds (warm, second call).

Usage::

    .venv/bin/python benchmarks/study_grid_accuracy.py [--realizations 3] [--grid-points N]
        [--json results/study_grid_accuracy.json]

``--grid-points N``: the one-stage sinh grid of N points (``StudyConfig.grid_points``) instead
of the default two-stage grids, for comparison.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _machine import cpu_model, load_average

from bayeslag._internal.config import require_x64
from bayeslag._internal.rootfind import hermite_interpolant
from bayeslag.frequentist import mu_range
from bayeslag.likelihood import EventData, profile_function
from bayeslag.sources import load_source
from bayeslag.study import StudyConfig, chunk_events, grid_chunk
from bayeslag.study.config import MU_SPAN, PAPER_SOURCES
from bayeslag.study.specs import grid_chunk_specs


def _exact_fn(source: str, order: int):
    model = load_source(source).model()

    @jax.jit
    def f(data, xs):
        return jax.lax.map(lambda x: profile_function(data, model, order)(x), xs,
                           batch_size=128)
    return f


def measure(source: str, injection: str, realizations: int, grid_points: int | None) -> dict:
    cfg = StudyConfig(realizations=realizations, chunk_size=realizations, sources=(source,),
                      statistics=("boosted",) if injection == "none" else (),
                      injected_statistics=("boosted",) if injection == "injected" else (),
                      grid_points=grid_points)
    spec = grid_chunk_specs(cfg)[0]
    grid_chunk(spec)  # compile
    t0 = time.perf_counter()
    res = grid_chunk(spec)
    seconds = time.perf_counter() - t0
    events = chunk_events(spec)
    exact = _exact_fn(source, cfg.order)
    span = MU_SPAN * mu_range(load_source(source), cfg.order)
    errors = []
    for r in range(spec["num_kept"]):
        data = EventData(*(a[r] for a in events))
        x = np.linspace(-span, span, 2001)
        f = np.asarray(exact(data, jnp.asarray(x)))
        keep = np.nonzero(f < np.nanmin(f) + 60.0)[0]
        lo, hi = x[max(keep[0] - 1, 0)], x[min(keep[-1] + 1, x.size - 1)]
        x = np.linspace(lo, hi, 2001)
        f = np.asarray(exact(data, jnp.asarray(x)))
        h = hermite_interpolant(jnp.asarray(res["grid"]), jnp.asarray(res["values"][r]),
                                jnp.asarray(res["derivatives"][r]))
        hv = np.asarray(jax.vmap(h)(jnp.asarray(x)))
        dl = f - np.nanmin(f)
        err = np.abs(hv - f)
        errors.append([float(np.max(err[dl < 60.0])), float(np.max(err[dl < 4.0])),
                       float(np.max((err * np.exp(-0.5 * dl))[dl < 60.0]))])
    e = np.max(np.asarray(errors), axis=0)
    return {"source": source, "injection": injection, "points": int(res["grid"].shape[0]),
            "max_error_60": e[0], "max_error_4": e[1], "max_weighted_error": e[2],
            "errors_60_4_weighted": errors, "stage1_seconds_warm": seconds,
            "realizations": spec["num_kept"]}


def main(argv: list[str] | None = None) -> int:
    require_x64()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realizations", type=int, default=3)
    parser.add_argument("--grid-points", type=int, default=None)
    parser.add_argument("--sources", default=",".join(PAPER_SOURCES))
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    rows = []
    for s in args.sources.split(","):
        for inj in ("none", "injected"):
            row = measure(s, inj, args.realizations, args.grid_points)
            rows.append(row)
            print(f"{s:18s} {inj:9s} points {row['points']:4d}  max |H - L| "
                  f"{row['max_error_60']:.1e} (L < L_min + 60), {row['max_error_4']:.1e} "
                  f"(+ 4), weighted {row['max_weighted_error']:.1e}  stage 1 "
                  f"{row['stage1_seconds_warm']:.2f} s "
                  f"({row['realizations']} realisations)", flush=True)
    if args.json:
        doc = {"command": "benchmarks/study_grid_accuracy.py "
               + " ".join(sys.argv[1:] if argv is None else argv),
               "grid_points": args.grid_points, "rows": rows,
               "machine": {"cpu": cpu_model(), "cores": os.cpu_count(),
                           "load_average": load_average()}}
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
