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

from bayeslag._toml import CardError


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
        from bayeslag.plots import PAPER_MODELS, plot_kappa
        from bayeslag.provenance import write_provenance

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

    parser.set_defaults(_commands=commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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
