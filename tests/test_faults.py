"""Faults the mower meets in the field, over real pseudo-terminals, with the production defaults.

The SSD person detector and the default latency limits (``service.max_latency_ms`` 300, camera lost
after 1 s, 3 s start-up grace) stay on; a test that changes a default says why.  The camera is a
stand-in for the DepthAI device (``tests/cameras.py``, injected); the link is a real pty.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cameras import ScriptedCamera
from hil_recording import write_small_recording
from pty_controller import PtyController
from pty_peer import Peer, terminate, wait_until
from running import Running
from supervisor import Supervisor, systemd_manager_available
from test_hil import _env

from firmware_bridge.connection import Connection
from firmware_bridge.link import open_link
from firmware_bridge.mock_controller import MODE_AUTO, MockController
from firmware_bridge.null_modem import NullModem
from mowerd.config import Config
from mowerd.daemon import Daemon
from protocol import encode
from protocol.codec import Codec

#: what the wire and a busy machine add between a frame's telemetry and its arrival at the controller
_WIRE_SLACK_MS = 150.0


@pytest.fixture(scope="module")
def lawn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("faults") / "demo"
    write_small_recording(path, "demo", frames=6)
    return path


def _config(port: str, recording: Path) -> Config:
    cfg = Config()
    cfg.link.serial = port
    cfg.camera.source = f"replay:{recording}?pace=1&loop=1&fps=10"
    return cfg


def _states(statuses: list[Any]) -> list[tuple[int, int]]:
    """The (state, reasons) runs of a status stream, consecutive repeats folded."""
    runs: list[tuple[int, int]] = []
    for st in statuses:
        key = (st.state, st.stop_reason)
        if not runs or runs[-1] != key:
            runs.append(key)
    return runs


def _heartbeat(peer: Any) -> bytes:
    d = peer.codec.dialect
    return bytes(peer.codec.pack(peer.codec.mav.heartbeat_encode(
        d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, MODE_AUTO, d.MAV_STATE_ACTIVE)))


# ------------------------------------------------------------------ camera


def test_late_first_frames_inside_the_start_up_grace_send_no_stop_command(lawn: Path, tmp_path: Path) -> None:
    """A camera whose first frames arrive late (a USB backlog at start-up) makes the status say late and
    stop, but within the start-up grace only a reason other than late sends the command: a restarted
    daemon puts no extra HOLD on a controller for its warm-up (issue 11)."""
    camera = ScriptedCamera(lawn, {0: "late", 1: "late"}.get, late_s=0.45)
    with NullModem(tmp_path / "dev") as modem:
        peer = Peer(modem.port_a)
        run = Running(Daemon(_config(modem.port_b, lawn), source=camera))
        # two late frames and six on time: 1.5 s, well inside the 3 s grace (the test is about the grace)
        assert wait_until(lambda: camera.n >= 8, 20.0)
        time.sleep(0.3)
        assert run.stop() == 0
        peer.close()
    runs = _states(peer.of_type("MOWER_PERCEPTION_STATUS"))
    assert (encode.STATE_DEGRADED, encode.REASON_LATE) in runs, runs  # the late frames were seen as late
    assert (encode.STATE_OK, 0) in runs, runs  # and the frames on time after them as ok
    assert peer.of_type("COMMAND_LONG") == []  # the clear lawn demands no stop


def test_camera_faults_degrade_the_status_never_send_stale_distances_and_recover(lawn: Path, tmp_path: Path) -> None:
    faults = {10: "stall", 20: "repeat", 21: "old", 30: "torn", 31: "wrong_size", 32: "noise",
              40: "late", 41: "late", 42: "late"}
    camera = ScriptedCamera(lawn, faults.get, stall_s=1.6, late_s=0.45)
    with NullModem(tmp_path / "dev") as modem:
        peer = Peer(modem.port_a)
        run = Running(Daemon(_config(modem.port_b, lawn), source=camera))
        assert wait_until(lambda: camera.n >= 52, 20.0)
        time.sleep(0.3)
        statuses = peer.of_type("MOWER_PERCEPTION_STATUS")
        assert statuses[-1].state == encode.STATE_OK and not statuses[-1].stop  # recovered
        assert run.stop() == 0
        peer.close()
    runs = _states(statuses)
    ok = (encode.STATE_OK, 0)
    lost = [r for r in runs if r[0] == encode.STATE_CAMERA_LOST]
    assert lost and all(r[1] & encode.REASON_CAMERA_LOST for r in lost), runs  # the stall
    assert (encode.STATE_DEGRADED, encode.REASON_ERROR) in runs, runs  # out of order, torn, wrong size
    assert (encode.STATE_DEGRADED, encode.REASON_LATE) in runs, runs
    assert runs.count(ok) >= 4, runs  # back to ok after each fault
    assert run.daemon.rejected == 4  # the repeated and the old timestamp, the torn and the wrong-size frame
    assert run.daemon.errors == 4

    # what went out as OBSTACLE_DISTANCE: only frames that were on time, each once, in order, and none
    # older than max_latency_ms (+ the wire) when it reached the controller
    sent = peer.arrivals("OBSTACLE_DISTANCE")
    stamps = [m.time_usec for _, m in sent]
    assert stamps == sorted(set(stamps))
    ages_ms = [(t * 1e9 - m.time_usec * 1000) / 1e6 for t, m in sent]
    assert max(ages_ms) <= 300.0 + _WIRE_SLACK_MS, max(ages_ms)
    # (a repeated timestamp is the previous frame's: that it went out once only is the check above)
    bad = {ts // 1000 for n, fault, ts in camera.delivered if fault in ("late", "old", "torn", "wrong_size")}
    fresh = {ts // 1000 for n, fault, ts in camera.delivered if fault is None and n < camera.n - 5}
    assert not bad & set(stamps)
    assert len(fresh - set(stamps)) <= 2, "frames on time whose distances never arrived"


def test_end_of_a_recording_final_status_says_shutdown_and_stop(lawn: Path, tmp_path: Path) -> None:
    """The source ends (a recording without --loop): exit 0, the last status carries SHUTDOWN and stop."""
    with NullModem(tmp_path / "dev") as modem:
        peer = Peer(modem.port_a)
        proc = subprocess.run([sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{lawn}",
                               "--serial", modem.port_b, "--fps", "10"],
                              capture_output=True, text=True, timeout=60, env=_env())
        time.sleep(0.3)
        peer.close()
    assert proc.returncode == 0, proc.stderr
    assert "end of the recording after 6 frames" in proc.stderr
    statuses = peer.of_type("MOWER_PERCEPTION_STATUS")
    assert statuses[-1].stop and statuses[-1].stop_reason & encode.REASON_SHUTDOWN
    assert statuses[-1].frames == 6
    # every frame's distances went out, unless it was late (then the status said so, and nothing was sent)
    sent = len(peer.of_type("OBSTACLE_DISTANCE"))
    assert sent == 6 or (sent < 6 and any(s.stop_reason & encode.REASON_LATE for s in statuses)), sent


# ------------------------------------------------------------------ serial


def test_controller_silent_for_10_s_the_daemon_keeps_talking(lawn: Path, tmp_path: Path) -> None:
    with NullModem(tmp_path / "dev") as modem:
        peer = Peer(modem.port_a)  # listens, never sends (no heartbeat, no ack)
        run = Running(Daemon(_config(modem.port_b, lawn)))
        assert wait_until(lambda: peer.of_type("OBSTACLE_DISTANCE"), 10.0)
        t0 = time.monotonic()
        time.sleep(10.0)
        arrivals = [(t, m) for t, m in peer.arrivals("MOWER_PERCEPTION_STATUS") if t >= t0]
        statuses = [t for t, _ in arrivals]
        frames = [t for t, _ in peer.arrivals("OBSTACLE_DISTANCE") if t >= t0]
        assert run.stop() == 0
        peer.close()
    gaps = np.diff([t0, *statuses])
    assert gaps.max() < 0.5, gaps.max()  # inside the controller's 500 ms fail-safe all along
    assert len(frames) >= 60  # ~10 fps for 10 s on two shared cores
    assert run.daemon.connection.stats.losses == 0  # type: ignore[union-attr]
    # silence from the controller is not a reason to stop: no status says anything but (on busy shared
    # cores) a late frame
    assert all(m.stop_reason & ~encode.REASON_LATE == 0 for _, m in arrivals), {m.stop_reason for _, m in arrivals}
    assert all(m.state != encode.STATE_CAMERA_LOST for _, m in arrivals)


def test_controller_that_stops_reading_write_timeouts_and_the_stop_still_arrives(lawn: Path) -> None:
    """The controller's end of a real pty stops reading at 115200 baud (the daemon's pacing): the kernel
    buffer fills, writes time out (counted), the telemetry queue overflows (oldest dropped), the lens gets
    covered meanwhile; when the controller reads again, the stop command arrives within its bound and
    ahead of the old telemetry, and the priority lane lost nothing."""
    covered = threading.Event()
    camera = ScriptedCamera(lawn, lambda n: "dark" if covered.is_set() else None, fps=20)
    with PtyController() as ctl:
        cfg = _config(ctl.port, lawn)
        assert cfg.link.baud == 115200
        # a telemetry queue of 8 messages, not the default 64: the queue fills at the frame rate, and on a
        # slow CI machine (~5 frames a second processed) 64 did not overflow within the 5 s below (4 of 4
        # runs); the overflow is the point here, not its size
        cfg.link.telemetry_queue_messages = 8
        run = Running(Daemon(cfg, source=camera))
        conn = run.daemon.connection
        assert conn is not None
        assert wait_until(lambda: ctl.of_type("OBSTACLE_DISTANCE"), 10.0)
        ctl.reading.clear()
        assert wait_until(lambda: conn.stats.write_timeouts >= 2, 20.0), conn.stats
        assert wait_until(lambda: conn.queue.dropped_telemetry > 0, 5.0)  # the telemetry queue is full
        covered.set()
        assert wait_until(lambda: run.daemon.commander.commands_sent >= 4, 5.0)
        assert ctl.of_type("COMMAND_LONG") == []
        resumed = time.monotonic()
        ctl.reading.set()
        assert wait_until(lambda: ctl.of_type("COMMAND_LONG", resumed), 3.0)
        first_cmd_t, _, cmd = ctl.of_type("COMMAND_LONG", resumed)[0]
        assert wait_until(lambda: any(m.stop_reason & encode.REASON_UNSURE
                                      for _, _, m in ctl.of_type("MOWER_PERCEPTION_STATUS", resumed)), 2.0)
        assert ctl.of_type("HEARTBEAT", resumed) or wait_until(lambda: ctl.of_type("HEARTBEAT", resumed), 1.5)
        stats = conn.stats
        assert run.stop() == 0
    assert cmd.command == ctl.codec.dialect.MAV_CMD_DO_SET_MODE and cmd.param2 == 4
    # bound: one write timeout (0.5 s) for the item being written when the reader came back, then first,
    # plus a command retry period (0.2 s).  Stop 19 measured 0.96-1.01 s in 3 of 7 runs on a slow machine:
    # the frame cut by the discard swallowed the command, sent again at its next retry.  With the resync
    # pad (``firmware_bridge.connection``) stop 20 measured 1-2 ms in 5 of 5 runs (5-28 ms without it)
    assert first_cmd_t - resumed <= 1.0, first_cmd_t - resumed
    assert stats.write_timeouts >= 2 and stats.output_discards == stats.write_timeouts
    assert conn.queue.pending()[0] <= 4  # the priority lane holds one item per kind, none dropped


def test_a_priority_write_that_times_out_is_requeued_in_front_and_nothing_queued_is_lost() -> None:
    """The connection alone on a real pty whose reader stops: priority items (distinct keys, numbered by
    their ``frames`` field) fill the kernel buffer until a write times out; that item goes back to the
    front of the lane, and when the reader comes back every item still queued arrives, in order.  The
    timeout cut a frame the reader already holds: the item written first after it (the requeued one) must
    not be swallowed by that frame's announced length (``RESYNC_PAD``)."""
    codec = Codec(1, 196)
    with PtyController() as ctl:
        link = open_link(ctl.port, 115200, write_timeout_s=0.3)
        conn = Connection(link, codec, paced_backlog_s=1.0).start()
        try:
            assert conn.wait_connected(3.0)
            ctl.reading.clear()
            # one item at a time, each written before the next is queued: the one whose write times out
            # is then known (``requeued``); the kernel buffer takes a few hundred before it is full
            n = 0
            while conn.stats.write_timeouts == 0 and n < 2000:
                status = encode.PerceptionStatus(frames=n, uptime_us=n)
                conn.send_priority(f"s{n}", encode.status_message(codec.mav, status))
                assert wait_until(lambda k=n: conn.stats.sent_messages > k or conn.stats.write_timeouts > 0, 2.0)
                n += 1
            requeued = n - 1
            assert conn.stats.write_timeouts >= 1 and conn.stats.requeued_priority >= 1
            for _ in range(20):  # more behind the requeued one
                conn.send_priority(f"s{n}", encode.status_message(codec.mav, encode.PerceptionStatus(frames=n)))
                n += 1
            ctl.reading.set()
            assert wait_until(lambda: any(m.frames == n - 1 for _, _, m in ctl.of_type("MOWER_PERCEPTION_STATUS")),
                              5.0)
        finally:
            conn.close(flush_timeout_s=0.2)
    got = [m.frames for _, _, m in ctl.of_type("MOWER_PERCEPTION_STATUS")]
    # what was written before the timeout and still sat in the kernel buffer is discarded with it (stale
    # telemetry's place); from the requeued item on, every queued item arrives, in order, none lost
    assert got == sorted(set(got)) and got[-1] == n - 1
    gaps = [i for i in range(1, len(got)) if got[i] != got[i - 1] + 1]
    assert len(gaps) <= 1, gaps
    assert len(got) - (gaps[-1] if gaps else 0) >= 21  # the requeued item and the 20 queued behind it
    # the requeued item itself arrives: without the pad the cut frame's length took it (stop 20: the
    # series jumped from the cut frame to r + 1 in 5 of 5 runs)
    assert got[got.index(requeued):] == list(range(requeued, n)), (requeued, gaps)
    assert conn.stats.resync_pads >= 1


