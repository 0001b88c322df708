"""Stereo frame sources on real files written and read back: takes written by the studio
(``write_take``: FFV1 videos and PNG sequences, checked frame by frame against the take),
small videos whose frames show their index (MJPG, natural sorting, real-time pacing), real
OpenCV cameras (the unopenable case) and simulated cameras (stopping, dropping, drifting).

Real-time playback is tested on counts and invariants that hold on a busy machine (every
pair is delivered or counted as skipped; stamps never ahead of the schedule nor of the
read), with a slow decoder made by wrapping the real readers (``reader_factory``)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from golem_addon.errors import SourceError
from golem_addon.studio import StudioConfig, render_take
from golem_addon.studio.take import write_take
from golem_addon.studio.take import write_video as studio_write_video
from golem_addon.tracking.sources import (
    CameraStereoSource,
    FileStereoSource,
    SourceEvents,
    expand_image_pattern,
    open_stereo,
    parse_frame_range,
    parse_size,
    source_kind,
)
from golem_addon.tracking.sources.files import open_side_reader
from golem_addon.tracking.types import FramePair

W, H = 160, 120
N = 24
FPS = 25.0
BITS = 8
SIDE_COLOUR = {"left": (200, 60, 40), "right": (40, 60, 200)}  # BGR, tells the sides apart


# --- frames carrying their index as a visible pattern ------------------------------------
def pattern_frame(i: int, side: str, size=(W, H)) -> np.ndarray:
    w, h = size
    img = np.empty((h, w, 3), np.uint8)
    img[:] = SIDE_COLOUR[side]
    bw = w // (BITS + 2)
    for b in range(BITS):
        x0 = (b + 1) * bw
        img[: h // 3, x0: x0 + bw] = 255 if (i >> b) & 1 else 0
    return img


def decode_index(img: np.ndarray) -> int:
    h, w = img.shape[:2]
    bw = w // (BITS + 2)
    value = 0
    for b in range(BITS):
        x0 = (b + 1) * bw
        cell = img[h // 12: h // 4, x0 + bw // 4: x0 + 3 * bw // 4]
        value |= int(cell.mean() > 128) << b
    return value


def decode_side(img: np.ndarray) -> str:
    bgr = img[-10:, :].reshape(-1, 3).mean(axis=0)
    return "left" if bgr[0] > bgr[2] else "right"


def write_video(path: Path, side: str, n: int = N, size=(W, H), fourcc="FFV1", fps=FPS):
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
    assert vw.isOpened(), f"cannot write {path} with {fourcc}"
    for i in range(n):
        vw.write(pattern_frame(i, side, size))
    vw.release()
    return path


def write_images(folder: Path, side: str, n: int = N, name="{side}_{i:04d}.png", skip=()):
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        if i not in skip:
            cv2.imwrite(str(folder / name.format(side=side, i=i)), pattern_frame(i, side))
    return folder


def assert_synchronised(pair: FramePair, index: int) -> None:
    assert pair.index == index
    assert decode_index(pair.left) == index % (1 << BITS)
    assert decode_index(pair.right) == index % (1 << BITS)
    assert decode_side(pair.left) == "left" and decode_side(pair.right) == "right"
    assert pair.left.shape == (H, W, 3) and pair.left.dtype == np.uint8


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    d = tmp_path_factory.mktemp("videos")
    out = {}
    for codec, ext in (("FFV1", "mkv"), ("MJPG", "avi")):
        out[codec] = tuple(write_video(d / f"{side}_{codec}.{ext}", side, fourcc=codec)
                           for side in ("left", "right"))
    out["short"] = write_video(d / "right_short.mkv", "right", n=N - 4)
    out["small"] = write_video(d / "right_small.mkv", "right", size=(128, 96))
    return out


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    """A small studio take written by the studio: videos and PNG sequences."""
    config = StudioConfig(size=(W, H), background_frames=4, reference_frames=4,
                          transition_frames=4)
    take = render_take("wave", 0.5, config)
    d = tmp_path_factory.mktemp("take")
    paths = write_take(take, d, images=True)
    # the check below can fail: consecutive frames differ (motion, per-frame noise)
    assert all((take.left[i] != take.left[i + 1]).any() for i in range(len(take) - 1))
    return take, paths, d


def assert_take_frame(pair: FramePair, take, index: int) -> None:
    assert pair.index == index
    assert np.array_equal(pair.left, take.left[index]), f"left frame {index}"
    assert np.array_equal(pair.right, take.right[index]), f"right frame {index}"


# --- video files ----------------------------------------------------------------------
@pytest.mark.parametrize("prefetch", [0, 3])
def test_studio_videos_are_synchronised_and_end_cleanly(studio, prefetch):
    take, paths, _ = studio
    with open_stereo(paths["left"], paths["right"], prefetch=prefetch) as src:
        n = len(take)
        assert src.kind == "video" and src.size == (W, H) and src.frame_count == n
        assert src.fps == pytest.approx(take.fps) and "ffv1" in src.describe().lower()
        pairs = list(src)
        assert src.read() is None and src.read() is None  # the end is sticky, not an error
    assert len(pairs) == n
    for i, pair in enumerate(pairs):
        assert_take_frame(pair, take, i)
        assert pair.t_left == pytest.approx(take.timestamp(i), abs=1e-3) and pair.skew == 0
    assert len(src.events) == 0


@pytest.mark.parametrize("prefetch", [0, 3])
def test_mjpg_pairs_are_synchronised_and_end_cleanly(videos, prefetch):
    left, right = videos["MJPG"]
    with open_stereo(left, right, prefetch=prefetch) as src:
        assert src.kind == "video" and src.size == (W, H) and src.frame_count == N
        assert src.fps == pytest.approx(FPS)
        assert f"{W}x{H}" in src.describe() and str(left) in src.describe()
        pairs = list(src)
        assert src.read() is None and src.read() is None  # the end is sticky, not an error
    assert len(pairs) == N
    for i, pair in enumerate(pairs):
        assert_synchronised(pair, i)
        assert pair.t_left == pytest.approx(i / FPS, abs=1e-3) and pair.skew == 0
    assert len(src.events) == 0
    assert src.events.summary() == "no dropped frames, no skew drift"
    with pytest.raises(SourceError, match="closed"):
        src.read()


def test_mismatched_sizes_name_both(studio, videos, tmp_path):
    take, paths, _ = studio
    small = tmp_path / "right_small.avi"
    studio_write_video(small, np.stack([cv2.resize(f, (128, 96)) for f in take.right]),
                       take.fps)
    with pytest.raises(SourceError) as e:
        open_stereo(paths["left"], small)
    assert "160x120" in str(e.value) and "128x96" in str(e.value) and "Fix:" in str(e.value)
    with pytest.raises(SourceError, match="128x96"):
        open_stereo(videos["FFV1"][0], videos["small"])


def test_size_request_is_checked_for_files(videos):
    with pytest.raises(SourceError, match="640x480 was asked"):
        open_stereo(*videos["FFV1"], size=(640, 480))
    with open_stereo(*videos["FFV1"], size=f"{W}x{H}") as src:
        assert src.size == (W, H)
    assert parse_size("1280 x 720") == (1280, 720) and parse_size(None) is None
    for bad in ("640", "axb", (0, 0)):
        with pytest.raises(SourceError, match="WIDTHxHEIGHT|not usable"):
            parse_size(bad)


def test_mismatched_frame_counts_name_both(studio, videos, tmp_path):
    take, paths, _ = studio
    short = tmp_path / "right_short.avi"
    studio_write_video(short, take.right[:-5], take.fps)
    with pytest.raises(SourceError) as e:
        open_stereo(paths["left"], short)
    assert f"{len(take)} frames" in str(e.value) and f"{len(take) - 5}" in str(e.value)
    with pytest.raises(SourceError) as e:
        open_stereo(videos["FFV1"][0], videos["short"])
    assert f"{N} frames" in str(e.value) and f"{N - 4}" in str(e.value)
    with open_stereo(videos["FFV1"][0], videos["short"], allow_length_mismatch=True) as src:
        assert src.frame_count == N - 4
        assert sum(1 for _ in src) == N - 4
        assert [e.kind for e in src.events] == ["length"]


def test_missing_and_unreadable_files_name_the_side(studio, tmp_path):
    _, paths, d = studio
    missing = d / "nope.avi"
    with pytest.raises(SourceError) as e:
        open_stereo(missing, paths["right"])
    assert e.value.side == "left" and str(missing) in str(e.value)
    assert str(e.value).startswith("left camera: ") and "does not exist" in str(e.value)
    with pytest.raises(SourceError) as e:
        open_stereo(paths["left"], missing)
    assert e.value.side == "right"
    junk = tmp_path / "junk.avi"
    junk.write_text("not a video")
    with pytest.raises(SourceError) as e:
        open_stereo(paths["left"], junk)
    assert e.value.side == "right" and "junk.avi" in str(e.value) and e.value.fix


@pytest.mark.parametrize("prefetch", [0, 2])
def test_a_side_ending_early_is_reported(studio, tmp_path, prefetch):
    # A recording cut short: its header still promises all frames, its data stops earlier.
    take, paths, _ = studio
    cut = tmp_path / "right_cut.avi"
    data = paths["right"].read_bytes()
    cut.write_bytes(data[: len(data) * 6 // 10])
    got = []
    with open_stereo(paths["left"], cut, prefetch=prefetch) as src:
        assert src.frame_count == len(take)  # the header's word
        with pytest.raises(SourceError) as e:
            for p in src:
                got.append(p)
    assert 0 < len(got) < len(take) and [p.index for p in got] == list(range(len(got)))
    for p in got[:-1]:  # the last one may be a partly decoded frame, cut in the middle
        assert_take_frame(p, take, p.index)
    assert e.value.side == "right" and f"ended after {len(got)} frames" in str(e.value)
    assert "left one goes on" in str(e.value) and "Fix:" in str(e.value)


def test_seek_and_frame_ranges_on_studio_files(studio):
    take, paths, _ = studio
    n = len(take)
    for left, right in ((paths["left"], paths["right"]),
                        (paths["left_images"], paths["right_images"])):
        with open_stereo(left, right, prefetch=2) as src:
            a, b = take.ranges["reference"]
            for p in src.frames(a, b):
                assert_take_frame(p, take, p.index)
            assert p.index == b - 1
            src.seek(n - 3)
            assert [p.index for p in src] == [n - 3, n - 2, n - 1]
            src.seek(2)
            assert_take_frame(src.read(), take, 2)


def test_seek_and_frame_ranges(videos):
    with open_stereo(*videos["MJPG"]) as src:
        got = [p.index for p in src.frames(5, 9)]
        assert got == [5, 6, 7, 8]
        src.seek(17)
        assert_synchronised(src.read(), 17)
        assert [p.index for p in src.frames(N - 2)] == [N - 2, N - 1]
        for p in src.frames(0, 3):
            assert_synchronised(p, p.index)
        src.seek(N)
        assert src.read() is None
        with pytest.raises(SourceError, match="0:30"):
            list(src.frames(0, 30))
        with pytest.raises(SourceError):
            src.seek(-1)
    assert parse_frame_range("3:10", 24) == (3, 10)
    assert parse_frame_range(":5") == (0, 5) and parse_frame_range("4:", 24) == (4, 24)
    assert parse_frame_range("4:") == (4, None)
    for bad in ("5:3", "x", "1:2:3"):
        with pytest.raises(SourceError):
            parse_frame_range(bad, 24)


class SlowReader:
    """A real side reader whose decoding takes at least ``delay`` s per frame; frame
    ``stall_at`` waits for ``unblock`` (a decoder that hangs)."""

    def __init__(self, reader, delay: float, stall_at: int | None = None):
        self.reader, self.delay, self.stall_at = reader, delay, stall_at
        self.unblock = threading.Event()

    def read(self):
        if self.reader.pos == self.stall_at:
            self.unblock.wait(10)
        time.sleep(self.delay)
        return self.reader.read()

    def __getattr__(self, name):
        return getattr(self.reader, name)


def slow_source(left, right, delay, *, sides=("left", "right"), stall_at=None, **kwargs):
    made = {}

    def factory(arg, side, kind, fps):
        reader = open_side_reader(arg, side, kind, fps)
        if side in sides:
            reader = made[side] = SlowReader(reader, delay, stall_at)
        return reader

    return FileStereoSource(left, right, kind="video", realtime=True, reader_factory=factory,
                            **kwargs), made


def read_all(src, work: float = 0.0):
    """Every pair of a real-time source, with the time each read returned."""
    pairs, returned = [], []
    while (p := src.read()) is not None:
        returned.append(time.monotonic())
        pairs.append(p)
        if work:
            time.sleep(work)
    return pairs, np.array(returned)


def assert_honest_stamps(pairs, returned, fps):
    """Stamps rise, are never ahead of the file's schedule (anchored on the first pair)
    nor of the moment the pair could be read; the fraction exactly on schedule."""
    index = np.array([p.index for p in pairs])
    stamps = np.array([p.t_left for p in pairs])
    due = stamps[0] + (index - index[0]) / fps
    assert np.all(np.diff(stamps) > 0) and np.all(np.diff(index) > 0)
    assert np.all(stamps >= due - 1e-6)
    assert np.all(returned >= stamps - 1e-6)
    assert all(p.skew == 0 for p in pairs)
    return float(np.mean(np.isclose(stamps, due, rtol=0, atol=1e-6)))


@pytest.mark.parametrize("prefetch", [0, 4])
def test_realtime_pacing_and_late_consumer(tmp_path, prefetch):
    fps = 50.0
    left = write_video(tmp_path / "l.mkv", "left", n=20, fps=fps)
    right = write_video(tmp_path / "r.mkv", "right", n=20, fps=fps)
    with open_stereo(left, right, realtime=True, prefetch=prefetch) as src:
        t0 = time.monotonic()
        pairs, returned = read_all(src)
        elapsed = time.monotonic() - t0
    index = np.array([p.index for p in pairs])
    # a fast consumer misses nothing (allow a few frames to a machine too busy to keep up)
    assert index[0] == 0 and index[-1] == 19 and len(index) >= 16
    assert len(index) + src.events.total("late") == 20
    assert elapsed > 0.95 * 19 / fps  # paced, not as fast as decoding
    for p in pairs:
        assert_synchronised(p, p.index)
    assert abs(pairs[0].t_left - t0) < 0.5  # the wall clock
    # a fast decoder keeps the schedule: stamps are the due times (a few may be late on a
    # busy machine, then stamped when they were decoded)
    assert assert_honest_stamps(pairs, returned, fps) >= 0.5
    with open_stereo(left, right, realtime=True, prefetch=prefetch) as src:
        slow, _ = read_all(src, work=3.5 / fps)  # a consumer slower than the camera would be
        slow = [p.index for p in slow]
    assert len(slow) < 12 and slow[0] == 0 and slow[-1] == 19
    assert all(b > a for a, b in zip(slow, slow[1:], strict=False))
    late = src.events.of("late")
    assert sum(e.count for e in late) == 20 - len(slow) and "late" in src.events.summary()
    for e, (a, b) in zip(late, [(a, b) for a, b in zip(slow, slow[1:], strict=False)
                                if b > a + 1], strict=True):
        assert e.index == b and e.count == b - a - 1  # exactly the pairs between two reads


def test_realtime_slow_decoder_delivers_every_pair_it_decodes(tmp_path):
    # Decoding three times slower than real time (as FFV1 at 640x480 can be here): the
    # consumer still gets the pairs as they are decoded, stamped when they were decoded.
    fps, n = 50.0, 20
    left = write_video(tmp_path / "l.mkv", "left", n=n, fps=fps)
    right = write_video(tmp_path / "r.mkv", "right", n=n, fps=fps)
    src, _ = slow_source(left, right, 3 / fps)
    with src:
        pairs, returned = read_all(src)
    index = [p.index for p in pairs]
    assert index[0] == 0 and index[-1] == n - 1
    assert len(pairs) + src.events.total("late") == n
    assert len(pairs) >= n - 5  # the old pacing skipped all but one or two
    for p in pairs:
        assert_synchronised(p, p.index)
    assert_honest_stamps(pairs, returned, fps)
    # playback runs behind the file's schedule (at least 2 periods lost per pair) ...
    behind = pairs[-1].t_left - (pairs[0].t_left + (n - 1) / fps)
    assert behind > 0.5 * 2 * (n - 1) / fps
    # ... but each pair is stamped when it became available, not at its past due time
    assert float(np.median(returned - [p.t_left for p in pairs])) < 0.1
    assert src.position == n


def test_realtime_decoder_that_hangs_times_out_naming_the_side(tmp_path):
    fps = 50.0
    left = write_video(tmp_path / "l.mkv", "left", n=20, fps=fps)
    right = write_video(tmp_path / "r.mkv", "right", n=20, fps=fps)
    src, made = slow_source(left, right, 0.0, sides=("right",), stall_at=6)
    try:
        got = []
        t0 = time.monotonic()
        with pytest.raises(SourceError) as e:
            while True:
                got.append(src.read(timeout=0.3).index)
        waited = time.monotonic() - t0
        assert e.value.side == "right" and "stopped delivering" in str(e.value)
        assert "within 0.3 s" in str(e.value) and str(right) in str(e.value)
        assert got and got == sorted(got) and got[-1] == 5
        assert waited < 6 / fps + 0.3 + 1.5  # within the timeout: no hang
        with pytest.raises(SourceError, match="stopped delivering"):
            src.read()  # sticky
    finally:
        made["right"].unblock.set()
        src.close()


def test_realtime_seek_restarts_the_schedule_and_a_dropped_source_stops(videos):
    before = set(threading.enumerate())  # other tests' threads are not ours to judge

    def player_threads():
        return [t for t in threading.enumerate()
                if t.name.startswith("golem-") and t not in before]

    src = open_stereo(*videos["MJPG"], realtime=True)
    got = [p.index for p in src.frames(5, 9)]
    assert got[0] == 5 and got == sorted(got) and set(got) <= {5, 6, 7, 8}
    src.seek(N - 2)
    first = src.read()
    assert first.index == N - 2 and src.position == N - 1
    assert abs(first.t_left - time.monotonic()) < 0.5  # a new schedule from now
    assert player_threads()  # the player and the two decoders
    del src, first  # never closed: the threads still stop
    deadline = time.monotonic() + 5.0
    while player_threads() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not player_threads()


# --- real-time playback of the studio's own files at 640x480 -----------------------------
@pytest.fixture(scope="module")
def studio_vga(tmp_path_factory):
    """One second of a 640x480 studio take, written as FFV1 and as MJPG videos."""
    config = StudioConfig(size=(640, 480), background_frames=2, reference_frames=2,
                          transition_frames=2, keep_labels=False)
    take = render_take("wave", 0.8, config)
    d = tmp_path_factory.mktemp("vga")
    return take, {c: write_take(take, d / c, codec=c) for c in ("ffv1", "mjpg")}


def test_realtime_ffv1_at_640x480_delivers_what_decoding_allows(studio_vga):
    take, files = studio_vga
    n = len(take)
    with open_stereo(files["ffv1"]["left"], files["ffv1"]["right"], realtime=True) as src:
        pairs, returned = read_all(src)
    assert len(pairs) + src.events.total("late") == n
    # A fast consumer gets (nearly) every pair however slow decoding is: the old pacing
    # delivered 2-3 of 125 here. Each is the take's frame, bit for bit (lossless).
    assert len(pairs) >= 0.75 * n and pairs[-1].index == n - 1
    for p in pairs:
        assert_take_frame(p, take, p.index)
    assert_honest_stamps(pairs, returned, take.fps)


def test_realtime_mjpg_at_640x480_delivers_every_frame_at_30_fps(studio_vga):
    take, files = studio_vga
    n = len(take)
    with open_stereo(files["mjpg"]["left"], files["mjpg"]["right"], realtime=True) as src:
        assert "MJPG" in src.describe()
        t0 = time.monotonic()
        pairs, returned = read_all(src)
        elapsed = time.monotonic() - t0
    assert len(pairs) + src.events.total("late") == n
    assert len(pairs) >= n - 3  # all of them unless the machine stalls the reader
    assert elapsed > 0.95 * (n - 1) / take.fps  # paced at 30 fps, not decoding speed
    on_schedule = assert_honest_stamps(pairs, returned, take.fps)
    assert on_schedule >= 0.5
    for p in pairs:  # lossy but close to the take's frame, and not to its neighbours'
        err = np.abs(p.left.astype(np.int16) - take.left[p.index]).mean()
        assert err < 4.0
        if p.index + 1 < n:
            assert err < np.abs(p.left.astype(np.int16) - take.left[p.index + 1]).mean()


# --- image sequences --------------------------------------------------------------------
def test_studio_image_sequences(studio):
    take, paths, d = studio
    forms = [(paths["left_images"], paths["right_images"]),  # printf: left/%06d.png
             (d / "left", d / "right"),  # directories
             (str(d / "left" / "*.png"), str(d / "right" / "*.png"))]  # globs
    for left, right in forms:
        with open_stereo(left, right, fps=take.fps) as src:
            assert src.kind == "images" and src.frame_count == len(take)
            for i, p in enumerate(src):
                assert_take_frame(p, take, i)
        assert i == len(take) - 1 and not src.events.of("dropped")


def test_image_sequences_three_pattern_forms(tmp_path):
    for side in ("left", "right"):
        write_images(tmp_path / "seq", side)
        # natural order matters: f2 must come before f10 in a directory or a glob
        write_images(tmp_path / side, side, name="f{i}.png")
    forms = [
        (str(tmp_path / "seq" / "left_%04d.png"), str(tmp_path / "seq" / "right_%04d.png")),
        (str(tmp_path / "left" / "*.png"), str(tmp_path / "right" / "f*.png")),
        (tmp_path / "left", tmp_path / "right"),
    ]
    for left, right in forms:
        assert source_kind(left) == "images"
        with open_stereo(left, right, prefetch=2) as src:
            assert src.kind == "images" and src.frame_count == N and src.size == (W, H)
            assert src.fps == 30.0 and "assumed" in src.describe()
            pairs = list(src)
        assert len(pairs) == N
        for i, p in enumerate(pairs):
            assert_synchronised(p, i)
        assert not src.events.of("dropped")
    with open_stereo(*forms[0], fps=10, prefetch=0) as src:
        assert [p.index for p in src.frames(20, 24)] == [20, 21, 22, 23]
        src.seek(3)
        p = src.read()
        assert_synchronised(p, 3)
        assert p.t_left == pytest.approx(0.3)


def test_image_sequence_errors_and_gaps(tmp_path):
    write_images(tmp_path, "left")
    write_images(tmp_path, "right", n=N - 2)  # the right one stops two frames early
    with pytest.raises(SourceError) as e:
        open_stereo(tmp_path / "nothing_%04d.png", tmp_path / "right_%04d.png")
    assert e.value.side == "left" and "no file matches" in str(e.value)
    with pytest.raises(SourceError) as e:
        open_stereo(tmp_path / "left_%04d.png", tmp_path / "none" / "*.png")
    assert e.value.side == "right"
    with pytest.raises(SourceError) as e:
        expand_image_pattern(tmp_path / "empty_dir_that_does_not_exist")
    with pytest.raises(SourceError) as e:
        open_stereo(tmp_path / "left_%04d.png", tmp_path / "right_%04d.png")
    assert f"numbered 0 to {N - 1} and the right one 0 to {N - 3}" in str(e.value)
    assert "--allow-length-mismatch" in e.value.fix and f"0 to {N - 3}" in e.value.fix
    # A gap in the right numbering (the right camera lost two frames): the pairs go by the
    # numbers, the left images 10 and 11 are left out, and the gap is a dropped-frame
    # event, not an error nor a skew.
    write_images(tmp_path / "g", "left")
    write_images(tmp_path / "g", "right", skip=(10, 11))
    with open_stereo(tmp_path / "g" / "left_%04d.png", tmp_path / "g" / "right_%04d.png") as s:
        pairs = list(s)
    assert [p.index for p in pairs] == list(range(N - 2)) and s.frame_count == N - 2
    assert s.frame_numbers == [i for i in range(N) if i not in (10, 11)]
    for p in pairs:
        assert decode_index(p.left) == decode_index(p.right) == s.frame_numbers[p.index]
        assert p.t_left == p.t_right == pytest.approx(s.frame_numbers[p.index] / 30)
    (ev,) = s.events.of("dropped")
    assert ev.side == "right" and ev.count == 2 and ev.index == 10 and "2 frames" in ev.message
    assert "numbers 10, 11" in ev.message and "left sequence's images 10, 11" in ev.message
    assert ev.value == pytest.approx(3 / 30)
    assert s.events.total("dropped", "right") == 2 and "right: 2 dropped" in s.events.summary()
    assert not s.events.of("skew") and s.events.max_skew_drift == 0
    # A damaged image mid-sequence is reported with its side and file, during reading.
    bad = tmp_path / "g" / "left_0005.png"
    bad.write_bytes(b"\x89PNG garbage")
    with open_stereo(tmp_path / "g" / "left_%04d.png", tmp_path / "g" / "right_%04d.png",
                     prefetch=2) as s, pytest.raises(SourceError) as e:
        list(s)
    assert e.value.side == "left" and "left_0005.png" in str(e.value)


@pytest.mark.parametrize("prefetch", [0, 2])
def test_image_sequences_pair_images_by_their_frame_number(tmp_path, prefetch):
    """Two sequences that each lost frames elsewhere: each pair holds the two images of
    one number (by position, every pair after a lost frame paired different moments);
    pair k is the k-th number both have, and ``frame_numbers`` names it."""
    write_images(tmp_path, "left", n=8, skip=(3,))
    write_images(tmp_path, "right", n=8)
    left, right = tmp_path / "left_%04d.png", tmp_path / "right_%04d.png"
    for allow in (True, False):  # a lost frame is not a length mismatch
        with open_stereo(left, right, prefetch=prefetch, allow_length_mismatch=allow) as s:
            got = [(decode_index(p.left), decode_index(p.right)) for p in s]
        assert got == [(n, n) for n in (0, 1, 2, 4, 5, 6, 7)] and s.frame_count == 7
        (ev,) = s.events.of("dropped")
        assert (ev.side, ev.index, ev.count) == ("left", 3, 1) and "number 3" in ev.message
        assert "right sequence's image 3 is left out" in ev.message
        assert not s.events.of("length")
    (tmp_path / "right_0006.png").unlink()  # same length now, gaps in other places
    (tmp_path / "left_0005.png").unlink()
    (tmp_path / "right_0005.png").unlink()  # lost on both sides
    with open_stereo(left, right, prefetch=prefetch) as s:
        pairs = list(s)
        assert [(decode_index(p.left), decode_index(p.right)) for p in pairs] == [
            (0, 0), (1, 1), (2, 2), (4, 4), (7, 7)]
        assert "paired by the numbers in their names (0 to 7)" in s.describe()
        assert [p.t_left for p in pairs] == pytest.approx([n / 30 for n in (0, 1, 2, 4, 7)])
        events = [(e.side, e.index, e.count) for e in s.events.of("dropped")]
        assert events == [("left", 3, 1), ("left", 4, 1), ("right", 4, 2)]
        _, lost, right_gap = s.events.of("dropped")
        assert "(number 5); the files themselves have a gap" in lost.message
        assert "numbers 5, 6" in right_gap.message
        assert "left sequence's image 6 is left out" in right_gap.message
        s.seek(3)
        assert decode_index(s.read().left) == 4
        assert [decode_index(p.right) for p in s.frames(3, 5)] == [4, 7]
        assert len(s.events.of("dropped")) == 3  # read again after a seek: said once


def test_image_sequences_numbered_differently(tmp_path):
    """Sequences covering different numbers are refused naming both spans, or with the
    mismatch allowed use the numbers both have; sequences with no number in common are
    refused: pairing them by position would be a guess."""
    write_images(tmp_path, "left", n=10)
    for i in range(2, 12):
        cv2.imwrite(str(tmp_path / f"right_{i:04d}.png"), pattern_frame(i, "right"))
    left, right = tmp_path / "left_%04d.png", tmp_path / "right_%04d.png"
    with pytest.raises(SourceError) as e:
        open_stereo(left, right)
    assert "numbered 0 to 9 and the right one 2 to 11" in str(e.value)
    assert "numbers 2 to 9" in e.value.fix
    with open_stereo(left, right, allow_length_mismatch=True) as s:
        got = [(decode_index(p.left), decode_index(p.right)) for p in s]
    assert got == [(n, n) for n in range(2, 10)] and s.frame_numbers == list(range(2, 10))
    (ev,) = s.events.of("length")
    assert "numbers 2 to 9" in ev.message and not s.events.of("dropped")
    far = tmp_path / "far"
    far.mkdir()
    for i in range(100, 105):
        cv2.imwrite(str(far / f"r_{i:04d}.png"), pattern_frame(i, "right"))
    with pytest.raises(SourceError) as e:
        open_stereo(left, far / "r_%04d.png")
    assert "no frame number is on both sides" in str(e.value) and "number both" in e.value.fix


def write_numbered(folder: Path, left: list[int], right: list[int]):
    """Image k of each side (``pattern_frame(k)``) named by ``left[k]``/``right[k]``: the
    sequences' printf patterns."""
    folder.mkdir(parents=True, exist_ok=True)
    for side, numbers in (("left", left), ("right", right)):
        for k, n in enumerate(numbers):
            cv2.imwrite(str(folder / f"{side}_{n:04d}.png"), pattern_frame(k, side))
    return folder / "left_%04d.png", folder / "right_%04d.png"


