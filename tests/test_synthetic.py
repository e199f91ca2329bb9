"""The synthetic renderer: stereo consistency, exact depth and truth, conventions, the frame source."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from stereo_truth import away_from_depth_edges, truth_disparity, warp_right_onto_left

from camera.frames import Mount
from camera.mount_geometry import camera_points_to_ground
from camera.source import open_source
from camera.synthetic import (
    Billboard,
    Box,
    Scene,
    Stone,
    SyntheticSource,
    oakd_calibration,
    render,
)
from mowerd.errors import ConfigError

SMALL = dict(width=320, height=200)


def _back_project(depth: np.ndarray, calib) -> np.ndarray:
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    x = (u - calib.cx) / calib.fx * depth
    y = (v - calib.cy) / calib.fy * depth
    return np.dstack([x, y, depth])


def test_right_view_is_the_left_shifted_by_the_exact_disparity():
    """A frontal face at Z = fx * B / 10 px appears exactly 10 px to the left in the right view:
    the textures live in the world, so both cameras see the very same surface."""
    cal = oakd_calibration(mount=Mount(0.35, 0.0, 0.0))
    z = cal.fx * cal.baseline_m / 10.0
    for texture in ("brick", "cardboard", "gravel"):
        box = Box.at_distance(z, 0.0, 1.2, 0.3, 0.9, texture=texture)
        f = render(Scene([box], noise_sigma=0.0), cal)
        x, y, w, h = f.truth.obstacles[0].bbox
        face_l = f.left[y + 2 : y + h - 2, x + 12 : x + w - 2].astype(int)
        face_r = f.right[y + 2 : y + h - 2, x + 2 : x + w - 12].astype(int)
        assert np.abs(face_l - face_r).max() <= 1
        wrong = f.right[y + 2 : y + h - 2, x + 3 : x + w - 11].astype(int)
        assert np.abs(face_l - wrong).mean() > 2  # a 1 px error shows: the face is textured


def test_right_view_warps_onto_left_through_true_depth(oakd_calib):
    """Everywhere (ground, box, stone), warping the right view by the true disparity matches the left
    far better than a 1-pixel-off disparity."""
    scene = Scene([Box.at_distance(2.5, -0.3, 0.6, 0.4, 0.55, texture="brick"), Stone(3.5, 0.8, 0.3, 0.3, 0.2)],
                  noise_sigma=0.0)
    f = render(scene, oakd_calib)
    d = f.truth.depth_m
    disp = truth_disparity(d, oakd_calib)
    errors = []
    for off in (0.0, 1.0):
        warped, mx = warp_right_onto_left(f.right, disp, off)
        valid = (d > 0) & (d < 15) & (mx > 2) & away_from_depth_edges(disp, 2.0)
        errors.append(float(np.abs(warped - f.left)[valid].mean()))
    assert errors[0] < 2.5
    assert errors[1] > 2 * errors[0]


def _fitted_shift(left: np.ndarray, right: np.ndarray, disparity: float, rows: slice, cols: slice) -> float:
    """The horizontal shift that best warps ``right`` onto ``left`` over the window (Gauss-Newton
    from ``disparity``, the right view resampled by bicubic interpolation)."""
    h, w = left.shape
    lf, rf = left.astype(np.float32), right.astype(np.float32)
    my = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    d = disparity
    for _ in range(5):
        mx = (np.arange(w, dtype=np.float32)[None, :] - np.float32(d)).repeat(h, axis=0)
        warped = cv2.remap(rf, mx, my, cv2.INTER_CUBIC)
        grad = (np.roll(warped, -1, axis=1) - np.roll(warped, 1, axis=1))[rows, cols] / 2
        err = (warped - lf)[rows, cols]
        d += float((err * grad).sum() / (grad * grad).sum())
    return d


@pytest.mark.parametrize("texture", ["brick", "cardboard"])
@pytest.mark.parametrize("disparity", [3.3, 5.5])
def test_views_agree_at_a_fractional_disparity(texture, disparity):
    """A textured wall facing the rig at a non-integer disparity (3.3 px is the paper's box at
    10.6 m): the right view, shifted back by the true disparity, lines up with the left one; the
    best-fitting shift is within 0.05 px of the truth.  Texture detail above the sample rate
    (point-sampled or too-sharp mip levels) aliases differently in the two views and moves the fit
    by ~0.1 px on brick."""
    cal = oakd_calibration(mount=Mount(0.35, 0.0, 0.0))
    wall = Box.at_distance(cal.fx * cal.baseline_m / disparity, 0.0, 12.0, 0.3, 4.0, texture=texture)
    f = render(Scene([wall], noise_sigma=0.0), cal)
    x, y, w, h = f.truth.obstacles[0].bbox
    rows, cols = slice(y + 4, y + h - 4), slice(x + int(disparity) + 5, x + w - 4)
    assert f.left[rows, cols].std() > 2  # textured: the fit has something to lock onto
    assert _fitted_shift(f.left, f.right, disparity, rows, cols) == pytest.approx(disparity, abs=0.05)


def test_texture_lookup_integrates_the_footprint():
    """A lookup with footprint F texels returns the texture blurred as a box F wide would (Gaussian
    sigma F / sqrt(12)), at any sub-texel position: the value does not depend on where the sample
    falls between texels, and the level of detail changes smoothly with F (no mip-level steps)."""
    from camera.textures import FOOTPRINT_SIGMA, get_texture

    tex = get_texture("brick")
    base = tex.pyramid(False)[0][..., 0]
    u = np.linspace(100.0, 500.0, 4001)  # 0.1-texel steps
    v = np.full_like(u, 500.25)
    previous = None
    for foot in (1.5, 3.0, 6.0, 7.0, 12.0, 24.0, 48.0):
        want = cv2.GaussianBlur(base, (0, 0), FOOTPRINT_SIGMA * foot, borderType=cv2.BORDER_REFLECT)
        ref = cv2.remap(want, u.astype(np.float32)[None], v.astype(np.float32)[None], cv2.INTER_CUBIC)[0]
        got = tex.sample(u, v, np.full_like(u, foot), False)[:, 0]
        contrast = np.abs(ref - ref.mean()).mean()
        assert np.abs(got - ref).mean() < 0.15 * contrast  # trilinear: between levels, a blend of two
        if foot == 7.0:  # 6 -> 7 texels: a small step in footprint, a small step in value (not none)
            assert 0.01 * contrast < np.abs(got - previous).mean() < 0.2 * contrast
        previous = got


@pytest.mark.parametrize("pitch", [0.0, 8.0, 15.0])
def test_ground_depth_is_exact(pitch):
    """Flat ground, centre column: z = h / (sin p + y cos p) with y = (v - cy) / fy."""
    h_m = 0.4
    cal = oakd_calibration(**SMALL, mount=Mount(h_m, pitch, 0.0))
    f = render(Scene(noise_sigma=0.0), cal, supersample=1)
    u = int(cal.cx)  # 159: the column at cx - 0.5 ... use the exact pixel centre coordinate
    p = math.radians(pitch)
    for v in (120, 150, 199):
        y = (v - cal.cy) / cal.fy
        expect = h_m / (math.sin(p) + y * math.cos(p))
        xoff = (u - cal.cx) / cal.fx  # x does not change z-depth of a ground point on a row
        assert xoff == pytest.approx(-0.5 / cal.fx)
        assert f.truth.depth_m[v, u] == pytest.approx(expect, rel=1e-4)


@pytest.mark.parametrize("mount", [Mount(0.3, 10.0, 0.0), Mount(0.45, 4.0, 3.0), Mount(0.25, 12.0, -4.0)])
def test_truth_depth_lies_on_ground_and_boxes(mount):
    """Back-projected truth depth, moved to the ground frame with the shared mount geometry:
    ground pixels at Z = 0, box pixels between 0 and the box height inside its footprint."""
    cal = oakd_calibration(**SMALL, mount=mount)
    box = Box(3.0, 0.2, 0.5, 0.4, 0.6)
    f = render(Scene([box], noise_sigma=0.0), cal, supersample=1)
    pts = camera_points_to_ground(_back_project(f.truth.depth_m, cal), mount)
    known = f.truth.depth_m > 0
    in_box = (np.abs(pts[..., 0] - 0.2) <= 0.25 + 1e-3) & (np.abs(pts[..., 1] - 3.0) <= 0.2 + 1e-3)
    ground = known & ~in_box
    assert np.abs(pts[..., 2][ground]).max() < 1e-3 * np.maximum(1.0, f.truth.depth_m[ground]).max()
    zb = pts[..., 2][known & in_box]
    assert zb.size > 100 and zb.min() > -1e-3 and zb.max() < 0.6 + 1e-3 and zb.max() > 0.5


def test_roll_convention_right_side_lower():
    """Positive roll turns the camera clockwise seen from behind: the horizon rises on the image's right."""
    cal = oakd_calibration(**SMALL, mount=Mount(0.35, 5.0, 6.0))
    f = render(Scene(noise_sigma=0.0), cal, supersample=1)
    sky = f.truth.depth_m == 0
    first_ground_row = lambda col: int(np.argmin(sky[:, col]))  # noqa: E731
    left_row, right_row = first_ground_row(10), first_ground_row(cal.width - 10)
    expected = (cal.width - 20) * math.tan(math.radians(6.0))
    assert left_row - right_row == pytest.approx(expected, abs=3)


