"""Blender side: live pose application, baking, FBX and BVH export (real bpy, headless).

Targets (issue 5): ``PoseMapper.apply`` well under 1 ms per call (the live tick), baking
10,000 frames of the whole rig <= 1 s, export of a 1-minute take (1800 frames at 30 fps)
<= 10 s for FBX and for BVH separately. ``--quick`` uses fewer frames (the targets then
read as rates scaled to the full sizes).

Run: ``.venv/bin/python -m bench blender`` (or ``--quick``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from bench.table import Table


def _motion(n: int, height: float = 1.75):
    from golem_addon.body import kinematics as K
    from golem_addon.body.skeleton import JOINTS, skeleton_for_height
    from golem_addon.tracking.types import Pose

    rng = np.random.default_rng(0)
    t = np.arange(n) / 30.0
    axes = rng.normal(size=(len(JOINTS), 3))
    amp = rng.uniform(0.2, 1.0, len(JOINTS))
    phase = rng.uniform(0, 2 * np.pi, len(JOINTS))
    rot = K.from_axis_angle(axes[None], amp * np.sin(2.0 * t[:, None] + phase))
    sk = skeleton_for_height(height)
    root = sk.rest[0] + np.stack([np.sin(t), 0.3 * t, 0.03 * np.sin(4 * t)], -1)
    joints = K.forward_kinematics(sk, root, rot)
    return sk, root, rot, [Pose(i, float(t[i]), root[i], rot[i], joints[i]) for i in range(n)]


def _best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def run(quick: bool = False) -> list[Table]:
    import bpy

    from golem_addon.blender.bake import bake_arrays
    from golem_addon.blender.export import export_bvh, export_fbx, export_take
    from golem_addon.blender.posemap import PoseMapper
    from golem_addon.blender.rig import load_rig

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    rig = load_rig(scene)

    # Live: PoseMapper.apply per call (the add-on's main-thread tick).
    n_apply = 300 if quick else 3000
    _, _, _, poses = _motion(n_apply)
    mapper = PoseMapper(rig)
    times = np.empty(n_apply)
    for i, pose in enumerate(poses):
        t0 = time.perf_counter()
        mapper.apply(pose)
        times[i] = time.perf_counter() - t0
    live = Table("PoseMapper.apply (live tick, 18 bones)", ["calls", "mean us", "median us",
                                                            "p99 us", "target"])
    live.add(n_apply, 1e6 * times.mean(), 1e6 * np.median(times),
             1e6 * np.quantile(times, 0.99), "well under 1000 us")

    # Baking.
    n_bake = 2000 if quick else 10000
    _, root, rot, _ = _motion(n_bake)
    actions = []

    def bake():
        actions.append(bake_arrays(rig, root, rot, "Bench Bake", fps=30))

    t_bake = _best(bake, 2 if quick else 3)
    for a in actions:
        bpy.data.actions.remove(a)
    bake_t = Table("Baking (75 fcurves: root location + 18 quaternions)",
                   ["frames", "keys", "best s", "per 10k frames s", "target"])
    bake_t.add(n_bake, n_bake * 75, t_bake, t_bake * 10000 / n_bake, "<= 1 s per 10k frames")

    # Export of a take at 30 fps.
    n_exp = 300 if quick else 1800
    _, root, rot, _ = _motion(n_exp)
    bake_arrays(rig, root, rot, "Bench Take", fps=30)
    exp = Table("Export (Blender's exporters, rig + skinned body)",
                ["format", "frames", "s", "per 1800 frames s", "size KiB", "target"])
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, fn in (("FBX", export_fbx), ("BVH", export_bvh)):
            path = Path(tmp) / f"take.{fmt.lower()}"
            t0 = time.perf_counter()
            fn(path, rig, scene=scene)
            dt = time.perf_counter() - t0
            exp.add(fmt, n_exp, dt, dt * 1800 / n_exp, path.stat().st_size / 1024,
                    "<= 10 s per 1800 frames")
        sk, _, _, take_poses = _motion(n_exp)
        t0 = time.perf_counter()
        export_take(take_poses, sk, 30.0, blend=Path(tmp) / "t.blend", fbx=Path(tmp) / "t.fbx",
                    bvh=Path(tmp) / "t.bvh")
        dt = time.perf_counter() - t0
        exp.add("export_take (rig, bake, .blend+FBX+BVH)", n_exp, dt, dt * 1800 / n_exp,
                sum(p.stat().st_size for p in Path(tmp).glob("t.*")) / 1024, "(golem track)")
    exp.notes.append("timings on a shared 2-core machine; the lead re-measures on an idle one")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return [live, bake_t, exp]
