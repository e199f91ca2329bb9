"""A fake of the small DepthAI v3 API surface ``camera.depthai_pipeline`` / ``camera.depthai_source`` use.

We have no OAK here, so the fake stands in for the hardware only: a ``World``
holds the plugged-in devices and their calibration, records the pipeline graph
built on them, and lets a test emit frame groups, unplug and replug.  The
messages themselves are real: the host queue is a real ``dai.MessageQueue``
(non-blocking, dropping the oldest), the groups real ``dai.MessageGroup`` of real
``dai.ImgFrame`` (GRAY8 images, RAW16 depth, BGR888i colour), so frame conversion
runs on what depthai really hands the host.
``API_PATHS`` lists every attribute the fake offers; ``test_depthai_source``
checks each exists in the real ``depthai`` package, so the fake cannot drift
from the real API unnoticed.
"""

from __future__ import annotations

import enum
from datetime import timedelta
from types import SimpleNamespace
from typing import Any

import depthai as real_dai
import numpy as np

#: the real depthai attributes the fake imitates (dotted paths from the module)
API_PATHS = [
    "Pipeline", "Pipeline.create", "Pipeline.start", "Pipeline.stop", "Pipeline.isRunning",
    "Device", "Device.getAllAvailableDevices", "Device.readCalibration", "Device.getDeviceId", "Device.close",
    "DeviceInfo", "DeviceInfo.deviceId", "DeviceInfo.name",
    "CalibrationHandler.getCameraIntrinsics", "CalibrationHandler.getBaselineDistance",
    "CameraBoardSocket.CAM_A", "CameraBoardSocket.CAM_B", "CameraBoardSocket.CAM_C",
    "node.Camera", "node.Camera.build", "node.Camera.requestOutput",
    "node.StereoDepth", "node.StereoDepth.build", "node.StereoDepth.setSubpixel",
    "node.StereoDepth.setLeftRightCheck", "node.StereoDepth.setRectifyEdgeFillColor",
    "node.StereoDepth.setSubpixelFractionalBits", "node.StereoDepth.setExtendedDisparity",
    "StereoDepthConfig.setLeftRightCheckThreshold",
    "node.StereoDepth.setDepthAlign", "node.StereoDepth.initialConfig",
    "node.StereoDepth.rectifiedLeft", "node.StereoDepth.rectifiedRight", "node.StereoDepth.depth",
    "node.StereoDepth.PresetMode.DEFAULT", "node.StereoDepth.PresetMode.ROBOTICS",
    "node.StereoDepth.PresetMode.FAST_ACCURACY", "node.StereoDepth.PresetMode.HIGH_DETAIL",
    "StereoDepthConfig.setMedianFilter", "StereoDepthConfig.setConfidenceThreshold",
    "StereoDepthConfig.MedianFilter.MEDIAN_OFF", "StereoDepthConfig.MedianFilter.KERNEL_3x3",
    "StereoDepthConfig.MedianFilter.KERNEL_5x5", "StereoDepthConfig.MedianFilter.KERNEL_7x7",
    "StereoDepthConfig.AlgorithmControl.DepthAlign.RECTIFIED_LEFT",
    "node.Sync", "node.Sync.setSyncThreshold", "node.Sync.inputs", "node.Sync.out",
    "node.ImageAlign", "node.ImageAlign.input", "node.ImageAlign.inputAlignTo", "node.ImageAlign.outputAligned",
    "node.ImageAlign.setOutputSize",
    "Node.Output.link", "Node.Output.createOutputQueue",
    "MessageQueue.get", "MessageQueue.tryGet", "MessageGroup.__getitem__",
    "ImgFrame.getCvFrame", "ImgFrame.getFrame", "ImgFrame.getTimestamp", "ImgFrame.Type.BGR888i",
    "node.Camera.initialControl", "CameraControl.setAutoExposureLimit", "CameraControl.setAutoExposureMaxISO",
    "CameraControl.setManualExposure", "Device.setIrLaserDotProjectorIntensity", "Device.setIrFloodLightIntensity",
    "Device.getChipTemperature", "ChipTemperature.average", "XLinkError", "XLinkReadError",
]


