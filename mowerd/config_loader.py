"""The layered configuration: built-in defaults < TOML file < ``MOWERD_*`` environment < command line.

The loader is generic over the dataclasses of ``mowerd.config``: it walks
``dataclasses.fields`` of ``Config`` (one field per section) and of each
section, so a field added there is at once settable from the file
(``[link] baud = 57600``), the environment (``MOWERD_LINK_BAUD=57600``) and
the command line (overrides keyed ``"link.baud"``), and shown by
``mowerd config show`` with where its value came from.

Errors name the key and where it came from, on one line::

    /etc/mowerd/mowerd.toml: [link] baud: expected an integer, got "fast"
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import os
import sys
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mowerd.config import Config
from mowerd.errors import ConfigError

log = logging.getLogger(__name__)

#: the file read when no ``--config`` is given (only if it exists)
DEFAULT_CONFIG_PATH = "/etc/mowerd/mowerd.toml"
#: environment variables ``MOWERD_<SECTION>_<FIELD>`` override the file
ENV_PREFIX = "MOWERD_"

DEFAULT = "default"
COMMAND_LINE = "command line"

#: command-line flag (argparse dest) -> "section.field"; used by :func:`overrides_from_args`
CLI_OVERRIDES: dict[str, str] = {
    "camera": "camera.source",
    "fps": "camera.fps",
    "serial": "link.serial",
    "baud": "link.baud",
    "log_level": "service.log_level",
    "http": "http.listen",
}

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}
_NONE = {"", "none", "null"}


@dataclass
class LoadedConfig:
    """The effective configuration and where each value came from."""

    config: Any  # a Config (or the schema given to load_layered)
    #: "section.field" -> "default" | the TOML file's path | the environment variable's name | "command line"
    sources: dict[str, str] = field(default_factory=dict)
    #: the TOML file that was read, if any
    path: str | None = None

    def source_of(self, key: str) -> str:
        return self.sources.get(key, DEFAULT)


# --------------------------------------------------------------------------- schema


def _sections(schema: type = Config) -> dict[str, type]:
    hints = typing.get_type_hints(schema)
    return {f.name: hints[f.name] for f in dataclasses.fields(schema)}


def _section_fields(section_cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(section_cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(section_cls)}


def _split_optional(tp: Any) -> tuple[Any, bool]:
    """``float | None`` -> (float, True); ``int`` -> (int, False)."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        optional = len(args) != len(typing.get_args(tp))
        if len(args) == 1:
            return args[0], optional
        raise TypeError(f"unsupported config type {tp!r}")
    return tp, False


_TYPE_WORDS = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}
_PLURAL_WORDS = {bool: "booleans", int: "integers", float: "numbers", str: "strings"}


def _list_item(tp: Any) -> Any | None:
    """``list[int]`` -> int; anything else -> None."""
    if typing.get_origin(tp) is list:
        (item,) = typing.get_args(tp)
        return item
    return None


def _describe(tp: Any) -> str:
    base, optional = _split_optional(tp)
    item = _list_item(base)
    if item is not None:
        word = f"a list of {_PLURAL_WORDS.get(item, str(item))}"
    else:
        word = _TYPE_WORDS.get(base, getattr(base, "__name__", str(base)))
    return f"{word} (or unset)" if optional else word


def _show_value(value: object) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_show_value(v) for v in value) + "]"
    return str(value)


class _BadValue(ValueError):
    pass


def _coerce_typed(value: object, tp: Any) -> object:
    """Check a value that already has a type (from TOML or argparse) against the field type."""
    base, optional = _split_optional(tp)
    if value is None:
        if optional:
            return None
        raise _BadValue
    item = _list_item(base)
    if item is not None:
        if not isinstance(value, list | tuple):
            raise _BadValue
        return [_coerce_typed(v, item) for v in value]
    if base is bool:
        if isinstance(value, bool):
            return value
        raise _BadValue
    if base is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _BadValue
    if base is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            result = float(value)
            if math.isnan(result):
                raise _BadValue
            return result
        raise _BadValue
    if base is str:
        if isinstance(value, str):
            return value
        raise _BadValue
    raise TypeError(f"unsupported config type {tp!r}")


def _coerce_text(text: str, tp: Any) -> object:
    """Parse a value given as text (environment variable, string override) into the field type."""
    base, optional = _split_optional(tp)
    stripped = text.strip()
    if optional and stripped.lower() in _NONE:
        return None
    item = _list_item(base)
    if item is not None:  # comma-separated: MOWERD_X_Y="a, b"
        return [_coerce_text(part.strip(), item) for part in stripped.split(",")] if stripped else []
    if base is str:
        return text
    if base is bool:
        low = stripped.lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise _BadValue
    if base is int:
        try:
            return int(stripped, 0)
        except ValueError:
            raise _BadValue from None
    if base is float:
        try:
            result = float(stripped)
        except ValueError:
            raise _BadValue from None
        if math.isnan(result):
            raise _BadValue
        return result
    raise TypeError(f"unsupported config type {tp!r}")


# --------------------------------------------------------------------------- layers


