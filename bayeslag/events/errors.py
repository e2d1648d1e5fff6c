"""The errors and warnings of the event layer, at its bottom (no other bayeslag module below).

:class:`EventListError` (bad event-list input, naming the file and the column) and
:class:`EnergyUnitWarning` (energies whose magnitude suggests a wrong unit) are re-exported by
:mod:`bayeslag.events.container` and :mod:`bayeslag.events`; they live here so that the modules
the container's conversions use (units, validation, the GADF conventions) need not import the
container. :func:`origin_path` names the file of a list's metadata in messages.
"""

from __future__ import annotations

import os
from typing import Any

__all__ = ["EnergyUnitWarning", "EventListError", "origin_path"]


class EventListError(ValueError):
    """Bad event-list input: the message names the file (if any), the column and the problem."""

    def __init__(self, message: str, *, path: str | os.PathLike[str] | None = None,
                 column: str | None = None) -> None:
        self.path = str(path) if path else None
        self.column = column
        self.detail = message
        prefix = ""
        if self.path:
            prefix += f"{self.path}: "
        if column:
            prefix += f"column '{column}': "
        super().__init__(prefix + message)

    def __reduce__(self) -> tuple[Any, ...]:
        return (EventListError, (str(self),))


class EnergyUnitWarning(UserWarning):
    """The energies of a list have a magnitude that suggests a wrong unit (see module doc)."""


def origin_path(meta: Any) -> str | None:
    """The file a list was read from, for messages (None for a simulated or unnamed list).

    ``meta`` is an :class:`~bayeslag.events.EventMeta` (anything with an ``origin`` string).
    """
    return meta.origin if meta.origin not in ("", "simulated") else None
