"""The take journal: the raw 3D tracks of a recording, on disk within a second. Pure.

While the add-on records, every frame's ``BodyPoints`` (timestamp, five part positions and
states) is appended to a journal file under the user data folder; the writer flushes and
fsyncs at least every ``sync_interval`` seconds (half a second by default), so a crash (of
Blender, of the machine's power) loses at most that much. Stopping the recording bakes the
take and closes the journal with an end record; a journal without one is a take that was
interrupted, and ``read_journal`` rebuilds its frames for *Recover take*.

Format: UTF-8, line-delimited JSON (one object per line, ``\\n`` terminated), so that a torn
write can only damage the last line, which the reader drops:

* line 1, the header: ``{"golem_journal": 1, "take": NAME, "created": ISO-8601,
  "parts": [...PARTS], "states": ["tracked", "predicted", "lost"], ...}`` plus what the
  recovery needs to solve the same poses (performer ``height``, ``fps``, ``smoothing``
  parameters, the target ``armature`` name, free-form ``meta``);
* one line per frame: ``{"i": INDEX, "t": TIMESTAMP, "p": [[x, y, z] | null x 5],
  "s": [STATE x 5], "h": {...}}`` (states as ``PartState`` codes; a lost part's position
  is null). ``h``, optional, is what hindsight needs of the frame's stereo result
  (``tracking.hindsight``), so that *Recover take* corrects the left/right labels as a
  stopped recording does: ``"tr": [BACK, K]`` the hands' back-pointers (4 ints, ``[]``
  started afresh, null not checked) and the labelling adopted; ``"fv": [K, N]`` where the
  feet's one-view check exchanged a view's labels; ``"sw": [[SIDE, A, B], ...]`` the label
  exchanges told to the 2D trackers; ``"x": [[x, y, z] | null x 9]`` every pair's
  triangulation. A reader that knows nothing of ``h`` ignores it (format 1 either way).
  With it a frame takes about 0.5 kB (0.2 kB without) and 0.15 ms of the worker thread;
* the last line of a finished take: ``{"end": true, "frames": N, "finished": ISO-8601}``
  (``"recovered": true`` is added when *Recover take* closed it).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ..errors import TakeError
from ..tracking.hindsight import correct_labels
from ..tracking.types import N_PARTS, PARTS, BodyPoints, PartState

FORMAT_VERSION = 1
SUFFIX = ".golemtake"
SYNC_INTERVAL = 0.5  # seconds between fsyncs: a crash loses at most this much


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def safe_name(take: str) -> str:
    """A file-name-safe version of a take name."""
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", take.strip()).strip("._")
    return name or "take"


def journal_path(folder: str | os.PathLike, take: str) -> Path:
    """A new journal path for ``take`` in ``folder``: the take's name and the local time."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(folder) / f"{safe_name(take)}-{stamp}"
    path, n = base.with_suffix(SUFFIX), 1
    while path.exists():
        n += 1
        path = Path(f"{base}-{n}{SUFFIX}")
    return path


def _point(v) -> list | None:
    return [round(float(x), 6) for x in v] if np.isfinite(v).all() else None


def _hindsight_record(stereo) -> dict:
    """``h`` of a frame record: what ``tracking.hindsight`` reads of a ``StereoResult``."""
    back, adopted = stereo.trace
    h = {"tr": [None if back is None else [int(b) for b in back], int(adopted)]}
    if stereo.feet_one_view:
        h["fv"] = [int(v) for v in stereo.feet_one_view]
    if stereo.swaps:
        h["sw"] = [[int(v) for v in s] for s in stereo.swaps]
    if stereo.pairs is not None:
        h["x"] = [_point(v) for v in stereo.pairs]
    return h


def _frame_record(points: BodyPoints, stereo=None) -> str:
    pos = points.positions
    states = [int(s) for s in points.states]
    p = [None if states[k] == PartState.LOST else _point(pos[k]) for k in range(N_PARTS)]
    rec = {"i": int(points.index), "t": round(float(points.timestamp), 6), "p": p,
           "s": states}
    if stereo is not None:
        rec["h"] = _hindsight_record(stereo)
    return json.dumps(rec, separators=(",", ":")) + "\n"


