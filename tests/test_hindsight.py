"""Hindsight over a recorded take (``golem_addon.tracking.hindsight``): the hands' labels
traced back through the label hypotheses' back-pointers, the feet's through the stretch
a one-view exchange says was wrong."""

import numpy as np
import pytest

from bench.bench_stereo import FPS, _truth, label_trackers
from bench.stereo_views import ErrorModel, label_errors, make_trackers
from golem_addon.body.stage import BodySettings, BodyStage
from golem_addon.live.worker import Recording
from golem_addon.studio import StudioConfig
from golem_addon.tracking.hindsight import (
    FEET_BACK,
    correct_labels,
    feet_corrections,
    hands_corrections,
    summary,
)
from golem_addon.tracking.stereo import StereoConfig, StereoSolver
from golem_addon.tracking.types import FEET, HANDS

KEEP = (0, 1, 2, 3)  # every hypothesis continues itself


def test_an_adoption_reaches_back_along_its_chain_and_nothing_else_does():
    """Frame 6 adopts swap_both; its hypothesis came from hypothesis 3 through an unchecked
    frame (5) back to frame 3, where it left hypothesis 0 (a 2D exchange): frames 3-5 are
    corrected, the adoption frame itself was output right. Frame 1's hypothesis 0 came from
    hypothesis 3, but no adoption follows that chain: the live labels stand."""
    traces = [((), 0), ((3, 1, 2, 3), 0), (KEEP, 0), ((0, 1, 2, 0), 0), (KEEP, 0),
              (None, 0), (KEEP, 3), (KEEP, 0)]
    assert hands_corrections(traces) == [0, 0, 0, 3, 3, 3, 0, 0]
    # the same take without the adoption: nothing to correct
    quiet = [(p, 0) for p, _ in traces]
    assert hands_corrections(quiet) == [0] * len(traces)


def test_hypotheses_are_renamed_through_earlier_adoptions():
    """Frame 4 adopts swap_right; its chain reaches frame 2, which had adopted swap_left:
    hypothesis 2 after that adoption is 2 ^ 1 = 3 before it, whose predecessor (3) at frame
    1 came from hypothesis 0 at frame 0. A chain through a fresh start stops there."""
    traces = [(KEEP, 0), ((0, 1, 2, 0), 0), (KEEP, 1), (KEEP, 0), (KEEP, 2)]
    assert hands_corrections(traces) == [0, 3, 2, 2, 0]
    fresh = [(KEEP, 0), ((0, 1, 2, 0), 0), ((), 1), (KEEP, 0), (KEEP, 2)]
    assert hands_corrections(fresh) == [0, 0, 2, 2, 0]


def _solve(calib, solver, trk, n):
    res = []
    for i in range(n):
        r = solver.solve(trk[0].track(i), trk[1].track(i))
        for side, a, b in r.swaps:
            trk[side].swap_labels(a, b)
        res.append(r)
    return res, np.array([r.body.positions for r in res])


def test_ghosts_left_by_a_late_one_view_exchange_are_put_right(calib, cams):
    """Crossing at one height, the hands leave a merge in the left view exchanged (frame
    30). Without following them through the merge (``follow_merged`` off) the solver sees
    it only at frame 73 and outputs the exchanged pairs' ghosts meanwhile (up to 56 cm
    off). Hindsight gives frames 31-72 the pairs exchanged in the left view: the hands
    themselves."""
    parts, height, m0 = _truth("hands_cross", 4.0, StudioConfig())
    parts = parts[m0:]
    trk = make_trackers(cams, parts, FPS, ErrorModel(noise_px=0.5, merge=True,
                                                     swaps=[(30, 0, "hands")]))
    solver = StereoSolver(calib, StereoConfig(follow_merged=(False, False)), height=height)
    res, pos = _solve(calib, solver, trk, len(parts))
    fixed = [i for i, r in enumerate(res) if r.swaps]
    assert len(fixed) == 1 and fixed[0] > 60
    err = np.linalg.norm(pos[:, HANDS] - parts[:, HANDS], axis=-1)
    assert err[31:fixed[0]].max() > 0.3 and label_errors(pos, parts).any()
    fix = hands_corrections([r.trace for r in res])
    assert [i for i, k in enumerate(fix) if k] == list(range(31, fixed[0]))
    assert set(fix[31:fixed[0]]) == {1}
    bodies, n = correct_labels(res)
    assert n == fixed[0] - 31
    off = np.array([b.positions for b in bodies])
    assert not label_errors(off, parts).any()
    assert np.linalg.norm(off[:, HANDS] - parts[:, HANDS], axis=-1)[31:].max() < 0.07
    assert all(b is r.body for b, r, k in zip(bodies, res, fix, strict=True) if not k)


