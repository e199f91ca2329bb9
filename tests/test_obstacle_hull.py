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


def test_merged_fragments_keep_the_hull_of_both():
    """Two fragments of one face (side by side, one range) become one obstacle whose image hull, drawn by
    ``--annotate``, covers both fragments' hulls."""
    from perception.fragments import merge_fragments
    from perception.obstacles import hull_polygon
    from perception.result import Obstacle

    def fragment(x: int) -> Obstacle:
        sub = np.ones((40, 30), dtype=bool)
        return Obstacle(id=0, distance_m=3.0, bearing_deg=0.0, width_m=0.2, height_m=0.5, bbox=(x, 100, 30, 40),
                        confidence=0.9, lateral_m=(x - 320) / 150.0,
                        hull_px=hull_polygon(sub) + np.array([x, 100], dtype=np.int32))

    (merged,) = merge_fragments([fragment(300), fragment(332)], gap_px=5, depth_ratio=0.08)
    assert merged.hull_px is not None
    xs, ys = merged.hull_px[:, 0], merged.hull_px[:, 1]
    assert xs.min() == 300 and xs.max() == 332 + 29 and ys.min() == 100 and ys.max() == 139


def test_floating_obstacles_are_kept_only_as_fragments_of_standing_ones():
    """A floating obstacle (``ObstacleExtractor._floats_beyond_range``) is kept where it touches a standing
    one at its range, directly or through another kept fragment; one alone, or a depth jump behind, is not."""
    from perception.fragments import fragments_of_standing
    from perception.result import Obstacle

    def box(x: int, distance_m: float = 6.0) -> Obstacle:
        return Obstacle(id=0, distance_m=distance_m, bearing_deg=0.0, width_m=0.2, height_m=0.5,
                        bbox=(x, 100, 20, 30), confidence=0.9)

    standing = [box(300)]
    beside, beside_that, alone, behind = box(322), box(344), box(500), box(280, distance_m=7.0)
    kept = fragments_of_standing(standing, [beside_that, alone, behind, beside], gap_px=5, depth_ratio=0.08)
    assert {id(o) for o in kept} == {id(beside), id(beside_that)}
    assert fragments_of_standing([], [beside, alone], gap_px=5, depth_ratio=0.08) == []
