"""The configuration: one object, one section per stage, documented defaults.

Every tunable number of the project lives here, with its unit in the name and
a comment saying why the default is what it is.  The layered loader
(built-in defaults < TOML file < ``MOWERD_*`` environment < command line)
is in ``mowerd.config_loader``; it walks these dataclasses, so a field added
here is at once settable from the file, the environment and ``config show``.
"""

from __future__ import annotations

from dataclasses import dataclass, field


def _require(ok: bool, message: str) -> None:
    """A section's range check: ``ValueError(message)``, which the loader reports with the file and key
    (``ok`` is written so that NaN fails it)."""
    if not ok:
        raise ValueError(message)


@dataclass
class CameraConfig:
    #: frame source spec: replay:PATH, synthetic:NAME, depthai or depthai:MXID_OR_IP
    source: str = "depthai"
    #: frames per second for live cameras and for pacing replays without frames.csv (0 = as recorded)
    fps: float = 10.0
    #: mount of the camera; overrides the recording's or the device's mount when set
    #: (a live OAK has no mount of its own: unset, camera.synthetic.DEFAULT_MOUNT is assumed, with a warning)
    mount_height_m: float | None = None
    mount_pitch_deg: float | None = None
    mount_roll_deg: float | None = None

    # -- the DepthAI (OAK-D) backend, camera.depthai_source --------------------------------------
    #: mono output size; 640x400 is the OV9282's 2x2-binned mode: full FOV, on-device stereo at 10+ fps
    #: on USB 2, and the size the synthetic recordings and the host-SGBM parameters are tuned for
    device_width_px: int = 640
    device_height_px: int = 400
    #: StereoDepth preset (DEFAULT, FAST_ACCURACY, FAST_DENSITY, HIGH_DETAIL, ROBOTICS, ...); ROBOTICS is
    #: Luxonis' preset for navigation: fewer holes on low texture (grass) than the accuracy presets
    stereo_preset: str = "ROBOTICS"
    #: disparities with a confidence value above this (0..255, 0 = most confident) are dropped; 200 keeps
    #: grass texture and rejects the worst matches (unknown depth is safer than a wrong one)
    stereo_confidence_threshold: int = 200
    #: median filter kernel over the disparity: 0 (off), 3, 5 or 7 pixels; 7 removes grass speckle
    #: and leaves a 20 cm stone at 5 m (about 18 px wide at 640 px) intact
    stereo_median_px: int = 7
    #: sub-pixel disparity: depth resolution at 8-12 m (a 1 px step is ~1 m there without it)
    stereo_subpixel: bool = True
    #: sub-pixel fractional bits, 3..5 (Luxonis' default 3: disparity steps of 1/8 px)
    stereo_subpixel_bits: int = 3
    #: extended disparity: a search of 0..190 instead of 0..95 px, halving the minimum depth (35 -> 17 cm
    #: at 640x400, 70 -> 35 cm at 1280x800); its cost is a second matching pass on the device (Luxonis'
    #: stereo FPS table, 720p: 150 -> 60 fps, with the LR check 30) and twice the matching in the emulator
    #: (host CPU 57 -> 117 ms a frame); off: the mower stops for anything nearer than 50 cm anyway
    stereo_extended_disparity: bool = False
    #: left-right consistency check: removes the wrong matches at occlusion borders (obstacle edges)
    stereo_lr_check: bool = True
    #: the LR check drops a pixel whose two matches differ by more than this (px; DepthAI v3's default 10)
    stereo_lr_threshold_px: int = 10
    #: the mono cameras' auto-exposure in sun: the longest exposure (us) and the highest ISO it may
    #: choose (0 = the device's own limits); a cap on the exposure keeps the mower's motion and the grass
    #: from blurring, and a cap on the ISO keeps the noise down in the shade
    mono_ae_max_exposure_us: int = 0
    mono_ae_max_iso: int = 0
    #: a fixed exposure (us) and ISO instead of auto-exposure (both > 0), e.g. for a field test
    mono_manual_exposure_us: int = 0
    mono_manual_iso: int = 0
    #: the OAK-D Pro's IR dot projector and flood light, 0..1: off (0) by default - outdoors the sun
    #: washes the dots out, they only cost power and heat (ignored by an OAK without them)
    ir_projector_intensity: float = 0.0
    ir_flood_intensity: float = 0.0
    #: the chip temperature is read every this many seconds (status message, logs), and a warning is
    #: logged at or above the warning level (the RVC2's rated maximum is 105 degrees C)
    temperature_period_s: float = 5.0
    chip_temperature_warn_c: float = 85.0
    #: also stream the CAM_A colour camera, aligned to the depth, for the pedestrian detector
    color: bool = False
    #: host output queue length; small and non-blocking so a slow host sees recent frames, not a backlog
    queue_frames: int = 2
    #: take the newest frame in the queue and drop older ones (live runs); record keeps every frame
    drop_stale_frames: bool = True
    #: a camera that delivers no frame for this long is lost (the mower stops; 10 frames at 10 fps)
    frame_timeout_s: float = 1.0
    #: reconnect back-off: first retry after min, doubling up to max (an unplugged camera is not
    #: hammered; a USB reset, typically back within 2-5 s, is picked up within a few seconds)
    reconnect_min_s: float = 0.5
    reconnect_max_s: float = 8.0
    #: `mowerd record` gives up (exit 2) when a live camera delivers no first frame within this;
    #: an OAK boots and streams in 2-5 s, so 15 s means it is not there (later losses are waited for)
    record_first_frame_timeout_s: float = 15.0

    def __post_init__(self) -> None:
        _require(self.fps >= 0, f"fps: must not be negative (0 = as recorded), got {self.fps}")