def _read_toml(path: str) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a configuration file") from None
    except PermissionError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        # tomllib's message ends in "(at line L, column C)": one line naming the file and the line
        msg = str(exc).splitlines()[0] if str(exc) else "invalid TOML"
        raise ConfigError(f"{path}: TOML syntax error: {msg}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text: {exc.reason}") from exc


def _coerce_flag(raw: object, tp: Any) -> object:
    """A command-line value: text is parsed like an environment value (unless the field is text), the rest is typed."""
    if isinstance(raw, str) and _split_optional(tp)[0] is not str:
        return _coerce_text(raw, tp)
    return _coerce_typed(raw, tp)


def _set_value(
    values: dict[str, dict[str, object]], sources: dict[str, str], section: str, key: str, raw: Any, tp: Any,
    coerce: Callable[[Any, Any], object], *, where: str, source: str,
) -> None:
    """One layer's value for ``section.key``, coerced to the field's type; a bad one is an error naming ``where``."""
    try:
        values[section][key] = coerce(raw, tp)
    except _BadValue:
        raise ConfigError(f"{where}: expected {_describe(tp)}, got {_show_value(raw)}") from None
    sources[f"{section}.{key}"] = source


def _apply_file(
    data: Mapping[str, Any], path: str, values: dict[str, dict[str, object]], sources: dict[str, str],
    schema: type,
) -> None:
    sections = _sections(schema)
    for section, table in data.items():
        if section not in sections:
            if not isinstance(table, dict):
                raise ConfigError(
                    f"{path}: unknown top-level key '{section}' (settings go into sections: "
                    f"{', '.join('[' + s + ']' for s in sections)})"
                )
            raise ConfigError(f"{path}: unknown section [{section}] (known: {', '.join(sections)})")
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: '{section}' must be a section [{section}], got {_show_value(table)}")
        fields = _section_fields(sections[section])
        for key, raw in table.items():
            if key not in fields:
                raise ConfigError(
                    f"{path}: [{section}] unknown key '{key}' (known: {', '.join(fields)})"
                )
            _set_value(values, sources, section, key, raw, fields[key], _coerce_typed,
                       where=f"{path}: [{section}] {key}", source=path)


def _apply_environ(
    environ: Mapping[str, str], values: dict[str, dict[str, object]], sources: dict[str, str], schema: type
) -> None:
    sections = _sections(schema)
    for name in sorted(environ):
        if not name.startswith(ENV_PREFIX):
            continue
        rest = name[len(ENV_PREFIX) :].lower()
        # the longest matching section name wins (a "stop" and a later "stop_x" section stay apart)
        section = max((s for s in sections if rest.startswith(s + "_")), key=len, default=None)
        if section is None:
            continue  # e.g. MOWERD_DEVICE (the test marker): not a configuration variable
        key = rest[len(section) + 1 :]
        fields = _section_fields(sections[section])
        if key not in fields:
            raise ConfigError(
                f"environment {name}: [{section}] has no key '{key}' (known: {', '.join(fields)})"
            )
        _set_value(values, sources, section, key, environ[name], fields[key], _coerce_text,
                   where=f"environment {name}: [{section}] {key}", source=name)


def _apply_overrides(
    overrides: Mapping[str, object], values: dict[str, dict[str, object]], sources: dict[str, str], schema: type
) -> None:
    sections = _sections(schema)
    for dotted, raw in overrides.items():
        section, _, key = dotted.partition(".")
        if section not in sections:
            raise ConfigError(f"command line {dotted}: unknown section [{section}]")
        fields = _section_fields(sections[section])
        if key not in fields:
            raise ConfigError(f"command line {dotted}: [{section}] has no key '{key}'")
        _set_value(values, sources, section, key, raw, fields[key], _coerce_flag,
                   where=f"command line {dotted}", source=COMMAND_LINE)


def _build(values: dict[str, dict[str, object]], sources: dict[str, str], schema: type) -> Any:
    sections = _sections(schema)
    built: dict[str, object] = {}
    for section, cls in sections.items():
        try:
            built[section] = cls(**values[section])
        except (ValueError, ConfigError) as exc:  # a section's own __post_init__ validation
            where = sorted({sources.get(f"{section}.{k}", DEFAULT) for k in values[section]} - {DEFAULT})
            prefix = f"{', '.join(where)}: " if where else ""
            raise ConfigError(f"{prefix}[{section}] {exc}") from exc
    return schema(**built)


def load_layered(
    path: str | None = None,
    overrides: Mapping[str, object] | None = None,
    environ: Mapping[str, str] | None = None,
    *,
    default_path: str = DEFAULT_CONFIG_PATH,
    schema: type = Config,
) -> LoadedConfig:
    """Load the configuration with the provenance of every value.

    ``path`` must exist when given; without it ``default_path`` is read only if it
    exists.  ``environ`` defaults to ``os.environ``; ``overrides`` are keyed
    ``"section.field"`` (the command line's flags, the last layer).  ``schema`` is
    the root dataclass (one field per section dataclass); ``Config`` unless testing.
    """
    if environ is None:
        environ = os.environ
    values: dict[str, dict[str, object]] = {s: {} for s in _sections(schema)}
    sources: dict[str, str] = {}
    used_path: str | None = None
    if path is not None:
        used_path = str(path)
    elif Path(default_path).is_file():
        used_path = default_path
    if used_path is not None:
        _apply_file(_read_toml(used_path), used_path, values, sources, schema)
        log.debug("configuration file %s", used_path)
    _apply_environ(environ, values, sources, schema)
    if overrides:
        _apply_overrides(overrides, values, sources, schema)
    return LoadedConfig(config=_build(values, sources, schema), sources=sources, path=used_path)


