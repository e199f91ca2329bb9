#!/usr/bin/env python3
"""Reproducibly quantize the bundled person detector to 8 bits (onnxruntime's static quantization).

    .venv/bin/python tools/quantize_person_model.py           # writes perception/models/person_ssdlite_int8.onnx
    .venv/bin/python tools/quantize_person_model.py --check   # quantize again, compare with the committed model

Input: ``perception/models/person_ssdlite.onnx`` (see PROVENANCE.md). Method: ``onnxruntime.quantization``
(``quantize_static``, QDQ format, weights int8 per output channel in 7 bits, activations uint8 by
min-max calibration) on the feature extractor and box predictor only: the convolutions, their ReLU6 clips (so
onnxruntime fuses each convolution with its clip into one integer convolution) and the inverted
residuals' additions. The first convolution and the first inverted residual stay float: they see the
image itself, and quantizing them moved the person scores by 0.023 on average with a bias of -0.018
(so people near the fusion threshold were lost), against 0.010 and -0.001 with them float (8-bit weights, on a VNNI CPU), on tuning
windows (10 % more time per window). The pre- and post-processing (resize, box decoding, the
non-maximum suppression loop) stay float.

Calibration: the windows the detector itself sees (``SSDDetector.tile_windows`` and ``input_tensor``,
gray frames stretched as in production) of tuning material only: every 7th left frame of the field
families' tuning seeds (``bench/splits.py``; rendered, or read from the field bench's cache), every
second one with a tuning person pasted in (``bench/people.py``), and the tuning people's own
photographs (basketball1, vtest frame 300), as shot and gray: 224 windows. Nothing held out is seen, so the pedestrian bench's held-out rows judge
the quantized model as they judge the float one.

The weights are 7-bit (``reduce_range=True``): on x86 CPUs with AVX2 but no VNNI onnxruntime adds
pairs of uint8 x int8 products in saturating 16-bit sums, and full 8-bit weights overflow them (the
scores then depend on the CPU; PROVENANCE.md).

Min-max calibration is deterministic: the same windows and the same onnxruntime give the same model.
``--check`` compares outputs on fixed images rather than bytes (onnx serialisation may differ).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from convert_person_model import sha256  # noqa: E402  (this folder: the model's other tool)

from bench.field import generator_digest, recording  # noqa: E402
from bench.people import cutouts, load, paste_person  # noqa: E402
from bench.splits import FIELD_FRAMES, TUNING_SEEDS  # noqa: E402
from camera.field_scenes import FAMILIES  # noqa: E402
from perception.pedestrians.ssd import BUNDLED_FLOAT_MODEL, BUNDLED_INT8_MODEL, SSDDetector  # noqa: E402

#: every this many of the tuning recordings' left frames (in path order) is a calibration frame (the
#: recordings are the field bench's, so its cache serves them)
CALIBRATION_STRIDE = 7
TUNING_PHOTOS = ("basketball1.png", "vtest_frame300.jpg")
#: the node types quantized (the network); everything else stays float
QUANTIZED_OPS = ["Conv", "Clip", "Add"]
#: node names of the network (TF OD API scopes); the post-processing's additions are not among them
NETWORK_SCOPES = ("FeatureExtractor/", "BoxPredictor")
#: the layers that see the image itself stay float (module docstring)
FLOAT_SCOPES = ("FeatureExtractor/MobilenetV2/Conv/", "FeatureExtractor/MobilenetV2/expanded_conv/")


def calibration_windows(det: SSDDetector, cache: Path) -> list[np.ndarray]:
    """The detector's input tensors on the tuning material (module docstring)."""
    root = cache / generator_digest()
    lefts: list[Path] = []
    for family in FAMILIES:
        for seed in TUNING_SEEDS:
            lefts += (recording(root, family, seed, FIELD_FRAMES[family]) / "left").glob("*.png")
    rng = np.random.default_rng(0)
    people = cutouts("tuning")
    images: list[np.ndarray] = []
    for i, path in enumerate(sorted(lefts, key=str)[::CALIBRATION_STRIDE]):
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise SystemExit(f"{path}: not a readable image (remove the cache folder {root} to render it again)")
        if i % 2 == 0:  # a tuning person, 60-300 px tall, standing anywhere in the frame
            height = int(rng.integers(60, 300))
            gray, _ = paste_person(gray, people[i % len(people)], int(rng.integers(80, gray.shape[1] - 80)),
                                   int(rng.integers(height, gray.shape[0])), height)
        images.append(gray)
    for name in TUNING_PHOTOS:
        photo = load(name, cv2.IMREAD_COLOR)
        images += [photo, cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY)]
    windows = []
    for img in images:
        for x, y, w, h in det.tile_windows(img.shape[1], img.shape[0]):
            windows.append(det.input_tensor(img[y : y + h, x : x + w], stretch=img.ndim == 2))
    return windows