@pytest.fixture(scope="module")
def face(calib, cams):
    """mocap_143_33 under the label benchmark's errors (seed 5): truth, results, outputs."""
    config = StudioConfig()
    parts, height, m0 = _truth("mocap_143_33", None, config)
    n = len(parts)
    trk = label_trackers(cams, parts, m0, seed=5)
    res, pos = _solve(calib, StereoSolver(calib, height=height), trk, n)
    return parts, res, pos, height


def test_hands_exchanged_in_both_views_on_the_face_are_put_right(face):
    """mocap_143_33 under the label benchmark's errors (seed 5): the hands rest on the face,
    merged in both views; the left view's labels are exchanged inside the merge and the
    right view's as the hands leave it. Both views exchanged are the mirror image of the
    truth, with the same residuals and continuity; only anatomy tells, once the hands are
    far apart, and the solver relabels 5 frames late. Hindsight names the hands right on
    those frames too. (Its chain reaches back into the merge, where the left view's labels
    exchanged or not give the same points.)"""
    parts, res, pos, _ = face
    bad = np.flatnonzero(label_errors(pos, parts))
    assert len(bad) >= 4 and any(r.relabelled == ("hands",) for r in res[bad[-1]:])
    bodies, k = correct_labels(res)
    off = np.array([b.positions for b in bodies])
    assert not label_errors(off, parts).any()
    fix = hands_corrections([r.trace for r in res])
    assert all(fix[i] for i in bad) and fix[bad[-1] + 1] == 0
    # once both views see the hands apart, the same points with their names exchanged
    both = [i for i in bad if fix[i] == 3]
    assert both and k == sum(1 for v in fix if v)
    np.testing.assert_array_equal(off[both][:, HANDS], pos[both][:, HANDS[::-1]])


def test_a_recording_gets_hindsight_and_its_corrected_stretch_solved_again(face):
    """A live recording (``live.worker.Recording``) known whole before its bake (on
    Blender's main thread): its bodies are those hindsight gives; the poses of the
    corrected stretch are solved again by a fresh body stage started 10 frames before it
    and run 15 past it, every other pose is the one shown live (the work is the stretch's,
    not the take's). A recording with nothing to correct, or a frame without a stereo
    result, keeps what was shown live."""
    parts, res, pos, height = face
    settings = BodySettings(height=height)
    live = BodyStage(settings)
    rec = Recording("t", None, points=[r.body for r in res],
                    poses=[live(r.body) for r in res], stereo=list(res))
    shown = list(rec.poses)
    assert rec.hindsight(lambda: BodyStage(settings)) == correct_labels(res)[1] > 0
    assert not label_errors(np.array([p.positions for p in rec.points]), parts).any()
    changed = [i for i, (b, r) in enumerate(zip(rec.points, res, strict=True))
               if b is not r.body]
    a, b = changed[0], changed[-1] + 1
    assert changed == list(range(a, b)) and a >= 10 and b + 15 < len(res)
    assert all(rec.poses[i] is shown[i] for i in range(len(res)) if not a <= i < b + 15)
    again = BodyStage(settings)  # continued from the pose shown before it
    redo = [again(rec.points[i], previous=shown[i - 1] if i == a - 10 else None)
            for i in range(a - 10, b + 15)][10:]
    assert all(np.array_equal(rec.poses[i].joints, q.joints)
               for i, q in zip(range(a, b + 15), redo, strict=True))
    assert any(not np.array_equal(rec.poses[i].joints, shown[i].joints) for i in range(a, b))
    # nothing to correct (the first 60 frames), or a frame without its stereo result
    for stereo in (list(res[:60]), [None] + list(res[1:60])):
        rec = Recording("t", None, points=[r.body for r in res[:60]], poses=shown[:60],
                        stereo=stereo)
        assert rec.hindsight(lambda: BodyStage(settings)) == 0
        assert all(p is q for p, q in zip(rec.poses, shown[:60], strict=True))
        assert all(p is r.body for p, r in zip(rec.points, res[:60], strict=True))


