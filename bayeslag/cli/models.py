"""``bayeslag models``: the table of the dispersion-model cards."""

from __future__ import annotations

import argparse
import shutil
import sys

from bayeslag.cli._common import print_json
from bayeslag.cli._format import fit_table, short_reference
from bayeslag.cli._help import add_command
from bayeslag.cli._progress import is_terminal

__all__ = ["TABLE_WIDTH", "register", "run", "table_width"]

#: Width of the table when stdout is not a terminal (a file, a pipe, a notebook).
TABLE_WIDTH = 100


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``models`` sub-command."""
    p = add_command(sub, "models", help="table of the dispersion-model cards",
                    description="Table of the dispersion-model cards: name, order I, "
                    "parameters with their defaults, the coefficient functions B_m(z) "
                    "(HI = H(z)·I(z), PHYSICS.md) and the first reference, shortened "
                    "(--json: every reference in full).",
                    examples=[("", "bayeslag models"),
                              ("every field, one JSON object", "bayeslag models --json")])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run_command=run)


def table_width() -> int:
    """The terminal's width when stdout is one (at least 60), else :data:`TABLE_WIDTH`."""
    if is_terminal(sys.stdout):
        return max(60, shutil.get_terminal_size((TABLE_WIDTH, 24)).columns)
    return TABLE_WIDTH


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
             c.b_m_text(), short_reference(c.references[0]) if c.references else ""]
            for c in cards]
    print(fit_table(rows, ["name", "I", "parameters", "B_m", "reference"],
                    width=table_width(), wrap={2: 12, 3: 36, 4: 24}))
    print("\nUse --model NAME or --model path/to/card.toml; `bayeslag models --json` for all "
          "references.")
    return 0
