"""Golden ``--json`` outputs of every CLI command, for the behaviour-unchanged check.

The layered rearrangement (issue 11) must not change any command's JSON output. ``CASES``
lists fixed invocations on fixed inputs (simulated with fixed seeds); ``run_cases`` runs them
in-process through ``bayeslag.cli.main`` and returns their parsed JSON, with the parts that
legitimately differ between runs or machines normalised away (``normalise``): paths (the
temporary folder and the repository), wall-clock timings and provenance records.

``python tests/golden/cli_json.py`` writes ``cli_json.json`` beside this file. The committed
file was produced by that command at the revision recorded inside it (the last revision
before the rearrangement), so it is the old code's output, not the new code's.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parents[1]
GOLDEN = HERE / "cli_json.json"
DATA_DIR = Path(os.environ.get("BAYESLAG_DATA_DIR", REPO_ROOT.parent / "shared" / "data"))
HESS_RUNS = sorted((DATA_DIR / "hess-dl3-dr1-pks2155" / "data").glob("*.fits.gz"))[:2]

# Keys whose values are wall-clock times, machine records or provenance: dropped.
_VOLATILE = re.compile(r"(wall_time|_wall_s$|^elapsed|^provenance$|^timing|_seconds$|^created)")

# (name, argv); "{tmp}" is the case folder; cases run in order (later ones read earlier files).
CASES: list[tuple[str, list[str]]] = [
    ("models", ["models", "--json"]),
    ("kappa_dsr2", ["kappa", "--model", "DSR2", "--z", "0.1,0.55,2", "--json"]),
    ("kappa_dsr_params", ["kappa", "--model", "DSR", "--z", "0.5", "--param", "eta3=1",
                          "--H0", "70", "--Om0", "0.3", "--json"]),
    ("sources", ["sources", "--json"]),
    ("simulate_grb", ["simulate", "--source", "grb090510_lat", "--model", "JP", "--lag",
                      "34.6", "--seed", "3", "--out", "{tmp}/grb.fits", "--json"]),
    ("simulate_grb190114c", ["simulate", "--source", "grb190114c_magic", "--model", "JP",
                             "--lag", "0", "--seed", "4", "--out", "{tmp}/g19.csv", "--json"]),
    ("simulate_mkn_poisson", ["simulate", "--source", "mkn501_magic2005", "--model", "SpaM",
                              "--lag", "10", "--realizations", "2", "--mode", "poisson",
                              "--seed", "7", "--out", "{tmp}/mkn.csv", "--json"]),
    ("events_grb", ["events", "{tmp}/grb.fits", "--json"]),
    ("events_mkn_window", ["events", "{tmp}/mkn.csv", "--t-start", "100", "--t-stop", "900",
                           "--json"]),
    ("limits_grb_jp", ["limits", "--events", "{tmp}/grb.fits", "--source", "grb090510_lat",
                       "--model", "JP", "--json"]),
    ("limits_combined_dsr2", ["limits", "--events", "{tmp}/grb.fits", "--source",
                              "grb090510_lat", "--events", "{tmp}/g19.csv", "--source",
                              "grb190114c_magic", "--model", "DSR2", "--json"]),
    ("limits_mkn_realization", ["limits", "--events", "{tmp}/mkn.csv", "--source",
                                "mkn501_magic2005", "--model", "CInd", "--realization", "1",
                                "--H0", "70", "--json"]),
    ("coverage", ["coverage", "--source", "grb090510_lat", "--model", "JP", "--lag", "0",
                  "--realizations", "8", "--seed", "2", "--json"]),
    ("fit_grb", ["fit", "--events", "{tmp}/grb.fits", "--source", "grb090510_lat", "--model",
                 "JP", "--num-warmup", "150", "--num-samples", "150", "--num-chains", "2",
                 "--chain-method", "sequential",
                 "--seed", "2", "--no-progress", "--no-dashboard",
                 "--accept-failed-diagnostics", "--out", "{tmp}/fit", "--json",
                 # the exact path the golden output was made with (issue 15 made the μ
                 # interpolant the default; tests/numpyro_models/test_lambda_interpolated.py)
                 "--likelihood", "exact"]),
    ("compare_grb", ["compare", "--events", "{tmp}/grb.fits", "--source", "grb090510_lat",
                     "--models", "JP,DSR2,nolag", "--evidence", "quadrature", "--out",
                     "{tmp}/cmp", "--json", "--likelihood", "exact"]),
]
if HESS_RUNS:
    CASES.append(("events_hess_on_region",
                  ["events", *map(str, HESS_RUNS), "--on-region", "0.11", "--json"]))


def normalise(obj: Any, tmp: str) -> Any:
    """Drop volatile keys; write paths relative to the case folder / repository."""
    if isinstance(obj, dict):
        return {k: normalise(v, tmp) for k, v in obj.items() if not _VOLATILE.search(str(k))}
    if isinstance(obj, list):
        return [normalise(v, tmp) for v in obj]
    if isinstance(obj, str):
        # the data folder may be reached through a link (CI lays shared/ beside the clone):
        # both its spelling and its resolved path stand for {data}
        for data in sorted({str(DATA_DIR.resolve()), str(DATA_DIR)}, key=len, reverse=True):
            obj = obj.replace(data, "{data}")
        return obj.replace(tmp, "{tmp}").replace(str(REPO_ROOT), "{repo}")
    return obj


def run_case(argv: list[str], tmp: str) -> Any:
    """Run one command in-process and return its parsed, normalised JSON."""
    from bayeslag.cli import main

    argv = [a.replace("{tmp}", tmp) for a in argv]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(argv)
    if rc != 0:
        raise RuntimeError(f"bayeslag {' '.join(argv)} exited {rc}")
    lines = [ln for ln in out.getvalue().splitlines() if ln.strip()]
    if len(lines) != 1:
        raise RuntimeError(f"bayeslag {argv[0]} --json printed {len(lines)} lines")
    return normalise(json.loads(lines[0]), tmp)


def run_cases(tmp: str) -> dict[str, Any]:
    return {name: run_case(argv, tmp) for name, argv in CASES}


def main() -> None:
    import bayeslag

    rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                         text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        outputs = run_cases(str(Path(tmp).resolve()))
    record = {"revision": rev, "bayeslag": bayeslag.__version__,
              "command": "python tests/golden/cli_json.py", "python": sys.version.split()[0],
              "outputs": outputs}
    GOLDEN.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN} ({len(outputs)} cases at {rev[:10]})")


if __name__ == "__main__":
    main()
