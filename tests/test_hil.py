"""Hardware in the loop over real pseudo-terminals: the daemon against the mock controller and pymavlink.

Both ends open their port with pyserial; ``NullModem`` wires two ptys together
and can unplug one side.  The daemon runs either as ``mowerd run`` (a real
process, for the command-line contract and SIGTERM) or as an in-process
``Daemon`` (to look at its counters).  The perception is the real pipeline on a
small rendered recording.

Everything runs with the production defaults (the SSD person detector, ``service.max_latency_ms`` 300):
the stops come from real inputs - a pedestrian walking past, a covered lens (uniform dark frames: no
depth), frames a live camera delivers late - so the path under test is the path that runs on the mower.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cameras import ScriptedCamera
from hil_recording import write_covered_lens_recording, write_person_passing_recording, write_small_recording
from misaligned_rig import moved_recording
from pty_peer import Peer, terminate, wait_until
from pymavlink.dialects.v20 import common as std_common
from running import Running

from bench.foreign import BUNDLED
from camera.frames import SceneTruth
from firmware_bridge.mock_controller import MODE_AUTO, MODE_HOLD, MockController
from firmware_bridge.null_modem import NullModem
from mowerd.config import Config
from mowerd.daemon import Daemon
from protocol import encode
from protocol.codec import Codec


@pytest.fixture(scope="module")
def small_demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[SceneTruth]]:
    path = tmp_path_factory.mktemp("hil") / "demo"
    return path, write_small_recording(path, "demo", frames=6)


@pytest.fixture(scope="module")
def covered_lens(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hil") / "covered"
    write_covered_lens_recording(path)
    return path


@pytest.fixture(scope="module")
def knocked_rig(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The independent renderer's ladder (tests/data/foreign_renders) as a rig knocked 6 px off its rows
    sees it: every right view 6 rows lower (tests/misaligned_rig.py)."""
    return moved_recording(BUNDLED / "ladder", tmp_path_factory.mktemp("hil") / "knocked", 6.0)


