"""Studio render speed: per frame pair at 640x480 (with a breakdown), a 10 s take, video write.

Run: ``.venv/bin/python -m bench studio`` (``--quick`` renders 2 s instead of 10 s).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from bench.table import Table
from golem_addon.studio import StudioConfig, render_take, write_take
from golem_addon.studio.take import Timing


def run(quick: bool = False) -> list[Table]:
    seconds = 2.0 if quick else 10.0
    tables = []
    t = Table("studio: render time per frame pair (one core)",
              ["size", "motion", "pairs", "total s", "ms/pair", "cast+shade ms", "noise ms",
               "truth ms", "other ms"])
    take = None
    for size, motion in (((640, 480), "walk_depth"), ((640, 480), "mocap_143_33"),
                         ((320, 240), "walk_depth"), ((160, 120), "walk_depth")):
        config = StudioConfig(size=size, background_frames=0, reference_frames=0,
                              transition_frames=0)
        timing = Timing()
        t0 = time.perf_counter()
        tk = render_take(motion, seconds if size[0] == 640 else 2.0, config, timing=timing)
        total = time.perf_counter() - t0
        n = len(tk)
        per = 1000 * total / n
        cast, noise, truth = (1000 * v / n for v in (timing.cast, timing.noise, timing.truth))
        t.add(f"{size[0]}x{size[1]}", motion, n, total, per, cast, noise, truth,
              per - cast - noise - truth)
        if size == (640, 480) and motion == "walk_depth":
            take = tk
    t.notes.append("target: a 10 s 640x480 30 fps take (300 pairs) well under a minute "
                   "(<= ~50 ms per pair); 'other' = motion/FK, primitives, copies")
    t.notes.append("cast+shade = ray casting, z-buffer, shading, background copy (both views)")
    tables.append(t)
    w = Table("studio: writing a take", ["size", "pairs", "write s", "ms/pair", "MB"])
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        paths = write_take(take, d)
        dt = time.perf_counter() - t0
        mb = sum(p.stat().st_size for p in Path(d).rglob("*") if p.is_file()) / 1e6
        w.add("640x480", len(take), dt, 1000 * dt / len(take), mb)
        assert paths["left"].exists()
    w.notes.append("FFV1 lossless .avi (both views) + truth.npz (with label maps) + json")
    tables.append(w)
    return tables


if __name__ == "__main__":  # pragma: no cover
    for tb in run(quick=True):
        print(tb.render())
    _ = np