def test_a_one_view_exchange_of_the_feet_reaches_back_to_that_views_last_trouble():
    """Frame 5 exchanges the left view's feet, clean there for 3 frames (3-5): frames 3-4
    had the left view's labels exchanged. Frame 9 exchanges the right view's, clean for 8
    frames: frames 2-8 had the right view's exchanged, so 3-4 both views'. A view clean
    since long reaches at most ``FEET_BACK`` frames back, and not past the solver's last
    change of that view's labels: exchanged at frames 45 and 50 (clean since long), the
    left view's labels were wrong before 45 (the first exchange) and on 45-49, output
    with the first exchange's labels (the second)."""
    marks = [()] * 5 + [(1, 3)] + [()] * 3 + [(2, 8)] + [()] * 2
    assert feet_corrections(marks) == [0, 0, 2, 3, 3, 2, 2, 2, 2, 0, 0, 0]
    far = feet_corrections([()] * 40 + [(2, 1000)])
    assert far == [0] * (40 - FEET_BACK) + [2] * FEET_BACK + [0]
    marks = [()] * 45 + [(1, 1000)] + [()] * 4 + [(1, 1000)]
    changed = [()] * 45 + [(0,)] + [()] * 4 + [(0,)]
    assert feet_corrections(marks, changed) == [0] * (45 - FEET_BACK) + [1] * FEET_BACK \
        + [1] * 5 + [0]


def _frames(n, traces=None, marks=None, swaps=None):
    """Light stereo results: body part p at (p, frame, -1), pair row r at (r, frame, 1)."""
    from types import SimpleNamespace

    from golem_addon.tracking.types import BodyPoints

    out = []
    for i in range(n):
        pos = np.array([[p, i, -1.0] for p in range(5)])
        out.append(SimpleNamespace(
            body=BodyPoints(index=i, timestamp=i / FPS, positions=pos,
                            states=np.zeros(5, dtype=np.int8)),
            pairs=np.array([[r, i, 1.0] for r in range(9)]),
            trace=traces[i] if traces else (None, 0),
            feet_one_view=marks[i] if marks else (), swaps=swaps[i] if swaps else ()))
    return out


def test_a_frame_that_changed_its_own_labels_takes_the_pairs_in_their_naming():
    """A frame's pairs are triangulated under the labels it was given, its output under
    those it adopted: a correction relative to the output names the pairs through the
    frame's own change. The feet exchanged in the left view at frames 45 and 50: frame 45
    was output with the exchanged pairs (rows 7, 8) and hindsight says its left view was
    exchanged once more, so it gets the direct pairs (3, 4), while frames 15-44 and 46-49
    get the exchanged ones. The hands: frame 2 adopted swap_left and gets swap_right
    (rows 2, 1 relative to its pairs: both views exchanged), frame 3 swap_right (6, 5),
    frame 1 swap_both (the output's names exchanged)."""
    marks = [()] * 45 + [(1, 1000)] + [()] * 4 + [(1, 1000)]
    swaps = [()] * 45 + [((0, 3, 4),)] + [()] * 4 + [((0, 3, 4),)]
    res = _frames(51, marks=marks, swaps=swaps)
    bodies, n = correct_labels(res)
    feet = np.array([b.positions[list(FEET), 0] for b in bodies])
    assert n == 35 and all(bodies[i] is res[i].body for i in [*range(15), 50])
    assert [tuple(f) for f in feet[15:50]] == [(7, 8)] * 30 + [(3, 4)] + [(7, 8)] * 4
    traces = [(KEEP, 0), ((0, 1, 2, 0), 0), (KEEP, 1), (KEEP, 0), (KEEP, 2)]
    swaps = [(), (), ((0, 1, 2),), (), ((1, 1, 2),)]
    res = _frames(5, traces=traces, swaps=swaps)
    bodies, n = correct_labels(res)
    hands = [tuple(b.positions[list(HANDS), 0]) for b in bodies]
    assert n == 3 and hands == [(1, 2), (2, 1), (2, 1), (6, 5), (1, 2)]
    assert bodies[1].positions[1, 2] == -1  # the output's own points, names exchanged
    assert bodies[2].positions[1, 2] == 1  # the pairs


