"""IRF limit search vs the no-IRF search on the 15 H.E.S.S. DL3 DR1 runs of PKS 2155-304.

Per-run data sets (:func:`bayeslag.irf.runs.irf_sources_per_run`): ON circle 0.11°, fit band
E' ∈ [0.5, 10] TeV, template band [0.2, 0.5) TeV (``--kind``, default ``blocks``; runs with
< 5 template photons are left out), 5 % background E^-2.7, Γ ∝ E^-3.4, 60-s segments, 288
true-energy nodes, 6-point per-event rule. The no-IRF search is
:func:`bayeslag.frequentist.lag_limits` on the same events with the same template built without
exposure correction (same 65-point grid). Times are after compilation (each search run once
before it is timed). Measures (i) the runs combined (sum of −2 ln L) and every run on its own
(total), (ii) one run (33790), each IRF vs no-IRF, printing times and ratios.

Run: .venv/bin/python benchmarks/bench_irf.py [--kind blocks|kde|pulses] [--workflow]

``--workflow``: the per-run data sets of ``bayeslag real`` instead (bands above each run's
safe threshold, template 0.3–0.8 TeV, fit 0.8–10 TeV; ``workflows.real.hess_datasets``).

Results (2 shared CPU cores, 2026-12 container, kind blocks, other jobs running beside it):
see benchmarks/results/bench_irf.txt (written by this script).
"""

from __future__ import annotations

import glob
import sys
import time
from pathlib import Path

import numpy as np

import bayeslag  # noqa: F401  (float64)

DATA = (Path(__file__).resolve().parents[1].parent / "shared" / "data"
        / "hess-dl3-dr1-pks2155" / "data")
KIND = sys.argv[sys.argv.index("--kind") + 1] if "--kind" in sys.argv else "blocks"


def build(paths):
    """The per-run data sets (IRF and naive)."""
    from bayeslag.building.templates import build_template
    from bayeslag.events import read_dl3_runs, select_on_region
    from bayeslag.irf import read_run_irfs
    from bayeslag.irf.runs import irf_sources_per_run

    runs = read_run_irfs(paths)
    ev, _ = select_on_region(read_dl3_runs(paths), 0.11)
    t = np.asarray(ev.time, np.float64) + ev.meta.timeref_s

    def builder(times, a, b, x):
        return build_template(times, KIND, a, b, exposure=x)

    return irf_sources_per_run(runs, t, np.asarray(ev.energy), fit_band=(0.5, 10.0),
                               template_band=(0.2, 0.5), template_builder=builder,
                               spectrum_index=3.4, redshift=0.116, background_fraction=0.05,
                               on_sparse="skip", name="pks2155_dr1")


def timed(f):
    """(seconds after compilation, result)."""
    f()
    t0 = time.perf_counter()
    r = f()
    return time.perf_counter() - t0, r


def main():
    """Print the timing table (module doc)."""
    from _machine import cpu_model, load_average

    from bayeslag.frequentist import lag_limits
    from bayeslag.workflows.real import HESS_PKS2155, hess_datasets

    paths = sorted(glob.glob(str(DATA / "*.fits.gz")))
    if not paths:
        sys.exit(f"no DL3 runs under {DATA}")
    if "--workflow" in sys.argv:  # the configuration of bayeslag real (results/real)
        _, sets, _ = hess_datasets(HESS_PKS2155, DATA.parents[1], None, lambda _text: None)
        label = "bayeslag real configuration (workflows.real.HESS_PKS2155)"
    else:
        sets = build(paths)
        label = f"kind {KIND}, bands of the module doc"
    n_ev = sum(int(np.sum(np.asarray(s.data.mask))) for s in sets)
    lines = [f"{label}: {len(sets)} runs, {n_ev} fit-band events, "
             f"{sum(s.source.model.seg_lo.shape[0] for s in sets)} segments",
             f"cpu: {cpu_model()}, load before: {load_average()}"]
    # both through lag_limits (it dispatches IRF data sets to the IRF likelihood): the same
    # scan grid, root search and warnings; timed after one compiling call each
    a, _ = timed(lambda: lag_limits([(s.data, s.source) for s in sets], "JP"))
    b, _ = timed(lambda: lag_limits([(s.naive_data, s.naive_card) for s in sets], "JP"))
    lines.append(f"(i) {len(sets)} runs combined: IRF {a:.3f} s, no IRF {b:.3f} s, "
                 f"ratio {a / b:.2f}")
    one = next(s for s in sets if s.obs_id == 33790)
    x, _ = timed(lambda: lag_limits([(one.data, one.source)], "JP"))
    y, _ = timed(lambda: lag_limits([(one.naive_data, one.naive_card)], "JP"))
    lines.append(f"(ii) run 33790 ({int(np.sum(np.asarray(one.data.mask)))} events): IRF "
                 f"{x:.3f} s, no IRF {y:.3f} s, ratio {x / y:.2f}")
    lines.append(f"load after: {load_average()}")
    text = "\n".join(lines)
    print(text)
    out = Path(__file__).resolve().parent / "results" / "bench_irf.txt"
    flags = " --workflow" if "--workflow" in sys.argv else f" --kind {KIND}"
    out.write_text(f"command: .venv/bin/python benchmarks/bench_irf.py{flags}\n"
                   f"machine: 2 CPU cores\n{text}\n")


if __name__ == "__main__":
    main()
