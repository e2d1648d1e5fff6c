"""``bayeslag fit``: the NUTS posterior of one card for one source or several combined."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from bayeslag.cli._common import (
    CLIError,
    add_cosmology_options,
    add_event_options,
    add_intrinsic_options,
    check_counts,
    cosmology,
    event_source_pairs,
    params,
    profile_scan_warnings,
    seed,
    set_host_devices,
    warn_now,
)
from bayeslag.cli._selection import add_selection_options, apply_selection_args

__all__ = ["EXIT_DIAGNOSTICS_FAILED", "register", "run"]

#: Exit status of ``bayeslag fit`` when the diagnostics fail (results are written anyway).
EXIT_DIAGNOSTICS_FAILED = 3


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``fit`` sub-command."""
    p = sub.add_parser("fit", help="NUTS posterior of λ (and of card/nuisance parameters) "
                       "for one source or several combined")
    p.add_argument("--model", required=True, metavar="NAME|CARD.toml",
                   help="dispersion card (JP, SpaM, RekaP, CInd, DSR1, DSR2, DSR, mixed, ...)")
    p.add_argument("--prior", metavar="FILE", default=None,
                   help="prior TOML file: [lambda], [parameters], [nuisance.SOURCE]")
    p.add_argument("--lambda-prior", metavar="SPEC", default=None,
                   help="uniform:LOW:HIGH | normal:MU:SIGMA | "
                   "loguniform-scale:LAMBDA_MIN_GEV:LAMBDA_MAX_GEV | fixed:VALUE "
                   "(λ in s/TeV^I; overrides the file's [lambda])")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="hold a card parameter at a value, e.g. eta3=1")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an output folder that holds another run's results (as a "
                   "whole, once this run is complete)")
    p.add_argument("--num-warmup", type=int, default=1000)
    p.add_argument("--num-samples", type=int, default=1000)
    p.add_argument("--num-chains", type=int, default=4)
    p.add_argument("--chain-method", choices=("parallel", "sequential", "vectorized"),
                   default=None, help="default: parallel when there is a device per chain")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--pointwise", choices=("auto", "event", "source"), default="auto",
                   help="log_likelihood group per event or per source (auto: by size)")
    p.add_argument("--accept-failed-diagnostics", action="store_true",
                   help=f"exit 0 even if the diagnostics fail (else exit "
                   f"{EXIT_DIAGNOSTICS_FAILED}; results are written in both cases)")
    add_intrinsic_options(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-dashboard", action="store_true", help="skip the PNG/HTML dashboard")
    add_event_options(p)
    add_selection_options(p)
    add_cosmology_options(p)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Fit and write the result folder.

    Exit status 0 on success, :data:`EXIT_DIAGNOSTICS_FAILED` when the diagnostics fail and
    ``--accept-failed-diagnostics`` is not given (the results are written in both cases).
    """
    set_host_devices(int(args.num_chains))
    from bayeslag._internal.jsonio import dumps
    from bayeslag.workflows.fit import run_fit

    check_counts(args, ("num_warmup", "num_samples", "num_chains"),
                 "{option} must be {bound}, got {value}")
    if args.num_chains < 2:
        raise CLIError(f"--num-chains must be >= 2, got {args.num_chains}: the convergence "
                       "diagnostics (R-hat, rank plots) compare chains")
    pairs = event_source_pairs(args, select=apply_selection_args)
    scan_notes = profile_scan_warnings(pairs, [args.model], params(args.param) or None,
                                       cosmology(args))
    warn_now("fit", scan_notes)
    summary = run_fit(pairs, args.model, prior_file=args.prior, lambda_prior=args.lambda_prior,
                      out_dir=args.out, num_warmup=args.num_warmup,
                      num_samples=args.num_samples, num_chains=args.num_chains, seed=args.seed,
                      accept_failed_diagnostics=args.accept_failed_diagnostics,
                      progress=not args.no_progress, params=params(args.param) or None,
                      cosmo=cosmology(args), chain_method=args.chain_method,
                      pointwise=args.pointwise, dashboard=not args.no_dashboard,
                      command=getattr(args, "argv", None), overwrite=args.overwrite,
                      scan_notes=scan_notes, intrinsic=args.intrinsic,
                      likelihood=args.likelihood)
    if args.json:
        print(dumps(summary))
    else:
        print_fit_summary(summary, Path(args.out))
    if not summary["diagnostics_ok"]:
        print("bayeslag fit: diagnostics failed: " + "; ".join(summary["problems"])
              + ("" if args.accept_failed_diagnostics else
                 " (use --accept-failed-diagnostics to accept the run)"), file=sys.stderr)
        if not args.accept_failed_diagnostics:
            return EXIT_DIAGNOSTICS_FAILED
    return 0


def print_fit_summary(summary: Mapping[str, Any], out: Path) -> None:
    """The human-readable summary of a fit (what ``bayeslag fit`` prints without --json)."""
    def fmt(x: Any) -> str:
        if x is None:
            return "none"
        if isinstance(x, list | tuple):
            return "[" + ", ".join(fmt(v) for v in x) + "]"
        return f"{x:.6g}" if isinstance(x, float) else str(x)

    unit = summary.get("lambda_unit", "s/TeV^I")
    print(f"model {summary['model']} (order {summary['order']}), sources: "
          f"{', '.join(summary['sources'])}; λ prior {summary['lambda_prior']}")
    if summary.get("lambda_mean") is not None:
        print(f"  lambda mean = {fmt(summary['lambda_mean'])} {unit}, 68 % "
              f"{fmt(summary['lambda_ci68'])}, 95 % {fmt(summary['lambda_ci95'])}")
        print(f"  lambda < {fmt(summary['lambda_upper95_subluminal'])} (95 %), "
              f"Lambda > {fmt(summary['Lambda_limit_subluminal_GeV'])} GeV subluminal")
        print(f"  lambda > {fmt(summary['lambda_lower95_superluminal'])} (95 %), "
              f"Lambda > {fmt(summary['Lambda_limit_superluminal_GeV'])} GeV superluminal")
    for name, p in summary.get("parameters", {}).items():
        if name != "lam":
            print(f"  {name}: mean {fmt(p['mean'])}, 95 % {fmt(p['ci95'])}")
    print(f"  R-hat max {fmt(max(summary['r_hat'].values()))}, ESS bulk min "
          f"{fmt(min(summary['ess_bulk'].values()))}, divergences {summary['divergences']}, "
          f"diagnostics {'ok' if summary['diagnostics_ok'] else 'FAILED'}")
    intrinsic = summary.get("intrinsic", {})
    for name, entry in intrinsic.get("sources", {}).items():
        print(f"  tau[{name}] ({intrinsic['mode']}): mean {fmt(entry['tau_mean'])} "
              f"{intrinsic['unit']}, 95 % {fmt(entry['tau_ci95'])}")
    for note in summary.get("profile_warnings", []):
        print(f"  WARNING: {note[len('WARNING: '):] if note.startswith('WARNING: ') else note}")
    print(f"  wrote {out / 'posterior.nc'}, {out / 'summary.json'}"
          + (f", {out / 'dashboard.html'}" if "dashboard" in summary else ""))