def test_image_sequences_paired_by_position_when_asked(tmp_path):
    """Sequences numbered by each camera's own counter (left 100-109, right 0-9) or synced
    by deleting frames (left 0-94, right 5-99) are refused by number, saying the numbers
    look shifted and naming --pair-by-position; with ``pair_by="position"`` they pair in
    order, image k with image k, as before number pairing."""
    left, right = write_numbered(tmp_path, list(range(100, 110)), list(range(10)))
    with pytest.raises(SourceError) as e:
        open_stereo(left, right)
    assert "no frame number is on both sides" in str(e.value)
    assert "the right sequence's numbers look shifted by -100 from the left's" in str(e.value)
    assert "or pair the images in order with --pair-by-position" in e.value.fix
    for prefetch in (0, 2):
        with open_stereo(left, right, pair_by="position", prefetch=prefetch) as s:
            pairs = list(s)
        assert [(decode_index(p.left), decode_index(p.right)) for p in pairs] == [
            (i, i) for i in range(10)]
        assert [p.t_left for p in pairs] == pytest.approx([i / 30 for i in range(10)])
        assert all(p.skew == 0 for p in pairs) and s.frame_numbers is None
        assert not s.events.of("dropped") and not s.events.of("length")
        assert "paired in order" in s.describe()
    # synced by deleting frames: left 0-94, right 5-99 (moment k is left k, right k + 5)
    left, right = write_numbered(tmp_path / "synced", list(range(95)), list(range(5, 100)))
    with pytest.raises(SourceError) as e:
        open_stereo(left, right)
    assert "numbered 0 to 94 and the right one 5 to 99" in str(e.value)
    assert "the right sequence's numbers look shifted by 5 from the left's" in str(e.value)
    assert "--allow-length-mismatch" in e.value.fix
    assert "or pair the images in order with --pair-by-position" in e.value.fix
    with open_stereo(left, right, allow_length_mismatch=True) as s:  # by number, but said
        (ev,) = s.events.of("length")
    assert "numbers 5 to 94" in ev.message and "shifted by 5" in ev.message
    assert "--pair-by-position" in ev.message
    with open_stereo(left, right, pair_by="position") as s:
        got = [(decode_index(p.left), decode_index(p.right)) for p in s]
    assert got == [(i, i) for i in range(95)]
    # not a constant shift (another step): no shift is claimed
    left, right = write_numbered(tmp_path / "far", list(range(5)), list(range(100, 110, 2)))
    with pytest.raises(SourceError) as e:
        open_stereo(left, right)
    assert "shifted" not in str(e.value) and "--pair-by-position" in e.value.fix
    with pytest.raises(ValueError, match="pair_by"):
        open_stereo(left, right, pair_by="name")