def test_truth_geometry_definitions(oakd_calib):
    ahead = Box.at_distance(3.0, 0.0, 0.589, 0.4, 0.558)
    side = Box(4.0, 1.2, 0.4, 0.6, 0.3)
    person = Billboard(5.0, -0.8, 0.6, 1.7, pedestrian=True)
    f = render(Scene([ahead, side, person], noise_sigma=0.0), oakd_calib)
    by_name = {o.name: o for o in f.truth.obstacles}
    a = next(o for o in f.truth.obstacles if o.width_m == pytest.approx(0.589))
    assert a.distance_m == pytest.approx(3.0)
    assert a.bearing_deg == pytest.approx(0.0, abs=1e-9)
    assert (a.width_m, a.height_m) == pytest.approx((0.589, 0.558))
    s = next(o for o in f.truth.obstacles if o.width_m == pytest.approx(0.4))
    assert s.distance_m == pytest.approx(math.hypot(1.2 - 0.2, 4.0 - 0.3))
    assert s.bearing_deg == pytest.approx(math.degrees(math.atan2(1.2, 3.7)))
    p = by_name["billboard"]
    assert p.pedestrian and p.head_visible
    assert p.distance_m == pytest.approx(math.hypot(0.8 - 0.3, 5.0))
    assert p.bearing_deg < 0  # left of the heading


