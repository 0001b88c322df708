"""``golem calibrate`` and ``golem track`` on a short studio take, run through ``main``:
real videos written and read back, the pipeline with the real 2D tracker, positions.csv
and joints.csv checked against the studio's truth, the .blend/FBX/BVH exports, and every
bad-input refusal with its message."""

import json

import bvh
import numpy as np
import pytest

from bench.stereo_views import label_errors
from golem_addon.body.skeleton import JOINTS
from golem_addon.cli import main
from golem_addon.studio import StudioConfig, render_take, write_take
from golem_addon.takefiles import read_joints, read_positions
from golem_addon.tracking.calibration import load_calibration
from golem_addon.tracking.types import PARTS, PartState


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    d = tmp_path_factory.mktemp("take")
    tk = render_take("wave", 1.5, StudioConfig())
    paths = write_take(tk, d)
    return tk, paths, d


@pytest.fixture(scope="module")
def calib_file(take):
    _, paths, d = take
    out = d / "calib.json"
    assert main(["calibrate", "points", str(paths["calib_points"]), "-o", str(out)]) == 0
    return out


def _track(take, calib_file, out, *extra):
    _, paths, _ = take
    return main(["track", str(paths["left"]), str(paths["right"]), "--calib", str(calib_file),
                 "-o", str(out), *extra])


def test_calibrate_points_writes_a_valid_file(take, calib_file, capsys):
    calib = load_calibration(calib_file, sizes=((640, 480), (640, 480)))
    assert calib.model == "projective" and max(calib.rms) < 1e-3
    assert calib.method["source"] == "points" and calib.method["n_points"] == 18
    _, paths, d = take
    aff = d / "aff.json"
    assert main(["calibrate", "points", str(paths["calib_points"]), "-o", str(aff),
                 "--model", "affine"]) == 0
    err = capsys.readouterr().err
    assert "warning: left camera: reprojection RMS is" in err  # the affine model, globally
    assert load_calibration(aff).model == "affine"


def test_track_writes_positions_that_match_the_truth(take, calib_file, tmp_path, capsys):
    tk, _, _ = take
    exports = {k: tmp_path / "exp" / f"take.{k}" for k in ("blend", "fbx", "bvh")}
    assert _track(take, calib_file, tmp_path, "--background", "0:20", "--reference",
                  "20:50", *[a for k, v in exports.items() for a in (f"--{k}", str(v))]) == 0
    out = capsys.readouterr()
    assert "tracked" in out.out and "pairs/s" in out.out
    # the height measured in the reference pose (head and feet) is the performer's
    measured = float(out.out.split("performer height ")[1].split(" m")[0])
    assert abs(measured - tk.height) < 0.03 and "warning" not in out.err
    # joints.csv: the solved H-Anim joints for the same frames, near the truth joints
    jframes, joints = read_joints(tmp_path / "joints.csv")
    assert jframes.tolist() == list(range(50, len(tk)))
    jerr = np.linalg.norm(joints - tk.truth.joints[jframes], axis=-1)
    assert np.isfinite(joints).all() and jerr.mean() < 0.06
    # the exports: Blender's BVH read back by an independent parser, FBX and .blend written
    mocap = bvh.Bvh(exports["bvh"].read_text())
    assert mocap.nframes == len(jframes)
    assert sorted(mocap.get_joints_names()) == sorted(JOINTS)
    assert exports["fbx"].stat().st_size > 10_000 and exports["blend"].stat().st_size > 10_000
    assert all(str(p) in out.out for p in exports.values())
    csv = tmp_path / "positions.csv"
    assert csv.read_text().splitlines()[0] == "frame,part,x,y,z,state"  # the form
    frames, pos, states = read_positions(csv)
    assert frames.tolist() == list(range(50, len(tk)))  # every frame after the reference
    rows = csv.read_text().splitlines()[1:6]
    assert [r.split(",")[1] for r in rows] == list(PARTS)
    m0 = tk.ranges["motion"][0]
    keep = frames >= m0
    err = np.linalg.norm(pos[keep] - tk.truth.parts[frames[keep]], axis=-1)
    # bench_stereo's end-to-end table on this take: 0.6 cm median (measured here: 0.61 cm
    # median, 1.8 cm at the 95th percentile), within the 2 cm target of the projective
    # model at constant depth; no frame with left and right exchanged
    assert np.nanmedian(err) < 0.012
    assert np.nanpercentile(err, 95) < 0.035
    assert not label_errors(pos[keep], tk.truth.parts[frames[keep]]).any()
    assert (states[keep] == PartState.LOST).mean() < 0.02
    lost = states == PartState.LOST
    assert np.isnan(pos[lost]).all() and np.isfinite(pos[~lost]).all()


