"""``golem calibrate``: calibrate the stereo rig and write one calibration file.

    golem calibrate points POINTS.json -o CALIB.json [--model affine|projective] [--size WxH]
    golem calibrate board LEFT RIGHT --board 9x6 --square 0.06 -o CALIB.json
                          [--floor-frame N] [--max-views N] [--pair-by-position]

``points``: known 3D points with their pixel positions in both images (the format of
``calib_points.json``: ``{"units": "m", "points": [{"xyz": [x, y, z], "left": [u, v],
"right": [u, v]}, ...]}``). The image size comes from the file's ``"image_size"``, else
``--size``, else the ``cameras.json`` beside it (as written by ``golem studio render``).
The projective model needs at least 6 non-coplanar points; the paper's affine model 4.

``board``: two synchronised videos, image sequences or camera indices of a chessboard
(``--board`` counts its inner corners, ``--square`` is a square's side in metres) moved
through the capture volume (two image sequences pair by the numbers in their names, or in
order with ``--pair-by-position``). One frame, ``--floor-frame`` (default 0, the first),
shows the board lying flat on the floor: it defines the world frame (origin at the board's
front-left inner corner as seen from the cameras, +X along the board's first dimension to
the right, +Z up, +Y away from the cameras). Intrinsics with distortion per camera
(OpenCV ``calibrateCamera``), then the right camera's pose (``stereoCalibrate``).

Warnings (reprojection RMS above 1 px) are printed; the exit status is 0 when a file was
written, non-zero with a one-line reason otherwise.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import CalibrationError
from .progress import Progress


def _pair(text: str, what: str, example: str) -> tuple[int, int]:
    try:
        a, b = str(text).lower().split("x")
        out = (int(a), int(b))
    except ValueError:
        raise CalibrationError(f"{what} {text!r} is not of the form {example}.",
                               f"write it like {example}") from None
    if min(out) <= 0:
        raise CalibrationError(f"{what} {text!r} must be positive.", f"write it like {example}")
    return out


def _sizes_beside(points_path: Path):
    cams = points_path.parent / "cameras.json"
    if not cams.is_file():
        return None
    try:
        d = json.loads(cams.read_text())
        return tuple(tuple(int(v) for v in d[side]["image_size"]) for side in ("left", "right"))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _report(calib, path: Path) -> None:
    for w in calib.warnings:
        print(f"golem calibrate: warning: {w}", file=sys.stderr)
    rms = ", ".join(f"{s} {r:.3f} px" for s, r in zip(("left", "right"), calib.rms,
                                                        strict=True))
    print(f"wrote {calib.model} calibration to {path} (reprojection RMS: {rms})")


def _points(args) -> int:
    from ..tracking.calibration import calibrate_points, load_points

    path = Path(args.points)
    xyz, ul, ur, sizes = load_points(path)
    if sizes is None and args.size:
        s = _pair(args.size, "--size", "640x480")
        sizes = (s, s)
    if sizes is None:
        sizes = _sizes_beside(path)
    if sizes is None:
        raise CalibrationError(
            f"the image size of the cameras is unknown ({path} has no 'image_size').",
            "pass --size WxH, the resolution the points were measured at")
    calib = calibrate_points(xyz, ul, ur, sizes, model=args.model, source=path.name)
    _report(calib, calib.save(args.output))
    return 0


def _board(args) -> int:
    from ..tracking.calibration import calibrate_board, detect_board
    from ..tracking.sources import open_stereo

    board = _pair(args.board, "--board", "9x6")
    if min(board) < 2:
        raise CalibrationError(f"--board {args.board} needs at least 2x2 inner corners.",
                               "count the inner corners, e.g. 9x6 for a 10x7-square board")
    if not args.square > 0:
        raise CalibrationError(f"--square {args.square} must be positive.",
                               "give the side of one square in metres, e.g. --square 0.06")
    if args.max_views < 1:
        raise CalibrationError(f"--max-views {args.max_views} must be at least 1.",
                               "give the number of frames to look for the board in, e.g. 40")
    if args.floor_frame < 0:
        raise CalibrationError(f"--floor-frame {args.floor_frame} is negative.",
                               "give the 0-based index of the frame with the board on the floor")
    left, right = [], []
    with open_stereo(args.left, args.right,
                     pair_by="position" if args.pair_by_position else "number") as src:
        n = src.frame_count
        if n is not None and args.floor_frame >= n:
            raise CalibrationError(
                f"--floor-frame {args.floor_frame} is beyond the {n} frames of the videos.",
                f"choose a frame between 0 and {n - 1}")
        # Detect in at most --max-views frames spread over the video, always the floor frame.
        total = n if n is not None else args.max_views
        step = max(1, -(-total // args.max_views))
        wanted = set(range(0, total, step)) | {args.floor_frame}
        floor_pos = None
        with Progress(len(wanted), "detecting the board", unit="frames") as p:
            for pair in src.frames(0, n if n is not None else total):
                if pair.index not in wanted:
                    continue
                if pair.index == args.floor_frame:
                    floor_pos = len(left)
                floor = pair.index == args.floor_frame  # only it lies at a grazing angle
                left.append(detect_board(pair.left, board, stretch=floor))
                right.append(detect_board(pair.right, board, stretch=floor))
                p.update(1)
        size = src.size
    if floor_pos is None:
        raise CalibrationError(f"--floor-frame {args.floor_frame} was not read from the videos.",
                               "choose a frame inside the videos")
    calib = calibrate_board(left, right, board, args.square, sizes=(size, size),
                            floor_view=floor_pos,
                            source={"left": str(args.left), "right": str(args.right),
                                    "floor_frame": int(args.floor_frame)})
    print(f"board found in {calib.method['views_found']['left']} left and "
          f"{calib.method['views_found']['right']} right views of {len(left)}; "
          f"stereo RMS {calib.method['stereo_rms_px']:.3f} px")
    _report(calib, calib.save(args.output))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("calibrate", help="calibrate the two cameras (one JSON file)",
                              description=__doc__.split("\n\n")[0].replace("``", ""))
    sub = p.add_subparsers(dest="how", metavar="HOW", required=True)
    pp = sub.add_parser("points", help="from known 3D points and their pixels in both views")
    pp.add_argument("points", metavar="POINTS.json")
    pp.add_argument("-o", "--output", required=True, metavar="CALIB.json")
    pp.add_argument("--model", choices=("affine", "projective"), default="projective",
                    help="camera model (default projective; affine is the paper's)")
    pp.add_argument("--size", metavar="WxH", help="image size, when the point file lacks it")
    pp.set_defaults(func=_points)
    pb = sub.add_parser("board", help="from chessboard videos, with the floor view as world")
    pb.add_argument("left", metavar="LEFT")
    pb.add_argument("right", metavar="RIGHT")
    pb.add_argument("--board", default="9x6", metavar="COLSxROWS",
                    help="inner corners of the chessboard (default 9x6)")
    pb.add_argument("--square", type=float, required=True, metavar="M",
                    help="side of one square, metres")
    pb.add_argument("-o", "--output", required=True, metavar="CALIB.json")
    pb.add_argument("--floor-frame", type=int, default=0, metavar="N",
                    help="0-based frame showing the board flat on the floor (default 0)")
    pb.add_argument("--max-views", type=int, default=40, metavar="N",
                    help="frames searched for the board, spread over the video (default 40)")
    pb.add_argument("--pair-by-position", action="store_true",
                    help="pair two image sequences in order (the k-th image of each), not by "
                         "the numbers in their names")
    pb.set_defaults(func=_board)