class JournalWriter:
    """Append-only writer of one take journal; durable within ``sync_interval`` seconds.

    Not thread-safe by itself: one thread (the live worker) appends. ``close`` writes the
    end record; a journal that is never closed is recoverable with ``read_journal``.
    """

    def __init__(self, path: str | os.PathLike, take: str, *, height: float | None = None,
                 fps: float | None = None, smoothing: dict | None = None,
                 armature: str | None = None, meta: dict | None = None,
                 sync_interval: float = SYNC_INTERVAL, clock=time.monotonic):
        self.path = Path(path)
        self.take = take
        self.sync_interval = float(sync_interval)
        self._clock = clock
        self.frames = 0
        self.synced = 0  # frames on the disk at the last sync
        self.syncs = 0
        self.broken: TakeError | None = None  # set when the disk refused a write (append)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # "x": never overwrite an existing journal (it may be a take to recover).
            self._fh = open(self.path, "x", encoding="utf-8", newline="\n")
        except OSError as err:
            raise TakeError(f"cannot create the take journal {self.path}: {err.strerror}.",
                            "Check that the user data folder is writable and has free space."
                            ) from err
        header = {"golem_journal": FORMAT_VERSION, "take": take, "created": _now(),
                  "parts": list(PARTS), "states": [s.label for s in PartState],
                  "height": height, "fps": fps, "smoothing": smoothing or {},
                  "armature": armature, "meta": meta or {}}
        try:
            self._fh.write(json.dumps(header, separators=(",", ":")) + "\n")
            self.sync(strict=True)
        except OSError as err:  # a full disk: nothing recorded yet, no journal left behind
            self._discard()
            raise TakeError(f"cannot write the take journal {self.path}: {err.strerror}.",
                            "Free disk space in the user data folder, then press Record "
                            "again.") from err

    @property
    def closed(self) -> bool:
        return self._fh.closed

    def append(self, points: BodyPoints, stereo=None) -> None:
        """Add one frame's tracks (and, given its ``StereoResult``, what hindsight needs of
        it); synced to disk when ``sync_interval`` has passed. A write the disk refuses (a
        full disk) never raises: the journal is ``broken`` from then on and takes no more
        frames (the recording keeps them in memory)."""
        if self.broken is not None:
            return
        try:
            self._fh.write(_frame_record(points, stereo))
        except OSError as err:
            self._break(err)
            return
        self.frames += 1
        self.sync_if_due()

    def sync_if_due(self) -> bool:
        """Sync when ``sync_interval`` has passed since the last sync (call it when idle too)."""
        if self._fh.closed or self._clock() - self._last_sync < self.sync_interval:
            return False
        self.sync()
        return True

    def sync(self, *, strict: bool = False) -> None:
        """Flush Python's and the OS's buffers: what was appended survives a crash. A disk
        that refuses breaks the journal (``strict``: raises the OSError instead)."""
        if self.broken is not None or self._fh.closed:
            return
        try:
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as err:
            if strict:
                raise
            self._break(err)
            return
        self._last_sync = self._clock()
        self.syncs += 1
        self.synced = self.frames

    def _break(self, err: OSError) -> None:
        self.broken = TakeError(
            f"the take journal {self.path} could not be written ({err.strerror or err}) "
            f"after {self.synced} frames: the take goes on in memory only, and a crash "
            "would lose what followed.",
            "Free disk space in the user data folder; stopping the recording still bakes "
            "the whole take.")

    def _discard(self) -> None:
        try:
            self._fh.close()
        except OSError:
            pass
        try:
            self.path.unlink()
        except OSError:
            pass

    def close(self, *, finished: bool = True) -> None:
        """Sync and close; with ``finished`` write the end record (a take that was baked).
        A broken journal gets no end record (the frames it holds stay recoverable)."""
        if self._fh.closed:
            return
        if finished and self.broken is None:
            try:
                self._fh.write(json.dumps({"end": True, "frames": self.frames,
                                           "finished": _now()}) + "\n")
            except OSError as err:
                self._break(err)
        self.sync()
        try:
            self._fh.close()
        except OSError as err:  # the last flush: the disk is full
            if self.broken is None:
                self._break(err)

    def __enter__(self) -> JournalWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close(finished=exc[0] is None)


