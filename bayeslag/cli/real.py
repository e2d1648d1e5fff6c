"""``bayeslag real``: the real-data analyses of the README (three sources, the paper's cards)."""

from __future__ import annotations

import argparse
import os

from bayeslag.cli._common import (
    CLIError,
    add_cosmology_options,
    cosmology,
    csv_list,
    parts_list,
    print_json,
)
from bayeslag.cli._help import add_command
from bayeslag.cli._progress import StepBar, add_progress_option, progress_enabled

__all__ = ["register", "run"]

_PARTS = ("grb090510-lat", "grb080916c-lat", "hess-dr1-pks2155", "combined", "selection")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``real`` sub-command."""
    p = add_command(sub, "real", help="the real-data analyses: cards built from the Fermi-LAT "
                    "and H.E.S.S. photon lists, limits, posteriors and Bayes factors",
                    description="The real-data analyses of the README: source cards built "
                    "from the Fermi-LAT photon lists of GRB 090510 and GRB 080916C and the "
                    "H.E.S.S. DL3 DR1 runs of PKS 2155-304, their limits, posteriors and Bayes "
                    "factors under the paper's cards, the three combined, and the selection "
                    "study; one folder per part in --out.",
                    examples=[("every part", "bayeslag real --data ../shared/data "
                               "--out results/real"),
                              ("GRB 090510 alone, two cards",
                               "bayeslag real --data ../shared/data --out real-grb "
                               "--parts grb090510-lat --models JP,DSR2")])
    p.add_argument("--data", metavar="DIR", default=os.environ.get("BAYESLAG_DATA_DIR"),
                   help="folder with fermi-lat-grbs/ and hess-dl3-dr1-pks2155/ "
                   "(default: $BAYESLAG_DATA_DIR)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="parent folder: one sub-folder per part")
    p.add_argument("--parts", default=",".join(_PARTS), metavar="LIST",
                   help=f"comma list of {', '.join(_PARTS)} (default: all)")
    p.add_argument("--models", default=None, metavar="M1,M2,...",
                   help="comma list of cards (default: the paper's six)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an output folder that holds another run's results")
    add_progress_option(p)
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
    parts = parts_list(args.parts, _PARTS)
    models = csv_list(args.models) or list(PAPER_MODELS)

    show = progress_enabled(args)
    with StepBar("real", None, show) as bar:  # counts real_data's units
        def log(text: str) -> None:  # through the bar, which it would otherwise break
            bar.write(text, file=sys.stderr if args.json else sys.stdout)

        bar.step(", ".join(parts))
        results = real_data(args.data, args.out, parts=parts, models=models,
                            cosmo=cosmology(args), command=getattr(args, "argv", None),
                            overwrite=args.overwrite, log=log,
                            on_progress=bar.on_progress if show else None)
    if args.json:
        print_json(results)
    else:
        print(f"wrote {args.out}", flush=True)
    return 0
