"""Benchmark of NUTS (bayeslag.inference.sample) on the combined four-source boosted data set.

One boosted (boost = 10, "fixed" mode) realisation of each of the paper's four source cards
(``bayeslag.study.PAPER_SOURCES`` in sorted order, seeds ``--seed`` + i: the data of the recorded
runs; the data-derived card ``grb090510_lat_data`` is not one of them), simulated with JP and
λ = ``--lag`` (default 0), fitted jointly with JP:

* ``lambda``: λ only, the default prior of ``bayeslag fit`` (uniform on ±4 × the lag that
  moves the highest-energy photons of the most constraining source by one window);
* ``nuisance``: λ plus 12 nuisance parameters (13 dimensions) — every source's spectral index,
  every background fraction, GRB 090510's two pulse centres, GRB 190114C's decay index,
  Mkn 501's pulse centre and width — with priors centred on the card values
  (``NUISANCE_PRIORS``);
* ``hierarchical``: the nuisance case plus source-intrinsic lags τ_S drawn from a population
  per source class (``{"intrinsic": {"mode": "hierarchical"}}``, PHYSICS.md), where the prior
  files accept an ``[intrinsic]`` table.

4 chains × (1000 warm-up + 1000 draws) each (``--num-warmup``, ``--num-samples``,
``--num-chains``). ``numpyro.set_host_device_count`` gives one XLA host device per chain
before JAX starts, so ``--chain-method parallel`` (default) runs the chains with ``jax.pmap``.
Each case is sampled ``--repeats`` times (λ only, default 2; ``--nuisance-repeats``, default
1, for the nuisance case, whose run takes many minutes) with different seeds and the same
shapes: the first call includes the compilation, later ones reuse the compiled chain function.
Compilation is also measured directly (JAX's monitoring events: tracing, lowering and XLA
compilation during the first call), so ``--repeats 1`` still separates it: run ≈ first call −
compile. ESS (bulk and tail, arviz-stats) is that of λ from the last run; ESS/s =
min(bulk, tail) / NUTS time. ``sampling_s`` is the NUTS time (``sampling_wall_time_s`` of the
DataTree), ``run_s`` the whole ``sample()`` call (it adds the per-source log-likelihood of
every draw for the log_likelihood group). The process CPU time is recorded too: on a shared
machine it tells how much of the wall time the process actually computed.

Memory: ``peak_rss_mb`` is the process's peak resident set size (``resource.getrusage``)
after the case; it is a high-water mark over the whole process, so run one case per process to
attribute it. Multi-dimensional cases are preconditioned (``bayeslag.inference.sample``,
``precondition``; ``--no-precondition`` turns it off for comparison), and parallel chains fix
glibc's mmap threshold (``limit_malloc_mmap_threshold``).

Targets (issues 5, 14): λ-only combined fit ≤ 30 s on a 2-core machine after compilation;
nuisance (and hierarchical) fit ≤ 10 minutes wall in all and ≤ 4 GB peak RSS, R̂ ≤ 1.01, bulk
ESS ≥ 400 for every site, no divergences.

Usage::

    .venv/bin/python benchmarks/bench_nuts.py [--cases lambda nuisance]
        [--chain-method parallel] [--output benchmarks/results/nuts.json]
    .venv/bin/python benchmarks/bench_nuts.py --cases nuisance \
        --output benchmarks/results/nuts_nuisance.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

# One XLA host device per chain, before JAX starts (TOOLING.md pitfall 5).
_pre = argparse.ArgumentParser(add_help=False)
_pre.add_argument("--num-chains", type=int, default=4)
_chains = _pre.parse_known_args()[0].num_chains
import numpyro  # noqa: E402

numpyro.set_host_device_count(max(_chains, 1))

import jax  # noqa: E402
import numpy as np  # noqa: E402
from _machine import cpu_model, load_average  # noqa: E402  (benchmarks/ is on sys.path)

import bayeslag  # noqa: E402
from bayeslag.inference import sample, summarize  # noqa: E402
from bayeslag.likelihood import EventData  # noqa: E402
from bayeslag.numpyro_models import build_model, prepared_data  # noqa: E402
from bayeslag.priors import parse_priors  # noqa: E402
from bayeslag.simulate import simulate  # noqa: E402
from bayeslag.study import PAPER_SOURCES  # noqa: E402

#: Nuisance priors of the ``nuisance`` case (prior file layout of bayeslag.priors).
NUISANCE_PRIORS = {
    "nuisance": {
        "grb090510_lat": {
            "spectrum.index": {"dist": "normal", "loc": 1.6, "scale": 0.2},
            "template.means": {"dist": "normal", "loc": [0.80, 0.95], "scale": 0.03},
        },
        "grb190114c_magic": {
            "spectrum.index": {"dist": "normal", "loc": 4.0, "scale": 0.2},
            "template.index": {"dist": "normal", "loc": 1.51, "scale": 0.1},
            "backgrounds.background.fraction": {"dist": "beta", "a": 20.0, "b": 180.0},
        },
        "mkn501_magic2005": {
            "spectrum.index": {"dist": "normal", "loc": 2.4, "scale": 0.2},
            "template.means": {"dist": "normal", "loc": 2004.9, "scale": 50.0},
            "template.sigmas": {"dist": "lognormal", "loc": 5.4004, "scale": 0.2},
            "backgrounds.baseline.fraction": {"dist": "beta", "a": 171.0, "b": 29.0},
        },
        "pks2155_hess2006": {
            "spectrum.index": {"dist": "normal", "loc": 3.4, "scale": 0.2},
            "backgrounds.hadrons.fraction": {"dist": "beta", "a": 6.0, "b": 194.0},
        },
    }
}


#: The ``hierarchical`` case: the nuisance priors plus population-drawn intrinsic lags.
HIERARCHICAL_PRIORS = {**NUISANCE_PRIORS, "intrinsic": {"mode": "hierarchical"}}

CASES = {"lambda": {}, "nuisance": NUISANCE_PRIORS, "hierarchical": HIERARCHICAL_PRIORS}


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system


_COMPILE = {"s": 0.0}


def _on_event(name, duration, **kwargs):
    if name.startswith("/jax/core/compile/"):
        _COMPILE["s"] += duration


jax.monitoring.register_event_duration_secs_listener(_on_event)


def _timed(model, data, seed, args):
    wall0, cpu0 = time.perf_counter(), _cpu_seconds()
    dt = sample(model, data, rng_key=seed, num_warmup=args.num_warmup,
                num_samples=args.num_samples, num_chains=args.num_chains,
                chain_method=args.chain_method, pointwise="source",
                precondition=False if args.no_precondition else None)
    return dt, time.perf_counter() - wall0, _cpu_seconds() - cpu0, float(
        dt.attrs["sampling_wall_time_s"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=tuple(CASES),
                        default=["lambda", "nuisance"])
    parser.add_argument("--num-warmup", type=int, default=1000)
    parser.add_argument("--num-samples", type=int, default=1000)
    parser.add_argument("--num-chains", type=int, default=4)
    parser.add_argument("--chain-method", default="parallel",
                        choices=("parallel", "sequential", "vectorized"))
    parser.add_argument("--boost", type=float, default=10.0)
    parser.add_argument("--lag", type=float, default=0.0, help="injected JP λ [s/TeV]")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--repeats", type=int, default=2,
                        help="calls of the lambda case; the first includes the compilation")
    parser.add_argument("--nuisance-repeats", type=int, default=1,
                        help="calls of the nuisance and hierarchical cases")
    parser.add_argument("--likelihood", default="auto", choices=("auto", "exact",
                                                                 "interpolated"),
                        help="bayeslag.numpyro_models.prepared_data: the μ interpolant of "
                        "each source (auto: where the card parameters and profiles are fixed) "
                        "or the exact likelihood")
    parser.add_argument("--no-precondition", action="store_true",
                        help="sample without the Hessian whitening (for comparison)")
    parser.add_argument("--output", type=Path,
                        default=Path(__file__).resolve().parent / "results" / "nuts.json")
    args = parser.parse_args(argv)

    machine = {
        "nproc": os.cpu_count(), "cpu_model": cpu_model(), "platform": platform.platform(),
        "python": sys.version.split()[0], "jax": jax.__version__,
        "numpyro": numpyro.__version__, "bayeslag": bayeslag.__version__,
        "jax_backend": jax.default_backend(), "devices": jax.local_device_count(),
        "load_average_before": load_average(),
    }
    print(f"machine: {machine['nproc']} CPUs ({machine['cpu_model']}), jax {machine['jax']} "
          f"{machine['jax_backend']} with {machine['devices']} devices, load average "
          f"{machine['load_average_before']}", flush=True)

    names = sorted(PAPER_SOURCES)
    events = []
    for i, name in enumerate(names):
        batch = simulate(args.seed + i, name, "JP", args.lag, boost=args.boost)
        events.append(EventData(batch.time[0], batch.energy[0], batch.mask[0]))
    counts = {n: int(e.mask.sum()) for n, e in zip(names, events, strict=True)}
    print(f"data: {counts} ({sum(counts.values())} events), JP lag {args.lag:g} s/TeV",
          flush=True)

    results = []
    for case in args.cases:
        load_before = load_average()
        priors = parse_priors(CASES[case], "bench_nuts.py")
        model = build_model("JP", names, priors)
        t0 = time.perf_counter()
        data, interp_info = prepared_data(model, model.data(events), args.likelihood)
        interpolant_s = time.perf_counter() - t0  # with the compilation of its scans
        t0 = time.perf_counter()
        prepared_data(model, model.data(events), args.likelihood)
        interpolant_warm_s = time.perf_counter() - t0
        repeats = max(args.repeats if case == "lambda" else args.nuisance_repeats, 1)
        _COMPILE["s"] = 0.0
        first = _timed(model, data, args.seed, args)
        compile_measured = _COMPILE["s"]
        last = first
        for k in range(1, repeats):
            last = _timed(model, data, args.seed + k, args)
        dt, wall, cpu, sampling = last
        if repeats == 1:  # the NUTS time of the first call, less its compilation
            sampling = sampling - compile_measured
            wall = wall - compile_measured
        summary = summarize(dt)
        ess = min(summary["ess_bulk"]["lam"], summary["ess_tail"]["lam"])
        ess_all = min(min(summary["ess_bulk"].values()), min(summary["ess_tail"].values()))
        steps = dt["sample_stats"]["n_steps"].values
        at_max = dt["sample_stats"]["reached_max_treedepth"].values
        row = {
            "case": case,
            "likelihood": "exact" if interp_info is None else "interpolated",
            "interpolant_s": round(interpolant_s, 3),
            "interpolant_warm_s": round(interpolant_warm_s, 3),
            "interpolant": interp_info,
            "precondition": json.loads(dt.attrs["sampler"]).get("precondition"),
            "num_sampled_dims": sum(1 if s.size is None else s.size for s in model.sites),
            "sites": list(summary["r_hat"]),
            "repeats": repeats,
            "first_call_s": round(first[1], 2), "run_s": round(wall, 2),
            "sampling_s": round(sampling, 2),
            "compile_s": round(first[1] - wall, 2) if repeats > 1 else None,
            "compile_measured_s": round(compile_measured, 2),
            "run_cpu_s": round(cpu, 2) if repeats > 1 else None,
            "first_call_cpu_s": round(first[2], 2),
            "ess_bulk_lambda": round(summary["ess_bulk"]["lam"], 1),
            "ess_tail_lambda": round(summary["ess_tail"]["lam"], 1),
            "ess_per_s_lambda": round(ess / sampling, 1),
            "ess_min_all": round(ess_all, 1),
            "ess_bulk_min": round(min(summary["ess_bulk"].values()), 1),
            "ess_bulk": {k: round(v, 1) for k, v in summary["ess_bulk"].items()},
            "r_hat": {k: round(v, 4) for k, v in summary["r_hat"].items()},
            "ess_per_s_min_all": round(ess_all / sampling, 1),
            "r_hat_max": round(max(summary["r_hat"].values()), 4),
            "divergences": summary["divergences"],
            "mean_leapfrog_steps": round(float(np.mean(steps)), 2),
            "draws_at_max_tree_depth": int(np.sum(at_max)),
            "peak_rss_mb": round(_peak_rss_mb(), 1),
            "load_average_before": load_before,
            "diagnostics_ok": summary["diagnostics_ok"],
            "lambda_mean": summary["lambda_mean"], "lambda_ci95": summary["lambda_ci95"],
            "load_average_after": load_average(),
        }
        results.append(row)
        print(json.dumps(row), flush=True)

    record = {
        "command": "benchmarks/bench_nuts.py " + " ".join(sys.argv[1:] if argv is None
                                                          else argv),
        "model": "JP", "sources": names, "events": counts, "boost": args.boost,
        "lag": args.lag, "seed": args.seed, "num_warmup": args.num_warmup,
        "num_samples": args.num_samples, "num_chains": args.num_chains,
        "chain_method": args.chain_method, "repeats": args.repeats,
        "likelihood": args.likelihood,
        "nuisance_repeats": args.nuisance_repeats, "machine": machine, "results": results,
        "nuisance_priors": NUISANCE_PRIORS,
        "priors": {case: CASES[case] for case in args.cases},
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
