"""Worker threads at a lower scheduling priority than the perception thread.

On Linux every thread has its own nice value (``setpriority(PRIO_PROCESS, tid)``), which sets its weight in
the kernel's fair scheduler: a thread 5 nice levels up weighs about a third of one at its own level. A
thread may always raise its own value; lowering it again needs ``CAP_SYS_NICE`` or an ``RLIMIT_NICE`` that
allows it (systemd's ``LimitNICE=``; the unit sets neither), so a thread's priority is set once, when it
starts, and work that needs another priority gets a thread of its own.

The whole-frame person detector's windows run on such a thread (``pedestrians.worker_nice``): their result is
needed only after the obstacles, while the stereo's bands beside them hold up the frame's telemetry.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

log = logging.getLogger(__name__)

#: the highest nice value (the lowest priority) Linux has
MAX_NICE = 19


def lower_this_thread(by: int) -> int | None:
    """Raise the calling thread's nice value by ``by`` (capped at ``MAX_NICE``); the new value, or None where
    threads have no priorities of their own (not Linux) or the system refused (logged)."""
    if by <= 0 or not sys.platform.startswith("linux"):
        return None
    tid = threading.get_native_id()
    try:
        nice = min(MAX_NICE, os.getpriority(os.PRIO_PROCESS, tid) + by)
        os.setpriority(os.PRIO_PROCESS, tid, nice)
    except OSError as exc:
        log.warning("thread %s: could not lower its priority by %d: %s", threading.current_thread().name, by, exc)
        return None
    return nice


def lowered_pool(workers: int, name: str, by: int) -> ThreadPoolExecutor:
    """A pool of ``workers`` threads named ``name``, each ``by`` nice levels below the thread that starts it
    (the pool starts its threads on the first submissions)."""
    return ThreadPoolExecutor(workers, thread_name_prefix=name, initializer=lower_this_thread, initargs=(by,))