def test_event_details_name_each_setting_and_length_and_the_first_drops():
    """``details()``: every settings and length message, the first three dropped-frame
    messages and a count of the rest, in the order they came, even after the recent
    events' window has moved on; nothing for a clean source."""
    ev = SourceEvents(maxlen=4)
    assert ev.details() == []
    ev.add("settings", None, 0, "read as 12-bit data")
    ev.add("length", None, 0, "using the frames both have")
    for i in range(1, 6):
        ev.add("dropped", "right", 10 * i, f"drop {i}", count=2)
    ev.add("settings", "right", 40, "clipped to white")
    for i in range(10):
        ev.add("late", None, 50 + i, "late")
    assert ev.details() == ["read as 12-bit data", "using the frames both have", "drop 1",
                            "drop 2", "drop 3", "clipped to white",
                            "2 more dropped-frame warnings not shown."]
    assert ev.details(dropped=5)[2:7] == [f"drop {i}" for i in range(1, 6)]


def test_kinds_must_match(videos, tmp_path):
    write_images(tmp_path, "right")
    with pytest.raises(SourceError, match="video file but the right one is an image"):
        open_stereo(videos["FFV1"][0], tmp_path / "right_%04d.png")
    assert source_kind("3") == "camera" and source_kind(2) == "camera"
    assert source_kind(videos["FFV1"][0]) == "video"


