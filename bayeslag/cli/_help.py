"""The ``--help`` of the commands: every option with its default, examples at the end.

Every command registers its parser with :func:`add_command`, which sets
:class:`HelpFormatter` (each option's help ends with ``(default: X)`` unless the text already
says what the default is, or there is none to say: flags, ``None``) and an epilog of examples
(kept as written).
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Sequence
from typing import Any

__all__ = ["EXAMPLE_WIDTH", "HelpFormatter", "add_command", "examples_text", "wrap_command"]


class HelpFormatter(argparse.HelpFormatter):
    """Help with ``(default: X)`` appended where it says something; examples kept as written.

    The description is wrapped to the terminal as usual; the epilog of examples (a text that
    starts with ``Example``) keeps its lines, as :class:`argparse.RawDescriptionHelpFormatter`
    would keep them.
    """

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith("Example"):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if not action.option_strings or "%(default)" in text or "default" in text.lower():
            return text
        default = action.default
        if default is None or default is argparse.SUPPRESS or isinstance(default, bool) \
                or default == [] or default == "":
            return text
        return f"{text} (default: %(default)s)"


#: Longest line of an example command before it continues on the next line.
EXAMPLE_WIDTH = 86


def wrap_command(command: str, width: int = EXAMPLE_WIDTH) -> list[str]:
    """A command line in lines of about ``width``, broken before options.

    Each line that continues ends in a backslash, as a shell reads it.
    """
    parts = re.split(r" (?=--)", command.strip())
    lines: list[str] = []
    current = parts[0]
    for part in parts[1:]:
        if len(current) + 1 + len(part) > width:
            lines.append(current + " \\")
            current = "    " + part
        else:
            current += " " + part
    lines.append(current)
    return lines


def examples_text(examples: Sequence[tuple[str, str]]) -> str:
    """The epilog: ``Examples:`` then each ``# comment`` and its command line, indented."""
    lines = ["Examples:" if len(examples) > 1 else "Example:"]
    for comment, command in examples:
        if comment:
            lines.append(f"  # {comment}")
        lines.extend(f"  {line}" for line in wrap_command(command))
    return "\n".join(lines)


def add_command(sub: Any, name: str, *, help: str, examples: Sequence[tuple[str, str]],
                description: str | None = None) -> argparse.ArgumentParser:
    """A sub-command parser with :class:`HelpFormatter` and an epilog of ``examples``.

    ``examples`` are ``(comment, command line)`` pairs; a test parses every command line
    that starts with ``bayeslag``, so that they stay valid.
    """
    text = description or _sentence(help)
    if "%(prog)" not in text:  # argparse %-formats help strings, a description only then
        text = text.replace("%%", "%")
    return sub.add_parser(name, help=help, description=text,
                          epilog=examples_text(examples), formatter_class=HelpFormatter)


def _sentence(text: str) -> str:
    text = text.strip()
    return (text[:1].upper() + text[1:] + ("" if text.endswith(".") else ".")) if text else text