def test_track_finds_the_ranges_itself(take, calib_file, tmp_path, capsys):
    assert _track(take, calib_file, tmp_path, "--stop", "70") == 0
    msg = capsys.readouterr().out
    # found where the take has them (the background ends two frames early: a first sliver
    # of the performer may go unseen)
    assert "after background 0:18 and reference 2" in msg
    frames, pos, _ = read_positions(tmp_path / "positions.csv")
    ref_end = int(msg.split("reference ")[1].split(":")[1].split(";")[0].split(")")[0])
    assert frames[0] == ref_end and 40 <= ref_end <= 55 and frames[-1] == 69


@pytest.mark.parametrize("extra, message", [
    (["--background", "10:5", "--reference", "20:50"],
     "--background 10:5: the frame range 10:5 is not valid"),
    (["--background", "0:20", "--reference", "20:999"],
     "--reference 20:999: the frame range 20:999 is not valid"),
    (["--background", "0:30", "--reference", "20:50"], "ranges overlap"),
    (["--background", "0-20", "--reference", "20:50"], "--background 0-20: cannot read"),
    (["--background", "0:20", "--reference", "20:50", "--stop", "30"],
     "--stop 30 is not after the reference range 20:50: no frame would be tracked"),
    (["--stop", "-5"], "--stop -5 is negative"),
    # the reference range found in the take (23:53), before anything is learned
    (["--stop", "40"], "--stop 40 is not after the reference range 23:53 found in the take: "
     "no frame would be tracked. Fix: give --stop above 53"),
    (["--background", "5:5", "--reference", "20:50"],
     "the --background range '5:5' is empty or open-ended"),
    (["--min-cutoff", "0"], "smoothing --min-cutoff 0 / --beta 4 is out of range"),
    (["--beta", "-1"], "smoothing --min-cutoff 1 / --beta -1 is out of range"),
    (["--fbx", "take.bvh"], "--fbx take.bvh ends in .bvh, not .fbx"),
    (["--bvh", "take.fbx"], "--bvh take.fbx ends in .fbx, not .bvh"),
    (["--fps", "-3"], "--fps -3 is not a frame rate"),
    (["--fps", "0"], "--fps 0 is not a frame rate"),
    # the ranges exchanged: learning fails, and the message points at the flags
    (["--background", "20:40", "--reference", "0:20"],
     "Also check --background 20:40 and --reference 0:20: the background range must show "
     "only the empty scene"),
])
def test_track_refuses_bad_ranges(take, calib_file, tmp_path, capsys, extra, message):
    assert _track(take, calib_file, tmp_path, *extra) != 0
    err = capsys.readouterr().err
    assert err.startswith("golem track: error:") and message in err and "Fix:" in err


def test_track_refuses_a_calibration_of_another_size(take, tmp_path, capsys):
    _, paths, _ = take
    d = json.loads(paths["calib_points"].read_text())
    for p in d["points"]:
        p["left"] = [v / 2 for v in p["left"]]
        p["right"] = [v / 2 for v in p["right"]]
    small = tmp_path / "points320.json"
    small.write_text(json.dumps(d))
    calib = tmp_path / "c320.json"
    assert main(["calibrate", "points", str(small), "-o", str(calib), "--size", "320x240"]) == 0
    assert _track(take, calib, tmp_path / "o") != 0
    err = capsys.readouterr().err
    assert ("left camera: the video is 640x480 but the calibration was made at 320x240" in
            err)


def test_track_refuses_unreadable_inputs(take, calib_file, tmp_path, capsys):
    _, paths, _ = take
    assert main(["track", str(tmp_path / "nope.avi"), str(paths["right"]), "--calib",
                 str(calib_file), "-o", str(tmp_path)]) != 0
    err = capsys.readouterr().err
    assert err.startswith(f"golem track: error: left camera: video {tmp_path / 'nope.avi'} "
                          "does not exist. Fix: check the path")
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert _track(take, bad, tmp_path) != 0
    assert "not a Golem calibration file" in capsys.readouterr().err
    assert _track(take, tmp_path / "missing.json", tmp_path) != 0
    assert (f"calibration file {tmp_path / 'missing.json'} does not exist. Fix: run 'golem "
            "calibrate points' or 'golem calibrate board' first" in capsys.readouterr().err)


