"""Benchmark of bayeslag.simulate: 1000 boosted realisations of every source card.

For each built-in source card: ``simulate(seed, card, "JP", λ_P, boost=10,
num_realizations=1000)`` with λ_P = 34.6 s/TeV (Λ = E_P, H0 = 73). The first call includes
the compilation; the run time is the best of ``--repeats`` further calls with other seeds (same
shapes, so the compiled kernel is reused); compile ≈ first − run. Target (issue): all four
cards together under 30 s of run time on the 2-core CPU machine.

Usage::

    .venv/bin/python benchmarks/bench_simulate.py [--realizations 1000] [--boost 10]
        [--repeats 2] [--output benchmarks/results/simulate.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np
from _machine import cpu_model, load_average

import bayeslag
from bayeslag import simulate as sim
from bayeslag.physics import lambda_planck
from bayeslag.sources import available_sources, load_source


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realizations", type=int, default=1000)
    parser.add_argument("--boost", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--model", default="JP")
    parser.add_argument("--output", type=Path,
                        default=Path(__file__).resolve().parent / "results" / "simulate.json")
    args = parser.parse_args(argv)

    lam = lambda_planck(1)
    machine = {
        "nproc": os.cpu_count(),
        "cpu_model": cpu_model(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "numpy": np.__version__,
        "bayeslag": bayeslag.__version__,
        "jax_backend": jax.default_backend(),
        "load_average_before": load_average(),
    }
    print(f"machine: {machine['nproc']} CPUs, {machine['cpu_model']}, jax {machine['jax']} "
          f"({machine['jax_backend']}), load average {machine['load_average_before']}")
    print(f"simulate(seed, card, {args.model!r}, lam={lam:.4g} s/TeV, boost={args.boost:g}, "
          f"num_realizations={args.realizations})")
    rows = []
    for name in available_sources():
        card = load_source(name)
        start = time.perf_counter()
        batch = sim.simulate(0, card, args.model, lam, boost=args.boost,
                             num_realizations=args.realizations)
        first = time.perf_counter() - start
        runs = []
        for seed in range(1, args.repeats + 1):
            start = time.perf_counter()
            batch = sim.simulate(seed, card, args.model, lam, boost=args.boost,
                                 num_realizations=args.realizations)
            runs.append(time.perf_counter() - start)
        run = min(runs)
        events = int(batch.counts.sum())
        row = {
            "source": name,
            "events_per_realisation": int(batch.num_slots),
            "events_total": events,
            "first_call_s": round(first, 3),
            "run_s": round(run, 3),
            "runs_s": [round(r, 3) for r in runs],
            "compile_s": round(first - run, 3),
            "events_per_s": round(events / run),
        }
        rows.append(row)
        print(f"  {name:18s} {row['events_per_realisation']:6d} ev/real  run {run:7.2f} s  "
              f"compile {first - run:6.2f} s  ({row['events_per_s'] / 1e6:.2f} M events/s)")
    total = sum(r["run_s"] for r in rows)
    total_compile = sum(r["compile_s"] for r in rows)
    print(f"  total run {total:.2f} s (target < 30 s), total compile {total_compile:.2f} s")
    machine["load_average_after"] = load_average()
    result = {
        "command": "benchmarks/bench_simulate.py " + " ".join(argv if argv is not None
                                                               else sys.argv[1:]),
        "model": args.model,
        "lam_s_per_tev": lam,
        "boost": args.boost,
        "num_realizations": args.realizations,
        "repeats": args.repeats,
        "machine": machine,
        "sources": rows,
        "total_run_s": round(total, 3),
        "total_compile_s": round(total_compile, 3),
        "target_total_run_s": 30.0,
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