@dataclass
class DepthConfig:
    #: closest range the disparity search must cover: max disparity = fx * baseline / min_range_m
    #: (rounded up to a multiple of 16, as SGBM requires); 0.5 m is less than the mower's stopping distance
    min_range_m: float = 0.5
    #: depth beyond this is treated as unknown: at 12 m an OAK-D (fx 441 px, 7.5 cm) sees 2.8 px of disparity
    max_range_m: float = 12.0
    #: SGBM matching: "sgbm" (5 directions), "3way" (on 2 cores ~0.6x the time, distance medians 0.05-0.1
    #: points worse at 3-6 m, bench/speed.py and bench/accuracy.py), "hh4" or "hh" (8 directions, slow)
    sgbm_mode: str = "sgbm"
    #: run SGBM on images this many times smaller and only the obstacles' face refinement on the full
    #: images: 2 with a 1280x800 camera costs about what 640x400 costs and keeps 1280x800's sub-pixel
    #: accuracy for distance and size (bench/accuracy.py prints both); 1 = SGBM on the full images
    sgbm_downscale: int = 1
    #: SGBM matches the image in this many horizontal bands at once, one on the perception thread and
    #: the others on the perception's worker threads (OpenCV's "sgbm" mode runs on one core); 2 on a
    #: 2-core board took the depth stage from ~52 to ~32 ms at 640x400 (bench/speed.py); the SSD has a
    #: worker of its own beside them (perception/pipeline.py); 1 = the whole image on the perception thread
    bands: int = 2
    #: each band is matched from this many rows above its top (and a few below its bottom), which are
    #: then dropped: SGBM's single pass aggregates its costs down from the rows above, and 32 rows leave
    #: < 0.01 % of pixels differing by > 0.25 px from one whole-image match (tests/test_depth.py)
    band_overlap_px: int = 32
    #: the share of the rows the perception thread matches itself (the top band; the other bands split the
    #: rest on the workers); 0 = an even split. The whole-frame SSD has a worker of its own (it used to
    #: queue behind the other band on the one worker, and 0.7 was then the best split); the perception
    #: thread also takes back the bands and SSD windows no worker has begun (perception/work_sharing.py)
    first_band_share: float = 0.0
    #: pad the pair on the left before SGBM so the leftmost num_disparities columns get depth too
    #: (costs ~12 % more SGBM time at 640x400; see bench/speed.py)
    pad_left: bool = True
    #: SGBM's pre-filter clips the images' horizontal gradient to +-this (OpenCV's preFilterCap, 1-63;
    #: OpenCV's own default is 15). With neighbour_max_diff_px = 1, 31 passed 16 of 21 real pairs against
    #: plain SGBM (63: 15, 15: 15; bench/real.py with 16 pairs never tuned on in --pairs), but on the field
    #: scenes' tuning seeds it missed 4 more boxes and put one 1.5 m too wide (bench/field.py): 63 stays as
    #: the upper bound of the cap taken from the frame's noise
    prefilter_cap: int = 63
    #: ... at the most: the cap is this many standard deviations of the frame's own noise in the
    #: pre-filter's gradient (sqrt(12) sigma for its 3x3 Sobel; perception/noise.py estimates sigma), and
    #: no lower than OpenCV's floor of 15, so it clips the same share of the noise in any camera; 0 =
    #: prefilter_cap in every frame. 9 sd is 62 at the renderer's sigma 2 that 63 was chosen on; a clean
    #: photograph (sigma 0.3-1.1) gets 15-34. Measured against 0 (bench/real.py, bench/field.py): 17 of the
    #: 21 real pairs pass against plain SGBM instead of 15; field held-out false / missed 32 / 34 -> 30 / 35,
    #: tuning 40 / 20 -> 39 / 21. Before the noise estimate read a block codec's grid (block_codec_sigma) the
    #: compressed frames got a cap of 15 at sigma 4-6, and a box 0.59 m wide was measured 2.23 m
    prefilter_cap_noise_sd: float = 9.0
    #: SGBM matching window; 5 px matches grass texture reliably and blurs object edges by only ~2 px
    block_size_px: int = 5
    #: SGBM smoothness penalties per pixel of the window (P = k * channels * block^2; 8 and 32 are OpenCV's advice)
    smoothness_p1: int = 8
    smoothness_p2: int = 32
    #: a match must beat the second best by this many percent; 10 rejects ambiguous repetitive texture
    uniqueness_ratio_pct: int = 10
    #: left-right consistency: the right-to-left match may differ by at most this many pixels
    lr_max_diff_px: int = 1
    #: speckle filter: disparity blobs smaller than this (pixels) whose disparity varies by less than
    #: speckle_range_px are removed; 100 px is a 10x10 patch, far smaller than a 20 cm stone at 5 m (~300 px)
    speckle_window_px: int = 100
    speckle_range_px: int = 2
    #: texture mask: a matching window is trusted only where its texture (mean absolute horizontal gradient)
    #: exceeds what the frame's own noise gives in all but 1 - this share of windows (the noise sigma is
    #: estimated from every frame, perception/noise.py; white noise's texture quantiles are measured, not
    #: assumed): 0.999 vetoes sky, flat paint and a covered lens in any camera (1.28 sigma at 5 px: 2.4
    #: grey levels in a noisy outdoor frame, 0.4 in a clean studio photograph) and keeps real texture
    texture_noise_quantile: float = 0.999
    #: ... and this laxer one where a pixel spans more than far_texture_mm_per_px: there a face's texture
    #: is finer than the pixels (a brick face at 10.6 m, 640x400, splits into fragments or is lost at the
    #: near threshold); 0.99 (1.11 sigma at 5 px) still rejects all but 1 % of pure-noise windows
    texture_noise_quantile_far: float = 0.99
    #: a window too weak for the threshold is still trusted when most of the windows within this square
    #: around it pass (a majority vote): faint but real texture (wood grain, weathered paint) leaves its weak
    #: windows scattered among strong ones and SGBM, aggregating along whole image paths, matches it, while
    #: in a flat area (sky, paint, a covered lens) only the few windows noise lifts over the threshold pass,
    #: and beside an obstacle's edge the flat side holds the majority (no edge texture is lent); 1 = off
    texture_vote_window_px: int = 15
    #: absolute floors of the two texture thresholds (grey levels; 0 = the noise-derived threshold alone)
    min_texture: float = 0.0
    min_texture_far: float = 0.0
    #: agreement between neighbours: a disparity more than this many px from every median its 5x5
    #: neighbourhood's valid disparities can have is dropped as an isolated mismatch, where more than half
    #: of that neighbourhood has a disparity (perception/depth.py ``disagrees_with_neighbours``); 0 = off,
    #: the default. At 1 px it lowered the bad share among the given pixels on all 21 real pairs of
    #: bench/real.py (15 of 21 pass against plain SGBM instead of 12), but on the field scenes' tuning
    #: frames it changed what the obstacle stage sees at a box's edge: a lone edge strip's box 1 px
    #: narrower, a carton joined with a blob beside it (1.01 m wide for 0.5, tests/test_obstacles.py), and
    #: 3 more boxes missed; off until the obstacle stage is measured with it
    neighbour_max_diff_px: float = 0.0
    #: the right view's order: a disparity whose point lands, in the right image, more than this many px
    #: beyond where a pixel to its right lands is behind that one (occluded in the right view) and dropped
    #: (perception/depth.py ``out_of_order_in_right_view``); 0 = off. 1 px is SGBM's own left-right
    #: tolerance (lr_max_diff_px). Measured at 1 px against off (stop 25): the bad share among the given
    #: pixels lower on all 21 real pairs of bench/real.py (18 pass against plain SGBM instead of 17:
    #: laundry), the density 0.1-1.7 points lower and bad + missing up to 1.5 points higher (most of
    #: what it drops is an occluded strip SGBM filled with the background's disparity, right by the
    #: ground truth but seen by one camera only); field false / missed held-out 30 / 35 -> 26 / 30,
    #: tuning 39 / 21 -> 40 / 21, seeds 30-59 (in neither split) 43 / 46 -> 43 / 47; the foreign renders
    #: unchanged. ~1.2 ms of CPU per band of 640 x 232 px
    occlusion_tol_px: float = 1.0
    #: a pixel the texture veto drops is kept where its disparity is within this many px of the nearest
    #: kept pixel's in each of the four directions: a flat area its textured borders enclose and agree
    #: on (perception/depth.py ``enclosed_by_agreement``); 0 = off. 1 px is SGBM's own left-right
    #: tolerance (lr_max_diff_px). Measured at 1 px against off (stop 23): 15 of the 21 real pairs of
    #: bench/real.py pass against plain SGBM instead of 12 (Motorcycle, tsukuba, books; venus and
    #: Adirondack denser than SGBM but still worse on bad pixels; moebius's bad share 7.50 -> 8.10 %); the
    #: foreign renders unchanged (a height 2 cm); field held-out seeds false/missed 43/48 -> 41/45 and the
    #: worst distance 7.3 -> 5.0x the paper's error, tuning seeds 49/26 -> 48/26 but a 6 x 12 px blob 6.9 m
    #: away on the bearing of a 10.6 m box the frame missed (ladder seed 9 frame 4, 7.5x). 0.5 px (before the
    #: silhouette edges defer to SGBM, perception/obstacles.py): tuning seeds 50/30; 2 px: 16 real pairs.
    #: Costs ~2.5 ms of CPU per band of 640 x 232 px
    enclosed_max_diff_px: float = 1.0
    #: where "far" begins, as the size of a pixel on the surface (range / fx): 19 mm is 8.4 m at 640x400
    #: (fx 441), where only a fifth of such a face is below 2.5 (2.0 everywhere gave a false obstacle on
    #: a lawn with a 2 degree pitch error and 1 cm worse heights at 5-9 m: bench/accuracy.py), and 17 m,
    #: beyond max_range_m, at 1280x800, whose finer pixels keep enough texture
    far_texture_mm_per_px: float = 19.0
    #: refine each obstacle's disparity by direct photometric alignment of its face (a linear disparity
    #: model, Gauss-Newton); removes SGBM's pixel-locking bias, up to 0.2-0.3 px (see tests/test_depth.py)
    refine_faces: bool = True
    #: also refine the faces of on-device depth (the OAK streams the rectified right image beside its
    #: depth): the same alignment, from the device's depth; it removes the device's sub-pixel bias
    #: (emulated, the demo scene: the paper's box at 4 m 2.5 -> 0.3 %, the wall at 9 m 5 -> 1 %; the
    #: tables in bench/accuracy.py), for the obstacle stage's time only (no matching on the host)
    refine_device_depth: bool = True
    #: the face's disparity model: "upright" (a vertical face of any yaw, 2 parameters: obstacles on a
    #: lawn stand up, and the model cannot tilt to absorb the ground at their foot) or "plane" (free, 3)
    face_model: str = "upright"
    #: Gauss-Newton iterations of the face refinement (it converges in 3-5)
    refine_iterations: int = 8
    #: the face refinement blurs both images with this Gaussian sigma (px) to widen its convergence basin;
    #: 0.5 px keeps SGBM's start (within ~0.3 px) inside it and costs the least accuracy (bench/accuracy.py)
    refine_blur_px: float = 0.5
    #: the error of SGBM's start on a face (pixel locking, up to ~0.2 px): the refinement's move away
    #: from it is weighted by their variances, so a small far face whose photometric fit is no surer
    #: than this (~200 pixels in sensor noise at 10 m) is not moved far by a noisy minimum; 0 = off
    refine_prior_sd_px: float = 0.15
    #: the rig's vertical misalignment (a rectification that has drifted) is measured on the first frame,
    #: then again over every this many frames (one strip of the rows each, ~0.7 ms), and the right view
    #: resampled onto the left view's rows (perception/vertical_alignment.py); 0 = never, the views as they come
    vertical_check_frames: int = 20
    #: ... resampled when the misalignment's rms over the frame is at least this (px; once resampling, down to
    #: half of it): 27 real photographs with ground truth measure 0-0.5 px (KITTI's 0.2-0.5), where resampling
    #: is a wash (at 0.15 px: better bad pixels on 5, worse on 3, one pair's pass against SGBM lost), and on the
    #: independent renderer half a pixel costs the box at 10.2 m 10 % (README, "A rig off its rows")
    vertical_min_rms_px: float = 0.6
    #: ... looked for up to this many rows up and down (px)
    vertical_search_px: int = 4

    def __post_init__(self) -> None:
        _require(self.min_range_m > 0, f"min_range_m: must be positive, got {self.min_range_m}")
        _require(self.max_range_m > self.min_range_m,
                 f"max_range_m: must be larger than min_range_m ({self.min_range_m}), got {self.max_range_m}")
        _require(1 <= self.bands <= 16, f"bands: must be 1 to 16, got {self.bands}")
        _require(self.band_overlap_px >= 0, f"band_overlap_px: must be 0 or more, got {self.band_overlap_px}")
        for name in ("texture_noise_quantile", "texture_noise_quantile_far"):
            _require(0.0 < getattr(self, name) < 1.0, f"{name}: must be between 0 and 1, got {getattr(self, name)}")
        _require(1 <= self.prefilter_cap <= 63, f"prefilter_cap: must be 1 to 63, got {self.prefilter_cap}")
        _require(self.prefilter_cap_noise_sd >= 0,
                 f"prefilter_cap_noise_sd: must be 0 or more, got {self.prefilter_cap_noise_sd}")
        _require(self.occlusion_tol_px >= 0.0,
                 f"occlusion_tol_px: must be 0 (off) or more, got {self.occlusion_tol_px}")
        _require(self.neighbour_max_diff_px >= 0.0,
                 f"neighbour_max_diff_px: must be 0 (off) or more, got {self.neighbour_max_diff_px}")
        _require(self.enclosed_max_diff_px >= 0.0,
                 f"enclosed_max_diff_px: must be 0 (off) or more, got {self.enclosed_max_diff_px}")
        _require(0.0 <= self.first_band_share < 1.0,
                 f"first_band_share: must be 0 (auto) or between 0 and 1, got {self.first_band_share}")
        _require(self.vertical_check_frames >= 0,
                 f"vertical_check_frames: must be 0 (off) or more, got {self.vertical_check_frames}")
        _require(self.vertical_min_rms_px >= 0.0,
                 f"vertical_min_rms_px: must be 0 or more, got {self.vertical_min_rms_px}")
        _require(1 <= self.vertical_search_px <= 16, f"vertical_search_px: must be 1 to 16, got {self.vertical_search_px}")


