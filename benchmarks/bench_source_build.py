"""Benchmark of ``bayeslag source build`` (issue 13: each under 30 s after compilation).

Builds the two cards of ``bayeslag real`` from the data twice in one process and times the
second build (the first includes JAX compilation):

* GRB 090510, the Fermi-LAT CSV list (``bayeslag.workflows.real.GRB090510``: PSF ON region,
  0.5–1.45 s, KDE of the 0.1–1 GeV photons, power-law fit of 1–50 GeV, annulus background);
* the 15 H.E.S.S. DL3 DR1 runs as one source (0.11° ON region, the whole night, template band
  0.3–0.8 TeV with smoothed Bayesian blocks, fit band 0.8–10 TeV, reflected-region background).

Usage::

    .venv/bin/python benchmarks/bench_source_build.py [--data ../shared/data]
        [--output benchmarks/results/source_build.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

from _machine import cpu_model, load_average

import bayeslag
from bayeslag.building import BuildConfig, build_source
from bayeslag.building.selection import read_source_events
from bayeslag.events import Selection
from bayeslag.workflows.real import GRB090510, HESS_PKS2155


def _grb(data: Path):
    events = read_source_events([data / GRB090510.file], time_unit="s", energy_unit="MeV",
                                direction_unit="deg")
    a = GRB090510
    cfg = BuildConfig(name=a.name, redshift=a.redshift, template_band=a.template_band,
                      fit_band=a.fit_band, template_kind=a.template, background="annulus",
                      selection=Selection(ra_deg=a.ra, dec_deg=a.dec, on_psf_k=a.psf_k,
                                          reference_s=a.reference, t_window=a.t_window))
    return events, cfg


def _hess(data: Path):
    a = HESS_PKS2155
    paths = sorted((data / a.folder).glob("*.fits.gz"))
    events = read_source_events(paths)
    t0 = float(events.events.time.min())
    t1 = float(events.events.time.max())
    cfg = BuildConfig(name=a.name, redshift=a.redshift, template_band=a.template_band,
                      fit_band=a.fit_band, template_kind=a.template, background="reflected",
                      selection=Selection(ra_deg=a.ra, dec_deg=a.dec, on_radius_deg=a.on_radius,
                                          reference_s=t0, t_window=(0.0, t1 - t0)))
    return events, cfg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1].parent
                                          / "shared" / "data"))
    ap.add_argument("--output", default=None)
    args = ap.parse_args(argv)
    data = Path(args.data)
    out = {"command": " ".join([Path(sys.argv[0]).name, *(argv or sys.argv[1:])]),
           "bayeslag": bayeslag.__version__, "cpu": cpu_model(), "cores": os.cpu_count(),
           "platform": platform.platform(), "load_average_before": load_average(),
           "target_s": 30.0, "builds": {}}
    for label, make in (("grb090510-lat", _grb), ("hess-dr1-15-runs", _hess)):
        t0 = time.perf_counter()
        events, cfg = make(data)
        read_s = time.perf_counter() - t0
        times = []
        for _ in range(2):
            t1 = time.perf_counter()
            res = build_source(events, cfg)
            times.append(time.perf_counter() - t1)
        out["builds"][label] = {"read_s": round(read_s, 3), "first_build_s": round(times[0], 3),
                                "build_s_after_compilation": round(times[1], 3),
                                "num_template_events": res.num_template_events,
                                "num_fit_events": len(res.fit_events)}
        print(f"{label}: read {read_s:.2f} s, first build {times[0]:.2f} s, "
              f"after compilation {times[1]:.2f} s ({res.num_template_events} template, "
              f"{len(res.fit_events)} fit events)", flush=True)
    out["load_average_after"] = load_average()
    if args.output:
        Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
