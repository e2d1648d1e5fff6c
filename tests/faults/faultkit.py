"""What the fault cases share besides fixtures: the :class:`Outcome` of a command and the
file snapshots that show nothing changed
(``from faults.faultkit import snapshot, assert_unchanged``).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import pytest

KIND_PROPERTY = "fault_kind"


@dataclass
class Outcome:
    """What one command did: exit status, stdout, stderr."""

    argv: list[str]
    status: int
    stdout: str
    stderr: str
    request: pytest.FixtureRequest | None = None

    def _record(self, kind: str) -> None:
        if self.request is not None:
            node = self.request.node
            node.user_properties.append((KIND_PROPERTY, kind))

    def error(self, status: int, *words: str) -> Outcome:
        """Assert a clear one-line error with exit ``status`` whose text contains ``words``."""
        self._record("error")
        assert "Traceback" not in self.stderr + self.stdout, self._show()
        assert self.status == status, self._show()
        lines = [ln for ln in self.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1, f"stderr must be one line:\n{self._show()}"
        for w in words:
            assert w.lower() in lines[0].lower(), f"stderr does not name {w!r}:\n{self._show()}"
        return self

    def ok(self, kind: str = "correct") -> Outcome:
        """Assert exit 0 without a traceback (``kind``: how the suite counts it)."""
        self._record(kind)
        assert "Traceback" not in self.stderr + self.stdout, self._show()
        assert self.status == 0, self._show()
        return self

    def killed(self) -> Outcome:
        """Assert the process died of SIGKILL (nothing to print; the case checks the files)."""
        import signal

        self._record("correct")
        assert self.status == -signal.SIGKILL, self._show()
        return self

    def _show(self) -> str:
        return (f"$ bayeslag {' '.join(self.argv)}\nexit {self.status}\n--- stdout\n"
                f"{self.stdout[-3000:]}\n--- stderr\n{self.stderr[-3000:]}")


def process_env(**extra: str) -> dict[str, str]:
    """The environment of a ``python -m bayeslag.cli`` subprocess (CPU JAX, float64)."""
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1", **extra}
    env.pop("BAYESLAG_DEBUG", None)
    return env


def snapshot(folder: Path) -> dict[str, str]:
    """The sha256 of every file under ``folder`` (compare before and after a command)."""
    out = {}
    for p in sorted(Path(folder).rglob("*")):
        if p.is_file():
            out[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def assert_unchanged(before: dict[str, str], folder: Path) -> None:
    """Every file of ``before`` is still there with the same bytes (new files are allowed)."""
    after = snapshot(folder)
    changed = [k for k, v in before.items() if after.get(k) != v]
    assert not changed, f"files changed or lost: {changed}"


def fit_argv(events, out, *extra, model="JP", source="grb090510_lat"):
    """``bayeslag fit`` with the shortest settings that still pass its checks (2 chains)."""
    return ["fit", "--model", model, "--events", str(events), "--source", source, "--out",
            str(out), "--num-warmup", "10", "--num-samples", "10", "--num-chains", "2",
            "--chain-method", "sequential", "--no-progress", "--accept-failed-diagnostics",
            *extra]


def compare_argv(events, out, *extra, source="grb090510_lat"):
    """``bayeslag compare`` of JP and DSR2 by quadrature (the cheapest evidence)."""
    return ["compare", "--models", "JP,DSR2", "--evidence", "quadrature", "--events",
            str(events), "--source", source, "--out", str(out), *extra]