def load_config(
    path: str | None = None,
    overrides: Mapping[str, object] | None = None,
    environ: Mapping[str, str] | None = None,
    *,
    default_path: str = DEFAULT_CONFIG_PATH,
) -> Config:
    """The effective configuration: defaults < TOML file < ``MOWERD_*`` environment < ``overrides``."""
    return load_layered(path, overrides, environ, default_path=default_path).config


def overrides_from_args(args: argparse.Namespace, mapping: Mapping[str, str] | None = None) -> dict[str, object]:
    """Turn the command line's flags into overrides: only flags the user gave (not ``None``) count."""
    result: dict[str, object] = {}
    for dest, dotted in (mapping or CLI_OVERRIDES).items():
        value = getattr(args, dest, None)
        if value is not None:
            result[dotted] = value
    return result


def apply_log_level(config: Config) -> None:
    """Set the root logger to ``service.log_level`` (file, environment or ``--log-level``, whichever won)."""
    logging.getLogger().setLevel(config.service.log_level.upper())


# --------------------------------------------------------------------------- config show / check


def format_config(loaded: LoadedConfig) -> str:
    """The effective configuration as TOML with ``# from ...`` per value.

    Unset optional values (``None``; TOML has no null) are written commented out,
    so the text is itself a valid configuration file giving the same values.
    """
    lines = [f"# mowerd effective configuration (file: {loaded.path or 'none'})"]
    for section, cls in _sections(type(loaded.config)).items():
        lines.append("")
        lines.append(f"[{section}]")
        obj = getattr(loaded.config, section)
        for key in _section_fields(cls):
            value = getattr(obj, key)
            origin = loaded.source_of(f"{section}.{key}")
            if value is None:
                lines.append(f"# {key} = (unset)  # from {origin}")
            else:
                lines.append(f"{key} = {_show_value(value)}  # from {origin}")
    return "\n".join(lines) + "\n"


def _check_names(config: Config, path: str) -> None:
    """Values that name a plug-in (the person detector) must name a known one: checked against the registry."""
    from perception.pedestrians import DETECTORS  # the registry only; no detector is imported

    name = config.pedestrians.detector.strip().lower()
    if name not in ("none", "") and name not in DETECTORS:
        known = ", ".join(sorted([*DETECTORS, "none"]))
        raise ConfigError(f"{path}: [pedestrians] detector: unknown detector {name!r} (known: {known})")


#: `config check` warns above this latency limit: at 1 m/s a second is a metre driven blind
LATENCY_WARN_MS = 1000.0
#: the command's way to the wheels beside the frame's latency: one retry period of the stop command (5 Hz)
#: and the controller's reaction, for the stopping distance `config check` compares with stop_distance_m
COMMAND_PATH_S = 0.2


def unsafe_settings(config: Config) -> list[str]:
    """Valid but unsafe values: one sentence each, naming the key (what `mowerd config check` warns about)."""
    warnings = []
    if config.pedestrians.detector.strip().lower() in ("none", ""):
        warnings.append('[pedestrians] detector = "none": no person detection, the mower does not stop for people')
    if config.service.max_latency_ms > LATENCY_WARN_MS:
        warnings.append(f"[service] max_latency_ms = {config.service.max_latency_ms:g}: above {LATENCY_WARN_MS:g} ms "
                        "the mower drives on a view that old before it stops")
    stop = config.stop
    reaction_s = config.service.max_latency_ms / 1000.0 + COMMAND_PATH_S
    needed = stop.stopping_distance_m(reaction_s)
    if needed is not None and stop.stop_distance_m < needed:
        warnings.append(
            f"[stop] stop_distance_m = {stop.stop_distance_m:g} is shorter than the stopping distance "
            f"{needed:.2f} m at speed_m_s = {stop.speed_m_s:g} (reaction {reaction_s:.2f} s, deceleration_m_s2 = "
            f"{stop.deceleration_m_s2:g})")
    return warnings


def main(args: argparse.Namespace) -> int:
    """``mowerd config show [--config FILE]`` and ``mowerd config check FILE``."""
    action = getattr(args, "config_command", "show")
    if action == "check":
        loaded = load_layered(args.file, environ={})
        _check_names(loaded.config, args.file)
        for warning in unsafe_settings(loaded.config):
            sys.stderr.write(f"mowerd config: warning: {args.file}: {warning}\n")
        sys.stdout.write(f"{args.file}: ok\n")
        return 0
    loaded = load_layered(getattr(args, "config", None), overrides=overrides_from_args(args))
    sys.stdout.write(format_config(loaded))
    return 0
