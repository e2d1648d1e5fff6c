"""Where a warm ``bayeslag limits`` process spends its time: reading the compiled program back.

Issue 15's target "warm six-card ``limits`` faster than the NumPy reference" is missed at
14 910 events on the 2-core AMD EPYC machine (README *Speed*). This script measures the part
of that process that a NumPy analysis does not have: deserialising the compiled limit search
from JAX's persistent compilation cache (``backend.deserialize_executable``, the call inside
``jax._src.compilation_cache.get_executable_and_time``), for each value of ``XLA_FLAGS`` given.

For each flag set, in a fresh cache folder: one ``bayeslag limits`` process (six cards, the
simulated Mkn 501 file at boost 10, as ``bench_cli.py``) fills the cache; then a child process
with the same ``XLA_FLAGS`` reads the cache entry of the limit search (``jit_call_exported``)
and times ``deserialize_executable`` ``--repeats`` times; then the whole warm ``limits``
process is timed ``--repeats`` times.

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
from jax._src import compilation_cache as cc, compiler, xla_bridge
from jax._src.lib import xla_client
path = glob.glob(sys.argv[1] + "/jit_call_exported-*-cache")[0]
blob = open(path, "rb").read()
ser, _ = cc.extract_executable_and_time(cc.decompress_executable(blob))
backend = xla_bridge.get_backend()
dev = backend.devices()[0]
devs = xla_client.DeviceList((dev,))
opts = compiler.get_compile_options(num_replicas=1, num_partitions=1,
                                    device_assignment=[[dev]])
times = []
for _ in range(int(sys.argv[2])):
    t = time.perf_counter()
    backend.deserialize_executable(ser, devs, opts)
    times.append(time.perf_counter() - t)
print(json.dumps({"compressed_bytes": len(blob), "serialized_bytes": len(ser),
                  "deserialize_s": times}))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--flags", nargs="*", default=["", "--xla_cpu_parallel_codegen_split_count=2",
                                                   "--xla_backend_optimization_level=1"])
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