@dataclass
class Journal:
    """A journal read back: its header, the frames that reached the disk, and how it ended."""

    path: Path
    header: dict
    points: list[BodyPoints] = field(default_factory=list)
    labels: list[FrameLabels | None] = field(default_factory=list)  # per frame, for hindsight
    finished: bool = False  # the end record is there (the take was stopped and baked)
    recovered: bool = False
    torn: bool = False  # the last line was cut mid-write (dropped)
    skipped: int = 0  # damaged lines in the middle (dropped)

    @property
    def take(self) -> str:
        return str(self.header.get("take") or self.path.stem)

    @property
    def height(self) -> float | None:
        h = self.header.get("height")
        return float(h) if h is not None else None

    @property
    def fps(self) -> float | None:
        """The take's frame rate, None when the header has none (or none that is a frame
        rate: a number within 1-240)."""
        try:
            f = float(self.header.get("fps"))
        except (TypeError, ValueError):
            return None
        return f if 1.0 <= f <= 240.0 else None

    @property
    def duration(self) -> float:
        if len(self.points) < 2:
            return 0.0
        return self.points[-1].timestamp - self.points[0].timestamp

    def hindsight(self) -> tuple[list[BodyPoints], int]:
        """The frames' points with the left/right labels as hindsight gives them
        (``tracking.hindsight.correct_labels``) and the number of frames corrected; the
        points as recorded (and 0) when a frame lacks what hindsight needs (a journal
        written before it was kept) or a damaged line left a gap in the frames' chain."""
        if self.skipped or not self.labels or any(f is None for f in self.labels):
            return list(self.points), 0
        return correct_labels(self.labels)  # (the records' values were range-checked)

    def positions(self) -> np.ndarray:
        """(n_frames, 5, 3) positions, NaN where lost."""
        if not self.points:
            return np.zeros((0, N_PARTS, 3))
        return np.stack([p.positions for p in self.points])

    def states(self) -> np.ndarray:
        if not self.points:
            return np.zeros((0, N_PARTS), dtype=np.int8)
        return np.stack([p.states for p in self.points])


@dataclass(frozen=True)
class FrameLabels:
    """What hindsight reads of a frame's ``StereoResult``, as the journal kept it."""

    body: BodyPoints
    trace: tuple
    feet_one_view: tuple
    swaps: tuple
    pairs: np.ndarray | None


# what a damaged line can raise while it is parsed (inf in an int: OverflowError)
_DAMAGE = (ValueError, KeyError, TypeError, AttributeError, OverflowError, UnicodeDecodeError)


def _ints(values, lo: int, hi: int) -> tuple[int, ...]:
    """Integers within [lo, hi], or ValueError."""
    out = tuple(int(v) for v in values)
    if any(not lo <= v <= hi or v != x for v, x in zip(out, values, strict=True)):
        raise ValueError(f"a value outside {lo}-{hi}")
    return out


def _parse_labels(h, body: BodyPoints) -> FrameLabels | None:
    if h is None:
        return None
    back, adopted = h["tr"]
    (adopted,) = _ints([adopted], 0, 3)
    if back is not None:
        back = _ints(back, 0, 3)
        if len(back) not in (0, 4):
            raise ValueError("bad back-pointers")
    fv = h.get("fv", ())
    fv = _ints(fv[:1], 1, 2) + _ints(fv[1:], 0, 1 << 30) if fv else ()
    swaps = tuple(_ints(s[:1], 0, 1) + _ints(s[1:], 0, N_PARTS - 1) for s in h.get("sw", ()))
    pairs = None
    if "x" in h:
        pairs = np.array([[math.nan] * 3 if v is None else [float(x) for x in v]
                          for v in h["x"]], dtype=np.float64)
        if pairs.shape != (9, 3):
            raise ValueError("bad pairs")
    if len(fv) not in (0, 2) or any(len(s) != 3 for s in swaps):
        raise ValueError("bad hindsight record")
    return FrameLabels(body=body, trace=(back, adopted), feet_one_view=fv, swaps=swaps,
                       pairs=pairs)


