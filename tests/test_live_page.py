"""``mowerd run --http``: the live page in a real headless browser (Debian's chromium driven by Playwright).

The daemon runs as a user starts it, on a recording of the synthetic "stop" scene (a pedestrian walks
in from the right after the first frames), looped; the stop comes from the perception itself.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import MOWERD
from hil_recording import write_frames

from camera.synthetic import SCENARIOS, oakd_calibration, render

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


#: the recording: the "stop" scene's lawn before the pedestrian is in view, then the pedestrian walking in;
#: at 3 fps the clear part (4 s) outlasts the stop's hold (stop.resume_after_s = 3 s), so each loop of the
#: replay shows "no stop" and then "STOP"
CLEAR_FRAMES, STOP_FROM, STOP_FRAMES, REPLAY_FPS = 12, 10, 6, 3


@pytest.fixture(scope="module")
def stop_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("live") / "stop"
    scenario = SCENARIOS["stop"]
    calib = oakd_calibration(mount=scenario.mount)
    scenes = [dataclasses.replace(scenario.scene_at(0, 10.0, 0), seed=i) for i in range(CLEAR_FRAMES)]
    scenes += [scenario.scene_at(STOP_FROM + i, 10.0, 0) for i in range(STOP_FRAMES)]
    write_frames(out, calib, (render(sc, calib, index=i, timestamp_ns=i * 100_000_000) for i, sc in enumerate(scenes)))
    return out


class Daemon:
    def __init__(self, proc: subprocess.Popen[str], url: str) -> None:
        self.proc, self.url = proc, url

    def status(self, query: str = "") -> dict:
        with urllib.request.urlopen(self.url + "status.json" + query, timeout=5) as r:
            return json.loads(r.read())


def _start(recording: Path, host: str, tmp_path: Path, extra_env: dict[str, str] | None = None) -> Daemon:
    port = _free_port(host)
    env = dict(os.environ, MOWERD_SERVICE_MAX_LATENCY_MS="5000", MOWERD_HTTP_MAX_FPS="4", **(extra_env or {}))
    log = open(tmp_path / f"daemon-{host}.log", "w")  # noqa: SIM115 - closed with the process
    proc = subprocess.Popen(
        [MOWERD, "run", "--camera", f"replay:{recording}", "--serial", "", "--fps", str(REPLAY_FPS), "--loop",
         "--http", f"{host}:{port}", "--config", str(tmp_path / "none.toml")],
        stdout=subprocess.DEVNULL, stderr=log, text=True, env=env,
    )
    url = f"http://{host}:{port}/"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"daemon exited {proc.returncode}: {(tmp_path / f'daemon-{host}.log').read_text()}")
        try:
            urllib.request.urlopen(url + "status.json", timeout=2).close()
            return Daemon(proc, url)
        except urllib.error.HTTPError:
            return Daemon(proc, url)  # it answers (e.g. 401 without a token)
        except OSError:
            time.sleep(0.2)
    proc.kill()
    raise AssertionError("the live page did not come up")


def _stop(d: Daemon) -> None:
    d.proc.terminate()
    try:
        d.proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        d.proc.kill()


@pytest.fixture
def local_daemon(stop_recording: Path, tmp_path: Path) -> Iterator[Daemon]:
    (tmp_path / "none.toml").write_text("")
    d = _start(stop_recording, "127.0.0.1", tmp_path)
    yield d
    _stop(d)


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).exists(), "Debian's chromium is needed (apt-get install chromium; .ci/run installs it)"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        yield b
        b.close()


def _wait(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_page_loads_streams_new_frames_and_shows_the_stop(local_daemon: Daemon, browser, tmp_path: Path):
    page = browser.new_page(viewport={"width": 1720, "height": 1000})
    page.goto(local_daemon.url)
    assert page.title() == "mowerd live"
    # the MJPEG stream shows the annotated pictures (1680x400: image, depth, sectors)
    _wait(lambda: page.evaluate("document.getElementById('stream').naturalWidth") == 1680, 30, "the first picture")
    first = page.locator("#stream").screenshot()
    frame0 = page.evaluate("document.body.dataset.frame")
    _wait(lambda: page.evaluate("document.body.dataset.frame") != frame0, 20, "a new frame in the status")
    time.sleep(1.0)
    second = page.locator("#stream").screenshot()
    a = cv2.imdecode(np.frombuffer(first, np.uint8), cv2.IMREAD_COLOR)
    b = cv2.imdecode(np.frombuffer(second, np.uint8), cv2.IMREAD_COLOR)
    assert a.shape == b.shape and float(np.abs(a.astype(int) - b.astype(int)).mean()) > 0.1, "the stream froze"
    # the status: first the lawn is clear, then the pedestrian walks in and the mower is stopped
    _wait(lambda: page.inner_text("#stop") == "no stop", 40, "the clear state")
    assert page.inner_text("#state") == "ok"
    _wait(lambda: page.inner_text("#stop") == "STOP", 40, "the stop")
    assert "pedestrian" in page.inner_text("#reasons")
    _wait(lambda: "person" in page.inner_text("#obstacles") or page.inner_text("#stop") != "STOP", 10, "the person")
    # the messages sent to the controller are listed, newest first
    messages = page.inner_text("#messages")
    assert "MOWER_PERCEPTION_STATUS" in messages and "HEARTBEAT" in messages
    time.sleep(0.6)  # one more picture with the stop in it
    shot = tmp_path / "live-page.png"
    page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 10_000
    print(f"screenshot of the live page: {shot}")
    page.close()


def test_pictures_are_encoded_only_while_watched_and_at_most_at_max_fps(local_daemon: Daemon):
    _wait(lambda: local_daemon.status().get("frames", 0) >= 2, 30, "frames")
    before = local_daemon.status()
    time.sleep(1.5)
    after = local_daemon.status()
    assert after["frames"] > before["frames"] and after["encoded_frames"] == 0 and after["watchers"] == 0
    with urllib.request.urlopen(local_daemon.url + "stream.mjpg", timeout=10) as stream:
        assert stream.headers["Content-Type"].startswith("multipart/x-mixed-replace")
        t0 = time.monotonic()
        parts = 0
        last_jpeg = b""
        while time.monotonic() - t0 < 3.0:
            line = stream.readline()
            if line.lower().startswith(b"content-length:"):
                n = int(line.split(b":")[1])
                stream.readline()
                last_jpeg = stream.read(n)
                parts += 1
        elapsed = time.monotonic() - t0
    img = cv2.imdecode(np.frombuffer(last_jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (400, 1680, 3)
    assert parts >= 2
    assert parts <= 4 * elapsed + 2  # http.max_fps = 4 (and the 3 fps replay gives fewer)


def test_the_page_is_read_only(local_daemon: Daemon):
    req = urllib.request.Request(local_daemon.url, data=b"stop=0", method="POST")
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(req, timeout=5)
    assert err.value.code == 405


def test_other_bind_refused_without_a_token(stop_recording: Path, tmp_path: Path, browser):
    (tmp_path / "none.toml").write_text("")
    # no token file configured: a non-localhost bind does not start
    proc = subprocess.run(
        [MOWERD, "run", "--camera", f"replay:{stop_recording}", "--serial", "", "--http", "127.0.0.2:0",
         "--config", str(tmp_path / "none.toml")], capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2 and "token_file" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    token = "s3cret-field-token"
    (tmp_path / "token").write_text(token + "\n")
    d = _start(stop_recording, "127.0.0.2", tmp_path, {"MOWERD_HTTP_TOKEN_FILE": str(tmp_path / "token")})
    try:
        for path in ("", "status.json", "stream.mjpg", "status.json?token=wrong"):
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(d.url + path, timeout=5)
            assert err.value.code == 401, path
        assert "state" in d.status(f"?token={token}")
        req = urllib.request.Request(d.url + "status.json", headers={"Authorization": f"Bearer {token}"})
        with urllib.request.urlopen(req, timeout=5) as r:
            assert r.status == 200
        # in the browser: the token in the page's address sets a cookie that the stream and the status use
        page = browser.new_page()
        page.goto(d.url + f"?token={token}")
        _wait(lambda: page.evaluate("document.getElementById('stream').naturalWidth") == 1680, 30, "the picture")
        _wait(lambda: page.inner_text("#state") in ("ok", "degraded"), 20, "the status")
        page.close()
        page = browser.new_page()
        response = page.goto(d.url)
        assert response is not None and response.status == 401
        page.close()
    finally:
        _stop(d)
