"""sd_notify over a real AF_UNIX datagram socket named by NOTIFY_SOCKET."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from mowerd.sdnotify import Notifier, watchdog_interval_s


@pytest.fixture
def listener(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield sock, path
    sock.close()


def recv_all(sock: socket.socket) -> list[str]:
    out = []
    sock.settimeout(0.05)
    try:
        while True:
            out.append(sock.recv(4096).decode())
    except (TimeoutError, BlockingIOError):
        pass
    return out


def test_no_socket_is_a_noop() -> None:
    n = Notifier(environ={})
    assert not n.enabled and not n.watchdog_enabled
    assert n.ready() is False and n.watchdog_tick() is False and n.stopping() is False


def test_messages_arrive_on_a_path_socket(listener: tuple[socket.socket, str]) -> None:
    sock, path = listener
    with Notifier(environ={"NOTIFY_SOCKET": path}) as n:
        assert n.ready("camera retrying") is True
        assert n.status("10.0 fps, ok") is True
        assert n.stopping("SIGTERM") is True
    assert recv_all(sock) == ["READY=1\nSTATUS=camera retrying", "STATUS=10.0 fps, ok", "STOPPING=1\nSTATUS=SIGTERM"]


def test_abstract_socket_name() -> None:
    name = f"mowerd-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(b"\0" + name.encode())
    try:
        Notifier(environ={"NOTIFY_SOCKET": "@" + name}).ready()
        sock.settimeout(2.0)
        assert sock.recv(100) == b"READY=1"
    finally:
        sock.close()


def test_status_newlines_do_not_inject_assignments(listener: tuple[socket.socket, str]) -> None:
    sock, path = listener
    Notifier(environ={"NOTIFY_SOCKET": path}).status("bad\nREADY=1")
    assert recv_all(sock) == ["STATUS=bad READY=1"]


def test_a_vanished_socket_does_not_raise(tmp_path: Path) -> None:
    n = Notifier(environ={"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert n.enabled and n.ready() is False


@pytest.mark.parametrize(
    "env, pid, expected",
    [
        ({}, 1, None),
        ({"WATCHDOG_USEC": "4000000"}, 1, 4.0),
        ({"WATCHDOG_USEC": "4000000", "WATCHDOG_PID": "1"}, 1, 4.0),
        ({"WATCHDOG_USEC": "4000000", "WATCHDOG_PID": "2"}, 1, None),
        ({"WATCHDOG_USEC": "0"}, 1, None),
        ({"WATCHDOG_USEC": "soon"}, 1, None),
    ],
)
def test_watchdog_interval(env: dict[str, str], pid: int, expected: float | None) -> None:
    assert watchdog_interval_s(env, pid) == expected


def test_watchdog_ticks_ping_within_half_the_interval_and_are_rate_limited(
    listener: tuple[socket.socket, str],
) -> None:
    sock, path = listener
    now = [100.0]
    n = Notifier(environ={"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"}, clock=lambda: now[0])
    assert n.watchdog_s == 2.0
    pings = []
    received = []
    for _ in range(100):  # a 10 fps main loop for 10 s
        if n.watchdog_tick():
            pings.append(now[0])
            received.append(sock.recv(100))
        now[0] += 0.1
    gaps = [b - a for a, b in zip(pings, pings[1:], strict=False)]
    assert pings[0] == 100.0
    assert max(gaps) <= 1.0 + 1e-9  # at least every half of WATCHDOG_USEC
    assert len(pings) < 25  # not one datagram per frame
    assert received == [b"WATCHDOG=1"] * len(pings)
    assert recv_all(sock) == []


def test_a_full_receive_queue_never_blocks_the_sender(listener: tuple[socket.socket, str]) -> None:
    sock, path = listener
    n = Notifier(environ={"NOTIFY_SOCKET": path})
    results = [n.status(f"frame {i}") for i in range(2000)]  # nobody reads: the queue fills up
    assert results[0] is True and results[-1] is False


def test_no_progress_no_ping(listener: tuple[socket.socket, str]) -> None:
    """The ping comes only from the loop's ticks: without ticks, nothing is sent however long we wait."""
    sock, path = listener
    n = Notifier(environ={"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "100000"})
    assert n.watchdog_tick() is True
    sock.settimeout(0.3)
    assert sock.recv(100) == b"WATCHDOG=1"
    with pytest.raises(TimeoutError):
        sock.recv(100)
