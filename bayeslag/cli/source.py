"""``bayeslag source build``: a source card (and its event list) from photon data.

Reads one photon list (CSV, FT1) or several DL3 runs (globs allowed; they form one source),
selects them (``--ra/--dec``, ``--on-region``, ``--reference-time``, ``--t-window``,
``--e-range``), builds the emission-time template from the ``--template-band`` photons, fits
the spectrum of the ``--fit-band`` photons, estimates the background, and writes the card
(``--out``, TOML with a ``[provenance]`` table) and the fit-band events (``--events-out``,
times relative to the reference, ``# source: NAME``) so that ``bayeslag limits --events
EVENTS --source CARD`` runs directly. The template photons are excluded from the lag fit
(disjoint bands) unless ``--keep-template-band``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from bayeslag.cli._common import (
    CLIError,
    check_outputs,
    cli_message,
    finite_float,
    print_json,
    seed,
    table,
)
from bayeslag.cli._help import add_command
from bayeslag.cli._selection import (
    OPTION_OF_FIELD,
    add_selection_options,
    apply_selection_args,
    parse_range,
    selection_cli_error,
    selection_from_args,
)

__all__ = ["register", "run"]

_LAT_EXAMPLE = ("bayeslag source build --events GRB090510_LAT_photons.csv --time-unit s "
                "--energy-unit MeV --direction-unit deg --name grb090510_lat_data "
                "--redshift 0.903 --ra 333.553 --dec -26.5975 --on-region psf "
                "--reference-time 263607781.971 --t-window 0.5:1.45 --template-band 1e-4:1e-3 "
                "--fit-band 1e-3:0.05 --template kde --out grb.toml --events-out grb_events.csv")

#: The option of each BuildError field.
_BUILD_OPTIONS = {"events": "--events", "template_band": "--template-band",
                  "fit_band": "--fit-band", "spectrum": "--spectrum",
                  "background": "--background", "annulus": "--annulus",
                  "off_pulse": "--off-pulse", "redshift": "--redshift",
                  "t_window": "--t-window", "events_out": "--events-out",
                  "name": "--name", "template_options": "--template-option",
                  "site": "--site", "ephemeris": "--ephemeris",
                  **OPTION_OF_FIELD}


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``source`` command and its ``build`` action."""
    p = add_command(sub, "source", help="build a source card from photon data (source "
                    "build, source build-pulsar)",
                    description="Source cards from photon data: ACTION build (flares, GRBs; "
                    "bayeslag source build --help) or build-pulsar (a pulsar's folded photons; "
                    "bayeslag source build-pulsar --help).", examples=[("", _LAT_EXAMPLE)])
    actions = p.add_subparsers(dest="source_action", metavar="ACTION")
    b = add_command(actions, "build", help="select photons, build the template, fit the "
                    "spectrum and background, write the card and the events",
                    description=__doc__.split("\n\n", 1)[1].replace("``", ""),
                    examples=[("a card and its events from the Fermi-LAT photons of GRB "
                               "090510, then its limits", _LAT_EXAMPLE),
                              ("", "bayeslag limits --events grb_events.csv --source grb.toml "
                               "--model JP")])
    b.add_argument("--events", action="append", required=True, metavar="PATH|'GLOB'",
                   help="event file (CSV, FT1, DL3) or quoted glob; several DL3 runs form "
                   "one source")
    b.add_argument("--time-unit", default=None, metavar="UNIT",
                   help="unit of a CSV's time column if none (e.g. s)")
    b.add_argument("--energy-unit", default=None, metavar="UNIT",
                   help="unit of a CSV's energy column if none (e.g. MeV)")
    b.add_argument("--direction-unit", default=None, metavar="UNIT",
                   help="unit of a CSV's RA/DEC columns if none (e.g. deg)")
    b.add_argument("--on-bad", choices=("raise", "drop"), default="raise",
                   help="rows with NaN/inf or non-positive values: error (default) or drop")
    b.add_argument("--name", required=True, help="card name")
    b.add_argument("--title", default="", help="card title (default: the name)")
    b.add_argument("--note", default="", help="card note (default: a generated sentence)")
    b.add_argument("--redshift", required=True, type=finite_float, metavar="Z",
                   help="redshift of the source")
    add_selection_options(b)
    b.add_argument("--template-band", required=True, metavar="LO:HI",
                   help="energy band of the template photons [TeV]")
    b.add_argument("--fit-band", required=True, metavar="LO:HI",
                   help="energy band of the lag fit [TeV] (the card's e_min:e_max)")
    b.add_argument("--template", choices=("kde", "blocks", "pulses"), default="kde",
                   help="template kind: a kernel density estimate, Bayesian blocks, or "
                   "pulses")
    b.add_argument("--template-option", action="append", default=[], metavar="NAME=VALUE",
                   help="further build_template argument (number or text), repeatable")
    b.add_argument("--seed", type=seed, default=0, help="seed of the template builder")
    b.add_argument("--keep-template-band", action="store_true",
                   help="allow overlapping bands: keep the template photons in the lag fit")
    b.add_argument("--spectrum", choices=("power_law", "power_law_cutoff"),
                   default="power_law",
                   help="spectral model fitted to the fit-band photons")
    b.add_argument("--background", choices=("auto", "reflected", "annulus", "off-pulse",
                                            "none"), default="auto",
                   help="auto: reflected for DL3 runs with a fixed --on-region, annulus for "
                   "other lists with an ON region, else none")
    b.add_argument("--annulus", default="5:10", metavar="IN:OUT",
                   help="off-source annulus radii [deg]")
    b.add_argument("--off-pulse", default=None, metavar="LO:HI",
                   help="off-pulse interval [s] relative to the reference (--background "
                   "off-pulse)")
    b.add_argument("--out", required=True, metavar="CARD.toml", help="card to write")
    b.add_argument("--events-out", default=None, metavar="EVENTS.csv",
                   help="write the fit-band ON events (CSV or FITS)")
    b.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(run_command=run)
    _register_pulsar(actions)
    p.set_defaults(run_command=_no_action)


