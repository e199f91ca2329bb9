"""``mowerd run --http HOST:PORT``: a small read-only page to watch the daemon during field set-up.

* ``/``: the page (``live_page.html``): the annotated stream, the perception status, the stop state with
  its reasons and the last messages sent to the motor controller, refreshed twice a second;
* ``/stream.mjpg``: the annotated pictures (``mowerd.annotate``: image, depth, the 72 sectors) as MJPEG;
* ``/status.json``: what the page shows, as JSON.

Nothing on it changes the daemon: only GET and HEAD are served.  The perception thread only hands
over references to its latest frame and result (``LiveView.frame_done``); an encoder thread draws and
encodes a picture only while a stream is open, at most ``http.max_fps`` times a second.  The server
binds to localhost by default; any other address needs the token of ``http.token_file`` (in the query,
``?token=``, which sets a cookie, or as ``Authorization: Bearer``), compared in constant time.
"""

from __future__ import annotations

import contextlib
import functools
import hmac
import http.server
import json
import logging
import math
import socket
import threading
import time
import urllib.parse
from collections import deque
from collections.abc import Callable, Iterator
from http import HTTPStatus
from importlib import resources
from pathlib import Path
from typing import Any

import cv2

from camera.frames import StereoFrame
from mowerd.annotate import Annotator, stop_reasons_text
from mowerd.config import Config
from mowerd.errors import ConfigError
from perception.result import FrameResult
from protocol import encode

log = logging.getLogger(__name__)

#: the addresses served without a token
LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1"}
_COOKIE = "mowerd_token"
_BOUNDARY = "mowerdframe"
#: a stream waits this long for a new picture before checking whether the server is shutting down
_WAIT_S = 1.0


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8080`` for IPv6) -> (host, port); a ConfigError naming ``http.listen``."""
    host, sep, port_text = text.rpartition(":")
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not sep or not host or not 0 <= port <= 65535:
        raise ConfigError(f"http.listen / --http: expected HOST:PORT (e.g. 127.0.0.1:8080), got '{text}'")
    return host, port


def needs_token(host: str) -> bool:
    return host not in LOCAL_HOSTS


def read_token(path: str) -> str:
    try:
        token = Path(path).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"http.token_file {path}: cannot read the token ({exc})") from exc
    if len(token) < 8:
        raise ConfigError(f"http.token_file {path}: the token must have at least 8 characters")
    return token


def _summary(msg: Any) -> str:
    """A message's fields in one short line (arrays shortened)."""
    parts = []
    for key, value in msg.to_dict().items():
        if key == "mavpackettype":
            continue
        if isinstance(value, list):
            if msg.get_type() == "OBSTACLE_DISTANCE" and key == "distances":
                near = [v for v in value if v <= msg.max_distance]
                unknown = sum(v == encode.UINT16_MAX for v in value)
                value = f"[{len(value)}: " + (f"nearest {min(near)} cm" if near else "clear") + (
                    f", {unknown} unknown]" if unknown else "]")
            else:
                continue
        elif isinstance(value, float):
            value = "nan" if math.isnan(value) else f"{value:.3g}"
        parts.append(f"{key}={value}")
    return " ".join(parts)


