"""Coverage of the IRF 3.84 interval on DL3-like simulations (seeded).

The PKS 2155-304 card seen through :func:`bayeslag.irf.simulate.dl3_like_setup` (10 % migration
in ln E, threshold moving 0.2 → 0.6 TeV through the window, a GTI gap, live time 0.95, the
card's 3 % background); λ (JP) injected, N realisations of ``--events`` events each, seeds
``seed0 + i``. Each realisation is analysed with the IRF likelihood
(:func:`bayeslag.irf.limits.irf_lag_limits`, 6-point per-event rule) and counts as covered when
λ_lim,low < λ_injected < λ_lim,high. Prints the coverage ± its binomial σ = sqrt(c(1−c)/N), the
mean and standard deviation of λ_min (bias) and the time.

Run: .venv/bin/python benchmarks/irf_coverage.py [--realisations 200] [--events 3000]
     [--lag 0] [--seed 1000]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import bayeslag  # noqa: F401  (float64)


def coverage(num: int, num_events: int, lam: float, seed0: int, *, event_nodes: int = 6,
             verbose: bool = False) -> dict:
    """Coverage of the 3.84 interval over ``num`` realisations (module doc)."""
    from bayeslag.cards import load
    from bayeslag.irf import irf_event_data
    from bayeslag.irf.limits import irf_lag_limits
    from bayeslag.irf.simulate import dl3_like_setup, simulate_dl3_like
    from bayeslag.physics import kappa_star

    setup = dl3_like_setup("pks2155_hess2006")
    src = setup.irf_source()
    k = float(kappa_star(setup.card.redshift, load("JP")))
    covered, lam_min, unbounded = [], [], 0
    for i in range(num):
        ev = simulate_dl3_like(seed0 + i, setup, lam * k, num_events)
        d = irf_event_data((ev.time, ev.energy), src, event_nodes=event_nodes)
        r = irf_lag_limits([(d, src)], "JP")
        lo, hi = r["lambda_lim_low"], r["lambda_lim_high"]
        unbounded += lo is None or hi is None
        lo = -math.inf if lo is None else lo
        hi = math.inf if hi is None else hi
        covered.append(lo < lam < hi)
        lam_min.append(r["lambda_min"])
        if verbose and (i + 1) % 20 == 0:
            print(f"  {i + 1}/{num}: coverage so far {np.mean(covered):.3f}", flush=True)
    c = float(np.mean(covered))
    return {"realisations": num, "events": num_events, "lambda_injected": lam, "seed0": seed0,
            "coverage": c, "sigma": math.sqrt(c * (1 - c) / num),
            "lambda_min_mean": float(np.mean(lam_min)),
            "lambda_min_std": float(np.std(lam_min, ddof=1)) if num > 1 else math.nan,
            "unbounded": unbounded}


def main(argv=None):
    """Command line (module doc)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realisations", type=int, default=200)
    ap.add_argument("--events", type=int, default=3000)
    ap.add_argument("--lag", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=1000)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    r = coverage(a.realisations, a.events, a.lag, a.seed, verbose=True)
    dt = time.perf_counter() - t0
    print(f"IRF 3.84 interval, JP, λ = {r['lambda_injected']:g} s/TeV injected, "
          f"{r['realisations']} realisations × {r['events']} events (seeds {a.seed}…): "
          f"coverage {r['coverage']:.3f} ± {r['sigma']:.3f}; λ_min mean "
          f"{r['lambda_min_mean']:.1f} (std {r['lambda_min_std']:.1f}) s/TeV; "
          f"{r['unbounded']} unbounded; {dt:.0f} s")


if __name__ == "__main__":
    main()