@dataclass
class GroundConfig:
    #: points lower than this above the ground are ground or mowable clutter (grass tufts, twigs);
    #: 0.05 m keeps a 20 cm stone (its top 15 cm above the band) and ignores 3-4 cm tufts; it is also
    #: about 3 sigma of the height noise of ground points at 10 m (disparity noise 0.1 px)
    min_height_m: float = 0.05
    #: points higher than this are overhanging (branches) and not an obstacle to a mower
    max_height_m: float = 3.0
    #: refine the ground plane per frame (RANSAC on near-ground points, the mount is the prior)
    refine: bool = True
    #: the refined plane may tilt at most this much from the mount's prior: a 10 degree slope plus a
    #: 2 degree pitch error, with margin; steeper than that the mower should not be mowing
    max_tilt_deg: float = 14.0
    #: ... and its camera height may differ from the mount's by at most this (tyre sink, uneven lawn)
    max_offset_m: float = 0.15
    #: ground candidates are valid points within this horizontal distance (near ground has the best depth)
    fit_range_m: float = 8.0
    #: RANSAC: a point is an inlier when within this height of the plane (plus depth noise growing as Z^2)
    inlier_tol_m: float = 0.03
    #: RANSAC hypotheses per frame; with >= 50 % ground inliers, 40 draws miss a good one with p < 1e-10
    ransac_iterations: int = 40
    #: points sampled for the RANSAC scoring (a subsample keeps the stage cheap)
    ransac_samples: int = 3000
    #: the refined plane is used only if it explains at least this fraction of the ground candidates
    min_inlier_fraction: float = 0.3
    #: random seed of the RANSAC draws (a fixed seed makes replays reproducible)
    seed: int = 0
    #: "unknown beyond R": a frame resolves a height of min_height_m out to the range where this many sd of
    #: the ground's own height scatter (from its disparity scatter in this frame, perception/ground.py) reach
    #: it; beyond, an obstacle must rise above the band by this many sd of its own height error, and
    #: OBSTACLE_DISTANCE says clear only up to that range (max_distance); 3 is a 0.1 % false-alarm rate
    resolve_sigmas: float = 3.0
    #: ... and a pixel joins the obstacle mask only where it stands this many sd of the height error at its
    #: own range above the ground (and min_height_m at the least): beyond about 1.5 R (at 3 sd for R) the lawn's
    #: own scatter reaches into the band, and those pixels join an obstacle there and widen it; 2 sd leaves
    #: 2.3 % of the lawn's pixels, nothing changes within about 1.5 R (perception/obstacles.py obstacle_mask)
    mask_floor_sigmas: float = 2.0

    def __post_init__(self) -> None:
        _require(0 <= self.min_height_m < self.max_height_m,
                 f"min_height_m/max_height_m: need 0 <= min < max, got {self.min_height_m}/{self.max_height_m}")
        _require(self.mask_floor_sigmas >= 0, f"mask_floor_sigmas: must be 0 or more, got {self.mask_floor_sigmas}")