def test_truth_bbox_matches_pinhole_projection(oakd_calib):
    mount = oakd_calib.mount
    box = Box.at_distance(2.0, 0.3, 0.5, 0.3, 0.4, texture="brick")
    f = render(Scene([box], noise_sigma=0.0), oakd_calib)
    (t,) = f.truth.obstacles
    # the box's corners, projected with an independent pinhole model: the silhouette's bounding box
    from camera.mount_geometry import ground_points_to_camera

    corners = np.array([[x, y, z] for x in (0.05, 0.55) for y in (2.0, 2.3) for z in (0.0, 0.4)])
    cam = ground_points_to_camera(corners, mount)
    u = cam[:, 0] / cam[:, 2] * oakd_calib.fx + oakd_calib.cx
    v = cam[:, 1] / cam[:, 2] * oakd_calib.fy + oakd_calib.cy
    x, y, w, h = t.bbox
    assert x == pytest.approx(u.min(), abs=1.0)
    assert y == pytest.approx(v.min(), abs=1.0)
    assert x + w - 1 == pytest.approx(u.max(), abs=1.0)
    assert y + h - 1 == pytest.approx(v.max(), abs=1.0)


def test_occlusion_and_out_of_view(oakd_calib):
    front = Box.at_distance(2.0, 0.0, 1.0, 0.3, 1.0)
    hidden = Box.at_distance(4.0, 0.0, 0.4, 0.3, 0.4, name="hidden")  # entirely behind the front box
    behind_camera = Box(-2.0, 0.0, 0.5, 0.5, 0.5, name="behind")
    partly = Billboard(4.0, 0.9, 0.8, 1.8, texture="astronaut", name="partly")
    f = render(Scene([front, hidden, behind_camera, partly], noise_sigma=0.0), oakd_calib)
    names = [o.name for o in f.truth.obstacles]
    assert "hidden" not in names and "behind" not in names
    part = next(o for o in f.truth.obstacles if o.name == "partly")
    full = render(Scene([partly], noise_sigma=0.0), oakd_calib).truth.obstacles[0]
    assert part.bbox[2] < full.bbox[2]  # the front box covers its left part
    assert part.width_m == full.width_m  # truth keeps the whole object's width