class CameraBoardSocket(enum.Enum):
    CAM_A = 0
    CAM_B = 1
    CAM_C = 2


class PresetMode(enum.Enum):
    DEFAULT = 2
    ROBOTICS = 7
    FAST_ACCURACY = 3
    HIGH_DETAIL = 4


class MedianFilter(enum.Enum):
    MEDIAN_OFF = 0
    KERNEL_3x3 = 3
    KERNEL_5x5 = 5
    KERNEL_7x7 = 7


class DepthAlign(enum.Enum):
    RECTIFIED_RIGHT = 1
    RECTIFIED_LEFT = 2


class ImgType(enum.Enum):
    GRAY8 = 0
    BGR888i = 1


class Input:
    def __init__(self, node: Any, name: str) -> None:
        self.node = node
        self.name = name


class Output:
    def __init__(self, node: Any, name: str, **params: Any) -> None:
        self.node = node
        self.name = name
        self.params = params
        self.links: list[Input] = []

    def link(self, inp: Input) -> None:
        self.links.append(inp)

    def createOutputQueue(self, maxSize: int = 16, blocking: bool = False) -> Any:  # noqa: N802,N803
        q = real_dai.MessageQueue("sync", maxSize, blocking)
        self.node.pipeline.queue = q
        return q


class Node:
    def __init__(self, pipeline: Pipeline) -> None:
        self.pipeline = pipeline
        pipeline.nodes.append(self)
        self.calls: dict[str, Any] = {}


class CameraControl:
    """Records the controls set on it (``dai.CameraControl``'s setters return the control)."""

    def __init__(self) -> None:
        self.calls: dict[str, Any] = {}

    def setAutoExposureLimit(self, us: int) -> CameraControl:  # noqa: N802
        self.calls["ae_max_exposure_us"] = us
        return self

    def setAutoExposureMaxISO(self, iso: int) -> CameraControl:  # noqa: N802
        self.calls["ae_max_iso"] = iso
        return self

    def setManualExposure(self, us: int, iso: int) -> CameraControl:  # noqa: N802
        self.calls["manual"] = (us, iso)
        return self


class CameraNode(Node):
    def build(self, socket: CameraBoardSocket) -> CameraNode:
        self.socket = socket
        self.outputs: list[Output] = []
        self.initialControl = CameraControl()
        return self

    def requestOutput(self, size: tuple[int, int], type: Any = None, fps: float | None = None) -> Output:  # noqa: N802,A002
        out = Output(self, "out", size=size, type=type, fps=fps)
        self.outputs.append(out)
        return out


class StereoConfig:
    def __init__(self) -> None:
        self.median: MedianFilter | None = None
        self.confidence: int | None = None
        self.lr_threshold: int | None = None

    def setMedianFilter(self, m: MedianFilter) -> StereoConfig:  # noqa: N802
        self.median = m
        return self

    def setConfidenceThreshold(self, t: int) -> StereoConfig:  # noqa: N802
        self.confidence = t
        return self

    def setLeftRightCheckThreshold(self, t: int) -> StereoConfig:  # noqa: N802
        self.lr_threshold = t
        return self


class StereoNode(Node):
    PresetMode = PresetMode

    def build(self, left: Output, right: Output, presetMode: PresetMode = PresetMode.DEFAULT) -> StereoNode:  # noqa: N803
        self.left_in, self.right_in, self.preset = left, right, presetMode
        self.initialConfig = StereoConfig()
        self.rectifiedLeft = Output(self, "rectifiedLeft")
        self.rectifiedRight = Output(self, "rectifiedRight")
        self.depth = Output(self, "depth")
        return self

    def setSubpixel(self, on: bool) -> None:  # noqa: N802
        self.calls["subpixel"] = on

    def setLeftRightCheck(self, on: bool) -> None:  # noqa: N802
        self.calls["lr_check"] = on

    def setSubpixelFractionalBits(self, bits: int) -> None:  # noqa: N802
        self.calls["subpixel_bits"] = bits

    def setExtendedDisparity(self, on: bool) -> None:  # noqa: N802
        self.calls["extended"] = on

    def setRectifyEdgeFillColor(self, c: int) -> None:  # noqa: N802
        self.calls["fill"] = c

    def setDepthAlign(self, a: DepthAlign) -> None:  # noqa: N802
        self.calls["align"] = a


