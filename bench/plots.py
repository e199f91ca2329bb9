"""The benchmarks' plots, saved as PNG next to their tables (matplotlib, no display needed).

``mowerd bench NAME --plots DIR`` (default ``var/bench``) writes them; each benchmark prints the
path of what it saved under its table.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mowerd.annotate import prepare_dir

DEFAULT_PLOT_DIR = "var/bench"


def plot_dir(args: argparse.Namespace | None) -> Path:
    return prepare_dir(getattr(args, "plots", None) or DEFAULT_PLOT_DIR, "--plots")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, ax: Any, path: Path) -> Path:
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def error_vs_distance(
    path: Path,
    series: Sequence[tuple[str, Sequence[float], Sequence[float], Sequence[float]]],
    paper: Mapping[float, float],
    target: Mapping[float, float],
) -> Path:
    """Distance error (%) against distance: per series (label, distances, medians, maxima), the paper's
    curve and the target."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    if paper:
        d = sorted(paper)
        ax.plot(d, [paper[k] for k in d], "k--o", label="paper (Table I)")
    if target:
        d = sorted(target)
        ax.plot(d, [target[k] for k in d], ":", color="grey", marker="s", label="target (half the paper's)")
    for label, dist, med, mx in series:
        line = ax.plot(dist, med, "-o", label=f"{label} median")[0]
        ax.plot(dist, mx, "-", color=line.get_color(), alpha=0.4, label=f"{label} max")
    ax.set_xlabel("distance to the box (m)")
    ax.set_ylabel("distance error (%)")
    ax.set_title("The paper's box on rendered lawns: distance error")
    return _save(plt, fig, ax, path)


def latency_histogram(path: Path, samples: Mapping[str, Sequence[float]], title: str) -> Path:
    """Histograms (one per label) of per-frame latencies in milliseconds, with their medians marked."""
    import numpy as np

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    values = [v for vs in samples.values() for v in vs]
    if values:
        bins = np.linspace(0.0, max(values) * 1.05, 40)
        for label, vs in samples.items():
            patches = ax.hist(vs, bins=bins, alpha=0.55, label=label)[2]
            color = patches[0].get_facecolor() if len(patches) else None
            ax.axvline(float(np.median(vs)), color=color, linestyle="--", linewidth=1)
    ax.set_xlabel("latency per frame (ms); dashed: median")
    ax.set_ylabel("frames")
    ax.set_title(title)
    return _save(plt, fig, ax, path)
