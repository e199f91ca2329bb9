"""The systemd unit, the udev rule, the example configuration and ``make install-service``."""

from __future__ import annotations

import configparser
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bench.latency import unit_nice
from mowerd.config_loader import load_config

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "systemd" / "mowerd.service"
RULE = ROOT / "systemd" / "99-oak-d.rules"
EXAMPLE = ROOT / "systemd" / "mowerd.toml.example"
VENV_MOWERD = Path(sys.executable).with_name("mowerd")


def unit_entries() -> dict[str, list[tuple[str, str]]]:
    sections: dict[str, list[tuple[str, str]]] = {}
    current = ""
    for raw in UNIT.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            current = line.strip("[]")
            sections.setdefault(current, [])
            continue
        key, _, value = line.partition("=")
        sections[current].append((key.strip(), value.strip()))
    return sections


def values(section: str, key: str) -> list[str]:
    return [v for k, v in unit_entries()[section] if k == key]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze missing (.ci/run installs systemd)")
def test_systemd_analyze_verify_is_clean(tmp_path: Path) -> None:
    # verify checks that ExecStart's binary exists: point it at this venv's mowerd (same arguments)
    text = UNIT.read_text()
    assert "ExecStart=/opt/mowerd/.venv/bin/mowerd run --config /etc/mowerd/mowerd.toml" in text
    unit = tmp_path / "mowerd.service"
    unit.write_text(text.replace("/opt/mowerd/.venv/bin/mowerd", str(VENV_MOWERD)))
    r = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    # unknown keys and unparsable values are only warnings for systemd: none allowed
    noise = [line for line in r.stderr.splitlines() if str(unit) in line or "mowerd.service" in line]
    assert noise == []


def test_verify_catches_a_broken_unit(tmp_path: Path) -> None:
    """The check above can fail: a misspelt value is reported."""
    if shutil.which("systemd-analyze") is None:
        pytest.skip("systemd-analyze missing")
    unit = tmp_path / "mowerd.service"
    unit.write_text(UNIT.read_text().replace("/opt/mowerd/.venv/bin/mowerd", str(VENV_MOWERD))
                    .replace("Type=notify", "Type=notfy"))
    r = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert "Failed to parse service type" in r.stderr


def test_unit_contract() -> None:
    assert values("Service", "Type") == ["notify"]
    assert values("Service", "Restart") == ["on-failure"]
    (watchdog,) = values("Service", "WatchdogSec")
    assert re.fullmatch(r"\d+s", watchdog) and int(watchdog[:-1]) >= 5
    (stop_timeout,) = values("Service", "TimeoutStopSec")
    assert int(stop_timeout.rstrip("s")) > 2  # the daemon exits within 2 s of SIGTERM
    assert values("Service", "User") == ["mowerd"]
    assert set(values("Service", "SupplementaryGroups")[0].split()) == {"dialout", "plugdev"}
    for key, want in [("ProtectSystem", "strict"), ("ProtectHome", "yes"), ("NoNewPrivileges", "yes"),
                      ("PrivateTmp", "yes"), ("DevicePolicy", "closed")]:
        assert values("Service", key) == [want], key
    assert values("Service", "ReadWritePaths") == ["/var/lib/mowerd"]
    allowed = values("Service", "DeviceAllow")
    assert {"char-ttyACM rw", "char-ttyUSB rw", "char-usb_device rw"} <= set(allowed)
    assert "AF_UNIX" in values("Service", "RestrictAddressFamilies")[0]  # sd_notify
    assert values("Install", "WantedBy") == ["multi-user.target"]


def test_udev_rule_gives_plugdev_the_oak() -> None:
    rules = [line for line in RULE.read_text().splitlines() if line.strip() and not line.startswith("#")]
    assert len(rules) == 1
    rule = rules[0]
    assert 'SUBSYSTEM=="usb"' in rule and 'ATTRS{idVendor}=="03e7"' in rule
    assert 'GROUP="plugdev"' in rule and 'MODE="0660"' in rule
    # `udevadm verify` exists from systemd 254 on; older or absent udevadm: the checks above only
    udevadm = shutil.which("udevadm")
    if udevadm and subprocess.run([udevadm, "verify", "--help"], capture_output=True).returncode == 0:
        r = subprocess.run([udevadm, "verify", str(RULE)], capture_output=True, text=True, timeout=30)
        assert r.returncode == 0, r.stderr


def test_example_config_is_valid_and_sets_what_it_says() -> None:
    cfg = load_config(str(EXAMPLE), environ={})
    assert cfg.camera.source == "depthai"
    assert cfg.camera.mount_height_m == 0.35 and cfg.link.serial == "/dev/ttyACM0"
    # the example's path matches the unit's --config
    assert "--config /etc/mowerd/mowerd.toml" in UNIT.read_text()


def test_make_install_service_installs_the_pieces() -> None:
    r = subprocess.run(
        ["make", "-n", "--no-print-directory", "install-service", "PREFIX=/opt/mw", "SYSTEMD_DIR=/x/sd",
         "UDEV_DIR=/x/udev", "CONFIG_DIR=/x/etc"],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "sed 's#/opt/mowerd#/opt/mw#g' systemd/mowerd.service > /x/sd/mowerd.service" in out
    assert "systemd/99-oak-d.rules /x/udev/99-oak-d.rules" in out
    assert "systemd/mowerd.toml.example /x/etc/mowerd.toml" in out
    assert "usermod -a -G dialout,plugdev mowerd" in out
    assert "/opt/mw/.venv/bin/mowerd config check /x/etc/mowerd.toml" in out
    assert "systemctl enable mowerd.service" in out


def test_ci_installs_systemd_analyze_when_missing() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    assert "command -v systemd-analyze" in ci and "need+=(systemd)" in ci


def test_unit_parses_as_ini() -> None:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read_string(UNIT.read_text())
    assert parser.sections() == ["Unit", "Service", "Install"]


def test_the_unit_runs_the_daemon_above_the_default_priority() -> None:
    """A busy companion computer must not delay a stop: the unit sets a negative Nice=, the value
    ``mowerd bench latency`` measures the daemon at."""
    assert values("Service", "Nice") == ["-10"]
    assert unit_nice(UNIT) == -10
