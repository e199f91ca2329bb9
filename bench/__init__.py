"""Benchmarks that print tables: ``mowerd bench accuracy|speed|pedestrians``."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence


def quick_flag(args: argparse.Namespace | None) -> bool:
    """The ``--quick`` flag of ``mowerd bench`` (False when a benchmark is called without arguments)."""
    return bool(getattr(args, "quick", False))


def script(doc: str | None, main: Callable[[argparse.Namespace], int], argv: Sequence[str] | None = None) -> int:
    """``python -m bench.NAME [--quick]``: the benchmark's ``main`` with the command line parsed."""
    p = argparse.ArgumentParser(description=(doc or "").strip().splitlines()[0] if doc else None)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--plots", metavar="DIR", help="where to save the plots (default var/bench)")
    return main(p.parse_args(argv))
