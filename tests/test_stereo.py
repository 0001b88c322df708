"""Symbolic stereo on observations derived from exact studio truth, with the 2D tracker's
errors injected on purpose (bench/stereo_views.py): triangulation by label, one-view and
lost parts, merges, the stereo-level label check, the second recovery system, the filter."""

import numpy as np
import pytest

from bench.stereo_views import ErrorModel, label_errors, make_trackers
from golem_addon.body.skeleton import part_centres
from golem_addon.studio import StudioConfig
from golem_addon.studio.calib import calibration_points
from golem_addon.studio.mocap import resolve_motion
from golem_addon.tracking.calibration import calibrate_points
from golem_addon.tracking.filter3d import BodyModel, PartFilter
from golem_addon.tracking.stereo import StereoConfig, StereoSolver
from golem_addon.tracking.types import FEET, HANDS, L_HAND, PartState, ViewObservation

TRACKED, PREDICTED, LOST = PartState.TRACKED, PartState.PREDICTED, PartState.LOST


_TRUTH = {}


def truth(motion, seconds=4.0):
    if motion not in _TRUTH:
        pm = resolve_motion(motion, StudioConfig(), seconds)
        _TRUTH[motion] = part_centres(pm.motion, pm.height), pm.height
    return _TRUTH[motion]


def run(calib, cams, motion, errors, *, feedback=True, solver=None, frames=None, edit=None):
    """Solve a motion through synthetic trackers; returns (positions, states, results)."""
    parts, height = truth(motion)
    n = len(parts) if frames is None else frames
    trk = make_trackers(cams, parts[:n], 30.0, errors)
    solver = solver or StereoSolver(calib, height=height, own_labels=not feedback)
    pos, st, results = np.full((n, 5, 3), np.nan), np.zeros((n, 5), np.int8), []
    for i in range(n):
        obs = [trk[0].track(i), trk[1].track(i)]
        if edit is not None:
            edit(i, obs)
        r = solver.solve(*obs)
        if feedback:
            for side, a, b in r.swaps:
                trk[side].swap_labels(a, b)
        pos[i], st[i] = r.body.positions, r.body.states
        results.append(r)
    return pos, st, results, trk


def test_clean_views_give_tracked_parts_within_noise(calib, cams):
    pos, st, res, _ = run(calib, cams, "wave", ErrorModel(noise_px=0.5))
    parts, _ = truth("wave")
    assert (st == TRACKED).all()
    err = np.linalg.norm(pos - parts, axis=-1)
    assert np.median(err) < 0.01 and err.max() < 0.05
    resid = np.array([r.body.residuals for r in res])
    assert 0.1 < np.median(resid) < 1.0  # 0.5 px noise per coordinate
    assert all(r.swaps == () and r.relabelled == () for r in res)
    b = res[10].body
    assert b.positions.shape == (5, 3) and b.states.dtype == np.int8 and b.index == 10
    assert b.timestamp == pytest.approx(10 / 30.0)


def test_raw_mode_reports_the_triangulation(calib, cams):
    from golem_addon.tracking.stereo import StereoConfig

    solver = StereoSolver(calib, StereoConfig(smooth=False))
    pos, st, res, _ = run(calib, cams, "side_steps", ErrorModel(noise_px=0.0), solver=solver,
                          frames=40)
    parts, _ = truth("side_steps")
    assert np.abs(pos - parts[:40]).max() < 1e-6  # exact pixels, exact cameras: exact 3D
    assert np.allclose([r.raw for r in res], pos)


def test_part_seen_in_one_view_is_predicted_not_triangulated(calib, cams):
    """l_hand lost in the left view for 10 frames; its stale centroid there is garbage."""
    def garbage(i, obs):
        if 50 <= i < 60:
            obs[0].centroids[L_HAND] = (5.0, 5.0)  # a stale, wrong centroid ...
            obs[0].states[L_HAND] = LOST  # ... that the tracker itself marks lost
    pos, st, res, _ = run(calib, cams, "wave", ErrorModel(noise_px=0.5), frames=80,
                          edit=garbage)
    parts, _ = truth("wave")
    assert (st[50:60, L_HAND] == PREDICTED).all()
    assert np.isnan([r.body.residuals[L_HAND] for r in res[50:60]]).all()
    err = np.linalg.norm(pos[50:60, L_HAND] - parts[50:60, L_HAND], axis=-1)
    assert err.max() < 0.06  # kept on the right view's ray, near its prediction
    assert (st[61:, L_HAND] == TRACKED).all()
    assert max(r.confidence[L_HAND] for r in res[50:60]) < min(r.confidence[L_HAND]
                                                                 for r in res[30:50])


