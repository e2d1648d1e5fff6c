"""Every CLI command's ``--json`` output is unchanged by the rearrangement (issue 11).

The reference outputs in ``tests/golden/cli_json.json`` were produced by
``python tests/golden/cli_json.py`` at the revision recorded in the file (the last one before
the layered house): the old code's answers on fixed inputs (simulated with fixed seeds), not
the new code's. Paths, wall-clock times and provenance are normalised away (see that script).

Tolerance: strings, keys, integers, booleans and nulls must be equal; floats to 1e-12
relative (plus 1e-300 absolute); NaN (printed by ``fit --json`` for undefined diagnostics)
equals NaN. The code was moved, not changed, so the numbers are expected
to be identical; the margin only allows for a different XLA fusion order if a function now
compiles inside another jit boundary. A NUTS chain is sensitive to the last bit of its first
gradient, so a real change in the likelihood or the sampler shows up far above it.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("cli_json", HERE / "golden" / "cli_json.py")
cli_json = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cli_json)

GOLDEN = json.loads(cli_json.GOLDEN.read_text())["outputs"]
REL = 1e-12


def _diff(a: Any, b: Any, where: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}.{k}: only in {'golden' if k in a else 'new output'}")
            else:
                _diff(a[k], b[k], f"{where}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{where}: length {len(a)} (golden) != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            _diff(x, y, f"{where}[{i}]", out)
    elif (isinstance(a, float) or isinstance(b, float)) and not isinstance(a, bool) \
            and not isinstance(b, bool) and isinstance(a, int | float) \
            and isinstance(b, int | float):
        if not (math.isclose(a, b, rel_tol=REL, abs_tol=1e-300)
                or (math.isnan(a) and math.isnan(b))):
            out.append(f"{where}: {a!r} (golden) != {b!r}")
    elif a != b or type(a) is not type(b):
        out.append(f"{where}: {a!r} (golden) != {b!r}")


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """Run every case once, in order (later cases read the files earlier ones wrote)."""
    tmp = str(tmp_path_factory.mktemp("cli_golden").resolve())
    return {name: cli_json.run_case(argv, tmp) for name, argv in cli_json.CASES}


@pytest.mark.parametrize("name", [name for name, _ in cli_json.CASES])
def test_json_output_unchanged(outputs, name):
    if name not in GOLDEN:
        pytest.skip(f"no golden output for {name} (its input data were absent when it was made)")
    problems: list[str] = []
    _diff(GOLDEN[name], outputs[name], name, problems)
    assert not problems, "\n".join(problems[:20])
