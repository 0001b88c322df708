"""Progress for long commands: a bar with fps on a terminal, sparse plain lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO

PLAIN_INTERVAL = 10.0  # s between plain lines when the total is unknown


class Progress:
    """``with Progress(total, "tracking") as p: ... p.update(n)``. ``total`` may be None."""

    def __init__(self, total: int | None, label: str, stream: TextIO | None = None,
                 unit: str = "frames"):
        self.total = total
        self.label = label
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0
        self.start = time.perf_counter()
        self._last = self.start if not self.tty else 0.0
        self._last_pct = -1

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.finish(ok=exc_type is None)

    @property
    def rate(self) -> float:
        dt = time.perf_counter() - self.start
        return self.done / dt if dt > 0 else 0.0

    def update(self, n: int = 1) -> None:
        self.done += n
        now = time.perf_counter()
        if self.tty:
            if now - self._last >= 0.1:
                self._last = now
                self._draw()
        elif self.total:
            pct = int(100 * self.done / self.total) // 10 * 10
            if pct > self._last_pct:
                self._last_pct = pct
                print(f"{self.label}: {self.done}/{self.total} {self.unit} ({pct}%), "
                      f"{self.rate:.1f} {self.unit}/s", file=self.stream, flush=True)
        elif now - self._last >= PLAIN_INTERVAL:  # no total (cameras): a line now and then
            self._last = now
            print(f"{self.label}: {self.done} {self.unit}, {self.rate:.1f} {self.unit}/s",
                  file=self.stream, flush=True)

    def _draw(self) -> None:
        if self.total:
            frac = min(1.0, self.done / self.total)
            bar = "#" * int(30 * frac)
            text = (f"\r{self.label} [{bar:<30}] {self.done}/{self.total} "
                    f"{self.rate:6.1f} {self.unit}/s")
        else:
            text = f"\r{self.label} {self.done} {self.unit} {self.rate:6.1f} {self.unit}/s"
        self.stream.write(text)
        self.stream.flush()

    def finish(self, ok: bool = True) -> None:
        if self.tty:
            self._draw()
            self.stream.write("\n")
        state = "done" if ok else "stopped"
        print(f"{self.label}: {state}, {self.done} {self.unit} in "
              f"{time.perf_counter() - self.start:.1f} s ({self.rate:.1f} {self.unit}/s)",
              file=self.stream, flush=True)
