"""Real-time playback of files: a player thread that delivers pairs as a camera would.

The player takes each pair from the decoders and publishes it in a one-pair slot when it
is due on the file's schedule (``time.monotonic()``, anchored on the first pair), or as
soon as it is decoded when decoding runs late. A published pair stays readable until its
successor is published, i.e. until the successor is decoded *and* due: only then is it
skipped (counted, reported by the source as a "late" event). So

* a fast decoder and a consumer that keeps up: every pair, paced at the file's fps;
* a consumer slower than the file: it gets the newest due pair, the others are skipped;
* a decoder slower than the file: every pair it decodes is delivered (if the consumer
  keeps up) as soon as it is decoded; playback runs behind the file's schedule by the
  decoding deficit, and catches up (faster than fps, skipping what the consumer misses)
  should decoding speed up again. It never runs ahead of the schedule.

Timestamps: ``t_left`` is the moment the pair became available, ``max(due, decoded)``:
its due time when decoding kept up, else the moment both sides were decoded. It is never
later than the moment the pair could be read, so ``now - t_left`` is the consumer's delay
(as for a camera's capture stamp). ``t_right = t_left + skew`` keeps the file's skew.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from ...errors import SourceError
from ..types import FramePair
from .base import _ocv_message

END = object()  # the stream ended cleanly


class Stopped(Exception):  # noqa: N818 - a control-flow signal, not an error
    """The source is stopping (seek, close): the player thread leaves quietly."""


class Player:
    """The thread and its slot. ``pull(player)`` returns the next stream pair (None at
    the end); it sets ``player.stage`` while it waits for a decoder and raises ``Stopped``
    once ``player.stop`` is set."""

    POLL = 0.1  # s between re-checks of a waiting reader's deadline

    def __init__(self, pull: Callable[[Player], FramePair | None], name: str,
                 clock: Callable[[], float] = time.monotonic):
        self.pull = pull
        self.clock = clock
        self.stop = threading.Event()
        self._cond = threading.Condition()
        self._slot: FramePair | None = None  # newest published pair, not yet taken
        self._final: object | None = None  # END or a SourceError, after the last pair
        self._skipped: tuple[int, int, int] | None = None  # (first, last, n) since a take
        # what the thread is doing: ("decoding", side index, since) or ("pacing", None, due)
        self.stage: tuple[str, int | None, float] = ("decoding", 0, clock())
        self.published = 0
        self.thread = threading.Thread(target=self._run, daemon=True, name=name)
        self.thread.start()

    # --- thread side ------------------------------------------------------------------
    def _run(self) -> None:
        origin: tuple[float, float] | None = None
        try:
            while not self.stop.is_set():
                pair = self.pull(self)
                if pair is None:
                    self._end(END)
                    return
                ready = self.clock()
                if origin is None:
                    origin = (ready, pair.t_left)
                due = origin[0] + (pair.t_left - origin[1])
                if ready < due:
                    self.stage = ("pacing", None, due)
                    if self.stop.wait(due - ready):
                        return
                t = max(due, ready)
                self._publish(FramePair(pair.index, pair.left, pair.right, t, t + pair.skew))
        except Stopped:
            return
        except SourceError as err:
            self._end(err)
        except Exception as err:  # noqa: BLE001 - report in the reader's thread
            self._end(SourceError(f"real-time playback failed ({_ocv_message(err)}).",
                                  "check the files, or re-encode them."))

    def _publish(self, pair: FramePair) -> None:
        with self._cond:
            old = self._slot
            if old is not None:  # its successor is decoded and due: a camera moves on
                first, _last, n = self._skipped or (old.index, old.index, 0)
                self._skipped = (first, old.index, n + 1)
            self._slot = pair
            self.published += 1
            self._cond.notify_all()

    def _end(self, item) -> None:
        with self._cond:
            self._final = item
            self._cond.notify_all()

    # --- reader side ------------------------------------------------------------------
    def take(self, timeout: float):
        """``(item, skipped)``: the newest pair (or END, or a SourceError once no pair is
        left) and ``(first, last, n)`` of the pairs skipped since the previous take, or
        None. Waits ``timeout`` seconds past the later of now and the next pair's due time;
        returns ``(None, stage)`` when nothing came."""
        start = self.clock()
        with self._cond:
            while True:
                if self._slot is not None:
                    item, self._slot = self._slot, None
                    skipped, self._skipped = self._skipped, None
                    return item, skipped
                if self._final is not None:
                    return self._final, None
                what, side, t = self.stage
                limit = (max(start, t) if what == "pacing" else start) + timeout
                left = limit - self.clock()
                if left <= 0:
                    return None, self.stage
                self._cond.wait(min(left, self.POLL))

    def join(self, timeout: float = 2.0) -> bool:
        """Wait for the thread once ``stop`` is set; False when it is stuck (inside a
        decoder) and did not stop."""
        self.stop.set()
        self.thread.join(timeout)
        return not self.thread.is_alive()