# --- cameras ------------------------------------------------------------------------------
def test_unopenable_camera_index_is_reported_quickly(videos):
    t0 = time.monotonic()
    with pytest.raises(SourceError) as e:
        open_stereo(97, 96, timeout=1.0)
    assert time.monotonic() - t0 < 10
    assert "neither camera" in str(e.value) and "another index" in str(e.value)
    real = cv2.VideoCapture
    # Right camera fine (a real capture reading a video file), left one unopenable.
    with pytest.raises(SourceError) as e:
        CameraStereoSource(97, 1, capture_factory=lambda i: real(i) if i == 97 else
                           real(str(videos["FFV1"][1])))
    assert e.value.side == "left" and "index 97 cannot be opened" in str(e.value)
    assert "close other programs" in e.value.fix
    with pytest.raises(SourceError, match="both index 1"):
        open_stereo("1", 1)


def test_camera_path_on_real_captures_stays_synchronised(videos):
    paths = videos["MJPG"]
    # A "camera" reading a file is not paced: a queue as long as the take keeps every pair.
    with open_stereo(0, 1, size=(640, 480), fps=60, queue_size=N,
                     capture_factory=lambda i: cv2.VideoCapture(str(paths[i]))) as src:
        assert src.kind == "camera" and src.frame_count is None and src.live
        assert src.size == (W, H)  # what was delivered, not what was asked
        assert src.negotiated[0].width == W and src.negotiated[0].fps == pytest.approx(FPS)
        assert "asked 640x480 @ 60 fps MJPG" in src.describe()
        assert {e.side for e in src.events.of("settings")} == {"left", "right"}
        pairs = [src.read() for _ in range(N - 1)]  # the first frame went to negotiation
        with pytest.raises(SourceError) as e:
            src.read(timeout=1.0)
    for k, p in enumerate(pairs):
        assert p.index == k and decode_index(p.left) == decode_index(p.right) == k + 1
        assert decode_side(p.left) == "left" and decode_side(p.right) == "right"
    assert "stopped delivering" in str(e.value) and e.value.side == "left"
    assert src.events.total("late") == 0