@dataclass
class ObstacleConfig:
    #: smallest obstacle face, in square metres at its range (a 20 cm stone's face is ~0.03 m^2)
    min_area_m2: float = 0.01
    #: obstacles farther than this (horizontal distance) are not reported
    max_distance_m: float = 12.0
    #: morphology on the obstacle mask: opening removes isolated noisy pixels, closing fills holes
    open_px: int = 3
    close_px: int = 5
    #: split an obstacle where neighbouring disparities jump by more than this fraction (two objects
    #: overlapping in the image at different ranges); 8 % is ~0.3 m at 4 m, well above the face's own slant
    split_disparity_ratio: float = 0.08
    #: ... and by at least this many pixels: SGBM's own noise on a far face reaches ~0.3 px (a box at
    #: 10 m and one at 12 m differ by 0.55 px)
    split_min_jump_px: float = 0.5
    #: robust percentiles of the obstacle's 3-D points: distance = low percentile of the horizontal
    #: distances on its refined face (without a face model, the median: SGBM's per-pixel disparities are
    #: noise about the blob's reading, perception/obstacles.py), width from the low/high lateral
    #: percentiles, height from the high percentile
    distance_percentile: float = 2.0
    extent_percentile: float = 1.0
    #: ground contact: an obstacle stands on the ground, so between its lowest pixels and the row where the
    #: ground reaches its range (its contact row) the image shows its own foot or something nearer. A blob
    #: is dropped as a mismatch when at least floating_min_seen_fraction of those pixels have depth and
    #: floating_behind_fraction of them are the ground behind it (a depth jump farther, as the cuts define
    #: it): it floats, so its disparity contradicts where it is in the image (periodic bricks matched at the
    #: wrong disparity, a face smeared along the horizon); with too little depth below it is kept
    floating_min_seen_fraction: float = 0.3
    #: overhead: an obstacle whose lowest points are more than this above the camera (mounted at the mower's
    #: top) passes over the mower; it is not reported (a branch, or most often a mismatch in the sky or on a
    #: backdrop, which floats metres up)
    overhead_margin_m: float = 0.1
    floating_behind_fraction: float = 0.7
    #: evidence over time: an obstacle is reported once the confidences of its track's obstacles (tracking,
    #: perception/tracking.py) add up to this. A clear face (coherent, refined, well textured: confidence
    #: 0.9-1.0) is reported in its first frame; a weak blob (unrefined 0.8x, incoherent 0.5x, small) waits
    #: for the next frame or two to see it again: a blob that appears once and vanishes is never reported.
    #: Pedestrians are reported at once, and the stop is decided before this (never delayed); 0 = off
    min_evidence: float = 0.75
    #: an obstacle needs this many pixels with valid depth whatever its area (noise blobs are smaller)
    min_pixels: int = 40
    #: the frame is "unsure" (the mower stops) if less than this fraction of the lower half of the
    #: image has valid depth: a covered lens, a blinded or a broken camera
    min_valid_fraction: float = 0.15


