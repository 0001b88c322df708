"""Frame sources: read time per stereo pair at 640x480, sequential vs parallel/prefetched.

``python -m bench sources [--quick]``. For each storage format (FFV1 .mkv, MJPG .avi, PNG
sequences) it times reading every pair of a take, with the decoders in the caller's thread
(``prefetch=0``) and in two parallel prefetching threads (``prefetch`` 1 and 4); then once
more with a consumer doing OpenCV work on each pair (what ``golem track`` does), which is
where decoding in the background pays.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from bench.table import Table
from golem_addon.tracking.sources import open_stereo

SIZE = (640, 480)
FPS = 30.0
FORMATS = (("FFV1", "mkv"), ("MJPG", "avi"), ("PNG", "png"))
PREFETCH = (0, 1, 4)


def _synthetic_frames(n: int, side: int) -> list[np.ndarray]:
    """Studio-like frames: a textured room, a moving performer blob, sensor noise."""
    w, h = SIZE
    rng = np.random.default_rng(side)
    coarse = rng.integers(60, 200, (h // 16, w // 16, 3), dtype=np.uint8)
    room = cv2.GaussianBlur(cv2.resize(coarse, SIZE, interpolation=cv2.INTER_LINEAR), (0, 0), 3)
    frames = []
    for i in range(n):
        img = room.copy()
        cx = int(w * (0.3 + 0.4 * i / max(1, n - 1))) - 30 * side
        cv2.ellipse(img, (cx, h // 2), (40, 150), 0, 0, 360, (40, 40, 160), -1)
        cv2.circle(img, (cx, h // 2 - 170), 25, (120, 160, 220), -1)
        noise = rng.normal(0, 2.0, img.shape)
        frames.append(np.clip(img + noise, 0, 255).astype(np.uint8))
    return frames


def _studio_frames(n: int):
    """Frames of a real studio take, when the studio can render one (else None)."""
    try:
        import golem_addon.studio as studio

        render_take = getattr(studio, "render_take", None)
        if render_take is None:
            from golem_addon.studio.take import render_take
    except ImportError:
        return None
    try:
        take = render_take("wave", seconds=max(1.0, n / FPS))
        left, right = take.left[:n], take.right[:n]
    except Exception:  # noqa: BLE001 - the studio is optional for this benchmark
        return None
    if len(left) < n or left[0].shape[:2] != SIZE[::-1]:
        return None
    return list(left), list(right)


def _write(folder: Path, fmt: str, ext: str, frames) -> tuple[str, str]:
    out = []
    for side, name in enumerate(("left", "right")):
        if fmt == "PNG":
            d = folder / f"{name}_png"
            d.mkdir()
            for i, f in enumerate(frames[side]):
                cv2.imwrite(str(d / f"{name}_{i:04d}.png"), f)
            out.append(str(d / f"{name}_%04d.png"))
        else:
            path = folder / f"{name}.{ext}"
            vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fmt), FPS, SIZE)
            for f in frames[side]:
                vw.write(f)
            vw.release()
            out.append(str(path))
    return out[0], out[1]


def _consume(pair) -> None:
    """Roughly the per-pair OpenCV work of a tracker (colour conversion, blur, threshold)."""
    for img in (pair.left, pair.right):
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        small = cv2.pyrDown(cv2.GaussianBlur(hsv, (5, 5), 0))
        cv2.threshold(small[..., 1], 80, 255, cv2.THRESH_BINARY)


def _time_read(left, right, prefetch: int, work: bool, repeats: int) -> tuple[float, float]:
    """Best wall time per pair, and the process CPU time (all threads) per pair of that run."""
    best, cpu = float("inf"), float("nan")
    for _ in range(repeats):
        with open_stereo(left, right, prefetch=prefetch) as src:
            n = 0
            t0, c0 = time.perf_counter(), time.process_time()
            for pair in src:
                if work:
                    _consume(pair)
                n += 1
            wall, used = (time.perf_counter() - t0) / n, (time.process_time() - c0) / n
        if wall < best:
            best, cpu = wall, used
    return best, cpu


def run(quick: bool = False) -> list[Table]:
    n = 30 if quick else 90
    repeats = 1 if quick else 2
    frames = _studio_frames(n)
    origin = "the studio's rendered take"
    if frames is None:
        frames = (_synthetic_frames(n, 0), _synthetic_frames(n, 1))
        origin = "synthetic studio-like frames (textured room, blob, noise sigma 2)"
    probe = frames[0][0]
    t0 = time.perf_counter()
    for _ in range(10):
        _consume(type("P", (), {"left": probe, "right": probe})())
    work_ms = (time.perf_counter() - t0) / 10 * 1000
    table = Table(
        f"Frame sources: read time per stereo pair at {SIZE[0]}x{SIZE[1]} ({n} pairs)",
        ["format", "prefetch", "read ms/pair", "pairs/s", "cpu ms/pair", "with work ms/pair",
         "with work pairs/s"])
    with tempfile.TemporaryDirectory(prefix="golem-bench-sources-") as tmp:
        for fmt, ext in FORMATS:
            sub = Path(tmp) / fmt
            sub.mkdir()
            left, right = _write(sub, fmt, ext, frames)
            for prefetch in PREFETCH:
                read, cpu = _time_read(left, right, prefetch, False, repeats)
                work, _ = _time_read(left, right, prefetch, True, repeats)
                table.add(fmt, prefetch if prefetch else "0 (sequential)", read * 1000,
                          1 / read, cpu * 1000, work * 1000, 1 / work)
    table.notes += [
        f"frames: {origin}; best of {repeats} run(s); timings are noisy on a shared machine",
        "cpu ms/pair: process CPU time (all threads) per pair, steadier than wall time "
        "when other work shares the machine",
        "prefetch 0 decodes left then right in the caller's thread; >= 1 decodes both sides "
        "in two background threads, that many frames ahead",
        f"'with work': a consumer doing {work_ms:.1f} ms of OpenCV work per pair "
        "(HSV, blur, pyrDown, threshold on both views)",
    ]
    return [table]
