"""A small pure BVH reader with forward kinematics. Pure (numpy).

``read_bvh(path)`` parses the HIERARCHY (joints, parents, OFFSETs, per-joint CHANNELS order,
End Sites) and the MOTION block. A joint's transform is ``parent * T(offset) * R``, with
``R`` the product of its rotation channels in the order listed (e.g. ``Zrotation Yrotation
Xrotation`` gives ``R = Rz Ry Rx``), angles in degrees; position channels (the root's) add
to the offset. Positions are in the file's units and axes (CMU: Y up, x 0.056444 to metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import TakeError

_AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass
class BvhClip:
    names: list[str]
    parents: np.ndarray  # (J,) -1 for the root; parents come first
    offsets: np.ndarray  # (J, 3)
    channels: list[list[str]]  # per joint, e.g. ["Xposition", ..., "Xrotation"]
    end_sites: dict[int, np.ndarray]  # joint index -> End Site offset
    frame_time: float
    motion: np.ndarray  # (F, n_channels)
    channel_index: list[np.ndarray] = field(default_factory=list)  # per joint, motion cols

    @property
    def n_frames(self) -> int:
        return len(self.motion)

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"BVH has no joint {name!r}") from None

    def local_rotations(self, frames: slice | np.ndarray | None = None) -> np.ndarray:
        """(F, J, 3, 3) local rotation matrices."""
        m = self.motion if frames is None else self.motion[frames]
        F = len(m)
        out = np.broadcast_to(np.eye(3), (F, len(self.names), 3, 3)).copy()
        for j, chans in enumerate(self.channels):
            R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
            for c, col in zip(chans, self.channel_index[j], strict=True):
                if not c.endswith("rotation"):
                    continue
                R = R @ _axis_rotation(_AXIS[c[0].upper()], np.radians(m[:, col]))
            out[:, j] = R
        return out

    def root_positions(self, frames=None) -> np.ndarray:
        """(F, 3) root translation channels (zeros if the root has none)."""
        m = self.motion if frames is None else self.motion[frames]
        pos = np.zeros((len(m), 3))
        for c, col in zip(self.channels[0], self.channel_index[0], strict=True):
            if c.endswith("position"):
                pos[:, _AXIS[c[0].upper()]] = m[:, col]
        return pos

    def fk(self, local: np.ndarray, root_pos: np.ndarray):
        """World joint positions (F, J, 3), world rotations (F, J, 3, 3) and End Site
        positions {joint: (F, 3)} from local rotations (F, J, 3, 3) and root positions."""
        F, Jn = local.shape[:2]
        pos = np.empty((F, Jn, 3))
        rot = np.empty((F, Jn, 3, 3))
        for j in range(Jn):
            p = self.parents[j]
            if p < 0:
                pos[:, j] = self.offsets[j] + root_pos
                rot[:, j] = local[:, j]
            else:
                pos[:, j] = pos[:, p] + rot[:, p] @ self.offsets[j]
                rot[:, j] = rot[:, p] @ local[:, j]
        ends = {j: pos[:, j] + rot[:, j] @ e for j, e in self.end_sites.items()}
        return pos, rot, ends


def _axis_rotation(axis: int, a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def read_bvh(path) -> BvhClip:
    """Parse a BVH file. Raises ``TakeError`` naming the file and the problem."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise TakeError(f"cannot read the BVH file {path} ({e}).",
                        "Check the path (the clips live in data/mocap/).") from e
    try:
        return _parse(text)
    except (ValueError, IndexError, KeyError) as e:
        raise TakeError(f"{path} is not a valid BVH file ({e}).",
                        "Use a BVH file with a HIERARCHY and a MOTION block.") from e


def _parse(text: str) -> BvhClip:
    tokens = text.split()
    k = 0
    names, parents, offsets, channels = [], [], [], []
    end_sites: dict[int, np.ndarray] = {}
    stack: list[int] = []
    if tokens[0] != "HIERARCHY":
        raise ValueError("no HIERARCHY keyword")
    k = 1
    pending_end = False
    while tokens[k] != "MOTION":
        t = tokens[k]
        if t in ("ROOT", "JOINT"):
            names.append(tokens[k + 1])
            parents.append(stack[-1] if stack else -1)
            k += 2
            pending_end = False
        elif t == "End":
            pending_end = True
            k += 2
        elif t == "{":
            if pending_end:
                stack.append(-2)
            else:
                stack.append(len(names) - 1)
            k += 1
        elif t == "}":
            stack.pop()
            k += 1
            pending_end = False
        elif t == "OFFSET":
            v = np.array([float(x) for x in tokens[k + 1:k + 4]])
            if pending_end:
                end_sites[[s for s in stack if s >= 0][-1]] = v
            else:
                offsets.append(v)
            k += 4
        elif t == "CHANNELS":
            n = int(tokens[k + 1])
            channels.append(tokens[k + 2:k + 2 + n])
            k += 2 + n
        else:
            raise ValueError(f"unexpected token {t!r}")
    # parents recorded at ROOT/JOINT time refer to the enclosing joint's index
    k += 1
    if tokens[k] != "Frames:":
        raise ValueError("no 'Frames:' line")
    n_frames = int(tokens[k + 1])
    if tokens[k + 2] != "Frame" or tokens[k + 3] != "Time:":
        raise ValueError("no 'Frame Time:' line")
    frame_time = float(tokens[k + 4])
    values = np.array(tokens[k + 5:], dtype=np.float64)
    n_ch = sum(len(c) for c in channels)
    if len(values) != n_frames * n_ch:
        raise ValueError(f"MOTION holds {len(values)} numbers, expected {n_frames} frames x "
                         f"{n_ch} channels")
    idx, col = [], 0
    for c in channels:
        idx.append(np.arange(col, col + len(c)))
        col += len(c)
    return BvhClip(names=names, parents=np.array(parents), offsets=np.array(offsets),
                   channels=channels, end_sites=end_sites, frame_time=frame_time,
                   motion=values.reshape(n_frames, n_ch), channel_index=idx)