class FakeCamera:
    """A VideoCapture-like camera: paced, with its own clock, and able to misbehave."""

    def __init__(self, side: str, *, fps: float = 200.0, clock_rate: float = 1.0,
                 stop_after: int | None = None, stop_mode: str = "block",
                 skip: dict[int, int] | None = None, opened: bool = True):
        """``skip[g] = k``: before the g-th grab the camera lost k frames."""
        self.side, self.fps, self.clock_rate = side, fps, clock_rate
        self.stop_after, self.stop_mode = stop_after, stop_mode
        self.skip = skip or {}
        self.opened = opened
        self.n = -1  # camera frame number of the last grab
        self.grabs = 0
        self.t0: float | None = None
        self.unblock = threading.Event()
        self.released = False

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return self.opened

    def set(self, prop, value):
        return False  # like many webcams: requests ignored

    def get(self, prop):
        return {cv2.CAP_PROP_FRAME_WIDTH: W, cv2.CAP_PROP_FRAME_HEIGHT: H,
                cv2.CAP_PROP_FPS: self.fps,
                cv2.CAP_PROP_FOURCC: cv2.VideoWriter_fourcc(*"YUYV"),
                cv2.CAP_PROP_POS_MSEC: 1000.0 * (self.n + 1) / self.fps * self.clock_rate,
                }.get(prop, 0.0)

    def grab(self):
        if self.stop_after is not None and self.grabs >= self.stop_after:
            if self.stop_mode == "block":
                self.unblock.wait(30)
            return False
        # paced in real time (so the capture thread does not spin); the camera's own clock
        # (POS_MSEC) counts its frames, lost ones (``skip``) included
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now
        time.sleep(max(0.0, self.t0 + self.grabs / self.fps - now))
        self.grabs += 1
        self.n += 1 + self.skip.get(self.grabs, 0)
        return True

    def retrieve(self):
        return True, pattern_frame(self.n, self.side)

    def release(self):
        self.released = True


