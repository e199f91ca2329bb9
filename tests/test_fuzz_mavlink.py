"""Fuzzing the daemon's receive path (hypothesis): what a flaky cable or a confused controller can send.

The bytes go through ``protocol.codec.Codec.parse`` (the generated parser, robust mode) and every message
it returns through the daemon's handler (``StopCommander.on_message``), as the link's reader thread does.
Cases: random bytes; real messages of every kind the controller sends (and the daemon's own), truncated,
with bytes flipped, cut into random chunks, mixed with garbage.  Properties: nothing raises, only valid
known messages come out, everything skipped is counted, and the parser finds its way back: clean packets
sent after the damage are decoded.  10,000+ cases in all (~10 s).
"""

from __future__ import annotations

from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_bridge.stop_command import StopCommander
from mowerd.config import LinkConfig, StopConfig
from protocol import encode
from protocol.codec import Codec

_SETTINGS: Any = dict(deadline=None, database=None, derandomize=True,
                      suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
#: clean packets after the damage: a bogus header's claimed length (<= 280 bytes) swallows a dozen, and a
#: 0xFD inside those it swallowed may start another bogus claim, but not forty packets' worth
_RESYNC_HEARTBEATS = 40

_CTL = Codec(1, 1)
_D = _CTL.dialect
_DAEMON = Codec(1, 196)


def _real_packets() -> list[bytes]:
    """One packet of each kind that crosses the cable, from the controller and from the daemon."""
    m, d = _CTL.mav, _D
    out = [
        m.heartbeat_encode(d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_ARDUPILOTMEGA, 129, 10, d.MAV_STATE_ACTIVE),
        m.command_ack_encode(d.MAV_CMD_DO_SET_MODE, d.MAV_RESULT_ACCEPTED, 0, 0, 1, 196),
        m.command_ack_encode(d.MAV_CMD_DO_PAUSE_CONTINUE, d.MAV_RESULT_DENIED, 0, 0, 1, 196),
        m.command_long_encode(1, 196, d.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0),
    ]
    packets = [_CTL.pack(msg) for msg in out]
    status = encode.PerceptionStatus(state=encode.STATE_DEGRADED, stop=True, stop_reason=6, frames=12345)
    packets.append(_DAEMON.pack(encode.status_message(_DAEMON.mav, status)))
    packets.append(_DAEMON.pack(_DAEMON.mav.obstacle_distance_encode(
        1_000_000, 0, [100 + i for i in range(72)], 1, 20, 1200, 1.0, -36.0, 12)))
    return packets


PACKETS = _real_packets()


def _clean_tail() -> bytes:
    """The controller's heartbeats (sequence numbers 0..39), the same bytes every time."""
    ctl = Codec(1, 1)
    hb = ctl.mav.heartbeat_encode(_D.MAV_TYPE_GROUND_ROVER, _D.MAV_AUTOPILOT_ARDUPILOTMEGA, 129, 10,
                                  _D.MAV_STATE_ACTIVE)
    return b"".join(ctl.pack(hb) for _ in range(_RESYNC_HEARTBEATS))


TAIL = _clean_tail()


@st.composite
def damaged_streams(draw: st.DrawFn) -> bytes:
    """A stream of real packets, some truncated or with flipped bytes, garbage between them."""
    parts = []
    for _ in range(draw(st.integers(1, 6))):
        pkt = bytearray(draw(st.sampled_from(PACKETS)))
        how = draw(st.sampled_from(["intact", "truncate", "flip", "garbage"]))
        if how == "truncate":
            pkt = pkt[: draw(st.integers(0, len(pkt) - 1))]
        elif how == "flip":
            for _ in range(draw(st.integers(1, 4))):
                i = draw(st.integers(0, len(pkt) - 1))
                pkt[i] ^= draw(st.integers(1, 255))
        elif how == "garbage":
            pkt = bytearray(draw(st.binary(min_size=1, max_size=64))) + pkt
        parts.append(bytes(pkt))
    return b"".join(parts)


def _feed(data: bytes, cuts: list[int]) -> tuple[Codec, list[Any]]:
    """Parse ``data`` in chunks cut at ``cuts`` through a fresh codec, handing messages to the commander."""
    codec = Codec(1, 196)
    commander = StopCommander(codec.mav, lambda key, msg: None, StopConfig(), LinkConfig())
    msgs: list[Any] = []
    start = 0
    for cut in [*sorted(c % (len(data) + 1) for c in cuts), len(data)]:
        for msg in codec.parse(data[start:cut]):
            commander.on_message(msg)
            msgs.append(msg)
        start = max(start, cut)
    return codec, msgs


def _check(data: bytes, cuts: list[int]) -> None:
    codec, msgs = _feed(data + TAIL, cuts)
    assert all(not m.get_type().startswith(("BAD_DATA", "UNKNOWN_")) for m in msgs)
    assert all(m.get_msgbuf() for m in msgs)  # each one a complete packet
    heartbeats = sum(1 for m in msgs if m.get_type() == "HEARTBEAT")
    assert heartbeats >= 1, codec.stats  # the parser is back in step
    assert msgs[-1].get_type() == "HEARTBEAT" and msgs[-1].get_seq() == _RESYNC_HEARTBEATS - 1
    stats = codec.stats
    assert stats.bytes_received == len(data) + len(TAIL)
    assert stats.messages == len(msgs)


@settings(max_examples=4000, **_SETTINGS)
@given(st.binary(max_size=512), st.lists(st.integers(0, 600), max_size=6))
def test_random_bytes(data: bytes, cuts: list[int]) -> None:
    _check(data, cuts)


@settings(max_examples=6000, **_SETTINGS)
@given(damaged_streams(), st.lists(st.integers(0, 600), max_size=6))
def test_truncated_and_corrupted_real_frames(data: bytes, cuts: list[int]) -> None:
    _check(data, cuts)


def test_intact_frames_cut_anywhere_all_decode() -> None:
    """Control: undamaged packets are all decoded whatever the chunking (the fuzz checks could not pass
    on a parser that drops everything)."""
    stream = b"".join(PACKETS)
    for cut in range(0, len(stream) + 1, 7):
        _, msgs = _feed(stream, [cut])
        assert [m.get_type() for m in msgs] == ["HEARTBEAT", "COMMAND_ACK", "COMMAND_ACK", "COMMAND_LONG",
                                                 "MOWER_PERCEPTION_STATUS", "OBSTACLE_DISTANCE"]
