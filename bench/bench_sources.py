"""Frame sources: read time per stereo pair at 640x480, sequential vs parallel/prefetched.

``python -m bench sources [--quick]``. A studio take is rendered at 640x480 and written by
the studio itself (``write_take``: each of its video codecs, and its PNG sequences). For
each format it times reading every pair with the decoders in the caller's thread
(``prefetch=0``) and in two parallel prefetching threads (``prefetch`` 1 and 4); then again
with a consumer doing OpenCV work on each pair (what ``golem track`` does), which is where
decoding in the background pays.

A second table plays the videos in real time (``realtime=True``, as the live worker and
the add-on's latency benchmark do) with three consumers: one that keeps up, one doing the
OpenCV work, one slower than the camera (50 ms per pair): pairs delivered and skipped,
the rate they came at, the delay from each pair's stamp to its read, and the share
stamped exactly on the file's schedule (the rest were decoded late).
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
PREFETCH = (0, 1, 4)


def _studio_files(folder: Path, n: int) -> tuple[list[tuple[str, str, str]], str]:
    """[(format label, left, right)]: the take written by the studio in each of its codecs,
    and as its PNG sequences."""
    from golem_addon.studio import StudioConfig, render_take
    from golem_addon.studio import take as studio_take

    k = max(2, n // 9)  # background, reference and transition frames; the rest is motion
    config = StudioConfig(size=SIZE, fps=FPS, background_frames=k, reference_frames=k,
                          transition_frames=k)
    take = render_take("wave", max(0.3, (n - 3 * k) / FPS), config)
    codecs = getattr(studio_take, "CODECS", {"ffv1": ("FFV1", "avi", True)})
    files = []
    for name, (fourcc, ext, lossless) in codecs.items():
        kw = {"codec": name} if hasattr(studio_take, "CODECS") else {}
        paths = studio_take.write_take(take, folder / name, images=not files, **kw)
        label = f"{fourcc} .{ext} ({'lossless' if lossless else 'lossy'})"
        files.append((label, str(paths["left"]), str(paths["right"])))
        if "left_images" in paths:
            png = ("PNG sequence", str(paths["left_images"]), str(paths["right_images"]))
    files.append(png)
    return files, f"studio take 'wave' written by write_take, {len(take)} frames"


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


SLOW_CONSUMER_S = 0.050


def _play_realtime(left, right, consumer: str) -> dict:
    """Read every pair in real time; what was delivered, skipped, when, how stale."""
    stamps, index, delay = [], [], []
    with open_stereo(left, right, realtime=True) as src:
        t0 = time.monotonic()
        while (pair := src.read()) is not None:
            delay.append(time.monotonic() - pair.t_left)
            stamps.append(pair.t_left)
            index.append(pair.index)
            if consumer == "work":
                _consume(pair)
            elif consumer == "slow":
                time.sleep(SLOW_CONSUMER_S)
        elapsed = time.monotonic() - t0
        late, n, fps = src.events.total("late"), src.frame_count, src.fps
    stamps, index = np.array(stamps), np.array(index)
    due = stamps[0] + (index - index[0]) / fps
    return {"n": n, "delivered": len(index), "late": late, "elapsed": elapsed,
            "nominal": (n - 1) / fps, "rate": (len(index) - 1) / (stamps[-1] - stamps[0]),
            "delay": 1e3 * float(np.median(delay)),
            "on_schedule": float(np.mean(np.isclose(stamps, due, rtol=0, atol=1e-6)))}


def _realtime_table(files, work_ms: float) -> Table:
    table = Table("Real-time playback of the studio's videos (realtime=True)",
                  ["format", "consumer", "delivered", "skipped (late)", "of", "delivered %",
                   "playback s", "file s", "delivered fps", "stamp-to-read ms",
                   "on schedule %"])
    consumers = (("keeps up", "fast"), (f"OpenCV work {work_ms:.0f} ms", "work"),
                 (f"slow {SLOW_CONSUMER_S * 1e3:.0f} ms/pair", "slow"))
    for fmt, left, right in files:
        if fmt.startswith("PNG"):
            continue
        for label, consumer in consumers:
            r = _play_realtime(left, right, consumer)
            table.add(fmt, label, r["delivered"], r["late"], r["n"],
                      100 * r["delivered"] / r["n"], r["elapsed"], r["nominal"], r["rate"],
                      r["delay"], 100 * r["on_schedule"])
    table.notes += [
        "a pair is skipped only when its successor was decoded and due before it was read; "
        "delivered + skipped = all pairs",
        "stamp = when the pair became available (its due time, or when it was decoded if "
        "decoding ran late); stamp-to-read = median delay from it to the read's return",
        "playback s longer than file s: decoding slower than real time (every decoded pair "
        "is still delivered to a consumer that keeps up)",
    ]
    return table


def run(quick: bool = False) -> list[Table]:
    n = 30 if quick else 90
    repeats = 1 if quick else 2
    with tempfile.TemporaryDirectory(prefix="golem-bench-sources-") as tmp:
        files, origin = _studio_files(Path(tmp), n)
        with open_stereo(files[0][1], files[0][2]) as src:
            probe = src.read()
        t0 = time.perf_counter()
        for _ in range(10):
            _consume(probe)
        work_ms = (time.perf_counter() - t0) / 10 * 1000
        table = Table(
            f"Frame sources: read time per stereo pair at {SIZE[0]}x{SIZE[1]}",
            ["format", "prefetch", "read ms/pair", "pairs/s", "cpu ms/pair",
             "with work ms/pair", "with work pairs/s"])
        for fmt, left, right in files:
            for prefetch in PREFETCH:
                read, cpu = _time_read(left, right, prefetch, False, repeats)
                work, _ = _time_read(left, right, prefetch, True, repeats)
                table.add(fmt, prefetch if prefetch else "0 (sequential)", read * 1000,
                          1 / read, cpu * 1000, work * 1000, 1 / work)
        realtime = _realtime_table(files, work_ms)
    table.notes += [
        f"frames: {origin}; best of {repeats} run(s); timings are noisy on a shared machine",
        "cpu ms/pair: process CPU time (all threads) per pair, steadier than wall time "
        "when other work shares the machine",
        "prefetch 0 decodes left then right in the caller's thread; >= 1 decodes both sides "
        "in two background threads, that many frames ahead",
        f"'with work': a consumer doing {work_ms:.1f} ms of OpenCV work per pair "
        "(HSV, blur, pyrDown, threshold on both views)",
    ]
    realtime.notes.append(f"frames: {origin}; one run each; timings are noisy on a shared "
                          "machine")
    return [table, realtime]