def test_feet_let_out_of_a_merge_exchanged_in_one_view_are_put_right(calib, cams):
    """turn under the label benchmark's errors (merged parts at their own estimates, seed
    3): the feet, merged in both views, leave the merge exchanged in the left view while
    the right view still merges them; the floor test exchanges them there 9 frames later
    (frame 483), the feet swapped meanwhile. Hindsight gives those frames the pairs
    exchanged in the left view."""
    config = StudioConfig()
    parts, height, m0 = _truth("turn", 20.0, config)
    n = len(parts)
    trk = label_trackers(cams, parts, m0, seed=3, merged_px=2.0)
    res, pos = _solve(calib, StereoSolver(calib, height=height), trk, n)
    t = 483
    assert res[t].feet_one_view == (1, 10) and "(one view, floor)" in res[t].events[0]
    bad = set(np.flatnonzero(label_errors(pos, parts)).tolist())
    assert set(range(476, t)) <= bad
    fix = feet_corrections([r.feet_one_view for r in res])
    assert [i for i in range(t - 15, t + 5) if fix[i]] == list(range(474, t))
    bodies, _ = correct_labels(res)
    off = np.array([b.positions for b in bodies])
    assert not label_errors(off[470:t + 5], parts[470:t + 5]).any()
    err = np.linalg.norm(off[474:t][:, FEET] - parts[474:t][:, FEET], axis=-1)
    live = np.linalg.norm(pos[476:t][:, FEET] - parts[476:t][:, FEET], axis=-1)
    assert np.median(err) < 0.04 < 0.1 < live.min()


def test_the_summary_says_how_many_frames_and_nothing_when_none():
    assert summary(0) == ""
    assert summary(1) == "; hindsight corrected the left/right labels in 1 frame"
    assert summary(12) == "; hindsight corrected the left/right labels in 12 frames"


def _journal(path, res, *, stereo=True):
    from golem_addon.live.journal import JournalWriter

    with JournalWriter(path, "t", fps=FPS) as w:
        for r in res:
            w.append(r.body, r if stereo else None)
    return path


