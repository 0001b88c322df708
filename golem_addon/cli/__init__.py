"""The ``golem`` command: headless batch processing of stereo takes.

Each subcommand lives in its own module here and exposes ``register(subparsers)``, which
adds its parser and sets ``func(args) -> int``. Errors a user can fix are ``GolemError``:
they are printed as one clear line and the exit status is non-zero.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import GolemError

# Subcommand modules, in the order ``golem --help`` lists them.
COMMAND_MODULES: tuple[str, ...] = ("studio", "calibrate", "track")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="golem",
        description="Two-camera markerless motion capture: track, solve, bake and export.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except GolemError as err:
        print(f"golem {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(f"golem {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