class _Inputs(dict):
    def __init__(self, node: Node) -> None:
        super().__init__()
        self.node = node

    def __missing__(self, key: str) -> Input:
        inp = Input(self.node, key)
        self[key] = inp
        return inp


class SyncNode(Node):
    def __init__(self, pipeline: Pipeline) -> None:
        super().__init__(pipeline)
        self.inputs = _Inputs(self)
        self.out = Output(self, "out")

    def setSyncThreshold(self, t: timedelta) -> None:  # noqa: N802
        self.calls["threshold"] = t


class ImageAlignNode(Node):
    def __init__(self, pipeline: Pipeline) -> None:
        super().__init__(pipeline)
        self.input = Input(self, "input")
        self.inputAlignTo = Input(self, "inputAlignTo")
        self.outputAligned = Output(self, "outputAligned")

    def setOutputSize(self, w: int, h: int) -> ImageAlignNode:  # noqa: N802
        self.calls["size"] = (w, h)
        return self


class Pipeline:
    def __init__(self, device: Device) -> None:
        self.device = device
        self.world: World = device.world
        self.nodes: list[Node] = []
        self.running = False
        self.queue: Any = None
        self.world.pipelines.append(self)

    def create(self, cls: type[Node]) -> Any:
        return cls(self)

    def start(self) -> None:
        if self.world.fail_start:
            raise RuntimeError(self.world.fail_start)
        self.running = True
        self.world.queue = self.queue  # frames flow once the pipeline runs

    def isRunning(self) -> bool:  # noqa: N802
        if self.world.xlink_failure:
            message, self.world.xlink_failure = self.world.xlink_failure, ""
            raise real_dai.XLinkReadError(message)  # what depthai raises when the link to the device breaks
        return self.running and self.device.plugged

    def stop(self) -> None:
        self.running = False

    def of(self, cls: type[Node]) -> list[Any]:
        return [n for n in self.nodes if isinstance(n, cls)]


class Calibration:
    def __init__(self, world: World) -> None:
        self.world = world

    def getCameraIntrinsics(self, socket: CameraBoardSocket, w: int = -1, h: int = -1) -> list[list[float]]:  # noqa: N802
        self.world.intrinsics_requests.append((socket, w, h))
        fx, fy, cx, cy = self.world.intrinsics[socket]
        s = w / self.world.native_width
        return [[fx * s, 0.0, cx * s], [0.0, fy * s, cy * s], [0.0, 0.0, 1.0]]

    def getBaselineDistance(self, cam1: CameraBoardSocket, cam2: CameraBoardSocket) -> float:  # noqa: N802
        return self.world.baseline_cm


class DeviceInfo:
    def __init__(self, device_id: str = "", name: str = "") -> None:
        self.deviceId = device_id
        self.name = name


class Device:
    world: World  # set on the subclass made per World

    def __init__(self, info: DeviceInfo) -> None:
        world = self.world
        world.opened.append(info.deviceId or info.name)
        if (info.deviceId or info.name) not in world.plugged_ids:
            raise RuntimeError(f"Cannot find any device with given deviceInfo {info.deviceId or info.name}")
        self.info = info
        self.plugged = True
        self.closed = False
        world.devices.append(self)

    @classmethod
    def getAllAvailableDevices(cls) -> list[DeviceInfo]:  # noqa: N802
        cls.world.list_times.append(cls.world.clock())
        return [DeviceInfo(i, f"1.{n + 1}") for n, i in enumerate(cls.world.plugged_ids)]

    def readCalibration(self) -> Calibration:  # noqa: N802
        return Calibration(self.world)

    def getDeviceId(self) -> str:  # noqa: N802
        return self.info.deviceId or self.info.name

    def getChipTemperature(self) -> SimpleNamespace:  # noqa: N802
        t = self.world.temperature_c
        return SimpleNamespace(average=t, css=t, mss=t, upa=t, dss=t)

    def setIrLaserDotProjectorIntensity(self, intensity: float, mask: int = -1) -> bool:  # noqa: N802
        self.world.ir["projector"] = intensity
        return self.world.has_ir

    def setIrFloodLightIntensity(self, intensity: float, mask: int = -1) -> bool:  # noqa: N802
        self.world.ir["flood"] = intensity
        return self.world.has_ir

    def close(self) -> None:
        self.closed = True


