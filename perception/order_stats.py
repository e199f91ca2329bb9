"""Order statistics for the obstacle stage: ``np.median`` / ``np.percentile`` (linear), the same
numbers for finite values at a fraction of the cost.

numpy's versions also partition at the array's ends (for their NaN check) and go through several
layers of wrappers; a face's measurement takes a dozen medians of ~2000 values and a few
percentiles of up to tens of thousands, where that is most of their cost.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

#: from this many values on, several order statistics at once are read off a sort: numpy's partition
#: at two or more positions slows down several-fold there (50 against 22 us at 6000 values)
_SORT_FROM = 4096


def order_statistics(a: np.ndarray, ks: Sequence[int]) -> list[Any]:
    """The values at the sorted positions ``ks`` (ascending, distinct) of the 1-D array ``a`` of finite
    values: as ``np.partition(a, ks)[ks]``.  One position: one partition; two neighbours (k, k + 1),
    as a median or a percentile needs: the partition at k + 1 and the largest value before it."""
    if len(ks) == 1:
        return [np.partition(a, ks[0])[ks[0]]]
    if len(ks) == 2 and ks[1] == ks[0] + 1:
        part = np.partition(a, ks[1])
        return [part[: ks[1]].max(), part[ks[1]]]
    part = np.sort(a) if a.size >= _SORT_FROM else np.partition(a, list(ks))
    return [part[k] for k in ks]


def median(values: np.ndarray) -> float:
    """``np.median`` of finite values (a partition at the middle one or two)."""
    a = np.asarray(values).ravel()
    half = a.size // 2
    if a.size % 2:
        return float(order_statistics(a, [half])[0])
    lo, hi = order_statistics(a, [half - 1, half])
    return float((lo + hi) / 2)


def row_medians(values: np.ndarray) -> np.ndarray:
    """``np.median(values, axis=1)`` of a 2-D array of finite values (numpy's vectorised sort of short
    rows is several times faster than its partition along them)."""
    ordered = np.sort(values, axis=1)
    half = ordered.shape[1] // 2
    if ordered.shape[1] % 2:
        return ordered[:, half]
    return np.asarray((ordered[:, half - 1] + ordered[:, half]) / 2)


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
    ks = sorted({k for i, j, _ in picks for k in (i, j)})
    at = dict(zip(ks, order_statistics(a, ks), strict=True))
    out = []
    for i, j, t in picks:
        lo_v, hi_v = at[i], at[j]
        diff = hi_v - lo_v
        out.append(float(hi_v - diff * (1.0 - t)) if t >= 0.5 else float(lo_v + diff * t))
    return out