_PULSAR_EXAMPLE = ("bayeslag source build-pulsar --events 'crab_runs/*.fits.gz' --ephemeris "
                   "crab_magic --name crab_data --barycentre --template-band 0.1:0.4 "
                   "--fit-band 0.4:7 --on-region 0.12 --out crab.toml --events-out "
                   "crab_events.csv")


_PULSAR_DESCRIPTION = (
    "Reads photon lists with absolute times (FITS with MJDREF and TIMESYS), converts the times "
    "to TDB seconds since the ephemeris epoch of the --ephemeris pulsar card, barycentred with "
    "astropy (built-in ERFA ephemeris, no download) with --barycentre, folds them with the "
    "card's frequency and its derivatives, fits one Gaussian pulse (unbinned, on a flat "
    "background) to the --template-band photons in the card's phase window, estimates the "
    "fit band's background from its off-pulse phases (flat in phase, its spectrum a power "
    "law), fits the pulse's spectrum, and writes a pulsar card (--out) and the fit-band events "
    "of the window with TIME = pulse time φ/ν (--events-out), so that bayeslag limits --events "
    "EVENTS --source CARD runs directly. Files whose TIMEREF says the times are local are "
    "refused without --barycentre; Fermi-LAT (spacecraft) times must be barycentred with "
    "gtbary first.")


def _register_pulsar(actions: argparse._SubParsersAction) -> None:
    """The ``build-pulsar`` action: a pulsar card and its folded events from photon data."""
    b = add_command(actions, "build-pulsar", help="fold the photons with a pulsar card's "
                    "ephemeris (barycentred with astropy), fit the pulse to the low-energy "
                    "photons and the background to the off-pulse phases, write the card and "
                    "the folded events",
                    description=_PULSAR_DESCRIPTION,
                    examples=[("H.E.S.S.-like DL3 runs of a pulsar (site from GEOLON/GEOLAT/"
                               "ALTITUDE, direction from RA_OBJ/DEC_OBJ), then its limits",
                               _PULSAR_EXAMPLE),
                              ("", "bayeslag limits --events crab_events.csv --source "
                               "crab.toml --model JP,CInd")])
    b.add_argument("--events", action="append", required=True, metavar="PATH|'GLOB'",
                   help="event file(s) with absolute times (FITS with MJDREF and TIMESYS); "
                   "several DL3 runs form one source")
    b.add_argument("--ephemeris", required=True, metavar="NAME|CARD.toml",
                   help="the pulsar card whose ephemeris (epoch_mjd in TDB), distance, phase "
                   "window, off-pulse phases and pulse guess are used")
    frame = b.add_mutually_exclusive_group()
    frame.add_argument("--barycentre", "--barycenter", action="store_true",
                       help="times were recorded at the observatory: barycentre them "
                       "(astropy; site from the file's GEOLON/GEOLAT/ALTITUDE or --site)")
    frame.add_argument("--barycentric", action="store_true",
                       help="the times are barycentric TDB already (needed when the file "
                       "does not say so with TIMEREF = 'SOLARSYSTEM')")
    b.add_argument("--site", default=None, metavar="LON,LAT,HEIGHT",
                   help="observatory longitude [deg], latitude [deg], height [m] (default: "
                   "the file's GEOLON/GEOLAT/ALTITUDE)")
    b.add_argument("--on-bad", choices=("raise", "drop"), default="raise",
                   help="rows with NaN/inf or non-positive values: error (default) or drop")
    b.add_argument("--name", required=True, help="card name")
    b.add_argument("--title", default="", help="card title (default: the name)")
    b.add_argument("--note", default="", help="card note (default: a generated sentence)")
    add_selection_options(b)
    b.add_argument("--template-band", required=True, metavar="LO:HI",
                   help="energy band of the pulse-template photons [TeV]")
    b.add_argument("--fit-band", required=True, metavar="LO:HI",
                   help="energy band of the lag fit [TeV] (the card's e_min:e_max)")
    b.add_argument("--spectrum", choices=("power_law", "power_law_cutoff"),
                   default="power_law", help="spectral model of the pulse's fit-band photons")
    b.add_argument("--out", required=True, metavar="CARD.toml", help="card to write")
    b.add_argument("--events-out", default=None, metavar="EVENTS.csv",
                   help="write the fit-band events of the phase window, TIME = pulse time "
                   "φ/ν [s] (CSV or FITS)")
    b.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(run_command=run_pulsar)


