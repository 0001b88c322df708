"""Calibration targets in the studio: 3D markers with known positions, and a chessboard.

Markers (``calib_points.json``): small flat-coloured (magenta, unlit) spheres at known
world points on a calibration frame inside the capture volume: four poles at the corners of
a 2.4 m square, three markers each at 0.25, 1.0 and 1.75 m, plus six more near the middle
(18 points, non-coplanar, spread in depth). ``render_calibration_frame`` draws them over the
empty room; a marker's image is a disc whose centroid is its centre's projection (to well
under 0.1 px at these sizes). The file format, used by other tools, is exactly::

    {"units": "m", "points": [{"xyz": [x, y, z], "left": [u, v], "right": [u, v]}, ...]}

Chessboard (``render_board_views``): a planar board with ``board = (9, 6)`` inner corners
and squares of ``square`` metres, with a white margin of one square around the 10 x 7
squares. Board coordinates: corner (i, j) (i along the 9-corner direction, j along the
6-corner one) is at ``(i * square, j * square, 0)``; the truth corners are listed with i
fastest (index ``j * 9 + i``); the board's z axis is its normal on the printed side. View 0
(``info["world_view"]``) lies flat on the floor and defines the world frame: corner (0, 0)
at the world origin, board x along world +X, board y along world +Y, board z = world up.
The other views are poses in the capture volume facing both cameras.
"""

from __future__ import annotations

import numpy as np

from ..body.kinematics import from_axis_angle, to_matrix
from ..tracking.camera import Camera
from .config import StudioConfig, studio_cameras
from .render import _bbox, _hit_sphere
from .take import noise_bank, renderers


def calibration_points() -> np.ndarray:
    """The known marker centres (18, 3), world metres."""
    pts = [(x, y, z) for x in (-1.2, 1.2) for y in (-1.2, 1.2) for z in (0.25, 1.0, 1.75)]
    pts += [(0.0, 0.0, 0.5), (0.0, 0.0, 1.45), (-0.6, 0.3, 0.06), (0.6, -0.3, 0.06),
            (0.5, -0.9, 0.4), (0.0, 0.8, 0.8)]
    return np.array(pts, dtype=np.float64)


def marker_radius(config: StudioConfig) -> float:
    """Marker sphere radius: at least about 3 px at 6 m for this image width."""
    return max(0.03, 30.0 / config.size[0])


def calib_points_dict(cameras: tuple[Camera, Camera], points: np.ndarray | None = None) -> dict:
    points = calibration_points() if points is None else np.asarray(points, float)
    uvl = cameras[0].project(points)
    uvr = cameras[1].project(points)
    return {"units": "m", "points": [
        {"xyz": [float(v) for v in p], "left": [float(v) for v in a],
         "right": [float(v) for v in b]} for p, a, b in zip(points, uvl, uvr, strict=True)]}


def render_calibration_frame(config: StudioConfig | None = None, frame: int = 0):
    """The empty room with the calibration markers: ``(left, right, points (18, 3))``."""
    config = config or StudioConfig()
    pts = calibration_points()
    r = marker_radius(config)
    colour = np.asarray(config.colours["marker"], float)
    out = []
    for side, rend in enumerate(renderers(config)):
        cam = rend.camera
        img = rend.background.copy()
        w, h = cam.size
        zbuf = np.full((h, w), np.inf)
        for p in pts:
            box = np.array([p + r * np.array(s) for s in
                            [(i, j, k) for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]])
            bb = _bbox(cam, box)
            if bb is None:
                continue
            u0, v0, u1, v1 = bb
            d = rend.rays[v0:v1, u0:u1].reshape(-1, 3)
            t = _hit_sphere(rend.centre, d, p, r).reshape(v1 - v0, u1 - u0)
            zs = zbuf[v0:v1, u0:u1]
            win = t < zs
            zs[win] = t[win]
            img[v0:v1, u0:u1][win] = np.clip(colour * rend.gain, 0, 255).astype(np.uint8)
        out.append(noise_bank(config).apply(img, frame, side))
    return out[0], out[1], pts


