"""``bayeslag fit``: the NUTS posterior of one card for one source or several combined."""

from __future__ import annotations

import argparse
import math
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
from bayeslag.cli._format import (
    SIGMA_PER_HALF_WIDTH_95,
    format_group,
    format_scale,
    significant_digits,
)
from bayeslag.cli._help import add_command
from bayeslag.cli._progress import add_progress_option, progress_enabled
from bayeslag.cli._selection import add_selection_options, apply_selection_args

__all__ = ["EXIT_DIAGNOSTICS_FAILED", "register", "run"]

#: Exit status of ``bayeslag fit`` when the diagnostics fail (results are written anyway).
EXIT_DIAGNOSTICS_FAILED = 3


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``fit`` sub-command."""
    p = add_command(sub, "fit", help="NUTS posterior of λ (and of card/nuisance parameters) "
                    "for one source or several combined",
                    description="The NUTS posterior of λ (and of the card's free parameters, "
                    "intrinsic lags and nuisance parameters) for one source or several "
                    "combined; writes posterior.nc, summary.json, provenance.json and a "
                    "dashboard into --out. Exit status 3 when the convergence diagnostics "
                    "fail (results are written anyway).",
                    examples=[("the posterior of λ (JP) for a simulated GRB 090510",
                               "bayeslag fit --events grb.fits --source grb090510_lat "
                               "--model JP --out fit_jp"),
                              ("two sources combined, a uniform prior on λ [s/TeV]",
                               "bayeslag fit --events grb.fits --source grb090510_lat "
                               "--events mkn501.fits --source mkn501_magic2005 "
                               "--model SpaM --lambda-prior uniform:-100:100 --out fit_spam")])
    p.add_argument("--model", required=True, metavar="NAME|CARD.toml",
                   help="dispersion card (JP, SpaM, RekaP, CInd, DSR1, DSR2, DSR, mixed, ...)")
    p.add_argument("--prior", metavar="FILE", default=None,
                   help="prior TOML file: [lambda], [parameters], [nuisance.SOURCE] (default: "
                   "the built-in priors, README)")
    p.add_argument("--lambda-prior", metavar="SPEC", default=None,
                   help="uniform:LOW:HIGH | normal:MU:SIGMA | "
                   "loguniform-scale:LAMBDA_MIN_GEV:LAMBDA_MAX_GEV | fixed:VALUE "
                   "(λ in s/TeV^I; overrides the file's [lambda]; default: uniform on ±4 × "
                   "the λ that moves the highest-energy photons by one window length; at a pulsar "
                   "by at most half a period)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="hold a card parameter at a value, e.g. eta3=1 (repeatable; default: "
                   "free parameters get their prior)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an output folder that holds another run's results (as a "
                   "whole, once this run is complete)")
    p.add_argument("--num-warmup", type=int, default=1000, metavar="N",
                   help="NUTS warm-up steps per chain")
    p.add_argument("--num-samples", type=int, default=1000, metavar="N",
                   help="NUTS draws per chain")
    p.add_argument("--num-chains", type=int, default=4, metavar="N",
                   help="NUTS chains (at least 2: R-hat compares them)")
    p.add_argument("--chain-method", choices=("parallel", "sequential", "vectorized"),
                   default=None, help="how the chains run (default: parallel when there is a "
                   "device per chain)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the sampler")
    p.add_argument("--pointwise", choices=("auto", "event", "source"), default="auto",
                   help="log_likelihood group per event or per source (auto: by size)")
    p.add_argument("--accept-failed-diagnostics", action="store_true",
                   help=f"exit 0 even if the diagnostics fail (else exit "
                   f"{EXIT_DIAGNOSTICS_FAILED}; results are written in both cases)")
    add_intrinsic_options(p)
    add_progress_option(p)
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
                      progress=progress_enabled(args), params=params(args.param) or None,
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


def _sigma(sd: Any, ci: Any) -> float | None:
    """The posterior σ: the standard deviation, else half the 68 % interval."""
    if isinstance(sd, int | float) and sd > 0:
        return float(sd)
    if isinstance(ci, list | tuple) and len(ci) == 2 and None not in ci:
        return 0.5 * (float(ci[1]) - float(ci[0]))
    return None


def _values(mean: Any, ci: Any, sigma: float | None) -> tuple[str, str]:
    """``mean`` and ``[lo, hi]`` at the decimal place of σ's second digit."""
    m, lo, hi = format_group([mean, *ci], sigma, none="none")
    return m, f"[{lo}, {hi}]"


