"""perception.work_sharing: the caller runs the queued parts no worker has begun, the workers' results
are awaited, all in order (real thread pools)."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

from perception.work_sharing import join_taking_back


def test_parts_no_worker_has_begun_run_on_the_caller_the_begun_ones_are_awaited() -> None:
    release, begun = threading.Event(), threading.Event()
    ran_on: dict[int, str] = {}

    def part(i: int) -> int:
        ran_on[i] = threading.current_thread().name
        if i == 0:
            begun.set()
            release.wait(5.0)  # the worker is busy with part 0 while the caller comes to join
        return i * 10

    with ThreadPoolExecutor(1, thread_name_prefix="worker") as pool:
        futures = [pool.submit(part, i) for i in range(4)]
        assert begun.wait(5.0)
        threading.Timer(0.2, release.set).start()
        assert join_taking_back(futures, part) == [0, 10, 20, 30]
    caller = threading.current_thread().name
    assert ran_on[0].startswith("worker")
    assert [ran_on[i] for i in (1, 2, 3)] == [caller] * 3


def test_parts_the_workers_have_done_are_taken_as_they_are() -> None:
    with ThreadPoolExecutor(2) as pool:
        futures = [pool.submit(lambda i=i: i + 1) for i in range(3)]
        for f in futures:
            f.result()
        assert join_taking_back(futures, lambda i: -1) == [1, 2, 3]
