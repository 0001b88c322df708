"""Non-fatal source events (dropped frames, skew, late reads) and the timestamp
monitor that finds them."""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Iterator
from dataclasses import dataclass
from statistics import median

from ..types import SIDES, FramePair

log = logging.getLogger("golem.sources")

_FIX_DROPPED = ("the camera or its USB bus cannot keep up: use MJPG, a lower resolution or "
                "frame rate, put the cameras on separate USB ports, or close busy programs")
_FIX_SKEW = ("the two cameras run on different clocks: use MJPG and a lower resolution so "
             "both keep up, put them on separate USB controllers, or restart capture")


# ---------------------------------------------------------------------------------------
# Events: what went wrong without being fatal.
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class SourceEvent:
    """One non-fatal incident. ``kind`` is one of ``SourceEvents.KINDS``.

    ``count`` is how many frames it concerns (dropped or late frames; 1 otherwise);
    ``value`` is kind-specific seconds (the gap for "dropped", the skew drift for "skew").
    """

    seq: int
    kind: str
    side: str | None  # "left", "right" or None for both
    index: int  # the pair index at which it was noticed
    count: int
    value: float
    message: str
    wall_time: float

    def __str__(self) -> str:
        return self.message


class SourceEvents:
    """Thread-safe record of a source's events: recent ones kept, totals kept for all.

    Poll new ones with ``since(seq)``; ``summary()`` is one human sentence for the UI/CLI,
    ``details()`` the messages worth reading in full.
    """

    KINDS = ("dropped", "late", "skew", "rate", "length", "settings")
    FIRST_KEPT = 16  # the first events of each kind, kept however many follow

    def __init__(self, maxlen: int = 256):
        self._lock = threading.Lock()
        self._recent: deque[SourceEvent] = deque(maxlen=maxlen)
        self._totals: Counter[tuple[str, str | None]] = Counter()
        self._occurrences: Counter[tuple[str, str | None]] = Counter()
        self._first: dict[str, list[SourceEvent]] = {k: [] for k in self.KINDS}
        self._seq = 0
        self.max_skew_drift = 0.0  # seconds, largest |skew - initial skew| seen

    def add(self, kind: str, side: str | None, index: int, message: str, *, count: int = 1,
            value: float = 0.0) -> SourceEvent:
        if kind not in self.KINDS:
            raise ValueError(f"unknown source event kind {kind!r}")
        with self._lock:
            ev = SourceEvent(self._seq, kind, side, int(index), int(count), float(value),
                             message, time.monotonic())
            self._seq += 1
            self._recent.append(ev)
            self._totals[(kind, side)] += int(count)
            self._occurrences[(kind, side)] += 1
            if len(self._first[kind]) < self.FIRST_KEPT:
                self._first[kind].append(ev)
        log.info("%s", message)
        return ev

    def __iter__(self) -> Iterator[SourceEvent]:
        with self._lock:
            return iter(list(self._recent))

    def __len__(self) -> int:
        with self._lock:
            return len(self._recent)

    def __getitem__(self, i: int) -> SourceEvent:
        with self._lock:
            return self._recent[i]

    def since(self, seq: int) -> list[SourceEvent]:
        """Events with ``event.seq >= seq`` still kept (pass ``last.seq + 1`` to poll)."""
        with self._lock:
            return [e for e in self._recent if e.seq >= seq]

    def of(self, kind: str, side: str | None = "any") -> list[SourceEvent]:
        """Kept events of one kind; ``side`` "left"/"right", None (both sides) or "any"."""
        with self._lock:
            return [e for e in self._recent
                    if e.kind == kind and (side == "any" or e.side == side)]

    def total(self, kind: str, side: str | None = "any") -> int:
        """Frames concerned by all events of a kind ever recorded (``side`` as in ``of``)."""
        with self._lock:
            return sum(n for (k, s), n in self._totals.items()
                       if k == kind and (side == "any" or s == side))

    def note_skew_drift(self, drift: float) -> None:
        with self._lock:
            self.max_skew_drift = max(self.max_skew_drift, abs(float(drift)))

    def details(self, dropped: int = 3) -> list[str]:
        """The messages to read in full, in the order they came: every "settings" and
        "length" event (what was read how, which frames are used) and the first
        ``dropped`` "dropped" ones (which frame is missing, which image was left out),
        then a line counting the events of those kinds not shown."""
        limits = {"settings": self.FIRST_KEPT, "length": self.FIRST_KEPT, "dropped": dropped}
        with self._lock:
            shown = sorted((e for kind, n in limits.items() for e in self._first[kind][:n]),
                           key=lambda e: e.seq)
            more = {kind: sum(c for (k, _s), c in self._occurrences.items() if k == kind) - n
                    for kind, n in limits.items()}
        lines = [e.message for e in shown]
        names = {"settings": "settings", "length": "length", "dropped": "dropped-frame"}
        for kind, n in more.items():
            if n > 0:
                lines.append(f"{n} more {names[kind]} warning{'s' * (n != 1)} not shown.")
        return lines

    def summary(self) -> str:
        with self._lock:
            totals = dict(self._totals)
            drift = self.max_skew_drift
        parts = []
        for side in SIDES:
            n = totals.get(("dropped", side), 0)
            if n:
                parts.append(f"{side}: {n} dropped frame{'s' * (n != 1)}")
        late = sum(n for (k, _s), n in totals.items() if k == "late")
        if late:
            parts.append(f"{late} pair{'s' * (late != 1)} skipped because processing was late")
        if drift > 0:
            parts.append(f"skew between the cameras drifted by up to {drift * 1000:.0f} ms")
        for kind in ("rate", "length", "settings"):
            n = sum(1 for (k, _s) in totals if k == kind)
            if n:
                parts.append(f"{n} {kind} warning{'s' * (n != 1)}")
        return "; ".join(parts) if parts else "no dropped frames, no skew drift"


