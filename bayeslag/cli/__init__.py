"""The ``bayeslag`` command line: one module per command, each parsing and calling one function.

Each command module has ``register(subparsers)`` (its options) and ``run(args) -> int`` (parse,
call one workflow or library function, print). Shared options and the user-error type
(:class:`CLIError`, exit status 2) are in ``_common``. Every sub-command with ``--json`` prints
exactly one JSON object on stdout and nothing else. The library never imports this package.
"""

from bayeslag.cli._common import CLIError
from bayeslag.cli.main import build_parser, main

__all__ = ["CLIError", "build_parser", "main"]