def test_long_gap_makes_a_part_lost_then_it_comes_back(calib, cams):
    drops = [(40, 0, L_HAND, 30), (40, 1, L_HAND, 30)]  # gone from both views for 1 s
    pos, st, _, _ = run(calib, cams, "side_steps", ErrorModel(noise_px=0.5, drops=drops),
                        frames=100)
    parts, _ = truth("side_steps")
    gap = st[40:70, L_HAND]
    assert (gap[:10] == PREDICTED).all() and (gap[-10:] == LOST).all()
    assert np.isnan(pos[60:70, L_HAND]).all()
    assert (st[70:, L_HAND] == TRACKED).all()
    assert np.linalg.norm(pos[75:, L_HAND] - parts[75:100, L_HAND], axis=-1).max() < 0.03


def test_merged_regions_are_predicted_with_lower_confidence(calib, cams):
    pos, st, res, _ = run(calib, cams, "hand_face", ErrorModel(noise_px=0.5, merge=True))
    parts, _ = truth("hand_face")
    conf = np.array([r.confidence for r in res])
    pred = st == PREDICTED
    assert pred.any() and (st != LOST).all()
    assert conf[pred].max() <= 0.5 < conf[st == TRACKED].min()
    assert np.median(np.linalg.norm(pos - parts, axis=-1)) < 0.015


def _swap_events(motion, cams, side, group, at):
    return ErrorModel(noise_px=0.5, swaps=[(at, side, group)])


@pytest.mark.parametrize("side", [0, 1])
def test_one_view_swap_of_the_hands_is_undone_at_once(calib, cams, side):
    """Waving: the hands are at different heights, so the swapped pairs' residual is huge."""
    pos, _, res, trk = run(calib, cams, "wave", _swap_events("wave", cams, side, "hands", 60))
    parts, _ = truth("wave")
    fixed = [i for i, r in enumerate(res) if r.swaps]
    assert fixed == [60] and res[60].swaps == ((side, *HANDS),)
    assert res[60].relabelled == ()
    assert not label_errors(pos, parts).any()
    assert (trk[side].perm == np.arange(5)).all()  # the tracker was told


@pytest.mark.parametrize("follow, merges", [(True, "synthetic"), (True, "tracker2d"),
                                            (False, "synthetic"), (False, "tracker2d")])
def test_hands_exchanged_coming_out_of_a_merge_at_one_height_are_put_back(calib, cams,
                                                                        follow, merges):
    """Crossing at one height, the hands merge in the left view (frames 28-30, while the
    right view sees them apart) and its tracker lets them out exchanged. The exchanged
    pairs triangulate as well as the right ones (same height, same epipolar line) and their
    "ghost" points are plausible, so only continuity can tell: the hypotheses' tracks
    follow the hands through the merge on the right view's rays, and on the first clean
    frame the ghosts leave the merge elsewhere than the hands were heading. The labels
    are put back on that frame. Without that (``follow_merged`` off) the tracks coast
    through the merge, and the ghosts, drawn as hands, stay for 40 frames. The same holds
    whether the merged hands come TRACKED (the synthetic views) or PREDICTED (as
    ``Tracker2D`` reports a shared region's parts)."""
    parts, height = truth("hands_cross")
    config = StereoConfig(follow_merged=(follow, False))
    solver = StereoSolver(calib, config, height=height)
    pos, _, res, trk = run(calib, cams, "hands_cross",
                           ErrorModel(noise_px=0.5, merge=True, swaps=[(30, 0, "hands")],
                                      tracker2d_merges=merges == "tracker2d"),
                           solver=solver)
    fixed = [i for i, r in enumerate(res) if r.swaps]
    err = np.linalg.norm(pos[:, HANDS] - parts[:, HANDS], axis=-1)
    if follow:
        assert fixed == [31] and res[31].swaps == ((0, *HANDS),)
        assert not label_errors(pos, parts).any() and err[31:].max() < 0.06
        assert (trk[0].perm == np.arange(5)).all()
    else:
        assert fixed and fixed[0] > 60 and err[31:].max() > 0.3