@dataclass
class PedestrianConfig:
    #: "ssd" (SSD-MobileNetV2 on onnxruntime), "hog", "cascade", or "none"
    detector: str = "ssd"
    #: ONNX model path; empty = the bundled model of ``ssd_precision``
    model_path: str = ""
    #: the bundled SSD when ``model_path`` is empty: "float32" (person_ssdlite.onnx, as converted) or "int8"
    #: (person_ssdlite_int8.onnx, the network quantized by onnxruntime with its first layers kept float and
    #: 7-bit weights, tools/quantize_person_model.py: ~9 instead of ~17 ms per window on a CPU with 8-bit dot
    #: products, no faster on plain AVX2). float32 is the default: its scores are the same on every CPU and
    #: the 8-bit model's are 0.013 lower on average (PROVENANCE.md), which loses people: held-out crossings
    #: at 3 m 54 against 100 %, legs only 6/8 against 8/8 (bench/pedestrians.py compares both; stop 19)
    ssd_precision: str = "float32"
    #: class id of a person in the model's output (1 = "person" in the COCO label map of the TF OD API)
    person_class_id: int = 1
    #: SSD detections below this score are ignored; 0.5 is the TF OD API's usual operating point
    #: (bench/pedestrians.py measures recall and false stops at it)
    score_threshold: float = 0.5
    #: a person box that overlaps a person-sized stereo obstacle (fusion) needs only this score: the
    #: stereo already says something stands there; far (8-10 m) and legs-only people score 0.1-0.6. On
    #: bench/pedestrians.py no SSD box >= 0.05 fell on a carton, post, bin, stone or wall, and 0.15 took
    #: the recall of people <= 8 m with the head in view from 97.7 % (at 0.3) to 100 %
    fused_score_threshold: float = 0.15
    #: the SSD looks at the frame through square windows: 0 = automatic, as many as cover the frame of any
    #: size and aspect with neighbours overlapping by a third of a window (640x400: 2, 1224x370: 5;
    #: perception/pedestrians/ssd.py tile_windows); N >= 1 = N full-height windows spread across (the old
    #: meaning: 2 left the middle of a 1224x370 frame unsearched). Squashing the whole 640x400 frame
    #: into 300x300 narrows people by 0.6 and loses the far ones
    ssd_tiles: int = 0
    #: automatic tiling: a person at the stop distance (1.7 m tall, the camera's fy) must be at least this
    #: tall at the model's 300x300 input, else the windows shrink below the frame's height (more of them).
    #: On real photos (vtest walkers) the model finds some people from 16-20 px and most from 35-40 px;
    #: 50 is well above. Full-height windows give 70 px at 640x400 (OAK-D) and ~124 px at 1224x370 (KITTI)
    ssd_min_person_px: float = 50.0
    #: grayscale frames (the OAK-D's mono cameras): each SSD window's levels are stretched to 0-255
    #: (cv2.normalize, min-max) before the model, which was trained on full-contrast colour photographs.
    #: Chosen on the tuning people (bench/pedestrians.py crossings at 3/4.5/6 m, gray, SSD windows alone,
    #: box >= 0.5 on the person): 74/95/95 % -> 80/100/97 %; the held-out people then went 44/89/63 % ->
    #: 56/100/74 %, and the highest score on obstacle-only scenes fell from 0.23 to 0.15. In the whole
    #: pipeline (tracking, second looks) the crossings' labelled frames went 722 -> 720 of 744 (tuning)
    #: and 222 -> 243 of 248 (held out; at 6 m 92 -> 112 of 114)
    ssd_gray_stretch: bool = True
    #: run the SSD's windows on a worker thread of their own beside the stereo's other band, while the
    #: perception thread matches its band and extracts the obstacles; it takes back the windows no worker
    #: has begun (bench/speed.py, bench/latency.py, bench/pedestrians.py)
    concurrent: bool = True
    #: the thread those windows run on is this many nice levels below the perception thread (Linux; 0 = the
    #: same): the frame's telemetry waits for the stereo's bands, the person's stop for the SSD and the
    #: stereo both, so the bands get the cores first. A trade (`mowerd bench priority`, README, issue 11's
    #: latency; 0 / 5 / 10 at 3bd7758, SGBM alone 36-38 ms): the obstacles ready p50 55.4 / 48.3 / 45.2 ms
    #: idle and 77.0 / 74.5 / 67.8 under a CPU hog, the frame's end (the stop) 55.4 / 55.3 / 56.8 idle and
    #: 77.1 / 86.6 / 88.9 under the hog; 5 keeps the stop within ~10 ms of where it was
    worker_nice: int = 5
    #: side of the square SSD input when the model does not fix it (SSDLite-MobileNetV2 was trained at 300)
    ssd_input_px: int = 300
    #: onnxruntime intra-op threads (0 = all cores); 1 because the SSD runs beside the stereo on the
    #: other core, and on a busy 2-core board one thread measured faster than two (16 vs 42 ms best case)
    ssd_threads: int = 1
    #: the classic detectors (hog, cascade) slide only over the stereo's obstacle candidates: faster, and
    #: a far person is rescaled to the detector's window instead of needing a full-frame upscaled pyramid
    roi_only: bool = True
    #: each candidate box is grown by this fraction of its size before the search: a person's box is
    #: wider than the stereo blob of their legs and the HOG window has ~16 px of margin around a person
    roi_margin_frac: float = 0.2
    #: HOG SVM margin a window must exceed (OpenCV's hitThreshold); 0 is the SVM's own decision boundary
    hog_hit_threshold: float = 0.0
    #: full-frame HOG/cascade only: upscale the frame by this factor so people under 128 px tall fit the
    #: window; 0 = automatic: a person at the stop distance becomes 1.25 times the detector's smallest
    #: person (HOG 96 px, cascade 56 px; 640x400 OAK-D: HOG x1.28, cascade x1)
    full_frame_upscale: float = 0.0
    #: Haar cascade: raw hits that must overlap to report a body (OpenCV's minNeighbors; 3 is its default)
    cascade_min_neighbors: int = 3
    #: classic detectors (hog, cascade) only: a second look at the stereo candidates that the image's top
    #: cuts (the stage's legs_candidates: legs_max_distance_m, legs_*_width_m), with the search window's
    #: part above the image mirrored in and a more permissive detector setting. Measured on
    #: bench/pedestrians.py scenes of seeds 11+12 (not the bench's seed 0): the people the HOG missed with
    #: the head in view were all at 4 m, head touching the top edge, SVM margin -0.1..0 (score 0.47-0.5);
    #: the second look took head-in-view 78/84 -> 84/84, legs-only 2-4 m 0/49 -> 48/49, 0/80 false stops
    classic_legs_second_look: bool = True
    #: HOG SVM margin for that second look: -0.3/-0.6/-0.8/-1.0/-1.3 found 10/26/40/48/49 of 49 legs-only
    #: people (seeds 11+12); -1.3 made the first false stop (1/80 obstacle-only frames), -1.0 none
    hog_legs_hit_threshold: float = -1.0
    #: cascade minNeighbors for that second look: 1 took head-in-view 24/84 -> 30/84 (seeds 11+12) with
    #: no false label; legs-only stays 0/49 (the full-body cascade does not fire on legs)
    cascade_legs_min_neighbors: int = 1
    #: the cascade's search window is rescaled to this height; 160/200/240 px found 24/26/22 of 84
    #: head-in-view people (seeds 11+12): kept at 160 (the cascade mostly does not fire on these people)
    cascade_roi_height_px: int = 160
    #: fusion: an obstacle is a pedestrian when this fraction of its image box lies inside a person box
    #: (or of the person box inside it); 0.5 keeps a carton beside a person, half outside the box, unlabelled
    fusion_min_overlap: float = 0.5
    #: fusion: a person box must be this tall in metres at the obstacle's distance (unless the top of
    #: the image cuts it); 0.8 m is below a 3-year-old, 2.3 m above anyone: a carton-sized HOG hit is refused
    min_person_height_m: float = 0.8
    max_person_height_m: float = 2.3
    #: a person box no obstacle confirms (its depth missing, or the obstacle not person-sized) must have a
    #: side at least this long in metres at the farther of its median depth and its foot's ground distance
    #: (perception/fusion.py person_extent_possible): a sitting infant is about 0.45 m tall, a crouching
    #: adult 0.9 m, a person lying across the view 1.5 m wide. The SSD's 0.51-0.58 boxes on a dome bush
    #: 3.7 m away (field_garden tuning seeds 11, 18) are 0.37-0.41 m at the farther distance; sides the
    #: image cuts never refute. A person lying head-on to the camera (0.4 m across) is not stopped for:
    #: the stereo still reports them as an obstacle
    min_person_extent_m: float = 0.45
    #: tracking: an obstacle continues a track when its ground position is within this distance of the
    #: track's predicted position; 1.0 m covers a walking person (1.5 m/s) plus the mower (0.5 m/s) over
    #: 0.3 s and the obstacle-extent jitter of a blob that changes from whole body to legs
    track_gate_m: float = 1.0
    #: a track survives this many frames without a matching obstacle (0.5 s at 10 fps: a depth dropout)
    track_max_missed_frames: int = 5
    #: a track keeps its pedestrian label (legs-only frames) once this many frames detected a person on
    #: it; 2 keeps one stray detection on a carton from labelling the carton for good (bench/pedestrians.py)
    track_confirm_frames: int = 2
    #: second look at legs-only candidates: an obstacle whose top the image cuts, person-wide, within
    #: legs_max_distance_m and not yet fused with a person box gets one more SSD inference on a window
    #: with room above the legs (perception/pedestrians/ssd.py, legs_window); bench/pedestrians.py
    #: measures the recall of legs-only people at 2-4 m and the false stops on obstacle-only scenes
    legs_second_look: bool = True
    #: the camera (35 cm high, 8 degrees down) cuts the head of a 1.6 m person closer than ~4.5 m
    legs_max_distance_m: float = 5.0
    #: legs are 0.15 m (one leg seen sideways) to 1.2 m (a stride at 2 m measured 0.95 m) wide
    legs_min_width_m: float = 0.15
    legs_max_width_m: float = 1.2
    #: the window holds this much of the candidate's height again above it, times legs_context; chosen
    #: on bench/pedestrians.py legs-only frames among (0.6..1.6) x (1.0..1.5): 1.2 x 1.3 found the most
    legs_top_pad_frac: float = 1.2
    legs_context: float = 1.3
    #: when the window finds nothing, one more look at it blurred by this sigma (pixels of the model's
    #: 300x300 input; 0 = off): on bench/pedestrians.py legs-only frames 0.8 took the windows alone from
    #: 19/28 to 22/28 (1.2 and 1.6 lost more than they found) with no box >= 0.07 on obstacle-only scenes
    legs_blur_sigma_px: float = 0.8
    #: at most this many second looks per frame, nearest first: each is one SSD inference (~17 ms float, ~9 int8) after the
    #: stereo (not beside it), so 2 keep a ~75 ms frame under ~110 ms, inside the 150 ms stop target
    legs_max_candidates: int = 2

    def __post_init__(self) -> None:
        _require(self.ssd_precision in ("int8", "float32"),
                 f"ssd_precision: must be \"int8\" or \"float32\", got {self.ssd_precision!r}")
        _require(0 <= self.worker_nice <= 19, f"worker_nice: must be 0 to 19, got {self.worker_nice}")
        _require(self.min_person_extent_m >= 0,
                 f"min_person_extent_m: must be 0 (off) or more, got {self.min_person_extent_m}")