def test_sigterm_while_a_write_is_blocked_exits_0_within_2_s(lawn: Path) -> None:
    with PtyController() as ctl:
        ctl.reading.clear()  # never reads: the daemon's writes block on the full pty
        proc = subprocess.Popen([sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{lawn}",
                                 "--serial", ctl.port, "--loop", "--fps", "20"],
                                stderr=subprocess.PIPE, text=True, env=_env())
        assert proc.stderr is not None
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)  # type: ignore[arg-type]
        reader.start()
        try:
            assert wait_until(lambda: any("write timed out" in ln for ln in lines), 30.0), "".join(lines)
            time.sleep(0.3)  # inside the next blocked write
            t0 = time.monotonic()
            proc.terminate()
            proc.wait(timeout=10)
            took = time.monotonic() - t0
        finally:
            proc.kill()
        reader.join(timeout=2)
    assert proc.returncode == 0, "".join(lines)
    assert took < 2.0, took
    assert not any("Traceback" in ln for ln in lines)


def test_a_second_process_on_the_same_port_gets_a_clear_error_and_takes_over_when_it_is_free(
    lawn: Path, tmp_path: Path
) -> None:
    with NullModem(tmp_path / "dev") as modem:
        peer = Peer(modem.port_a)
        first = Running(Daemon(_config(modem.port_b, lawn)))
        assert wait_until(lambda: peer.of_type("OBSTACLE_DISTANCE"), 10.0)
        second = subprocess.Popen([sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{lawn}",
                                   "--serial", modem.port_b, "--loop"],
                                  stderr=subprocess.PIPE, text=True, env=_env())
        try:
            time.sleep(4.0)
            assert second.poll() is None  # waits for the port, does not crash
            sent = first.daemon.connection.stats.sent_messages  # type: ignore[union-attr]
            assert first.stop() == 0 and sent > 0
            n = len(peer.msgs)
            assert wait_until(lambda: len(peer.of_type("OBSTACLE_DISTANCE")) > 0 and len(peer.msgs) > n + 10, 8.0)
        finally:
            _, err, _ = terminate(second)
        peer.close()
    lines = [ln for ln in err.splitlines() if modem.port_b in ln and "cannot open" in ln]
    assert len(lines) == 1, err  # one line, naming the port and why
    assert "lock" in lines[0].lower(), lines[0]
    assert "Traceback" not in err
    assert second.returncode == 0


