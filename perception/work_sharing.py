"""Work shared between the perception thread and its workers: queued parts the caller takes back.

A frame's parallel work (SGBM's bands, the SSD's windows) is queued on the perception's worker threads in
order; when the perception thread comes to need the results, it runs itself every part no worker has
begun yet, from the last one back (the workers take them from the front).  The thread that gets more of
the CPU, whichever it is (the other may share its core with another process), so does more of the parts:
a dynamic split, where a fixed one leaves the fast thread waiting for the slow one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import TypeVar

T = TypeVar("T")


def join_taking_back(futures: Sequence[Future[T]], run: Callable[[int], T]) -> list[T]:
    """The results of ``futures`` in order; ``run(i)`` computes part ``i`` here when its future was not
    begun (``Future.cancel`` succeeds only then), trying from the last part back until one has begun."""
    taken: dict[int, T] = {}
    for i in reversed(range(len(futures))):
        if not futures[i].cancel():
            break  # begun, and so are the ones before it (a worker takes them in order)
        taken[i] = run(i)
    return [taken[i] if i in taken else f.result() for i, f in enumerate(futures)]