KEEP_ALL = 1000  # a queue no test fills: a busy machine's slow reads lose no pair


def fake_pair(**right_kwargs):
    cams = {0: FakeCamera("left"), 1: FakeCamera("right", **right_kwargs)}
    return cams, (lambda i: cams[i])


def test_fake_camera_that_blocks_mid_take_times_out_naming_the_side():
    cams, factory = fake_pair(stop_after=12)
    src = open_stereo(0, 1, capture_factory=factory, timeout=0.5, queue_size=KEEP_ALL)
    try:
        got = []
        t0 = time.monotonic()
        with pytest.raises(SourceError) as e:
            while True:
                got.append(src.read().index)
        waited = time.monotonic() - t0
        assert e.value.side == "right" and "stopped delivering" in str(e.value)
        assert "no frame for 0.5 s" in str(e.value) and "grab" in str(e.value)
        assert got == list(range(11))  # every pair before the stall was delivered
        assert waited < 0.5 + 11 / 200 + 1.0  # within the timeout: no hang
        t0 = time.monotonic()
        src.close()
        assert time.monotonic() - t0 < 2.0
    finally:
        cams[1].unblock.set()
    src._worker.thread.join(2.0)
    assert not src._worker.thread.is_alive() and cams[0].released and cams[1].released


def test_fake_camera_that_fails_reports_and_loses_nothing():
    cams, factory = fake_pair(stop_after=8, stop_mode="fail")
    with open_stereo(0, 1, capture_factory=factory, timeout=2.0, queue_size=KEEP_ALL) as src:
        got = []
        with pytest.raises(SourceError) as e:
            while True:
                got.append(src.read().index)
        assert got == list(range(7))
        assert e.value.side == "right" and "grab failed after 7 pairs" in str(e.value)
        with pytest.raises(SourceError, match="grab failed"):
            src.read()  # the failure is sticky


