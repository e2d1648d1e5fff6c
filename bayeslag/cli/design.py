"""``bayeslag design``: which candidate source best tells the dispersion cards apart."""

from __future__ import annotations

import argparse
from pathlib import Path

from bayeslag.cli._common import (
    CLIError,
    add_cosmology_options,
    cosmology,
    csv_list,
    finite_float,
    nonnegative_int,
    positive_int,
    print_json,
    seed,
)
from bayeslag.cli._help import add_command
from bayeslag.cli._progress import add_progress_option, progress_enabled, write_line

__all__ = ["register", "run"]

_PAPER = "JP,SpaM,RekaP,CInd,DSR1,DSR2"
_OBSERVED = "mkn501_magic2005,pks2155_hess2006,grb190114c_magic,grb090510_lat"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``design`` sub-command."""
    p = add_command(sub, "design", help="expected discrimination between cards if a "
                    "candidate source were added (planning observations)",
                    description="For the sources already observed and each candidate source "
                    "(a source card at a redshift with an expected number of events), the "
                    "expected ln B(A vs B) and likelihood-ratio significance of every ordered "
                    "pair of cards (A true, its lag injected): the Asimov (expected likelihood "
                    "curves) and Fisher paths always, simulated realisations with "
                    "--realizations; a scan of one candidate over redshift (Fisher path, "
                    "fig_design_scan.png) and the redshift sampling of a fixed total "
                    "of events that maximises the smallest discrimination over the pairs.",
                    examples=[("the committed results (results/design: 20 simulated "
                               "realisations per card)",
                               "bayeslag design --observed " + _OBSERVED + " --candidates "
                               "examples/design/candidates.toml --models " + _PAPER
                               + " --realizations 20 --out results/design"),
                              ("no simulation, three cards, JSON on stdout",
                               "bayeslag design --observed grb090510_lat --candidates "
                               "examples/design/candidates.toml --models JP,CInd,DSR2 "
                               "--out design-quick --json")])
    p.add_argument("--observed", default=_OBSERVED, metavar="CARD[,CARD...]",
                   help="source cards already observed, names or paths ('' for none; "
                   "default: the paper's four)")
    p.add_argument("--observed-boost", type=finite_float, default=1.0, metavar="B",
                   help="factor on the observed cards' numbers of events (default 1; the "
                   "paper's boosted sets: 10)")
    p.add_argument("--candidates", required=True, metavar="FILE",
                   help="candidates file: TOML [[candidate]] tables or CSV with columns "
                   "name,card,redshift,num_events (card: a built-in name or a path relative "
                   "to the file); a TOML candidate may also give its own window, signal (template, "
                   "spectrum), backgrounds or e_ref tables, replacing the card's")
    p.add_argument("--models", default=_PAPER, metavar="M1,M2,...",
                   help=f"λ-only cards of one order (default: {_PAPER})")
    p.add_argument("--lambda", dest="lam", type=finite_float, default=None, metavar="LAMBDA",
                   help="injected λ [s TeV^-I] under each true card (default: Λ = E_P, "
                   "34.62 s/TeV at H0 = 73)")
    p.add_argument("--realizations", type=nonnegative_int, default=0, metavar="R",
                   help="simulated realisations per true card (default 0: the Asimov and "
                   "Fisher paths only)")
    p.add_argument("--prior", default="default", metavar="default|HALF_WIDTH",
                   help="uniform λ prior: the study's per-card default, or one half-width "
                   "[s TeV^-I] for all cards (default: default)")
    p.add_argument("--toys", type=positive_int, default=2000, metavar="N",
                   help="Gaussian realisations of the Fisher path's spread (default 2000)")
    p.add_argument("--scan", default=None, metavar="NAME",
                   help="candidate whose card is moved over --scan-z (default: the first)")
    p.add_argument("--scan-z", default=None, metavar="Z1,Z2,...",
                   help="redshifts of the scan and of the sampling grid (default: 16 "
                   "log-spaced from 0.03 to 4)")
    p.add_argument("--sampling-events", type=positive_int, default=None, metavar="N",
                   help="total events of the redshift sampling (default: the scan "
                   "candidate's)")
    p.add_argument("--sampling-sources", default="1,2,3,4", metavar="K1,K2,...",
                   help="numbers of sources sharing them (default 1,2,3,4)")
    p.add_argument("--seed", type=seed, default=2026, help="seed of the realisations")
    add_cosmology_options(p)
    add_progress_option(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an output folder that holds another run's results")
    p.add_argument("--json", action="store_true",
                   help="print per candidate and pair the expected ln B and its spread as one "
                   "JSON object")
    p.set_defaults(run_command=run)


def _floats(text: str, option: str) -> list[float]:
    out = []
    for item in csv_list(text) or []:
        try:
            out.append(finite_float(item))
        except (argparse.ArgumentTypeError, ValueError):
            raise CLIError(f"{option}: {item!r} is not a finite number") from None
    if not out:
        raise CLIError(f"{option}: give at least one number")
    return out


def run(args: argparse.Namespace) -> int:
    """Compute the design, write --out and print the table (or JSON)."""
    from bayeslag.cards import load
    from bayeslag.physics import Z_MAX, lambda_planck
    from bayeslag.sources import load_source
    from bayeslag.study.design import DesignError, load_candidates
    from bayeslag.workflows.design import DEFAULT_SCAN_Z, run_design

    models = csv_list(args.models) or []
    if len(models) < 2:
        raise CLIError(f"--models: give at least two cards, got {args.models!r}")
    if len(set(models)) < len(models):
        raise CLIError(f"--models: a card is named twice in {args.models!r}")
    try:
        cards = [load(m) for m in models]
    except KeyError as exc:
        raise CLIError(f"--models: {exc.args[0]}") from None
    if any(c.parameters for c in cards):
        raise CLIError("--models: cards with free coefficients "
                       f"({', '.join(c.name for c in cards if c.parameters)}) are not λ-only")
    if len({c.order for c in cards}) > 1:
        raise CLIError("--models: the cards must share one order I")
    try:
        observed = [load_source(s) for s in csv_list(args.observed) or []]
    except KeyError as exc:
        raise CLIError(f"--observed: {exc.args[0]}") from None
    except (OSError, ValueError) as exc:
        raise CLIError(f"--observed: {exc}") from None
    if not args.observed_boost > 0:
        raise CLIError(f"--observed-boost must be positive, got {args.observed_boost:g}")
    try:
        candidates = load_candidates(args.candidates)
    except DesignError as exc:
        raise CLIError(f"--candidates: {exc}") from None
    if args.scan is not None and args.scan not in [c.name for c in candidates]:
        raise CLIError(f"--scan: no candidate {args.scan!r} in {args.candidates}; candidates: "
                       f"{', '.join(c.name for c in candidates)}")
    scan_z = DEFAULT_SCAN_Z if args.scan_z is None else _floats(args.scan_z, "--scan-z")
    bad = [z for z in scan_z if not 0 < z <= Z_MAX]
    if bad:
        raise CLIError(f"--scan-z: redshifts must be in (0, {Z_MAX:g}], got {bad}")
    ks = [int(k) for k in _floats(args.sampling_sources, "--sampling-sources")]
    if any(k < 1 or k > 6 for k in ks):
        raise CLIError(f"--sampling-sources: each K must be 1..6, got {args.sampling_sources}")
    prior: str | float = args.prior
    if prior != "default":
        try:
            prior = float(prior)
        except ValueError:
            raise CLIError(f"--prior: 'default' or a half-width in s/TeV^I, got "
                           f"{args.prior!r}") from None
        if not (prior > 0 and prior < float("inf")):
            raise CLIError(f"--prior: the half-width must be positive and finite, got "
                           f"{args.prior!r}")
    if args.realizations == 1:
        raise CLIError("--realizations: 0 (no simulation) or at least 2")
    cosmo = cosmology(args)
    lam = args.lam if args.lam is not None else lambda_planck(cards[0].order, cosmo.H0)
    show = progress_enabled(args)

    def note(text: str) -> None:
        if show:
            write_line(f"design: {text}")

    try:
        res = run_design(observed, candidates, [c.name for c in cards], out_dir=args.out,
                         lam=lam, observed_boost=args.observed_boost,
                         realizations=args.realizations, prior=prior, seed=args.seed,
                         num_toys=args.toys, scan=args.scan, scan_z=scan_z,
                         sampling_events=args.sampling_events, sampling_sources=ks,
                         cosmo=cosmo, command=getattr(args, "argv", None),
                         overwrite=args.overwrite, progress=note)
    except DesignError as exc:
        raise CLIError(str(exc)) from None
    if args.json:
        out = {"lambda": lam, "models": [c.name for c in cards], "candidates": {}}
        for g, block in res["groups"].items():
            entry = {}
            for key, v in block["fisher"].items():
                c = block["asimov"][key]
                row = {"asimov_log_bayes_factor": c["log_bayes_factor"],
                       "asimov_significance": c["significance"],
                       "fisher_log_bayes_factor": v["asimov"]["log_bayes_factor"],
                       "fisher_significance": v["asimov"]["significance"],
                       "log_bayes_factor": v["toys"]["log_bayes_factor"]}
                if "simulated" in block:
                    row["simulated_log_bayes_factor"] = block["simulated"][key][
                        "log_bayes_factor"]
                    row["simulated_significance"] = block["simulated"][key]["significance"]
                entry[key] = row
            out["candidates"][g] = entry
        out["sampling"] = res["sampling"]["by_num_sources"]
        out["out"] = str(Path(args.out))
        print_json(out)
    else:
        print(f"design written to {args.out} ({res['wall_s']} s); Asimov LR significance "
              "[σ] of the true card (row) against each alternative, per candidate:")
        for g, block in res["groups"].items():
            worst = min(block["asimov"].items(), key=lambda kv: kv[1]["significance"])
            print(f"  {g}: smallest {worst[1]['significance']:.2f} σ "
                  f"({worst[0].replace('|', ' vs ')})")
        for k, v in res["sampling"]["by_num_sources"].items():
            print(f"  sampling K = {k}: best z = {', '.join(f'{z:g}' for z in v['best_redshifts'])}"
                  f", smallest {v['best_min_significance']:.2f} σ")
    return 0