@dataclass
class StopConfig:
    #: stop while a pedestrian is within this horizontal distance
    stop_distance_m: float = 8.0
    #: enter the stop after N of the last M frames saw a pedestrian within range; 1 of 2 stops on the
    #: first frame that sees a pedestrian (one 100 ms frame period + the processing at 10 fps, inside
    #: the 150 ms target); N=2 would add a whole frame period and miss it
    enter_frames: int = 1
    window_frames: int = 2
    #: clear the stop after this long without a pedestrian in range; 3 s outlasts a person hidden for a
    #: few frames (occlusion, a missed detection) and is short enough not to stall the mowing
    resume_after_s: float = 3.0
    #: send the resume (restore the controller's last mode) when the stop clears
    auto_resume: bool = False
    #: "mode" (MAV_CMD_DO_SET_MODE to HOLD) or "pause" (MAV_CMD_DO_PAUSE_CONTINUE)
    stop_command: str = "mode"
    #: the stop (and resume) command is repeated at this rate until the controller's COMMAND_ACK
    #: MAV_RESULT_ACCEPTED arrives (issue 3: 5 Hz)
    command_retry_hz: float = 5.0
    #: no frame for this long = the camera is lost: status "camera lost" and stop; 1 s is 10 frames
    #: at the default 10 fps, so one slow frame does not trip it
    camera_lost_after_ms: float = 1000.0
    #: before the first frame the status already says "stop", but the stop *command* waits this long
    #: (from when the perception is built): the first frames carry the warm-up (SGBM buffers, the ONNX
    #: session), up to ~1.5 s on two busy cores, and a needless HOLD at every start needs an operator
    startup_grace_ms: float = 3000.0
    #: the mower's top speed over the ground, m/s; optional (unset: not checked).  With it `mowerd config
    #: check` warns when stop_distance_m is shorter than the stopping distance (stopping_distance_m)
    speed_m_s: float | None = None
    #: the braking deceleration the drive achieves, m/s^2; 1.0 is a conservative figure for a mower's
    #: wheels on wet grass (a dry-lawn stop from 1 m/s in about 0.5 m is ~1 m/s^2)
    deceleration_m_s2: float = 1.0

    def stopping_distance_m(self, reaction_s: float) -> float | None:
        """How far the mower travels at ``speed_m_s`` before it stands: ``reaction_s`` at full speed (the
        perception's latency limit and the command's path), then braking, v^2 / (2 a); None without a speed."""
        if self.speed_m_s is None:
            return None
        return self.speed_m_s * reaction_s + self.speed_m_s**2 / (2.0 * self.deceleration_m_s2)

    def __post_init__(self) -> None:
        _require(self.stop_distance_m > 0, f"stop_distance_m: must be positive, got {self.stop_distance_m}")
        _require(1 <= self.enter_frames <= self.window_frames,
                 f"enter_frames/window_frames: need 1 <= N <= M, got {self.enter_frames}/{self.window_frames}")
        _require(self.resume_after_s >= 0, f"resume_after_s: must not be negative, got {self.resume_after_s}")
        _require(self.stop_command in ("mode", "pause"),
                 f'stop_command: expected "mode" or "pause", got "{self.stop_command}"')
        _require(self.command_retry_hz > 0, f"command_retry_hz: must be positive, got {self.command_retry_hz}")
        _require(self.camera_lost_after_ms > 0 and self.startup_grace_ms >= 0,
                 "camera_lost_after_ms must be positive and startup_grace_ms not negative")
        _require(self.speed_m_s is None or self.speed_m_s > 0, f"speed_m_s: must be positive, got {self.speed_m_s}")
        _require(self.deceleration_m_s2 > 0, f"deceleration_m_s2: must be positive, got {self.deceleration_m_s2}")


