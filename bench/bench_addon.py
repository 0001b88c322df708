"""The add-on's live loop: main-thread tick cost, capture-to-pose latency, take baking.

Targets (issue 6):

* one timer tick (take the newest result, apply an 18-joint pose with ``PoseMapper.apply``,
  update the panel's figures) at most 1 ms median on the main thread;
* end-to-end latency from frame capture to applied pose at most one frame period + 10 ms
  at 30 fps (43.3 ms), measured with a video-file source in real-time mode, headless, the
  tick called at the operator's timer rate (100 Hz) like the modal operator does;
* baking a 10,000-frame recording (resampling onto the timeline + ``bake_poses``) <= 1 s.

Real bpy, headless; real studio take (640x480 MJPG videos, tracked by the real pipeline:
2D trackers, stereo, One-Euro smoothing, IK). ``--quick``
uses a shorter take and fewer ticks and frames.

Run: ``.venv/bin/python -m bench addon`` (or ``--quick``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from bench.table import Table

TARGET_TICK_MS = 1.0
FPS = 30.0
TARGET_LATENCY_MS = 1000.0 / FPS + 10.0
TARGET_BAKE_S = 1.0


def _poses(n: int):
    """n real poses: the IK on a studio take's true part positions, looped."""
    from golem_addon.body.stage import BodySettings, solve_points
    from golem_addon.studio import StudioConfig, render_take
    from golem_addon.tracking.types import BodyPoints

    take = render_take("wave", 2.0, StudioConfig(size=(64, 48), keep_labels=False))
    a, b = take.ranges["motion"]
    parts = take.truth.parts[a:b]
    pts = [BodyPoints(index=i, timestamp=i / FPS, positions=parts[i % len(parts)],
                      states=np.zeros(5, dtype=np.int8)) for i in range(n)]
    return pts, solve_points(pts, BodySettings(height=take.height))


def _learn(paths, take, folder: Path):
    """The models the panel's steps would learn from this take."""
    from golem_addon.live.jobs import Job
    from golem_addon.live.steps import background_job, performer_job, points_calibration
    from golem_addon.tracking.sources import open_stereo

    def opener():
        return open_stereo(paths["left"], paths["right"])

    bg = Job(background_job(opener, take.ranges["background"][1], folder)).run_inline()
    size = (take.config.size, take.config.size)
    calib = points_calibration(paths["calib_points"], "projective", folder, size)
    pf = Job(performer_job(opener, str(bg.result.stem), str(calib.path), 15, folder,
                           start=take.ranges["reference"][0])).run_inline()
    if bg.error or pf.error:
        raise RuntimeError(f"learning failed: {bg.error or pf.error}")
    return str(bg.result.stem), str(pf.result.stem), str(calib.path), pf.result.height


