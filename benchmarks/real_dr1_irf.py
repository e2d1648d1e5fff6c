"""λ intervals of the 15 H.E.S.S. DL3 DR1 runs of PKS 2155-304 (no lag injected), per run.

Per run (its own window, template and exposure; :func:`bayeslag.irf.runs.irf_sources_per_run`)
and combined by summing −2 ln L(λ) over the runs, JP card (order 1), with the IRF likelihood
(template from the run's own template-band photons, exposure-corrected; energy dispersion and
A_eff(E, t) in the fit) and without (the naive approach: the same photons' template without
exposure correction, the paper's likelihood). The 95 % intervals from +3.84.

Selection: ON circle of 0.11° around RA_OBJ/DEC_OBJ; background fraction per run from reflected
regions (:func:`bayeslag.building.background.reflected_background`), spectrum index of the OFF
fit; signal index ``--index`` (default 3.4, true energy). Template: ``--kind`` of
:func:`bayeslag.building.templates.build_template` (default kde, Silverman bandwidth).

Run: .venv/bin/python benchmarks/real_dr1_irf.py [--fit 0.5 10] [--template 0.2 0.5]
     [--kind kde|blocks|pulses] [--safe-threshold] [--index 3.4] [--json PATH]
(``--safe-threshold``: each run's fit and template bands start at max(band low, the run's
LO_THRES, the AEFF header's safe threshold); a run without template photons is skipped.)
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import bayeslag  # noqa: F401  (float64)

DATA = (Path(__file__).resolve().parents[1].parent / "shared" / "data"
        / "hess-dl3-dr1-pks2155" / "data")
ON_RADIUS = 0.11


def lo_thresholds(paths):
    """LO_THRES of each run's AEFF header [TeV] (None where absent)."""
    from astropy.io import fits

    out = []
    for p in paths:
        h = fits.getheader(p, "AEFF")
        out.append(float(h["LO_THRES"]) if "LO_THRES" in h else None)
    return out


def analyse(paths, *, fit=(0.5, 10.0), template=(0.2, 0.5), kind="kde", index=3.4,
            safe_threshold=False, model="JP", event_nodes=6, runs_only=None, verbose=False):
    """Per-run and combined intervals, IRF and naive; returns a dict (see ``table``)."""
    from bayeslag.building.background import reflected_background
    from bayeslag.building.templates import build_template
    from bayeslag.events import Selection, read_dl3_runs, select_on_region
    from bayeslag.frequentist import lag_limits
    from bayeslag.irf import read_run_irfs
    from bayeslag.irf.limits import irf_lag_limits
    from bayeslag.irf.runs import irf_sources_per_run

    paths = [str(p) for p in paths]
    runs = read_run_irfs(paths)
    ev, _ = select_on_region(read_dl3_runs(paths), ON_RADIUS)
    t = np.asarray(ev.time, np.float64) + ev.meta.timeref_s
    e = np.asarray(ev.energy, np.float64)
    by_path = {str(Path(r.path)): r for r in runs}
    order = [str(Path(r.path)) for r in runs]
    thr = dict(zip(paths, lo_thresholds(paths), strict=True))
    e_mins = [min(max(fit[0], thr[p] or 0.0), 0.5 * (fit[0] + fit[1])) if safe_threshold
              else fit[0] for p in order]
    t_mins = [max(template[0], thr[p] or 0.0) if safe_threshold else template[0]
              for p in order]
    fracs, idx = [], []
    for p, e_lo in zip(order, e_mins, strict=True):
        b = reflected_background([p], Selection(on_radius_deg=ON_RADIUS), (e_lo, fit[1]))
        fracs.append(min(max(b.fraction, 0.0), 0.5))
        idx.append(b.spectrum.index if b.spectrum is not None else math.nan)
    b_all = reflected_background(order, Selection(on_radius_deg=ON_RADIUS), fit)
    b_index = b_all.spectrum.index if b_all.spectrum is not None else 2.7

    def builder(times, t_min, t_max, exposure):
        return build_template(times, kind, t_min, t_max, exposure=exposure)

    sets = irf_sources_per_run([by_path[p] for p in order], t, e, fit_band=fit,
                               template_band=template, template_builder=builder,
                               spectrum_index=index, redshift=0.116, background_fraction=fracs,
                               background_index=b_index, fit_e_min=e_mins,
                               template_e_min=t_mins,
                               event_nodes=event_nodes, name="pks2155_dr1", on_sparse="skip")
    used = {s.obs_id for s in sets}
    skipped = [r.obs_id for r in runs if r.obs_id not in used]
    frac_of = {r.obs_id: f for r, f in zip([by_path[p] for p in order], fracs, strict=True)}
    rows = []
    for s in sets:
        f = frac_of[s.obs_id]
        if runs_only is not None and s.obs_id not in runs_only:
            continue
        a = irf_lag_limits([(s.data, s.source)], model)
        b = lag_limits([(s.naive_data, s.naive_card)], model).to_dict()
        if verbose:
            print(f"run {s.obs_id}: IRF {_fmt(_interval(a))}; naive {_fmt(_interval(b))}",
                  flush=True)
        rows.append({"obs_id": s.obs_id, "num_events": int(np.sum(np.asarray(s.data.mask))),
                     "num_template": s.num_template, "e_fit": list(s.e_fit),
                     "e_template": list(s.e_template),
                     "background_fraction": f, "irf": _interval(a), "naive": _interval(b)})
    t0 = time.perf_counter()
    comb_irf = irf_lag_limits([(s.data, s.source) for s in sets], model)
    t1 = time.perf_counter()
    comb_naive = lag_limits([(s.naive_data, s.naive_card) for s in sets], model).to_dict()
    t2 = time.perf_counter()
    return {"fit_band": list(fit), "template_band": list(template), "kind": kind,
            "index": index, "background_index": b_index, "safe_threshold": safe_threshold,
            "model": model, "runs": rows, "skipped_runs": skipped,
            "combined_irf": _interval(comb_irf),
            "combined_naive": _interval(comb_naive),
            "seconds_incl_compile": {"irf": t1 - t0, "naive": t2 - t1}}


