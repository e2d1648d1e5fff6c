"""``bayeslag pulsar``: the pulsar study of results/pulsar/ (a MAGIC-like Crab, simulated)."""

from __future__ import annotations

import argparse

from bayeslag.cli._common import CLIError, parts_list, print_json, seed
from bayeslag.cli._help import add_command
from bayeslag.cli._progress import StepBar, add_progress_option, progress_enabled

__all__ = ["register", "run"]

_PARTS = ("slopes", "crab", "combination")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``pulsar`` sub-command."""
    p = add_command(sub, "pulsar", help="pulsars: k₁ = dκ_*/dz(0) per card, the MAGIC Crab "
                    "limits reproduced, and what a pulsar adds to the paper's combination",
                    description="The pulsar study of results/pulsar/: the slope k₁ of κ_* at "
                    "z = 0 of every card (a pulsar's lag is k₁ (I+1)/2 (d/c) E^I/Λ^I, H0-free), "
                    "the MAGIC 2017 Crab set-up (crab_magic) simulated without a lag with its "
                    "median 95 %% limits against the published ones, and the discrimination "
                    "between JP and the other cards (ln B, likelihood-ratio significance) with "
                    "and without the pulsar on JP-lag realisations of the paper's four sources.",
                    examples=[("a smoke run", "bayeslag pulsar --out pulsar-quick "
                               "--realizations 4 --combination-realizations 2"),
                              ("the committed results", "bayeslag pulsar --out results/pulsar")])
    p.add_argument("--out", required=True, metavar="DIR", help="result folder")
    p.add_argument("--source", default="crab_magic", metavar="NAME|CARD.toml",
                   help="the pulsar card (default crab_magic)")
    p.add_argument("--parts", default=",".join(_PARTS), metavar="LIST",
                   help=f"comma list of {', '.join(_PARTS)} (default: all)")
    p.add_argument("--realizations", type=int, default=50, metavar="R",
                   help="realisations of the Crab limit reproduction (default 50)")
    p.add_argument("--combination-realizations", type=int, default=20, metavar="R",
                   help="realisations per injection of the combination part (default 20)")
    p.add_argument("--seed", type=seed, default=2026, help="seed of the simulations")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a folder holding another run's results")
    add_progress_option(p)
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Run the study and print its tables."""
    parts = parts_list(args.parts, _PARTS)
    for opt, value in (("--realizations", args.realizations),
                       ("--combination-realizations", args.combination_realizations)):
        if value < 1:
            raise CLIError(f"{opt} must be >= 1, got {value}")
    from bayeslag.sources import load_source
    from bayeslag.workflows.pulsar import run_pulsar

    if load_source(args.source).pulsar is None:
        raise CLIError(f"--source {args.source!r} is not a pulsar card (it has no distance_kpc "
                       "and [pulsar] table)")
    # an elapsed-time status line on stderr (the parts report no finer progress)
    with StepBar("pulsar", None, progress_enabled(args)):
        res = run_pulsar(args.out, pulsar=args.source, realizations=args.realizations,
                         combination_realizations=args.combination_realizations,
                         seed=args.seed, parts=parts, command=getattr(args, "argv", None),
                         overwrite=args.overwrite)
    if args.json:
        print_json(res)
        return 0
    print(f"wrote {args.out} ({res['wall_s']} s)")
    for r in res.get("slopes", []):
        print(f"  {r['model']:<15} k1 = {r['k1_exact']:g} (autodiff {r['k1_autodiff']:.6g}), "
              f"Δt(1 TeV, Λ = E_P) = {r['delay_1TeV_Lambda_EP_s']:.4g} s")
    for key, r in res.get("crab", {}).items():
        for side in ("subluminal", "superluminal"):
            s = r[side]
            print(f"  {key} {r['model']} {side}: median Λ > {s['median_GeV']:.3g} GeV "
                  f"(published {s['published_GeV']:.3g}, ratio {s['ratio_to_published']:.2f}; "
                  f"{s['unbounded_fraction']:.0%} unbounded, median of all "
                  f"{s['median_all_GeV']:.3g} GeV)")
    for label, inj in res.get("combination", {}).get("injections", {}).items():
        for row in inj["rows"]:
            w, p = row["without_pulsar"], row["with_pulsar"]
            print(f"  {label} JP vs {row['model']}: ln B {w['ln_B']['median']:.3g} -> "
                  f"{p['ln_B']['median']:.3g}, LR σ {w['lr_significance']['median']:.3g} -> "
                  f"{p['lr_significance']['median']:.3g}")
    return 0