def quantize(source: Path, out: Path, cache: Path) -> int:
    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    det = SSDDetector(source)
    windows = calibration_windows(det, cache)

    class Windows(CalibrationDataReader):
        def __init__(self) -> None:
            self.it: Iterator[np.ndarray] = iter(windows)

        def get_next(self) -> dict[str, np.ndarray] | None:
            w = next(self.it, None)
            return None if w is None else {det.input_name: w}

    with tempfile.TemporaryDirectory(prefix="mowerd-quantize-") as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(source), str(pre), skip_symbolic_shape=True)
        graph = onnx.load(str(pre)).graph
        excluded = [n.name for n in graph.node if n.op_type in QUANTIZED_OPS
                    and (not n.name.startswith(NETWORK_SCOPES) or n.name.startswith(FLOAT_SCOPES))]
        out.parent.mkdir(parents=True, exist_ok=True)
        quantize_static(str(pre), str(out), Windows(), quant_format=QuantFormat.QDQ, per_channel=True,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, reduce_range=True,
                        op_types_to_quantize=QUANTIZED_OPS, nodes_to_exclude=excluded,
                        calibrate_method=CalibrationMethod.MinMax)
    print(f"{len(windows)} calibration windows; {out} ({out.stat().st_size / 1e6:.1f} MB) sha256 {sha256(out)}")
    return len(windows)


def compare(committed: Path, fresh: Path) -> float:
    """The largest difference of the two models' scores on the tuning photos' windows."""
    a, b = SSDDetector(committed), SSDDetector(fresh)
    worst = 0.0
    for name in TUNING_PHOTOS:
        photo = load(name, cv2.IMREAD_COLOR)
        for x, y, w, h in a.tile_windows(photo.shape[1], photo.shape[0]):
            t = a.input_tensor(photo[y : y + h, x : x + w])
            worst = max(worst, float(np.max(np.abs(a.run(t)[2] - b.run(t)[2]))))
    return worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", type=Path, default=BUNDLED_FLOAT_MODEL, help="the float model")
    ap.add_argument("--out", type=Path, default=BUNDLED_INT8_MODEL, help="where to write the 8-bit model")
    ap.add_argument("--cache", type=Path, default=REPO / "var" / "bench-field",
                    help="the field recordings' cache (mowerd bench field's)")
    ap.add_argument("--check", action="store_true", help="quantize to a temp file and compare with --out")
    args = ap.parse_args(argv)
    if not args.check:
        quantize(args.source, args.out, args.cache)
        return 0
    if not args.out.is_file():
        print(f"committed model {args.out} is missing")
        return 1
    with tempfile.TemporaryDirectory(prefix="mowerd-quantize-check-") as tmp:
        fresh = Path(tmp) / "fresh.onnx"
        quantize(args.source, fresh, args.cache)
        worst = compare(args.out, fresh)
    print(f"largest score difference from the committed model on the tuning photos: {worst:.2e}")
    return 0 if worst < 1e-4 else 1


if __name__ == "__main__":
    sys.exit(main())