def test_alpha_cutout_person_and_head_visibility(oakd_calib):
    near = Billboard(1.2, 0.0, 0.7, 1.75, texture="person", pedestrian=True)
    f = render(Scene([near], noise_sigma=0.0), oakd_calib)
    (t,) = f.truth.obstacles
    assert not t.head_visible  # at 1.2 m the camera 35 cm up, pitched down, sees legs and torso only
    far = render(Scene([dataclasses.replace(near, forward_m=6.0)], noise_sigma=0.0),
                 oakd_calib.with_mount(Mount(0.35, 4.0, 0.0)))
    assert far.truth.obstacles[0].head_visible
    # the cut-out: between the legs the lawn shows through (depth beyond the billboard)
    x, y, w, h = far.truth.obstacles[0].bbox
    row = far.truth.depth_m[y + int(0.95 * h), x : x + w]
    assert row.max() > 6.5 and np.isclose(row.min(), 6.0, atol=0.2)


def test_sky_is_textureless_and_noise_is_seeded(oakd_calib):
    f1 = render(Scene(noise_sigma=0.0), oakd_calib)
    sky = f1.truth.depth_m == 0
    rows = np.nonzero(sky.all(axis=1))[0]
    assert rows.size > 20
    # the sky is a smooth gradient (no texture to match); left and right are identical there
    assert np.abs(np.diff(f1.left[rows].astype(int), axis=1)).max() <= 1
    assert np.abs(np.diff(f1.left[rows].astype(int), axis=0)).max() <= 1
    assert np.array_equal(f1.left[rows], f1.right[rows])
    a = render(Scene(seed=3, noise_sigma=2.0), oakd_calib)
    b = render(Scene(seed=3, noise_sigma=2.0), oakd_calib)
    c = render(Scene(seed=4, noise_sigma=2.0), oakd_calib)
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert not np.array_equal(a.left, c.left)
    noise = a.left.astype(float) - f1.left
    assert 1.5 < noise[rows].std() < 2.5


def test_color_and_slope(oakd_calib):
    f = render(Scene(color=True, noise_sigma=0.0), oakd_calibration(**SMALL))
    assert f.left.shape == (200, 320, 3) and f.right.shape == (200, 320, 3)
    g = f.left.astype(int)
    ground = f.truth.depth_m > 0
    assert (g[..., 1] > g[..., 0])[ground].mean() > 0.9  # the lawn is green
    # a lawn rising ahead is nearer than a flat one on the same pixel
    flat = render(Scene(noise_sigma=0.0), oakd_calib, supersample=1).truth.depth_m
    hill = render(Scene(noise_sigma=0.0, ground_slope_deg=8.0), oakd_calib, supersample=1).truth.depth_m
    v = 230
    assert 0 < hill[v, 320] < flat[v, 320]


