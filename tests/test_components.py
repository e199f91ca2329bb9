"""perception.obstacles.components labels a mask on its bounding box exactly as OpenCV labels the frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.obstacles import components


def _blobs(seed: int, shape: tuple[int, int]) -> np.ndarray:
    rng = np.random.default_rng(seed)
    mask = np.zeros(shape, dtype=np.uint8)
    for _ in range(int(rng.integers(1, 12))):
        h, w = (int(v) for v in rng.integers(1, 40, 2))
        y, x = int(rng.integers(0, shape[0] - h)), int(rng.integers(0, shape[1] - w))
        mask[y : y + h, x : x + w] = rng.random((h, w)) < 0.7  # ragged: holes and 4-connectivity matter
    return mask


@pytest.mark.parametrize("seed", range(12))
def test_components_match_opencv_on_the_whole_frame(seed: int) -> None:
    mask = _blobs(seed, (200, 320))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
    got_count, got_labels, got_stats = components(mask)
    assert got_count == count
    np.testing.assert_array_equal(got_labels, labels)
    np.testing.assert_array_equal(got_stats[1:], stats[1:])  # the background's row is not measured


def test_an_empty_mask_has_only_the_background() -> None:
    count, labels, stats = components(np.zeros((40, 60), dtype=np.uint8))
    assert count == 1 and not labels.any() and stats.shape == (1, 5)


def test_a_mask_touching_the_frame_edges() -> None:
    mask = np.zeros((50, 70), dtype=np.uint8)
    mask[0, :] = 1
    mask[:, -1] = 1
    mask[20:30, 10:15] = 1
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
    got = components(mask)
    assert got[0] == count
    np.testing.assert_array_equal(got[1], labels)
    np.testing.assert_array_equal(got[2][1:], stats[1:])