# --- chessboard ---------------------------------------------------------------------------
def board_corners(board: tuple[int, int], square: float) -> np.ndarray:
    """Inner corners in board coordinates (n, 3), i fastest."""
    nx, ny = board
    j, i = np.mgrid[0:ny, 0:nx]
    return np.stack([i.ravel() * square, j.ravel() * square, np.zeros(nx * ny)], -1)


def board_poses(n_views: int, board: tuple[int, int], square: float, seed: int = 0,
                cameras: tuple[Camera, Camera] | None = None):
    """(R, t) board-to-world poses: view 0 on the floor at the origin, then poses in the
    capture volume facing the cameras (random tilts); with ``cameras``, only poses whose
    whole board (with its margin) is inside both images, 8 px from the border."""
    nx, ny = board
    centre_b = np.array([(nx - 1) * square / 2, (ny - 1) * square / 2, 0.0])
    rng = np.random.default_rng([seed, 4242])
    poses = [(np.eye(3), np.zeros(3))]
    # Facing the cameras: board x -> world +X, board y -> world +Z, normal -> -Y.
    base = np.stack([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]], axis=1)
    nx1, ny1 = (nx - 1) * square, (ny - 1) * square
    m = 1.5 * square
    outline = np.array([[-m, -m, 0], [nx1 + m, -m, 0], [-m, ny1 + m, 0], [nx1 + m, ny1 + m, 0]])
    tries = 0
    while len(poses) < n_views and tries < 100 * n_views:
        tries += 1
        tilt_x = rng.uniform(-0.5, 0.5)
        tilt_z = rng.uniform(-0.3, 0.3)
        roll = rng.uniform(-0.35, 0.35)
        R = (to_matrix(from_axis_angle([0, 0, 1.0], tilt_z))
             @ to_matrix(from_axis_angle([1.0, 0, 0], tilt_x))
             @ base @ to_matrix(from_axis_angle([0, 0, 1.0], roll)))
        c = np.array([rng.uniform(-0.7, 0.7), rng.uniform(-0.9, 0.6), rng.uniform(0.7, 1.5)])
        t = c - R @ centre_b
        if cameras is not None:
            ok = True
            for cam in cameras:
                uv = cam.project(outline @ R.T + t)
                w, h = cam.size
                ok &= bool(np.all(uv >= 8) and np.all(uv[:, 0] < w - 8)
                           and np.all(uv[:, 1] < h - 8))
            if not ok:
                continue
        poses.append((R, t))
    return poses