def test_synthetic_source_spec_and_motion():
    src = open_source("synthetic:demo?frames=3&seed=2&fps=5&width=320&height=200")
    assert isinstance(src, SyntheticSource)
    frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2]
    assert [f.timestamp_ns for f in frames] == [0, 200_000_000, 400_000_000]
    assert frames[0].left.shape == (200, 320)
    d0 = {o.name: o.distance_m for o in frames[0].truth.obstacles}
    d1 = {o.name: o.distance_m for o in frames[1].truth.obstacles}
    assert d1["box"] < d0["box"]  # the mower drives towards it
    with pytest.raises(ConfigError, match="unknown scenario"):
        open_source("synthetic:nope")
    with pytest.raises(ConfigError, match="unknown parameter 'frame'"):
        open_source("synthetic:demo?frame=3")


def test_synthetic_source_loop_and_pace():
    clock = [100.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        clock[0] += s

    src = SyntheticSource("empty", frames=2, fps=4.0, width=160, height=100, supersample=1, loop=True,
                          pace=True, clock=lambda: clock[0], sleep=sleep)
    frames = [src.read() for _ in range(5)]
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert [f.timestamp_ns for f in frames] == [i * 250_000_000 for i in range(5)]
    assert slept == pytest.approx([0.25] * 4)


def test_stop_scenario_pedestrian_walks_into_view():
    src = SyntheticSource("stop", width=320, height=200, supersample=1)
    seen = [[o for o in f.truth.obstacles if o.pedestrian] for f in src]
    assert len(seen) == 45
    assert seen[0] == []  # starts outside the view
    first = next(i for i, s in enumerate(seen) if s)
    assert 0 < first < 10
    bearings = [s[0].bearing_deg for s in seen[first:]]
    assert all(b2 < b1 for b1, b2 in zip(bearings, bearings[1:], strict=False))  # walks right to left
    assert bearings[-1] < 0 < bearings[0]
    assert all(s[0].distance_m == pytest.approx(5.5, abs=0.01) for s in seen[first:] if abs(s[0].bearing_deg) < 3)


def test_color_frame_beside_a_mono_pair():
    """An OAK-D-like frame: gray stereo pair plus a colour image of the left view."""
    cal = oakd_calibration(**SMALL)
    scene = Scene([Box.at_distance(2.0, 0.0, 0.6, 0.4, 0.5, texture="brick")], noise_sigma=0.0, color_frame=True)
    f = render(scene, cal)
    assert f.left.ndim == 2 and f.right.ndim == 2 and f.color.shape == (200, 320, 3)
    gray = cv2.cvtColor(f.color, cv2.COLOR_BGR2GRAY).astype(int)
    assert np.abs(gray - f.left).max() <= 1  # the same view, in colour
    plain = render(dataclasses.replace(scene, color_frame=False), cal)
    assert plain.color is None and np.array_equal(plain.right, f.right)


def test_right_gain_changes_only_the_right_view():
    cal = oakd_calibration(**SMALL)
    a = render(Scene(noise_sigma=0.0), cal)
    b = render(Scene(noise_sigma=0.0, right_gain=1.1), cal)
    assert np.array_equal(a.left, b.left)
    ratio = b.right.astype(float).mean() / a.right.astype(float).mean()
    assert ratio == pytest.approx(1.1, abs=0.01)


@pytest.mark.parametrize(
    ("query", "named"),
    [("width=0", "'width' must be >= 16"), ("frames=-1", "'frames' must be >= 0"),
     ("frames=x", "'frames' must be a number"), ("fps=nan", "'fps' must be >= 0.1"), ("colour=1", "unknown parameter")],
)
def test_synthetic_source_spec_errors_name_the_parameter(query: str, named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        SyntheticSource.from_spec(f"empty?{query}")