@dataclass
class LinkConfig:
    #: serial device path or pyserial URL (socket://host:port); empty = no link
    serial: str = "/dev/ttyACM0"
    baud: int = 115200
    system_id: int = 1
    #: MAV_COMP_ID_OBSTACLE_AVOIDANCE
    component_id: int = 196
    target_system: int = 1
    target_component: int = 1
    #: OBSTACLE_DISTANCE min/max, centimetres
    min_distance_cm: int = 20
    max_distance_cm: int = 1200
    #: optional MAVLink 2 signing key file (32 bytes, raw or hex)
    signing_key_file: str = ""
    #: HEARTBEAT rate (issue 3: 1 Hz)
    heartbeat_rate_hz: float = 1.0
    #: MOWER_PERCEPTION_STATUS rate, also when no frames arrive (issue 3: >= 2 Hz); 5 Hz puts two
    #: copies inside the controller's 500 ms perception fail-safe window
    status_rate_hz: float = 5.0
    #: telemetry waiting for the port beyond this many messages is dropped oldest-first; 64 is ~4
    #: frames of OBSTACLE_DISTANCE + DISTANCE_SENSOR + a dozen MOWER_OBSTACLE (older ones are stale)
    telemetry_queue_messages: int = 64
    #: a write to the port that does not finish in this long counts as back-pressure (telemetry is
    #: dropped, a stop command is retried); 0.5 s is ~5 KB at 115200 baud
    write_timeout_s: float = 0.5
    #: reopen a lost or missing port after this back-off, doubling up to the cap (issue 3: 1 s cap)
    reconnect_initial_backoff_s: float = 0.1
    reconnect_max_backoff_s: float = 1.0
    #: an OBSTACLE_DISTANCE sector with less valid depth than this fraction of its pixels is sent as
    #: unknown (UINT16_MAX); 2 % keeps sectors whose lower image part sees the lawn
    sector_min_valid_fraction: float = 0.02
    #: telemetry is handed to the port no faster than the baud rate carries it (8N1: baud/10 bytes/s),
    #: keeping at most this much queued in the OS and adapter buffers, so a stop command does not wait
    #: behind much telemetry (bench/link.py at 115200 baud: unpaced a stop waited 0.3-2 s, paced ~60 ms)
    paced_backlog_ms: float = 20.0
    #: MOWER_OBSTACLE messages per frame (the nearest ones); at 10 fps, 10 obstacles + OBSTACLE_DISTANCE
    #: + DISTANCE_SENSOR + status use ~70 % of 115200 baud (bench/link.py), 30 would need 170 %
    max_obstacle_messages: int = 10

    def __post_init__(self) -> None:
        if self.baud <= 0:
            raise ValueError(f"baud: must be positive, got {self.baud}")
        for name in ("system_id", "target_system"):
            if not 1 <= getattr(self, name) <= 255:
                raise ValueError(f"{name}: a MAVLink system id is 1..255, got {getattr(self, name)}")
        for name in ("component_id", "target_component"):
            if not 0 <= getattr(self, name) <= 255:
                raise ValueError(f"{name}: a MAVLink component id is 0..255, got {getattr(self, name)}")
        if not 0 <= self.min_distance_cm < self.max_distance_cm < 65535:
            raise ValueError(
                f"min_distance_cm/max_distance_cm: need 0 <= min < max < 65535, got {self.min_distance_cm}/"
                f"{self.max_distance_cm}"
            )
        if self.status_rate_hz < 2.0:
            raise ValueError(f"status_rate_hz: the controller needs the status at 2 Hz or more, got {self.status_rate_hz}")
        if self.heartbeat_rate_hz <= 0:
            raise ValueError(f"heartbeat_rate_hz: must be positive, got {self.heartbeat_rate_hz}")
        if self.telemetry_queue_messages < 1:
            raise ValueError(f"telemetry_queue_messages: must be at least 1, got {self.telemetry_queue_messages}")
        if self.write_timeout_s <= 0 or self.paced_backlog_ms < 0:
            raise ValueError("write_timeout_s must be positive and paced_backlog_ms not negative")
        if not 0 < self.reconnect_initial_backoff_s <= self.reconnect_max_backoff_s:
            raise ValueError(
                f"reconnect_initial_backoff_s/reconnect_max_backoff_s: need 0 < initial <= max, got "
                f"{self.reconnect_initial_backoff_s}/{self.reconnect_max_backoff_s}"
            )
        if not 0.0 <= self.sector_min_valid_fraction <= 1.0:
            raise ValueError(f"sector_min_valid_fraction: must be 0..1, got {self.sector_min_valid_fraction}")
        if not 0 <= self.max_obstacle_messages <= 255:
            raise ValueError(f"max_obstacle_messages: must be 0..255, got {self.max_obstacle_messages}")


