"""Test helper: an in-process daemon on its own thread (to look at its counters while it runs).

Every ``Running`` is stopped after its test by the ``stop_daemons`` fixture (conftest.py), so a failed
assertion does not leave a daemon running into the next test.
"""

from __future__ import annotations

import threading

from mowerd.daemon import Daemon

RUNNING: list[Running] = []


class Running:
    """An in-process daemon on its own thread."""

    def __init__(self, daemon: Daemon) -> None:
        self.daemon = daemon
        self.rc: int | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        RUNNING.append(self)

    def _run(self) -> None:
        self.rc = self.daemon.run()

    def stop(self) -> int | None:
        self.daemon.request_stop()
        self.thread.join(timeout=3.0)
        assert not self.thread.is_alive()
        return self.rc

    def __enter__(self) -> Running:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.thread.is_alive():
            self.stop()


def stop_all() -> None:
    while RUNNING:
        run = RUNNING.pop()
        if run.thread.is_alive():
            run.stop()
