"""Frame sources: recordings on disk, synthetic scenes, and the DepthAI (OAK-D) camera."""

from camera.frames import Calibration, Mount, RawStereoCalibration, SceneTruth, StereoFrame, TruthObstacle
from camera.source import FrameSource, open_source, register_source

__all__ = [
    "Calibration",
    "FrameSource",
    "Mount",
    "RawStereoCalibration",
    "SceneTruth",
    "StereoFrame",
    "TruthObstacle",
    "open_source",
    "register_source",
]
