"""``python -m bench [--quick] [NAME ...]``: run benchmarks and print their tables."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import time
from pathlib import Path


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
