"""Evidence with nuisance parameters: bridge, nested and Laplace held against each other (5–20-D).

Cases (JP, λ ~ normal(0, 40²) s/TeV, λ = 0 injected; simulated data of the built-in cards,
``--seed`` for GRB 090510 and ``--seed`` + 1 for Mkn 501; priors centred on the card values as
in ``bench_nuts.py``'s ``NUISANCE_PRIORS``, ``CASES`` below):

* ``grb`` (7-D): GRB 090510 at boost ``--grb-boost`` (default 3: 180 events): λ, spectral
  index, both pulse centres, both widths and the second pulse's amplitude;
* ``mkn`` (6-D): Mkn 501 at standard statistics (``--mkn-boost`` 1: 1491 events): λ, spectral
  index, pulse centre and width, baseline fraction and index;
* ``combined`` (12-D): both sources with both sets of nuisances;
* ``intrinsic`` (14-D): ``combined`` with a per-source intrinsic lag τ_S each (``[intrinsic]``
  mode "per-source", the default normal(0, scale) priors of the model).

For each case: NUTS (:func:`bayeslag.inference.sample`, ``--num-chains`` × (``--num-warmup`` +
``--num-samples``)), bridge sampling from its draws, nested sampling (``--num-live``; slice
steps and points replaced per step at the package defaults), Laplace (from the NUTS draws, with
its second-order series term). Every pair of estimates is compared: |Δ| against NSIG = 4 times
the combined stated error (for Laplace, which has none, its series term |c₂| is added as its
systematic: the size of its leading neglected term) and against 0.2 nat. Wall times are of the
calls in this process, first calls including compilation (recorded separately where a second
call was made); the load average before and after each step is recorded (2 shared cores:
the times are upper bounds).

Usage::

    .venv/bin/python benchmarks/bench_evidence_nuisance.py [--cases grb mkn combined intrinsic]
        [--output benchmarks/results/evidence_nuisance.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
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
from bayeslag.numpyro_models import build_model  # noqa: E402
from bayeslag.priors import parse_priors  # noqa: E402
from bayeslag.simulate import simulate  # noqa: E402

GRB = "grb090510_lat"
MKN = "mkn501_magic2005"
NSIG = 4.0
MAX_NAT = 0.2
LAMBDA_PRIOR = {"dist": "normal", "loc": 0.0, "scale": 40.0}
NUISANCES = {
    GRB: {
        "spectrum.index": {"dist": "normal", "loc": 1.6, "scale": 0.2},
        "template.means": {"dist": "normal", "loc": [0.80, 0.95], "scale": 0.03},
        # ln 0.05 = -2.9957, ln 0.15 = -1.8971: widths within ~20 % of the card's
        "template.sigmas": {"dist": "lognormal", "loc": [-2.9957, -1.8971], "scale": 0.2},
        # ln 0.8 = -0.2231
        "template.amplitudes": {"dist": "lognormal", "loc": -0.2231, "scale": 0.2},
    },
    MKN: {
        "spectrum.index": {"dist": "normal", "loc": 2.4, "scale": 0.2},
        "template.means": {"dist": "normal", "loc": 2004.9, "scale": 50.0},
        "template.sigmas": {"dist": "lognormal", "loc": 5.4004, "scale": 0.2},  # ln 221.51
        "backgrounds.baseline.fraction": {"dist": "beta", "a": 171.0, "b": 29.0},  # mean 0.855
        "backgrounds.baseline.index": {"dist": "normal", "loc": 2.7, "scale": 0.2},
    },
}
CASES = {
    "grb": {"sources": [GRB], "intrinsic": None},
    "mkn": {"sources": [MKN], "intrinsic": None},
    "combined": {"sources": [GRB, MKN], "intrinsic": None},
    "intrinsic": {"sources": [GRB, MKN], "intrinsic": {"mode": "per-source"}},
}


def _timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def compare(results: dict[str, dict]) -> list[dict]:
    """Pairwise differences of the estimates and the two agreement criteria."""
    rows = []
    for a, b in itertools.combinations(results, 2):
        ra, rb = results[a], results[b]
        delta = ra["log_evidence"] - rb["log_evidence"]
        sig = math.hypot(ra["log_evidence_error"] or 0.0, rb["log_evidence_error"] or 0.0)
        syst = sum(abs(r.get("laplace_series_term") or 0.0) for r in (ra, rb))
        allowed = NSIG * sig + syst
        rows.append({"pair": f"{a} - {b}", "delta": delta, "combined_error": sig,
                     "laplace_systematic": syst, "allowed_stated": allowed,
                     "within_stated": abs(delta) <= allowed,
                     "within_0.2_nat": abs(delta) <= MAX_NAT})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=tuple(CASES), default=list(CASES))
    parser.add_argument("--grb-boost", type=float, default=3.0)
    parser.add_argument("--mkn-boost", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--num-warmup", type=int, default=500)
    parser.add_argument("--num-samples", type=int, default=1000)
    parser.add_argument("--num-chains", type=int, default=4)
    parser.add_argument("--num-live", type=int, default=500)
    parser.add_argument("--no-series", action="store_true",
                        help="skip Laplace's second-order series term (saves its compilation)")
    parser.add_argument("--output", type=Path, default=Path(__file__).resolve().parent
                        / "results" / "evidence_nuisance.json")
    args = parser.parse_args(argv)

    machine = {"nproc": os.cpu_count(), "cpu_model": cpu_model(),
               "platform": platform.platform(), "python": sys.version.split()[0],
               "jax": jax.__version__, "numpyro": numpyro.__version__,
               "bayeslag": bayeslag.__version__, "jax_backend": jax.default_backend(),
               "devices": jax.local_device_count(), "load_average_before": load_average()}
    print(json.dumps(machine), flush=True)
    boosts = {GRB: args.grb_boost, MKN: args.mkn_boost}
    seeds = {GRB: args.seed, MKN: args.seed + 1}
    events = {}
    for name in (GRB, MKN):
        b = simulate(seeds[name], name, "JP", 0.0, boost=boosts[name])
        events[name] = EventData(b.time[0], b.energy[0], b.mask[0])
    counts = {n: int(e.mask.sum()) for n, e in events.items()}
    print(f"data: {counts}", flush=True)
    out = {"command": "benchmarks/bench_evidence_nuisance.py " + " ".join(
        sys.argv[1:] if argv is None else argv), "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": machine, "events": counts, "boosts": boosts, "seeds": seeds,
        "lambda_injected": 0.0, "card": "JP", "lambda_prior": LAMBDA_PRIOR,
        "nuisance_priors": NUISANCES, "nsig": NSIG, "max_nat": MAX_NAT,
        "nuts": {"num_warmup": args.num_warmup, "num_samples": args.num_samples,
                 "num_chains": args.num_chains}, "num_live": args.num_live,
        "complete": False, "cases": []}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    chain_method = "parallel" if jax.local_device_count() >= args.num_chains else "sequential"

    for ci, case in enumerate(args.cases):
        spec = CASES[case]
        raw = {"lambda": LAMBDA_PRIOR, "nuisance": {s: NUISANCES[s] for s in spec["sources"]}}
        if spec["intrinsic"] is not None:
            raw["intrinsic"] = spec["intrinsic"]
        model = build_model("JP", spec["sources"], parse_priors(raw, "bench_evidence_nuisance"))
        data = model.data([events[s] for s in spec["sources"]])
        dim = int(sum(1 if s.size is None else s.size for s in model.sites))
        row: dict = {"case": case, "sources": spec["sources"], "dim": dim,
                     "sites": [s.name for s in model.sites],
                     "events": {s: counts[s] for s in spec["sources"]}, "steps": {}}
        out["cases"].append(row)
        print(f"== {case}: {dim} parameters", flush=True)
        results: dict[str, dict] = {}

        def step(name, fn, row=row):
            load0 = load_average()
            value, seconds = _timed(fn)
            row["steps"][name] = {"wall_s": round(seconds, 2), "load_average_before": load0,
                                  "load_average_after": load_average()}
            return value

        dt = step("nuts", lambda m=model, d=data, k=ci: sample(
            m, d, rng_key=100 + k, num_warmup=args.num_warmup, num_samples=args.num_samples,
            num_chains=args.num_chains, chain_method=chain_method))
        row["steps"]["nuts"]["sampling_s"] = round(float(dt.attrs["sampling_wall_time_s"]), 2)
        ss = dt["sample_stats"]
        row["nuts_diverging"] = int(ss["diverging"].values.sum()) if "diverging" in \
            ss.data_vars else None
        b = step("bridge", lambda m=model, d=data, t=dt, k=ci: log_evidence(
            m, d, "bridge", posterior=t, rng_key=200 + k))
        results["bridge"] = {"log_evidence": b.log_evidence,
                             "log_evidence_error": b.log_evidence_error,
                             "iterations": b.details["iterations"],
                             "ess_iteration_draws": b.details["ess_iteration_draws"]}
        print("bridge", json.dumps(results["bridge"]), row["steps"]["bridge"], flush=True)
        lap = step("laplace", lambda m=model, d=data, t=dt: log_evidence(
            m, d, "laplace", posterior=t, laplace_series=not args.no_series))
        results["laplace"] = {"log_evidence": lap.log_evidence, "log_evidence_error": None,
                              "laplace_series_term": lap.details.get("second_order_term"),
                              "log_evidence_second_order":
                                  lap.details.get("log_evidence_second_order"),
                              "newton_iterations": lap.details["iterations"],
                              "newton_decrement": lap.details["newton_decrement"],
                              "time_mode_s": round(lap.details["time_mode_s"], 2),
                              "time_series_s": round(lap.details.get("time_series_s", 0.0), 2),
                              "error_note": lap.details["error_note"]}
        print("laplace", json.dumps(results["laplace"]), row["steps"]["laplace"], flush=True)
        args.output.write_text(json.dumps(out, indent=2) + "\n")
        n = step("nested", lambda m=model, d=data, k=ci: log_evidence(
            m, d, "nested", rng_key=300 + k, num_live=args.num_live))
        results["nested"] = {"log_evidence": n.log_evidence,
                             "log_evidence_error": n.log_evidence_error,
                             "error_sqrt_H_over_n": n.details["error_sqrt_H_over_n"],
                             "information_H": n.details["information_H"],
                             "n_dead": n.details["n_dead"], "num_live": n.details["num_live"],
                             "num_inner_steps": n.details["num_inner_steps"],
                             "num_delete": n.details["num_delete"],
                             "terminated": n.details["terminated"]}
        print("nested", json.dumps(results["nested"]), row["steps"]["nested"], flush=True)
        row["results"] = results
        row["comparisons"] = compare(results)
        row["total_s"] = round(sum(s["wall_s"] for s in row["steps"].values()), 1)
        for c in row["comparisons"]:
            print(f"  {c['pair']:18s} Δ = {c['delta']:+.4f}  allowed {c['allowed_stated']:.4f}"
                  f"  stated {'ok' if c['within_stated'] else 'FAIL'}"
                  f"  0.2 nat {'ok' if c['within_0.2_nat'] else 'FAIL'}", flush=True)
        args.output.write_text(json.dumps(out, indent=2) + "\n")

    out["complete"] = True
    out["load_average_after"] = load_average()
    args.output.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
