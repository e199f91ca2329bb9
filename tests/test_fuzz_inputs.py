"""Fuzzing the files a user hands to mowerd (hypothesis, 2,000 cases each): ``calibration.json``,
``frames.csv``, the PNG headers of a recording, and TOML configurations.

Each case runs the command line's own entry (``mowerd.cli.main`` with an argv, in-process so 2,000 cases
take about a minute): ``mowerd replay`` on a one-frame 128x80 recording holding the fuzzed file, or
``mowerd config check`` on the fuzzed TOML.  Property: the exit status is 0 (the input was valid) or 2
with exactly one line on stderr naming the file, never an exception escaping (a traceback).  A few
real subprocess runs check that the in-process entry is what the console script does.

The replays run without the person detector (``MOWERD_PEDESTRIANS_DETECTOR=none``): loading the ONNX
model for each of the valid cases would cost ~0.3 s each, and the detector reads no file under test.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
import subprocess
import zlib
from pathlib import Path
from typing import Any

import pytest
from conftest import MOWERD
from hil_recording import write_frames
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camera.synthetic import SyntheticSource
from mowerd.cli import main

EXAMPLES = 2000
_SETTINGS: Any = dict(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
                      suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                             HealthCheck.data_too_large])
EXAMPLE_TOML = Path(__file__).resolve().parent.parent / "systemd" / "mowerd.toml.example"


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fuzz") / "pristine"
    src = SyntheticSource("demo", frames=1, width=128, height=80)
    write_frames(out, src.calibration, src)
    return out


@pytest.fixture()
def recording(pristine: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("MOWERD_PEDESTRIANS_DETECTOR", "none")
    out = tmp_path / "rec"
    shutil.copytree(pristine, out)
    return out


def run_cli(argv: list[str]) -> tuple[int, str]:
    """``mowerd ARGV`` in-process: (exit status, stderr).  An exception escaping is a test failure."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse
            rc = int(exc.code) if isinstance(exc.code, int) else 2
    return rc, err.getvalue()


def assert_clean_outcome(rc: int, err: str, names: str) -> None:
    assert "Traceback" not in err, err
    assert rc in (0, 2), (rc, err)
    if rc == 2:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1, err
        assert names in lines[0], lines[0]


def replay(recording: Path, names: str) -> None:
    rc, err = run_cli(["replay", str(recording), "--log-level", "ERROR"])
    assert_clean_outcome(rc, err, names)


# ------------------------------------------------------------------ strategies

_numbers = st.one_of(
    st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, 2**63, -(2**63), 0.5, 128, 80]),
)
_json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), _numbers, st.text(max_size=8)),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=8,
)


def _raw_calibration(rect: dict[str, Any]) -> dict[str, Any]:
    fx, cx, cy = rect["fx"], rect["cx"], rect["cy"]
    k = [[fx, 0.0, cx], [0.0, fx, cy], [0.0, 0.0, 1.0]]
    return {"image_size": rect["image_size"], "rectified": False, "mount": rect["mount"],
            "left": {"K": k, "D": [0.0] * 5}, "right": {"K": k, "D": [0.0] * 5},
            "R": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "T": [-rect["baseline_m"], 0.0, 0.0]}


def _mutate_tree(draw: st.DrawFn, node: Any, depth: int = 0) -> Any:
    """Change, drop or add some entries anywhere in a JSON tree."""
    if isinstance(node, dict):
        out = {}
        for k, v in node.items():
            how = draw(st.sampled_from(["keep", "keep", "keep", "drop", "replace", "recurse"]))
            if how == "drop":
                continue
            out[k] = draw(_json_values) if how == "replace" else _mutate_tree(draw, v, depth + 1) if how == "recurse" else v
        if draw(st.integers(0, 5)) == 0:
            out[draw(st.text(max_size=8))] = draw(_json_values)
        return out
    if isinstance(node, list):
        items = [_mutate_tree(draw, v, depth + 1) if draw(st.booleans()) else v for v in node]
        if draw(st.integers(0, 4)) == 0:
            items = items[: draw(st.integers(0, len(items)))]
        return items
    if isinstance(node, bool) or node is None:
        return draw(_json_values) if draw(st.integers(0, 3)) == 0 else node
    if isinstance(node, (int, float)):
        return draw(_numbers) if draw(st.integers(0, 2)) == 0 else node
    return draw(_json_values) if draw(st.integers(0, 3)) == 0 else node


