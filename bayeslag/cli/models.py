"""``bayeslag models``: the table of the dispersion-model cards."""

from __future__ import annotations

import argparse

from bayeslag.cli._common import print_json, short, table

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``models`` sub-command."""
    p = sub.add_parser("models", help="table of the dispersion-model cards")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """List the built-in dispersion cards (table, or one JSON object with ``--json``)."""
    from bayeslag.cards import available, load

    cards = [load(n) for n in available()]
    if args.json:
        print_json({"models": [
            {"name": c.name, "title": c.title, "order": c.order, "parameters": list(c.parameters),
             "defaults": list(c.defaults), "B_m": c.b_m_text(), "references": list(c.references),
             "path": c.path} for c in cards]})
        return 0
    rows = [[c.name, str(c.order), ", ".join(f"{p}={d:g}" for p, d in
                                             zip(c.parameters, c.defaults, strict=True)) or "-",
             c.b_m_text(), short(c.references[0] if c.references else "")] for c in cards]
    print(table(rows, ["name", "I", "parameters", "B_m", "reference"]))
    print("\nUse --model NAME or --model path/to/card.toml; `bayeslag models --json` for all "
          "references.")
    return 0