def print_fit_summary(summary: Mapping[str, Any], out: Path) -> None:
    """The human-readable summary of a fit (what ``bayeslag fit`` prints without --json).

    Posterior means, intervals and λ limits are rounded to the second significant digit of
    the posterior standard deviation (summary.json keeps every digit); the limits on Λ are
    given in GeV and in units of E_P, with as many significant digits as the λ limit.
    """
    from bayeslag.physics import PLANCK_ENERGY_GEV

    unit = summary.get("lambda_unit", "s/TeV^I")
    print(f"model {summary['model']} (order {summary['order']}), sources: "
          f"{', '.join(summary['sources'])}; λ prior {summary['lambda_prior']}")
    if summary.get("lambda_mean") is not None:
        sigma = _sigma(summary.get("lambda_sd"), summary.get("lambda_ci68"))
        mean, ci68, ci95 = summary["lambda_mean"], summary["lambda_ci68"], summary["lambda_ci95"]
        up, lo = summary["lambda_upper95_subluminal"], summary["lambda_lower95_superluminal"]
        texts = format_group([mean, *ci68, *ci95, up, lo], sigma, none="none")
        print(f"  lambda mean = {texts[0]} {unit} (sd {format_group([sigma], sigma)[0]}), "
              f"68 % [{texts[1]}, {texts[2]}], 95 % [{texts[3]}, {texts[4]}]")
        for word, text, key, side in (("<", texts[5], "Lambda_limit_subluminal_GeV",
                                       "subluminal"),
                                      (">", texts[6], "Lambda_limit_superluminal_GeV",
                                       "superluminal")):
            scale = format_scale(summary.get(key), PLANCK_ENERGY_GEV,
                                 digits=significant_digits(text), none="")
            if scale:
                tail = f"Lambda > {scale} {side}"
            elif summary.get("no_first_order_constraint"):
                tail = (f"no first-order constraint on Lambda {side} "
                        "(k₁ = 0: lambda_notes, summary.json)")
            else:
                tail = f"no {side} limit on Lambda"
            print(f"  lambda {word} {text} (95 %), " + tail)
    for name, p in summary.get("parameters", {}).items():
        if name == "lam":
            continue
        means, sds, cis = p["mean"], p.get("sd"), p["ci95"]
        if isinstance(means, list):  # a vector parameter: one entry per element
            sds = sds if isinstance(sds, list) else [None] * len(means)
            parts = [_values(m, ci, _sigma(sd, None) or _ci95_sigma(ci))
                     for m, sd, ci in zip(means, sds, cis, strict=True)]
            print(f"  {name}: mean [{', '.join(m for m, _ in parts)}], 95 % "
                  f"[{', '.join(c for _, c in parts)}]")
        else:
            m, c = _values(means, cis, _sigma(sds, None) or _ci95_sigma(cis))
            print(f"  {name}: mean {m}, 95 % {c}")
    r_hat = max(summary["r_hat"].values())
    ess = min(summary["ess_bulk"].values())
    print(f"  R-hat max {_plain(r_hat, '.3f')}, ESS bulk min {_plain(ess, '.0f')}, "
          f"divergences {summary['divergences']}, "
          f"diagnostics {'ok' if summary['diagnostics_ok'] else 'FAILED'}")
    intrinsic = summary.get("intrinsic", {})
    for name, entry in intrinsic.get("sources", {}).items():
        m, c = _values(entry["tau_mean"], entry["tau_ci95"], _ci95_sigma(entry["tau_ci95"]))
        print(f"  tau[{name}] ({intrinsic['mode']}): mean {m} {intrinsic['unit']}, 95 % {c}")
    for note in summary.get("profile_warnings", []):
        print(f"  WARNING: {note[len('WARNING: '):] if note.startswith('WARNING: ') else note}")
    print(f"  wrote {out / 'posterior.nc'}, {out / 'summary.json'}"
          + (f", {out / 'dashboard.html'}" if "dashboard" in summary else ""))


def _ci95_sigma(ci: Any) -> float | None:
    """σ of a normal posterior with this 95 % interval (its half-width / 1.96)."""
    if isinstance(ci, list | tuple) and len(ci) == 2 and None not in ci:
        return 0.5 * (float(ci[1]) - float(ci[0])) / SIGMA_PER_HALF_WIDTH_95
    return None


def _plain(x: Any, spec: str) -> str:
    """``x`` with ``spec``, or ``nan``/``none`` for what is not a finite number."""
    if x is None:
        return "none"
    try:
        value = float(x)
    except (TypeError, ValueError):
        return str(x)
    return f"{value:{spec}}" if math.isfinite(value) else str(value)
