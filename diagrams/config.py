"""Scenario configurations: nested dicts of numbers, lists, strings and booleans.

A scenario declares its defaults; a user overrides any value by a dotted key
(`initial.omega = [0.1, 9, 0.1]`), from a TOML file or `--set key=value`. An override with
an unknown key, or a value of another type or shape than the default, raises `ConfigError`
with a one-line message naming the key (and the valid keys).
"""

from __future__ import annotations

import copy
import math
import sys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "ConfigError",
    "flatten",
    "resolve_config",
    "parse_assignment",
    "load_toml",
    "to_toml",
]


class ConfigError(ValueError):
    """A configuration value or key is wrong; the message names it."""


def flatten(config: dict, prefix: str = "") -> dict:
    """`{"a": {"b": 1}}` -> `{"a.b": 1}` (lists are values, not tables)."""
    out = {}
    for key, value in config.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, path + "."))
        else:
            out[path] = value
    return out


def _shape(value):
    """Type-and-shape signature: 'number', 'bool', 'str', or a tuple of list lengths."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "str"
    if isinstance(value, (list, tuple)):
        inner = {_shape_repr(_shape(v)) for v in value}
        return ("list", len(value), tuple(sorted(inner)))
    return type(value).__name__


def _shape_repr(shape) -> str:
    if isinstance(shape, tuple):
        inner = ", ".join(shape[2]) or "-"
        return f"list of {shape[1]} ({inner})"
    return shape


def _check_value(key: str, value, default):
    if _shape(value) != _shape(default):
        raise ConfigError(
            f"config key '{key}': expected {_shape_repr(_shape(default))} like "
            f"{_format_value(default)}, got {_format_value(value)}"
        )
    for v in _leaves(value):
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"config key '{key}': value {v} is not finite")


def _leaves(value):
    if isinstance(value, (list, tuple)):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


def _set_path(config: dict, key: str, value):
    parts = key.split(".")
    node = config
    for part in parts[:-1]:
        node = node[part]
    node[parts[-1]] = value


def resolve_config(defaults: dict, overrides: dict | None = None,
                   choices: dict | None = None) -> dict:
    """Defaults with `overrides` applied (nested or dotted keys), validated.

    `choices` maps dotted keys of string values to their allowed values.
    """
    config = copy.deepcopy(defaults)
    valid = flatten(defaults)
    for key, value in flatten(_dotted_to_nested(overrides or {})).items():
        if key not in valid:
            raise ConfigError(
                f"unknown config key '{key}'; valid keys: {', '.join(sorted(valid))}"
            )
        value = _coerce_numbers(value, valid[key])
        _check_value(key, value, valid[key])
        if choices and key in choices and value not in choices[key]:
            raise ConfigError(
                f"config key '{key}': {value!r} is not one of {', '.join(map(repr, choices[key]))}"
            )
        _set_path(config, key, value)
    return config


def _coerce_numbers(value, default):
    """Integers where the default is a float (or list of floats) become floats; a number
    where the default is a string (a name such as "6.23" read by TOML as a number) becomes
    that string."""
    if isinstance(value, list) and isinstance(default, list) and len(value) == len(default):
        return [_coerce_numbers(v, d) for v, d in zip(value, default)]
    if isinstance(value, int) and not isinstance(value, bool) and isinstance(default, float):
        return float(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and isinstance(default, str):
        return f"{value:g}" if isinstance(value, float) else str(value)  # --set law=6.23
    return value


def _dotted_to_nested(overrides: dict) -> dict:
    nested: dict = {}
    for key, value in overrides.items():
        if isinstance(value, dict):
            value = _dotted_to_nested(value)
        parts = str(key).split(".")
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"config key '{key}': '{part}' is a value, not a table")
        if isinstance(value, dict) and isinstance(node.get(parts[-1]), dict):
            node[parts[-1]].update(value)
        else:
            node[parts[-1]] = value
    return nested


def parse_assignment(text: str) -> tuple[str, object]:
    """`'a.b=[1, 2]'` -> `('a.b', [1, 2])`; values are TOML, bare words are strings."""
    if "=" not in text:
        raise ConfigError(f"--set expects key=value, got '{text}'")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ConfigError(f"--set expects key=value, got '{text}'")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        if raw and all(c.isalnum() or c in "-_." for c in raw):
            value = raw
        else:
            raise ConfigError(f"--set {key}: cannot read value '{raw}' (use TOML syntax)") from None
    return key, value


def load_toml(path: str) -> dict:
    """Read a TOML config file; ConfigError if missing or malformed."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file '{path}' not found") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file '{path}': {err}") from None


def _format_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    return str(value)


def to_toml(config: dict) -> str:
    """TOML text of a config (values first, then tables, recursively)."""
    lines: list[str] = []

    def emit(table: dict, prefix: str):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        tables = {k: v for k, v in table.items() if isinstance(v, dict)}
        if prefix and scalars:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_format_value(v)}")
        if scalars:
            lines.append("")
        for k, v in tables.items():
            emit(v, f"{prefix}.{k}" if prefix else k)

    emit(config, "")
    return "\n".join(lines).rstrip() + "\n"
