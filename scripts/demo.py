"""``make demo``: run Golem's main job on the bundled synthetic sample take, results in out/."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.parse_args(argv)
    print("demo: the pipeline stages have not landed yet", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
