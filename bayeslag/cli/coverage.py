"""``bayeslag coverage``: coverage of the 3.84 interval and bias of λ_min."""

from __future__ import annotations

import argparse

from bayeslag.cli._common import (
    CLIError,
    check_outputs,
    finite_float,
    print_json,
    seed,
    table,
)

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``coverage`` sub-command."""
    p = sub.add_parser("coverage", help="coverage of the 3.84 interval and bias of λ_min "
                       "over simulated realisations")
    p.add_argument("--source", action="append", required=True,
                   help="source card(s); several (or a comma list) also give the combination")
    p.add_argument("--model", default="JP", help="card used to inject the lag")
    p.add_argument("--analysis-model", action="append",
                   help="card(s) used in the analysis (default: --model)")
    p.add_argument("--lag", type=finite_float, default=0.0, help="injected λ [s/TeV^I]")
    p.add_argument("--boost", type=finite_float, default=1.0)
    p.add_argument("--realizations", type=int, default=1000)
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--out", help="write the result as JSON (with provenance)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run_command=run)


def run(args: argparse.Namespace) -> int:
    """Simulate, analyse and print the coverage and bias table."""
    from bayeslag._internal.jsonio import provenance, to_plain, write_json
    from bayeslag.validation import coverage_and_bias

    if not 1 <= args.realizations <= 1_000_000:
        raise CLIError(f"--realizations must be in [1, 1000000], got {args.realizations}")
    if not 0 < args.boost <= 1e6:
        raise CLIError(f"--boost must be in (0, 1e6], got {args.boost:g}")
    if args.out:
        check_outputs([args.out], args.overwrite, "--out")
    sources = [x for v in args.source for x in v.split(",") if x]
    models = [x for v in (args.analysis_model or [args.model]) for x in v.split(",") if x]
    result = coverage_and_bias(sources, args.model, args.lag, boost=args.boost,
                               num_realizations=args.realizations, seed=args.seed,
                               analysis_models=models)
    result["provenance"] = provenance(config={k: v for k, v in vars(args).items()
                                              if not k.startswith("_") and k != "run_command"})
    # statistics of too few finite values (a standard error of one realisation) are NaN: null
    doc = to_plain(result, nonfinite_as_none=True)
    if args.out:
        write_json(args.out, doc, allow_nan=False)
    if args.json:
        print_json(doc)
        return 0
    rows = [[r["data"], r["analysis_model"], f"{r['coverage']:.3f}",
             f"[{r['coverage_ci95'][0]:.3f}, {r['coverage_ci95'][1]:.3f}]",
             str(r["num_unbounded"]), f"{r['lambda_min_mean']:.4g} ± {r['lambda_min_sem']:.2g}",
             f"{r['lambda_min_median']:.4g}"] for r in result["results"]]
    print(f"λ_true = {args.lag:g} ({args.model}), boost {args.boost:g}, "
          f"{args.realizations} realisations, seed {args.seed}")
    print(table(rows, ["data", "analysed with", "coverage", "95% CI", "unbounded",
                       "mean λ_min", "median λ_min"]))
    return 0
