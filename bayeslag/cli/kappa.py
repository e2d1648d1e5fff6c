"""``bayeslag kappa``: κ_*(z) of a card, or the paper's Fig. 1 (``--plot``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bayeslag.cli._common import (
    CLIError,
    add_cosmology_options,
    check_outputs,
    cosmology,
    float_list,
    params,
    print_json,
    table,
)
from bayeslag.cli._help import add_command

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``kappa`` sub-command."""
    p = add_command(sub, "kappa", help="κ_*(z) of a card, or the paper's Fig. 1 (--plot)",
                    description="The dimensionless light-distance function κ_*(z) = H0 κ(z) "
                    "of a dispersion card at the given redshifts, or the paper's Fig. 1 "
                    "(--plot).",
                    examples=[("κ_* of DSR2 at three redshifts",
                               "bayeslag kappa --model DSR2 --z 0.1,0.5,1"),
                              ("a card parameter set, another cosmology",
                               "bayeslag kappa --model DSR --z 1 --param eta3=1 --H0 70"),
                              ("Fig. 1 as fig1.png and fig1.pdf",
                               "bayeslag kappa --plot fig1.png")])
    p.add_argument("--model", action="append", metavar="NAME|CARD.toml",
                   help="built-in card name or path to a card (repeat for --plot; default "
                   "with --plot: the paper's six cards)")
    p.add_argument("--z", action="append", metavar="Z", help="redshift (repeat, or comma list)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="value of a card parameter, e.g. eta3=1 (repeatable; default: the "
                   "card's defaults)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="PATH",
                   help="write Fig. 1 (κ_* of the six paper models) as PNG and PDF")
    p.add_argument("--overwrite", action="store_true",
                   help="replace existing --plot files (PNG, PDF, provenance)")
    add_cosmology_options(p)
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Print κ_*(z) of one card, and/or draw Fig. 1."""
    import numpy as np

    from bayeslag.cards import PAPER_MODELS, load
    from bayeslag.physics import kappa_star

    cosmo = cosmology(args)
    if args.plot:
        if args.param:
            raise CLIError("--param does not apply to --plot (Fig. 1 draws each card at its "
                           "default parameters); drop one of them")
        stem = Path(args.plot)
        check_outputs([stem.with_suffix(".png"), stem.with_suffix(".pdf"),
                       stem.with_name(stem.stem + ".provenance.json")], args.overwrite,
                      "--plot")
        from bayeslag._internal.jsonio import write_provenance
        from bayeslag.report.figures import plot_kappa

        models = args.model or list(PAPER_MODELS)
        for m in models:
            load(m)  # fail before drawing if a name is unknown
        paths = plot_kappa(args.plot, models=models, cosmo=cosmo)
        write_provenance(Path(args.plot).with_name(Path(args.plot).stem + ".provenance.json"),
                         getattr(args, "argv", None),
                         config={"models": models, "H0": cosmo.H0, "Om0": cosmo.Om0,
                                 "Ode0": cosmo.Ode0})
        if not args.z:
            for p in paths:
                print(f"wrote {p}", file=sys.stderr if args.json else sys.stdout)
            return 0
    if not args.model:
        raise CLIError("kappa needs --model NAME (or --plot PATH)")
    if len(args.model) > 1:
        raise CLIError("give one --model for a κ table (several only with --plot)")
    z = float_list(args.z)
    if not z:
        raise CLIError("kappa needs at least one --z REDSHIFT")
    if any(v < 0 for v in z):
        raise CLIError(f"redshifts must be >= 0, got {[v for v in z if v < 0]}")
    card = load(args.model[0])
    values_of = params(args.param)
    try:
        values = np.asarray(kappa_star(np.asarray(z), card, params=values_of or None,
                                       cosmo=cosmo))
    except KeyError as exc:
        raise CLIError(str(exc.args[0])) from None
    if args.json:
        out: dict[str, Any] = {"model": card.name, "order": card.order, "H0": cosmo.H0,
                               "Om0": cosmo.Om0, "z": z,
                               "kappa_star": [float(v) for v in values]}
        if card.parameters:
            out["parameters"] = dict(zip(card.parameters,
                                         card.parameter_vector(values_of or None).tolist(),
                                         strict=True))
        print_json(out)
        return 0
    print(f"model {card.name} (order {card.order}), H0 = {cosmo.H0:g}, Om0 = {cosmo.Om0:g}")
    print(table([[f"{zi:g}", f"{k:.10g}"] for zi, k in zip(z, values, strict=True)],
                ["z", "kappa_star"]))
    return 0