def _site(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    parts = [t.strip() for t in str(text).split(",")]
    try:
        values = tuple(float(t) for t in parts)
    except ValueError:
        values = ()
    if len(values) != 3:
        raise CLIError(f"--site expects LON,LAT,HEIGHT (deg, deg, m), got {text!r}")
    return values  # type: ignore[return-value]


def run_pulsar(args: argparse.Namespace) -> int:
    """``source build-pulsar``: fold, fit the pulse and background, write the card."""
    from bayeslag.building.pulsar import (
        TIMEREF_BARYCENTRIC,
        TIMEREF_LOCAL,
        PulsarBuildConfig,
        build_pulsar_source,
        header_frame,
        write_pulsar_build,
    )
    from bayeslag.building.selection import BuildError, read_source_events
    from bayeslag.events import EventListError
    from bayeslag.sources import load_source

    outputs = [args.out] + ([args.events_out] if args.events_out else [])
    check_outputs(outputs, args.overwrite, "--out/--events-out")
    template_band = parse_range(args.template_band, "--template-band", "TeV")
    fit_band = parse_range(args.fit_band, "--fit-band", "TeV")
    site = _site(args.site)
    try:
        card = load_source(args.ephemeris)
    except (ValueError, KeyError, FileNotFoundError) as exc:
        raise CLIError(f"--ephemeris: {cli_message(str(exc))}") from None
    if card.pulsar is None:
        raise CLIError(f"--ephemeris {args.ephemeris!r} is not a pulsar card (it has no "
                       "distance_kpc and [pulsar] table)")
    t0 = time.perf_counter()
    try:
        source = read_source_events(args.events, on_bad=args.on_bad)
    except BuildError as exc:
        raise _build_error(exc) from None
    except EventListError as exc:
        raise CLIError(cli_message(str(exc))) from None
    frames = [header_frame(p) for p in source.paths]  # each run's header, read once
    timerefs = sorted({t for t, _ in frames})
    if len(timerefs) > 1:
        raise CLIError(f"the runs' TIMEREF differ ({', '.join(map(repr, timerefs))}): "
                       "give runs whose times share one reference")
    timeref = timerefs[0] if timerefs else ""
    overridden = None
    if timeref in TIMEREF_LOCAL and not (args.barycentre or args.barycentric):
        raise CLIError(f"the times of {source.paths[0]} are not barycentric (TIMEREF = "
                       f"{timeref!r}): give --barycentre (a ground observatory) or barycentre "
                       "them first (Fermi-LAT: gtbary); folding local times smears the pulse "
                       "by up to ±499 s; --barycentric if the header is wrong (bayeslag's own "
                       "writer assumes 'LOCAL')")
    if timeref in TIMEREF_LOCAL and args.barycentric:
        overridden = (f"TIMEREF = {timeref!r} in the file, overridden by --barycentric: the "
                      "times are taken as barycentric TDB")
    if timeref in TIMEREF_BARYCENTRIC and args.barycentre:
        raise CLIError(f"--barycentre: the times of {source.paths[0]} are barycentric already "
                       f"(TIMEREF = {timeref!r})")
    if not timeref and not (args.barycentre or args.barycentric):
        raise CLIError("the event file does not say where its times were taken (no TIMEREF): "
                       "give --barycentre (times at the observatory) or --barycentric (times "
                       "at the solar-system barycentre, TDB)")
    if args.barycentre and site is None:
        sites = {f for _, f in frames}
        if len(sites) > 1:
            raise CLIError("--barycentre: the runs' GEOLON/GEOLAT/ALTITUDE differ; give --site")
        site = frames[0][1]
    events = apply_selection_args(source.events, args)
    try:
        config = PulsarBuildConfig(name=args.name, ephemeris_card=card,
                                   template_band=template_band, fit_band=fit_band,
                                   barycentre=bool(args.barycentre), site=site,
                                   ra_deg=args.ra, dec_deg=args.dec, spectrum=args.spectrum,
                                   title=args.title, note=args.note)
        result = build_pulsar_source(events, config, command=getattr(args, "argv", None),
                                     paths=source.paths)
    except BuildError as exc:
        raise _build_error(exc) from None
    written = write_pulsar_build(result, args.out, args.events_out, overwrite=args.overwrite)
    _check_card(written[0])
    out = result.summary()
    if overridden:
        out["notes"] = [overridden, *out["notes"]]
    out["written"] = [str(w) for w in written]
    out["seconds"] = time.perf_counter() - t0
    if args.json:
        print_json(out)
        return 0
    p = out["pulse"]
    rows = [["name", out["name"]], ["distance", f"{_fmt(out['distance_kpc'])} kpc"],
            ["events read", str(out["num_read"])],
            ["phase window", f"[{_fmt(out['phase_window'][0])}, "
                             f"{_fmt(out['phase_window'][1])})"],
            ["pulse (template band)", f"phase {p['phase']:.5f} ± {_fmt(p['phase_error'], 2)}, "
                                      f"σ {_fmt(p['sigma'])} ± {_fmt(p['sigma_error'], 2)}, "
                                      f"{out['num_template_window']} events"],
            ["fit events (window)", str(out["num_fit_window"])],
            ["background (off-pulse)", f"fraction {_fmt(out['background_fraction'])} ± "
                                       f"{_fmt(out['background_fraction_err'], 2)}"
                                       + (f", index {_fmt(out['background_index'])}"
                                          if out["background_index"] is not None else "")],
            ["spectrum", f"index {_fmt(out['spectral_index'])} ± "
                         f"{_fmt(out['spectral_index_err'], 2)}"],
            ["e_ref", f"{_fmt(out['e_ref_tev'])} TeV (mean template-band energy)"]]
    print(table(rows, ["", "value"]))
    for note in out["notes"]:
        print(f"note: {note}")
    for path in out["written"]:
        print(f"wrote {path}")
    return 0


def _no_action(args: argparse.Namespace) -> int:
    raise CLIError("give an action: bayeslag source build ... (see bayeslag source --help)")


def _template_options(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise CLIError(f"--template-option expects NAME=VALUE, got {item!r}")
        name, value = (s.strip() for s in item.split("=", 1))
        if not name.isidentifier():
            raise CLIError(f"--template-option {item}: {name!r} is not an argument name")
        try:
            out[name] = int(value)
        except ValueError:
            try:
                out[name] = float(value)
            except ValueError:
                out[name] = value
    return out


def _build_error(exc: Any) -> CLIError:
    option = _BUILD_OPTIONS.get(getattr(exc, "field", ""), "")
    text = cli_message(str(exc))
    return CLIError(f"{option}: {text}" if option else text)


def run(args: argparse.Namespace) -> int:
    """Build the card; print a table (or one JSON object)."""
    from bayeslag.building.pipeline import BuildConfig, build_source, write_build
    from bayeslag.building.selection import BuildError, read_source_events
    from bayeslag.events import HESS_DR1_ATTRIBUTION, EventListError, SelectionError

    outputs = [args.out] + ([args.events_out] if args.events_out else [])
    check_outputs(outputs, args.overwrite, "--out/--events-out")
    selection = selection_from_args(args)
    if selection is None or selection.t_window is None:
        raise CLIError("--t-window LO:HI is required: it is the card's time window [s] "
                       "relative to --reference-time")
    template_band = parse_range(args.template_band, "--template-band", "TeV")
    fit_band = parse_range(args.fit_band, "--fit-band", "TeV")
    annulus = parse_range(args.annulus, "--annulus", "deg")
    off_pulse = parse_range(args.off_pulse, "--off-pulse", "s")
    t0 = time.perf_counter()
    try:
        source = read_source_events(args.events, time_unit=args.time_unit,
                                    energy_unit=args.energy_unit,
                                    direction_unit=args.direction_unit, on_bad=args.on_bad)
    except BuildError as exc:
        raise _build_error(exc) from None
    except EventListError as exc:
        raise CLIError(cli_message(str(exc))) from None
    read_s = time.perf_counter() - t0
    background = args.background
    if background == "auto":
        has_dirs = source.events.ra is not None
        background = ("reflected" if source.dl3 and selection.on_radius_deg is not None
                      else "annulus" if has_dirs and selection.has_region and not source.dl3
                      else "none")
    if args.off_pulse is not None and background != "off-pulse":
        raise CLIError(f"--off-pulse {args.off_pulse} is used with --background off-pulse "
                       f"only (got --background {background})")
    try:
        config = BuildConfig(name=args.name, redshift=args.redshift, selection=selection,
                             template_band=template_band, fit_band=fit_band,
                             template_kind=args.template,
                             template_options=_template_options(args.template_option),
                             spectrum=args.spectrum, background=background,
                             annulus_deg=annulus, off_pulse=off_pulse,
                             keep_template_band=args.keep_template_band, seed=args.seed,
                             title=args.title, note=args.note)
        result = build_source(source, config, command=getattr(args, "argv", None))
    except SelectionError as exc:
        raise selection_cli_error(exc, args) from None
    except BuildError as exc:
        raise _build_error(exc) from None
    written = write_build(result, args.out, args.events_out, overwrite=args.overwrite)
    _check_card(written[0])
    out = result.summary()
    out["background_method"] = background
    out["template_photons_in_fit"] = bool(args.keep_template_band)
    out["written"] = [str(w) for w in written]
    out["timings_s"] = {"read": read_s, **result.timings}
    if source.dl3:
        out["attribution"] = HESS_DR1_ATTRIBUTION if "hess" in " ".join(
            str(p) for p in source.paths).lower() or "H.E.S.S" in (
            source.events.meta.instrument or "") else ""
    if args.json:
        print_json(out)
        return 0
    _print_human(out)
    return 0


def _check_card(path: Any) -> None:
    """The written card must load back (else the build is a bug; the message says so)."""
    from bayeslag.sources import load_file

    try:
        load_file(path)
    except ValueError as exc:
        raise CLIError(f"--out {path}: the written card does not load back ({exc}); this is "
                       "a bug, please report it") from None


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _print_human(out: dict[str, Any]) -> None:
    w = out["window"]
    rows = [
        ["name", out["name"]],
        ["redshift", _fmt(out["redshift"])],
        ["window", f"{_fmt(w['t_min'])}:{_fmt(w['t_max'])} s, {_fmt(w['e_min'])}:"
                   f"{_fmt(w['e_max'])} TeV"],
        ["template", f"{out['template_kind']} (card kind {out['card_template_kind']}), "
                     f"{out['num_template_events']} events"],
        ["template photons", "kept in the lag fit (--keep-template-band)"
         if out["template_photons_in_fit"] else "excluded from the lag fit"],
        ["fit events", str(out["num_fit_events"])],
        ["spectrum", f"{out['spectral_kind']} index {_fmt(out['spectral_index'])} ± "
                     f"{_fmt(out['spectral_index_err'], 2)}"
                     + (f", e_cut {_fmt(out['e_cut_tev'])} TeV" if out["e_cut_tev"] else "")],
        ["background", f"{out['background_method']}: {_fmt(out['background_counts'])} ± "
                       f"{_fmt(out['background_counts_err'], 2)} events, fraction "
                       f"{_fmt(out['background_fraction'])} ± "
                       f"{_fmt(out['background_fraction_err'], 2)}"
                       + (f", index {_fmt(out['background_index'])}"
                          if out["background_index"] is not None else "")],
        ["e_ref", f"{_fmt(out['e_ref_tev'])} TeV (mean template-band energy)"],
    ]
    print(table(rows, ["", "value"]))
    print()
    steps = [[s["selection"], str(s["num_before"]), str(s["num_kept"]), str(s["num_dropped"])]
             for s in out["selection_steps"]]
    print(table(steps, ["step", "before", "kept", "dropped"]))
    print()
    for path in out["written"]:
        print(f"wrote {path}")
    if out.get("attribution"):
        print(out["attribution"])
