"""``bayeslag events``: the summary of an event file (several DL3 runs are concatenated)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bayeslag.cli._common import (
    CLIError,
    check_outputs,
    finite_float,
    print_json,
    read_event_file,
)
from bayeslag.cli._help import add_command
from bayeslag.cli._selection import add_selection_options, apply_selection_args

__all__ = ["register", "run"]



def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``events`` sub-command."""
    p = add_command(sub, "events", help="summary of an event file (FITS DL3/FT1, CSV); several "
                    "DL3 runs are concatenated",
                    examples=[("a simulated or observed photon list",
                               "bayeslag events grb.fits"),
                              ("H.E.S.S. DL3 runs: the ON region, a light curve of 300 s bins",
                               "bayeslag events hess-dl3-dr1-pks2155/data/*.fits.gz "
                               "--on-region 0.11 --light-curve pks2155-lc"),
                              ("a Fermi-LAT list: PSF region, window around the trigger, "
                               "selected events written",
                               "bayeslag events GRB090510_LAT_photons.csv --time-unit s "
                               "--energy-unit MeV --direction-unit deg --ra 333.553 "
                               "--dec -26.5975 --on-region psf --reference-time 263607781.971 "
                               "--t-window=-1:5 --out grb090510-selected.csv")])
    p.add_argument("path", nargs="+", help="event file(s): FITS DL3/FT1 or CSV; several DL3 "
                   "runs are concatenated")
    p.add_argument("--t-start", type=finite_float, default=None,
                   help="time window start [s, in the file's frame]; not with --t-window")
    p.add_argument("--t-stop", type=finite_float, default=None,
                   help="time window stop [s, in the file's frame]; not with --t-window")
    p.add_argument("--out", metavar="PATH", default=None,
                   help="write the selected events (CSV or FITS by the extension), atomically")
    p.add_argument("--light-curve", metavar="PATH",
                   help="write a light curve: PATH.png, PATH.pdf and PATH.provenance.json")
    p.add_argument("--overwrite", action="store_true",
                   help="replace existing --out and --light-curve files (PNG, PDF, "
                   "provenance)")
    p.add_argument("--bin-width", type=finite_float, default=300.0, metavar="S",
                   help="light-curve bin [s]")
    p.add_argument("--on-bad", choices=("raise", "drop"), default="raise",
                   help="rows with NaN/inf times or non-positive energies: error (default) or "
                   "drop, counted")
    p.add_argument("--time-unit", default=None, metavar="UNIT",
                   help="unit of the time column if the file has none (e.g. s)")
    p.add_argument("--energy-unit", default=None, metavar="UNIT",
                   help="unit of the energy column if the file has none (e.g. TeV, MeV)")
    p.add_argument("--direction-unit", default=None, metavar="UNIT",
                   help="unit of the RA/DEC columns if the file has none (e.g. deg)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_selection_options(p)
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Read, select and summarise the events; optionally draw their light curve."""
    from bayeslag.events import (
        HESS_DR1_ATTRIBUTION,
        read_dl3_runs,
        select_time,
        summarize,
        write_events,
    )

    paths = args.path
    if (args.t_start is not None or args.t_stop is not None) and (
            args.t_window is not None or args.reference_time is not None):
        raise CLIError("--t-start/--t-stop (in the file's frame) cannot be combined with "
                       "--t-window/--reference-time; use --t-window LO:HI")
    if args.out:
        check_outputs([args.out], args.overwrite, "--out")
    if args.light_curve:
        lc = Path(args.light_curve)
        check_outputs([lc.with_suffix(".png"), lc.with_suffix(".pdf"),
                       lc.with_name(lc.stem + ".provenance.json")], args.overwrite,
                      "--light-curve")
    if len(paths) > 1:
        events = read_dl3_runs(paths)
    else:
        events = read_event_file(paths[0], args)
    reports: list = []
    events = apply_selection_args(events, args, reports)
    if args.t_start is not None or args.t_stop is not None:
        t = events.time
        events, _ = select_time(events, t.min() if args.t_start is None else args.t_start,
                                t.max() if args.t_stop is None else args.t_stop)
    summary = summarize(events)
    if reports:
        summary["selection_steps"] = [
            {"selection": r.selection, "criterion": r.criterion, "num_before": r.num_before,
             "num_kept": r.num_kept, "num_dropped": r.num_dropped} for r in reports]
    if args.out:
        summary["written"] = str(write_events(events, args.out, overwrite=args.overwrite))
    if args.light_curve:
        from bayeslag._internal.jsonio import write_provenance
        from bayeslag.report.figures import plot_light_curve

        hess = "hess" in " ".join(paths).lower()
        written = plot_light_curve(
            events, args.bin_width, args.light_curve,
            title=f"{summary['source'] or Path(paths[0]).name}: {summary['num_events']} events",
            attribution=HESS_DR1_ATTRIBUTION if hess else "")
        summary["light_curve"] = [str(w) for w in written]
        lc = Path(args.light_curve)
        write_provenance(lc.with_name(lc.stem + ".provenance.json"),
                         getattr(args, "argv", None),
                         config={"paths": paths, "on_region": args.on_region,
                                 "bin_width_s": args.bin_width, "t_start": args.t_start,
                                 "t_stop": args.t_stop})
    if args.json:
        print_json(summary)
        return 0
    for key, value in summary.items():
        print(f"{key:>16}: {value}")
    return 0


