"""The link to the motor controller: stop-command latency under load, wire budget, reconnect time.

``python -m bench.link [--quick]`` prints three tables:

1. latency from "stop decided" (the command handed to the connection) to the
   command decoded by the peer, over a real pseudo-terminal null modem paced at
   115200 baud, idle and with the telemetry queue kept full, for the priority
   lane and -- as the baseline it replaces -- the same command queued behind the
   telemetry (FIFO); next to it the wire time of the bytes that may be ahead;
2. bytes per frame on the wire and the share of a 115200 baud port at 10 fps;
3. time from re-plugging the cable to the first (fresh) status at the peer,
   after outages of several lengths (the reopen back-off is capped at 1 s).
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench import quick_flag
from camera.frames import Calibration, Mount
from firmware_bridge.connection import Connection
from firmware_bridge.link import open_link
from firmware_bridge.null_modem import NullModem
from firmware_bridge.peer import CablePeer
from mowerd.config import LinkConfig
from perception.result import FrameResult, Obstacle
from protocol import encode
from protocol.codec import Codec

log = logging.getLogger(__name__)

BAUD = 115200
#: 8N1: 10 bits on the wire per byte
BYTES_PER_S = BAUD / 10
CALIB = Calibration(640, 400, 441.0, 441.0, 320.0, 200.0, 0.075, Mount(0.3))


def _frame(n_obstacles: int) -> FrameResult:
    obstacles = [
        Obstacle(id=i, distance_m=1.0 + i * 0.5, bearing_deg=-30 + i * 4, width_m=0.5, height_m=0.4,
                 bbox=(0, 0, 1, 1), confidence=0.9, bearing_min_deg=-31 + i * 4, bearing_max_deg=-29 + i * 4)
        for i in range(n_obstacles)
    ]
    return FrameResult(frame=0, timestamp_ns=0, obstacles=obstacles)


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def stop_latency(root: Path, lane: str, loaded: bool, samples: int) -> list[float]:
    """``lane``: "priority" (as shipped), "unpaced" (priority lane, telemetry not paced to the wire)
    or "fifo" (the command queued behind the telemetry, unpaced)."""
    with NullModem(root / f"{lane}-{loaded}", baud=BAUD) as nm:
        peer = CablePeer(nm.port_a, baud=BAUD)
        watch = "COMMAND_LONG"
        codec = Codec(1, 196)
        paced = LinkConfig().paced_backlog_ms / 1000.0 if lane == "priority" else 1e9
        conn = Connection(open_link(nm.port_b), codec, telemetry_queue_messages=64, paced_backlog_s=paced)
        stop_feed = threading.Event()
        od = codec.pack(encode.obstacle_distance(codec.mav, _frame(8), CALIB, LinkConfig()))

        def feed() -> None:  # keep the telemetry queue full
            while not stop_feed.is_set():
                if conn.queue.pending()[1] < 64:
                    conn.queue.put_telemetry(od)
                else:
                    time.sleep(0.0005)

        latencies = []
        with conn:
            conn.wait_connected(3.0)
            feeder = threading.Thread(target=feed, daemon=True)
            if loaded:
                feeder.start()
                time.sleep(0.2)
            for i in range(samples):
                msg = codec.mav.command_long_encode(1, 1, 176, i % 256, 1, 4, 0, 0, 0, 0, 0)
                n = len(peer.arrivals(watch))
                t0 = time.monotonic()
                if lane == "priority":
                    conn.send_priority("command", msg)
                else:
                    conn.queue.put_telemetry(codec.pack(msg))
                deadline = t0 + 2.0
                while len(peer.arrivals(watch)) == n and time.monotonic() < deadline:
                    time.sleep(0.0002)
                # a command not decoded within 2 s counts as 2000 ms (a lower bound), not as missing
                latencies.append((peer.arrivals(watch)[n][0] - t0) * 1000.0 if len(peer.arrivals(watch)) > n else 2000.0)
                time.sleep(0.01)
            stop_feed.set()
            if loaded:
                feeder.join()
        peer.close()
    return latencies


def reconnect_times(root: Path, outages_s: list[float]) -> list[tuple[float, float]]:
    rows = []
    with NullModem(root / "replug") as nm:
        peer = CablePeer(nm.port_a, baud=BAUD)
        watch = "MOWER_PERCEPTION_STATUS"
        codec = Codec(1, 196)
        conn: Connection

        def on_connect() -> None:
            conn.send_priority("status", encode.status_message(codec.mav, encode.PerceptionStatus()), first=True)

        conn = Connection(open_link(nm.port_b), codec, on_connect=on_connect)
        with conn:
            conn.wait_connected(3.0)
            time.sleep(0.2)
            for outage in outages_s:
                nm.unplug("b")
                time.sleep(outage)
                n = len(peer.arrivals(watch))
                nm.replug("b")
                t0 = time.monotonic()
                while len(peer.arrivals(watch)) == n and time.monotonic() - t0 < 3.0:
                    time.sleep(0.001)
                rows.append((outage, (peer.arrivals(watch)[n][0] - t0) * 1000.0 if len(peer.arrivals(watch)) > n else float("nan")))
        peer.close()
    return rows


def main(args: argparse.Namespace | None = None) -> int:
    quick = quick_flag(args)
    samples = 15 if quick else 60
    codec = Codec(1, 196)
    link = LinkConfig()
    od_bytes = len(codec.pack(encode.obstacle_distance(codec.mav, _frame(8), CALIB, link)))
    cmd_bytes = len(codec.pack(codec.mav.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)))

    with tempfile.TemporaryDirectory(prefix="bench-link-") as tmp:
        root = Path(tmp)
        print("1. stop command: decided -> decoded by the peer (pty null modem paced at 115200 baud), ms")
        print(f"   {'lane':<22} {'telemetry queue':<16} {'n':>3} {'>2 s':>5} {'median':>8} {'p95':>8} {'max':>8}"
              f" {'at 115200 baud*':>16}")
        results = {}
        for lane, name in (("priority", "priority + paced"), ("unpaced", "priority, unpaced"),
                           ("fifo", "fifo, unpaced")):
            for loaded in (False, True):
                if lane != "priority" and not loaded:
                    continue
                lat = stop_latency(root, lane, loaded, samples)
                results[(lane, loaded)] = lat
                ahead = (1 if lane == "priority" else 64) * od_bytes if loaded else 0
                wire_ms = (ahead + cmd_bytes) / BYTES_PER_S * 1000.0
                print(f"   {name:<22} {'full (64)' if loaded else 'empty':<16} {len(lat):>3}"
                      f" {sum(v >= 2000.0 for v in lat):>5}"
                      f" {statistics.median(lat):>8.2f} {_pct(lat, 0.95):>8.2f} {max(lat):>8.2f} {wire_ms:>13.0f} ms")
        paced_median = statistics.median(results[("priority", True)])
        for lane in ("unpaced", "fifo"):
            print(f"   under load, priority + paced is {statistics.median(results[(lane, True)]) / paced_median:.0f}x"
                  f" faster than {lane} (median)")
        print(f"   * wire time of the bytes that may be ahead of the command ({od_bytes} B per OBSTACLE_DISTANCE;"
              " unpaced, the OS buffers hold more)")

        print("\n2. wire budget per frame (115200 baud = 11520 B/s), 10 fps + 5 Hz status + 1 Hz heartbeat")
        print(f"   {'obstacles':>9} {'MOWER_OBSTACLE':>14} {'bytes/frame':>12} {'bytes/s':>9} {'port load':>10}")
        status_b = len(codec.pack(encode.status_message(codec.mav, encode.PerceptionStatus())))
        hb_b = len(codec.pack(encode.heartbeat(codec.mav)))
        for n, limit in ((0, 255), (4, 255), (12, 255), (30, 255), (30, link.max_obstacle_messages)):
            r = _frame(n)
            per_obstacle = encode.obstacle_messages(codec.mav, r, True, limit)
            per_frame = sum(len(codec.pack(m)) for m in [
                encode.obstacle_distance(codec.mav, r, CALIB, link),
                encode.distance_sensor(codec.mav, r, CALIB, link, 0),
                *per_obstacle])
            per_s = per_frame * 10 + status_b * 5 + hb_b
            sent = f"{len(per_obstacle)}" + (" (cap)" if limit < n else "")
            print(f"   {n:>9} {sent:>14} {per_frame:>12} {per_s:>9} {per_s / BYTES_PER_S:>9.0%}")

        print("\n3. cable re-plugged -> first status at the peer, ms (back-off 0.1 s doubling, capped at 1 s)")
        print(f"   {'outage s':>9} {'reconnect ms':>13}")
        outages = [0.2, 1.0, 3.0] if quick else [0.2, 0.5, 1.0, 2.0, 4.0]
        for outage, ms in reconnect_times(root, outages):
            print(f"   {outage:>9.1f} {ms:>13.0f}")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m bench.link", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    sys.exit(main(parser.parse_args()))
