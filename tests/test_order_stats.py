"""perception.order_stats gives numpy's median and linear percentiles exactly (not just closely)."""

import numpy as np
import pytest

from perception.order_stats import median, order_statistics, percentiles, row_medians


@pytest.mark.parametrize("n", [1, 2, 3, 10, 11, 999, 2000, 20001])
def test_median_equals_numpy(n: int) -> None:
    rng = np.random.default_rng(n)
    for dtype in (np.float64, np.float32):
        for _ in range(5):
            x = (rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3)).astype(dtype)
            assert median(x) == float(np.median(x))
    ties = np.round(rng.standard_normal(n), 1)  # many equal values
    assert median(ties) == float(np.median(ties))


@pytest.mark.parametrize("n", [1, 2, 5, 100, 101, 2001, 30000])
def test_percentiles_equal_numpy(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    qs = [0.0, 1.0, 2.0, 25.0, 50.0, 98.0, 99.0, 100.0, float(rng.uniform(0, 100))]
    for _ in range(5):
        x = rng.standard_normal(n) * 10.0 ** rng.uniform(-2, 2) + rng.uniform(-3, 3)
        assert percentiles(x, qs) == [float(v) for v in np.percentile(x, qs)]
        assert percentiles(x, [qs[2]]) == [float(np.percentile(x, qs[2]))]


def test_percentiles_of_other_types_fall_back_to_numpy() -> None:
    x = np.random.default_rng(0).standard_normal(101).astype(np.float32)
    assert percentiles(x, [2.0, 98.0]) == [float(v) for v in np.percentile(x, [2.0, 98.0])]


@pytest.mark.parametrize("shape", [(1, 1), (3, 2), (40, 33), (150, 64), (7, 301)])
def test_row_medians_equal_numpy(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    for dtype in (np.float32, np.float64):
        x = (rng.integers(0, 256, shape) * rng.uniform(0.5, 2.0)).astype(dtype)  # grey levels: many ties
        got = row_medians(x)
        assert got.dtype == np.median(x, axis=1).dtype
        np.testing.assert_array_equal(got, np.median(x, axis=1))
        dev = np.abs(x - got[:, None])
        np.testing.assert_array_equal(row_medians(dev), np.median(dev, axis=1))


@pytest.mark.parametrize("n", [2, 17, 4095, 4096, 12001])
def test_order_statistics_equal_a_sort(n: int) -> None:
    rng = np.random.default_rng(n)
    x = np.round(rng.standard_normal(n), 2)
    ordered = np.sort(x)
    for ks in ([0], [n - 1], [0, 1], [n // 2 - 1, n // 2], sorted({0, n // 3, n // 2, n - 1})):
        assert [float(v) for v in order_statistics(x, ks)] == [float(ordered[k]) for k in ks]