class LiveView:
    """The daemon's observer behind the page: the latest frame, the pictures, the messages sent."""

    def __init__(self, config: Config, status: Callable[[], encode.PerceptionStatus] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.status_source = status
        self.clock = clock
        self._lock = threading.Lock()
        self._new = threading.Condition(self._lock)
        self._latest: tuple[StereoFrame, FrameResult | None] | None = None
        self._latest_seq = 0
        self._jpeg: bytes | None = None
        self._jpeg_seq = 0
        self._watchers = 0
        self._messages: deque[tuple[float, Any]] = deque(maxlen=config.http.messages_kept)
        self._annotator: Annotator | None = None
        self._annotator_calib: Any = None
        self._stopped = threading.Event()
        self.encoded = 0
        self._encoder = threading.Thread(target=self._encode_loop, name="live-encoder", daemon=True)
        self._encoder.start()

    # -- DaemonObserver (called on the daemon's threads: references only, no work) -------------
    def frame_done(self, frame: StereoFrame, result: FrameResult | None) -> None:
        with self._new:
            self._latest = (frame, result)
            self._latest_seq += 1
            self._new.notify_all()

    def message_sent(self, msg: Any) -> None:
        self._messages.append((self.clock(), msg))

    # -- the pictures --------------------------------------------------------------------------
    @contextlib.contextmanager
    def watching(self) -> Iterator[None]:
        """A stream client is connected for the duration (pictures are encoded only then)."""
        with self._new:
            self._watchers += 1
            self._new.notify_all()
        try:
            yield
        finally:
            with self._new:
                self._watchers -= 1

    def next_jpeg(self, after_seq: int, timeout_s: float = _WAIT_S) -> tuple[bytes | None, int]:
        """The first picture newer than ``after_seq`` (waits up to ``timeout_s``), and its number."""
        with self._new:
            self._new.wait_for(lambda: self._jpeg_seq > after_seq or self._stopped.is_set(), timeout_s)
            if self._jpeg_seq > after_seq:
                return self._jpeg, self._jpeg_seq
            return None, after_seq

    def _work_after(self, seq: int) -> bool:
        """(under the lock) time to stop, or a frame newer than ``seq`` and someone watching."""
        return self._stopped.is_set() or (self._watchers > 0 and self._latest_seq > seq)

    def _encode_loop(self) -> None:
        period = 1.0 / self.config.http.max_fps
        done_seq = 0
        last = -math.inf
        while not self._stopped.is_set():
            with self._new:
                self._new.wait_for(functools.partial(self._work_after, done_seq), _WAIT_S)
                if self._stopped.is_set() or self._watchers == 0 or self._latest_seq <= done_seq:
                    continue
                latest, done_seq = self._latest, self._latest_seq
            wait = last + period - self.clock()
            if wait > 0:
                self._stopped.wait(wait)
                with self._new:  # the newest frame after the pause
                    latest, done_seq = self._latest, self._latest_seq
            last = self.clock()
            assert latest is not None
            try:
                jpeg = self._encode(*latest)
            except Exception:  # a picture that fails is skipped; the page keeps the last one
                log.exception("live page: cannot draw the frame")
                continue
            with self._new:
                self._jpeg, self._jpeg_seq = jpeg, self._jpeg_seq + 1
                self.encoded += 1
                self._new.notify_all()

    def _encode(self, frame: StereoFrame, result: FrameResult | None) -> bytes:
        if self._annotator is None or self._annotator_calib is not frame.calibration:
            self._annotator = Annotator(self.config, frame.calibration)
            self._annotator_calib = frame.calibration
        picture = self._annotator.render(frame, result)
        ok, buf = cv2.imencode(".jpg", picture, [cv2.IMWRITE_JPEG_QUALITY, self.config.http.jpeg_quality])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        return bytes(buf)

    # -- the status ----------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        now = self.clock()
        status = self.status_source() if self.status_source is not None else None
        with self._lock:
            latest = self._latest
            watchers = self._watchers
        out: dict[str, Any] = {"watchers": watchers, "encoded_frames": self.encoded, "max_fps": self.config.http.max_fps}
        if status is not None:
            out.update(
                state=status.state_name, stop=status.stop, stop_reason=status.stop_reason,
                stop_reasons=stop_reasons_text(status.stop_reason) if status.stop else "",
                fps=round(status.fps, 1), latency_ms=round(status.latency_ms, 1),
                nearest_m=None if status.nearest_m is None else round(status.nearest_m, 2),
                frames=status.frames, errors=status.errors, obstacle_count=status.obstacle_count,
                uptime_s=round(status.uptime_us / 1e6, 1),
            )
        if latest is not None:
            frame, result = latest
            out["frame"] = frame.index
            out["obstacles"] = [] if result is None else [o.to_json() for o in result.obstacles]
        out["messages"] = [
            {"age_s": round(now - t, 2), "type": msg.get_type(), "fields": _summary(msg)}
            for t, msg in reversed(list(self._messages))
        ]
        return out

    def close(self) -> None:
        self._stopped.set()
        with self._new:
            self._new.notify_all()
        self._encoder.join(timeout=2.0)


class _Handler(http.server.BaseHTTPRequestHandler):
    server: LiveServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
        log.debug("http %s: " + format, self.client_address[0], *args)

    def _authorized(self, query: dict[str, list[str]]) -> tuple[bool, str | None]:
        """(allowed, token to set as a cookie)."""
        token = self.server.token
        if token is None:
            return True, None
        offered = query.get("token", [None])[0]
        if offered is not None and hmac.compare_digest(offered.encode(), token.encode()):
            return True, offered
        auth = self.headers.get("Authorization", "")
        if auth.startswith("Bearer ") and hmac.compare_digest(auth[7:].strip().encode(), token.encode()):
            return True, None
        for part in self.headers.get("Cookie", "").split(";"):
            name, _, value = part.strip().partition("=")
            if name == _COOKIE and hmac.compare_digest(value.encode(), token.encode()):
                return True, None
        return False, None

    def _send(self, status: HTTPStatus, body: bytes, content_type: str, cookie: str | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        if cookie is not None:
            self.send_header("Set-Cookie", f"{_COOKIE}={cookie}; HttpOnly; SameSite=Strict; Path=/")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def do_HEAD(self) -> None:  # noqa: N802 - http.server's naming
        self.do_GET()

    def do_GET(self) -> None:  # noqa: N802
        url = urllib.parse.urlsplit(self.path)
        allowed, cookie = self._authorized(urllib.parse.parse_qs(url.query))
        if not allowed:
            self._send(HTTPStatus.UNAUTHORIZED, b"a token is needed: open /?token=TOKEN (http.token_file)\n",
                       "text/plain; charset=utf-8")
            return
        view = self.server.view
        if url.path in ("/", "/index.html"):
            self._send(HTTPStatus.OK, self.server.page, "text/html; charset=utf-8", cookie)
        elif url.path == "/status.json":
            self._send(HTTPStatus.OK, json.dumps(view.snapshot()).encode(), "application/json", cookie)
        elif url.path == "/stream.mjpg":
            self._stream(view)
        else:
            self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain; charset=utf-8")

    def _not_allowed(self) -> None:
        self._send(HTTPStatus.METHOD_NOT_ALLOWED, b"the page is read-only\n", "text/plain; charset=utf-8")

    do_POST = do_PUT = do_DELETE = do_PATCH = _not_allowed  # noqa: N815

    def _stream(self, view: LiveView) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={_BOUNDARY}")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        if self.command == "HEAD":
            return
        seq = 0
        with view.watching():
            while not self.server.stopping.is_set():
                jpeg, seq = view.next_jpeg(seq)
                if jpeg is None:
                    continue
                try:
                    self.wfile.write(
                        f"--{_BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n".encode()
                        + jpeg + b"\r\n"
                    )
                    self.wfile.flush()
                except (BrokenPipeError, ConnectionResetError, OSError):
                    return  # the client went away


class LiveServer(http.server.ThreadingHTTPServer):
    """The page's HTTP server (one thread per request) in a thread of its own."""

    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, config: Config, view: LiveView | None = None, listen: str | None = None) -> None:
        host, port = parse_listen(listen or config.http.listen)
        self.token: str | None = None
        if needs_token(host):
            if not config.http.token_file:
                raise ConfigError(
                    f"http.listen {host}:{port}: only localhost (127.0.0.1, ::1) is served without a token; "
                    f"set [http] token_file for another address"
                )
            self.token = read_token(config.http.token_file)
        self.view = view or LiveView(config)
        self.page = resources.files("mowerd").joinpath("live_page.html").read_bytes()
        self.stopping = threading.Event()
        if ":" in host:
            self.address_family = socket.AF_INET6
        try:
            super().__init__((host, port), _Handler)
        except OSError as exc:
            raise ConfigError(f"http.listen {host}:{port}: cannot listen ({exc.strerror or exc})") from exc
        self._thread = threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="live-http", daemon=True)

    @property
    def url(self) -> str:
        host, port = str(self.server_address[0]), self.server_address[1]
        return f"http://{host if ':' not in host else f'[{host}]'}:{port}/"

    def attach(self, daemon: Any) -> LiveServer:
        """Show ``daemon``'s status (``mowerd.daemon.Daemon.status``) and start serving."""
        self.view.status_source = daemon.status
        return self.start()

    def start(self) -> LiveServer:
        self._thread.start()
        log.info("live page on %s%s", self.url, " (token needed)" if self.token else "")
        return self

    # a DaemonObserver: the view does the work
    def frame_done(self, frame: StereoFrame, result: FrameResult | None) -> None:
        self.view.frame_done(frame, result)

    def message_sent(self, msg: Any) -> None:
        self.view.message_sent(msg)

    def close(self) -> None:
        self.stopping.set()
        self.view.close()
        if self._thread.is_alive():
            self.shutdown()
        self.server_close()

