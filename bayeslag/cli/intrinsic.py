"""``bayeslag intrinsic``: the intrinsic-lag study of results/intrinsic/ (simulated sources)."""

from __future__ import annotations

import argparse
import os

from bayeslag.cli._common import CLIError, parts_list, print_json, seed, set_host_devices
from bayeslag.cli._help import add_command
from bayeslag.cli._progress import StepBar, add_progress_option, progress_enabled

__all__ = ["register", "run"]

_PARTS = ("degeneracy", "misspecification", "discrimination", "template", "real")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``intrinsic`` sub-command."""
    p = add_command(sub, "intrinsic", help="what source-intrinsic lags do to a lag analysis: "
                    "degeneracy, misspecification, discrimination (simulated sources)",
                    description="The intrinsic-lag study of results/intrinsic/: the λ-τ "
                    "degeneracy of one source and its lifting by several redshifts, a lag "
                    "faked by intrinsic lags and its cure, discrimination between cards with "
                    "intrinsic lags marginalised, template systematics, and (with --data) the "
                    "real sources; one sub-folder per part in --out.",
                    examples=[("a smoke run: short chains, one realisation",
                               "bayeslag intrinsic --quick --out intrinsic-quick"),
                              ("the committed results, and the real-data part",
                               "bayeslag intrinsic --out results/intrinsic "
                               "--parts degeneracy,misspecification,discrimination,template,real "
                               "--data ../shared/data")])
    p.add_argument("--out", required=True, metavar="DIR",
                   help="parent folder: one sub-folder per part")
    p.add_argument("--parts", default=",".join(_PARTS[:4]), metavar="LIST",
                   help=f"comma list of {', '.join(_PARTS)} (default: all but 'real', which "
                        "needs --data)")
    p.add_argument("--quick", action="store_true", help="short chains, one realisation")
    p.add_argument("--data", metavar="DIR", default=os.environ.get("BAYESLAG_DATA_DIR"),
                   help="real-data folder for the 'real' part (default: $BAYESLAG_DATA_DIR)")
    p.add_argument("--seed", type=seed, default=2026, help="seed of the simulations")
    p.add_argument("--realizations", "--realisations", dest="realisations", type=int,
                   default=3, metavar="R",
                   help="JP-injected realisations of the discrimination part")
    p.add_argument("--lambda0", type=float, default=10.0, metavar="LAMBDA",
                   help="JP lag [s/TeV] the intrinsic lags mimic (misspecification)")
    p.add_argument("--num-chains", type=int, default=4, metavar="N",
                   help="NUTS chains (--quick: 2)")
    add_progress_option(p)
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Run the chosen parts and print their tables."""
    parts = parts_list(args.parts, _PARTS)
    if args.realisations < 1:
        raise CLIError(f"--realisations must be >= 1, got {args.realisations}")
    if args.num_chains < 2:
        raise CLIError(f"--num-chains must be >= 2, got {args.num_chains}")
    if "real" in parts and not args.data:
        raise CLIError("--parts real needs --data DIR (or BAYESLAG_DATA_DIR)")
    set_host_devices(int(args.num_chains))
    from bayeslag.workflows.intrinsic import run_intrinsic

    results = {}
    with StepBar("intrinsic", len(parts), progress_enabled(args)) as bar:
        for part in parts:  # one part at a time (each writes its own folder): a bar per part
            bar.step(f"part {part}")
            results.update(run_intrinsic(args.out, parts=[part], quick=args.quick,
                                         seed=args.seed, lambda0=args.lambda0,
                                         realisations=args.realisations,
                                         num_chains=args.num_chains,
                                         command=getattr(args, "argv", None),
                                         data_dir=args.data))
    if args.json:
        print_json(results)
    else:
        for part, res in results.items():
            print(f"{part} ({res['wall_s']} s):")
            for line in res["table"]:
                print("  " + line)
    return 0