@pytest.fixture(scope="module")
def person_passing(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hil") / "passing"
    write_person_passing_recording(path)
    return path


@pytest.fixture()
def modem(tmp_path: Path) -> Iterator[NullModem]:
    with NullModem(tmp_path / "dev") as nm:
        yield nm


def _config(port: str, recording: Path, **stop: Any) -> Config:
    cfg = Config()
    cfg.link.serial = port
    cfg.camera.source = f"replay:{recording}?pace=1&loop=1&fps=10"
    for k, v in stop.items():
        setattr(cfg.stop, k, v)
    return cfg


def _env(**extra: str) -> dict[str, str]:
    """The test's environment without any MOWERD_ variable: the daemon runs with its production defaults."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MOWERD_")}
    env.update(extra)
    return env


# ------------------------------------------------------------------ mowerd run against pymavlink


def test_mowerd_run_on_a_recording_against_a_plain_pymavlink_parser(
    small_demo: tuple[Path, list[SceneTruth]], modem: NullModem
) -> None:
    recording, truths = small_demo
    peer = Peer(modem.port_a)
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{recording}", "--serial", modem.port_b,
         "--fps", "5", "--json"],
        capture_output=True, text=True, timeout=60, env=_env(),
    )
    elapsed = time.monotonic() - t0
    time.sleep(0.2)
    peer.close()
    assert proc.returncode == 0, proc.stderr
    frames = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [f["frame"] for f in frames] == list(range(6))  # the replay ends: exit 0 after the last frame

    heartbeats = peer.of_type("HEARTBEAT")
    assert heartbeats and all((m.get_srcSystem(), m.get_srcComponent()) == (1, 196) for m in heartbeats)
    assert {(m.type, m.autopilot) for m in heartbeats} == {(18, 8)}  # ONBOARD_CONTROLLER, AUTOPILOT_INVALID
    statuses = peer.of_type("MOWER_PERCEPTION_STATUS")
    assert len(statuses) >= 2.0 * (elapsed - 1.5)  # >= 2 Hz over the run (minus interpreter start-up)

    sectors = peer.of_type("OBSTACLE_DISTANCE")
    sensors = peer.of_type("DISTANCE_SENSOR")
    obstacles = peer.of_type("MOWER_OBSTACLE")
    assert len(sectors) == len(sensors) == 6
    assert len(obstacles) == sum(len(f["obstacles"]) for f in frames)
    for frame, od, ds in zip(frames, sectors, sensors, strict=True):
        assert od.time_usec == frame["timestamp_ns"] // 1000
        nearest = frame["nearest_m"]
        assert nearest is not None
        assert abs(ds.current_distance - nearest * 100) <= 1
        assert min(od.distances) == ds.current_distance
    # the known obstacles of frame 0 (renderer truth): the sector at their bearing shows their distance
    od = sectors[0]
    for name in ("box", "stone"):
        truth = next(t for t in truths[0].obstacles if t.name == name)
        k = math.floor((truth.bearing_deg - od.angle_offset) / od.increment_f)
        assert od.distances[k] == pytest.approx(truth.distance_m * 100, rel=0.15), name
    # far to the left, past the wall, nothing is there
    assert od.distances[0] in (od.max_distance + 1, encode.UINT16_MAX)
    assert peer.codec.stats.garbage_bytes == 0 and peer.codec.stats.bad_packets == 0
    # a controller that knows only pymavlink's own common.xml decodes the standard messages identically
    # and sees ours as unknown ids, without losing sync
    std = std_common.MAVLink(None)
    std.robust_parsing = True
    foreign = std.parse_buffer(bytes(peer.raw)) or []
    kinds = [m.get_type() for m in foreign]
    assert kinds.count("OBSTACLE_DISTANCE") == 6 and kinds.count("HEARTBEAT") == len(heartbeats)
    assert kinds.count("UNKNOWN_44000") == len(obstacles) and kinds.count("UNKNOWN_44001") == len(statuses)
    assert [m.distances for m in foreign if m.get_type() == "OBSTACLE_DISTANCE"] == [m.distances for m in sectors]


# ------------------------------------------------------------------ in-process daemon against the mock controller


def test_stop_and_auto_resume_against_the_mock_controller(person_passing: Path, modem: NullModem) -> None:
    # resume_after_s shortened from 3 s (it is counted twice: the stop decision, then the command): the
    # recording's 1.2 s of empty lawn after the pedestrian must hold the whole resume
    cfg = _config(modem.port_b, person_passing, auto_resume=True, resume_after_s=0.4)
    with MockController(modem.port_a) as ctl:
        run = Running(Daemon(cfg))
        # the pedestrian's frames (12-18): HOLD, then AUTO again once the lawn is clear
        assert ctl.wait_for(lambda s: s.mode == MODE_HOLD, 8.0)
        hold_at = time.monotonic()
        assert run.daemon.frames >= 12
        assert ctl.wait_for(lambda s: s.mode == MODE_AUTO, 5.0)
        assert time.monotonic() - hold_at >= 0.5  # the pedestrian's 0.7 s and the resume delays
        assert run.stop() == 0
    events = ctl.snapshot()["events"]
    assert any("perception stop flag 1" in e and "0x01)" in e for e in events), events  # PEDESTRIAN alone
    assert ctl.state.received["COMMAND_LONG"] >= 2  # the stop and the resume (each until acknowledged)
    assert [e[e.index("mode"):] for e in events if " mode " in e][-2:] == [
        "mode AUTO -> HOLD (DO_SET_MODE)", "mode HOLD -> AUTO (DO_SET_MODE)"]


#: frames with classified obstacles over which the sectors' head start is judged
GAP_FRAMES = 8


def test_obstacle_distance_leaves_before_the_person_detector_is_done_and_the_stop_ahead_of_the_rest(
    person_passing: Path, modem: NullModem
) -> None:
    """OBSTACLE_DISTANCE and DISTANCE_SENSOR need the frame's obstacles, not the person detector: they are
    queued while the SSD still runs, and the stop command that the same frame's pedestrian sends (the
    SSD's result) leaves ahead of the frame's remaining telemetry, its classified MOWER_OBSTACLE messages
    (not at the status ticker's next tick, when they would already be on the wire).

    Whether the sectors are on the wire before that command is a race, and the design lets the command
    win it: the command takes the priority lane, so when the link's writer has not yet written the
    sectors (a loaded machine; CI once showed it) the command overtakes them.  So the order asserted for
    the stop frame is the one the queue guarantees; the sectors' head start is judged over many frames."""
    # a longer start-up grace than the default 3 s: the test is about the order of one frame's messages, and
    # on a loaded CI machine the first frame once took longer, so the start-up's own unsure-stop command
    # (reasons 0x02, 0 frames) came first and was taken for the frame's
    cfg = _config(modem.port_b, person_passing, startup_grace_ms=20_000.0)
    results: list[Any] = []
    with Peer(modem.port_a) as peer:
        run = Running(Daemon(cfg, on_frame=results.append))

        def first_stop_usec() -> int | None:
            return next((r.timestamp_ns // 1000 for r in list(results) if r.stop), None)

        def classified_frames() -> set[int]:
            return {m.time_usec for m in list(peer.of_type("MOWER_OBSTACLE"))}

        assert wait_until(lambda: first_stop_usec() is not None and first_stop_usec() in classified_frames(), 10.0)
        # a few more frames with classified obstacles, for the gap below (the recording loops)
        assert wait_until(lambda: len(classified_frames()) >= GAP_FRAMES, 20.0)
        assert run.stop() == 0
        arrivals = [(t, m.get_type(), getattr(m, "time_usec", None)) for t, m in zip(list(peer.times), list(peer.msgs),
                                                                                     strict=False)]
    usec = first_stop_usec()
    stop_frame = next(r for r in results if r.stop)
    assert not any(r.stop for r in results[: results.index(stop_frame)])
    # the frames before were clear lawn on time: no stop command was on the wire before this frame's
    kinds = [(kind, u) for _, kind, u in arrivals]
    command_at = kinds.index(("COMMAND_LONG", None))
    sectors_at = kinds.index(("OBSTACLE_DISTANCE", usec))
    sensor_at = next(i for i in range(sectors_at, len(kinds)) if kinds[i][0] == "DISTANCE_SENSOR")
    classified_at = [i for i, (kind, u) in enumerate(kinds) if kind == "MOWER_OBSTACLE" and u == usec]
    pedestrians = [m for m in list(peer.of_type("MOWER_OBSTACLE")) if m.time_usec == usec
                   and m.obstacle_class == encode.CLASS_PEDESTRIAN]
    assert pedestrians, "the stop frame reports its pedestrian"
    window = kinds[max(0, sectors_at - 3) : max(classified_at) + 2]
    assert sectors_at < sensor_at < min(classified_at), window
    assert command_at < min(classified_at), window
    # the sectors are on the wire while the SSD still runs: a frame's OBSTACLE_DISTANCE arrives in an earlier
    # read than its classified MOWER_OBSTACLE messages.  Over many frames, not one: on a loaded machine the
    # reading thread is sometimes not scheduled for the SSD's ~10-25 ms and takes both in one read (CI once did).
    # Sent together after the SSD, they would arrive in one read in every frame.
    first_read = {}
    for t, kind, u in arrivals:
        first_read.setdefault((kind, u), t)
    frames = [u for u in {u for _, kind, u in arrivals if kind == "MOWER_OBSTACLE"} if ("OBSTACLE_DISTANCE", u) in first_read]
    gaps = [first_read[("MOWER_OBSTACLE", u)] > first_read[("OBSTACLE_DISTANCE", u)] for u in frames]
    assert len(frames) >= GAP_FRAMES - 1 and sum(gaps) > len(gaps) / 2, (sum(gaps), len(gaps))


def test_a_real_pedestrian_stops_the_mower(tmp_path: Path, modem: NullModem) -> None:
    """No hook: the rendered pedestrian, the bundled SSD model and the stop logic decide."""
    recording = tmp_path / "stop"
    write_small_recording(recording, "stop", frames=12)  # walks in from the right: in view from frame ~7
    cfg = _config(modem.port_b, recording)
    with MockController(modem.port_a) as ctl:
        run = Running(Daemon(cfg))
        assert ctl.wait_for(lambda s: s.mode == MODE_HOLD, 8.0)
        assert ctl.wait_for(lambda s: s.last["MOWER_PERCEPTION_STATUS"].stop_reason & encode.REASON_PEDESTRIAN, 1.0)
        assert ctl.wait_for(lambda s: s.last["MOWER_OBSTACLE"].obstacle_class == encode.CLASS_PEDESTRIAN, 1.0)
        assert ctl.state.commands and ctl.state.commands[0][1] == ctl.codec.dialect.MAV_CMD_DO_SET_MODE
        assert run.stop() == 0
    assert run.daemon.commander.stop_acknowledged


def test_stop_is_repeated_at_5_hz_until_acknowledged(covered_lens: Path, modem: NullModem) -> None:
    cfg = _config(modem.port_b, covered_lens)
    with MockController(modem.port_a, ignore_first_commands=3) as ctl:
        run = Running(Daemon(cfg))
        assert ctl.wait_for(lambda s: s.mode == MODE_HOLD, 4.0)
        time.sleep(1.0)  # acknowledged: no more copies
        assert run.stop() == 0
    times = [t for t, _ in ctl.state.commands]
    assert len(times) == 4, times
    gaps = np.diff(times)
    assert np.all((gaps > 0.15) & (gaps < 0.45)), gaps  # 5 Hz: every 200 ms (50 ms ticker, busy machine)
    assert 0.18 <= float(np.median(gaps)) <= 0.3, gaps
    assert run.daemon.commander.stop_acknowledged


def test_a_covered_lens_sends_the_stop_ahead_of_its_frame_s_sectors_inside_the_start_up_grace(
    covered_lens: Path, modem: NullModem
) -> None:
    """A reason known once the obstacle stage is done (too little depth: unsure) sends the stop at once,
    before the frame's OBSTACLE_DISTANCE (its sectors unknown) and before the person detector has run."""
    cfg = _config(modem.port_b, covered_lens)
    with Peer(modem.port_a) as peer:
        run = Running(Daemon(cfg))
        assert wait_until(lambda: peer.of_type("COMMAND_LONG") and peer.of_type("OBSTACLE_DISTANCE"), 8.0)
        assert run.stop() == 0
        kinds = [m.get_type() for m in list(peer.msgs)]
    first_sectors = peer.of_type("OBSTACLE_DISTANCE")[0]
    assert set(first_sectors.distances) == {encode.UINT16_MAX}  # unsure: every sector unknown
    assert kinds.index("COMMAND_LONG") < kinds.index("OBSTACLE_DISTANCE"), kinds[:12]
    assert run.daemon.frames >= 1


def test_a_rig_knocked_off_its_rows_stops_the_mower(knocked_rig: Path, modem: NullModem) -> None:
    # the knocked rig's views cannot be matched on their rows (and SGBM leaves too little depth): the
    # perception is unsure and the mower stops
    cfg = _config(modem.port_b, knocked_rig)
    with MockController(modem.port_a) as ctl:
        run = Running(Daemon(cfg))
        assert ctl.wait_for(lambda s: s.mode == MODE_HOLD, 8.0)
        st = ctl.state.last["MOWER_PERCEPTION_STATUS"]
        assert st.stop == 1 and st.stop_reason & encode.REASON_UNSURE and st.state == encode.STATE_DEGRADED
        assert run.stop() == 0


def test_pause_variant_pauses_the_controller(covered_lens: Path, modem: NullModem) -> None:
    cfg = _config(modem.port_b, covered_lens, stop_command="pause")
    with MockController(modem.port_a) as ctl:
        run = Running(Daemon(cfg))
        assert ctl.wait_for(lambda s: s.paused, 5.0)
        assert wait_until(lambda: run.daemon.commander.stop_acknowledged, 2.0)
        st = ctl.state.last["MOWER_PERCEPTION_STATUS"]
        assert (st.state, st.stop_reason) == (encode.STATE_DEGRADED, encode.REASON_UNSURE)  # the covered lens
        assert run.stop() == 0
    assert {c for _, c in ctl.state.commands} == {ctl.codec.dialect.MAV_CMD_DO_PAUSE_CONTINUE}
    assert ctl.state.mode == MODE_AUTO  # paused, not switched to HOLD


def test_unplugged_cable_is_reopened_and_a_fresh_status_goes_first(
    small_demo: tuple[Path, list[SceneTruth]], modem: NullModem
) -> None:
    recording, _ = small_demo
    peer = Peer(modem.port_a)
    run = Running(Daemon(_config(modem.port_b, recording)))
    assert wait_until(lambda: peer.of_type("OBSTACLE_DISTANCE"), 5.0)
    modem.unplug("b")
    assert wait_until(lambda: not run.daemon.connection.connected, 2.0)  # type: ignore[union-attr]
    frames_at_unplug = run.daemon.frames
    time.sleep(1.5)
    assert run.daemon.frames > frames_at_unplug  # still perceiving
    n = len(peer.msgs)
    modem.replug("b")
    replugged = time.monotonic()
    assert wait_until(lambda: len(peer.msgs) > n, 2.0)
    assert peer.times[n] - replugged <= 1.5  # back-off capped at 1 s (+ slack on a busy machine)
    assert peer.msgs[n].get_type() == "MOWER_PERCEPTION_STATUS"
    assert wait_until(lambda: len(peer.of_type("OBSTACLE_DISTANCE")) > 3, 3.0)
    assert run.stop() == 0
    peer.close()
    assert run.daemon.connection.stats.losses == 1  # type: ignore[union-attr]


def test_signed_link_signs_everything_and_ignores_an_unsigned_ack(covered_lens: Path, modem: NullModem,
                                                                  tmp_path: Path) -> None:
    key = os.urandom(32)
    (tmp_path / "mavlink.key").write_bytes(key)
    cfg = _config(modem.port_b, covered_lens)
    cfg.link.signing_key_file = str(tmp_path / "mavlink.key")
    peer = Peer(modem.port_a, signing_key=key)
    run = Running(Daemon(cfg))
    assert wait_until(lambda: peer.of_type("COMMAND_LONG"), 5.0)
    assert all(m._signed for m in list(peer.msgs))
    d = peer.codec.dialect
    # a forged (unsigned) acknowledgement must not end the stop command's repetition
    forger = Codec(1, 1)  # same ids, no key
    peer.write(forger.pack(forger.mav.command_ack_encode(d.MAV_CMD_DO_SET_MODE, 0, 0, 0, 1, 196)))
    n = len(peer.of_type("COMMAND_LONG"))
    assert wait_until(lambda: len(peer.of_type("COMMAND_LONG")) >= n + 2, 2.0)
    assert not run.daemon.commander.stop_acknowledged
    # the signed one does
    peer.write(peer.codec.pack(peer.codec.mav.command_ack_encode(d.MAV_CMD_DO_SET_MODE, 0, 0, 0, 1, 196)))
    assert wait_until(lambda: run.daemon.commander.stop_acknowledged, 2.0)
    assert run.daemon.codec.stats.bad_packets >= 1
    assert run.stop() == 0
    peer.close()


def test_random_bytes_from_the_controller_are_counted_and_skipped(
    small_demo: tuple[Path, list[SceneTruth]], modem: NullModem
) -> None:
    recording, _ = small_demo
    peer = Peer(modem.port_a)
    run = Running(Daemon(_config(modem.port_b, recording)))
    assert wait_until(lambda: run.daemon.connection.connected, 3.0)  # type: ignore[union-attr]
    rng = np.random.default_rng(7)
    d = peer.codec.dialect
    hb = peer.codec.mav.heartbeat_encode(d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, MODE_AUTO, 4)
    for _ in range(5):
        peer.write(rng.integers(0, 256, 400, dtype=np.uint8).tobytes())
        for _ in range(3):
            peer.write(peer.codec.pack(hb))
        time.sleep(0.1)
    stats = run.daemon.codec.stats
    assert wait_until(lambda: stats.garbage_bytes >= 1000, 2.0), stats
    assert wait_until(lambda: run.daemon.commander.controller_mode == MODE_AUTO, 2.0)
    n = len(peer.of_type("MOWER_PERCEPTION_STATUS"))
    frames = run.daemon.frames
    assert wait_until(lambda: len(peer.of_type("MOWER_PERCEPTION_STATUS")) > n + 2 and run.daemon.frames > frames)
    assert run.stop() == 0
    peer.close()


def test_lost_camera_is_reported_and_stops_the_mower_a_failed_frame_degrades(
    small_demo: tuple[Path, list[SceneTruth]], modem: NullModem
) -> None:
    recording, _ = small_demo
    cfg = _config(modem.port_b, recording, auto_resume=True, resume_after_s=0.3)
    camera = ScriptedCamera(recording, lambda n: {3: "torn", 6: "lost"}.get(n), lost_s=2.0)
    with MockController(modem.port_a) as ctl:
        run = Running(Daemon(cfg, source=camera))
        assert wait_until(lambda: camera.n > 6, 8.0)
        assert run.daemon.errors == 1 and run.daemon.frames >= 4  # the torn frame was counted, not fatal
        assert ctl.wait_for(lambda s: s.last["MOWER_PERCEPTION_STATUS"].state == encode.STATE_CAMERA_LOST, 2.0)
        lost = ctl.state.last["MOWER_PERCEPTION_STATUS"]
        assert lost.stop == 1 and lost.stop_reason & encode.REASON_CAMERA_LOST
        # no frames, yet the status keeps flowing at link.status_rate_hz (5 Hz)
        n0, t0 = ctl.state.received["MOWER_PERCEPTION_STATUS"], time.monotonic()
        time.sleep(0.6)
        rate = (ctl.state.received["MOWER_PERCEPTION_STATUS"] - n0) / (time.monotonic() - t0)
        assert rate >= 2.5, rate  # 5 Hz configured, 2 Hz is the contract
        assert ctl.state.last["MOWER_PERCEPTION_STATUS"].state == encode.STATE_CAMERA_LOST
        assert ctl.wait_for(lambda s: s.mode == MODE_HOLD, 1.0)
        # the camera comes back: state ok, the mower resumes
        assert ctl.wait_for(lambda s: s.last["MOWER_PERCEPTION_STATUS"].state == encode.STATE_OK, 4.0)
        assert ctl.wait_for(lambda s: s.mode == MODE_AUTO, 3.0)
        assert run.stop() == 0
    assert not any("FAIL-SAFE" in e for e in ctl.snapshot()["events"][1:])  # statuses never stopped flowing


def test_late_frames_stop_the_mower(small_demo: tuple[Path, list[SceneTruth]], modem: NullModem) -> None:
    """A live camera that delivers every frame 450 ms after its capture (over the default 300 ms)."""
    recording, _ = small_demo
    camera = ScriptedCamera(recording, lambda n: "late" if n >= 4 else None, late_s=0.45)
    with MockController(modem.port_a) as ctl:
        run = Running(Daemon(_config(modem.port_b, recording), source=camera))
        assert ctl.wait_for(lambda s: "MOWER_PERCEPTION_STATUS" in s.last
                            and s.last["MOWER_PERCEPTION_STATUS"].frames >= 7, 8.0)
        st = ctl.state.last["MOWER_PERCEPTION_STATUS"]
        assert (st.state, st.stop, st.stop_reason) == (encode.STATE_DEGRADED, 1, encode.REASON_LATE)
        assert st.latency >= 450
        assert ctl.wait_for(lambda s: s.mode == MODE_HOLD, 1.0)
        sent = ctl.state.received["OBSTACLE_DISTANCE"]
        time.sleep(0.5)
        assert ctl.state.received["OBSTACLE_DISTANCE"] == sent  # a late frame's distances are stale: not sent
        assert run.stop() == 0


# ------------------------------------------------------------------ process-level: missing port, SIGTERM, fail-safe


def test_a_port_that_never_existed_one_line_and_the_daemon_keeps_perceiving(
    small_demo: tuple[Path, list[SceneTruth]], tmp_path: Path
) -> None:
    recording, _ = small_demo
    port = tmp_path / "serial" / "by-id" / "usb-never-there"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{recording}", "--serial", str(port),
         "--loop", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
    )
    time.sleep(4.0)
    out, err, took = terminate(proc)
    assert took < 2.0
    assert proc.returncode == 0, err
    lines = [ln for ln in err.splitlines() if "usb-never-there" in ln]
    assert len(lines) == 1 and "cannot open" in lines[0], err
    assert len(out.splitlines()) >= 6  # more than one pass over the 6-frame recording


def test_sigterm_sends_a_final_status_and_exits_0_then_the_controller_fail_safe_trips(
    small_demo: tuple[Path, list[SceneTruth]], modem: NullModem
) -> None:
    recording, _ = small_demo
    with MockController(modem.port_a, perception_timeout_ms=500) as ctl:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{recording}", "--serial", modem.port_b,
             "--loop"],
            stderr=subprocess.PIPE, text=True, env=_env(),
        )
        assert ctl.wait_for(lambda s: s.received["OBSTACLE_DISTANCE"] >= 3, 10.0)
        assert ctl.wait_for(lambda s: s.blades_on, 2.0)
        _, err, took = terminate(proc)
        assert took < 2.0 and proc.returncode == 0, err
        assert ctl.wait_for(lambda s: s.last["MOWER_PERCEPTION_STATUS"].stop_reason & encode.REASON_SHUTDOWN, 1.0)
        assert ctl.state.last["MOWER_PERCEPTION_STATUS"].stop == 1
        # nothing more comes: the controller's own fail-safe stops the blades
        assert ctl.wait_for(lambda s: s.failsafe and not s.blades_on, 1.5)