def test_a_step_started_inside_a_merge_exchanges_no_labels(calib, cams):
    """mocap_07_01 as the studio renders it (reference pose, transition, walk): the feet
    merge in the left view for two frames (35-36) just as the performer pushes off. Both
    feet were planted, so their label hypotheses' tracks expect a stance foot to stay put
    (``planted_accel``); at 1 m/s^2 the feet's 9 cm of motion through the merge looked
    like a jump of the given labels, the left view's were exchanged (frame 37), and nine
    frames later the stride, read against a heading still turning, made the second
    recovery system exchange both views: the whole walk had its feet swapped."""
    config = StudioConfig()
    pm = resolve_motion("mocap_07_01", config, None)
    joints = np.concatenate([np.repeat(pm.reference[None], int(config.reference_frames), 0),
                             pm.transition, pm.motion])
    parts = part_centres(joints, pm.height)
    trk = make_trackers(cams, parts, 30.0, ErrorModel(noise_px=0.5, merge=True, seed=6,
                                                      tracker2d_merges=True, merged_px=2.0))
    solver = StereoSolver(calib, height=pm.height)
    pos, merged, events = np.full(parts.shape, np.nan), [], []
    for i in range(len(parts)):
        obs = trk[0].track(i), trk[1].track(i)
        merged.append(obs[0].merged[list(FEET)].tolist())
        r = solver.solve(*obs)
        for side, a, b in r.swaps:
            trk[side].swap_labels(a, b)
        pos[i], events = r.body.positions, events + r.events
    assert merged[35] == merged[36] == [0, 0] and merged[34] == merged[37] == [-1, -1]
    assert not any(e.startswith("feet") for e in events)
    # (label_errors passes a lost part: the feet must also be there, on the truth)
    assert not label_errors(pos, parts).any() and np.isfinite(pos).all()
    assert np.linalg.norm(pos[:, FEET] - parts[:, FEET], axis=-1).max() < 0.1


@pytest.mark.parametrize("both", [False, True])
def test_hands_leaving_a_merge_exchanged_while_the_other_view_merges_them_are_put_back(
        calib, cams, both):
    """Crossing, the hands merge in the right view (frames 85-89) and in the left (88-92).
    The right view's tracker lets them out exchanged on frame 90, while the left view still
    merges them: the label check needs both views clean, but the right view's labels are
    told apart alone (the hypotheses' tracks followed the hands on its rays; the left
    view's merged region pairs with either hand), and are put back on that frame, not when
    the left view is clean again. If the left view lets them out exchanged too (``both``:
    a pass, not a bounce, in both views), its labels are put back when it does."""
    parts, height = truth("hands_cross")
    swaps = [(90, 1, "hands")] + ([(93, 0, "hands")] if both else [])
    merged = {}

    def edit(i, obs):
        merged[i] = [o.merged[list(HANDS)].tolist() for o in obs]

    pos, _, res, trk = run(calib, cams, "hands_cross",
                           ErrorModel(noise_px=0.5, merge=True, swaps=swaps), edit=edit)
    assert merged[90][0][0] == merged[90][0][1] >= 0 and merged[90][1] == [-1, -1]
    fixed = [i for i, r in enumerate(res) if r.swaps]
    assert fixed == ([90, 93] if both else [90])
    assert res[90].swaps == ((1, *HANDS),) and res[90].events == ["hands: swap_right"]
    if both:
        assert res[93].swaps == ((0, *HANDS),)
    assert not label_errors(pos, parts).any()
    assert (trk[0].perm == np.arange(5)).all() and (trk[1].perm == np.arange(5)).all()


def test_a_coarse_calibration_waits_for_persistence_to_exchange_the_feet(cams):
    """The case above with a calibration fitted to pixels 2 px off (RMS over 1 px): its
    rays, hence the floor points, are not good to the few mm a crossing at once needs
    (the affine model's err by several cm and exchanged right feet on turn), so the
    labels are put back after ``one_view_frames`` frames, not on the first."""
    X = calibration_points()
    rng = np.random.default_rng(0)
    uv = [cam.project(X) + rng.normal(0.0, 2.0, (len(X), 2)) for cam in cams]
    coarse = calibrate_points(X, uv[0], uv[1], (cams[0].size, cams[1].size))
    assert min(coarse.rms) > 1.0
    parts, height = truth("wave")
    solver = StereoSolver(coarse, StereoConfig(merge_anchor_frames=0), height=height)
    _, _, res, trk = run(coarse, cams, "wave", ErrorModel(noise_px=0.5, swaps=[(55, 0, "feet")]),
                         frames=90, edit=_merge_feet_both(40, 55, 70), solver=solver)
    assert [i for i, r in enumerate(res) if r.swaps] == [59]
    assert res[59].events == ["feet: swap_left (one view, floor)"]
    assert (trk[0].perm == np.arange(5)).all()


def test_one_view_swap_of_the_feet_is_undone(calib, cams):
    pos, _, res, _ = run(calib, cams, "walk_depth", _swap_events("walk_depth", cams, 0,
                                                                   "feet", 80))
    parts, _ = truth("walk_depth")
    assert any(r.swaps == ((0, *FEET),) for r in res[80:86])
    assert label_errors(pos, parts).sum() <= 3


def _merge_feet(side, start):
    """An ``edit`` for ``run``: from frame ``start`` on, view ``side`` sees the feet as one
    merged region (both at its centroid, predicted by the 2D tracker)."""
    def edit(i, obs):
        if i >= start:
            o = obs[side]
            o.centroids[list(FEET)] = o.centroids[list(FEET)].mean(axis=0)
            o.states[list(FEET)] = PREDICTED
            o.merged[list(FEET)] = 0
    return edit


