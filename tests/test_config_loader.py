"""The layered configuration: defaults < TOML file < MOWERD_* environment < command line."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from mowerd.cli import build_parser
from mowerd.config import Config
from mowerd.config_loader import (
    format_config,
    load_config,
    load_layered,
    overrides_from_args,
)
from mowerd.errors import ConfigError

NO_DEFAULT = "/nonexistent/mowerd.toml"


def write(tmp_path: Path, text: str, name: str = "mowerd.toml") -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_defaults_without_any_file_or_environment() -> None:
    cfg = load_config(environ={}, default_path=NO_DEFAULT)
    assert cfg == Config()


def test_layers_in_order_file_env_command_line(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        '[link]\nbaud = 57600\nserial = "/dev/ttyUSB3"\n[camera]\nfps = 15\nmount_height_m = 0.3\n'
        "[ground]\nrefine = false\n",
    )
    env = {"MOWERD_LINK_BAUD": "230400", "MOWERD_CAMERA_FPS": "12.5", "MOWERD_DEVICE": "1", "HOME": "/x"}
    loaded = load_layered(path, overrides={"camera.fps": 7.0}, environ=env)
    cfg = loaded.config
    assert cfg.link.serial == "/dev/ttyUSB3"  # file
    assert cfg.link.baud == 230400  # env beats file
    assert cfg.camera.fps == 7.0  # command line beats env
    assert cfg.camera.mount_height_m == 0.3 and isinstance(cfg.camera.mount_height_m, float)
    assert cfg.ground.refine is False
    assert cfg.depth.min_range_m == Config().depth.min_range_m
    assert loaded.source_of("link.serial") == path
    assert loaded.source_of("link.baud") == "MOWERD_LINK_BAUD"
    assert loaded.source_of("camera.fps") == "command line"
    assert loaded.source_of("depth.min_range_m") == "default"


def test_integer_in_file_is_accepted_for_float_field(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, "[depth]\nmax_range_m = 10\n"), environ={})
    assert cfg.depth.max_range_m == 10.0 and isinstance(cfg.depth.max_range_m, float)


def test_default_path_used_only_when_it_exists(tmp_path: Path) -> None:
    default = write(tmp_path, "[link]\nbaud = 9600\n")
    assert load_config(environ={}, default_path=default).link.baud == 9600
    assert load_config(environ={}, default_path=str(tmp_path / "missing.toml")).link.baud == 115200


def test_explicit_path_must_exist(tmp_path: Path) -> None:
    missing = str(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="nope.toml: no such configuration file"):
        load_config(missing, environ={})


@pytest.mark.parametrize(
    "text, message",
    [
        ('[link]\nbaud = "fast"\n', '[link] baud: expected an integer, got "fast"'),
        ("[link]\nbaud = 1.5\n", "[link] baud: expected an integer, got 1.5"),
        ("[link]\nbaud = true\n", "[link] baud: expected an integer, got true"),
        ("[ground]\nrefine = 1\n", "[ground] refine: expected a boolean, got 1"),
        ('[camera]\nmount_height_m = "high"\n', '[camera] mount_height_m: expected a number (or unset), got "high"'),
        ("[link]\nserial = 5\n", "[link] serial: expected a string, got 5"),
        ("[link]\nbauds = 9600\n", "[link] unknown key 'bauds'"),
        ("[lnk]\nbaud = 9600\n", "unknown section [lnk]"),
        ("baud = 9600\n", "unknown top-level key 'baud'"),
        ('[service]\nlog_level = "LOUD"\n', "[service] log_level: expected DEBUG, INFO, WARNING or ERROR, got 'LOUD'"),
        ("[depth]\nmin_range_m = 0\n", "[depth] min_range_m: must be positive, got 0"),
        ("[depth]\nmax_range_m = 0.4\n", "[depth] max_range_m: must be larger than min_range_m"),
        ("[ground]\nmin_height_m = 4.0\n", "[ground] min_height_m/max_height_m: need 0 <= min < max"),
        ("[stop]\nstop_distance_m = -1\n", "[stop] stop_distance_m: must be positive, got -1"),
        ("[stop]\nenter_frames = 3\n", "[stop] enter_frames/window_frames: need 1 <= N <= M, got 3/2"),
        ('[stop]\nstop_command = "halt"\n', '[stop] stop_command: expected "mode" or "pause", got "halt"'),
        ("[camera]\nfps = -1\n", "[camera] fps: must not be negative"),
        ('[pedestrians]\nssd_precision = "int4"\n',
         '[pedestrians] ssd_precision: must be "int8" or "float32", got \'int4\''),
        ("[pedestrians]\nworker_nice = -5\n", "[pedestrians] worker_nice: must be 0 to 19, got -5"),
    ],
)
def test_bad_file_names_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path, environ={})
    assert str(info.value).startswith(path + ": ")
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_toml_syntax_error_names_file_and_line(tmp_path: Path) -> None:
    path = write(tmp_path, "[link]\nserial = '/dev/ttyACM0'\nbaud = \n")
    with pytest.raises(ConfigError) as info:
        load_config(path, environ={})
    assert str(info.value).startswith(path + ": TOML syntax error")
    assert "line 3" in str(info.value)
    assert isinstance(info.value.__cause__, tomllib.TOMLDecodeError)


@pytest.mark.parametrize(
    "name, value, expected",
    [
        ("MOWERD_GROUND_REFINE", "off", ("ground", "refine", False)),
        ("MOWERD_GROUND_REFINE", "YES", ("ground", "refine", True)),
        ("MOWERD_LINK_COMPONENT_ID", "0xC4", ("link", "component_id", 196)),
        ("MOWERD_CAMERA_MOUNT_PITCH_DEG", "12.5", ("camera", "mount_pitch_deg", 12.5)),
        ("MOWERD_CAMERA_MOUNT_PITCH_DEG", "", ("camera", "mount_pitch_deg", None)),
        ("MOWERD_LINK_SERIAL", "socket://localhost:5760", ("link", "serial", "socket://localhost:5760")),
    ],
)
def test_environment_values_are_parsed_by_field_type(name: str, value: str, expected: tuple) -> None:
    section, key, want = expected
    cfg = load_config(environ={name: value}, default_path=NO_DEFAULT)
    assert getattr(getattr(cfg, section), key) == want


def test_bad_environment_value_names_the_variable() -> None:
    with pytest.raises(ConfigError, match='MOWERD_LINK_BAUD: \\[link\\] baud: expected an integer, got "fast"'):
        load_config(environ={"MOWERD_LINK_BAUD": "fast"}, default_path=NO_DEFAULT)
    with pytest.raises(ConfigError, match="MOWERD_LINK_BAUDRATE: \\[link\\] has no key 'baudrate'"):
        load_config(environ={"MOWERD_LINK_BAUDRATE": "1"}, default_path=NO_DEFAULT)


def test_bad_override_names_the_key() -> None:
    with pytest.raises(ConfigError, match="command line link.baud: expected an integer"):
        load_config(overrides={"link.baud": "fast"}, environ={}, default_path=NO_DEFAULT)
    with pytest.raises(ConfigError, match="command line link.nope"):
        load_config(overrides={"link.nope": 1}, environ={}, default_path=NO_DEFAULT)


def test_overrides_from_run_flags() -> None:
    args = build_parser().parse_args(["run", "--camera", "synthetic:demo", "--serial", "/dev/pts/9", "--baud", "57600"])
    overrides = overrides_from_args(args)
    assert overrides == {"camera.source": "synthetic:demo", "link.serial": "/dev/pts/9", "link.baud": 57600}
    cfg = load_config(overrides=overrides, environ={"MOWERD_LINK_BAUD": "9600"}, default_path=NO_DEFAULT)
    assert cfg.link.baud == 57600 and cfg.camera.source == "synthetic:demo"


def test_every_field_of_every_section_is_reachable_from_env() -> None:
    """Generic over the dataclasses: a field another engineer adds works without touching the loader."""
    for sect in dataclasses.fields(Config):
        for f in dataclasses.fields(getattr(Config(), sect.name)):
            name = f"MOWERD_{sect.name}_{f.name}".upper()
            default = getattr(getattr(Config(), sect.name), f.name)
            text = "" if default is None else ("1" if default is True else "0" if default is False else str(default))
            loaded = load_layered(environ={name: text}, default_path=NO_DEFAULT)
            assert loaded.source_of(f"{sect.name}.{f.name}") == name


def test_show_output_is_toml_that_loads_back_to_the_same_config(tmp_path: Path) -> None:
    path = write(tmp_path, '[link]\nbaud = 57600\n[pedestrians]\nmodel_path = "a \\"b\\" c"\n[camera]\nmount_roll_deg = -1.5\n')
    loaded = load_layered(path, environ={"MOWERD_STOP_AUTO_RESUME": "true"})
    text = format_config(loaded)
    assert f"baud = 57600  # from {path}" in text
    assert "auto_resume = true  # from MOWERD_STOP_AUTO_RESUME" in text
    assert "max_range_m = 12.0  # from default" in text
    assert "# mount_height_m = (unset)  # from default" in text
    again = write(tmp_path, text, "again.toml")
    assert load_config(again, environ={}) == loaded.config


def run_cli(*argv: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mowerd", *argv], capture_output=True, text=True, timeout=60, env=env
    )


def test_cli_config_check(tmp_path: Path) -> None:
    good = write(tmp_path, "[link]\nbaud = 57600\n", "good.toml")
    bad = write(tmp_path, '[link]\nbaud = "fast"\n', "bad.toml")
    r = run_cli("config", "check", good)
    assert r.returncode == 0 and r.stdout.strip() == f"{good}: ok"
    r = run_cli("config", "check", bad)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f'mowerd config: error: {bad}: [link] baud: expected an integer, got "fast"'
    ]


def test_cli_config_show_with_file_and_env(tmp_path: Path) -> None:
    path = write(tmp_path, "[link]\nbaud = 57600\n")
    env = {"PATH": "/usr/bin:/bin", "MOWERD_CAMERA_SOURCE": "synthetic:demo"}
    r = run_cli("config", "show", "--config", path, env=env)
    assert r.returncode == 0, r.stderr
    assert f"baud = 57600  # from {path}" in r.stdout
    assert 'source = "synthetic:demo"  # from MOWERD_CAMERA_SOURCE' in r.stdout
    assert tomllib.loads(r.stdout)["link"]["baud"] == 57600


def test_log_level_from_the_environment_applies(tmp_path: Path) -> None:
    import logging

    from mowerd.config_loader import apply_log_level

    root = logging.getLogger()
    before = root.level
    try:
        apply_log_level(load_config(environ={"MOWERD_SERVICE_LOG_LEVEL": "warning"}, default_path=NO_DEFAULT))
        assert root.level == logging.WARNING
    finally:
        root.setLevel(before)


@dataclasses.dataclass
class _Lidar:
    #: a section another engineer might add later, with every supported kind of field
    enabled: bool = False
    rate_hz: float = 10.0
    ring_ids: list[int] = dataclasses.field(default_factory=lambda: [0, 1])
    port: str | None = None


def test_a_new_section_with_lists_and_optionals_works_unchanged(tmp_path: Path) -> None:
    @dataclasses.dataclass
    class Root:
        lidar: _Lidar = dataclasses.field(default_factory=_Lidar)

    path = write(tmp_path, "[lidar]\nenabled = true\nring_ids = [3, 4, 5]\n")
    loaded = load_layered(path, environ={"MOWERD_LIDAR_PORT": "/dev/ttyUSB1"}, overrides={"lidar.rate_hz": "20"},
                          schema=Root)
    assert loaded.config == Root(_Lidar(True, 20.0, [3, 4, 5], "/dev/ttyUSB1"))
    assert loaded.source_of("lidar.ring_ids") == path
    text = format_config(loaded)
    assert "ring_ids = [3, 4, 5]  # from " in text
    assert load_layered(write(tmp_path, text, "again.toml"), environ={}, schema=Root).config == loaded.config
    env = load_layered(environ={"MOWERD_LIDAR_RING_IDS": "7, 8"}, default_path=NO_DEFAULT, schema=Root)
    assert env.config.lidar.ring_ids == [7, 8]
    with pytest.raises(ConfigError, match=r'\[lidar\] ring_ids: expected a list of integers, got \[1, "x"\]'):
        load_layered(write(tmp_path, '[lidar]\nring_ids = [1, "x"]\n', "bad.toml"), environ={}, schema=Root)


def test_cli_config_check_warns_on_valid_but_unsafe_settings(tmp_path: Path) -> None:
    risky = write(tmp_path, '[pedestrians]\ndetector = "none"\n[service]\nmax_latency_ms = 1500\n'
                            "[stop]\nstop_distance_m = 1.5\nspeed_m_s = 1.2\ndeceleration_m_s2 = 0.8\n", "risky.toml")
    r = run_cli("config", "check", risky)
    assert r.returncode == 0 and r.stdout.strip() == f"{risky}: ok"
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 3 and all(ln.startswith(f"mowerd config: warning: {risky}: ") for ln in lines), lines
    assert '[pedestrians] detector = "none"' in lines[0]
    assert "[service] max_latency_ms = 1500" in lines[1]
    # 1.2 m/s x (1.5 s + 0.2 s) + 1.2^2 / (2 x 0.8) = 2.04 + 0.9 = 2.94 m
    assert "[stop] stop_distance_m = 1.5 is shorter than the stopping distance 2.94 m at speed_m_s = 1.2" in lines[2]
    safe = write(tmp_path, "[stop]\nspeed_m_s = 1.2\n", "safe.toml")  # 0.6 + 0.72 = 1.32 m < 8 m
    r = run_cli("config", "check", safe)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    bad = write(tmp_path, "[stop]\nspeed_m_s = -1\n", "bad.toml")
    r = run_cli("config", "check", bad)
    assert r.returncode == 2 and "speed_m_s" in r.stderr and len(r.stderr.strip().splitlines()) == 1
