"""PD-DL: the bundled SSDLite-MobileNetV2 on onnxruntime, on real photographs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import skimage.data
from people_data import BASKETBALL_MAN, VTEST_WALKERS, load

from mowerd.config import PedestrianConfig
from mowerd.errors import ModelError
from perception.pedestrians.base import box_iou
from perception.pedestrians.ssd import BUNDLED_FLOAT_MODEL, BUNDLED_INT8_MODEL, BUNDLED_MODEL, SSDDetector


@pytest.fixture(scope="module")
def ssd() -> SSDDetector:
    return SSDDetector.from_config(PedestrianConfig())


def test_bundled_models_are_the_converted_network_and_its_8_bit_version() -> None:
    assert BUNDLED_FLOAT_MODEL.stat().st_size > 10_000_000  # the real 12 MB network, not a pointer file
    assert BUNDLED_INT8_MODEL.stat().st_size > 3_000_000  # its weights in 8 bits (~4 MB)
    assert BUNDLED_MODEL == BUNDLED_FLOAT_MODEL  # the default
    assert SSDDetector.from_config(PedestrianConfig()).model_path == BUNDLED_FLOAT_MODEL
    assert SSDDetector.from_config(PedestrianConfig(ssd_precision="int8")).model_path == BUNDLED_INT8_MODEL
    with pytest.raises(ValueError, match="ssd_precision"):
        PedestrianConfig(ssd_precision="int4")


def test_the_8_bit_model_has_7_bit_weights_so_no_cpu_saturates_its_sums() -> None:
    # onnxruntime's u8 x s8 convolutions on AVX2 without VNNI add pairs of products in 16 bits with
    # saturation (vpmaddubsw): 2 x 255 x 127 overflows, 2 x 255 x 64 does not. A model with full 8-bit
    # weights scored a person on empty lawn there (mean score +0.53 on tuning windows) and not on a VNNI
    # CPU; with weights in [-64, 64] (quantize_static(reduce_range=True)) every CPU computes the same sums
    import onnx
    from onnx import numpy_helper

    graph = onnx.load(str(BUNDLED_INT8_MODEL)).graph
    weights = {t.name: numpy_helper.to_array(t) for t in graph.initializer if t.data_type == onnx.TensorProto.INT8}
    conv_inputs = {n.input[1] for n in graph.node if n.op_type == "Conv"}
    dequantized = [n.input[0] for n in graph.node if n.op_type == "DequantizeLinear" and n.output[0] in conv_inputs
                   and n.input[0] in weights]
    assert len(dequantized) > 50  # the network's convolutions
    for name in dequantized:
        assert int(np.abs(weights[name].astype(np.int32)).max()) <= 64, name


@pytest.mark.parametrize("name", ["vtest_frame300.jpg", "basketball1.png"])
def test_the_8_bit_model_finds_the_people_the_float_model_finds(name: str) -> None:
    # the quantization's calibration saw these photos' windows (tuning material): the held-out people are
    # compared in bench/pedestrians.py; here every person box of the float model (score >= 0.3) must have
    # an 8-bit box on the same person with a score within 0.1, as shot and in gray
    fp32 = SSDDetector(BUNDLED_FLOAT_MODEL, score_threshold=0.2)
    int8 = SSDDetector(BUNDLED_INT8_MODEL, score_threshold=0.2)
    bgr = load(name, cv2.IMREAD_COLOR)
    for img in (bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)):
        ref, boxes = fp32.detect(img), int8.detect(img)
        people = [b for b in ref if b.score >= 0.3]
        assert people and boxes
        for b in people:
            same = max(boxes, key=lambda q: box_iou(q.bbox, b.bbox))
            assert box_iou(same.bbox, b.bbox) > 0.7, (name, b)
            assert abs(same.score - b.score) < 0.1, (name, b, same)


def test_finds_the_astronaut_in_colour_and_in_grayscale(ssd: SSDDetector) -> None:
    bgr = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    for img in (bgr, gray):
        boxes = ssd.detect(img)
        assert boxes, "no person found in the astronaut photo"
        best = max(boxes, key=lambda b: b.score)
        # she fills the left two thirds of the picture, head to the bottom edge
        assert best.x < 60 and best.y < 120 and best.x + best.w > 250 and best.y + best.h > 450


def test_finds_the_upright_man_in_a_grayscale_photo(ssd: SSDDetector) -> None:
    gray = load("basketball1.png", cv2.IMREAD_GRAYSCALE)
    assert gray.ndim == 2
    boxes = ssd.detect(gray)
    assert max(box_iou(b.bbox, BASKETBALL_MAN) for b in boxes) > 0.6


def test_finds_most_walkers_in_a_street_scene(ssd: SSDDetector) -> None:
    boxes = ssd.detect(load("vtest_frame300.jpg"))
    found = sum(any(box_iou(b.bbox, t) > 0.4 for b in boxes) for t in VTEST_WALKERS)
    assert found >= 4
    # every reported box is one of the walkers (no false positive on the lamp post, cones or van)
    assert all(max(box_iou(b.bbox, t) for t in VTEST_WALKERS) > 0.3 for b in boxes)


def test_no_person_in_photos_without_people(ssd: SSDDetector) -> None:
    for img in (skimage.data.coffee(), skimage.data.chelsea(), skimage.data.rocket(), skimage.data.grass()):
        assert ssd.detect(img) == []


def test_score_threshold_and_class_id_are_honoured() -> None:
    gray = load("basketball1.png", cv2.IMREAD_GRAYSCALE)
    strict = SSDDetector(score_threshold=0.999999)
    assert all(b.score >= 0.999999 for b in strict.detect(gray))
    other_class = SSDDetector(person_class_id=2)  # the model only knows people: class 2 never appears
    assert other_class.detect(gray) == []


def test_missing_model_is_a_one_line_model_error(tmp_path: Path) -> None:
    missing = tmp_path / "nope.onnx"
    with pytest.raises(ModelError) as err:
        SSDDetector(missing)
    assert str(missing) in str(err.value) and "\n" not in str(err.value)


def test_corrupt_model_is_a_one_line_model_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(ModelError) as err:
        SSDDetector(bad)
    assert str(bad) in str(err.value) and "\n" not in str(err.value)


def _torchvision_style(src: Path, dst: Path) -> None:
    """The bundled model re-wired to torchvision's outputs: boxes (x0, y0, x1, y1 in input pixels), labels,
    scores; the same network, so its detections must match the TF layout's."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    m = onnx.load(str(src))
    g = m.graph
    del g.output[:]
    g.initializer.extend([
        helper.make_tensor("tv_perm", TensorProto.INT64, [4], [1, 0, 3, 2]),
        helper.make_tensor("tv_scale", TensorProto.FLOAT, [4], [300.0, 300.0, 300.0, 300.0]),
        helper.make_tensor("tv_zero", TensorProto.INT64, [1], [0]),
    ])
    g.node.extend([
        helper.make_node("Squeeze", ["detection_boxes:0", "tv_zero"], ["tv_b0"]),
        helper.make_node("Gather", ["tv_b0", "tv_perm"], ["tv_b1"], axis=1),
        helper.make_node("Mul", ["tv_b1", "tv_scale"], ["boxes"]),
        helper.make_node("Squeeze", ["detection_classes:0", "tv_zero"], ["tv_c0"]),
        helper.make_node("Cast", ["tv_c0"], ["labels"], to=TensorProto.INT64),
        helper.make_node("Squeeze", ["detection_scores:0", "tv_zero"], ["scores"]),
    ])
    g.output.extend([
        helper.make_tensor_value_info("boxes", TensorProto.FLOAT, None),
        helper.make_tensor_value_info("labels", TensorProto.INT64, None),
        helper.make_tensor_value_info("scores", TensorProto.FLOAT, None),
    ])
    onnx.save(m, str(dst))


