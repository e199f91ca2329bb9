"""Progress bars for the long commands (``replay``, ``record``, ``bench``, ``make-recording``, ``calibrate-mount``).

A bar is drawn on stderr only when stderr is a terminal: piped or logged to a file, nothing is
added (and stdout, which may carry a ``--json`` contract, is never touched).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")


def enabled() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def progress(iterable: Iterable[T], total: int | None = None, desc: str = "", unit: str = "frame") -> Iterator[T]:
    """``iterable`` with a tqdm bar on a terminal's stderr; the iterable itself otherwise."""
    if not enabled():
        yield from iterable
        return
    shown = bar(total, desc, unit)
    try:
        for item in iterable:
            yield item
            shown.update(1)
    finally:
        shown.close()


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def bar(total: int | None = None, desc: str = "", unit: str = "frame") -> Any:
    """A bar advanced by hand (``update(n)``, ``close()``): tqdm on a terminal's stderr, else a no-op."""
    if not enabled():
        return _NoBar()
    from tqdm import tqdm

    # every item is drawn (an item is a frame or a scene: tens of milliseconds at least), so the bar never
    # skips the last count however fast or slow the run goes
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, leave=False,
                mininterval=0.0, miniters=1)


#: a bar that shows nothing (a placeholder before a real one is made)
NO_BAR = _NoBar()