@st.composite
def calibration_texts(draw: st.DrawFn, pristine: dict[str, Any]) -> str:
    base = _raw_calibration(pristine) if draw(st.booleans()) else pristine
    how = draw(st.sampled_from(["tree", "tree", "tree", "text", "truncate"]))
    if how == "text":
        return draw(st.text(max_size=200))
    text = json.dumps(_mutate_tree(draw, base), allow_nan=True)
    if how == "truncate":
        return text[: draw(st.integers(0, len(text)))]
    return text


_csv_cell = st.one_of(st.integers(-5, 5).map(str), st.integers(-(2**70), 2**70).map(str),
                      st.sampled_from(["", " ", "x", "1.5", "nan", "1e9", "0x10", "-0", "index", "timestamp_ns"]),
                      st.text(max_size=5))


@st.composite
def frames_csv_texts(draw: st.DrawFn) -> str:
    header = draw(st.sampled_from(["index,timestamp_ns", "timestamp_ns,index", "index", "", "a,b,c",
                                   "index,timestamp_ns,extra"]))
    rows = draw(st.lists(st.lists(_csv_cell, min_size=0, max_size=4).map(",".join), max_size=5))
    if draw(st.integers(0, 3)) == 0:
        rows.insert(0, "0,0")
    text = "\n".join([header, *rows]) + draw(st.sampled_from(["", "\n", "\r\n", "\n\n"]))
    if draw(st.integers(0, 6)) == 0:
        text = draw(st.text(max_size=80))
    return text


def _chunk(kind: bytes, data: bytes) -> bytes:
    return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")


@st.composite
def png_files(draw: st.DrawFn, original: bytes) -> bytes:
    """The frame's PNG with its signature, IHDR or the first bytes after it damaged (or a rebuilt IHDR)."""
    data = bytearray(original)
    how = draw(st.sampled_from(["flip", "truncate", "ihdr", "ihdr", "garbage"]))
    if how == "flip":
        for _ in range(draw(st.integers(1, 6))):
            i = draw(st.integers(0, min(63, len(data) - 1)))
            data[i] ^= draw(st.integers(1, 255))
    elif how == "truncate":
        data = data[: draw(st.integers(0, 80))]
    elif how == "ihdr":  # a well-formed chunk (valid CRC) with fuzzed fields: what a decoder must check
        w = draw(st.one_of(st.integers(0, 2**32 - 1), st.sampled_from([0, 1, 64, 127, 128, 129, 2**31])))
        h = draw(st.one_of(st.integers(0, 2**32 - 1), st.sampled_from([0, 1, 40, 79, 80, 81])))
        depth = draw(st.sampled_from([0, 1, 2, 4, 8, 16, 3, 255]))
        color = draw(st.sampled_from([0, 2, 3, 4, 6, 1, 7]))
        rest = bytes([draw(st.integers(0, 2)), draw(st.integers(0, 1)), draw(st.integers(0, 2))])
        ihdr = _chunk(b"IHDR", w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([depth, color]) + rest)
        data = bytearray(original[:8] + ihdr + original[33:])
    else:
        data = bytearray(draw(st.binary(max_size=64)))
    return bytes(data)


def _toml_float(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


_toml_scalar = st.one_of(
    st.integers(-10**9, 10**9).map(str), st.floats(allow_nan=True, allow_infinity=True).map(_toml_float),
    st.sampled_from(['""', '"none"', '"ssd"', '"hog"', "true", "false", "[]", "[1, 2]", "{}", '"x"', "1979-05-27",
                     "0", "-1", "1e400", "nan", "inf", '"pause"', '"mode"', '"DEBUG"']),
    st.text(max_size=6).map(json.dumps),
)


@st.composite
def toml_texts(draw: st.DrawFn, base: str) -> str:
    lines = base.splitlines()
    how = draw(st.sampled_from(["values", "values", "values", "lines", "text"]))
    if how == "text":
        return draw(st.text(max_size=120))
    if how == "lines":
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(lines)))
            lines.insert(i, draw(st.sampled_from(["[camera]", "[nosuch]", "[[link]]", "x = 1", "= 2", "[stop",
                                                  "camera.fps = 1", "[link.x]", '"a" = 1'])) + draw(st.text(max_size=4)))
        return "\n".join(lines)
    keyed = [i for i, ln in enumerate(lines) if "=" in ln and not ln.startswith("#")]
    for i in draw(st.lists(st.sampled_from(keyed), min_size=1, max_size=6)):
        key = lines[i].split("=", 1)[0]
        if draw(st.integers(0, 5)) == 0:
            key = draw(st.sampled_from(["nosuch ", "fps ", "serial ", "Baud "]))
        lines[i] = f"{key}= {draw(_toml_scalar)}"
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ the fuzz tests


