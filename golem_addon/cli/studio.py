"""``golem studio``: render synthetic stereo takes with exact ground truth.

    golem studio list
    golem studio render MOTION -o DIR [--seconds S] [--size 640x480] [--fps 30] [--seed 0]
                        [--images] [--codec ffv1|mjpg] [--shadow 0.35]
    golem studio board -o DIR [--board 9x6] [--square S] [--views N] [--size 640x480]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import GolemError
from .progress import Progress


class StudioArgError(GolemError):
    """A bad studio command-line value."""


def _pair(text: str, what: str, example: str) -> tuple[int, int]:
    try:
        a, b = text.lower().split("x")
        out = (int(a), int(b))
    except ValueError:
        raise StudioArgError(f"{what} {text!r} is not of the form {example}.",
                             f"Write it like {example}.") from None
    if min(out) <= 0:
        raise StudioArgError(f"{what} {text!r} must be positive.", f"Write it like {example}.")
    return out


def _config(args):
    from ..studio import StudioConfig

    size = _pair(args.size, "--size", "640x480")
    if size[0] < 16 or size[1] < 12:
        raise StudioArgError(f"--size {args.size} is too small.", "Use at least 16x12.")
    if args.fps <= 0:
        raise StudioArgError(f"--fps {args.fps} must be positive.", "Use e.g. --fps 30.")
    shadow = float(getattr(args, "shadow", 0.0))
    if not 0.0 <= shadow < 1.0:
        raise StudioArgError(f"--shadow {shadow} is outside [0, 1).",
                             "Use e.g. --shadow 0.35 (0 for no shadow).")
    return StudioConfig(size=size, fps=args.fps, seed=args.seed, shadow=shadow)


def _list(args) -> int:
    from ..studio import list_motions

    for name, desc in list_motions().items():
        print(f"{name:14s} {desc}")
    return 0


def _render(args) -> int:
    from ..studio import list_motions
    from ..studio.take import render_and_write_take

    config = _config(args)
    if args.motion not in list_motions():
        known = ", ".join(list_motions())
        raise StudioArgError(f"unknown motion {args.motion!r}.", f"Use one of: {known} "
                             "(see 'golem studio list').")
    if args.seconds is not None and args.seconds <= 0:
        raise StudioArgError(f"--seconds {args.seconds} must be positive.",
                             "Give the motion's length in seconds, e.g. --seconds 5.")
    with Progress(None, f"rendering {args.motion} to {args.output}", unit="pairs") as p:
        take, paths = render_and_write_take(args.motion, args.output, args.seconds, config,
                                            images=args.images, codec=args.codec,
                                            progress=p.update)
    print(f"wrote {len(take)} frame pairs ({take.ranges}) to {Path(args.output)}")
    for k in ("left", "right", "cameras", "calib_points", "truth", "take"):
        print(f"  {k}: {paths[k]}")
    return 0


def _board(args) -> int:
    from ..studio.calib import write_board_views

    config = _config(args)
    board = _pair(args.board, "--board", "9x6")
    if args.square <= 0:
        raise StudioArgError(f"--square {args.square} must be positive.",
                             "Give the square size in metres, e.g. --square 0.12.")
    if args.views < 2:
        raise StudioArgError(f"--views {args.views} is too few.", "Use at least 2.")
    paths = write_board_views(config, args.output, board=board, square=args.square,
                              n_views=args.views)
    print(f"wrote {args.views} chessboard views ({board[0]}x{board[1]} inner corners, "
          f"square {args.square} m; view 0 lies on the floor and defines the world frame)")
    for k, v in paths.items():
        print(f"  {k}: {v}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("studio", help="render synthetic stereo takes with ground truth",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="studio_command", metavar="ACTION", required=True)
    ls = sub.add_parser("list", help="list the motions")
    ls.set_defaults(func=_list)

    def common(q):
        q.add_argument("-o", "--output", required=True, help="output folder")
        q.add_argument("--size", default="640x480", help="image size WxH (default 640x480)")
        q.add_argument("--fps", type=float, default=30.0, help="frame rate (default 30)")
        q.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")

    r = sub.add_parser("render", help="render a take: two videos, cameras, truth")
    r.add_argument("motion", help="motion name (see 'golem studio list')")
    r.add_argument("--seconds", type=float, default=None,
                   help="length of the motion part (default: the motion's own length)")
    r.add_argument("--images", action="store_true", help="also write PNG sequences")
    r.add_argument("--shadow", type=float, default=0.0,
                   help="darken the floor in the performer's shadow by this much (e.g. 0.35)")
    r.add_argument("--codec", choices=("ffv1", "mjpg"), default="ffv1",
                   help="video codec: ffv1 (lossless, default) or mjpg (small, lossy)")
    common(r)
    r.set_defaults(func=_render)
    b = sub.add_parser("board", help="render chessboard views for calibration")
    b.add_argument("--board", default="9x6", help="inner corners, e.g. 9x6")
    b.add_argument("--square", type=float, default=0.12, help="square size, m (default 0.12)")
    b.add_argument("--views", type=int, default=16, help="number of views (default 16)")
    common(b)
    b.set_defaults(func=_board)
