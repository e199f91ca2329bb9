"""RecordingWriter + ReplaySource: bit-exact round trip, interrupted recordings, validation, loop and pacing."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from camera.frames import StereoFrame
from camera.recording import RecordingWriter
from camera.replay import ReplaySource
from camera.source import open_source
from camera.synthetic import Scene, SyntheticSource, oakd_calibration, render
from mowerd.errors import ConfigError, RecordingError

SMALL = oakd_calibration(320, 200)


def _frames(n: int, color: bool = False) -> list[StereoFrame]:
    return [
        render(Scene(seed=i, color=color), SMALL, supersample=1, index=i, timestamp_ns=1_000_000_000 + i * 33_333_333)
        for i in range(n)
    ]


@pytest.mark.parametrize("color", [False, True])
def test_round_trip_is_bit_exact(tmp_path, color):
    frames = _frames(3, color)
    with_rgb = frames[1]
    with_rgb.color = np.full((100, 160, 3), 77, np.uint8)  # an optional colour-camera frame
    out = tmp_path / "rec"
    with RecordingWriter(out, SMALL) as writer:
        names = [writer.write(f) for f in frames]
    assert names == ["000000.png", "000001.png", "000002.png"]
    assert (out / "frames.csv").read_text().splitlines() == [
        "index,timestamp_ns", "0,1000000000", "1,1033333333", "2,1066666666"
    ]
    src = ReplaySource(out)
    assert src.calibration == SMALL
    back = list(src)
    assert len(back) == 3
    for a, b in zip(frames, back, strict=True):
        assert b.index == a.index and b.timestamp_ns == a.timestamp_ns
        assert b.left.dtype == np.uint8 and np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert back[0].color is None and np.array_equal(back[1].color, with_rgb.color)


def test_writer_refuses_non_empty_folder_and_bad_frames(tmp_path):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "notes.txt").write_text("keep me")
    with pytest.raises(RecordingError, match="folder is not empty"):
        RecordingWriter(tmp_path / "old", SMALL)
    assert (tmp_path / "old" / "notes.txt").read_text() == "keep me"
    (tmp_path / "file").write_text("x")
    with pytest.raises(RecordingError, match="not a folder"):
        RecordingWriter(tmp_path / "file", SMALL)
    writer = RecordingWriter(tmp_path / "new", SMALL)
    big = render(Scene(), oakd_calibration(), supersample=1)
    with pytest.raises(RecordingError, match=r"left/000000.png: image size 640x400 differs .* 320x200"):
        writer.write(big)
    f = _frames(1)[0]
    f.right = None
    with pytest.raises(RecordingError, match="neither a right image nor depth"):
        writer.write(f)
    f = _frames(1)[0]
    f.left = f.left.astype(np.uint16)
    with pytest.raises(RecordingError, match="must be 8-bit"):
        writer.write(f)
    good = _frames(1)[0]
    writer.write(good)
    with pytest.raises(RecordingError, match="frame 1: timestamp_ns must increase"):
        writer.write(good)  # the same capture twice would make frames.csv unreadable
    writer.close()
    assert len(ReplaySource(tmp_path / "new")) == 1


def test_interrupted_recording_stays_readable(tmp_path):
    """A writer killed between a frame's PNGs and its frames.csv row leaves the earlier frames readable."""
    out = tmp_path / "rec"
    frames = _frames(3)
    writer = RecordingWriter(out, SMALL)
    for f in frames[:2]:
        writer.write(f)
    # the third frame got as far as its left PNG (as a crash would leave it)
    cv2.imwrite(str(out / "left" / "000002.png"), frames[2].left)
    (out / "right" / "000002.tmp.png").write_bytes(b"\x89PNG partial")
    src = ReplaySource(out)
    assert [f.index for f in src] == [0, 1]


def test_without_frames_csv_frames_are_100ms_apart(tmp_path):
    out = tmp_path / "rec"
    with RecordingWriter(out, SMALL) as writer:
        for f in _frames(3):
            writer.write(f)
    (out / "frames.csv").unlink()
    assert [f.timestamp_ns for f in ReplaySource(out)] == [0, 100_000_000, 200_000_000]


