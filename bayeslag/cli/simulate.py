"""``bayeslag simulate``: event lists of a source with an injected lag."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from bayeslag.cli._common import CLIError, card_for_order, params, print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` sub-command."""
    p = sub.add_parser("simulate", help="simulate event lists of a source with an injected lag")
    p.add_argument("--source", required=True, metavar="NAME|CARD.toml")
    p.add_argument("--model", required=True, metavar="NAME|CARD.toml",
                   help="dispersion card giving κ_*(z) and the order")
    p.add_argument("--lag", type=float, required=True, metavar="LAMBDA",
                   help="λ [s/TeV^I]; 0 for no lag (34.6 is Λ = E_P for JP at H0 = 73)")
    p.add_argument("--order", type=int, default=None,
                   help="order I; selects the card's order-I variant (JP --order 2 → JP2)")
    p.add_argument("--boost", type=float, default=1.0, help="× the card's number of events")
    p.add_argument("--realizations", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mode", choices=("fixed", "poisson"), default="fixed")
    p.add_argument("--param", action="append", metavar="NAME=VALUE")
    p.add_argument("--split", action="store_true",
                   help="one file per realisation (PATH_0000.ext, ...) instead of one file "
                   "with a realization column")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--out", required=True, metavar="PATH", help=".fits or .csv")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Simulate and write the event lists."""
    from bayeslag.events import write_events
    from bayeslag.simulate import simulate
    from bayeslag.sources import load_source

    source = load_source(args.source)
    card = card_for_order(args.model, args.order)
    if args.realizations < 1:
        raise CLIError(f"--realizations must be >= 1, got {args.realizations}")
    if not args.boost > 0:
        raise CLIError(f"--boost must be > 0, got {args.boost}")
    if not math.isfinite(args.lag):
        raise CLIError(f"--lag must be finite, got {args.lag}")
    out = Path(args.out)
    if out.suffix.lower() not in (".fits", ".fit", ".csv", ".tsv", ".gz"):
        raise CLIError(f"--out must end in .fits or .csv (got {out.name})")
    batch = simulate(args.seed, source, card, args.lag, boost=args.boost,
                     num_realizations=args.realizations, mode=args.mode,
                     params=params(args.param) or None)
    written = []
    if args.split and args.realizations > 1:
        suffix = "".join(out.suffixes)
        stem = out.name[: -len(suffix)] if suffix else out.name
        for i in range(batch.num_realizations):
            target = out.with_name(f"{stem}_{i:04d}{suffix}")
            written.append(write_events(batch.event_list(i), target, overwrite=args.overwrite))
    else:
        lst = batch.event_list(0) if args.realizations == 1 else batch.to_event_list()
        written.append(write_events(lst, out, overwrite=args.overwrite))
    summary = {"source": source.name, "model": card.name, "order": card.order,
               "lambda": args.lag, "boost": args.boost, "realizations": args.realizations,
               "mode": args.mode, "seed": args.seed,
               "num_events": [int(c) for c in batch.counts],
               "files": [str(w) for w in written]}
    if args.json:
        print_json(summary)
    else:
        for w in written:
            print(f"wrote {w}")
    return 0