@pytest.mark.parametrize("swapped, feedback, anchor", [
    (True, True, True), (False, True, True), (True, False, True),
    (True, True, False), (False, True, False), (True, False, False)])
def test_feet_exchanged_in_the_only_clean_view_are_put_back(calib, cams, swapped, feedback,
                                                            anchor):
    """The feet merged in the right view from frame 40 (the label check needs both views)
    and, if ``swapped``, exchanged by the left view's tracker at the same time. The
    performer stands (waving): both feet are planted, each one's track now lies on the
    other foot's left ray, so the left view's labels are exchanged back on that frame and
    the 3D feet never leave their sides. With that evidence off (``anchor``), the left
    rays' floor points put the left foot on the performer's right, and after
    ``one_view_frames`` frames the labels are exchanged back and the 3D tracks with them.
    With the labels right nothing is exchanged. A tracker that cannot be told
    (``feedback`` off) stays exchanged: the solver keeps the exchange."""
    err = ErrorModel(noise_px=0.5, swaps=[(40, 0, "feet")] if swapped else [])
    parts, height = truth("wave")
    config = StereoConfig() if anchor else StereoConfig(anchor_near=0.0)
    solver = StereoSolver(calib, config, height=height, own_labels=not feedback)
    pos, _, res, trk = run(calib, cams, "wave", err, frames=90, edit=_merge_feet(1, 40),
                           feedback=feedback, solver=solver)
    fixed = [i for i, r in enumerate(res) if r.swaps]
    bad = label_errors(pos, parts[:90])
    if not swapped:
        assert fixed == [] and not bad.any()
        return
    if anchor:
        assert fixed == [40] and res[40].events == ["feet: swap_left (one view, planted)"]
        assert not bad.any()
    else:
        k = config.one_view_frames
        assert fixed == [40 + k - 1]
        assert res[fixed[0]].events == ["feet: swap_left (one view, floor)"]
        assert not bad[:40].any() and not bad[fixed[0] + 1:].any()
    assert res[fixed[0]].swaps == ((0, *FEET),)
    assert (trk[0].perm == np.arange(5)).all() == feedback  # told, or not


def _merge_feet_both(start, left_stop, right_stop):
    """An ``edit``: the feet merged in both views from frame ``start`` (as ``_merge_feet``)
    until ``left_stop`` in the left view and ``right_stop`` in the right."""
    def edit(i, obs):
        for o, stop in zip(obs, (left_stop, right_stop), strict=True):
            if start <= i < stop:
                o.centroids[list(FEET)] = o.centroids[list(FEET)].mean(axis=0)
                o.states[list(FEET)] = PREDICTED
                o.merged[list(FEET)] = 0
    return edit


@pytest.mark.parametrize("anchors, strong, fixed_at, event", [
    (3, 0.1, 55, "planted"), (0, 0.1, 55, "floor"), (0, 0.0, 59, "floor")])
def test_feet_leaving_a_merge_in_both_views_exchanged_are_put_back(calib, cams, anchors,
                                                                  strong, fixed_at, event):
    """The performer stands (waving); the feet merge in both views from frame 40 (their 3D
    tracks drift with the merged regions), the left view sees them apart again from frame
    55, exchanged, while the right view merges them until 70. Where the planted feet were
    when the merge began lies on each other's left rays: the labels are put back on frame
    55. Without that evidence (``merge_anchor_frames`` 0), the left rays' floor points
    cross the performer's left-right axis by far right after the left view's merge, which
    also puts them back at once; without that either (``one_view_strong`` 0), after
    ``one_view_frames`` frames."""
    parts, height = truth("wave")
    config = StereoConfig(merge_anchor_frames=anchors, one_view_strong=strong)
    solver = StereoSolver(calib, config, height=height)
    pos, _, res, trk = run(calib, cams, "wave", ErrorModel(noise_px=0.5,
                                                           swaps=[(55, 0, "feet")]),
                           frames=90, edit=_merge_feet_both(40, 55, 70), solver=solver)
    fixed = [i for i, r in enumerate(res) if r.swaps]
    assert fixed == [fixed_at] and res[fixed_at].swaps == ((0, *FEET),)
    assert res[fixed_at].events == [f"feet: swap_left (one view, {event})"]
    bad = label_errors(pos, parts[:90])
    assert not bad[:55].any() and not bad[fixed_at + 1:].any()
    assert bad[55:fixed_at].any() == (fixed_at > 55)
    assert (trk[0].perm == np.arange(5)).all()


