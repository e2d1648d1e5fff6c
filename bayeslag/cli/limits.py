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
from bayeslag.cli._format import (
    SIGMA_PER_HALF_WIDTH_95,
    format_group,
    format_scale,
    significant_digits,
)
from bayeslag.cli._help import add_command
from bayeslag.cli._selection import add_selection_options, apply_selection_args

__all__ = ["card_params", "interval_sigma", "model_cards", "print_notes", "profile_csv",
           "register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``limits`` sub-command."""
    p = add_command(sub, "limits", help="frequentist λ_min and 95 %% limits (the paper's "
                    "method)",
                    description="The paper's frequentist analysis: the profile −2 ln L(λ), "
                    "its minimum λ_min and the 95 %% limits where it rises by 3.84, and the "
                    "limits on Λ (in GeV and in units of E_P) for subluminal and superluminal "
                    "lags. Printed numbers are rounded to the interval's precision; --json "
                    "keeps every digit.",
                    examples=[("the limits of GRB 090510 under three cards",
                               "bayeslag limits --events grb.fits --source grb090510_lat "
                               "--model JP,SpaM,DSR2"),
                              ("two sources combined, the profile written as CSV",
                               "bayeslag limits --events grb.fits --source grb090510_lat "
                               "--events mkn501.fits --source mkn501_magic2005 --model JP "
                               "--profile-out profile.csv")])
    p.add_argument("--model", required=True, action="append", metavar="NAME|CARD.toml[,...]",
                   help="dispersion card(s): a name or a card file; several as a comma list "
                   "(--model JP,SpaM,RekaP,CInd,DSR1,DSR2) or repeated; one source is profiled "
                   "once in μ = λκ for all of them")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="a card parameter's value (repeatable; default: the card's "
                   "defaults); with several cards it applies to every card that has the "
                   "parameter")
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
    from bayeslag.frequentist import ProfileError, lag_limits, lag_limits_many

    if args.profile_out is not None:
        check_outputs([args.profile_out], args.overwrite, "--profile-out")
    cards = model_cards(args.model)
    if args.profile_out is not None and len(cards) > 1:
        raise CLIError("--profile-out writes the profile of one card; give one --model")
    pairs = event_source_pairs(args, select=apply_selection_args)
    given = params(args.param)
    try:
        if len(cards) == 1:
            results = [lag_limits(pairs, cards[0], params=given or None,
                                  cosmo=cosmology(args))]
        else:
            results = lag_limits_many(pairs, cards, params=card_params(cards, given),
                                      cosmo=cosmology(args))
    except ProfileError as exc:
        raise CLIError(str(exc)) from None
    if args.profile_out is not None:
        atomic_write_text(args.profile_out, profile_csv(results[0]))
    if args.json:
        dicts = [r.to_dict() for r in results]
        print_json(dicts[0] if len(cards) == 1 else dicts)
        return 0
    for result in results:
        _print_result(result)
    if args.profile_out is not None:
        print(f"  wrote {args.profile_out}")
    return 0


def model_cards(items: list[str]) -> list[Any]:
    """The cards of the ``--model`` options: names or card files, comma lists allowed.

    An item that is an existing file is one card even if its name holds a comma.
    """
    from pathlib import Path

    names: list[str] = []
    for item in items:
        if Path(item).is_file():
            names.append(item)
        else:
            parts = [p.strip() for p in item.split(",")]
            if any(not p for p in parts):
                raise CLIError(f"--model {item!r}: an empty name in the comma list")
            names += parts
    cards = [card_for_order(n, None) for n in names]
    seen: dict[str, str] = {}
    for n, c in zip(names, cards, strict=True):
        if c.name in seen:
            raise CLIError(f"--model: card '{c.name}' given twice ({seen[c.name]!r}, {n!r})")
        seen[c.name] = n
    return cards


def card_params(cards: list[Any], given: dict[str, float]) -> dict[str, dict[str, float]]:
    """``--param`` values split by card: each card gets the parameters it has."""
    out = {c.name: {k: v for k, v in given.items() if k in c.parameters} for c in cards}
    unused = sorted(k for k in given if not any(k in c.parameters for c in cards))
    if unused:
        raise CLIError(f"--param {', '.join(unused)}: no card among "
                       f"{', '.join(c.name for c in cards)} has such a parameter")
    return {k: v for k, v in out.items() if v}


def interval_sigma(lam_min: float | None, low: float | None, high: float | None
                   ) -> float | None:
    """σ of λ from the 3.84 interval: its half-width / 1.96 (one side if one is unbounded)."""
    if lam_min is None:
        return None
    if low is not None and high is not None:
        return 0.5 * (high - low) / SIGMA_PER_HALF_WIDTH_95
    side = high if high is not None else low
    return None if side is None else abs(side - lam_min) / SIGMA_PER_HALF_WIDTH_95


def _print_result(result: Any) -> None:
    """λ_min and the limits at the decimal place of σ's second digit; Λ in GeV and E_P."""
    from bayeslag.physics import PLANCK_ENERGY_GEV
    from bayeslag.sources.pulsar import NO_FIRST_ORDER

    low, high = result.lambda_lim_low, result.lambda_lim_high
    sigma = interval_sigma(result.lambda_min, low, high)
    lam_min, lo, hi, *cross = format_group(
        [result.lambda_min, low, high, *result.crossings], sigma)
    print(f"model {result.model} (order {result.order}), sources: {', '.join(result.sources)}, "
          f"{result.num_events} events, H0 = {result.H0:g}")
    print(f"  lambda_min      = {lam_min} s/TeV^{result.order}"
          + (f" (σ ≈ {format_group([sigma], sigma)[0]} from the interval)"
             if sigma is not None else ""))
    print(f"  lambda_lim_low  = {lo}")
    print(f"  lambda_lim_high = {hi}")
    blind = any(n.startswith(NO_FIRST_ORDER) for n in result.notes)
    for text, gev, side in ((hi, result.Lambda_limit_subluminal_GeV, "subluminal"),
                            (lo, result.Lambda_limit_superluminal_GeV, "superluminal")):
        if blind:  # a pulsar and a card with k₁ = 0 (see the note)
            print(f"  Lambda: no first-order constraint {side} (k₁ = 0, see the note)")
            continue
        print(f"  Lambda > {format_scale(gev, PLANCK_ENERGY_GEV, significant_digits(text))} "
              f"{side}")
    if len(result.crossings) > 2:
        print(f"  crossings of L_min + 3.84: {', '.join(cross)}")
    print_notes(result.notes)
