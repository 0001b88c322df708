"""A bounded, newest-only hand-over between one producer thread and one consumer thread.

The live worker produces a result per frame pair; Blender's main thread takes one per timer
tick. The consumer only ever wants the newest result: when the producer is faster, older
unread results are stale and are dropped (and counted), so the main thread never works
through a backlog and the latency stays one result deep. ``put`` and ``take`` never block.
"""

from __future__ import annotations

import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class Newest(Generic[T]):
    """A one-slot mailbox: ``put`` replaces an unread item, ``take`` empties the slot."""

    __slots__ = ("_lock", "_item", "_full", "put_count", "taken", "dropped")

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._item: T | None = None
        self._full = False
        self.put_count = 0  # items offered
        self.taken = 0  # items delivered to the consumer
        self.dropped = 0  # items replaced before the consumer saw them

    def put(self, item: T) -> bool:
        """Offer ``item``; True when it replaced an unread (now dropped) item."""
        with self._lock:
            replaced = self._full
            self._item = item
            self._full = True
            self.put_count += 1
            if replaced:
                self.dropped += 1
            return replaced

    def take(self) -> T | None:
        """The newest unread item, or None when nothing arrived since the last take."""
        with self._lock:
            if not self._full:
                return None
            item, self._item, self._full = self._item, None, False
            self.taken += 1
            return item

    def peek_full(self) -> bool:
        return self._full