def test_track_refuses_an_output_folder_it_cannot_write_before_tracking(
        take, calib_file, tmp_path, capsys):
    """The output folder is tried before the take is tracked (an hour's take would
    otherwise fail at its end); nothing is written."""
    out = tmp_path / "out"
    (out / ".golem-write-test").mkdir(parents=True)  # a file cannot be created there
    assert _track(take, calib_file, out, "--background", "0:20", "--reference", "20:50") != 0
    err = capsys.readouterr().err
    assert f"cannot write into the output folder {out}" in err and "Fix:" in err
    assert "tracking from frame" not in err and not (out / "positions.csv").exists()


def test_track_fails_when_nothing_is_left_to_track(take, calib_file, tmp_path, capsys):
    """A reference range that ends with the take leaves no frame to track: that is an
    error (exit status 2), not an empty success."""
    tk, _, _ = take
    left, right = _sequences(tk, tmp_path, 50, 50)  # cut at the reference range's end
    out = tmp_path / "out"
    assert main(["track", left, right, "--calib", str(calib_file), "-o", str(out),
                 "--background", "0:20", "--reference", "20:50"]) == 2
    err = capsys.readouterr().err
    assert "no frame pairs after the reference range 20:50" in err and "Fix:" in err
    assert not (out / "positions.csv").exists()


def _sequences(tk, folder, n_left, n_right):
    """The take's first frames as PNG sequences (left/, right/) of the given lengths."""
    import cv2

    for side, n in (("left", n_left), ("right", n_right)):
        (folder / side).mkdir()
        for i, img in enumerate(getattr(tk, side)[:n]):
            cv2.imwrite(str(folder / side / f"{i:04d}.png"), img)
    return str(folder / "left"), str(folder / "right")


