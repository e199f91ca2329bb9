"""filled_hull (from each row's end pixels) fills the same pixels as the hull of all the mask's pixels."""

import cv2
import numpy as np

from perception.obstacles import filled_hull


def _hull_of_all_pixels(sub: np.ndarray) -> np.ndarray:
    out = np.zeros(sub.shape, dtype=np.uint8)
    ys, xs = np.nonzero(sub)
    if xs.size:
        cv2.fillConvexPoly(out, cv2.convexHull(np.stack([xs, ys], axis=1).astype(np.int32)), 1)
    return out


def test_filled_hull_equals_hull_of_all_pixels() -> None:
    rng = np.random.default_rng(4)
    for _ in range(400):
        h, w = (int(v) for v in rng.integers(1, 60, 2))
        sub = rng.random((h, w)) < rng.uniform(0.005, 0.9)
        if rng.random() < 0.5:  # blob-like, as the obstacle components are
            sub = cv2.dilate(sub.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        np.testing.assert_array_equal(filled_hull(sub), _hull_of_all_pixels(sub))


def test_filled_hull_of_an_empty_mask_is_empty() -> None:
    assert not filled_hull(np.zeros((5, 7), dtype=bool)).any()