def test_torchvision_style_outputs_give_the_same_people(tmp_path: Path) -> None:
    tv_path = tmp_path / "tv.onnx"
    _torchvision_style(BUNDLED_MODEL, tv_path)
    ssd = SSDDetector(BUNDLED_MODEL, score_threshold=0.5, tiles=2)
    tv = SSDDetector(tv_path, score_threshold=0.5, tiles=2)
    assert tv.layout == "torchvision"
    for img in (load("basketball1.png", cv2.IMREAD_GRAYSCALE), load("vtest_frame300.jpg")):
        a = sorted(b.bbox for b in ssd.detect(img))
        b = sorted(b.bbox for b in tv.detect(img))
        assert len(a) == len(b) and a
        # the same boxes, up to the pixel rounding of the pixel-space conversion
        assert all(max(abs(p - q) for p, q in zip(x, y, strict=True)) <= 2 for x, y in zip(a, b, strict=True))


def test_a_model_with_other_outputs_is_a_model_error(tmp_path: Path) -> None:
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    graph = helper.make_graph(
        [helper.make_node("Identity", ["image"], ["logits"])], "other",
        [helper.make_tensor_value_info("image", TensorProto.UINT8, [1, 300, 300, 3])],
        [helper.make_tensor_value_info("logits", TensorProto.UINT8, [1, 300, 300, 3])],
    )
    path = tmp_path / "classifier.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)]), str(path))
    with pytest.raises(ModelError) as err:
        SSDDetector(path)
    assert str(path) in str(err.value) and "logits" in str(err.value)
