"""A flat face measured from its silhouette edges (perception/silhouette_edges.py), on pairs built here:
a dark flat face before a bright sky at a known sub-pixel disparity, with noise, and with cameras that
differ in gain and sharpness."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.silhouette_edges import flat_face_edges, lone_edge_face

_H, _W = 120, 200
_LEFT, _RIGHT = 80.3, 106.7  # the face's edges in the left view (px)
_TOP, _BOTTOM = 40, 80


def _view(left_edge: float, right_edge: float, supersample: int = 16) -> np.ndarray:
    """A face of grey 60 between the columns (sub-pixel, area-sampled) on a sky of 200."""
    xs = (np.arange(_W * supersample) + 0.5) / supersample
    row = np.where((xs >= left_edge) & (xs < right_edge), 60.0, 200.0).reshape(_W, supersample).mean(axis=1)
    img = np.tile(row, (_H, 1))
    img[:_TOP] = 200.0
    img[_BOTTOM:] = 120.0  # a lawn below
    return img


def _u8(img: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    return np.clip(np.rint(img + rng.normal(0.0, sigma, img.shape)), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("disparity", [3.2, 7.65])
def test_the_edges_give_the_face_its_disparity_and_its_columns(disparity: float) -> None:
    rng = np.random.default_rng(0)
    left = _u8(_view(_LEFT, _RIGHT), rng, 2.0)
    right = _u8(_view(_LEFT - disparity, _RIGHT - disparity), rng, 2.0)
    box = (int(_LEFT) - 6, _TOP, int(_RIGHT - _LEFT) + 13, _BOTTOM - _TOP)  # SGBM's mask, fattened
    face = flat_face_edges(left, right, box, round(disparity), 2.0)
    assert face is not None
    assert abs(face.disparity_px - disparity) < 0.1
    # columns in pixel-index coordinates (pixel i's centre at i, as the calibration's cx): the edge at
    # 80.3 px of the continuous image lies at 79.8
    assert abs(face.left_px - (_LEFT - 0.5)) < 0.2 and abs(face.right_px - (_RIGHT - 0.5)) < 0.2


def test_a_brighter_and_softer_right_camera_leaves_the_disparity() -> None:
    rng = np.random.default_rng(1)
    disparity = 3.2
    left = _u8(_view(_LEFT, _RIGHT), rng, 2.0)
    soft = cv2.GaussianBlur(_view(_LEFT - disparity, _RIGHT - disparity), (0, 0), 1.0)
    right = _u8(1.12 * soft + 5.0, rng, 2.0)
    box = (int(_LEFT) - 6, _TOP, int(_RIGHT - _LEFT) + 13, _BOTTOM - _TOP)
    face = flat_face_edges(left, right, box, 3.0, 2.0)
    assert face is not None
    assert abs(face.disparity_px - disparity) < 0.15


def _across_the_horizon(left_edge: float, right_edge: float, supersample: int = 16) -> np.ndarray:
    """``_view``'s face in grey 120 with the horizon through it: the sky (200) beside its top 12 rows, a
    lawn of about its own grey (116) beside the rest (the far box of a low camera)."""
    xs = (np.arange(_W * supersample) + 0.5) / supersample
    on_face = ((xs >= left_edge) & (xs < right_edge)).reshape(_W, supersample).mean(axis=1)
    img = np.empty((_H, _W))
    img[:52] = 200.0 + on_face * (120.0 - 200.0)
    img[52:] = 116.0 + on_face * (120.0 - 116.0)
    img[:_TOP] = 200.0
    img[_BOTTOM:] = 116.0
    return img


def test_a_face_with_the_horizon_through_it_has_its_edges_where_the_sky_is_beside_it() -> None:
    # beside its upper rows the background is brighter than the face, beside its lower rows a little darker:
    # its edges show only above the horizon, where they step the other way than the lawn's median level
    # says (one sign for the whole box, from the background's median, found no left edge on the independent
    # renderer's 9.3 m box through a faulty rig, and the box was measured 0.76-0.99 m wide for 0.59)
    rng = np.random.default_rng(4)
    disparity = 3.55
    left = _u8(_across_the_horizon(_LEFT, _RIGHT), rng, 2.0)
    right = _u8(_across_the_horizon(_LEFT - disparity, _RIGHT - disparity), rng, 2.0)
    box = (int(_LEFT) - 6, _TOP, int(_RIGHT - _LEFT) + 13, _BOTTOM - _TOP)
    face = flat_face_edges(left, right, box, 3.4, 2.0)
    assert face is not None
    assert abs(face.disparity_px - disparity) < 0.1
    assert abs(face.left_px - (_LEFT - 0.5)) < 0.2 and abs(face.right_px - (_RIGHT - 0.5)) < 0.2


def test_a_rounded_outline_is_no_face_with_vertical_edges() -> None:
    # a dome (a rock of grey 60) with the sky beside its upper half and a lawn of its own grey beside its
    # lower half: its outline shows only where it curves in towards its top, and the median column of
    # those rows is no side of it (a rock 0.38 m wide was measured 0.19 m)
    rng = np.random.default_rng(5)
    disparity, cx, half = 3.2, 93.5, 13.0

    def dome(shift: float) -> np.ndarray:
        img = np.full((_H, _W), 200.0)
        img[60:] = 60.0
        for r in range(_TOP, 60):
            w = half * np.sqrt(max(0.0, 1.0 - ((_BOTTOM - r) / (_BOTTOM - _TOP)) ** 2))
            img[r] = _view(cx - w - shift, cx + w - shift)[r]
        return img

    left, right = _u8(dome(0.0), rng, 2.0), _u8(dome(disparity), rng, 2.0)
    box = (int(cx - half) - 6, _TOP, int(2 * half) + 13, _BOTTOM - _TOP)
    assert flat_face_edges(left, right, box, 3.0, 2.0) is None


def test_a_box_reaching_past_the_image_is_measured_on_its_part_in_it() -> None:
    # (a blob's box lies in its image; a caller's box that reaches past the bottom or the right edge is
    # clipped to it, not an error)
    rng = np.random.default_rng(6)
    disparity = 3.2
    left = _u8(_view(_LEFT, _RIGHT), rng, 2.0)[: _BOTTOM - 4]
    right = _u8(_view(_LEFT - disparity, _RIGHT - disparity), rng, 2.0)[: _BOTTOM - 4]
    box = (int(_LEFT) - 6, _TOP, int(_RIGHT - _LEFT) + 13, _BOTTOM - _TOP)
    face = flat_face_edges(left, right, box, 3.0, 2.0)
    assert face is not None and abs(face.disparity_px - disparity) < 0.1
    assert flat_face_edges(left, right, (_W - 10, _TOP, 40, 20), 3.0, 2.0) is None


def test_no_edge_no_face() -> None:
    # a blob on the flat sky alone: no step stands out of the noise
    rng = np.random.default_rng(2)
    sky = np.full((_H, _W), 200.0)
    assert flat_face_edges(_u8(sky, rng, 2.0), _u8(sky, rng, 2.0), (70, 40, 50, 40), 3.0, 2.0) is None


def _lone_pair(shift_of_left_edge: float, rng: np.random.Generator, sigma: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """The face of grey 60 before a backdrop of 66 on its left (its left side faint: a step of 1.5 sigma
    per pixel) and the sky on its right, at disparity 3.2, its left side shifted in the right view by
    ``shift_of_left_edge`` instead."""
    def view(left_edge: float, right_edge: float, supersample: int = 16) -> np.ndarray:
        img = _view(left_edge, right_edge)
        xs = (np.arange(_W * supersample) + 0.5) / supersample
        row = np.select([xs < left_edge, xs < right_edge], [66.0, 60.0], 200.0).reshape(_W, supersample).mean(axis=1)
        img[_TOP:_BOTTOM] = row
        return img

    return (_u8(view(_LEFT, _RIGHT), rng, sigma),
            _u8(view(_LEFT - shift_of_left_edge, _RIGHT - 3.2), rng, sigma))


def _strip_at_the_right_side() -> tuple[int, int, int, int]:
    """SGBM's blob: the strip along the face's right side alone."""
    return (int(_RIGHT) - 4, _TOP, 8, _BOTTOM - _TOP)


def test_a_lone_edge_finds_its_face_across_the_flat_side() -> None:
    left, right = _lone_pair(3.2, np.random.default_rng(3))
    face = lone_edge_face(left, right, _strip_at_the_right_side(), 3.0, 4.0, 60, lambda *_: True)
    assert face is not None
    assert abs(face.left_px - (_LEFT - 0.5)) < 0.5 and abs(face.right_px - (_RIGHT - 0.5)) < 0.5
    assert abs(face.disparity_px - 3.2) < 0.3


def test_a_lone_edge_takes_no_partner_at_another_disparity_nor_across_texture() -> None:
    # the step on the left is something 1.5 px farther (a backdrop's own edge), or the side between is
    # textured (the lawn): no face
    left, right = _lone_pair(1.7, np.random.default_rng(4))
    assert lone_edge_face(left, right, _strip_at_the_right_side(), 3.0, 4.0, 60, lambda *_: True) is None
    left, right = _lone_pair(3.2, np.random.default_rng(3))
    assert lone_edge_face(left, right, _strip_at_the_right_side(), 3.0, 4.0, 60, lambda *_: False) is None
