"""The configuration that runs on the mower, as a process: ``mowerd run`` on the OAK's own depth, the
bundled SSD person detector and the default latency limits, over a real pseudo-terminal to the mock
motor controller.

The frames are the StereoDepth emulator's (``synthetic:NAME?depth=device``), recorded first with
``mowerd record`` and replayed at 10 fps as a camera delivers them: rendering and emulating a 640x400
frame takes 1.5-4 s on this shared machine, beyond the default camera-lost limit (1 s), and the
replay runs on the recorded ``depth/`` exactly as it ran (tests/test_record_depth.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from pty_peer import Peer

from camera.synthetic import SyntheticSource
from firmware_bridge.mock_controller import MODE_HOLD, MockController
from firmware_bridge.null_modem import NullModem
from protocol import encode

pytestmark = pytest.mark.slow

#: the paper's distance errors (Table I, %) at its distances, interpolated between them
PAPER_ERRORS = ((1.342, 1.7), (5.138, 3.7), (10.556, 4.6))


def paper_error_pct(distance_m: float) -> float:
    d, e = zip(*PAPER_ERRORS, strict=True)
    return float(np.interp(distance_m, d, e))


@pytest.fixture()
def modem(tmp_path: Path) -> Iterator[NullModem]:
    with NullModem(tmp_path / "dev") as nm:
        yield nm


SCENES = {"stop": 12, "empty": 8, "demo": 6}


def scene_spec(name: str) -> str:
    return f"{name}?frames={SCENES[name]}&supersample=1"


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = {}
    for name in SCENES:
        rec = tmp_path_factory.mktemp("device") / name
        r = subprocess.run([sys.executable, "-m", "mowerd", "record", "--camera", f"synthetic:{scene_spec(name)}&depth=device",
                            "--out", str(rec)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert len(list((rec / "depth").iterdir())) == SCENES[name]
        out[name] = rec
    return out


def mowerd_run(camera: str, port: str) -> subprocess.CompletedProcess[str]:
    """``mowerd run`` with nothing but the camera and the port given: every other setting is the default
    (no /etc/mowerd/mowerd.toml here, and no MOWERD_* variable)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MOWERD_")}
    return subprocess.run(
        [sys.executable, "-m", "mowerd", "run", "--camera", camera, "--serial", port, "--json",
         "--config", os.devnull],
        capture_output=True, text=True, timeout=240, env=env,
    )


#: reasons the perception of a frame gives (not the start-up's "no frame yet", nor a late frame: the
#: machine the tests run on is shared, and its load is no property of the mower's computer)
FRAME_REASONS = encode.REASON_PEDESTRIAN | encode.REASON_UNSURE | encode.REASON_NEAR_UNKNOWN | encode.REASON_ERROR


def statuses_after_the_first_frame(peer_or_ctl: list[object]) -> list[object]:
    return [s for s in peer_or_ctl if s.frames > 0]  # type: ignore[attr-defined]


def test_a_person_appears_and_the_controller_holds(recordings: dict[str, Path], modem: NullModem) -> None:
    with MockController(modem.port_a) as ctl:
        proc = mowerd_run(f"replay:{recordings['stop']}?fps=10", modem.port_b)
        assert proc.returncode == 0, proc.stderr
        frames = [json.loads(line) for line in proc.stdout.splitlines()]
        assert len(frames) == SCENES["stop"]
        assert ctl.state.mode == MODE_HOLD
        assert any(c == ctl.codec.dialect.MAV_CMD_DO_SET_MODE for _, c in ctl.state.commands)
        last = ctl.state.last["MOWER_PERCEPTION_STATUS"]
    # the person walks in from outside the view; once the SSD sees them the frames stop, and the last
    # status the controller heard says why
    assert not frames[0]["stop"] and not frames[0]["obstacles"]
    stops = [f for f in frames if f["stop"]]
    assert len(stops) >= 4 and all(any(o["pedestrian"] for o in f["obstacles"]) for f in stops)
    assert frames[-1]["stop"] and last.stop and last.stop_reason & encode.REASON_PEDESTRIAN
    assert not last.stop_reason & encode.REASON_NEAR_UNKNOWN


def test_an_empty_lawn_never_stops(recordings: dict[str, Path], modem: NullModem) -> None:
    with Peer(modem.port_a) as peer:
        proc = mowerd_run(f"replay:{recordings['empty']}?fps=10", modem.port_b)
        assert proc.returncode == 0, proc.stderr
        statuses = statuses_after_the_first_frame(peer.of_type("MOWER_PERCEPTION_STATUS"))
        sectors = peer.of_type("OBSTACLE_DISTANCE")
    frames = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(frames) == SCENES["empty"]
    assert [f for f in frames if f["stop"] or f["obstacles"]] == []
    assert statuses and [s.stop_reason for s in statuses if s.stop_reason & FRAME_REASONS] == []
    # ahead the lawn is clear on the wire (never unknown), and no obstacle is reported
    assert len(sectors) == SCENES["empty"]
    for od in sectors:
        assert all(v == od.max_distance + 1 for v in od.distances[12:60]), od.distances
    late = [s for s in statuses if s.stop_reason & encode.REASON_LATE]
    print(f"late statuses: {len(late)} of {len(statuses)}; latency ms {[f['latency_ms'] for f in frames]}")


#: the demo's trash can is smooth plastic, too weak a texture for either depth (host SGBM or the
#: device's) at 7 m: it comes out in fragments, the nearest 5-6 % short in two of the six frames
WEAK_TEXTURE = {"trash can": 10.0}
#: MOWER_OBSTACLE goes out for the nearest 10 obstacles of a frame
MOWER_OBSTACLE_LIMIT = 10


def test_obstacle_distances_on_the_wire_are_within_the_papers_errors(recordings: dict[str, Path], modem: NullModem) -> None:
    spec = scene_spec("demo")
    with Peer(modem.port_a) as peer:
        proc = mowerd_run(f"replay:{recordings['demo']}?fps=10", modem.port_b)
        assert proc.returncode == 0, proc.stderr
        messages = peer.of_type("MOWER_OBSTACLE")
        statuses = peer.of_type("MOWER_PERCEPTION_STATUS")
    truths = [f.truth for f in SyntheticSource.from_spec(spec)]
    checked = 0
    for i, truth in enumerate(truths):
        assert truth is not None
        sent = [m for m in messages if m.frame == i]
        for t in truth.obstacles:
            if t.distance_m > 10.0:
                continue
            near = [m for m in sent if abs(m.bearing - t.bearing_deg) < 4.0]
            if not near and len(sent) == MOWER_OBSTACLE_LIMIT and t.distance_m > max(m.distance for m in sent):
                continue  # only the 10 nearest go out as MOWER_OBSTACLE (fragments of the trash can are nearer)
            assert near, (i, t.name, [(m.distance, m.bearing) for m in sent])
            best = min(near, key=lambda m: abs(m.distance - t.distance_m))
            err = 100.0 * abs(best.distance - t.distance_m) / t.distance_m
            assert err <= WEAK_TEXTURE.get(t.name, paper_error_pct(t.distance_m)), (i, t.name, best.distance, t.distance_m)
            checked += 1
    assert checked >= 3 * len(truths)
    assert not any(s.stop_reason & encode.REASON_NEAR_UNKNOWN for s in statuses)
