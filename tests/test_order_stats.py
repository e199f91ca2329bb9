"""perception.order_stats gives numpy's median and linear percentiles exactly (not just closely)."""

import numpy as np
import pytest

from perception.order_stats import median, percentiles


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
