"""Benchmark of the evidence estimators (bayeslag.evidence) on the boosted four-source set.

One boosted (boost = 10, "fixed" mode) realisation of each built-in source card, simulated with
JP and λ = ``--lag`` (default 0), as in ``bench_nuts.py`` (same seeds: ``--seed`` + i for
source i). Cases:

* ``lambda``: λ only, the default prior of ``bayeslag fit``. Quadrature for each card of
  ``--cards`` (default the paper's six: time per card after compilation, best of
  ``--repeats`` calls); bridge sampling for JP from one NUTS run (4 chains × 1000 + 1000,
  parallel chains), timed beyond the NUTS run; nested sampling for JP (``--num-live``).
* ``nuisance``: λ and two nuisance parameters (GRB 090510's spectral index and GRB 190114C's
  decay index, normal priors centred on the card values, ``NUISANCE_PRIORS``). Quadrature
  does not apply (3 dimensions); bridge and nested as above.

Targets (issue 6): quadrature ≤ 0.1 s per card, bridge ≤ 2 s beyond the NUTS run, nested
≤ 60 s. Compilation is reported separately (first call − warm call). The load average before
and after each step is recorded: on a shared machine the wall times are upper bounds.

Usage::

    .venv/bin/python benchmarks/bench_evidence.py [--cases lambda nuisance]
        [--methods quadrature bridge nested] [--output benchmarks/results/evidence.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

_pre = argparse.ArgumentParser(add_help=False)
_pre.add_argument("--num-chains", type=int, default=4)
_chains = _pre.parse_known_args()[0].num_chains
import numpyro  # noqa: E402

numpyro.set_host_device_count(max(_chains, 1))

import jax  # noqa: E402
from _machine import cpu_model, load_average  # noqa: E402  (benchmarks/ is on sys.path)

import bayeslag  # noqa: E402
from bayeslag.evidence import log_evidence  # noqa: E402
from bayeslag.inference import sample  # noqa: E402
from bayeslag.likelihood import EventData  # noqa: E402
from bayeslag.numpyro_models import build_model, prepared_data  # noqa: E402
from bayeslag.priors import parse_priors  # noqa: E402
from bayeslag.simulate import simulate  # noqa: E402
from bayeslag.study import PAPER_SOURCES  # noqa: E402

PAPER_CARDS = ["JP", "SpaM", "RekaP", "CInd", "DSR1", "DSR2"]
NUISANCE_PRIORS = {
    "nuisance": {
        "grb090510_lat": {"spectrum.index": {"dist": "normal", "loc": 1.6, "scale": 0.2}},
        "grb190114c_magic": {"template.index": {"dist": "normal", "loc": 1.51, "scale": 0.1}},
    }
}


def _timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=("lambda", "nuisance"),
                        default=["lambda", "nuisance"])
    parser.add_argument("--methods", nargs="+", choices=("quadrature", "bridge", "nested"),
                        default=["quadrature", "bridge", "nested"])
    parser.add_argument("--cards", nargs="+", default=PAPER_CARDS)
    parser.add_argument("--boost", type=float, default=10.0)
    parser.add_argument("--lag", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--num-warmup", type=int, default=1000)
    parser.add_argument("--num-samples", type=int, default=1000)
    parser.add_argument("--num-chains", type=int, default=4)
    parser.add_argument("--num-live", type=int, default=500)
    parser.add_argument("--num-proposal", type=int, default=None,
                        help="bridge proposal draws (default: as many as iteration draws)")
    parser.add_argument("--likelihood", default="auto",
                        choices=("auto", "exact", "interpolated"),
                        help="bayeslag.numpyro_models.prepared_data: the μ interpolant of "
                        "each source (auto: where the card parameters and profiles are fixed) "
                        "or the exact likelihood")
    parser.add_argument("--output", type=Path,
                        default=Path(__file__).resolve().parent / "results" / "evidence.json")
    args = parser.parse_args(argv)

    machine = {"nproc": os.cpu_count(), "cpu_model": cpu_model(),
               "platform": platform.platform(), "python": sys.version.split()[0],
               "jax": jax.__version__, "numpyro": numpyro.__version__,
               "bayeslag": bayeslag.__version__, "jax_backend": jax.default_backend(),
               "devices": jax.local_device_count(), "load_average_before": load_average()}
    print(json.dumps(machine), flush=True)
    names = sorted(PAPER_SOURCES)  # the four paper cards (not the 63-pulse data card)
    events = []
    for i, name in enumerate(names):
        b = simulate(args.seed + i, name, "JP", args.lag, boost=args.boost)
        events.append(EventData(b.time[0], b.energy[0], b.mask[0]))
    counts = {n: int(e.mask.sum()) for n, e in zip(names, events, strict=True)}
    print(f"data: {counts}", flush=True)

    rows = []
    out = {"command": "benchmarks/bench_evidence.py " + " ".join(
        sys.argv[1:] if argv is None else argv), "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": machine, "sources": names, "events": counts, "boost": args.boost,
        "lag": args.lag, "seed": args.seed, "nuisance_priors": NUISANCE_PRIORS,
        "likelihood": args.likelihood,
        "targets": {"quadrature_s_per_card": 0.02, "bridge_s_beyond_nuts": 2.0,
                    "nested_s": 20.0}, "complete": False, "results": rows}
    args.output.parent.mkdir(parents=True, exist_ok=True)

    def record(row):
        row["load_average_after"] = load_average()
        rows.append(row)
        print(json.dumps(row), flush=True)
        args.output.write_text(json.dumps(out, indent=2) + "\n")  # after every step

    for case in args.cases:
        priors = parse_priors(NUISANCE_PRIORS if case == "nuisance" else {}, "bench_evidence")
        if case == "lambda" and "quadrature" in args.methods:
            for card in args.cards:
                model = build_model(card, names, priors)
                t0 = time.perf_counter()
                data, info = prepared_data(model, model.data(events), args.likelihood)
                t_interp = time.perf_counter() - t0
                load0 = load_average()
                first, t_first = _timed(log_evidence, model, data)
                warm = [_timed(log_evidence, model, data)[1]
                        for _ in range(max(args.repeats, 1))]
                record({"case": case, "method": "quadrature", "card": card,
                        "likelihood": "exact" if info is None else "interpolated",
                        "interpolant_s": round(t_interp, 3),
                        "log_evidence": first.log_evidence,
                        "log_evidence_error": first.log_evidence_error,
                        "converged": first.details["converged"],
                        "n_evaluations": first.details["n_evaluations"],
                        "levels": first.details["levels"],
                        "first_call_s": round(t_first, 3), "warm_s": [round(w, 3) for w in warm],
                        "best_s": round(min(warm), 3),
                        "compile_s": round(t_first - min(warm), 2),
                        "load_average_before": load0})
        model = build_model("JP", names, priors)
        t0 = time.perf_counter()
        data, info = prepared_data(model, model.data(events), args.likelihood)
        t_interp = time.perf_counter() - t0
        kind = "exact" if info is None else "interpolated"
        if "bridge" in args.methods:
            load0 = load_average()
            dt, t_nuts = _timed(
                sample, model, data, rng_key=args.seed, num_warmup=args.num_warmup,
                num_samples=args.num_samples, num_chains=args.num_chains,
                chain_method="parallel" if jax.local_device_count() >= args.num_chains
                else "sequential", pointwise="source")
            first, t_first = _timed(log_evidence, model, data, "bridge", posterior=dt,
                                    rng_key=1, num_proposal=args.num_proposal)
            warm = [_timed(log_evidence, model, data, "bridge", posterior=dt, rng_key=2 + k,
                           num_proposal=args.num_proposal)[1]
                    for k in range(max(args.repeats - 1, 1))]
            record({"case": case, "method": "bridge", "card": "JP", "likelihood": kind,
                    "interpolant_s": round(t_interp, 3),
                    "log_evidence": first.log_evidence,
                    "log_evidence_error": first.log_evidence_error,
                    "iterations": first.details["iterations"],
                    "n_proposal": first.details["n_proposal"],
                    "n_potential_evaluations": first.details["n_potential_evaluations"],
                    "nuts_s_including_compile": round(t_nuts, 2),
                    "nuts_sampling_s": round(float(dt.attrs["sampling_wall_time_s"]), 2),
                    "first_call_s": round(t_first, 3), "warm_s": [round(w, 3) for w in warm],
                    "best_s_beyond_nuts": round(min(warm), 3),
                    "load_average_before": load0})
        if "nested" in args.methods:
            load0 = load_average()
            first, t_first = _timed(log_evidence, model, data, "nested", rng_key=1,
                                    num_live=args.num_live)
            second, t_second = _timed(log_evidence, model, data, "nested", rng_key=2,
                                      num_live=args.num_live)
            record({"case": case, "method": "nested", "card": "JP", "likelihood": kind,
                    "interpolant_s": round(t_interp, 3),
                    "log_evidence": [first.log_evidence, second.log_evidence],
                    "log_evidence_error": [first.log_evidence_error,
                                           second.log_evidence_error],
                    "num_live": args.num_live, "n_dead": first.details["n_dead"],
                    "information_H": first.details["information_H"],
                    "first_call_s": round(t_first, 2), "warm_s": round(t_second, 2),
                    "load_average_before": load0})

    out["complete"] = True
    args.output.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