def run(quick: bool = False) -> list[Table]:
    import bpy

    import golem_addon
    from golem_addon.blender.rig import load_rig
    from golem_addon.body.stage import BodySettings
    from golem_addon.live.handover import Newest
    from golem_addon.live.process import FrameProcessor, load_models
    from golem_addon.live.worker import LiveFrame, LiveWorker, Recording
    from golem_addon.operators import common
    from golem_addon.operators import live as live_mod
    from golem_addon.studio import StudioConfig, render_take
    from golem_addon.studio.take import write_take
    from golem_addon.tracking.sources import open_stereo

    tmp = Path(tempfile.mkdtemp(prefix="golem-bench-addon-"))
    common.set_user_dir(tmp / "user")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    golem_addon.register()
    tables = []
    try:
        scene = bpy.context.scene
        rig = load_rig(scene, height=1.75)
        scene.golem.armature = rig

        # --- 1. tick cost: a worker that is not running; frames handed over by hand --------
        n_ticks = 300 if quick else 3000
        _, poses = _poses(n_ticks)
        worker = LiveWorker(lambda: None, lambda pair, overlay: None)
        session = live_mod.LiveSession(worker, rig.name, preview=False)
        ctx = bpy.context
        applied, idle = [], []
        for i, pose in enumerate(poses):
            worker.frames.put(LiveFrame(index=i, timestamp=i / FPS, t_captured=worker.clock(),
                                        t_ready=worker.clock(), points=None, pose=pose))
            t0 = time.perf_counter()
            session.tick(ctx)
            applied.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            session.tick(ctx)  # nothing new: the common case between frames at 100 Hz
            idle.append(time.perf_counter() - t0)
        # A preview refresh (four times per second in the UI): 2 x 320x240 views.
        from golem_addon.live.preview import compose_preview

        frame = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
        prev = compose_preview(frame, frame, width=320)
        pv = []
        for _ in range(20 if quick else 100):
            worker.previews = Newest()
            worker.previews.put(prev)
            session.preview = True
            t0 = time.perf_counter()
            session.tick(ctx)
            pv.append(time.perf_counter() - t0)
        session.preview = False
        ms = lambda xs: 1e3 * float(np.median(xs))  # noqa: E731
        t = Table("Main-thread tick (headless bpy 5.0.1)",
                  ["tick", "median ms", "p95 ms", "target ms", "ok"])
        t.add("apply 18-joint pose + figures", ms(applied),
              1e3 * float(np.percentile(applied, 95)), TARGET_TICK_MS,
              "yes" if ms(applied) <= TARGET_TICK_MS else "NO")
        t.add("nothing new (between frames)", ms(idle), 1e3 * float(np.percentile(idle, 95)),
              TARGET_TICK_MS, "yes" if ms(idle) <= TARGET_TICK_MS else "NO")
        t.add(f"preview refresh {prev.width}x{prev.height} (4 Hz)", ms(pv),
              1e3 * float(np.percentile(pv, 95)), "-", "-")
        t.notes.append(f"{n_ticks} ticks; the UI also redraws the sidebar at 5 Hz "
                       "(tag_redraw), not counted (no windows headless)")
        tables.append(t)

        # --- 2. latency: studio take, video files in real time, the real pipeline ---------
        seconds = 2.0 if quick else 6.0
        take = render_take("wave", seconds, StudioConfig(keep_labels=False))
        # Models learned on the lossless videos; live from MJPG videos of the same take, as
        # webcams deliver MJPG (FFV1 decodes at ~30 ms per pair here, slower than real
        # time, so the paced source would skip most pairs).
        paths = write_take(take, tmp / "take")
        bg, pf, calib, height = _learn(paths, take, tmp)
        paths = write_take(take, tmp / "take-mjpg", codec="mjpg")
        models = load_models(bg, pf, calib, height)
        lat_rows = []
        for preview in (False, True):
            proc = FrameProcessor(models, BodySettings(height=models.height))
            worker = LiveWorker(lambda: open_stereo(paths["left"], paths["right"],
                                                    realtime=True), proc,
                                preview_interval=0.25 if preview else None)
            session = live_mod.LiveSession(worker, rig.name, preview=preview)
            lat, seen = [], set()
            worker.start()
            while session.tick(ctx):
                f = session.last_frame
                if f is not None and f.index not in seen:
                    seen.add(f.index)
                    lat.append((worker.clock() - f.t_captured) * 1e3)
                time.sleep(live_mod.TIMER_INTERVAL)
            worker.stop()
            lat = np.array(lat)
            lat_rows.append((preview, lat, worker, take.n_frames))
        t = Table("End-to-end latency: capture -> pose applied (30 fps video, real time)",
                  ["preview", "frames applied", "of", "median ms", "p95 ms", "worker ms/frame",
                   "target ms", "ok"])
        for preview, lat, w, n in lat_rows:
            med = float(np.median(lat)) if len(lat) else float("nan")
            t.add("on" if preview else "off", len(lat), n, med,
                  float(np.percentile(lat, 95)) if len(lat) else float("nan"),
                  w.process_ms, TARGET_LATENCY_MS, "yes" if med <= TARGET_LATENCY_MS else "NO")
        t.notes.append("latency counts from the pair's capture stamp (real-time file pacing) "
                       "to the tick that applied it, measured right after the apply; the "
                       "tick runs at 100 Hz (the modal timer), so up to 10 ms is waiting")
        t.notes.append("frames skipped by real-time pacing (worker slower than 30 fps) are "
                       "not applied and not counted")
        tables.append(t)

        # --- 3. baking a 10,000-frame recording ----------------------------------------------
        n = 2000 if quick else 10000
        pts, poses = _poses(n)
        rec = Recording(take="Bench", journal=None, points=pts, poses=poses)
        t0 = time.perf_counter()
        action = live_mod.bake_recording(rec, rig.name, FPS)
        bake_s = time.perf_counter() - t0
        from golem_addon.body.stage import solve_points

        t0 = time.perf_counter()
        solve_points(pts, BodySettings(height=1.75))
        solve_s = time.perf_counter() - t0
        t = Table("Stopping a recording: bake (resample + bake_poses)",
                  ["frames", "bake s", "target s", "ok", "recover: re-solve s"])
        scale = 10000 / n
        t.add(n, bake_s, TARGET_BAKE_S / scale, "yes" if bake_s * scale <= TARGET_BAKE_S
              else "NO", solve_s)
        t.notes.append(f"action {action.name!r}: 75 fcurves x {n} keys; recovery re-solves "
                       "smoothing + IK frame by frame as live did")
        tables.append(t)
    finally:
        golem_addon.unregister()
        common.set_user_dir(None)
    return tables
