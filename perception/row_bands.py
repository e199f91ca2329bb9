"""Standard errors by row bands (batch means): how much a reading taken over a face can be trusted.

A face's disparity is read over hundreds of pixels, but their errors are not independent: texture that
aliases (a plank's joint 1 px wide rounded to a different column in each view), a face that is not quite
one plane, or the lawn smeared into its lowest rows shifts whole rows together, and the pixels' own
scatter does not show it.  The batch-means estimate does: the face's rows are cut into bands, each band
gives its own reading, and the standard error of their mean is their spread over the square root of
their number.  The face fit (``perception.depth``) and the blob's cost curve (``perception.cost_curve``)
both give theirs this way, so the two can be weighted against each other by the same measure.
"""

from __future__ import annotations

import math

import numpy as np

#: the bands a reading's rows are cut into: a few pixels' rows each on a small far face, enough bands
#: that the spread of their readings is itself a usable estimate (5 degrees of freedom)
ROW_BANDS = 6
#: fewer bands than this leave the spread unknown
MIN_BANDS = 3


def row_bands(rows: np.ndarray, use: np.ndarray | None = None) -> list[np.ndarray]:
    """The indices of the pixels (of the ``use`` ones) in ``ROW_BANDS`` bands of consecutive ``rows``, as
    many pixels in each as can be; fewer bands where there are fewer rows."""
    idx = np.flatnonzero(np.ones(rows.shape, dtype=bool) if use is None else use)
    if idx.size == 0:
        return []
    order = idx[np.argsort(rows[idx], kind="stable")]
    bands = min(ROW_BANDS, int(np.unique(rows[idx]).size))
    return [b for b in np.array_split(order, bands) if b.size]


def batch_sd(readings: list[float]) -> float:
    """The standard error of the mean of one reading per band; inf with fewer than ``MIN_BANDS``."""
    if len(readings) < MIN_BANDS:
        return float("inf")
    return float(np.std(readings, ddof=1) / math.sqrt(len(readings)))


def inverse_variance_weight(sd_a: float, sd_b: float) -> float | None:
    """The weight of reading b in the inverse-variance mean of two readings with standard errors ``sd_a``
    and ``sd_b`` (1 where a's is unknown, 0 where b's is); None where neither is known or both are 0."""
    if not math.isfinite(sd_b):
        return 0.0 if math.isfinite(sd_a) else None
    if not math.isfinite(sd_a):
        return 1.0
    total = sd_a * sd_a + sd_b * sd_b
    return sd_a * sd_a / total if total > 0 else None
