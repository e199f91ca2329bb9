"""Test helper: a process supervisor with systemd's ``Restart=on-failure`` semantics, for a machine without a
systemd manager (a container: ``systemd-run --user`` has no bus to talk to).

``Restart=`` and ``RestartSec=`` are read from the real unit (``systemd/mowerd.service``).  As systemd
does with ``on-failure``, the service is started again ``RestartSec`` after it exited with a non-zero
status or was killed by a signal other than the clean ones (SIGHUP, SIGINT, SIGTERM, SIGPIPE); a clean
exit (status 0, or one of those signals) ends it.
"""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

UNIT = Path(__file__).resolve().parent.parent / "systemd" / "mowerd.service"
_CLEAN_SIGNALS = {signal.SIGHUP, signal.SIGINT, signal.SIGTERM, signal.SIGPIPE}


def unit_setting(name: str, unit: Path = UNIT) -> str:
    match = re.search(rf"^{name}=(.*)$", unit.read_text(), re.MULTILINE)
    assert match, f"{unit}: no {name}="
    return match.group(1).strip()


def seconds(value: str) -> float:
    """A systemd time span as the unit writes it ("2s", "500ms", "1min", "3")."""
    match = re.fullmatch(r"([\d.]+)\s*(ms|s|min)?", value)
    assert match, value
    return float(match.group(1)) * {"ms": 1e-3, "s": 1.0, "min": 60.0, None: 1.0}[match.group(2)]


def systemd_manager_available() -> bool:
    """Whether ``systemd-run --user`` could start a transient service here."""
    if shutil.which("systemd-run") is None:
        return False
    probe = subprocess.run(["systemctl", "--user", "is-system-running"], capture_output=True, text=True)
    return probe.stdout.strip() in ("running", "degraded")


def restart_wanted(policy: str, returncode: int) -> bool:
    if policy == "always":
        return True
    if policy != "on-failure":
        raise AssertionError(f"Restart={policy}: not modelled here")
    if returncode < 0:
        return signal.Signals(-returncode) not in _CLEAN_SIGNALS
    return returncode != 0


class Supervisor:
    """Run ``argv``, restarting it as the unit's ``Restart=`` says; ``starts`` holds each start's time."""

    def __init__(self, argv: list[str], env: dict[str, str]) -> None:
        self.argv, self.env = argv, env
        self.policy = unit_setting("Restart")
        self.restart_s = seconds(unit_setting("RestartSec"))
        self.starts: list[float] = []
        self.exits: list[int] = []
        self.proc: subprocess.Popen[bytes] | None = None
        self._stop = threading.Event()
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, name="supervisor", daemon=True)
        self._thread.start()
        self._started.wait(10.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.proc = subprocess.Popen(self.argv, env=self.env, stdout=subprocess.DEVNULL,
                                         stderr=subprocess.DEVNULL)
            self.starts.append(time.monotonic())
            self._started.set()
            rc = self.proc.wait()
            self.exits.append(rc)
            if self._stop.is_set() or not restart_wanted(self.policy, rc):
                return
            self._stop.wait(self.restart_s)

    def stop(self) -> None:
        """``systemctl stop``: SIGTERM, no restart."""
        self._stop.set()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self._thread.join(timeout=10)