@dataclass
class ServiceConfig:
    #: DEBUG, INFO, WARNING or ERROR (the journal keeps INFO: state changes, reconnects, not per-frame lines)
    log_level: str = "INFO"
    #: the perception is "late" when a frame takes longer than this; the mower stops
    max_latency_ms: float = 300.0

    def __post_init__(self) -> None:
        if self.log_level.upper() not in ("DEBUG", "INFO", "WARNING", "ERROR"):
            raise ValueError(f"log_level: expected DEBUG, INFO, WARNING or ERROR, got {self.log_level!r}")


@dataclass
class HttpConfig:
    """The live page for field set-up (``mowerd run --http HOST:PORT``): read-only, off by default."""

    #: HOST:PORT to serve on; empty = no page.  127.0.0.1 / localhost / ::1 are served as they are;
    #: any other address (a LAN, 0.0.0.0, even 127.0.0.2) needs ``token_file``
    listen: str = ""
    #: a file holding the access token (one line), asked for by any bind other than localhost: the
    #: page is then opened as http://HOST:PORT/?token=TOKEN (it sets a cookie for the stream)
    token_file: str = ""
    #: the annotated stream is encoded at most this often (and only while a client watches): 5 fps at
    #: 640x400 costs ~10 % of a core, which the perception does not notice
    max_fps: float = 5.0
    #: JPEG quality of the stream (OpenCV's 0-100); 80 keeps a 1680x400 picture near 150 KB
    jpeg_quality: int = 80
    #: the page lists this many of the last messages sent to the motor controller
    messages_kept: int = 30

    def __post_init__(self) -> None:
        _require(self.max_fps > 0, f"max_fps: must be positive, got {self.max_fps}")
        _require(1 <= self.jpeg_quality <= 100, f"jpeg_quality: must be 1..100, got {self.jpeg_quality}")
        _require(self.messages_kept >= 1, f"messages_kept: must be at least 1, got {self.messages_kept}")


@dataclass
class Config:
    camera: CameraConfig = field(default_factory=CameraConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    ground: GroundConfig = field(default_factory=GroundConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    pedestrians: PedestrianConfig = field(default_factory=PedestrianConfig)
    stop: StopConfig = field(default_factory=StopConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    service: ServiceConfig = field(default_factory=ServiceConfig)
    http: HttpConfig = field(default_factory=HttpConfig)
