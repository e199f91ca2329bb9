"""``mowerd run --camera depthai`` on a machine without an OAK: camera lost, retrying, not a crash.

The real depthai package, no device: the daemon must come up (READY), report
"camera lost" to the controller over the real pty link and to systemd, keep
its watchdog alive from the deliberate camera-lost state, and stop on SIGTERM
with exit 0 within 2 s.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest
from conftest import MOWERD
from pty_peer import Peer, terminate, wait_until
from test_sdnotify_daemon import Listener

from firmware_bridge.null_modem import NullModem
from protocol import encode


@pytest.mark.skipif(os.environ.get("MOWERD_DEVICE") == "1", reason="an OAK is attached: not the no-camera case")
def test_run_without_a_camera_reports_camera_lost_and_keeps_running(tmp_path: Path) -> None:
    listener = Listener(tmp_path / "notify.sock")
    with NullModem(tmp_path / "dev") as modem:
        peer = Peer(modem.port_b)
        env = {**os.environ, "NOTIFY_SOCKET": listener.path, "WATCHDOG_USEC": "2000000",
               "MOWERD_PEDESTRIANS_DETECTOR": "none"}
        proc = subprocess.Popen(
            [MOWERD, "run", "--camera", "depthai", "--serial", modem.port_a],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        try:
            assert wait_until(lambda: listener.messages("READY=1"), 60.0), listener.got
            lost = encode.STATE_CAMERA_LOST
            assert wait_until(lambda: any(m.state == lost for m in peer.of_type("MOWER_PERCEPTION_STATUS")), 10.0)
            assert wait_until(lambda: any("camera lost" in m for m in listener.messages("STATUS=")), 10.0)
            t_lost = time.monotonic()
            time.sleep(3.0)  # several retry rounds
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            statuses = peer.of_type("MOWER_PERCEPTION_STATUS")
            last = statuses[-1]
            assert last.state == lost and last.stop and last.stop_reason & encode.REASON_CAMERA_LOST
            pings = [t for t in listener.times("WATCHDOG=1") if t > t_lost]
            assert len(pings) >= 3  # the camera-lost loop keeps the watchdog alive
            _, err, took = terminate(proc, 5)
        finally:
            proc.kill()
            peer.close()
            listener.close()
    assert proc.returncode == 0, err
    assert took < 2.0
    assert "no OAK device found" in err
    assert "Traceback" not in err and "terminate called" not in err
    assert listener.messages("STOPPING=1")