def _interval(d):
    return {"lambda_min": d["lambda_min"], "low": d["lambda_lim_low"],
            "high": d["lambda_lim_high"], "edge": d["minimum_at_scan_edge"]}


def _fmt(iv):
    def f(x):
        return "unb." if x is None else f"{x:8.1f}"

    inc = ("yes" if (iv["low"] is None or iv["low"] <= 0)
           and (iv["high"] is None or iv["high"] >= 0) else "NO")
    return f"{f(iv['lambda_min'])} [{f(iv['low'])}, {f(iv['high'])}] 0∈:{inc:3s}"


def table(res):
    """The printed table of :func:`analyse`'s result."""
    lines = [f"JP λ [s/TeV], fit E' {res['fit_band']} TeV, template {res['template_band']} TeV "
             f"({res['kind']}), Γ index {res['index']}, bkg index {res['background_index']:.2f}"
             f", safe threshold {res['safe_threshold']}",
             f"{'run':>6} {'N':>5} {'Ntpl':>5} {'E_lo':>5} {'bkg':>5}  "
             f"{'IRF λ_min [low, high]':<38} {'naive λ_min [low, high]':<38}"]
    for r in res["runs"]:
        lines.append(f"{r['obs_id']:>6} {r['num_events']:>5} {r['num_template']:>5} "
                     f"{r['e_fit'][0]:5.2f} {r['background_fraction']:5.3f}  "
                     f"{_fmt(r['irf']):<38} {_fmt(r['naive']):<38}")
    lines.append(f"{'all':>6} {'':>5} {'':>5} {'':>5} {'':>5}  {_fmt(res['combined_irf']):<38} "
                 f"{_fmt(res['combined_naive']):<38}")
    if res["skipped_runs"]:
        lines.append(f"skipped (fewer than 5 template-band photons): {res['skipped_runs']}")
    return "\n".join(lines)


def main(argv=None):
    """Command line (module doc)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fit", nargs=2, type=float, default=(0.5, 10.0))
    ap.add_argument("--template", nargs=2, type=float, default=(0.2, 0.5))
    ap.add_argument("--kind", default="kde", choices=("kde", "blocks", "pulses"))
    ap.add_argument("--index", type=float, default=3.4)
    ap.add_argument("--safe-threshold", action="store_true")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    paths = sorted(glob.glob(str(DATA / "*.fits.gz")))
    if not paths:
        sys.exit(f"no DL3 runs under {DATA}")
    res = analyse(paths, fit=tuple(a.fit), template=tuple(a.template), kind=a.kind,
                  index=a.index, safe_threshold=a.safe_threshold, verbose=True)
    print(table(res))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