def test_no_floor_evidence_while_a_foot_counts_as_lifted(calib, cams):
    """The floor-point case above, with every foot track counting as lifted (the lifted
    height set below the floor): a lifted foot's floor point lies off along its ray, so no
    frame is evidence and the feet stay exchanged."""
    err = ErrorModel(noise_px=0.5, swaps=[(40, 0, "feet")])
    parts, height = truth("wave")
    config = StereoConfig(anchor_near=0.0, one_view_lifted=-1.0)
    solver = StereoSolver(calib, config, height=height)
    pos, _, res, _ = run(calib, cams, "wave", err, frames=90, edit=_merge_feet(1, 40),
                         solver=solver)
    assert not any(r.swaps for r in res)
    assert label_errors(pos, parts[:90])[45:].all()


@pytest.mark.parametrize("motion, group", [("side_steps", "feet"), ("wave", "hands")])
def test_consistent_swap_in_both_views_is_undone(calib, cams, motion, group):
    """Both trackers start with the pair exchanged: the 3D is self-consistent (residuals and,
    once the tracks follow it, continuity cannot tell), but a left foot on the right, or
    the hands hanging on the wrong sides, is implausible: the labels are exchanged in both
    trackers, at once when the implausibility is gross, else by the second system."""
    err = ErrorModel(noise_px=0.5, swaps=[(0, 0, group), (0, 1, group)])
    pos, _, res, trk = run(calib, cams, motion, err, frames=60)
    parts, _ = truth(motion)
    bad = label_errors(pos, parts[:60])
    fixed = [i for i, r in enumerate(res) if r.swaps]
    pair = HANDS if group == "hands" else FEET
    assert len(fixed) == 1 and fixed[0] <= 12
    assert set(res[fixed[0]].swaps) == {(0, *pair), (1, *pair)}
    assert not bad[fixed[0]:].any() and bad[:fixed[0]].all()
    assert all((t.perm == np.arange(5)).all() for t in trk)


def test_second_system_relabels_after_persisting_implausibility(calib, cams):
    """Feet exchanged in both views from the start: only mildly implausible per frame (17 cm
    the wrong way round), so it takes a few frames of implausibility, adding up in the label
    hypotheses' costs, to relabel (once, in both views)."""
    err = ErrorModel(noise_px=0.5, swaps=[(0, 0, "feet"), (0, 1, "feet")])
    _, _, res, _ = run(calib, cams, "side_steps", err, frames=30)
    relabel = [i for i, r in enumerate(res) if r.relabelled]
    assert len(relabel) == 1 and 1 <= relabel[0] <= 6
    assert res[relabel[0]].relabelled == ("feet",)
    assert set(res[relabel[0]].swaps) == {(0, *FEET), (1, *FEET)}


def test_trackers_that_cannot_be_told_get_corrected_by_the_solver(calib, cams):
    pos, _, res, trk = run(calib, cams, "wave", _swap_events("wave", cams, 1, "hands", 60),
                           feedback=False)
    parts, _ = truth("wave")
    assert res[60].swaps == ((1, *HANDS),)
    assert not label_errors(pos, parts).any()
    assert not (trk[1].perm == np.arange(5)).all()  # the tracker itself stays wrong


def test_affine_model_through_the_solver(cams):
    """Calibrated over the performer's working volume, the paper's model stays within a few
    centimetres for a performer standing in place (its error grows with the volume)."""
    parts, height = truth("hands_cross")
    lo, hi = np.nanmin(parts.reshape(-1, 3), 0) - 0.1, np.nanmax(parts.reshape(-1, 3), 0) + 0.1
    g = np.stack(np.meshgrid(*[np.linspace(lo[k], hi[k], 3) for k in range(3)],
                             indexing="ij"), -1).reshape(-1, 3)
    affine = calibrate_points(g, cams[0].project(g), cams[1].project(g),
                              (cams[0].size, cams[1].size), model="affine")
    pos, st, _, _ = run(affine, cams, "hands_cross", ErrorModel(noise_px=0.5))
    assert (st == TRACKED).mean() > 0.95  # residuals widened by the model's own RMS
    err = np.median(np.linalg.norm(pos - parts, axis=-1))
    # the model's own error: the exact pixels of the truth, triangulated by the model
    flat = parts.reshape(-1, 3)
    own = np.median(np.linalg.norm(affine.triangulate(cams[0].project(flat),
                                                      cams[1].project(flat))[0] - flat, axis=1))
    assert 0.02 < own < 0.06  # the paper's model error (the projective model's is nil)
    assert err < own + 0.01  # noise, labels and filtering add under a centimetre to it


