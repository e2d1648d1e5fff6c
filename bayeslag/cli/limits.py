"""``bayeslag limits``: the paper's frequentist λ_min and 95 % limits."""

from __future__ import annotations

import argparse
from typing import Any

from bayeslag.cli._common import (
    CLIError,
    add_cosmology_options,
    add_event_options,
    card_for_order,
    check_outputs,
    cosmology,
    event_source_pairs,
    params,
    print_json,
)
from bayeslag.cli._selection import add_selection_options, apply_selection_args

__all__ = ["print_notes", "profile_csv", "register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``limits`` sub-command."""
    p = sub.add_parser("limits", help="frequentist λ_min and 95 %% limits (the paper's method)")
    p.add_argument("--model", required=True, metavar="NAME|CARD.toml")
    p.add_argument("--param", action="append", metavar="NAME=VALUE")
    add_event_options(p)
    add_selection_options(p)
    p.add_argument("--profile-out", metavar="PATH", default=None,
                   help="write the profile −2 ln L on the scan grid as CSV (lambda, neg2logL, "
                   "delta_neg2logL)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --profile-out file (once the new one is complete)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_cosmology_options(p)
    p.set_defaults(run_command=run)


def _fmt(x: float | None) -> str:
    return "unbounded" if x is None else f"{x:.6g}"


def profile_csv(result: Any) -> str:
    """The text of the ``--profile-out`` file of a :class:`bayeslag.frequentist.LagLimits`.

    Comment lines (``#``) with the model, order, sources, κ_*, H0 and L_min, then the header
    ``lambda [s/TeV^I],neg2logL,delta_neg2logL`` and one row per scan point in increasing λ
    (``%.17g``: the library's float64 values exactly; ``inf``/``nan`` where −2 ln L is not
    finite). ``delta_neg2logL`` = neg2logL − neg2logL_min.
    """
    lam, values = result.profile.arrays()
    lines = [
        "# bayeslag limits: profile -2 ln L on the scan grid",
        f"# model: {result.model}",
        f"# order: {result.order}",
        f"# sources: {', '.join(result.sources)}",
        f"# kappa_star: {', '.join(repr(k) for k in result.kappa_star)}",
        f"# H0: {result.H0!r}",
        f"# neg2logL_min: {result.neg2logL_min!r}",
        f"# num_rows: {lam.size}",
        f"lambda [s/TeV^{result.order}],neg2logL,delta_neg2logL",
    ]
    lines += [f"{x:.17g},{v:.17g},{v - result.neg2logL_min:.17g}"
              for x, v in zip(lam.tolist(), values.tolist(), strict=True)]
    return "\n".join(lines) + "\n"


def print_notes(notes: Any, indent: str = "  ") -> None:
    """Print notes: ``WARNING: ...`` notes as warning lines, the others as ``note: ...``."""
    for note in notes:
        if note.startswith("WARNING: "):
            print(f"{indent}WARNING: {note[len('WARNING: '):]}")
        else:
            print(f"{indent}note: {note}")


def run(args: argparse.Namespace) -> int:
    """Profile the likelihood and print λ_min, the 3.84 limits and the limits on Λ."""
    from bayeslag._internal.jsonio import atomic_write_text
    from bayeslag.frequentist import ProfileError, lag_limits

    if args.profile_out is not None:
        check_outputs([args.profile_out], args.overwrite, "--profile-out")
    pairs = event_source_pairs(args, select=apply_selection_args)
    card = card_for_order(args.model, None)
    try:
        result = lag_limits(pairs, card, params=params(args.param) or None,
                            cosmo=cosmology(args))
    except ProfileError as exc:
        raise CLIError(str(exc)) from None
    if args.profile_out is not None:
        atomic_write_text(args.profile_out, profile_csv(result))
    out = result.to_dict()
    if args.json:
        print_json(out)
        return 0
    print(f"model {result.model} (order {result.order}), sources: {', '.join(result.sources)}, "
          f"{result.num_events} events, H0 = {result.H0:g}")
    print(f"  lambda_min      = {_fmt(result.lambda_min)} s/TeV^{result.order}")
    print(f"  lambda_lim_low  = {_fmt(result.lambda_lim_low)}")
    print(f"  lambda_lim_high = {_fmt(result.lambda_lim_high)}")
    print(f"  Lambda > {_fmt(result.Lambda_limit_subluminal_GeV)} GeV "
          f"({_fmt(result.Lambda_limit_subluminal_EP)} E_P) subluminal")
    print(f"  Lambda > {_fmt(result.Lambda_limit_superluminal_GeV)} GeV "
          f"({_fmt(result.Lambda_limit_superluminal_EP)} E_P) superluminal")
    if len(result.crossings) > 2:
        print(f"  crossings of L_min + 3.84: {', '.join(f'{c:.6g}' for c in result.crossings)}")
    print_notes(result.notes)
    if args.profile_out is not None:
        print(f"  wrote {args.profile_out}")
    return 0
