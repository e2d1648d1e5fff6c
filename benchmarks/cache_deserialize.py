"""Where a warm ``bayeslag limits`` process spends its time: loading the compiled program.

This script measures the part of a warm ``limits`` process that a NumPy analysis does not
have: loading the limit search's stored executable (``bayeslag/_internal/exported.py``:
``jax.experimental.serialize_executable.deserialize_and_load`` of the entry in
``bayeslag-exported/``), for each value of ``XLA_FLAGS`` given.

For each flag set, in a fresh cache folder: one ``bayeslag limits`` process (six cards, the
simulated Mkn 501 file at boost 10, as ``bench_cli.py``) fills the cache and the store; then a
child process with the same ``XLA_FLAGS`` reads the stored entry and times its loading
``--repeats`` times; then the whole warm ``limits`` process is timed ``--repeats`` times.

Usage::

    .venv/bin/python benchmarks/cache_deserialize.py [--repeats 3] \
        [--flags "" "--xla_cpu_parallel_codegen_split_count=2"] [--output JSON]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import cpu_model, load_average

CARDS = "JP,SpaM,RekaP,CInd,DSR1,DSR2"
_CHILD = r"""
import glob, json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
from jax.experimental import serialize_executable
from bayeslag._internal import exported
(path,) = glob.glob(sys.argv[1] + "/bayeslag-exported/*" + exported.SUFFIX)
blob = open(path, "rb").read()
ser, in_tree, out_tree = exported.read_entry(blob)
times = []
for _ in range(int(sys.argv[2])):
    t = time.perf_counter()
    serialize_executable.deserialize_and_load(ser, in_tree, out_tree)
    times.append(time.perf_counter() - t)
print(json.dumps({"compressed_bytes": len(blob), "serialized_bytes": len(ser),
                  "deserialize_s": times}))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--flags", nargs="*", default=[""])
    ap.add_argument("--output", default=None)
    args = ap.parse_args(argv)
    out: dict = {"cpu": cpu_model(), "nproc": os.cpu_count(), "load_before": load_average(),
                 "cases": []}
    with tempfile.TemporaryDirectory() as tmp:
        events = Path(tmp) / "m10.fits"
        base = {**os.environ, "BAYESLAG_CACHE_DIR": str(Path(tmp) / "sim-cache")}
        subprocess.run([sys.executable, "-m", "bayeslag.cli", "simulate", "--source",
                        "mkn501_magic2005", "--model", "JP", "--lag", "0", "--seed",
                        "20260501", "--boost", "10", "--out", str(events)], env=base,
                       check=True, capture_output=True)
        limits = [sys.executable, "-m", "bayeslag.cli", "limits", "--events", str(events),
                  "--source", "mkn501_magic2005", "--model", CARDS]
        for i, flags in enumerate(args.flags):
            cache = Path(tmp) / f"cache{i}"
            env = {**os.environ, "BAYESLAG_CACHE_DIR": str(cache), "XLA_FLAGS": flags}
            subprocess.run(limits, env=env, check=True, capture_output=True)  # fills the cache
            child = subprocess.run([sys.executable, "-c", _CHILD, str(cache),
                                    str(args.repeats)], env=env, check=True,
                                   capture_output=True, text=True)
            case = {"xla_flags": flags, **json.loads(child.stdout.strip().splitlines()[-1])}
            walls = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                subprocess.run(limits, env=env, check=True, capture_output=True)
                walls.append(time.perf_counter() - t0)
            case["warm_limits_process_s"] = walls
            out["cases"].append(case)
            print(f"XLA_FLAGS={flags!r}: deserialize best {min(case['deserialize_s']):.3f} s "
                  f"(serialized {case['serialized_bytes'] / 1e6:.2f} MB), warm limits best "
                  f"{min(walls):.2f} s")
    out["load_after"] = load_average()
    if args.output:
        Path(args.output).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
