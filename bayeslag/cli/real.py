"""``bayeslag real``: the real-data analyses of the README (three sources, the paper's cards)."""

from __future__ import annotations

import argparse
import os

from bayeslag.cli._common import CLIError, add_cosmology_options, cosmology, csv_list, print_json

__all__ = ["register", "run"]

_PARTS = ("grb090510-lat", "grb080916c-lat", "hess-dr1-pks2155", "combined", "selection")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``real`` sub-command."""
    p = sub.add_parser("real", help="the real-data analyses: cards built from the Fermi-LAT "
                       "and H.E.S.S. photon lists, limits, posteriors and Bayes factors")
    p.add_argument("--data", metavar="DIR", default=os.environ.get("BAYESLAG_DATA_DIR"),
                   help="folder with fermi-lat-grbs/ and hess-dl3-dr1-pks2155/ "
                   "(default: $BAYESLAG_DATA_DIR)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--parts", default=",".join(_PARTS),
                   help=f"comma list of {', '.join(_PARTS)} (all)")
    p.add_argument("--models", default=None, help="comma list of cards (the paper's six)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an output folder that holds another run's results")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    add_cosmology_options(p)
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Run the chosen parts and print what each found."""
    import sys
    from pathlib import Path

    from bayeslag.cards import PAPER_MODELS
    from bayeslag.workflows.real import real_data

    if not args.data:
        raise CLIError("--data DIR: give the data folder (or set BAYESLAG_DATA_DIR)")
    if not Path(args.data).is_dir():
        raise CLIError(f"--data {args.data}: not a folder")
    parts = csv_list(args.parts) or []
    bad = [p for p in parts if p not in _PARTS]
    if bad or not parts:
        raise CLIError(f"--parts: unknown part(s) {', '.join(bad) or '(none)'}; choose from "
                       f"{', '.join(_PARTS)}")
    models = csv_list(args.models) or list(PAPER_MODELS)

    def log(text: str) -> None:
        print(text, file=sys.stderr if args.json else sys.stdout, flush=True)

    results = real_data(args.data, args.out, parts=parts, models=models,
                        cosmo=cosmology(args), command=getattr(args, "argv", None),
                        overwrite=args.overwrite, log=log)
    if args.json:
        print_json(results)
    else:
        log(f"wrote {args.out}")
    return 0
