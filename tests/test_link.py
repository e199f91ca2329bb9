"""The link: two-lane writer queue, pyserial over real pseudo-terminals, reopening with back-off."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import pytest
import serial
from pty_peer import Peer, wait_until

from firmware_bridge.connection import Connection
from firmware_bridge.link import open_link
from firmware_bridge.null_modem import NullModem
from firmware_bridge.serial_link import SerialLink
from firmware_bridge.writer import PRIORITY, TELEMETRY, OutboundQueue
from mowerd.errors import ConfigError, LinkError
from protocol import encode
from protocol.codec import Codec

# ------------------------------------------------------------------ the queue


def test_priority_lane_goes_first_and_telemetry_drops_oldest() -> None:
    q = OutboundQueue(telemetry_max=3)
    for i in range(5):
        q.put_telemetry(bytes([i]))
    q.put_priority("command", b"stop")
    assert q.dropped_telemetry == 2
    first = q.get(0.1)
    assert first is not None and (first.lane, first.data) == (PRIORITY, b"stop")
    rest = [q.get(0.1) for _ in range(3)]
    assert [(o.lane, o.data) for o in rest if o] == [(TELEMETRY, b"\x02"), (TELEMETRY, b"\x03"), (TELEMETRY, b"\x04")]
    assert q.get(0.01) is None


def test_priority_items_are_never_dropped_a_newer_copy_replaces_the_pending_one() -> None:
    q = OutboundQueue(telemetry_max=1)
    q.put_priority("command", b"stop-1")
    q.put_priority("status", b"status-1")
    q.put_priority("command", b"stop-2")
    for _ in range(100):
        q.put_telemetry(b"t")
    got = [q.get(0.1) for _ in range(3)]
    assert [o.data for o in got if o] == [b"stop-2", b"status-1", b"t"]
    # a failed write is put back in front
    q.put_priority("status", b"status-2")
    assert got[0] is not None
    q.requeue_priority(got[0])
    again = q.get(0.1)
    assert again is not None and again.data == b"stop-2"


# ------------------------------------------------------------------ link backends


def test_open_link_picks_the_serial_backend_for_paths_and_urls() -> None:
    for spec in ("/dev/ttyACM0", "/dev/serial/by-id/usb-x", "socket://localhost:5760", "serial:/dev/pts/3"):
        link = open_link(spec, 57600)
        assert isinstance(link, SerialLink) and link.baud == 57600
    assert open_link("serial:/dev/pts/3").port == "/dev/pts/3"
    assert open_link("socket://localhost:5760").port == "socket://localhost:5760"
    with pytest.raises(ConfigError):
        open_link("")


def test_a_port_that_does_not_exist_is_a_one_line_link_error(tmp_path: Path) -> None:
    link = open_link(str(tmp_path / "ttyUSB9"))
    with pytest.raises(LinkError, match="ttyUSB9: cannot open") as info:
        link.open()
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------ the connection over a real pty pair


def test_stop_command_overtakes_queued_telemetry(tmp_path: Path) -> None:
    with NullModem(tmp_path) as nm:
        peer = Peer(nm.port_a)
        codec = Codec(1, 196)
        conn = Connection(open_link(nm.port_b), codec, telemetry_queue_messages=500)
        with conn:
            assert conn.wait_connected(3.0)
            hb = encode.heartbeat(codec.mav)
            for _ in range(300):
                conn.send(hb)
            conn.send_priority("command", codec.mav.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0))
            # what the link had written when the command was queued (the paced link lets ~nothing out of
            # the 300 at once; a loaded machine is slower to queue them, and some leave meanwhile)
            written = conn.stats.sent_messages
            assert written < 200, "the telemetry was written before the command could overtake it"
            assert wait_until(lambda: "COMMAND_LONG" in peer.types())
            # besides those, at most the packet being written when the command was queued goes before it
            assert peer.types().index("COMMAND_LONG") <= written + 1
            assert wait_until(lambda: len(peer.msgs) == 301)
        peer.close()


def test_telemetry_is_dropped_oldest_first_when_the_port_cannot_keep_up(tmp_path: Path) -> None:
    with NullModem(tmp_path) as nm:
        peer = Peer(nm.port_a)
        codec = Codec(1, 196)
        conn = Connection(open_link(nm.port_b, 9600), codec, telemetry_queue_messages=8)
        with conn:
            assert conn.wait_connected(3.0)
            # queue 200 packets (as telemetry) in well under a millisecond: faster than any port drains them
            packets = [codec.pack(encode.status_message(codec.mav, encode.PerceptionStatus(frames=i)))
                       for i in range(200)]
            for packet in packets:
                conn.queue.put_telemetry(packet)
            assert wait_until(lambda: conn.queue.pending() == (0, 0))
            assert wait_until(lambda: peer.types().count("MOWER_PERCEPTION_STATUS") == 200 - conn.queue.dropped_telemetry)
        peer.close()
        frames = [m.frames for m in peer.msgs]
        assert conn.queue.dropped_telemetry > 0
        assert frames == sorted(frames) and frames[-1] == 199  # the newest always survives


def test_missing_port_logs_one_line_and_connects_when_it_appears(tmp_path: Path, caplog) -> None:  # type: ignore[no-untyped-def]
    caplog.set_level(logging.DEBUG, logger="firmware_bridge")
    port = tmp_path / "by-id" / "usb-mower-controller"
    port.parent.mkdir()
    connected = threading.Event()
    codec = Codec(1, 196)
    conn = Connection(open_link(str(port)), codec, on_connect=connected.set)
    with conn:
        time.sleep(2.5)
        warnings = [r for r in caplog.records if r.levelno >= logging.WARNING]
        assert len(warnings) == 1 and "usb-mower-controller: cannot open" in warnings[0].getMessage()
        # back-off 0.1, 0.2, 0.4, 0.8, 1.0 (capped): 5-6 attempts in 2.5 s, not hundreds
        assert 3 <= conn.stats.open_failures <= 7
        with NullModem(tmp_path / "modem") as nm:
            port.symlink_to(nm.port_b)
            t = time.monotonic()
            assert connected.wait(1.5)
            assert time.monotonic() - t <= 1.5  # the back-off is capped at 1 s (+ scheduling slack on a busy machine)
            peer = Peer(nm.port_a)
            conn.send_priority("status", encode.status_message(codec.mav, encode.PerceptionStatus()))
            assert wait_until(lambda: "MOWER_PERCEPTION_STATUS" in peer.types())
            peer.close()


def test_unplug_and_replug_reconnects_and_announces_itself(tmp_path: Path) -> None:
    with NullModem(tmp_path) as nm:
        peer = Peer(nm.port_a)
        codec = Codec(1, 196)
        connects: list[float] = []

        def on_connect() -> None:
            connects.append(time.monotonic())
            conn.send_priority("status", encode.status_message(codec.mav, encode.PerceptionStatus(frames=len(connects))))

        conn = Connection(open_link(nm.port_b), codec, on_connect=on_connect)
        with conn:
            assert wait_until(lambda: len(peer.msgs) == 1)
            nm.unplug("b")
            assert wait_until(lambda: not conn.connected)
            # telemetry sent while unplugged is stale by the time the cable is back
            for _ in range(5):
                conn.send(encode.heartbeat(codec.mav))
            time.sleep(0.5)
            nm.replug("b")
            t = time.monotonic()
            assert wait_until(lambda: len(connects) == 2, 2.0)
            assert connects[1] - t <= 1.5
            assert wait_until(lambda: len(peer.msgs) >= 2)
            time.sleep(0.2)
        peer.close()
        assert peer.types() == ["MOWER_PERCEPTION_STATUS", "MOWER_PERCEPTION_STATUS"]
        assert [m.frames for m in peer.msgs] == [1, 2]
        assert conn.stats.losses == 1 and conn.stats.connects == 2


def test_garbage_from_the_peer_is_counted_and_skipped(tmp_path: Path) -> None:
    with NullModem(tmp_path) as nm:
        got: list = []
        codec = Codec(1, 196)
        conn = Connection(open_link(nm.port_b), codec, on_message=got.append)
        other = Codec(1, 1)
        with conn, serial.Serial(nm.port_a, 115200) as ser:
            assert conn.wait_connected(3.0)
            junk = bytes(range(0, 0xFD)) * 2  # no MAVLink start byte in it
            ser.write(junk + other.pack(encode.heartbeat(other.mav)) + junk + other.pack(encode.heartbeat(other.mav)))
            assert wait_until(lambda: len(got) == 2)
        assert codec.stats.garbage_bytes == 2 * len(junk)
        assert [m.get_type() for m in got] == ["HEARTBEAT", "HEARTBEAT"]


def test_pyserial_socket_url_carries_mavlink_both_ways() -> None:
    import socket

    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    got: list = []
    codec = Codec(1, 196)
    conn = Connection(open_link(f"socket://127.0.0.1:{port}"), codec, on_message=got.append)
    with conn:
        server.settimeout(3.0)
        peer, _ = server.accept()
        assert conn.wait_connected(3.0)
        other = Codec(1, 1)
        peer.sendall(other.pack(encode.heartbeat(other.mav)))
        conn.send_priority("status", encode.status_message(codec.mav, encode.PerceptionStatus(frames=5)))
        peer.settimeout(3.0)
        received = other.parse(peer.recv(4096))
        assert wait_until(lambda: len(got) == 1)
        peer.close()
    server.close()
    assert [m.get_type() for m in received] == ["MOWER_PERCEPTION_STATUS"] and received[0].frames == 5
    assert got[0].get_type() == "HEARTBEAT"


def test_link_config_rejects_values_the_controller_cannot_live_with(tmp_path: Path) -> None:
    from mowerd.config import LinkConfig
    from mowerd.config_loader import load_config

    for bad in ({"status_rate_hz": 1.0}, {"system_id": 0}, {"max_distance_cm": 10}, {"telemetry_queue_messages": 0},
                {"reconnect_initial_backoff_s": 2.0}, {"max_obstacle_messages": 300}):
        with pytest.raises(ValueError):
            LinkConfig(**bad)  # type: ignore[arg-type]
    toml = tmp_path / "mowerd.toml"
    toml.write_text("[link]\nstatus_rate_hz = 1.0\n")
    with pytest.raises(ConfigError, match=r"mowerd.toml.*\[link\] status_rate_hz.*2 Hz"):
        load_config(str(toml), environ={})
