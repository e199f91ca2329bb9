"""Progress bars: drawn on a real terminal's stderr, absent when stderr is a pipe; stdout stays the JSON."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import struct
import subprocess
import termios
import threading
from pathlib import Path

from conftest import MOWERD


def _run_with_terminal_stderr(args: list[str]) -> tuple[int, str, str]:
    """Run with stderr on a pseudo-terminal (stdout a pipe); returns (rc, stdout, what the terminal showed)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # a terminal 120 columns wide
    shown = bytearray()

    def drain() -> None:
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # the terminal closed (EIO) when the child exited
                return
            if not chunk:
                return
            shown.extend(chunk)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        proc = subprocess.run(args, stdout=subprocess.PIPE, stderr=slave, text=True, timeout=300)
    finally:
        os.close(slave)
    reader.join(timeout=10)
    os.close(master)
    return proc.returncode, proc.stdout, shown.decode(errors="replace")


def test_replay_shows_a_bar_on_a_terminal_and_keeps_stdout_json(demo_recording: Path):
    rc, out, terminal = _run_with_terminal_stderr([MOWERD, "replay", str(demo_recording), "--json"])
    assert rc == 0, terminal
    assert "replay" in terminal and "3/3" in terminal and "frame/s" in terminal
    assert [json.loads(line)["frame"] for line in out.splitlines()] == [0, 1, 2]


def test_no_bar_when_stderr_is_not_a_terminal(demo_recording: Path):
    proc = subprocess.run([MOWERD, "replay", str(demo_recording), "--json"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0
    assert "frame/s" not in proc.stderr and "\r" not in proc.stderr and "3/3" not in proc.stderr


def test_make_recording_shows_a_bar_on_a_terminal(tmp_path: Path):
    rc, _, terminal = _run_with_terminal_stderr(
        [MOWERD, "make-recording", str(tmp_path / "rec"), "--scene", "empty", "--frames", "2"])
    assert rc == 0, terminal
    assert "make-recording: " in terminal and "2/2" in terminal


def test_record_shows_a_bar_on_a_terminal(tmp_path: Path):
    rc, _, terminal = _run_with_terminal_stderr(
        [MOWERD, "record", "--camera", "synthetic:empty?frames=2&width=320&height=200", "--out", str(tmp_path / "r")])
    assert rc == 0, terminal
    assert "record: " in terminal and "2frame" in terminal.replace(" ", "") and "frame/s" in terminal
