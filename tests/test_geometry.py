"""Geometry: depth from disparity, back-projection, height above ground with pitch and roll, ground axes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camera.frames import Calibration, Mount
from camera.mount_geometry import ground_points_to_camera
from perception.geometry import (
    GroundPlane,
    back_project,
    back_project_pixels,
    bearing_deg,
    depth_from_disparity,
    disparity_from_depth,
    ray_dot,
)

CALIB = Calibration(640, 400, 441.25, 441.25, 319.5, 199.5, 0.075, Mount(0.35, 8.0, 0.0))


def test_depth_from_disparity_is_f_b_over_d_and_zero_when_unknown() -> None:
    d = np.array([[33.09375, 3.309375, 0.0, -1.0]], dtype=np.float32)
    z = depth_from_disparity(d, 441.25, 0.075)
    assert z.dtype == np.float32
    np.testing.assert_allclose(z[0, :2], [1.0, 10.0], rtol=1e-5)
    assert z[0, 2] == 0.0 and z[0, 3] == 0.0
    np.testing.assert_allclose(disparity_from_depth(z, 441.25, 0.075)[0, :2], d[0, :2], rtol=1e-5)


def test_back_project_pixel_rays() -> None:
    z = np.zeros((400, 640), dtype=np.float32)
    z[199, 319 + 44] = 2.0  # 44 px right of the (near) centre
    pts = back_project(z, CALIB)
    x, y, zz = pts[199, 363]
    assert zz == pytest.approx(2.0)
    assert x == pytest.approx((363 - 319.5) / 441.25 * 2.0, rel=1e-5)
    assert y == pytest.approx((199 - 199.5) / 441.25 * 2.0, rel=1e-5)
    one = back_project_pixels(np.array([363.0]), np.array([199.0]), np.array([2.0]), CALIB)[0]
    np.testing.assert_allclose(one, pts[199, 363], rtol=1e-5)


def test_ray_dot_gives_the_points_coordinates_along_an_axis() -> None:
    rng = np.random.default_rng(3)
    z = rng.uniform(0.5, 12.0, (400, 640)).astype(np.float32)
    plane = GroundPlane.from_mount(Mount(0.35, 8.0, 2.0))
    fwd, right, h = plane.ground_coordinates(back_project(z, CALIB))
    fwd_axis, right_axis = plane.axes()
    np.testing.assert_allclose(z * ray_dot(CALIB, fwd_axis), fwd, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(z * ray_dot(CALIB, right_axis), right, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(z * ray_dot(CALIB, plane.normal) + plane.offset_m, h, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("pitch,roll", [(0.0, 0.0), (8.0, 0.0), (15.0, 3.0), (5.0, -4.0), (-3.0, 2.0)])
def test_height_above_ground_with_pitch_and_roll(pitch: float, roll: float) -> None:
    mount = Mount(0.42, pitch, roll)
    plane = GroundPlane.from_mount(mount)
    assert plane.offset_m == pytest.approx(0.42)
    # points in the mower's ground frame (X right, Y forward, Z up) at known heights
    ground = np.array([[0.5, 3.0, 0.0], [-1.2, 7.5, 0.0], [0.0, 1.0, 0.2], [2.0, 9.0, 0.558]])
    cam = ground_points_to_camera(ground, mount)
    np.testing.assert_allclose(plane.height(cam), ground[:, 2], atol=1e-9)
    fwd, right, h = plane.ground_coordinates(cam)
    np.testing.assert_allclose(fwd, ground[:, 1], atol=1e-9)
    np.testing.assert_allclose(right, ground[:, 0], atol=1e-9)
    p, r = plane.pitch_roll_deg()
    assert p == pytest.approx(pitch, abs=1e-9) and r == pytest.approx(roll, abs=1e-9)


def test_level_camera_height_is_the_papers_h_c_minus_y() -> None:
    plane = GroundPlane.from_mount(Mount(0.4, 0.0, 0.0))
    pts = np.array([[0.1, 0.4, 3.0], [0.0, -0.2, 5.0], [0.3, 0.35, 2.0]])
    np.testing.assert_allclose(plane.height(pts), 0.4 - pts[:, 1], atol=1e-12)


def test_plane_from_points_and_tilt() -> None:
    mount = Mount(0.3, 10.0, 0.0)
    rng = np.random.default_rng(0)
    g = np.c_[rng.uniform(-2, 2, 200), rng.uniform(1, 8, 200), np.zeros(200)]
    fitted = GroundPlane.from_points(ground_points_to_camera(g, mount))
    assert fitted.offset_m == pytest.approx(0.3, abs=1e-9)
    assert fitted.tilt_to_deg(GroundPlane.from_mount(mount)) == pytest.approx(0.0, abs=1e-6)
    assert fitted.tilt_to_deg(GroundPlane.from_mount(Mount(0.3, 12.0, 0.0))) == pytest.approx(2.0, abs=1e-6)


def test_bearing_zero_ahead_positive_right() -> None:
    assert float(bearing_deg(5.0, 0.0)) == 0.0
    assert float(bearing_deg(1.0, 1.0)) == pytest.approx(45.0)
    assert float(bearing_deg(4.0, -1.0)) == pytest.approx(-math.degrees(math.atan2(1, 4)))