def test_port_vanishes_mid_stop_and_returns_the_stop_is_delivered(lawn: Path, tmp_path: Path) -> None:
    covered = threading.Event()
    camera = ScriptedCamera(lawn, lambda n: "dark" if covered.is_set() else None)
    with NullModem(tmp_path / "dev") as modem:
        with MockController(modem.port_a) as ctl:
            run = Running(Daemon(_config(modem.port_b, lawn), source=camera))
            assert ctl.wait_for(lambda s: s.blades_on, 10.0)
            modem.unplug("b")
            covered.set()  # the lens is covered while the cable is out
            time.sleep(1.5)
            modem.replug("b")
            back = time.monotonic()
            assert ctl.state.mode == 4 and ctl.state.failsafe  # the controller's own fail-safe in the gap
            assert ctl.wait_for(lambda s: s.commands, 3.0)  # the stop command arrives once the cable is back
            assert ctl.state.commands[0][0] - back <= 1.5  # back-off capped at 1 s
            assert run.daemon.commander.stop_acknowledged or wait_until(
                lambda: run.daemon.commander.stop_acknowledged, 1.0)
            assert run.stop() == 0
    assert run.daemon.connection.stats.losses == 1  # type: ignore[union-attr]


# ------------------------------------------------------------------ process


def test_sigkill_then_restart_fail_safe_in_the_gap_no_extra_hold_ok_again_soon(
    lawn: Path, tmp_path: Path, record_property: Any
) -> None:
    """SIGKILL (an OOM kill, a crash): the controller's fail-safe trips in the gap; the service manager
    restarts the daemon (``Restart=on-failure``, ``RestartSec`` of the real unit); the new daemon sends no
    HOLD during its start-up grace (nothing in view demands one) and the status is ok again soon."""
    manager = "systemd-run --user" if systemd_manager_available() else "supervisor loop (no systemd manager here)"
    record_property("restart_manager", manager)
    print(f"restart test under: {manager}")
    argv = [sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{lawn}", "--serial", "PORT", "--loop"]
    with NullModem(tmp_path / "dev") as modem, MockController(modem.port_a, perception_timeout_ms=500) as ctl:
        argv[argv.index("PORT")] = modem.port_b
        sup = Supervisor(argv, _env())
        try:
            assert sup.policy == "on-failure"
            assert ctl.wait_for(lambda s: s.blades_on, 30.0)
            commands_before = len(ctl.state.commands)
            assert sup.proc is not None
            sup.proc.kill()
            killed = time.monotonic()
            assert ctl.wait_for(lambda s: s.failsafe and not s.blades_on, 1.5)  # 500 ms without a status
            statuses_at_kill = ctl.state.received["MOWER_PERCEPTION_STATUS"]
            tripped = time.monotonic() - killed
            assert wait_until(lambda: len(sup.starts) == 2, sup.restart_s + 5.0)
            assert sup.exits == [-9]
            restarted = sup.starts[1]
            assert restarted - killed >= sup.restart_s - 0.05
            # the new process's first status, then ok
            assert ctl.wait_for(lambda s: s.received["MOWER_PERCEPTION_STATUS"] > statuses_at_kill, 30.0)
            assert ctl.wait_for(lambda s: s.last["MOWER_PERCEPTION_STATUS"].state == encode.STATE_OK
                                and not s.last["MOWER_PERCEPTION_STATUS"].stop, 30.0)
            ok_at = time.monotonic()
            first_status = ctl.state.last["MOWER_PERCEPTION_STATUS"]
            time.sleep(max(0.0, 3.5 - first_status.time_usec / 1e6))  # past the new daemon's start-up grace
            assert len(ctl.state.commands) == commands_before, ctl.snapshot()["events"]  # no extra HOLD
            assert ctl.state.blades_on  # statuses ok again: the blades run (the mode stays the fail-safe's HOLD)
        finally:
            sup.stop()
    up_ms = first_status.time_usec / 1000
    print(f"fail-safe tripped {tripped * 1000:.0f} ms after SIGKILL; restart after {restarted - killed:.2f} s; "
          f"status ok {up_ms:.0f} ms into the new daemon's uptime ({ok_at - restarted:.2f} s after its start)")
    assert up_ms <= 2000.0, up_ms  # normal status within 2 s of the daemon running (uptime counts from run())
