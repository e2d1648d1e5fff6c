"""``bayeslag sources``: the table of the source cards."""

from __future__ import annotations

import argparse

from bayeslag.cli._common import print_json
from bayeslag.cli._format import fit_table
from bayeslag.cli._help import add_command

__all__ = ["TABLE_WIDTH", "register", "run"]

#: Width of the table [characters] (a 100-column terminal).
TABLE_WIDTH = 100


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sources`` sub-command."""
    p = add_command(sub, "sources", help="table of the source cards",
                    description="Table of the built-in source cards: instrument, redshift, "
                    "the observed window in time and energy, the number of events, the "
                    "emission template, the background fraction, and whether the card "
                    "approximates the published observation.",
                    examples=[("", "bayeslag sources"),
                              ("every field, one JSON object", "bayeslag sources --json")])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """List the built-in source cards (table, or one JSON object with ``--json``)."""
    from bayeslag.sources import available_sources, load_source

    cards = [load_source(n) for n in available_sources()]
    if args.json:
        print_json({"sources": [
            {"name": c.name, "title": c.title, "instrument": c.instrument,
             "redshift": c.redshift, "t_min_s": c.t_min, "t_max_s": c.t_max,
             "e_min_tev": c.e_min, "e_max_tev": c.e_max, "num_events": c.num_events,
             "e_ref_tev": c.e_ref, "template": c.template_kind, "spectrum": c.spectrum_kind,
             "backgrounds": [{"name": n, "fraction": f} for n, f, _ in c.backgrounds],
             "approximate": c.approximate, "note": c.note, "references": list(c.references),
             "path": c.path} for c in cards]})
        return 0
    # a pulsar (issue 17) shows its distance and its phase window
    rows = [[c.name, c.instrument,
             f"{c.redshift:g}" if c.pulsar is None else f"{c.distance_kpc:g} kpc",
             f"{c.t_min:g}-{c.t_max:g}" if c.pulsar is None
             else f"φ {c.pulsar.phase_min:g}-{c.pulsar.phase_max:g}",
             f"{c.e_min:g}-{c.e_max:g}", str(c.num_events), c.template_kind,
             f"{1 - c.signal_fraction:.3g}", "yes" if c.approximate else "no"] for c in cards]
    # at most 100 columns (as `bayeslag models`): the template kind wraps after "_"
    print(fit_table(rows, ["name", "instrument", "z", "window [s]", "E [TeV]", "events",
                           "template", "bkg", "approx"], width=TABLE_WIDTH, wrap={6: 8},
                    separators=(" ", "_")))
    return 0