def test_a_journal_keeps_what_hindsight_needs_and_recovery_applies_it(face, tmp_path):
    """The take journal keeps, per frame, what hindsight reads of the stereo result, so a
    take rebuilt from it (Recover Take, ``Journal.hindsight``) gets the labels a stopped
    recording would have: mocap_143_33 (seed 5) read back corrects the same frames with
    the same points (to the journal's micrometre), the one-view corrections' exchanged
    pairs included. A journal without that record (written before it was kept) or with a
    damaged line in the middle (a gap in the frames' chain) gives the points as recorded."""
    from golem_addon.live.journal import read_journal

    parts, res, pos, _ = face
    want, n = correct_labels(res)
    fix = hands_corrections([r.trace for r in res])
    assert n > 0 and {1, 3} <= set(fix)
    j = read_journal(_journal(tmp_path / "a.golemtake", res))
    got, k = j.hindsight()
    assert k == n and len(got) == len(res)
    np.testing.assert_allclose(np.array([b.positions for b in got]),
                               np.array([b.positions for b in want]), atol=1e-6)
    np.testing.assert_array_equal(np.array([b.states for b in got]),
                                  np.array([b.states for b in want]))
    assert not label_errors(np.array([b.positions for b in got]), parts).any()
    old = read_journal(_journal(tmp_path / "b.golemtake", res, stereo=False))
    got, k = old.hindsight()
    assert k == 0 and len(got) == len(res)
    assert all(a is b for a, b in zip(got, old.points, strict=True))
    path = _journal(tmp_path / "c.golemtake", res)
    lines = path.read_text().splitlines(keepends=True)
    lines[40] = lines[40][:25] + "\n"
    path.write_text("".join(lines))
    damaged = read_journal(path)
    assert damaged.skipped == 1 and damaged.hindsight()[1] == 0
    # a damaged hindsight record loses no points: that frame keeps its points, the take
    # gets no hindsight
    # (values out of range, which the corrections would index with, included)
    text = _journal(tmp_path / "d.golemtake", res).read_text()
    for old, new in (('"tr":[', '"tr":["x",'), ('"tr":[[', '"tr":[[9,'),
                     ('"tr":[[', '"tr":[[0,1,2,3],7],"_":[['),
                     ('"tr":[[', '"tr":[null,1e999],"_":[['), ('"x":[', '"fv":[5,3],"x":['),
                     ('"x":[', '"sw":[[2,3,4]],"x":['), ('"x":[[', '"x":[[1],[')):
        lines = text.splitlines(keepends=True)
        lines[40] = lines[40].replace(old, new, 1)
        assert lines[40] != text.splitlines(keepends=True)[40]
        (tmp_path / "d.golemtake").write_text("".join(lines))
        bad = read_journal(tmp_path / "d.golemtake")
        assert bad.skipped == 0 and len(bad.points) == len(res), new
        assert bad.labels[39] is None and sum(f is None for f in bad.labels) == 1, new
        got, k = bad.hindsight()
        assert k == 0 and all(a is b for a, b in zip(got, bad.points, strict=True))


@pytest.mark.bpy
def test_recover_take_bakes_the_labels_hindsight_gives(face, tmp_path, blank_addon):
    """Recover Take on that journal, interrupted (no end record): the baked take is the
    poses of the bodies hindsight gives (on a corrected frame the left wrist is where
    they put it, far from where the live labels had it), and the status says how many
    frames were corrected."""
    import bpy

    from golem_addon.body.skeleton import JOINT_INDEX
    from golem_addon.live.journal import JournalWriter, read_journal
    from golem_addon.live.timeline import resample_indices

    parts, res, _, height = face
    path = tmp_path / "face.golemtake"
    w = JournalWriter(path, "Face take", fps=FPS, **BodySettings(height=height).header())
    for r in res:
        w.append(r.body, r)
    w.sync()  # never closed: the recording was interrupted
    bodies, n = correct_labels(res)
    stage, live = BodyStage(BodySettings(height=height)), BodyStage(BodySettings(height=height))
    poses, shown = [stage(b) for b in bodies], [live(r.body) for r in res]
    hand = JOINT_INDEX["l_radiocarpal"]
    moved = [i for i, (p, q) in enumerate(zip(poses, shown, strict=True))
             if np.linalg.norm(p.joints[hand] - q.joints[hand]) > 0.1]
    assert moved
    assert bpy.ops.golem.recover_take(filepath=str(path)) == {"FINISHED"}
    s = bpy.context.scene.golem
    assert s.recording_status.endswith(summary(n)) and n > 0
    ob = s.armature
    # frame f shows the capture nearest to t0 + f / fps
    nearest = resample_indices([r.body.timestamp for r in res], FPS).tolist()
    for f in (0, nearest.index(moved[0]), nearest.index(moved[-1]), len(nearest) - 1):
        bpy.context.scene.frame_set(1 + f)
        got = np.array(ob.matrix_world @ ob.pose.bones["l_radiocarpal"].head)
        np.testing.assert_allclose(got, poses[nearest[f]].joints[hand], atol=2e-3)
        if nearest[f] in moved:
            assert np.linalg.norm(got - shown[nearest[f]].joints[hand]) > 0.09
    assert read_journal(path).recovered