@pytest.mark.parametrize(
    ("csv", "message"),
    [
        ("index,timestamp_ns\n0,0\n1,abc\n2,2\n", "frames.csv line 3: field 'timestamp_ns' must be a non-negative integer"),
        ("index,timestamp_ns\n0,0\n1\n2,2\n", "frames.csv line 3: expected 2 fields"),
        ("index,timestamp_ns\n0,0\n-1,5\n2,2\n", "frames.csv line 3: field 'index' must be a non-negative integer"),
        ("idx,time\n0,0\n1,1\n2,2\n", "frames.csv line 1: header must be 'index,timestamp_ns'"),
        ("index,timestamp_ns\n0,0\n0,1\n2,2\n", "frames.csv line 3: field 'index' 0 appears twice"),
        ("index,timestamp_ns\n0,0\n2,200\n", "frames.csv: no row for frame"),
        ("index,timestamp_ns\n0,0\n1,500\n2,400\n", "field 'timestamp_ns' of frame 2 must increase"),
    ],
)
def test_bad_frames_csv(tmp_path, csv, message):
    out = tmp_path / "rec"
    with RecordingWriter(out, SMALL) as writer:
        for f in _frames(3):
            writer.write(f)
    (out / "frames.csv").write_text(csv)
    with pytest.raises(RecordingError, match=message):
        ReplaySource(out)


def test_csv_row_without_files_and_extra_files(tmp_path):
    out = tmp_path / "rec"
    with RecordingWriter(out, SMALL) as writer:
        for f in _frames(3):
            writer.write(f)
    (out / "left" / "000001.png").unlink()
    (out / "right" / "000001.png").unlink()
    with pytest.raises(RecordingError, match=r"row for frame 1 but .*left/000001.png is missing"):
        ReplaySource(out)


def test_loop_and_pacing_with_an_injected_clock(tmp_path):
    out = tmp_path / "rec"
    with RecordingWriter(out, SMALL) as writer:
        for f in _frames(2):
            writer.write(f)
    now = [50.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    src = ReplaySource(out, loop=True, pace=True, clock=lambda: now[0], sleep=sleep)
    got = [src.read() for _ in range(5)]
    assert [f.index for f in got] == [0, 1, 2, 3, 4]
    ts = [f.timestamp_ns for f in got]
    assert all(b > a for a, b in zip(ts, ts[1:], strict=False))  # time never goes backwards on a loop
    assert slept == pytest.approx([0.033333333] * 4)  # real time at the recorded spacing
    slept.clear()
    fixed = ReplaySource(out, pace=True, fps=5.0, clock=lambda: now[0], sleep=sleep)
    assert len(list(fixed)) == 2 and slept == pytest.approx([0.2])


def test_open_source_replay_spec(tmp_path):
    out = tmp_path / "rec"
    with RecordingWriter(out, SMALL) as writer:
        writer.write(_frames(1)[0])
    src = open_source(f"replay:{out}?loop=1")
    assert isinstance(src, ReplaySource) and src.loop and not src.pace
    assert src.read() is not None and src.read() is not None
    with pytest.raises(ConfigError, match="unknown parameter 'speed'"):
        open_source(f"replay:{out}?speed=2")


def test_make_recording_matches_the_synthetic_source(tmp_path):
    from mowerd.cli import main

    out = tmp_path / "made"
    assert main(["make-recording", str(out), "--scene", "empty", "--frames", "2", "--seed", "5"]) == 0
    direct = list(SyntheticSource("empty", frames=2, seed=5))
    replayed = list(ReplaySource(out))
    assert json.loads((out / "calibration.json").read_text())["fx"] == pytest.approx(441.25)
    for a, b in zip(direct, replayed, strict=True):
        assert np.array_equal(a.left, b.left) and a.timestamp_ns == b.timestamp_ns
    assert main(["make-recording", str(out), "--scene", "empty", "--frames", "2"]) == 2  # refuses to overwrite
    shutil.rmtree(out)
    assert main(["make-recording", str(out), "--scene", "nope"]) == 2


def test_read_ahead_delivers_the_same_frames_across_a_loop_and_errors_at_the_damaged_frame(tmp_path):
    frames = _frames(3)
    out = tmp_path / "rec"
    with RecordingWriter(out, SMALL) as writer:
        for f in frames:
            writer.write(f)
    src = ReplaySource(out, loop=True)
    got = [src.read() for _ in range(7)]  # 0 1 2 0 1 2 0: the read-ahead wraps with the loop
    src.close()
    for i, b in enumerate(got):
        assert b is not None and b.index == i
        assert np.array_equal(b.left, frames[i % 3].left) and np.array_equal(b.right, frames[i % 3].right)
    # frame 1's image data damaged (its header intact): frame 0 is delivered, and the error of frame 1's
    # read-ahead surfaces at frame 1's read, as the one-line error naming the file
    damaged = out / "right" / "000001.png"
    data = bytearray(damaged.read_bytes())
    data[-20] ^= 0xFF  # inside the last IDAT chunk or its CRC
    damaged.write_bytes(bytes(data))
    src = ReplaySource(out)
    first = src.read()
    assert first is not None and first.index == 0
    with pytest.raises(RecordingError, match=r"right/000001\.png"):
        src.read()
    src.close()
