"""``mowerd bench NAME [--quick] [--seconds N] [--frames N] ...``: dispatch to the benchmark modules in ``bench/``
(``BENCHMARKS``: the names and their modules)."""

from __future__ import annotations

import argparse
import importlib

from mowerd.errors import ConfigError

#: benchmark name -> module with ``main(args) -> int``
BENCHMARKS: dict[str, str] = {
    "accuracy": "bench.accuracy",
    "field": "bench.field",
    "speed": "bench.speed",
    "pedestrians": "bench.pedestrians",
    "link": "bench.link",
    "real": "bench.real",
    "street": "bench.street",
    "foreign": "bench.foreign",
    "mount": "bench.mount",
    "soak": "bench.soak",
    "latency": "bench.latency",
    "priority": "bench.priority",
}


def main(args: argparse.Namespace) -> int:
    try:
        module_name = BENCHMARKS[args.which]
    except KeyError:
        raise ConfigError(f"bench: unknown benchmark '{args.which}' (known: {', '.join(BENCHMARKS)})") from None
    module = importlib.import_module(module_name)
    return int(module.main(args) or 0)
