"""``bayeslag compare``: evidences and Bayes factors between cards, with a report."""

from __future__ import annotations

import argparse
import json

from bayeslag.cli._common import (
    add_cosmology_options,
    add_event_options,
    add_intrinsic_options,
    check_counts,
    cosmology,
    csv_list,
    event_source_pairs,
    profile_scan_warnings,
    seed,
    set_host_devices,
    warn_now,
)
from bayeslag.cli._selection import add_selection_options, apply_selection_args

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` sub-command."""
    p = sub.add_parser("compare", help="evidences and Bayes factors between cards "
                       "(nested sampling, bridge sampling, quadrature) with a report")
    p.add_argument("--models", required=True, metavar="M1,M2,...",
                   help="comma list of cards (the first is the reference); 'nolag' is λ = 0")
    p.add_argument("--evidence", default="quadrature,bridge,nested", metavar="METHODS",
                   help="comma list of quadrature, bridge, nested (default: all three)")
    p.add_argument("--prior", metavar="FILE", default=None)
    add_intrinsic_options(p)
    p.add_argument("--lambda-prior", metavar="SPEC", default=None,
                   help="as in bayeslag fit; default: one uniform prior for all cards")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an output folder that holds another run's results (as a "
                   "whole, once this run is complete)")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--num-warmup", type=int, default=1000)
    p.add_argument("--num-samples", type=int, default=1000)
    p.add_argument("--num-chains", type=int, default=4)
    p.add_argument("--num-live", type=int, default=500, help="nested-sampling live points")
    p.add_argument("--no-per-source", action="store_true",
                   help="skip the per-source ln B (quadrature)")
    add_event_options(p)
    add_selection_options(p)
    p.add_argument("--progress", action="store_true", help="NUTS progress bars")
    add_cosmology_options(p)
    p.add_argument("--json", action="store_true",
                   help='print one JSON object {"reference", "results": [...]}')
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Compare the cards and write the report."""
    set_host_devices(int(args.num_chains))
    from bayeslag.compare import full_json, result_json
    from bayeslag.workflows.compare import run_compare

    models = csv_list(args.models) or []
    methods = [m.lower() for m in csv_list(args.evidence) or []]
    check_counts(args, ("num_warmup", "num_samples", "num_chains", "num_live"),
                 "{option} must be positive, got {value}")
    pairs = event_source_pairs(args, select=apply_selection_args)
    scan_notes = profile_scan_warnings(pairs, models, None, cosmology(args))
    warn_now("compare", scan_notes)
    result, paths = run_compare(pairs, models, out_dir=args.out, methods=methods,
                                prior_file=args.prior, lambda_prior=args.lambda_prior,
                                seed=args.seed, num_warmup=args.num_warmup,
                                num_samples=args.num_samples, num_chains=args.num_chains,
                                num_live=args.num_live, per_source=not args.no_per_source,
                                progress=args.progress, cosmo=cosmology(args),
                                command=getattr(args, "argv", None),
                                overwrite=args.overwrite, intrinsic=args.intrinsic,
                                likelihood=args.likelihood)
    if args.json:
        doc = result_json(result)
        if scan_notes:
            doc["profile_warnings"] = scan_notes
        print(json.dumps(doc))
    else:
        full = full_json(result)
        print(f"reference {result.reference}; sources {', '.join(result.sources)}")
        for r in full["readings"]:
            print(f"  ln B({result.reference} vs {r['favoured_vs']}) = "
                  f"{r['log_bayes_factor_reference_vs_model']:.3f} ± {r['error']:.3f}: "
                  f"{r['reading']}")
        for note in scan_notes:
            print(f"  WARNING: {note[len('WARNING: '):]}")
        for note in result.config.get("notes", []):
            if note.startswith("one source"):
                print(f"  note: {note}")
        print(f"  wrote {paths['markdown']}, {paths['html']}, {paths['evidence']}")
    return 0