class _Monitor:
    """Watches pair timestamps: gaps (dropped frames), delivery rate and skew drift."""

    BASELINE_PAIRS = 9

    def __init__(self, events: SourceEvents, fps: float, noun: str):
        self.events = events
        self.nominal = 1.0 / fps if fps and fps > 0 else None
        self.noun = noun  # "camera", "video", "image sequence"
        self._dts: tuple[deque[float], deque[float]] = (deque(maxlen=31), deque(maxlen=31))
        self._rate_warned = [False, False]
        self.reset()

    def reset(self) -> None:
        self._last: list[float | None] = [None, None]
        self._skews: list[float] = []
        self._baseline: float | None = None
        self._level = 0

    def period(self, side: int) -> float | None:
        d = self._dts[side]
        if len(d) >= 3:
            return median(d)
        return self.nominal

    def observe(self, pair: FramePair) -> None:
        for side, t in enumerate((pair.t_left, pair.t_right)):
            self._observe_side(side, t, pair.index)
        self._observe_skew(pair)

    def _observe_side(self, side: int, t: float, index: int) -> None:
        last, self._last[side] = self._last[side], t
        if last is None:
            return
        dt = t - last
        p = self.period(side)
        name = SIDES[side]
        if p and dt > 1.5 * p:
            n = max(1, round(dt / p) - 1)
            self.events.add(
                "dropped", name, index,
                f"{name} {self.noun}: {n} frame{'s' * (n != 1)} missing before pair {index} "
                f"(a {dt * 1000:.0f} ms gap, {dt / p:.1f} frame periods). "
                + (f"Fix: {_FIX_DROPPED}." if self.noun == "camera" else
                   "The file itself has a gap (a recording that lost frames)."),
                count=n, value=dt)
            return
        if dt > 0:
            self._dts[side].append(dt)
        d = self._dts[side]
        if (self.noun == "camera" and self.nominal and not self._rate_warned[side]
                and len(d) == d.maxlen):
            rate = 1.0 / median(d)
            nominal = 1.0 / self.nominal
            if abs(rate - nominal) > 0.25 * nominal:
                self._rate_warned[side] = True
                self.events.add(
                    "rate", name, index,
                    f"{name} camera delivers {rate:.1f} fps, not the {nominal:.0f} fps it "
                    "negotiated. Fix: add light or turn off automatic exposure (long "
                    "exposures lower the frame rate), or ask for a lower frame rate.",
                    value=rate)

    def _observe_skew(self, pair: FramePair) -> None:
        skew = pair.skew
        periods = [p for p in (self.period(0), self.period(1)) if p]
        p = sum(periods) / len(periods) if periods else None
        if self._baseline is None:
            self._skews.append(skew)
            if len(self._skews) < self.BASELINE_PAIRS:
                return
            self._baseline = median(self._skews)
            if p and abs(self._baseline) > p:
                self.events.add(
                    "skew", None, pair.index,
                    f"the two {self.noun}s are {self._baseline * 1000:+.0f} ms apart "
                    f"(right minus left) from the start, {abs(self._baseline) / p:.1f} frame "
                    f"periods. Fix: {_FIX_SKEW}.", value=self._baseline)
            return
        drift = skew - self._baseline
        self.events.note_skew_drift(drift)
        if not p:
            return
        level = int(abs(drift) / (0.5 * p))
        if level > self._level:
            self._level = level
            self.events.add(
                "skew", None, pair.index,
                f"the skew between the {self.noun}s grew to {skew * 1000:+.0f} ms at pair "
                f"{pair.index} ({drift * 1000:+.0f} ms since the start, {abs(drift) / p:.1f} "
                f"frame periods). Fix: {_FIX_SKEW}.", value=drift)