def test_dropped_frames_and_clock_drift_are_events_not_errors():
    cams, factory = fake_pair(skip={20: 3, 40: 1})
    with open_stereo(0, 1, capture_factory=factory, fps=200, queue_size=KEEP_ALL) as src:
        pairs = [src.read() for _ in range(60)]
    dropped = src.events.of("dropped")
    assert [(e.side, e.count) for e in dropped] == [("right", 3), ("right", 1)]
    assert dropped[0].value == pytest.approx(4 / 200, rel=0.01)
    assert "camera" in dropped[0].message and "Fix:" in dropped[0].message
    assert src.events.total("dropped", "left") == 0 and src.events.total("dropped") == 4
    assert [p.index for p in pairs] == list(range(60))
    # Frames the right camera lost put it ahead of the left: the skew grows by the lost
    # frames (3, then 4 periods), reported from the pair where it happened.
    skews = src.events.of("skew")
    assert skews[0].index == dropped[0].index
    assert skews[0].value == pytest.approx(3 / 200, abs=1e-6)
    assert src.events.max_skew_drift == pytest.approx(4 / 200, abs=1e-6)
    assert pairs[30].skew - pairs[10].skew == pytest.approx(3 / 200, abs=1e-6)

    cams, factory = fake_pair(clock_rate=1.03)  # the right camera's clock runs 3% fast
    with open_stereo(0, 1, capture_factory=factory, fps=200, queue_size=KEEP_ALL) as src:
        pairs = [src.read() for _ in range(100)]
    skews = src.events.of("skew")
    assert len(skews) >= 3
    assert all(b.value > a.value > 0 for a, b in zip(skews, skews[1:], strict=False))
    expected = 0.03 * (pairs[-1].index - 4) / 200  # drift since the baseline (median pair)
    assert src.events.max_skew_drift == pytest.approx(expected, rel=0.25)
    assert "skew between the cameras drifted" in src.events.summary()
    assert not src.events.of("dropped")


def test_a_late_consumer_loses_old_pairs_not_the_newest():
    cams, factory = fake_pair()
    with open_stereo(0, 1, capture_factory=factory, queue_size=1) as src:
        first = src.read()
        time.sleep(0.1)  # about 20 camera frames pass
        newer = src.read()
    assert newer.index - first.index > 5
    assert decode_index(newer.left) == decode_index(newer.right)
    late = src.events.of("late")
    assert len(late) == 1 and late[0].count == newer.index - first.index - 1
    assert late[0].index == newer.index and "slower than the cameras" in late[0].message


def test_an_fps_override_stamps_video_frames_by_its_own_clock(videos):
    """``fps=`` (golem track --fps) on 30 fps videos read at 60: frames are stamped
    index / 60, not by the file's clock (which made every gap look like a dropped frame)."""
    with open_stereo(*videos["FFV1"], fps=60.0) as s:
        pairs = list(s)
    assert len(pairs) == N and s.fps == 60.0
    assert [p.t_left for p in pairs[:3]] == pytest.approx([0.0, 1 / 60, 2 / 60])
    assert not s.events.of("dropped") and not s.events.of("skew")


def test_a_side_that_ends_early_ends_the_take_when_the_mismatch_is_allowed(videos, tmp_path):
    """A right video truncated mid-take (its header still promising every frame): refused
    with the frame count to stop at, or, with ``allow_length_mismatch``, the take ends with
    the shorter side and says so."""
    left = videos["FFV1"][0]
    data = videos["MJPG"][1].read_bytes()
    cut = tmp_path / "right_cut.avi"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with open_stereo(left, cut, allow_length_mismatch=True) as s:
        n = sum(1 for _ in s)
    assert 0 < n < N and s.frame_count == n and s.events.of("length")
    with pytest.raises(SourceError, match=rf"--stop {n}, or --allow-length-mismatch"):
        with open_stereo(left, cut) as s:
            list(s)


def test_a_folder_sequence_skips_hidden_files(tmp_path):
    """macOS leaves ``._0001.png`` beside each image on foreign disks: not frames."""
    write_images(tmp_path / "seq", "left", n=5)
    for f in list((tmp_path / "seq").iterdir()):
        (tmp_path / "seq" / f"._{f.name}").write_bytes(b"\x00\x05\x16\x07")
    assert len(expand_image_pattern(tmp_path / "seq")) == 5


def test_a_camera_that_hangs_while_opening_is_named_with_its_own_fix(videos, monkeypatch):
    """The right camera never finishes opening: the source gives up after ``open_timeout``
    naming that camera, and the fix is the one for its index (not the left one's)."""
    from golem_addon.tracking.sources import cameras

    real, gate = cv2.VideoCapture, threading.Event()

    def factory(i):
        if i == 5:
            gate.wait(5.0)  # hangs (until the test lets it go)
        return real(str(videos["FFV1"][0]))

    monkeypatch.setattr(cameras, "_camera_open_fix", lambda index: f"fix for index {index}")
    t0 = time.monotonic()
    try:
        with pytest.raises(SourceError) as e:
            CameraStereoSource(2, 5, capture_factory=factory, open_timeout=0.5)
        assert time.monotonic() - t0 < 3
    finally:
        gate.set()  # let the capture thread finish and release its captures
        for t in threading.enumerate():
            if t.name.startswith("golem-cameras"):
                t.join(timeout=5.0)
    assert e.value.side == "right" and "camera index 5 did not finish" in str(e.value)
    assert e.value.fix == "fix for index 5"


class _RacyLateCount:
    """The camera worker as the reader sees it while the capture thread keeps overwriting
    pairs: every look at ``late`` finds one more pair overwritten than the look before
    (the capture thread increments it between any two reads)."""

    def __init__(self, worker):
        self._worker, self._late = worker, 0

    @property
    def late(self):
        self._late += 1
        return self._late

    def __getattr__(self, name):
        return getattr(self._worker, name)


def test_late_pairs_counted_while_the_capture_thread_overwrites_are_all_reported():
    """The late count is read once per read: an increment landing between two reads of
    it was marked as seen but never reported (the race of ``w.late - seen, w.late``)."""
    cams, factory = fake_pair()
    with open_stereo(0, 1, capture_factory=factory, queue_size=KEEP_ALL) as src:
        src._worker = _RacyLateCount(src._worker)
        for _ in range(5):
            src.read()
        seen = src._late_seen
    assert seen >= 5 and src.events.total("late") == seen


def test_a_printf_width_is_a_minimum_like_printf(tmp_path):
    """``%04d`` writes 9999, then 10000: frames past 9999 belong to the sequence, in
    numeric order; a longer name with a leading zero is not what %04d writes."""
    img = pattern_frame(0, "left")
    for n in (9998, 9999, 10000, 10001):
        cv2.imwrite(str(tmp_path / f"l_{n:04d}.png"), img)
    cv2.imwrite(str(tmp_path / "l_09997.png"), img)  # %05d's, not %04d's
    names = [Path(f).name for f in expand_image_pattern(tmp_path / "l_%04d.png")]
    assert names == ["l_9998.png", "l_9999.png", "l_10000.png", "l_10001.png"]
    assert [Path(f).name for f in expand_image_pattern(tmp_path / "l_%05d.png")] == [
        "l_09997.png", "l_10000.png", "l_10001.png"]