def _parse_frame(rec: dict) -> BodyPoints:
    p, s = rec["p"], rec["s"]
    if len(p) != N_PARTS or len(s) != N_PARTS:
        raise ValueError("wrong number of parts")
    pos = np.array([[math.nan] * 3 if v is None else [float(x) for x in v] for v in p],
                   dtype=np.float64)
    if pos.shape != (N_PARTS, 3):
        raise ValueError("bad position")
    states = np.array([int(PartState(int(x))) for x in s], dtype=np.int8)
    return BodyPoints(index=int(rec["i"]), timestamp=float(rec["t"]), positions=pos,
                      states=states)


def read_journal(path: str | os.PathLike) -> Journal:
    """Read a journal, finished or interrupted; a torn last line is dropped, not an error."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise TakeError(f"cannot read the take journal {path}: {err.strerror}.",
                        "Pick another journal, or check the file's permissions.") from err
    lines = data.split(b"\n")
    tail = lines.pop()  # after the last newline: empty, or a torn record
    try:
        header = json.loads(lines[0]) if lines else None
    except (ValueError, UnicodeDecodeError):
        header = None
    if not isinstance(header, dict) or header.get("golem_journal") is None:
        raise TakeError(f"{path} is not a Golem take journal (no header line).",
                        "Pick a .golemtake file from the takes folder.")
    try:
        version = int(header["golem_journal"])
    except _DAMAGE:
        raise TakeError(f"{path} is not a Golem take journal (its header's format "
                        f"{header['golem_journal']!r} is not a number).",
                        "Pick a .golemtake file from the takes folder.") from None
    if version > FORMAT_VERSION:
        raise TakeError(f"{path} was written by a newer Golem (journal format "
                        f"{header['golem_journal']}).", "Update the Golem extension.")
    journal = Journal(path=path, header=header, torn=bool(tail.strip()))
    for k, raw in enumerate(lines[1:], start=1):
        if not raw.strip():
            continue
        try:
            rec = json.loads(raw)
            if not isinstance(rec, dict):
                raise ValueError("not a record")
            if rec.get("end"):
                journal.finished = True
                journal.recovered = bool(rec.get("recovered"))
                continue
            body = _parse_frame(rec)
            try:
                labels = _parse_labels(rec.get("h"), body)
            except _DAMAGE:
                labels = None  # the points stand; the take just gets no hindsight
            journal.points.append(body)
            journal.labels.append(labels)
        except _DAMAGE:
            # A complete line that does not parse: the last one is a torn write (ended by
            # mark_recovered's newline, say); one in the middle is damage. Keep the rest (a
            # recording is never thrown away for one bad line) and count it.
            if k == len(lines) - 1:
                journal.torn = True
            else:
                journal.skipped += 1
    return journal


def mark_recovered(path: str | os.PathLike, frames: int) -> None:
    """Close an interrupted journal after *Recover take* baked it (so it is not offered again)."""
    path = Path(path)
    with open(path, "ab") as fh:
        size = fh.tell()
        if size:
            with open(path, "rb") as rf:
                rf.seek(size - 1)
                if rf.read(1) != b"\n":
                    fh.write(b"\n")  # end the torn line; the reader skips it as damage
        fh.write((json.dumps({"end": True, "frames": int(frames), "finished": _now(),
                              "recovered": True}) + "\n").encode())
        fh.flush()
        os.fsync(fh.fileno())


@dataclass(frozen=True)
class JournalInfo:
    path: Path
    take: str
    created: str
    finished: bool
    size: int


def list_journals(folder: str | os.PathLike, *, unfinished_only: bool = False
                  ) -> list[JournalInfo]:
    """Journals in ``folder``, newest first (reads only each file's first and last line)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    out = []
    for path in folder.glob(f"*{SUFFIX}"):
        try:
            with open(path, "rb") as fh:
                header = json.loads(fh.readline() or b"{}")
                size = path.stat().st_size
                fh.seek(max(0, size - 512))
                last = fh.read().rstrip(b"\n").rsplit(b"\n", 1)[-1]
            finished = b'"end"' in last
        except (OSError, ValueError):
            continue
        if not isinstance(header, dict) or "golem_journal" not in header:
            continue
        if unfinished_only and finished:
            continue
        out.append(JournalInfo(path=path, take=str(header.get("take") or path.stem),
                               created=str(header.get("created", "")), finished=finished,
                               size=size))
    out.sort(key=lambda j: j.path.stat().st_mtime, reverse=True)
    return out