def test_filter_extrapolates_constant_velocity_and_expires():
    f = PartFilter()
    v = np.array([[1.0, 0.5, 0.0]] * 5)
    for k in range(30):
        f.predict(f.step_dt(k / 30))
        f.update(v * k / 30, np.full(5, 0.001), np.ones(5, bool))
    for k in range(30, 33):  # three frames with no measurement
        f.predict(f.step_dt(k / 30))
    assert np.abs(f.x - v * 32 / 30).max() < 0.002
    assert not f.expire().any()
    for k in range(33, 50):
        f.predict(f.step_dt(k / 30))
    assert f.expire().all() and np.isnan(f.x).all()


def test_body_model_judges_reach_height_and_sides():
    body = BodyModel(1.75)
    head = np.array([0.0, 0.0, 1.64])
    X = np.zeros((9, 3))
    X[1:5] = [[0.2, 0, 0.8], [-0.2, 0, 0.8], [0.1, 0, 0.05], [-0.1, 0, 0.05]]  # standing
    X[5:9] = X[[2, 1, 4, 3]]  # cross rows (same points, exchanged)
    ok = body.cost_groups(head, X)
    assert ok[0, 0] == 0 and ok[1, 0] == 0
    assert ok[1, 3] > 4  # feet exchanged: a left foot on the right
    X[1] = [1.5, 0, 1.4]  # a hand 1.5 m from the shoulders: beyond an arm's length
    assert body.cost_groups(head, X)[0, 0] > 100
    X[1] = [0.2, 0, 0.8]
    X[3] = [0.1, 0, 1.2]  # a foot 15 cm above the hips (and their tolerance)
    assert body.cost_groups(head, X)[1, 0] > 4  # the solver's "implausible" level


def test_a_heading_from_hands_far_apart_leaves_less_slack_to_crossed_feet():
    """Feet exchanged, 16 cm the wrong way round with 5 cm of fore-aft span: with the
    heading resting on the feet alone (the stride slack is for its errors) that is
    barely implausible; once the hands, 90 cm apart, have voted for the same heading for
    a second, the slack shrinks and the same feet are clearly implausible."""
    body = BodyModel(1.75)
    head = np.array([0.0, 0.0, 1.64])
    standing = [np.array([0.08, 0.0, 0.04]), np.array([-0.08, 0.0, 0.04])]
    hands = (np.array([0.45, 0.0, 1.0]), np.array([-0.45, 0.0, 1.0]))
    X = np.zeros((9, 3))
    X[1:5] = [hands[0], hands[1], [0.08, 0.0, 0.04], [-0.08, 0.05, 0.04]]
    X[5:9] = X[[2, 1, 4, 3]]
    for _ in range(30):
        body.observe_body(1 / 30, feet=standing)
    unsure = body.cost_groups(head, X)[1]
    for _ in range(30):
        body.observe_body(1 / 30, hands=hands, feet=standing)
    sure = body.cost_groups(head, X)[1]
    assert body.lateral[0] > 0.999  # the same heading both times
    assert unsure[0] == 0 and sure[0] == 0  # the feet as they are: plausible either way
    assert unsure[3] < 1.0 < 2.0 < sure[3]  # exchanged: barely, then clearly implausible


def test_observation_with_nothing_found_loses_nothing_else(calib):
    solver = StereoSolver(calib)
    empty = ViewObservation(index=0, timestamp=0.0, size=(640, 480))
    r = solver.solve(empty, empty)
    assert (r.body.states == LOST).all() and np.isnan(r.body.positions).all()