class FormatCamera(FakeCamera):
    """A fake camera delivering its frames in another pixel format (``convert(bgr8)``)."""

    def __init__(self, side: str, convert, **kwargs):
        super().__init__(side, **kwargs)
        self.convert = convert

    def retrieve(self):
        ok, frame = super().retrieve()
        return ok, self.convert(frame)


def test_camera_frames_become_8_bit_bgr():
    """BGRA and 16-bit frames (a camera or backend that does not convert) reach the
    tracker as the 8-bit BGR it works on, the 16-bit ones with a settings event; a pixel
    format that cannot be converted is refused at once, naming it."""
    formats = {
        "BGRA": (lambda f: cv2.cvtColor(f, cv2.COLOR_BGR2BGRA), False),
        "16-bit BGR": (lambda f: f.astype(np.uint16) * 257, True),
        "16-bit gray": (lambda f: cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).astype(np.uint16) * 257,
                        True),
    }
    for name, (convert, sixteen) in formats.items():
        cams = {0: FakeCamera("left"), 1: FormatCamera("right", convert)}
        with open_stereo(0, 1, capture_factory=cams.__getitem__, queue_size=KEEP_ALL) as src:
            pairs = [src.read() for _ in range(3)]
        for p in pairs:
            assert p.right.shape == (H, W, 3) and p.right.dtype == np.uint8, name
            expected = convert(pattern_frame(decode_index(p.left), "right"))
            if expected.dtype == np.uint16:
                expected = (expected // 257).astype(np.uint8)
            if expected.ndim == 2:
                expected = cv2.cvtColor(expected, cv2.COLOR_GRAY2BGR)
            assert np.array_equal(p.right, expected[:, :, :3]), name
            assert decode_index(p.right) == decode_index(p.left), name
        notes = [e for e in src.events.of("settings", "right") if "16-bit" in e.message]
        assert len(notes) == int(sixteen), name
    cams = {0: FakeCamera("left"),
            1: FormatCamera("right", lambda f: f.astype(np.float32) / 255)}
    with pytest.raises(SourceError) as e:
        open_stereo(0, 1, capture_factory=cams.__getitem__)
    assert e.value.side == "right" and "32-bit floating-point, 3 channels" in str(e.value)
    assert "MJPG" in e.value.fix


def test_16_bit_image_sequences_are_read_at_their_data_bit_depth(tmp_path):
    """12-bit data in 16-bit PNG and TIFF files (a machine-vision camera's export) reads
    as the 8-bit images it shows, not divided by 256 into near black; full 16-bit images
    read as they are; an image brighter than the first ones is clipped with a warning, and
    floating-point images are refused naming the file and the fix."""
    def to12(img):
        return np.round(img * (4095 / 255)).astype(np.uint16)

    for ext in ("png", "tif"):
        d = tmp_path / ext
        d.mkdir()
        for i in range(4):
            cv2.imwrite(str(d / f"l_{i:04d}.{ext}"), to12(pattern_frame(i, "left")))
            cv2.imwrite(str(d / f"r_{i:04d}.{ext}"), to12(pattern_frame(i, "right")))
        with open_stereo(d / f"l_%04d.{ext}", d / f"r_%04d.{ext}") as src:
            pairs = list(src)
        assert len(pairs) == 4
        for i, p in enumerate(pairs):
            assert p.left.dtype == np.uint8 and np.array_equal(p.left, pattern_frame(i, "left"))
            assert np.array_equal(p.right, pattern_frame(i, "right"))
        (ev,) = src.events.of("settings")
        assert ev.side is None and "12-bit" in ev.message and "4095" in ev.message
    d = tmp_path / "full"
    d.mkdir()
    for i in range(3):
        for side in ("left", "right"):
            cv2.imwrite(str(d / f"{side}_{i:04d}.png"), pattern_frame(i, side).astype(np.uint16)
                        * 257)
    # an image brighter than 12 bits between the sampled ones (0, 2, 4, 6, 8 of 9), in a
    # sequence of 12-bit images
    for i in range(4, 9):
        for side, name in (("left", "l"), ("right", "r")):
            cv2.imwrite(str(tmp_path / "png" / f"{name}_{i:04d}.png"),
                        to12(pattern_frame(i, side)))
    cv2.imwrite(str(tmp_path / "png" / "r_0003.png"), pattern_frame(3, "right").astype(
        np.uint16) * 257)
    with open_stereo(d / "left_%04d.png", d / "right_%04d.png") as src:
        pairs = list(src)
    assert all(np.array_equal(p.left, pattern_frame(p.index, "left")) for p in pairs)
    assert not src.events.of("settings")
    with open_stereo(tmp_path / "png" / "l_%04d.png", tmp_path / "png" / "r_%04d.png") as src:
        pairs = list(src)
    (clip,) = [e for e in src.events.of("settings") if "clipped" in e.message]
    assert clip.side == "right" and clip.index == 3 and "r_0003.png" in clip.message
    assert "8-bit" in clip.message
    f = tmp_path / "float"
    f.mkdir()
    for side in ("left", "right"):
        cv2.imwrite(str(f / f"{side}_0000.tif"), pattern_frame(0, side).astype(np.float32))
    with pytest.raises(SourceError) as e:
        open_stereo(f / "left_%04d.tif", f / "right_%04d.tif")
    assert e.value.side == "left" and "left_0000.tif" in str(e.value)
    assert "32-bit floating-point" in str(e.value) and "8- or 16-bit" in e.value.fix


def test_16_bit_depth_is_read_from_images_spread_over_the_sequences(tmp_path):
    """A dark first image (a black start-up frame, a dim room) does not set the depth:
    full-range 16-bit images after a black one read as they are, not as 10-bit data with
    every later image clipped to white; 12-bit data after a black frame reads as 12-bit."""
    def to12(img):
        return np.round(img * (4095 / 255)).astype(np.uint16)

    for name, scale, bits in (("full", lambda f: f.astype(np.uint16) * 257, None),
                              ("twelve", to12, 12)):
        d = tmp_path / name
        d.mkdir()
        for side in ("left", "right"):
            cv2.imwrite(str(d / f"{side}_0000.png"), np.zeros((H, W, 3), np.uint16))
            for i in range(1, 7):
                cv2.imwrite(str(d / f"{side}_{i:04d}.png"), scale(pattern_frame(i, side)))
        with open_stereo(d / "left_%04d.png", d / "right_%04d.png") as src:
            pairs = list(src)
        for p in pairs[1:]:
            assert np.array_equal(p.left, pattern_frame(p.index, "left")), name
            assert np.array_equal(p.right, pattern_frame(p.index, "right")), name
        assert not [e for e in src.events.of("settings") if "clipped" in e.message], name
        depth = [e for e in src.events.of("settings") if "-bit data" in e.message]
        if bits is None:
            assert not depth
        else:
            (ev,) = depth
            assert "read as 12-bit" in ev.message and "10 images sampled" in ev.message
