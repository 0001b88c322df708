"""``python -m bench [--quick] [NAME ...]``: run benchmarks and print their tables."""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import time
from pathlib import Path

# One BLAS thread, set before numpy loads: the per-frame work is tiny arrays, for which
# OpenBLAS's threads only spin (they doubled the stereo stage's CPU time, all threads
# counted), and the targets are per core. Blender's own numpy is used the same way.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def available() -> list[str]:
    here = Path(__file__).parent
    return sorted(m.name[len("bench_"):] for m in pkgutil.iter_modules([str(here)])
                  if m.name.startswith("bench_"))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    p.add_argument("names", nargs="*", help=f"benchmarks to run (default all: {available()})")
    p.add_argument("--quick", action="store_true", help="fewer frames, for a smoke run")
    args = p.parse_args(argv)
    names = args.names or available()
    unknown = sorted(set(names) - set(available()))
    if unknown:
        p.error(f"unknown benchmark(s) {unknown}; available: {available()}")
    for name in names:
        t0 = time.perf_counter()
        mod = importlib.import_module(f"bench.bench_{name}")
        for table in mod.run(quick=args.quick):
            print(table.render(), flush=True)
        print(f"[{name}: {time.perf_counter() - t0:.1f} s]\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
