"""``bayeslag reconstruct``: reconstruct κ_*(z) from injected lags (results/reconstruct/)."""

from __future__ import annotations

import argparse

from bayeslag.cli._common import CLIError, csv_list, print_json, seed
from bayeslag.cli._help import add_command
from bayeslag.cli._progress import StepBar, add_progress_option, progress_enabled

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``reconstruct`` sub-command."""
    p = add_command(sub, "reconstruct", help="which dispersion relation made a lag: family "
                    "coefficients, κ_*(z) bands and Bayes factors on simulated multi-source data",
                    description="Inject a lag with each paper card into boosted simulations of "
                    "the four paper sources and of a synthetic sample over 0.03 <= z <= 4; "
                    "evidences of the fixed cards and of the families (DSR, mixed, Bbasis) on "
                    "nested sub-samples, how many sources recover the true card (ln B > 3 "
                    "against every other card in >= 90 %% of realisations), and NUTS posterior "
                    "bands of κ_*(z). λ is fixed at the injected value (λ_ref) and the "
                    "coefficients carry the overall scale.",
                    examples=[("a smoke run: JP and DSR1, one realisation",
                               "bayeslag reconstruct --quick --out reconstruct-quick"),
                              ("the committed results",
                               "bayeslag reconstruct --out results/reconstruct --realizations 20")])
    p.add_argument("--out", required=True, metavar="DIR", help="result folder")
    p.add_argument("--truths", metavar="LIST", help="injected cards (default: the paper's six)")
    p.add_argument("--families", default="DSR,mixed,Bbasis", metavar="LIST",
                   help="family cards (names or paths; Bbasis is models/reconstruct/Bbasis.toml)")
    p.add_argument("--realizations", "--realisations", dest="realisations", type=int,
                   default=4, metavar="R",
                   help="realisations per injected card (default 4)")
    p.add_argument("--subsets", default="2,4,8,16", metavar="LIST",
                   help="sizes N of the nested synthetic sub-samples")
    p.add_argument("--sample", metavar="FILE", help="synthetic sample file (default "
                   "models/reconstruct/synthetic_sample.toml)")
    p.add_argument("--lambda", dest="lam", type=float, metavar="LAMBDA",
                   help="injected λ = λ_ref [s/TeV] (default 34.62: Λ = E_P for JP, H0 = 73)")
    p.add_argument("--scale", type=float, metavar="SIGMA",
                   help="prior sd of every coefficient and card amplitude (default 3)")
    p.add_argument("--seed", type=seed, default=2026, help="seed of the simulations")
    p.add_argument("--quick", action="store_true",
                   help="JP and DSR1, one realisation, subsets 2 and 16, short chains")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a folder holding another run's results")
    add_progress_option(p)
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Run the study and print the recovery table."""
    if args.realisations < 1:
        raise CLIError(f"--realisations must be >= 1, got {args.realisations}")
    try:
        subsets = [int(s) for s in csv_list(args.subsets) or []]
    except ValueError:
        raise CLIError(f"--subsets: expected a comma list of integers, got {args.subsets!r}"
                       ) from None
    if not subsets:
        raise CLIError("--subsets: give at least one size")
    families = csv_list(args.families) or []
    if not families:
        raise CLIError("--families: give at least one family card")
    from bayeslag.workflows.reconstruct import SAMPLE_FILE, run_reconstruct

    truths = csv_list(args.truths)
    steps = (len(truths) if truths else (2 if args.quick else 6)) * (
        1 if args.quick else args.realisations)
    with StepBar("reconstruct", steps, progress_enabled(args)) as bar:
        res = run_reconstruct(args.out, truths=truths, families=families,
                              realisations=args.realisations, seed=args.seed,
                              lam_inj=args.lam, sample=args.sample or SAMPLE_FILE,
                              subsets=subsets, scale=args.scale, quick=args.quick,
                              command=getattr(args, "argv", None), overwrite=args.overwrite,
                              on_step=bar.step)
    if args.json:
        slim = {"config": res["config"], "wall_s": res["wall_s"],
                "sources_needed": res["sources_needed"],
                "recovery": {t: v["recovery"] for t, v in res["truths"].items()}}
        print_json(slim)
        return 0
    subs = list(res["subsets"])
    print("recovered fraction (ln B > 3 against every other card), per sub-sample:")
    print("  injected  " + "  ".join(f"{s:>22}" for s in subs) + "  needed")
    for t, v in res["truths"].items():
        rec = v["recovery"]
        cells = "  ".join(f"{rec[s]['fraction']:>15.2f} ± {rec[s]['mc_error']:.2f}"
                          if rec[s]["mc_error"] is not None
                          else f"{rec[s]['fraction']:>22.2f}" for s in subs)
        print(f"  {t:<8}  {cells}  {v['sources_needed']}")
    print(f"wrote {args.out}/results.json, results.md, results.html, "
          + ", ".join(res["figures"].values()) + f" ({res['wall_s']} s)")
    return 0
