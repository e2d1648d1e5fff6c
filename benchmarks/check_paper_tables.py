"""Compare a new run of the paper study with the committed ``results/paper`` tables.

The issue-15 guard for performance work on the study: every number of
``tables/study_summary.json`` within ``--rtol`` (default 1e-4, the study's stated accuracy on
the limits) plus ``--atol`` (1e-6), and ``tables/checks.json`` (the paper comparisons) equal.

Usage::

    .venv/bin/bayeslag reproduce --out /tmp/paper-new --no-progress
    .venv/bin/python benchmarks/check_paper_tables.py /tmp/paper-new [--reference results/paper]

Exit status 0 when they agree, 1 otherwise (the first differences are printed).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bayeslag.study.tables import table_differences


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("new", type=Path, help="the --out folder of the new reproduce run")
    parser.add_argument("--reference", type=Path,
                        default=Path(__file__).resolve().parents[1] / "results" / "paper")
    parser.add_argument("--rtol", type=float, default=1e-4)
    parser.add_argument("--atol", type=float, default=1e-6)
    args = parser.parse_args(argv)
    problems = []
    for name, kwargs in (("study_summary.json", {"rtol": args.rtol, "atol": args.atol}),
                         ("checks.json", {"rtol": 0.0, "atol": 0.0})):
        new = json.loads((args.new / "tables" / name).read_text())
        old = json.loads((args.reference / "tables" / name).read_text())
        if name == "study_summary.json":  # the configuration may differ in run details
            new, old = new.get("rows"), old.get("rows")
        problems += [f"{name}: {p}" for p in table_differences(new, old, **kwargs)]
    for line in problems[:40]:
        print(line)
    print(f"{len(problems)} difference(s) beyond rtol {args.rtol:g}, atol {args.atol:g} "
          f"({args.new} against {args.reference})")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