def _board_image(rend, R, t, board, square, ss: int = 3):
    """Render the board (supersampled ss x ss in its box) over a copy of the background."""
    cam = rend.camera
    nx, ny = board
    m = 1.5 * square
    corners_b = np.array([[-m, -m, 0], [(nx - 1) * square + m, -m, 0],
                          [-m, (ny - 1) * square + m, 0], [(nx - 1) * square + m,
                                                           (ny - 1) * square + m, 0]])
    world = corners_b @ R.T + t
    img = rend.background.astype(np.float64)
    bb = _bbox(cam, np.concatenate([world, world]))
    if bb is None:
        return np.clip(img, 0, 255).astype(np.uint8)
    u0, v0, u1, v1 = bb
    hh, ww = v1 - v0, u1 - u0
    off = (np.arange(ss) + 0.5) / ss - 0.5
    uu, vv = np.meshgrid(np.arange(u0, u1, dtype=float), np.arange(v0, v1, dtype=float))
    su = (uu[..., None, None] + off[None, None, None, :]).repeat(ss, axis=2)
    sv = (vv[..., None, None] + off[None, None, :, None]).repeat(ss, axis=3)
    uv = np.stack([su, sv], -1).reshape(-1, 2)
    Kinv = np.linalg.inv(cam.K)
    d = (np.concatenate([uv, np.ones((len(uv), 1))], -1) @ Kinv.T) @ cam.R
    n = R[:, 2]
    o = rend.centre
    denom = d @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        tt = ((t - o) @ n) / denom
    p = o + tt[:, None] * d
    q = (p - t) @ R  # board coordinates
    inside = ((tt > 0) & (q[:, 0] >= -m) & (q[:, 0] <= (nx - 1) * square + m)
              & (q[:, 1] >= -m) & (q[:, 1] <= (ny - 1) * square + m))
    i = np.floor(q[:, 0] / square) + 1
    j = np.floor(q[:, 1] / square) + 1
    in_sq = (i >= 0) & (i <= nx) & (j >= 0) & (j <= ny)
    black = in_sq & ((i + j) % 2 == 0)
    front = (o - t) @ n > 0
    light = max(0.0, float(n @ rend.light)) if front else 0.0
    shade = rend.ambient + rend.diffuse * light
    val = np.where(black, 25.0, 235.0) * shade
    if not front:
        val[:] = 120.0 * shade
    bg = img[v0:v1, u0:u1].reshape(hh, ww, 1, 1, 3).repeat(ss, 2).repeat(ss, 3)
    sample = np.where(inside.reshape(hh, ww, ss, ss)[..., None],
                      (val.reshape(hh, ww, ss, ss)[..., None] * rend.gain), bg)
    img[v0:v1, u0:u1] = sample.mean(axis=(2, 3))
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def render_board_views(config: StudioConfig | None = None, board: tuple[int, int] = (9, 6),
                       square: float = 0.12, n_views: int = 16):
    """Chessboard views for calibration: ``(left (n, H, W, 3), right, info)``.

    ``info``: ``board``, ``square``, ``world_view`` (0: the board flat on the floor that
    defines the world frame), ``corners_board`` (n_c, 3) and per view ``R``/``t``
    (board -> world), ``corners`` (n_c, 3) world and ``left``/``right`` (n_c, 2) pixels.
    """
    config = config or StudioConfig()
    board = (int(board[0]), int(board[1]))
    cams = studio_cameras(config)
    rends = renderers(config)
    bank = noise_bank(config)
    objp = board_corners(board, square)
    lefts, rights, views = [], [], []
    for k, (R, t) in enumerate(board_poses(n_views, board, square, config.seed, cams)):
        imgs = [bank.apply(_board_image(r, R, t, board, square), 10_000 + k, s)
                for s, r in enumerate(rends)]
        lefts.append(imgs[0])
        rights.append(imgs[1])
        cw = objp @ R.T + t
        views.append({"R": R, "t": t, "corners": cw, "left": cams[0].project(cw),
                      "right": cams[1].project(cw)})
    info = {"board": list(board), "square": float(square), "world_view": 0,
            "corners_board": objp, "views": views,
            "cameras": [c.to_dict() for c in cams]}
    return np.array(lefts), np.array(rights), info


def write_board_views(config: StudioConfig, outdir, *, board=(9, 6), square: float = 0.12,
                      n_views: int = 16) -> dict:
    """Write ``left.avi``/``right.avi`` (one frame per view), ``board.json`` (the ``info`` of
    ``render_board_views``) and ``cameras.json``; returns the paths."""
    from pathlib import Path

    from .take import VIDEO_EXT, write_json, write_video

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    left, right, info = render_board_views(config, board, square, n_views)
    paths = {}
    for side, frames in (("left", left), ("right", right)):
        p = out / f"{side}.{VIDEO_EXT}"
        write_video(p, frames, 1.0)
        paths[side] = p
    write_json(out / "board.json", info)
    paths["board"] = out / "board.json"
    cams = studio_cameras(config)
    write_json(out / "cameras.json", {"units": "m", "left": cams[0].to_dict(),
                                      "right": cams[1].to_dict()})
    paths["cameras"] = out / "cameras.json"
    return paths