def test_filter_one_pass_common_frame_equals_predict_and_update():
    """predict_fuse_all (the solver's common frame in plain floats) gives the numbers of
    predict + update, and leaves the state alone when a measurement is outside its gate."""
    rng = np.random.default_rng(3)
    a, b = PartFilter(), PartFilter()
    z0 = rng.normal(size=(5, 3))
    for f in (a, b):
        f.predict(f.step_dt(0.0))
        f.update(z0, np.full(5, 0.012), np.ones(5, bool))
    r2, g2, gmin2 = 0.012**2, 25.0, 0.15**2
    for k in range(1, 20):
        z = z0 + 0.01 * k + rng.normal(scale=0.003, size=(5, 3))
        dt = a.step_dt(k / 30)
        b.step_dt(k / 30)
        assert a.predict_fuse_all(z, dt, r2, g2, gmin2)
        b.predict(dt)
        b.update(z, np.full(5, 0.012), np.ones(5, bool))
        for name in ("x", "v", "pxx", "pxv", "pvv", "gap", "coast"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    before = [a._xv.copy(), a._p.copy()]
    far = a.x + 1.0  # 1.7 m from the prediction: gated
    assert not a.predict_fuse_all(far, 1 / 30, r2, g2, gmin2)
    np.testing.assert_array_equal(a._xv, before[0])
    np.testing.assert_array_equal(a._p, before[1])


def test_closed_form_triangulation_matches_a_linear_algebra_reference(calib, cams):
    """triangulate_pairs (normal equations solved by the adjugate) against the DLT and one
    Gauss-Newton step solved with numpy.linalg, NaN pairs included."""
    rng = np.random.default_rng(4)
    X = rng.uniform([-1.0, -1.0, 0.05], [1.0, 1.0, 1.9], size=(40, 3))
    uv = np.stack([cams[0].project(X), cams[1].project(X)], axis=1)
    uv += rng.normal(scale=1.0, size=uv.shape)
    uv[[3, 17]] = np.nan
    got, res = calib.triangulate_pairs(uv)
    P = np.stack([c.P for c in calib.cameras])
    for i in range(len(uv)):
        if np.isnan(uv[i]).any():
            assert np.isnan(got[i]).all() and np.isnan(res[i])
            continue
        A = (uv[i][..., None] * P[:, 2:3] - P[:, :2]).reshape(4, 4)
        x = np.linalg.lstsq(A[:, :3], -A[:, 3], rcond=None)[0]
        h = P[:, :, :3] @ x + P[:, :, 3]
        proj = h[:, :2] / h[:, 2:]
        J = ((P[:, :2, :3] - proj[..., None] * P[:, 2:3, :3]) / h[:, 2:, None]).reshape(4, 3)
        x = x - np.linalg.lstsq(J, (proj - uv[i]).ravel(), rcond=None)[0]
        h = P[:, :, :3] @ x + P[:, :, 3]
        e = h[:, :2] / h[:, 2:] - uv[i]
        np.testing.assert_allclose(got[i], x, atol=1e-9)
        np.testing.assert_allclose(res[i], np.sqrt(0.5 * (e * e).sum()), atol=1e-9)


def test_filter_update_on_floats_equals_the_array_kalman_update():
    """PartFilter.update (plain floats) gives update_all's numbers (whole arrays) when
    every track is measured, and for a partial mask the masked tracks' Kalman update, new
    tracks started at their measurement, the others untouched; lists and arrays alike."""
    rng = np.random.default_rng(7)

    def filt():
        f = PartFilter()
        f.predict(f.step_dt(0.0))
        f.update(rng.normal(size=(5, 3)), np.full(5, 0.012), np.ones(5, bool))
        for k in range(1, 4):
            f.predict(f.step_dt(k / 30))
        return f

    a = filt()
    b, c = PartFilter(), PartFilter()
    for f in (b, c):
        f._xv, f._p, f._gc, f.alive = a._xv.copy(), a._p.copy(), a._gc.copy(), a.alive.copy()
    z = a.x + rng.normal(scale=0.01, size=(5, 3))
    sigma = np.full(5, 0.012)
    b.update(z, sigma, np.ones(5, bool))
    c.update_all(z, sigma * sigma, z - c.x)
    for name in ("x", "v", "pxx", "pxv", "pvv", "gap", "coast"):
        np.testing.assert_array_equal(getattr(b, name), getattr(c, name), err_msg=name)

    # partial: part 0 unmeasured, part 1 dead (a new track), parts 2-4 fused, 3 by one view
    d = filt()
    d.alive[1] = False
    d.x[1] = np.nan
    mask = np.array([False, True, True, True, True])
    full = np.array([False, True, True, False, True])
    sigma = np.array([0.012, 0.05, 0.012, 0.05, 0.08])
    ref = {n: getattr(d, n).copy() for n in ("x", "v", "pxx", "pxv", "pvv", "gap", "coast")}
    r2 = sigma * sigma
    kx, kv = ref["pxx"] / (ref["pxx"] + r2), ref["pxv"] / (ref["pxx"] + r2)
    y = z - ref["x"]
    for i in (2, 3, 4):
        ref["x"][i] += kx[i] * y[i]
        ref["v"][i] += kv[i] * y[i]
        ref["pvv"][i] -= kv[i] * ref["pxv"][i]
        ref["pxx"][i] *= 1 - kx[i]
        ref["pxv"][i] *= 1 - kx[i]
    ref["x"][1], ref["v"][1] = z[1], 0.0
    ref["pxx"][1], ref["pxv"][1], ref["pvv"][1] = r2[1], 0.0, 1.0
    ref["gap"][mask] = 0.0
    ref["coast"][full] = 0.0
    e = PartFilter()
    e._xv, e._p, e._gc, e.alive = d._xv.copy(), d._p.copy(), d._gc.copy(), d.alive.copy()
    d.update(z, sigma, mask, full)
    e.update(z.tolist(), sigma.tolist(), mask.tolist(), full.tolist())
    for f in (d, e):
        assert f.alive.all()
        for name, want in ref.items():
            np.testing.assert_array_equal(getattr(f, name), want, err_msg=name)


@pytest.mark.parametrize("margin", [0.0, StereoConfig().mirror_margin])
def test_a_near_tie_of_a_labelling_and_its_mirror_holds_the_hands(calib, cams, margin):
    """mocap_143_33 under the label benchmark's errors (seed 2, merged parts at their own
    estimates): the hands rest on the face, and the left view's tracker lets them out
    exchanged. On the first frame the label check can judge, exchanging the left view's
    labels and exchanging the right view's both beat the given ones by far, but beat each
    other by under a unit: they pair the same points, only their names differ. Adopting
    the better one at once (no mirror margin) took the right view: the hands came out
    exchanged in 3D, until the second recovery system relabelled them two frames later.
    With the margin the tracks hold one frame, and the left view's labels are exchanged
    when continuity has told the two apart."""
    from bench.bench_stereo import _truth, label_trackers

    parts, height, m0 = _truth("mocap_143_33", None, StudioConfig())
    n = len(parts)
    trk = label_trackers(cams, parts, m0, seed=2, merged_px=2.0)
    solver = StereoSolver(calib, StereoConfig(mirror_margin=margin), height=height)
    pos, events = np.full(parts.shape, np.nan), []
    states = np.zeros((n, 5), np.int8)
    for i in range(n):
        r = solver.solve(trk[0].track(i), trk[1].track(i))
        for side, a, b in r.swaps:
            trk[side].swap_labels(a, b)
        pos[i], states[i] = r.body.positions, r.body.states
        events += [(i, e) for e in r.events]
    assert (75, "swap hands") in trk[0].injected and not trk[1].injected
    bad = np.flatnonzero(label_errors(pos, parts)).tolist()
    if margin == 0.0:
        assert events == [(87, "hands: swap_right"), (89, "hands: swap_both (relabelled)")]
        assert bad == [87, 88]
    else:
        assert events == [(88, "hands: swap_left")]
        assert bad == [] and (states[87, list(HANDS)] == PREDICTED).all()


def test_a_foot_planted_now_on_its_own_ray_vetoes_the_merges_stale_anchor(calib, cams):
    """turn under the label benchmark's errors (seed 5, merged parts at their own
    estimates): the feet merge in both views at frame 286, where the left foot's anchor
    is where it stood before (the merge's anchors); it then lifts and moves 12 cm. When
    the right view sees the feet apart again (288), the right foot is planted and its
    track lies on its own right ray, while the stale anchor lies on the right foot's ray.
    The anchor used to exchange the right view's labels on frame 289 (a false exchange:
    the feet stayed swapped in 3D on frames 292-296, until the floor test put them back);
    the planted foot's fresher evidence now vetoes it."""
    from bench.bench_stereo import _truth, label_trackers

    parts, height, m0 = _truth("turn", 20.0, StudioConfig())
    n = 300
    trk = label_trackers(cams, parts, m0, seed=5, merged_px=2.0)
    solver = StereoSolver(calib, height=height)
    pos, events = np.full((n, 5, 3), np.nan), []
    for i in range(n):
        r = solver.solve(trk[0].track(i), trk[1].track(i))
        for side, a, b in r.swaps:
            trk[side].swap_labels(a, b)
        pos[i] = r.body.positions
        events += [(i, e) for e in r.events]
    assert not [e for e in trk[0].injected + trk[1].injected if 275 <= e[0] < n]
    assert not [e for e in events if 275 <= e[0] < n]
    assert not label_errors(pos[275:], parts[275:n]).any()


@pytest.mark.parametrize("frames", [0, 1, 3])
def test_a_mirror_tie_holds_the_labels_for_at_most_mirror_frames(calib, frames):
    """Exchanging the right view's labels beats the given labels by far and exchanging
    the left view's by under the margin: the tie holds the labels for ``mirror_frames``
    frames, then the better one is adopted (held for good, the tracks coast away: 95 cm
    off in ten frames on the sample take). A clear winner is adopted at once."""
    solver = StereoSolver(calib, StereoConfig(mirror_frames=frames))
    costs = {"tie": [12.0, 0.5, 0.0, 30.0], "clear": [12.0, 5.0, 0.0, 30.0]}
    state = {"now": "tie"}

    def step(pts, emission, switch, live, dt):
        solver.labels._cost_list = [list(costs[state["now"]]), [0.0] * 4]
        return solver.labels._cost_list

    solver._scores = lambda X, res, head: ([[0.0] * 4, [0.0] * 4], None, None)
    solver.labels.step = step
    args = (np.zeros((9, 3)), np.zeros(9), None, (True, True), (True, True), None, 1 / 30)
    got = [solver._check(*args) for _ in range(frames + 1)]
    assert [c[0] for c, _ in got] == [0] * frames + [2]
    assert all(held[0] for _, held in got[:frames])
    state["now"] = "clear"
    assert solver._check(*args)[0] == [2, 0]  # (renamed: 2 again beats the given labels)
