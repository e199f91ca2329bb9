"""Black-box contract checks of ``mowerd run`` and the command line, found by QA.

* SIGTERM (``request_stop``) ends the daemon within 2 s even while a frame is
  still being processed (a slow board): the final status goes out at once.
* ``--json`` owns stdout: writes below Python (depthai's native logger prints to
  fd 1) land on stderr, not between the JSON objects.
* Every command-line error is one line on stderr with exit status 2.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from conftest import MOWERD
from hil_recording import write_small_recording
from pty_peer import Peer, terminate, wait_until
from test_sdnotify_daemon import Listener

from camera.replay import ReplaySource
from firmware_bridge.null_modem import NullModem
from mowerd.config import Config
from mowerd.daemon import Daemon
from perception.pipeline import Perception
from perception.result import FrameResult
from protocol import encode


def test_a_stop_signal_landing_while_run_holds_its_event_lock_still_stops_the_daemon(tmp_path: Path) -> None:
    """Regression (CI, stop 18: a daemon still perceiving minutes after logging "signal 15: stopping"): a
    signal handler runs on the main thread between two bytecodes, and ``run``'s loop sleeps in
    ``Event.wait``, which holds the event's lock around its checks; a handler that set the event waited
    for that lock forever. Here the signal lands exactly there: the daemon must still stop."""
    recording = tmp_path / "rec"
    write_small_recording(recording, "demo", frames=3)
    script = textwrap.dedent("""
        import signal, sys
        from camera.replay import ReplaySource
        from mowerd.config import Config
        from mowerd.daemon import Daemon, install_stop_signals
        config = Config()
        config.pedestrians.detector = "none"  # no frame needs to be perceived: only the stop is tested
        daemon = Daemon(config, source=ReplaySource(sys.argv[1]))
        install_stop_signals(daemon)
        with daemon._stopping._cond:  # what Event.wait holds while it checks the flag (CPython)
            signal.raise_signal(signal.SIGTERM)  # the handler runs here, on this thread
        sys.exit(daemon.run())
    """)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", script, str(recording)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert time.monotonic() - t0 < 30.0


def test_stop_request_in_a_slow_frame_ends_the_daemon_within_2_s_with_a_final_status(tmp_path: Path) -> None:
    recording = tmp_path / "rec"
    write_small_recording(recording, "demo", frames=3)
    in_slow_frame, release = threading.Event(), threading.Event()

    def slow_board(config: Config, calibration: object) -> object:
        real = Perception(config, calibration).process  # the real pipeline, on a board that stalls on frame 1

        def process(frame: object, on_obstacles: object = None) -> FrameResult:
            result = real(frame, on_obstacles)
            if result.frame >= 1:
                in_slow_frame.set()
                release.wait(30.0)
            return result

        return process

    cfg = Config()
    cfg.pedestrians.detector = "none"
    cfg.service.max_latency_ms = 60_000.0
    with NullModem(tmp_path / "dev") as modem:
        peer = Peer(modem.port_a)
        cfg.link.serial = modem.port_b
        daemon = Daemon(cfg, source=ReplaySource(recording), processor_factory=slow_board)  # type: ignore[arg-type]
        rc: list[int] = []
        runner = threading.Thread(target=lambda: rc.append(daemon.run()), daemon=True)
        runner.start()
        try:
            assert in_slow_frame.wait(60.0)
            t_stop = time.monotonic()
            daemon.request_stop()
            runner.join(timeout=5.0)
            took = time.monotonic() - t_stop
            assert not runner.is_alive() and rc == [0]
            assert took < 2.0, took

            def shutdown_status_at() -> float | None:
                for m, t in zip(list(peer.msgs), list(peer.times), strict=False):
                    if m.get_type() == "MOWER_PERCEPTION_STATUS" and m.stop_reason & encode.REASON_SHUTDOWN:
                        return t
                return None

            assert wait_until(lambda: shutdown_status_at() is not None, 1.0)
            at = shutdown_status_at()
            assert at is not None and at - t_stop < 0.5  # sent at once, not after the frame in progress
        finally:
            release.set()
            peer.close()


def test_json_stdout_sends_writes_below_python_to_stderr() -> None:
    code = (
        "import os\n"
        "from mowerd.cli import json_stdout\n"
        "out = json_stdout()\n"
        "os.write(1, b'native library noise\\n')\n"
        "print('python noise')\n"
        "out.write('{\"frame\": 0}\\n')\n"
        "out.flush()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == '{"frame": 0}\n'
    assert "native library noise" in proc.stderr and "python noise" in proc.stderr


@pytest.mark.skipif(os.environ.get("MOWERD_DEVICE") == "1", reason="an OAK is attached: not the no-camera case")
def test_run_depthai_json_without_a_camera_keeps_stdout_clean(tmp_path: Path) -> None:
    listener = Listener(tmp_path / "notify.sock")
    env = {**os.environ, "NOTIFY_SOCKET": listener.path, "MOWERD_PEDESTRIANS_DETECTOR": "none"}
    proc = subprocess.Popen(
        [MOWERD, "run", "--camera", "depthai", "--serial", str(tmp_path / "no-port"), "--json"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert wait_until(lambda: any("camera lost" in m for m in listener.messages("STATUS=")), 60.0), listener.got
        out, err, _ = terminate(proc)
    finally:
        proc.kill()
        listener.close()
    assert proc.returncode == 0, err
    assert out == ""  # no frame: no JSON line, and nothing else either
    assert "Traceback" not in err


CLI_ERRORS = [
    ([], "the following arguments are required: COMMAND"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["replay"], "the following arguments are required: RECORDING"),
    (["run", "--fps", "fast"], "argument --fps: invalid float value: 'fast'"),
    (["replay", __file__], "not a folder"),
    (["run", "--camera", "replay:", "--serial", "/nonexistent-port"], "no recording folder given"),
    (["mock-controller", "--serial", "/nonexistent-port", "--duration", "-1"], "--duration: must be 0"),
    (["mock-controller", "--serial", "/nonexistent-port", "--perception-timeout-ms", "0"], "must be positive"),
]


@pytest.mark.parametrize(("argv", "message"), CLI_ERRORS, ids=[" ".join(a) or "nothing" for a, _ in CLI_ERRORS])
def test_command_line_errors_are_one_line_with_exit_2(argv: list[str], message: str) -> None:
    env = {**os.environ, "MOWERD_PEDESTRIANS_DETECTOR": "none"}
    proc = subprocess.run([MOWERD, *argv], capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if " INFO " not in ln and " WARNING " not in ln]
    assert len(errors) == 1, proc.stderr
    assert message in errors[0] and "error:" in errors[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_config_check_names_the_file_and_key_of_an_unknown_detector(tmp_path: Path) -> None:
    bad = tmp_path / "mowerd.toml"
    bad.write_text('[pedestrians]\ndetector = "yolo"\n')
    proc = subprocess.run([MOWERD, "config", "check", str(bad)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        f"mowerd config: error: {bad}: [pedestrians] detector: unknown detector 'yolo' (known: cascade, hog, none, ssd)"
    ]
    good = tmp_path / "good.toml"
    good.write_text('[pedestrians]\ndetector = "hog"\n')
    proc = subprocess.run([MOWERD, "config", "check", str(good)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout == f"{good}: ok\n", proc.stderr
