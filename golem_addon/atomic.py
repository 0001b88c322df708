"""Writing a file whole or not at all (pure)."""

from __future__ import annotations

import contextlib
from pathlib import Path


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file beside it, renamed over
    the target: a failed or interrupted write leaves the old file (or none), never a
    half-written one. Raises ``OSError``; the temporary file is removed then."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8", newline="\n")
        tmp.replace(path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise
