"""Compare a new run of the paper study with the committed ``results/paper`` tables.

The issue-15 guard for performance work on the study: every number of
``tables/study_summary.json`` within ``--rtol`` (default 1e-4) plus ``--atol`` (1e-6), or — for
the medians, 16/84 % quantiles and means over realisations — within ``--spread-tol`` (default
0.01) × half the 16–84 % spread of that quantity (≈ σ over realisations; the Monte Carlo error
of a median of 1000 realisations is ≈ 0.04 σ, so 0.01 σ is a quarter of the tables' own
accuracy), and ``tables/checks.json`` (the paper comparisons): every verdict, statement and
criterion equal, its displayed numbers ("ours", rounded for the report) within ``--rtol`` or
one unit of their last displayed digit. ``--spread-tol 0`` is the plain rtol/atol comparison.

Usage::

    .venv/bin/bayeslag reproduce --out /tmp/paper-new --no-progress
    .venv/bin/python benchmarks/check_paper_tables.py /tmp/paper-new [--reference results/paper]

Exit status 0 when they agree, 1 otherwise (the first differences are printed).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from bayeslag.study.tables import table_differences

_NUMBER = re.compile(r"-?\d+(?:\.(\d+))?(?:e[-+]?\d+)?")


def _displayed(text: str) -> tuple[str, list[tuple[float, float]]]:
    """A displayed text without its numbers, and each number with one unit of its last digit."""
    nums = [(float(m.group(0)), 10.0 ** -len(m.group(1) or "")) for m in _NUMBER.finditer(text)]
    return _NUMBER.sub("#", text), nums


def check_differences(new: list, old: list, rtol: float) -> list[str]:
    """checks.json: everything equal but the displayed numbers of "ours" (module doc)."""
    if len(new) != len(old):
        return [f"{len(new)} entries != {len(old)}"]
    out = []
    for i, (a, b) in enumerate(zip(new, old, strict=True)):
        for key in sorted(set(a) | set(b)):
            x, y = a.get(key), b.get(key)
            if key != "ours" or isinstance(x, bool) or isinstance(y, bool):
                if x != y:
                    out.append(f"[{i}].{key}: {x!r} != {y!r}")
                continue
            tx, nx = _displayed(str(x))
            ty, ny = _displayed(str(y))
            ok = tx == ty and len(nx) == len(ny) and all(
                abs(u - v) <= max(rtol * abs(v), unit * 1.000001)  # unit of the reference
                for (u, _), (v, unit) in zip(nx, ny, strict=True))
            if not ok:
                out.append(f"[{i}].{key}: {x!r} != {y!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("new", type=Path, help="the --out folder of the new reproduce run")
    parser.add_argument("--reference", type=Path,
                        default=Path(__file__).resolve().parents[1] / "results" / "paper")
    parser.add_argument("--rtol", type=float, default=1e-4)
    parser.add_argument("--atol", type=float, default=1e-6)
    parser.add_argument("--spread-tol", type=float, default=0.01)
    args = parser.parse_args(argv)
    problems = []
    for name in ("study_summary.json", "checks.json"):
        new = json.loads((args.new / "tables" / name).read_text())
        old = json.loads((args.reference / "tables" / name).read_text())
        if name == "study_summary.json":  # the configuration may differ in run details
            found = table_differences(new.get("rows"), old.get("rows"), rtol=args.rtol,
                                      atol=args.atol, spread_tol=args.spread_tol)
        else:
            found = check_differences(new, old, args.rtol)
        problems += [f"{name}: {p}" for p in found]
    for line in problems[:40]:
        print(line)
    print(f"{len(problems)} difference(s) beyond rtol {args.rtol:g}, atol {args.atol:g}, "
          f"spread_tol {args.spread_tol:g} "
          f"({args.new} against {args.reference})")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
