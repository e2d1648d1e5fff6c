"""The ``bayeslag`` command: builds the parser from the command modules and runs one."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from bayeslag.cli import (
    compare,
    coverage,
    events,
    fit,
    kappa,
    limits,
    models,
    reproduce,
    simulate,
    sources,
)
from bayeslag.cli._common import CLIError

__all__ = ["COMMANDS", "build_parser", "main"]

#: The command modules in the order ``bayeslag --help`` lists them.
COMMANDS = (models, kappa, sources, simulate, events, limits, coverage, fit, compare,
            reproduce)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``bayeslag`` with every sub-command registered."""
    from importlib.metadata import PackageNotFoundError, version

    parser = argparse.ArgumentParser(
        prog="bayeslag",
        description="Bayesian tests of modified photon dispersion relations with gamma-ray lags.")
    try:
        ver = version("bayeslag")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        ver = "unknown"
    parser.add_argument("--version", action="version", version=f"bayeslag {ver}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``bayeslag`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status.

    User errors (an unknown model, a malformed card, bad input) print one line on stderr and
    return 2.
    """
    from bayeslag._internal.toml import CardError

    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    if not args.command:
        parser.print_help()
        return 0
    try:
        return args.run_command(args)
    except (CLIError, CardError, FileNotFoundError, ValueError) as exc:
        print(f"bayeslag {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyError as exc:
        print(f"bayeslag {args.command}: error: {exc.args[0] if exc.args else exc}",
              file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