def test_track_allows_a_length_mismatch_when_asked(take, calib_file, tmp_path, capsys):
    """Sides of different lengths are refused with the flag that allows them named; with
    it, the frames both sides have (image sequences: the numbers both have) are tracked."""
    tk, _, _ = take
    left, right = _sequences(tk, tmp_path, 60, 58)
    args = ["track", left, right, "--calib", str(calib_file), "--background", "0:20",
            "--reference", "20:50", "-o"]
    assert main([*args, str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "numbered 0 to 59 and the right one 0 to 57" in err
    assert "golem track --allow-length-mismatch" in err
    assert main([*args, str(tmp_path / "b"), "--allow-length-mismatch"]) == 0
    assert ("golem track: warning: the left image sequence is numbered 0 to 59 and the right "
            "one 0 to 57: using the frames both have, numbers 0 to 57.\n"
            in capsys.readouterr().err)
    frames, _, _ = read_positions(tmp_path / "b" / "positions.csv")
    assert frames.tolist() == list(range(50, 58))


def test_track_pairs_image_sequences_by_frame_number(take, calib_file, tmp_path, capsys):
    """A right sequence that lost image 0055 is tracked, not refused as a length mismatch:
    the pairs go by the numbers in the names, ``frame`` counts those pairs (0-based, so
    frame 55 holds the images numbered 0056), and the lost image is a warning saying which
    number is missing and which image was left out; past three such warnings, the rest
    are counted."""
    tk, _, _ = take
    left, right = _sequences(tk, tmp_path, 60, 60)
    (tmp_path / "right" / "0055.png").unlink()
    args = ["track", left, right, "--calib", str(calib_file), "--background", "0:20",
            "--reference", "20:50", "-o"]
    assert main([*args, str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "warning: right: 1 dropped frame\n" in err
    assert ("golem track: warning: right image sequence: 1 frame missing before pair 55 "
            "(number 55); the left sequence's image 55 is left out, with no right partner.\n"
            in err)
    frames, _, _ = read_positions(tmp_path / "o" / "positions.csv")
    assert frames.tolist() == list(range(50, 59))
    # the exports follow the take's time: images 50-59 span ten frames, the lost one's
    # place keeps the pose before it (they had nine, everything after the gap early)
    assert main([*args, str(tmp_path / "b"), "--bvh", str(tmp_path / "b" / "t.bvh")]) == 0
    capsys.readouterr()
    with open(tmp_path / "b" / "t.bvh") as fh:
        assert bvh.Bvh(fh.read()).nframes == 10
    for i in (51, 53, 57):
        (tmp_path / "right" / f"{i:04d}.png").unlink()
    assert main([*args, str(tmp_path / "p")]) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "warning" in ln]
    assert lines[0] == "golem track: warning: right: 4 dropped frames"
    assert [ln.split("(")[1][:9] for ln in lines[1:4]] == ["number 51", "number 53",
                                                           "number 55"]
    assert lines[4:] == ["golem track: warning: 1 more dropped-frame warning not shown."]


def test_track_pairs_image_sequences_by_position_when_asked(take, calib_file, tmp_path,
                                                            capsys):
    """Sequences numbered by each camera's own counter (right 0000-0059, left 0100-0159)
    are refused, saying the numbers look shifted and naming --pair-by-position; with it,
    they are tracked pairing the k-th images."""
    tk, _, _ = take
    left, right = _sequences(tk, tmp_path, 60, 60)
    for i in reversed(range(60)):
        (tmp_path / "left" / f"{i:04d}.png").rename(tmp_path / "left" / f"{i + 100:04d}.png")
    args = ["track", left, right, "--calib", str(calib_file), "--background", "0:20",
            "--reference", "20:50", "-o"]
    assert main([*args, str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "no frame number is on both sides" in err and "shifted by -100" in err
    assert "or pair the images in order with --pair-by-position" in err
    assert main([*args, str(tmp_path / "b"), "--pair-by-position"]) == 0
    assert "warning" not in capsys.readouterr().err
    frames, _, _ = read_positions(tmp_path / "b" / "positions.csv")
    assert frames.tolist() == list(range(50, 60))


def test_calibrate_says_when_it_cannot_write_and_checks_max_views(take, tmp_path, capsys):
    _, paths, _ = take
    assert main(["calibrate", "points", str(paths["calib_points"]), "-o", str(tmp_path)]) != 0
    err = capsys.readouterr().err
    assert f"cannot write the calibration file {tmp_path}" in err and "Fix:" in err
    assert main(["calibrate", "board", str(paths["left"]), str(paths["right"]), "--board",
                 "9x6", "--square", "0.06", "--max-views", "0", "-o",
                 str(tmp_path / "c.json")]) != 0
    assert "--max-views 0 must be at least 1" in capsys.readouterr().err


def test_calibrate_points_refusals(take, tmp_path, capsys):
    _, paths, _ = take
    d = json.loads(paths["calib_points"].read_text())
    d["points"] = d["points"][:5]
    few = tmp_path / "few.json"
    few.write_text(json.dumps(d))
    assert main(["calibrate", "points", str(few), "-o", str(tmp_path / "c.json"),
                 "--size", "640x480"]) != 0
    assert "projective model needs at least 6" in capsys.readouterr().err
    lone = tmp_path / "lone" / "p.json"
    lone.parent.mkdir()
    lone.write_text(paths["calib_points"].read_text())
    assert main(["calibrate", "points", str(lone), "-o", str(tmp_path / "c.json")]) != 0
    assert "image size of the cameras is unknown" in capsys.readouterr().err


def test_calibrate_board_from_studio_videos(tmp_path, capsys):
    assert main(["studio", "board", "-o", str(tmp_path), "--views", "10"]) == 0
    out = tmp_path / "calib.json"
    assert main(["calibrate", "board", str(tmp_path / "left.avi"), str(tmp_path / "right.avi"),
                 "--board", "9x6", "--square", "0.12", "-o", str(out)]) == 0
    assert "board found in 10 left and 10 right views" in capsys.readouterr().out
    calib = load_calibration(out)
    cams = json.loads((tmp_path / "cameras.json").read_text())
    for side, cam in zip(("left", "right"), calib.cameras, strict=True):
        want = np.asarray(cams[side]["K"])
        assert abs(cam.K[0, 0] / want[0, 0] - 1) < 0.03
        c = -np.asarray(cams[side]["R"]).T @ np.asarray(cams[side]["t"])
        assert np.linalg.norm(cam.centre - c) < 0.1
    assert calib.method["floor_frame"] == 0 and calib.method["source"] == "board"
    # the same views as image sequences, each numbered by its camera's counter
    import cv2

    for side, first in (("left", 0), ("right", 500)):
        cap = cv2.VideoCapture(str(tmp_path / f"{side}.avi"))
        (tmp_path / side).mkdir()
        for i in range(10):
            ok, img = cap.read()
            assert ok
            cv2.imwrite(str(tmp_path / side / f"{first + i:04d}.png"), img)
        cap.release()
    seq = [str(tmp_path / "left"), str(tmp_path / "right"), "--square", "0.12", "-o",
           str(tmp_path / "seq.json")]
    assert main(["calibrate", "board", *seq]) != 0
    assert "--pair-by-position" in capsys.readouterr().err
    assert main(["calibrate", "board", *seq, "--pair-by-position"]) == 0
    assert "board found in 10 left and 10 right views" in capsys.readouterr().out
    assert main(["calibrate", "board", str(tmp_path / "left.avi"), str(tmp_path / "right.avi"),
                 "--square", "0.12", "--floor-frame", "99", "-o", str(out)]) != 0
    assert "--floor-frame 99 is beyond the 10 frames" in capsys.readouterr().err


def test_track_writes_the_hands_and_solves_the_poses_as_hindsight_gives_them(
        take, calib_file, tmp_path, capsys, monkeypatch):
    """``golem track`` writes positions.csv from the bodies hindsight returns and solves the
    poses from them (not from the live labels): with a hindsight that exchanges the hands
    on every frame, the CSV's left hand is the truth's right hand and the poses' left wrist
    lies on the performer's right; the summary line counts the frames."""
    from golem_addon.tracking import hindsight

    monkeypatch.setattr(hindsight, "hands_corrections", lambda traces: [3] * len(traces))
    tk, _, _ = take
    assert _track(take, calib_file, tmp_path, "--background", "0:20", "--reference",
                  "20:50") == 0
    out = capsys.readouterr().out
    n = len(tk) - 50
    assert f"hindsight corrected the left/right labels in {n} frames" in out
    frames, pos, _ = read_positions(tmp_path / "positions.csv")
    m0 = tk.ranges["motion"][0]
    keep = frames >= m0
    l_hand, r_hand = PARTS.index("l_hand"), PARTS.index("r_hand")
    crossed = np.linalg.norm(pos[keep, l_hand] - tk.truth.parts[frames[keep], r_hand], axis=-1)
    assert np.nanmedian(crossed) < 0.02
    jframes, joints = read_joints(tmp_path / "joints.csv")
    lw, rw = JOINTS.index("l_radiocarpal"), JOINTS.index("r_radiocarpal")
    truth_j = tk.truth.joints[jframes]
    to_own = np.linalg.norm(joints[:, lw] - truth_j[:, lw], axis=-1)
    to_other = np.linalg.norm(joints[:, lw] - truth_j[:, rw], axis=-1)
    # (the IK keeps each wrist within its own arm's reach: it stops short of the other's)
    assert np.median(to_other) < 0.3 < 0.6 < np.median(to_own)
    # the performer faces -Y: the left wrist is at +X of the right one, here the other way
    assert np.median(truth_j[:, lw, 0] - truth_j[:, rw, 0]) > 0.5
    assert np.median(joints[:, lw, 0] - joints[:, rw, 0]) < -0.3


def test_track_warns_when_the_light_changes(take, calib_file, tmp_path, capsys):
    """The lights turn up by 30 % from frame 60 (of 80 written): golem track still writes
    its files and exits 0, but warns, per camera, from which frame the scene no longer
    matched the learned background, with the fix."""
    import cv2

    tk, _, _ = take
    for side in ("left", "right"):
        (tmp_path / side).mkdir()
        for i, img in enumerate(getattr(tk, side)[:80]):
            if i >= 60:
                img = np.clip(img.astype(np.float32) * 1.3, 0, 255).astype(np.uint8)
            cv2.imwrite(str(tmp_path / side / f"{i:04d}.png"), img)
    out = tmp_path / "out"
    assert main(["track", str(tmp_path / "left"), str(tmp_path / "right"), "--calib",
                 str(calib_file), "-o", str(out), "--background", "0:20", "--reference",
                 "20:50"]) == 0
    err = capsys.readouterr().err
    for side in ("left", "right"):
        assert (f"golem track: warning: {side} camera: frames 60 to the end: the scene did "
                "not match the learned background") in err
    assert "Fix: learn the background again" in err and (out / "positions.csv").exists()
