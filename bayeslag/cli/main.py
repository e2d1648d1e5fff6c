"""The ``bayeslag`` command: builds the parser from the command modules and runs one."""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import re
import sys
import warnings
from collections.abc import Sequence
from typing import Any, NoReturn

from bayeslag.cli import (
    compare,
    coverage,
    design,
    events,
    fit,
    intrinsic,
    kappa,
    limits,
    models,
    pulsar,
    real,
    reconstruct,
    report,
    reproduce,
    simulate,
    source,
    sources,
)
from bayeslag.cli._common import CLIError, cli_message
from bayeslag.cli._help import HelpFormatter, examples_text
from bayeslag.cli._progress import write_line

__all__ = ["COMMANDS", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "EXIT_OS", "EXIT_USAGE",
           "build_parser", "main"]

#: Exit status of a user error: a bad option, card, event file or path (one line on stderr).
EXIT_USAGE = 2
#: Exit status when the system refuses: a full disk, a read-only folder, no memory.
EXIT_OS = 1
#: Exit status after Ctrl-C (128 + SIGINT, as the shell reports it).
EXIT_INTERRUPTED = 130
#: Exit status of an unexpected internal error (a bug: please report it).
EXIT_INTERNAL = 70


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit 2).

    A value that starts with a minus sign and a digit and holds a colon (a range such as
    ``--t-window -1:5``) is read as a value, as negative numbers are, not as an option.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-\.?\d[^\s=]*:")

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE (see PROG --help)`` and exit with status 2."""
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: The command modules in the order ``bayeslag --help`` lists them.
COMMANDS = (models, kappa, sources, simulate, events, source, limits, coverage, fit, compare,
            reproduce, real, intrinsic, design, pulsar, reconstruct, report)


#: The examples of ``bayeslag --help``.
EXAMPLES = (
    ("the dispersion cards and the source cards", "bayeslag models"),
    ("", "bayeslag sources"),
    ("simulate a GRB 090510 with no lag, then its frequentist limits and its posterior",
     "bayeslag simulate --source grb090510_lat --model JP --lag 0 --boost 10 --seed 1 "
     "--out grb.fits"),
    ("", "bayeslag limits --events grb.fits --source grb090510_lat --model JP,SpaM"),
    ("", "bayeslag fit --events grb.fits --source grb090510_lat --model JP --out fit_jp"),
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``bayeslag`` with every sub-command registered."""
    from importlib.metadata import PackageNotFoundError, version

    parser = Parser(
        prog="bayeslag",
        description="Bayesian tests of modified photon dispersion relations with gamma-ray "
        "lags. Each COMMAND has its own options: bayeslag COMMAND --help.",
        epilog=examples_text(EXAMPLES), formatter_class=HelpFormatter)
    try:
        ver = version("bayeslag")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        ver = "unknown"
    parser.add_argument("--version", action="version", version=f"bayeslag {ver}")
    parser.add_argument("--no-cache", action="store_true",
                        help="do not use the persistent compilation cache (default: on, in "
                        "$BAYESLAG_CACHE_DIR or ~/.cache/bayeslag/jax; BAYESLAG_NO_CACHE=1 "
                        "turns it off too)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``bayeslag`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status.

    Every failure is one line on stderr, ``bayeslag COMMAND: error: ...``, and an exit status:
    :data:`EXIT_USAGE` (2) for a user error (an unknown model, a malformed card, bad input, an
    existing output), :data:`EXIT_OS` (1) when the system refuses (a full disk, a read-only
    folder, too little memory), :data:`EXIT_INTERRUPTED` (130) after Ctrl-C and
    :data:`EXIT_INTERNAL` (70) for an unexpected error, which is a bug (set ``BAYESLAG_DEBUG=1``
    to see its traceback). Outputs are written atomically, so none of these leaves a partial
    file behind.
    """
    if sys.stdout is None:  # started with stdout closed: print into the void, not a traceback
        sys.stdout = open(os.devnull, "w", encoding="utf-8")
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    if not args.command:
        parser.print_help()
        return 0
    swallowed = _SwallowedInterrupt()
    try:
        if not args.no_cache:
            from bayeslag._internal.cache import enable_compilation_cache

            args.cache_dir = enable_compilation_cache()
        with warnings.catch_warnings(), swallowed:
            warnings.showwarning = _one_line_warning(args.command)
            status = args.run_command(args)
        if swallowed.seen:  # Ctrl-C landed where Python ignores exceptions: still say so
            print(f"bayeslag {args.command}: interrupted as the work finished (Ctrl-C reached "
                  "a garbage-collection callback, where Python cannot stop the command); its "
                  "outputs are complete", file=sys.stderr)
            return EXIT_INTERRUPTED
        return status
    except BaseException as exc:  # every failure becomes one line
        if isinstance(exc, SystemExit | GeneratorExit):
            raise
        if os.environ.get("BAYESLAG_DEBUG") == "1" and not isinstance(exc, KeyboardInterrupt):
            raise
        status, message = describe_failure(exc, args)
        print(f"bayeslag {args.command}: {message}", file=sys.stderr)
        return status


def console_main() -> NoReturn:
    """The ``bayeslag`` console command: :func:`main` on ``sys.argv[1:]``, then exit.

    The process ends with :func:`exit_process`, which skips the interpreter's teardown.
    """
    exit_process(main())


def exit_process(status: int) -> NoReturn:
    """End the process with ``status`` without Python's teardown of modules and XLA objects.

    After a command that ran JAX, CPython's finalisation (freeing every module, the XLA
    client and its compiled programs) takes ~0.5 s on a 2-core machine, paid after the last
    output is written (``benchmarks/bench_cli.py``). The memory goes back to the system
    anyway, so where nothing is pending this runs the ``atexit`` handlers (JAX's and
    logging's included), flushes stdout and stderr and calls :func:`os._exit`. It falls back
    to :func:`sys.exit` (the full teardown) while another non-daemon thread is alive, when a
    flush fails (a closed pipe: Python's own report of it is kept) or where
    ``BAYESLAG_FULL_EXIT=1``.
    """
    import atexit
    import threading

    if not isinstance(status, int):  # as sys.exit: None is 0, anything else is printed, 1
        if status is not None:
            print(status, file=sys.stderr)
        status = 0 if status is None else 1
    if (os.environ.get("BAYESLAG_FULL_EXIT", "").strip() not in ("", "0")
            or any(t is not threading.main_thread() and t.is_alive() and not t.daemon
                   for t in threading.enumerate())):
        sys.exit(status)
    atexit._run_exitfuncs()
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):
        sys.exit(status)
    os._exit(status)


class _SwallowedInterrupt:
    """Records a Ctrl-C that Python could only report as "Exception ignored".

    While active, a KeyboardInterrupt raised inside a garbage-collection callback or a
    ``__del__`` (e.g. JAX's ``_xla_gc_callback``) sets :attr:`seen` instead of printing a
    traceback; every other unraisable exception goes to the previous hook.
    """

    def __init__(self) -> None:
        self.seen = False
        self._previous: Any = None

    def _hook(self, unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            self.seen = True
        else:
            self._previous(unraisable)

    def __enter__(self) -> _SwallowedInterrupt:
        self._previous = sys.unraisablehook
        sys.unraisablehook = self._hook
        return self

    def __exit__(self, *exc: Any) -> None:
        sys.unraisablehook = self._previous


def describe_failure(exc: BaseException, args: argparse.Namespace) -> tuple[int, str]:
    """The exit status and the one-line message of a failed command."""
    from bayeslag._internal.toml import CardError

    if isinstance(exc, KeyboardInterrupt):
        resumable = getattr(args, "resumable", False)
        return EXIT_INTERRUPTED, ("interrupted; rerun the same command to resume" if resumable
                                  else "interrupted; nothing was written")
    if isinstance(exc, BrokenPipeError):  # the reader of stdout went away (| head)
        with contextlib.suppress(OSError, AttributeError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OS, ("error: stdout was closed before the output was printed (broken "
                         "pipe); files the command writes are complete")
    if isinstance(exc, FileExistsError):
        return EXIT_USAGE, f"error: {exc if exc.errno is None else _os_text(exc)}"
    if isinstance(exc, OSError) and exc.errno == errno.ENAMETOOLONG:
        return EXIT_USAGE, f"error: {_os_text(exc)} (shorten the output name)"
    if isinstance(exc, (FileNotFoundError, NotADirectoryError, IsADirectoryError)):
        return EXIT_USAGE, f"error: {_os_text(exc)}"
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS,
                                                    errno.EACCES, errno.EPERM, errno.EIO,
                                                    errno.ENOMEM, errno.EFBIG):
        return EXIT_OS, f"error: {_os_text(exc)}"
    if isinstance(exc, OSError):
        return EXIT_OS, f"error: {_os_text(exc)}"
    if isinstance(exc, MemoryError):
        return EXIT_OS, ("error: out of memory; ask for fewer realisations or events "
                         "(--realizations, --boost)")
    if isinstance(exc, RecursionError):
        return EXIT_USAGE, "error: input nested too deeply to read"
    if isinstance(exc, (CLIError, CardError, ValueError, OverflowError)):
        return EXIT_USAGE, f"error: {_one_line(cli_message(str(exc)))}"
    if isinstance(exc, KeyError):
        return EXIT_USAGE, f"error: {_one_line(str(exc.args[0] if exc.args else exc))}"
    if type(exc).__name__ == "XlaRuntimeError" and "RESOURCE_EXHAUSTED" in str(exc):
        return EXIT_OS, "error: out of memory in XLA; ask for fewer realisations or events"
    return EXIT_INTERNAL, (f"internal error: {type(exc).__name__}: {_one_line(str(exc))} "
                           "(a bug; rerun with BAYESLAG_DEBUG=1 for the traceback and "
                           "report it)")


def _one_line_warning(command: str):
    """A ``warnings.showwarning`` that prints ``bayeslag COMMAND: warning: TEXT`` (one line)."""

    def show(message, category, filename, lineno, file=None, line=None):
        write_line(f"bayeslag {command}: warning: {_one_line(str(message))} "
                   f"[{category.__name__}]", file or sys.stderr)

    return show


def _os_text(exc: OSError) -> str:
    text = exc.strerror or str(exc)
    names = [n for n in (exc.filename, exc.filename2) if n]
    return f"{text}: {' -> '.join(str(n) for n in names)}" if names else _one_line(str(exc))


def _one_line(text: str, width: int = 600) -> str:
    line = " ".join(text.split())
    return line if len(line) <= width else line[: width - 1] + "…"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