@settings(**_SETTINGS)
@given(data=st.data())
def test_fuzz_calibration_json(recording: Path, pristine: Path, data: st.DataObject) -> None:
    base = json.loads((pristine / "calibration.json").read_text())
    (recording / "calibration.json").write_text(data.draw(calibration_texts(base)))
    replay(recording, "calibration.json")


@settings(**_SETTINGS)
@given(text=frames_csv_texts())
def test_fuzz_frames_csv(recording: Path, text: str) -> None:
    (recording / "frames.csv").write_text(text)
    replay(recording, "frames.csv")


@settings(**_SETTINGS)
@given(data=st.data())
def test_fuzz_png_headers(recording: Path, pristine: Path, data: st.DataObject) -> None:
    for s in ("left", "right"):  # the examples share the folder: undo the last one's damage
        shutil.copyfile(pristine / s / "000000.png", recording / s / "000000.png")
    side = data.draw(st.sampled_from(["left", "right"]))
    original = (pristine / side / "000000.png").read_bytes()
    (recording / side / "000000.png").write_bytes(data.draw(png_files(original)))
    replay(recording, f"{side}/000000.png")


@settings(**_SETTINGS)
@given(data=st.data())
def test_fuzz_toml_config(tmp_path: Path, data: st.DataObject) -> None:
    path = tmp_path / "mowerd.toml"
    path.write_text(data.draw(toml_texts(EXAMPLE_TOML.read_text())))
    rc, err = run_cli(["config", "check", str(path)])
    assert_clean_outcome(rc, err, str(path))


def test_a_baseline_that_asks_for_a_search_wider_than_the_image_is_one_line(recording: Path) -> None:
    # found by test_fuzz_calibration_json: a 46 m baseline put 8119 px of disparity at depth.min_range_m on a
    # 128 px image, and SGBM's cost volume for it took the machine's 24 GB (the OOM killer ended the tests)
    calib = json.loads((recording / "calibration.json").read_text())
    calib["baseline_m"] = 46
    (recording / "calibration.json").write_text(json.dumps(calib))
    rc, err = run_cli(["replay", str(recording), "--log-level", "ERROR"])
    assert rc == 2
    assert_clean_outcome(rc, err, "calibration.json")
    assert "more than the image's width (128 px)" in err


# ------------------------------------------------------------------ the same through the console script


@pytest.mark.parametrize("case", ["calibration", "csv", "png", "toml"])
def test_a_few_real_subprocess_runs_agree(case: str, recording: Path, tmp_path: Path) -> None:
    if case == "calibration":
        (recording / "calibration.json").write_text('{"image_size": [128, 80], "fx": -1}')
        argv, name = ["replay", str(recording)], "calibration.json"
    elif case == "csv":
        (recording / "frames.csv").write_text("index,timestamp_ns\n0,zero\n")
        argv, name = ["replay", str(recording)], "frames.csv"
    elif case == "png":
        png = recording / "left" / "000000.png"
        png.write_bytes(png.read_bytes()[:30])
        argv, name = ["replay", str(recording)], "left/000000.png"
    else:
        (tmp_path / "bad.toml").write_text("[link]\nbaud = 'fast'\n")
        argv, name = ["config", "check", str(tmp_path / "bad.toml")], "bad.toml"
    proc = subprocess.run([MOWERD, *argv, "--log-level", "ERROR"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert_clean_outcome(proc.returncode, proc.stderr, name)
    rc, err = run_cli([*argv, "--log-level", "ERROR"])
    assert (rc, err.strip()) == (proc.returncode, proc.stderr.strip())
