"""The configuration: one object, one section per stage, documented defaults.

Every tunable number of the project lives here, with its unit in the name and
a comment saying why the default is what it is.  The layered loader
(built-in defaults < TOML file < ``MOWERD_*`` environment < command line)
is in ``mowerd.config_loader``; it walks these dataclasses, so a field added
here is at once settable from the file, the environment and ``config show``.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class CameraConfig:
    #: frame source spec: replay:PATH, synthetic:NAME, depthai or depthai:MXID_OR_IP
    source: str = "depthai"
    #: frames per second for live cameras and for pacing replays without frames.csv (0 = as recorded)
    fps: float = 10.0
    #: mount of the camera; overrides the recording's or the device's mount when set
    mount_height_m: float | None = None
    mount_pitch_deg: float | None = None
    mount_roll_deg: float | None = None


@dataclass
class DepthConfig:
    #: closest range the disparity search must cover: max disparity = fx * baseline / min_range_m
    min_range_m: float = 0.5
    #: depth beyond this is treated as unknown (disparity too small to be trusted)
    max_range_m: float = 12.0


@dataclass
class GroundConfig:
    #: points lower than this above the ground are ground or mowable clutter (grass tufts, twigs);
    #: 0.05 m keeps a 20 cm stone (its top 15 cm above the band) and ignores 3-4 cm tufts
    min_height_m: float = 0.05
    #: points higher than this are overhanging (branches) and not an obstacle to a mower
    max_height_m: float = 3.0
    #: refine the ground plane per frame (the mount is the prior)
    refine: bool = True


@dataclass
class ObstacleConfig:
    #: smallest obstacle face, in square metres at its range (a 20 cm stone's face is ~0.03 m^2)
    min_area_m2: float = 0.01
    #: obstacles farther than this (horizontal distance) are not reported
    max_distance_m: float = 12.0


@dataclass
class PedestrianConfig:
    #: "ssd" (SSD-MobileNetV2 on onnxruntime), "hog", "cascade", or "none"
    detector: str = "ssd"
    #: ONNX model path; empty = the bundled person_ssdlite.onnx
    model_path: str = ""
    #: class id of a person in the model's output
    person_class_id: int = 1
    #: detections below this score are ignored
    score_threshold: float = 0.5


@dataclass
class StopConfig:
    #: stop while a pedestrian is within this horizontal distance
    stop_distance_m: float = 8.0
    #: enter the stop after N of the last M frames saw a pedestrian within range
    enter_frames: int = 1
    window_frames: int = 2
    #: clear the stop after this long without a pedestrian in range
    resume_after_s: float = 3.0
    #: send the resume (restore the controller's last mode) when the stop clears
    auto_resume: bool = False
    #: "mode" (MAV_CMD_DO_SET_MODE to HOLD) or "pause" (MAV_CMD_DO_PAUSE_CONTINUE)
    stop_command: str = "mode"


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


@dataclass
class ServiceConfig:
    log_level: str = "INFO"
    #: the perception is "late" when a frame takes longer than this; the mower stops
    max_latency_ms: float = 300.0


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
