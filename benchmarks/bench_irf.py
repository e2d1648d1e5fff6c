"""IRF limit search on the 15 H.E.S.S. DL3 DR1 runs of PKS 2155-304 vs the no-IRF search.

Events: ON region of 0.11° around RA_OBJ/DEC_OBJ (full-enclosure IRFs are used as they are:
the PSF containment of the ON region is taken as energy-independent), lag-fit band
E' ∈ [0.5, 10] TeV; template: sum of Gaussians (σ = 300 s, one per 300-s bin) through the
exposure-corrected counts of the 0.2–0.5 TeV photons; an assumed 10 % hadron background with
E^-2.7. Prints the λ intervals (JP, s/TeV) per run and combined, with and without IRFs, and the
wall times of the two limit searches after compilation.

Run: .venv/bin/python benchmarks/bench_irf.py [--per-run]
"""

from __future__ import annotations

import glob
import sys
import time
from pathlib import Path

import numpy as np

import bayeslag  # noqa: F401  (float64)
from bayeslag.events import read_dl3_runs, select_on_region
from bayeslag.frequentist import lag_limits
from bayeslag.irf import band_exposure, irf_event_data, irf_source, read_run_irfs
from bayeslag.irf.limits import irf_lag_limits
from bayeslag.likelihood import event_data
from bayeslag.sources import GaussianPulses, PowerLaw, SourceCard

DATA = (Path(__file__).resolve().parents[1].parent / "shared" / "data"
        / "hess-dl3-dr1-pks2155" / "data")
E_LO, E_HI = 0.5, 10.0
#: scan half-width in units of the window-crossing μ (``--span X``; frequentist default 4)
SPAN = float(sys.argv[sys.argv.index("--span") + 1]) if "--span" in sys.argv else 4.0


def build(paths, bin_s=300.0):
    runs = read_run_irfs(paths)
    ev = select_on_region(read_dl3_runs(paths), 0.11)
    ev = ev[0] if isinstance(ev, tuple) else ev
    ref = runs[0].tstart
    t = np.asarray(ev.time) - ref
    e = np.asarray(ev.energy)
    t_max = runs[-1].tstop - ref
    low = (e > 0.2) & (e < E_LO)
    tmp = SourceCard(name="pks2155_dl3", title="", instrument="H.E.S.S.", redshift=0.116,
                     t_min=0.0, t_max=t_max, e_min=E_LO, e_max=E_HI, num_events=1,
                     e_ref=0.0, template=GaussianPulses((0.5 * t_max,), (t_max,), (1.0,)),
                     spectrum=PowerLaw(3.4, E_LO, E_HI),
                     backgrounds=(("hadrons", 0.10, PowerLaw(2.7, E_LO, E_HI)),))
    src0 = irf_source(tmp, runs, reference=ref, e_true_range=(0.25, 20.0))
    edges, vals = band_exposure(src0.exposure, 0.2, E_LO, PowerLaw(3.4, 0.05, 40.0))
    bins = np.arange(0.0, t_max + bin_s, bin_s)
    cnt, _ = np.histogram(t[low], bins)
    mid = 0.5 * (bins[1:] + bins[:-1])
    expo = np.interp(mid, 0.5 * (edges[1:] + edges[:-1]), vals)
    keep = (expo > 0.05) & (mid < t_max)
    amp = np.where(keep, cnt / np.where(keep, expo, 1.0), 0.0)
    amp = np.maximum(amp, 1e-3 * amp.max())[keep]
    card = SourceCard(**{**tmp.__dict__, "template": GaussianPulses(
        tuple(mid[keep]), tuple([bin_s] * int(keep.sum())), tuple(amp))})
    src = irf_source(card, runs, reference=ref, e_true_range=(0.25, 20.0))
    band = (e >= E_LO) & (e <= E_HI)
    d = irf_event_data((t[band], e[band]), src, event_nodes=6, on_outside="drop")
    from bayeslag.events import EventList
    nd = event_data(EventList(time=t[band], energy=e[band]), card, on_outside="drop")
    return src, d, card, nd


def fmt(lo, mn, hi):
    f = lambda x: "unb." if x is None else f"{x:.0f}"  # noqa: E731
    return f"λ_min {f(mn)} [{f(lo)}, {f(hi)}]"


def main():
    paths = sorted(glob.glob(str(DATA / "*.fits.gz")))
    if not paths:
        sys.exit(f"no DL3 runs under {DATA}")
    src, d, card, nd = build(paths)
    print(f"{int(d.mask.sum())} events in [0.5, 10] TeV, {src.model.seg_lo.shape[0]} segments")
    r = irf_lag_limits([(d, src)], "JP", span=SPAN)
    n = lag_limits([(nd, card)], "JP", span=SPAN)
    t0 = time.perf_counter()
    r = irf_lag_limits([(d, src)], "JP", span=SPAN)
    t1 = time.perf_counter()
    n = lag_limits([(nd, card)], "JP", span=SPAN)
    t2 = time.perf_counter()
    print(f"combined, IRF:    {fmt(r['lambda_lim_low'], r['lambda_min'], r['lambda_lim_high'])}")
    print(f"combined, no IRF: {fmt(n.lambda_lim_low, n.lambda_min, n.lambda_lim_high)}")
    print(f"time after compilation: IRF {t1 - t0:.3f} s, no IRF {t2 - t1:.3f} s, "
          f"ratio {(t1 - t0) / (t2 - t1):.1f}")
    if "--per-run" in sys.argv:
        for p in paths:
            s1, d1, c1, n1 = build([p])
            a = irf_lag_limits([(d1, s1)], "JP", span=SPAN)
            b = lag_limits([(n1, c1)], "JP", span=SPAN)
            print(f"{Path(p).name[-15:-8]} N={int(d1.mask.sum())}: IRF "
                  f"{fmt(a['lambda_lim_low'], a['lambda_min'], a['lambda_lim_high'])}; no IRF "
                  f"{fmt(b.lambda_lim_low, b.lambda_min, b.lambda_lim_high)}")


if __name__ == "__main__":
    main()
