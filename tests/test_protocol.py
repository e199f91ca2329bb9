"""The dialect, its generated bindings and the perception -> MAVLink encoders, decoded by pymavlink itself."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as std

from camera.frames import Calibration, Mount
from mowerd.config import LinkConfig
from mowerd.errors import ConfigError
from perception.result import FrameResult, Obstacle
from protocol import build, encode
from protocol.codec import Codec, dialect, load_signing_key

# a 640x400 camera with exactly 72 degrees of horizontal field of view: sectors are 1 degree wide
FX_72 = 320.0 / math.tan(math.radians(36.0))
CALIB = Calibration(640, 400, FX_72, FX_72, 320.0, 200.0, 0.075, Mount(0.3))
LINK = LinkConfig()


def _obstacle(distance: float, lo: float, hi: float, **kw: object) -> Obstacle:
    return Obstacle(
        id=kw.pop("id", 7),  # type: ignore[arg-type]
        distance_m=distance,
        bearing_deg=(lo + hi) / 2,
        width_m=0.5,
        height_m=0.4,
        bbox=(0, 0, 1, 1),
        confidence=0.9,
        bearing_min_deg=lo,
        bearing_max_deg=hi,
        **kw,  # type: ignore[arg-type]
    )


def _decode_std(data: bytes) -> list:
    parser = std.MAVLink(None)
    parser.robust_parsing = True
    return parser.parse_buffer(data) or []


# ------------------------------------------------------------------ generated code


def test_generated_bindings_are_not_stale() -> None:
    assert not build.is_stale(), "protocol/generated is stale: run `make generate`"


def test_generated_bindings_equal_a_fresh_generation(tmp_path: Path) -> None:
    build.generate(tmp_path / "gen")
    fresh = (tmp_path / "gen" / "mower.py").read_text()
    assert fresh == (build.GENERATED_DIR / "mower.py").read_text(), "run `make generate`"


def test_staleness_is_detected_when_the_xml_changes(tmp_path: Path) -> None:
    xml = tmp_path / "mower.xml"
    xml.write_text(build.XML_PATH.read_text().replace("Confidence 0..1.", "Confidence, 0 to 1."))
    assert build.is_stale(build.GENERATED_DIR, xml)
    assert not build.is_stale(build.GENERATED_DIR, build.XML_PATH)


def test_dialect_ids_are_in_a_free_range_and_enums_match_the_encoder() -> None:
    d = dialect()
    ids = {d.MAVLINK_MSG_ID_MOWER_OBSTACLE, d.MAVLINK_MSG_ID_MOWER_PERCEPTION_STATUS}
    assert ids == {44000, 44001}
    for other in (std, apm):
        assert not ids & set(other.mavlink_map), f"ids collide with {other.__name__}"
    assert (encode.STATE_OK, encode.STATE_DEGRADED, encode.STATE_CAMERA_LOST) == (
        d.MOWER_PERCEPTION_STATE_OK, d.MOWER_PERCEPTION_STATE_DEGRADED, d.MOWER_PERCEPTION_STATE_CAMERA_LOST)
    assert (encode.CLASS_UNKNOWN, encode.CLASS_STATIC, encode.CLASS_PEDESTRIAN) == (
        d.MOWER_OBSTACLE_CLASS_UNKNOWN, d.MOWER_OBSTACLE_CLASS_STATIC, d.MOWER_OBSTACLE_CLASS_PEDESTRIAN)
    reasons = [encode.REASON_PEDESTRIAN, encode.REASON_UNSURE, encode.REASON_LATE, encode.REASON_CAMERA_LOST,
               encode.REASON_ERROR, encode.REASON_SHUTDOWN, encode.REASON_NEAR_UNKNOWN]
    assert reasons == [d.MOWER_STOP_REASON_PEDESTRIAN, d.MOWER_STOP_REASON_UNSURE, d.MOWER_STOP_REASON_LATE,
                       d.MOWER_STOP_REASON_CAMERA_LOST, d.MOWER_STOP_REASON_ERROR, d.MOWER_STOP_REASON_SHUTDOWN,
                       d.MOWER_STOP_REASON_NEAR_UNKNOWN]


# ------------------------------------------------------------------ OBSTACLE_DISTANCE


def test_obstacle_fills_exactly_the_sectors_its_bearing_span_covers() -> None:
    codec = Codec(1, 196)
    result = FrameResult(frame=3, timestamp_ns=5_000_000_000, obstacles=[_obstacle(3.0, -10.0, -5.2)])
    (msg,) = _decode_std(codec.pack(encode.obstacle_distance(codec.mav, result, CALIB, LINK)))
    assert msg.get_type() == "OBSTACLE_DISTANCE"
    assert msg.frame == std.MAV_FRAME_BODY_FRD
    assert msg.increment_f == pytest.approx(1.0, abs=1e-5)
    assert msg.angle_offset == pytest.approx(-36.0, abs=1e-4)
    assert (msg.min_distance, msg.max_distance) == (LINK.min_distance_cm, LINK.max_distance_cm)
    assert msg.time_usec == 5_000_000
    assert len(msg.distances) == 72
    for k, value in enumerate(msg.distances):
        left, right = msg.angle_offset + k * msg.increment_f, msg.angle_offset + (k + 1) * msg.increment_f
        covered = right > -10.0 and left < -5.2
        assert value == (300 if covered else LINK.max_distance_cm + 1), f"sector {k} [{left:.1f}, {right:.1f}]"
    assert sum(v == 300 for v in msg.distances) == 5  # [-10,-9] ... [-6,-5]


def test_clear_sectors_are_clear_only_to_the_range_the_frame_resolves() -> None:
    # a frame whose stereo resolves a low obstacle to 8.5 m says so: max_distance 850, clear = 851
    codec = Codec(1, 196)
    near = _obstacle(3.0, -10.0, -5.2, id=1)
    result = FrameResult(frame=0, timestamp_ns=0, obstacles=[near], range_m=8.5)
    (msg,) = _decode_std(codec.pack(encode.obstacle_distance(codec.mav, result, CALIB, LINK)))
    assert msg.max_distance == 850
    assert sorted(set(msg.distances)) == [300, 851]
    # a tall obstacle the perception still reports beyond that range stays in the message
    far = _obstacle(9.5, 10.0, 14.0, id=2)
    result = FrameResult(frame=0, timestamp_ns=0, obstacles=[near, far], range_m=8.5)
    (msg,) = _decode_std(codec.pack(encode.obstacle_distance(codec.mav, result, CALIB, LINK)))
    assert msg.max_distance == 950
    assert sorted(set(msg.distances)) == [300, 950, 951]


def test_nearest_obstacle_wins_where_spans_overlap_and_far_ones_are_clear() -> None:
    near, far = _obstacle(1.5, 0.0, 4.0, id=1), _obstacle(4.0, 2.0, 8.0, id=2)
    beyond = _obstacle(20.0, -20.0, -15.0, id=3)  # farther than max_distance: nothing to report
    result = FrameResult(frame=0, timestamp_ns=0, obstacles=[far, beyond, near])
    d = encode.obstacle_sectors_cm(result, CALIB, LINK)
    assert d[36:40] == [150] * 4 and d[40:44] == [400] * 4
    assert d[16:21] == [LINK.max_distance_cm + 1] * 5


def test_very_close_obstacle_is_clamped_to_min_distance_not_dropped() -> None:
    result = FrameResult(frame=0, timestamp_ns=0, obstacles=[_obstacle(0.05, -1.0, 1.0)])
    d = encode.obstacle_sectors_cm(result, CALIB, LINK)
    assert d[35] == d[36] == LINK.min_distance_cm


def test_sectors_without_depth_or_an_unsure_frame_are_unknown() -> None:
    depth = np.full((400, 640), 4.0, np.float32)
    depth[:, :160] = 0.0  # no depth in the left quarter of the image
    result = FrameResult(frame=0, timestamp_ns=0, obstacles=[_obstacle(2.0, 10.0, 12.0)], depth_m=depth)
    d = encode.obstacle_sectors_cm(result, CALIB, LINK)
    # column 160 is at atan(-160/fx) = -20 degrees, so sectors 0..15 ([-36,-20]) see no depth
    assert d[:15] == [encode.UINT16_MAX] * 15
    assert d[17:40] == [LINK.max_distance_cm + 1] * 23
    assert d[46:48] == [200, 200]
    result.confident = False
    d = encode.obstacle_sectors_cm(result, CALIB, LINK)
    assert d[46:48] == [200, 200]  # the obstacle is still reported ...
    assert all(v == encode.UINT16_MAX for k, v in enumerate(d) if k not in (46, 47))  # ... the rest is unknown


# ------------------------------------------------------------------ DISTANCE_SENSOR, MOWER_OBSTACLE, status


def test_distance_sensor_reports_the_nearest_obstacle_forward() -> None:
    codec = Codec(1, 196)
    result = FrameResult(frame=0, timestamp_ns=0, obstacles=[_obstacle(4.2, 1, 2), _obstacle(2.345, -3, -1)])
    (msg,) = _decode_std(codec.pack(encode.distance_sensor(codec.mav, result, CALIB, LINK, 1234)))
    assert msg.get_type() == "DISTANCE_SENSOR"
    assert msg.current_distance == 234 or msg.current_distance == 235
    assert msg.orientation == std.MAV_SENSOR_ROTATION_NONE
    assert msg.horizontal_fov == pytest.approx(math.radians(72.0), rel=1e-5)
    assert msg.vertical_fov == pytest.approx(math.radians(CALIB.vfov_deg), rel=1e-5)
    assert msg.time_boot_ms == 1234
    clear = FrameResult(frame=1, timestamp_ns=0, obstacles=[])
    (msg,) = _decode_std(codec.pack(encode.distance_sensor(codec.mav, clear, CALIB, LINK, 0)))
    assert msg.current_distance == LINK.max_distance_cm + 1


def test_mower_obstacle_and_status_round_trip_through_the_generated_parser() -> None:
    tx, rx = Codec(1, 196), Codec(1, 1)
    obstacles = [_obstacle(5.0, 1, 3, id=9), _obstacle(2.0, -3, -1, id=4, pedestrian=True)]
    result = FrameResult(frame=12, timestamp_ns=7_000_000, obstacles=obstacles)
    data = b"".join(tx.pack(m) for m in encode.obstacle_messages(tx.mav, result, classified=True))
    status = encode.PerceptionStatus(state=encode.STATE_DEGRADED, stop=True, stop_reason=encode.REASON_LATE,
                                     fps=9.5, latency_ms=320.0, nearest_m=None, frames=12, errors=1)
    data += tx.pack(encode.status_message(tx.mav, status))
    msgs = rx.parse(data)
    assert [m.get_type() for m in msgs] == ["MOWER_OBSTACLE", "MOWER_OBSTACLE", "MOWER_PERCEPTION_STATUS"]
    first, second, st = msgs
    assert (first.track_id, first.index, first.count, first.obstacle_class) == (4, 0, 2, encode.CLASS_PEDESTRIAN)
    assert (second.track_id, second.obstacle_class) == (9, encode.CLASS_STATIC)
    assert second.distance == pytest.approx(5.0) and second.width == pytest.approx(0.5)
    assert (second.bearing_min, second.bearing_max) == (pytest.approx(1.0), pytest.approx(3.0))
    assert (st.state, st.stop, st.stop_reason, st.frames, st.errors) == (1, 1, encode.REASON_LATE, 12, 1)
    assert math.isnan(st.nearest) and st.latency == pytest.approx(320.0)
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 196 for m in msgs)


def test_heartbeat_is_an_onboard_controller_with_invalid_autopilot() -> None:
    codec = Codec(7, 196)
    (msg,) = _decode_std(codec.pack(encode.heartbeat(codec.mav)))
    assert (msg.type, msg.autopilot) == (std.MAV_TYPE_ONBOARD_CONTROLLER, std.MAV_AUTOPILOT_INVALID)
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (7, 196)
    assert msg.get_header().incompat_flags == 0 and msg.get_msgbuf()[0] == 0xFD  # MAVLink 2


# ------------------------------------------------------------------ parser robustness, signing


def test_garbage_and_unknown_messages_are_counted_and_skipped() -> None:
    tx, rx = Codec(1, 196), Codec(1, 1)
    rng = np.random.default_rng(1)
    garbage = bytes(b for b in rng.integers(0, 256, 300, dtype=np.uint8).tobytes() if b not in (0xFD, 0xFE))
    foreign = apm.MAVLink(None, 1, 1).rangefinder_encode(1.5, 0.3).pack(apm.MAVLink(None, 1, 1))
    hb = tx.pack(encode.heartbeat(tx.mav))
    msgs = rx.parse(garbage + hb + foreign + hb)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HEARTBEAT"]
    assert rx.stats.garbage_bytes == len(garbage)
    assert rx.stats.unknown_messages == 1


def test_signed_messages_verify_with_the_key_and_are_rejected_without_it(tmp_path: Path) -> None:
    key_file = tmp_path / "key"
    key_file.write_text(os.urandom(32).hex() + "\n")
    key = load_signing_key(str(key_file))
    tx, good, bad = Codec(1, 196, key), Codec(1, 1, key), Codec(1, 1, bytes(32))
    data = tx.pack(encode.heartbeat(tx.mav))
    assert data[2] & 0x01  # MAVLINK_IFLAG_SIGNED
    (msg,) = good.parse(data)
    assert msg._signed
    assert bad.parse(data) == [] and bad.stats.bad_packets == 1


def test_signing_key_file_errors_name_the_file(tmp_path: Path) -> None:
    raw = tmp_path / "raw"
    raw.write_bytes(bytes(range(32)))
    assert load_signing_key(str(raw)) == bytes(range(32))
    short = tmp_path / "short"
    short.write_text("abcd")
    with pytest.raises(ConfigError, match="short.*2 bytes"):
        load_signing_key(str(short))
    with pytest.raises(ConfigError, match="missing"):
        load_signing_key(str(tmp_path / "missing"))