class World:
    """The fake hardware: plugged devices, their calibration, the pipelines built, the host queue."""

    def __init__(self, plugged: list[str] | None = None) -> None:
        import time

        self.clock = time.monotonic
        self.plugged_ids: list[str] = list(["14442C10D13EABCE00"] if plugged is None else plugged)
        self.native_width = 1280
        self.intrinsics = {
            CameraBoardSocket.CAM_B: (790.0, 790.0, 640.0, 400.0),
            CameraBoardSocket.CAM_C: (882.5, 882.5, 641.0, 402.0),  # rectified = CAM_C's
            CameraBoardSocket.CAM_A: (1500.0, 1500.0, 960.0, 540.0),
        }
        self.baseline_cm = -7.5  # depthai reports CAM_C -> CAM_B as a signed x translation
        self.pipelines: list[Pipeline] = []
        self.devices: list[Device] = []
        self.opened: list[str] = []
        self.list_times: list[float] = []
        self.intrinsics_requests: list[Any] = []
        self.queue: Any = None
        self.fail_start = ""
        #: the chip temperature the device reports; its IR emitters (an OAK-D Pro) and what was set on them
        self.temperature_c = 48.5
        self.has_ir = False
        self.ir: dict[str, float] = {}
        #: the message of an X_LINK error the running pipeline raises once (``xlink_error``)
        self.xlink_failure = ""
        world = self

        class _Device(Device):
            pass

        _Device.world = world
        self.dai = SimpleNamespace(
            Pipeline=Pipeline,
            Device=_Device,
            DeviceInfo=DeviceInfo,
            CameraBoardSocket=CameraBoardSocket,
            node=SimpleNamespace(Camera=CameraNode, StereoDepth=StereoNode, Sync=SyncNode, ImageAlign=ImageAlignNode),
            StereoDepthConfig=SimpleNamespace(
                MedianFilter=MedianFilter, AlgorithmControl=SimpleNamespace(DepthAlign=DepthAlign)
            ),
            ImgFrame=SimpleNamespace(Type=ImgType),
            XLinkError=real_dai.XLinkError,
        )

    @property
    def pipeline(self) -> Pipeline:
        return self.pipelines[-1]

    def emit(
        self, left: np.ndarray, right: np.ndarray, depth_mm: np.ndarray, ts_ns: int, color: np.ndarray | None = None
    ) -> None:
        assert self.queue is not None, "no pipeline started"
        g = real_dai.MessageGroup()
        kinds = {"left": real_dai.ImgFrame.Type.GRAY8, "right": real_dai.ImgFrame.Type.GRAY8,
                 "depth": real_dai.ImgFrame.Type.RAW16, "color": real_dai.ImgFrame.Type.BGR888i}
        for name, arr in (("left", left), ("right", right), ("depth", depth_mm), ("color", color)):
            if arr is None:
                continue
            img = real_dai.ImgFrame()
            img.setCvFrame(arr, kinds[name])
            img.setTimestamp(timedelta(microseconds=ts_ns // 1000))
            g[name] = img
        self.queue.send(g)

    def xlink_error(self, message: str = "Couldn't read data from stream: '__x_0_1' (X_LINK_ERROR)") -> None:
        """The USB link drops for a moment (a brown-out, EMI from the blade motor): the device stays plugged."""
        self.xlink_failure = message

    def unplug(self) -> None:
        self.plugged_ids.clear()
        for d in self.devices:
            d.plugged = False
        if self.queue is not None:
            self.queue.close()

    def plug(self, device_id: str = "14442C10D13EABCE00") -> None:
        self.plugged_ids.append(device_id)
