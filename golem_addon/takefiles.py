"""The plain-text take files other tools read: ``positions.csv`` and ``joints.csv``. Pure.

``positions.csv``, header ``frame,part,x,y,z,state``: one row per frame and part (head,
l_hand, r_hand, l_foot, r_foot); ``frame`` is the 0-based input frame index; ``state`` is
tracked, predicted or lost; x, y, z are metres in the calibration's world frame (Z up),
empty when lost.

``joints.csv``, header ``frame,joint,x,y,z``: one row per frame and H-Anim 2.0 joint (the
18 LOA1 joints in ``body.skeleton.JOINTS`` order), world metres.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .atomic import write_text_atomic
from .body.skeleton import JOINT_INDEX, JOINTS
from .errors import TakeError
from .tracking.types import PART_INDEX, PARTS, BodyPoints, PartState, Pose

POSITIONS_HEADER = ("frame", "part", "x", "y", "z", "state")
JOINTS_HEADER = ("frame", "joint", "x", "y", "z")


def _write(path, what: str, lines: list[str]) -> Path:
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_dir():
            raise IsADirectoryError(21, "is a folder")
        write_text_atomic(path, "\n".join(lines) + "\n")
    except OSError as err:
        raise TakeError(f"cannot write the {what} {path}: {err.strerror or err}.",
                        "choose a writable output folder.") from err
    return path


def _bad_row(path, line: int, what: str, err: Exception) -> TakeError:
    return TakeError(f"line {line} of the {what} {path} is malformed ({err}).",
                     "fix or regenerate the file.")


def _rows(path, header: Sequence[str], what: str) -> list[dict]:
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            if tuple(reader.fieldnames or ()) != tuple(header):
                raise TakeError(f"{path} is not a {what}: its header is "
                                f"{','.join(reader.fieldnames or [])!r}.",
                                f"give a file whose first line is {','.join(header)}.")
            return list(reader)
    except OSError as err:
        raise TakeError(f"cannot read the {what} {path}: {err.strerror or err}.",
                        "check the path.") from err


def _frames(path, rows: list[dict], what: str) -> list[int]:
    try:
        return sorted({int(r["frame"]) for r in rows})
    except (ValueError, TypeError) as err:
        raise TakeError(f"the {what} {path} has a frame that is not a whole number ({err}).",
                        "fix or regenerate the file.") from None


def write_positions(path, bodies: Sequence[BodyPoints]) -> Path:
    """Write ``positions.csv`` from the 3D part positions of each frame."""
    lines = [",".join(POSITIONS_HEADER)]
    for body in bodies:
        for p, name in enumerate(PARTS):
            state = PartState(int(body.states[p]))
            x, y, z = body.positions[p].tolist()
            if state == PartState.LOST or not np.isfinite([x, y, z]).all():
                lines.append(f"{body.index},{name},,,,{PartState.LOST.label}")
            else:
                lines.append(f"{body.index},{name},{x:.5f},{y:.5f},{z:.5f},{state.label}")
    return _write(path, "positions CSV", lines)


def read_positions(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read ``positions.csv``: frames (N,), positions (N, 5, 3) with NaN, states (N, 5)."""
    rows = _rows(path, POSITIONS_HEADER, "positions CSV")
    frames = _frames(path, rows, "positions CSV")
    at = {f: i for i, f in enumerate(frames)}
    pos = np.full((len(frames), len(PARTS), 3), np.nan)
    st = np.full((len(frames), len(PARTS)), int(PartState.LOST), dtype=np.int8)
    for line, r in enumerate(rows, start=2):
        try:
            i, p = at[int(r["frame"])], PART_INDEX[r["part"]]
            st[i, p] = int(PartState.parse(r["state"]))
            if r["x"] != "":
                pos[i, p] = (float(r["x"]), float(r["y"]), float(r["z"]))
        except (KeyError, ValueError, TypeError) as err:
            raise _bad_row(path, line, "positions CSV", err) from None
    return np.array(frames), pos, st


def write_joints(path, poses: Sequence[Pose], frames: Sequence[int] | None = None) -> Path:
    """Write ``joints.csv``; ``frames`` defaults to each pose's index."""
    n = len(poses)
    frames = [p.index for p in poses] if frames is None else list(frames)
    if len(frames) != n:
        raise ValueError(f"{len(frames)} frame numbers for {n} poses")
    lines = [",".join(JOINTS_HEADER)]
    for f, pose in zip(frames, poses, strict=True):
        lines.extend(f"{int(f)},{name},{x:.6f},{y:.6f},{z:.6f}"
                     for name, (x, y, z) in zip(JOINTS, pose.joints.tolist(), strict=True))
    return _write(path, "joints CSV", lines)


def read_joints(path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``joints.csv``: frames (N,), joint centres (N, 18, 3) in ``JOINTS`` order."""
    rows = _rows(path, JOINTS_HEADER, "joints CSV")
    frames = _frames(path, rows, "joints CSV")
    at = {f: i for i, f in enumerate(frames)}
    joints = np.full((len(frames), len(JOINTS), 3), np.nan)
    for line, r in enumerate(rows, start=2):
        try:
            joints[at[int(r["frame"])], JOINT_INDEX[r["joint"]]] = (
                float(r["x"]), float(r["y"]), float(r["z"]))
        except (KeyError, ValueError, TypeError) as err:
            raise _bad_row(path, line, "joints CSV", err) from None
    return np.array(frames), joints
