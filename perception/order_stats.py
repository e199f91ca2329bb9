"""Order statistics for the obstacle stage: ``np.median`` / ``np.percentile`` (linear), the same
numbers for finite values at a fraction of the cost.

numpy's versions also partition at the array's ends (for their NaN check) and go through several
layers of wrappers; a face's measurement takes a dozen medians of ~2000 values and a few
percentiles of up to tens of thousands, where that is most of their cost.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def median(values: np.ndarray) -> float:
    """``np.median`` of finite values (one partition at the middle one or two)."""
    a = np.asarray(values).ravel()
    half = a.size // 2
    if a.size % 2:
        return float(np.partition(a, half)[half])
    part = np.partition(a, (half - 1, half))
    return float((part[half - 1] + part[half]) / 2)


def percentiles(values: np.ndarray, qs: Sequence[float]) -> list[float]:
    """``np.percentile(values, qs)`` (method "linear") of finite float64 values, with one partition
    at the order statistics the percentiles fall between.

    The same arithmetic as numpy's: virtual index ``(n - 1) q / 100`` between ``a[i]`` and
    ``a[i + 1]`` (both the last element at or beyond it), ``t`` its fraction, then
    ``a + (b - a) t`` for ``t < 0.5`` and ``b - (b - a)(1 - t)`` otherwise.
    """
    a = np.asarray(values).ravel()
    n = a.size
    if a.dtype != np.float64 or n == 0:  # other types promote differently: numpy itself
        return [float(v) for v in np.atleast_1d(np.percentile(a, list(qs)))]
    picks = []
    for q in qs:
        virtual = (n - 1) * (q / 100.0)
        lo = float(np.floor(virtual))
        if virtual >= n - 1:  # at or beyond the last element (numpy's index -1 on both sides)
            i = j = n - 1
            t = virtual + 1.0
        else:
            i, j = int(lo), int(lo) + 1
            t = virtual - lo
        picks.append((i, j, t))
    part = np.partition(a, sorted({k for i, j, _ in picks for k in (i, j)}))
    out = []
    for i, j, t in picks:
        lo_v, hi_v = part[i], part[j]
        diff = hi_v - lo_v
        out.append(float(hi_v - diff * (1.0 - t)) if t >= 0.5 else float(lo_v + diff * t))
    return out
