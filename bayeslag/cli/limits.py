"""``bayeslag limits``: the paper's frequentist λ_min and 95 % limits."""

from __future__ import annotations

import argparse

from bayeslag.cli._common import (
    add_cosmology_options,
    add_event_options,
    card_for_order,
    cosmology,
    event_source_pairs,
    params,
    print_json,
)

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``limits`` sub-command."""
    p = sub.add_parser("limits", help="frequentist λ_min and 95 %% limits (the paper's method)")
    p.add_argument("--model", required=True, metavar="NAME|CARD.toml")
    p.add_argument("--param", action="append", metavar="NAME=VALUE")
    add_event_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_cosmology_options(p)
    p.set_defaults(run_command=run)


def _fmt(x: float | None) -> str:
    return "unbounded" if x is None else f"{x:.6g}"


def run(args: argparse.Namespace) -> int:
    """Profile the likelihood and print λ_min, the 3.84 limits and the limits on Λ."""
    from bayeslag.frequentist import lag_limits

    pairs = event_source_pairs(args)
    card = card_for_order(args.model, None)
    result = lag_limits(pairs, card, params=params(args.param) or None, cosmo=cosmology(args))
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
    for note in result.notes:
        print(f"  note: {note}")
    return 0
