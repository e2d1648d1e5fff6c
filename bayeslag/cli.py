"""The ``bayeslag`` command: parses, calls one public function, prints.

Every sub-command with ``--json`` prints exactly one JSON object on stdout and nothing else.
Errors (unknown model, malformed card, bad input) print one line on stderr and exit with 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bayeslag._internal.toml import CardError


class CLIError(Exception):
    """A user error the CLI reports in one line (exit status 2)."""


def _float_list(values: Sequence[str] | None) -> list[float]:
    out: list[float] = []
    for v in values or []:
        for part in str(v).split(","):
            part = part.strip()
            if not part:
                continue
            try:
                x = float(part)
            except ValueError:
                raise CLIError(f"expected a number, got {part!r}") from None
            if not math.isfinite(x):
                raise CLIError(f"expected a finite number, got {part!r}")
            out.append(x)
    return out


def _params(items: Sequence[str] | None) -> dict[str, float]:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise CLIError(f"--param expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        (out[name.strip()],) = _float_list([value])
    return out


def _cosmology(args: argparse.Namespace):
    from bayeslag.physics import Cosmology

    try:
        return Cosmology.flat(H0=args.H0, Om0=args.Om0)
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def _print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def _short(text: str, width: int = 60) -> str:
    return text if len(text) <= width else text[: width - 1] + "…"


# ----------------------------------------------------------------------------------------------
# sub-commands


def cmd_models(args: argparse.Namespace) -> int:
    from bayeslag.cards import available, load

    cards = [load(n) for n in available()]
    if args.json:
        _print_json({"models": [
            {"name": c.name, "title": c.title, "order": c.order, "parameters": list(c.parameters),
             "defaults": list(c.defaults), "B_m": c.b_m_text(), "references": list(c.references),
             "path": c.path} for c in cards]})
        return 0
    rows = [[c.name, str(c.order), ", ".join(f"{p}={d:g}" for p, d in
                                             zip(c.parameters, c.defaults, strict=True)) or "-",
             c.b_m_text(), _short(c.references[0] if c.references else "")] for c in cards]
    print(_table(rows, ["name", "I", "parameters", "B_m", "reference"]))
    print("\nUse --model NAME or --model path/to/card.toml; `bayeslag models --json` for all "
          "references.")
    return 0


def cmd_kappa(args: argparse.Namespace) -> int:
    import numpy as np

    from bayeslag.cards import load
    from bayeslag.physics import kappa_star

    cosmo = _cosmology(args)
    if args.plot:
        from bayeslag._internal.jsonio import write_provenance
        from bayeslag.plots import PAPER_MODELS, plot_kappa

        models = args.model or list(PAPER_MODELS)
        for m in models:
            load(m)  # fail before drawing if a name is unknown
        paths = plot_kappa(args.plot, models=models, cosmo=cosmo)
        write_provenance(Path(args.plot).with_name(Path(args.plot).stem + ".provenance.json"),
                         config={"models": models, "H0": cosmo.H0, "Om0": cosmo.Om0,
                                 "Ode0": cosmo.Ode0})
        if not args.z:
            for p in paths:
                print(f"wrote {p}", file=sys.stderr if args.json else sys.stdout)
            return 0
    if not args.model:
        raise CLIError("kappa needs --model NAME (or --plot PATH)")
    if len(args.model) > 1:
        raise CLIError("give one --model for a κ table (several only with --plot)")
    z = _float_list(args.z)
    if not z:
        raise CLIError("kappa needs at least one --z REDSHIFT")
    if any(v < 0 for v in z):
        raise CLIError(f"redshifts must be >= 0, got {[v for v in z if v < 0]}")
    card = load(args.model[0])
    params = _params(args.param)
    try:
        values = np.asarray(kappa_star(np.asarray(z), card, params=params or None, cosmo=cosmo))
    except KeyError as exc:
        raise CLIError(str(exc.args[0])) from None
    if args.json:
        out: dict[str, Any] = {"model": card.name, "order": card.order, "H0": cosmo.H0,
                               "Om0": cosmo.Om0, "z": z,
                               "kappa_star": [float(v) for v in values]}
        if card.parameters:
            out["parameters"] = dict(zip(card.parameters,
                                         card.parameter_vector(params or None).tolist(),
                                         strict=True))
        _print_json(out)
        return 0
    print(f"model {card.name} (order {card.order}), H0 = {cosmo.H0:g}, Om0 = {cosmo.Om0:g}")
    print(_table([[f"{zi:g}", f"{k:.10g}"] for zi, k in zip(z, values, strict=True)],
                 ["z", "kappa_star"]))
    return 0


def cmd_sources(args: argparse.Namespace) -> int:
    from bayeslag.sources import available_sources, load_source

    cards = [load_source(n) for n in available_sources()]
    if args.json:
        _print_json({"sources": [
            {"name": c.name, "title": c.title, "instrument": c.instrument,
             "redshift": c.redshift, "t_min_s": c.t_min, "t_max_s": c.t_max,
             "e_min_tev": c.e_min, "e_max_tev": c.e_max, "num_events": c.num_events,
             "e_ref_tev": c.e_ref, "template": c.template_kind, "spectrum": c.spectrum_kind,
             "backgrounds": [{"name": n, "fraction": f} for n, f, _ in c.backgrounds],
             "approximate": c.approximate, "note": c.note, "references": list(c.references),
             "path": c.path} for c in cards]})
        return 0
    rows = [[c.name, c.instrument, f"{c.redshift:g}", f"{c.t_min:g}-{c.t_max:g}",
             f"{c.e_min:g}-{c.e_max:g}", str(c.num_events), c.template_kind,
             f"{1 - c.signal_fraction:g}", "yes" if c.approximate else "no"] for c in cards]
    print(_table(rows, ["name", "instrument", "z", "window [s]", "E [TeV]", "events",
                        "template", "bkg frac", "approx."]))
    return 0


def _card_for_order(model: str, order: int | None):
    from bayeslag.cards import load

    card = load(model)
    if order is None or order == card.order:
        return card
    try:
        alt = load(f"{card.name}{order}")
    except KeyError:
        raise CLIError(f"card '{card.name}' has order {card.order}; no order-{order} variant "
                       f"'{card.name}{order}' exists (write one, see README)") from None
    if alt.order != order:
        raise CLIError(f"card '{alt.name}' has order {alt.order}, not {order}")
    return alt


def cmd_simulate(args: argparse.Namespace) -> int:
    from bayeslag.events import write_events
    from bayeslag.simulate import simulate
    from bayeslag.sources import load_source

    source = load_source(args.source)
    card = _card_for_order(args.model, args.order)
    if args.realizations < 1:
        raise CLIError(f"--realizations must be >= 1, got {args.realizations}")
    if not args.boost > 0:
        raise CLIError(f"--boost must be > 0, got {args.boost}")
    if not math.isfinite(args.lag):
        raise CLIError(f"--lag must be finite, got {args.lag}")
    out = Path(args.out)
    if out.suffix.lower() not in (".fits", ".fit", ".csv", ".tsv", ".gz"):
        raise CLIError(f"--out must end in .fits or .csv (got {out.name})")
    batch = simulate(args.seed, source, card, args.lag, boost=args.boost,
                     num_realizations=args.realizations, mode=args.mode,
                     params=_params(args.param) or None)
    written = []
    if args.split and args.realizations > 1:
        suffix = "".join(out.suffixes)
        stem = out.name[: -len(suffix)] if suffix else out.name
        for i in range(batch.num_realizations):
            target = out.with_name(f"{stem}_{i:04d}{suffix}")
            written.append(write_events(batch.event_list(i), target, overwrite=args.overwrite))
    else:
        lst = batch.event_list(0) if args.realizations == 1 else batch.to_event_list()
        written.append(write_events(lst, out, overwrite=args.overwrite))
    summary = {"source": source.name, "model": card.name, "order": card.order,
               "lambda": args.lag, "boost": args.boost, "realizations": args.realizations,
               "mode": args.mode, "seed": args.seed,
               "num_events": [int(c) for c in batch.counts],
               "files": [str(w) for w in written]}
    if args.json:
        _print_json(summary)
    else:
        for w in written:
            print(f"wrote {w}")
    return 0


def _read(path: str, args: argparse.Namespace):
    from bayeslag.events import read_events

    return read_events(path, time_unit=getattr(args, "time_unit", None),
                       energy_unit=getattr(args, "energy_unit", None))


def cmd_events(args: argparse.Namespace) -> int:
    from bayeslag.events import read_dl3_runs, select_on_region, select_time, summarize

    paths = args.path
    if len(paths) > 1:
        events = read_dl3_runs(paths)
    else:
        events = _read(paths[0], args)
    if args.on_region is not None:
        events, _ = select_on_region(events, args.on_region)
    if args.t_start is not None or args.t_stop is not None:
        t = events.time
        events, _ = select_time(events, t.min() if args.t_start is None else args.t_start,
                                t.max() if args.t_stop is None else args.t_stop)
    summary = summarize(events)
    if args.light_curve:
        from bayeslag.plots import plot_light_curve

        hess = "hess" in " ".join(paths).lower()
        written = plot_light_curve(
            events, args.bin_width, args.light_curve,
            title=f"{summary['source'] or Path(paths[0]).name}: {summary['num_events']} events",
            attribution=("This work made use of data from the H.E.S.S. DL3 public test data "
                         "release 1 (HESS DL3 DR1, H.E.S.S. collaboration, 2018).") if hess
            else "")
        summary["light_curve"] = [str(w) for w in written]
        from bayeslag._internal.jsonio import write_provenance

        lc = Path(args.light_curve)
        write_provenance(lc.with_name(lc.stem + ".provenance.json"),
                         config={"paths": paths, "on_region_deg": args.on_region,
                                 "bin_width_s": args.bin_width, "t_start": args.t_start,
                                 "t_stop": args.t_stop})
    if args.json:
        _print_json(summary)
        return 0
    for key, value in summary.items():
        print(f"{key:>16}: {value}")
    return 0


def _event_source_pairs(args: argparse.Namespace):
    from bayeslag.likelihood import event_data
    from bayeslag.sources import load_source

    events = args.events or []
    sources = args.source or []
    if not events:
        raise CLIError("give at least one --events PATH --source NAME pair")
    if len(events) != len(sources):
        raise CLIError(f"--events and --source come in pairs: got {len(events)} --events and "
                       f"{len(sources)} --source")
    pairs = []
    for path, name in zip(events, sources, strict=True):
        card = load_source(name)
        lst = _read(path, args)
        if lst.num_realizations > 1:
            if args.realization is None:
                raise CLIError(f"{path} holds {lst.num_realizations} realisations; choose one "
                               "with --realization K")
            parts = lst.split_realizations()
            if not 0 <= args.realization < len(parts):
                raise CLIError(f"--realization {args.realization} out of range for {path} "
                               f"(0..{len(parts) - 1})")
            lst = parts[args.realization]
        try:
            data = event_data(lst, card, on_outside=args.on_outside)
        except ValueError as exc:
            raise CLIError(f"{path}: {exc}") from None
        pairs.append((data, card))
    return pairs


def cmd_limits(args: argparse.Namespace) -> int:
    from bayeslag.frequentist import lag_limits

    pairs = _event_source_pairs(args)
    card = _card_for_order(args.model, None)
    result = lag_limits(pairs, card, params=_params(args.param) or None,
                        cosmo=_cosmology(args))
    out = result.to_dict()
    if args.json:
        _print_json(out)
        return 0
    print(f"model {result.model} (order {result.order}), sources: {', '.join(result.sources)}, "
          f"{result.num_events} events, H0 = {result.H0:g}")

    def fmt(x):
        return "unbounded" if x is None else f"{x:.6g}"

    print(f"  lambda_min      = {fmt(result.lambda_min)} s/TeV^{result.order}")
    print(f"  lambda_lim_low  = {fmt(result.lambda_lim_low)}")
    print(f"  lambda_lim_high = {fmt(result.lambda_lim_high)}")
    print(f"  Lambda > {fmt(result.Lambda_limit_subluminal_GeV)} GeV "
          f"({fmt(result.Lambda_limit_subluminal_EP)} E_P) subluminal")
    print(f"  Lambda > {fmt(result.Lambda_limit_superluminal_GeV)} GeV "
          f"({fmt(result.Lambda_limit_superluminal_EP)} E_P) superluminal")
    for note in result.notes:
        print(f"  note: {note}")
    return 0


def cmd_coverage(args: argparse.Namespace) -> int:
    from bayeslag._internal.jsonio import provenance
    from bayeslag.validation import coverage_and_bias

    sources = [x for v in args.source for x in v.split(",") if x]
    models = [x for v in (args.analysis_model or [args.model]) for x in v.split(",") if x]
    result = coverage_and_bias(sources, args.model, args.lag, boost=args.boost,
                               num_realizations=args.realizations, seed=args.seed,
                               analysis_models=models)
    result["provenance"] = provenance(config={k: v for k, v in vars(args).items()
                                              if not k.startswith("_")})
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    if args.json:
        _print_json(result)
        return 0
    rows = [[r["data"], r["analysis_model"], f"{r['coverage']:.3f}",
             f"[{r['coverage_ci95'][0]:.3f}, {r['coverage_ci95'][1]:.3f}]",
             str(r["num_unbounded"]), f"{r['lambda_min_mean']:.4g} ± {r['lambda_min_sem']:.2g}",
             f"{r['lambda_min_median']:.4g}"] for r in result["results"]]
    print(f"λ_true = {args.lag:g} ({args.model}), boost {args.boost:g}, "
          f"{args.realizations} realisations, seed {args.seed}")
    print(_table(rows, ["data", "analysed with", "coverage", "95% CI", "unbounded",
                        "mean λ_min", "median λ_min"]))
    return 0


# ----------------------------------------------------------------------------------------------
# parser


def _add_cosmology(p: argparse.ArgumentParser) -> None:
    p.add_argument("--H0", type=float, default=73.0, help="Hubble constant [km/s/Mpc] (73)")
    p.add_argument("--Om0", type=float, default=0.315, help="matter density (0.315); flat")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bayeslag",
        description="Bayesian tests of modified photon dispersion relations with gamma-ray lags.")
    from bayeslag import __version__

    parser.add_argument("--version", action="version", version=f"bayeslag {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    commands: dict[str, Callable[[argparse.Namespace], int]] = {}

    p = sub.add_parser("models", help="table of the dispersion-model cards")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    commands["models"] = cmd_models

    p = sub.add_parser("kappa", help="κ_*(z) of a card, or the paper's Fig. 1 (--plot)")
    p.add_argument("--model", action="append", metavar="NAME|CARD.toml",
                   help="built-in card name or path to a card (repeat for --plot)")
    p.add_argument("--z", action="append", metavar="Z", help="redshift (repeat, or comma list)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="value of a card parameter, e.g. eta3=1")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="PATH",
                   help="write Fig. 1 (κ_* of the six paper models) as PNG and PDF")
    _add_cosmology(p)
    commands["kappa"] = cmd_kappa

    p = sub.add_parser("sources", help="table of the source cards")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    commands["sources"] = cmd_sources

    p = sub.add_parser("simulate", help="simulate event lists of a source with an injected lag")
    p.add_argument("--source", required=True, metavar="NAME|CARD.toml")
    p.add_argument("--model", required=True, metavar="NAME|CARD.toml",
                   help="dispersion card giving κ_*(z) and the order")
    p.add_argument("--lag", type=float, required=True, metavar="LAMBDA",
                   help="λ [s/TeV^I]; 0 for no lag (34.6 is Λ = E_P for JP at H0 = 73)")
    p.add_argument("--order", type=int, default=None,
                   help="order I; selects the card's order-I variant (JP --order 2 → JP2)")
    p.add_argument("--boost", type=float, default=1.0, help="× the card's number of events")
    p.add_argument("--realizations", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mode", choices=("fixed", "poisson"), default="fixed")
    p.add_argument("--param", action="append", metavar="NAME=VALUE")
    p.add_argument("--split", action="store_true",
                   help="one file per realisation (PATH_0000.ext, ...) instead of one file "
                   "with a realization column")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--out", required=True, metavar="PATH", help=".fits or .csv")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    commands["simulate"] = cmd_simulate

    p = sub.add_parser("events", help="summary of an event file (FITS DL3/FT1, CSV); several "
                       "DL3 runs are concatenated")
    p.add_argument("path", nargs="+")
    p.add_argument("--on-region", type=float, default=None, metavar="DEG",
                   help="keep events within DEG of the source position (DL3 RA_OBJ/DEC_OBJ)")
    p.add_argument("--t-start", type=float, default=None, help="time window start [s]")
    p.add_argument("--t-stop", type=float, default=None, help="time window stop [s]")
    p.add_argument("--light-curve", metavar="PATH", help="write a light curve (PNG and PDF)")
    p.add_argument("--bin-width", type=float, default=300.0, help="light-curve bin [s]")
    p.add_argument("--time-unit", default=None, help="unit of the time column if the file has none")
    p.add_argument("--energy-unit", default=None,
                   help="unit of the energy column if the file has none")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    commands["events"] = cmd_events

    p = sub.add_parser("limits", help="frequentist λ_min and 95 %% limits (the paper's method)")
    p.add_argument("--events", action="append", metavar="PATH")
    p.add_argument("--source", action="append", metavar="NAME|CARD.toml")
    p.add_argument("--model", required=True, metavar="NAME|CARD.toml")
    p.add_argument("--param", action="append", metavar="NAME=VALUE")
    p.add_argument("--realization", type=int, default=None,
                   help="realisation to analyse in a multi-realisation simulator file")
    p.add_argument("--on-outside", choices=("raise", "drop"), default="raise",
                   help="events outside the source window: error (default) or drop, counted")
    p.add_argument("--time-unit", default=None)
    p.add_argument("--energy-unit", default=None)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _add_cosmology(p)
    commands["limits"] = cmd_limits

    p = sub.add_parser("coverage", help="coverage of the 3.84 interval and bias of λ_min "
                       "over simulated realisations")
    p.add_argument("--source", action="append", required=True,
                   help="source card(s); several (or a comma list) also give the combination")
    p.add_argument("--model", default="JP", help="card used to inject the lag")
    p.add_argument("--analysis-model", action="append",
                   help="card(s) used in the analysis (default: --model)")
    p.add_argument("--lag", type=float, default=0.0, help="injected λ [s/TeV^I]")
    p.add_argument("--boost", type=float, default=1.0)
    p.add_argument("--realizations", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="write the result as JSON (with provenance)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    commands["coverage"] = cmd_coverage

    p = sub.add_parser("fit", help="NUTS posterior of λ (and of card/nuisance parameters) "
                       "for one source or several combined")
    from bayeslag.inference import add_fit_arguments, cmd_fit

    add_fit_arguments(p)
    commands["fit"] = cmd_fit

    p = sub.add_parser("compare", help="evidences and Bayes factors between cards "
                       "(nested sampling, bridge sampling, quadrature) with a report")
    from bayeslag.compare import add_compare_arguments, cmd_compare

    add_compare_arguments(p)
    commands["compare"] = cmd_compare

    p = sub.add_parser("reproduce", help="the paper's study end to end: Figs. 1-4, tables "
                       "and a report, frequentist and Bayesian (--quick: minutes)")
    from bayeslag.reproduce import add_reproduce_arguments, cmd_reproduce

    add_reproduce_arguments(p)
    commands["reproduce"] = cmd_reproduce

    parser.set_defaults(_commands=commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args._argv = list(argv) if argv is not None else sys.argv[1:]
    if not args.command:
        parser.print_help()
        return 0
    try:
        return args._commands[args.command](args)
    except (CLIError, CardError, FileNotFoundError, ValueError) as exc:
        print(f"bayeslag {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyError as exc:
        print(f"bayeslag {args.command}: error: {exc.args[0] if exc.args else exc}",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
