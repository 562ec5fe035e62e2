"""Scenario configurations: nested dicts of numbers, lists, strings and booleans.

A scenario declares its defaults; a user overrides any value by a dotted key
(`initial.omega = [0.1, 9, 0.1]`), from a TOML file or `--set key=value`. Every override is
checked against the default it replaces, and `ConfigError` (one line naming the key, the
value shortened and escaped, and what was expected) refuses:

- an unknown key (a key of the previous release with its new name), a value given
  for a table (`body = 1`) or a table for a value (`duration.x = 1`);
- a value of another type or shape than the default (a number for a list of 3, ...);
- a non-integer for an integer default (a Python `int`), a non-finite number, and any
  number beyond +-`MAX_NUMBER`;
- a string outside the scenario's `choices` for that key, or (without choices) longer than
  `MAX_TEXT` characters or holding non-printable characters;
- a number (or list entry) outside the scenario's `ranges` for that key;
- for a `matrix_keys` entry (n): anything but a number (n x n identity times it), a list of
  n numbers (the diagonal) or an n x n list of lists; `as_matrix(value, n, key)` gives the
  matrix. A range on a matrix key bounds its eigenvalues and asks the full form to be
  symmetric.
"""

from __future__ import annotations

import copy
import math
import sys

import numpy as np

from cvdrake.declarations import choice_values

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "ConfigError",
    "MAX_NUMBER",
    "MAX_TEXT",
    "brief",
    "first_line",
    "unknown_name",
    "flatten",
    "resolve_config",
    "check_declarations",
    "choice_values",
    "as_matrix",
    "parse_assignment",
    "load_toml",
    "to_toml",
]

MAX_NUMBER = 1e12
"""Largest magnitude of any number in a config (larger ones are refused, not rounded)."""
MAX_TEXT = 200
"""Longest free-text value (a string key without declared choices)."""


class ConfigError(ValueError):
    """A configuration value or key is wrong; the message names it."""


def brief(value, limit: int = 60) -> str:
    """`value` as one printable line of at most `limit` characters: control characters
    (terminal escapes, newlines) escaped, the tail cut to '...' when too long."""
    text = value if isinstance(value, str) else _format_value(value, limit)
    escaped = "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii")
                      for c in text[: 4 * limit])
    if len(text) > 4 * limit or len(escaped) > limit:
        escaped = escaped[: max(limit - 3, 1)] + "..."
    return escaped


def first_line(err: BaseException, limit: int = 300) -> str:
    """The first non-blank line of an error's message as `brief` text of at most `limit`
    characters (the error's type name for an empty message)."""
    lines = [line for line in str(err).strip().splitlines() if line.strip()]
    return brief(lines[0].strip(), limit) if lines else type(err).__name__


def unknown_name(kind: str, name, known, where: str) -> ConfigError:
    """The one-line error (at most ~200 characters) for a `name` that is not among the
    `known` ones of its `kind` ("config key", "scenario", ...): the closest matches and
    `where` the whole list is, e.g. "unknown scenario 'dmeo'; did you mean 'demo'? (the
    full list: cvdrake list)"."""
    import difflib

    text = str(name)
    known = sorted(str(k) for k in known)
    close = difflib.get_close_matches(text, known, n=3, cutoff=0.6)
    if not close and "." in text:  # a misspelt last part of a dotted key
        head, _, tail = text.rpartition(".")
        close = [k for k in difflib.get_close_matches(
            tail, [k.rpartition(".")[2] for k in known if k.startswith(head + ".")], n=3,
            cutoff=0.5)]
        close = [f"{head}.{k}" for k in close]
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return ConfigError(f"unknown {kind} '{brief(text, 50)}'{hint} (the full list: {where})")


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


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _shape(value):
    """Type-and-shape signature: 'number', 'bool', 'str', or a tuple of list lengths."""
    if isinstance(value, bool):
        return "bool"
    if _is_number(value):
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


def _leaves(value):
    if isinstance(value, (list, tuple)):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


def _check_number(key: str, v):
    """Finite, within +-MAX_NUMBER (a huge int is refused before any float conversion)."""
    if isinstance(v, int):
        if abs(v) > MAX_NUMBER:
            raise ConfigError(f"config key '{key}': {brief(v)} is out of range (numbers "
                              f"must lie within +-{MAX_NUMBER:g})")
    elif not math.isfinite(v):
        raise ConfigError(f"config key '{key}': value {v} is not finite")
    elif abs(v) > MAX_NUMBER:
        raise ConfigError(f"config key '{key}': {brief(v)} is out of range (numbers must "
                          f"lie within +-{MAX_NUMBER:g})")


def _check_leaves(key: str, value):
    for v in _leaves(value):
        if _is_number(v):
            _check_number(key, v)


def _check_integers(key: str, value, default):
    """Where the default is an int (not bool), the value must be an integer too."""
    if isinstance(default, (list, tuple)):
        for v, d in zip(value, default):
            _check_integers(key, v, d)
    elif isinstance(default, int) and not isinstance(default, bool) and not isinstance(value, int):
        raise ConfigError(f"config key '{key}': expected an integer like {default}, got "
                          f"{brief(value)}")


def _check_value(key: str, value, default):
    _check_leaves(key, value)
    if _shape(value) != _shape(default):
        raise ConfigError(
            f"config key '{key}': expected {_shape_repr(_shape(default))} like "
            f"{brief(default)}, got {brief(value)}"
        )
    _check_integers(key, value, default)


def _check_text(key: str, value: str, choices):
    choices = choice_values(choices)
    if choices is not None:
        if value not in choices:
            raise ConfigError(f"config key '{key}': '{brief(value)}' is not one of "
                              f"{', '.join(map(repr, choices))}")
        return
    if len(value) > MAX_TEXT or not value.isprintable():
        raise ConfigError(f"config key '{key}': '{brief(value)}' is not a name (at most "
                          f"{MAX_TEXT} printable characters)")


def _check_range(key: str, value, bounds):
    low, high = bounds
    for v in _leaves(value):
        if _is_number(v) and not (low <= v <= high):
            raise ConfigError(f"config key '{key}': {brief(v)} is outside its range "
                              f"[{low:g}, {high:g}]")


def as_matrix(value, n: int, key: str = "value") -> np.ndarray:
    """The n x n float matrix of a matrix key: a number is that times the identity, a list
    of n numbers the diagonal, an n x n list of lists the matrix itself (ConfigError
    naming `key` for any other shape)."""
    if _is_number(value):
        _check_number(key, value)
        return float(value) * np.eye(n)
    if isinstance(value, (list, tuple)) and len(value) == n:
        if all(_is_number(v) for v in value):
            _check_leaves(key, value)
            return np.diag([float(v) for v in value])
        if all(isinstance(row, (list, tuple)) and len(row) == n and
               all(_is_number(v) for v in row) for row in value):
            _check_leaves(key, value)
            return np.array([[float(v) for v in row] for row in value])
    raise ConfigError(f"config key '{key}': expected a number, a list of {n} numbers (the "
                      f"diagonal) or a {n} x {n} list of lists, got {brief(value)}")


def _check_matrix(key: str, value, n: int, bounds):
    matrix = as_matrix(value, n, key)
    if bounds is None:
        return
    if not np.allclose(matrix, matrix.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(matrix).max())):
        raise ConfigError(f"config key '{key}': the matrix {brief(value)} is not symmetric")
    low, high = bounds
    eig = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
    if eig.min() < low or eig.max() > high:
        raise ConfigError(f"config key '{key}': eigenvalues {brief([float(e) for e in eig])} "
                          f"are outside its range [{low:g}, {high:g}]")


def _override_items(overrides: dict, prefix: str = ""):
    """(dotted key, value) for every leaf of `overrides` (nested or dotted keys), in order."""
    for key, value in overrides.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _override_items(value, path + ".")
        else:
            yield path, value


def _check_key(key: str, valid: dict, tables: set, renamed: dict):
    if key in valid:
        return
    if renamed.get(key) in valid:
        raise ConfigError(f"config key '{key}' was renamed to '{renamed[key]}'")
    parts = key.split(".")
    for i in range(1, len(parts)):
        head = ".".join(parts[:i])
        if head in valid:
            raise ConfigError(f"config key '{brief(key)}': '{head}' is a value, not a table")
    if key in tables:
        inside = sorted(k for k in valid if k.startswith(key + "."))
        raise ConfigError(f"config key '{key}' is a table, not a value; its keys: "
                          f"{', '.join(inside)}")
    raise unknown_name("config key", key, valid, "--print-config")


def _tables(defaults: dict, prefix: str = "") -> set:
    out = set()
    for key, value in defaults.items():
        if isinstance(value, dict):
            out.add(prefix + key)
            out |= _tables(value, prefix + key + ".")
    return out


def _check_one(key, value, default, choices, ranges, matrix_keys):
    if key in matrix_keys:
        _check_matrix(key, value, matrix_keys[key], ranges.get(key))
        return
    _check_value(key, value, default)
    if isinstance(value, str):
        _check_text(key, value, choices.get(key))
    if key in ranges:
        _check_range(key, value, ranges[key])


def plain_copy(value):
    """A deep copy of a config (tables, lists and scalars; anything else as
    `copy.deepcopy` copies it), much faster than `copy.deepcopy` on such data."""
    if isinstance(value, dict):
        return {k: plain_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain_copy(v) for v in value]
    if value is None or isinstance(value, (str, bool, int, float)):
        return value
    return copy.deepcopy(value)


def resolve_config(defaults: dict, overrides: dict | None = None,
                   choices: dict | None = None, *, ranges: dict | None = None,
                   matrix_keys: dict | None = None, renamed: dict | None = None) -> dict:
    """Defaults with `overrides` applied (nested or dotted keys), validated as the module
    doc says. `choices` maps dotted keys of string values to their allowed values (or a
    function returning them, `choice_values`), `ranges` dotted keys to inclusive (low,
    high) bounds, `matrix_keys` dotted keys to n, `renamed` old keys to their new names
    (an old key is refused with its new name)."""
    choices, ranges, matrix_keys = choices or {}, ranges or {}, matrix_keys or {}
    config = plain_copy(defaults)
    valid = flatten(defaults)
    tables = _tables(defaults)
    if not isinstance(overrides or {}, dict):
        raise ConfigError(f"config overrides must be a table, got {brief(overrides)}")
    for key, value in _override_items(overrides or {}):
        key = str(key)
        _check_key(key, valid, tables, renamed or {})
        value = _coerce_numbers(value, valid[key], key in matrix_keys)
        _check_one(key, value, valid[key], choices, ranges, matrix_keys)
        _set_path(config, key, value)
    return config


def check_declarations(name: str, defaults: dict, choices: dict, ranges: dict,
                       matrix_keys: dict):
    """ValueError unless every declared key is a value of `defaults` and the defaults pass
    their own choices, ranges and matrix shapes (a scenario's declarations agree)."""
    valid = flatten(defaults)
    for what, keys in (("choices", choices), ("ranges", ranges), ("matrix_keys", matrix_keys)):
        for key in keys:
            if key not in valid:
                raise ValueError(f"scenario {name!r}: {what} names '{key}', which is not a "
                                 f"config value")
    for key, (low, high) in ranges.items():
        if not low <= high:
            raise ValueError(f"scenario {name!r}: range of '{key}' is empty: ({low}, {high})")
    for key, n in matrix_keys.items():
        if not (isinstance(n, int) and n > 0):
            raise ValueError(f"scenario {name!r}: matrix_keys['{key}'] must be a positive int")
    try:
        for key in set(choices) | set(ranges) | set(matrix_keys):
            _check_one(key, valid[key], valid[key], choices, ranges, matrix_keys)
    except ConfigError as err:
        raise ValueError(f"scenario {name!r}: its defaults fail its declarations: {err}") from None


def _set_path(config: dict, key: str, value):
    parts = key.split(".")
    node = config
    for part in parts[:-1]:
        node = node[part]
    node[parts[-1]] = value


def _coerce_numbers(value, default, matrix: bool = False):
    """Integers where the default is a float (or list of floats, or a matrix key) become
    floats, integral floats where the default is an int become ints; a number where the
    default is a string (a name such as "6.23" read by TOML as a number) becomes that
    string. Out-of-range numbers are left for the checks to refuse."""
    if isinstance(value, list):
        if matrix:
            return [_coerce_numbers(v, 0.0, True) for v in value]
        if isinstance(default, list) and len(value) == len(default):
            return [_coerce_numbers(v, d) for v, d in zip(value, default)]
        return value
    if not _is_number(value):
        return value
    if isinstance(value, int) and abs(value) > MAX_NUMBER:
        return value
    if isinstance(value, float) and not (math.isfinite(value) and abs(value) <= MAX_NUMBER):
        return value
    if matrix or isinstance(default, float):
        return float(value)
    if isinstance(default, int) and not isinstance(default, bool):
        return int(value) if isinstance(value, float) and value.is_integer() else value
    if isinstance(default, str):
        return f"{value:g}" if isinstance(value, float) else str(value)  # --set law=6.23
    return value


def parse_assignment(text: str) -> tuple[str, object]:
    """`'a.b=[1, 2]'` -> `('a.b', [1, 2])`; values are TOML, bare words are strings."""
    if "=" not in text:
        raise ConfigError(f"--set expects key=value, got '{brief(text)}'")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ConfigError(f"--set expects key=value, got '{brief(text)}'")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, ValueError, RecursionError, KeyError):
        if raw and all(c.isalnum() or c in "-_." for c in raw):
            value = raw
        else:
            raise ConfigError(f"--set {brief(key)}: cannot read value '{brief(raw)}' "
                              f"(use TOML syntax)") from None
    return key, value


def load_toml(path: str) -> dict:
    """Read a TOML config file; ConfigError if missing, unreadable or malformed."""
    shown = brief(str(path))
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file '{shown}' not found") from None
    except IsADirectoryError:
        raise ConfigError(f"config file '{shown}' is a directory") from None
    except OSError as err:
        raise ConfigError(f"config file '{shown}': {err.strerror or err}") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file '{shown}': {brief(str(err), 120)}") from None
    except (ValueError, RecursionError) as err:  # undecodable bytes, giant integers, nesting
        raise ConfigError(f"config file '{shown}': not readable as TOML "
                          f"({type(err).__name__})") from None


def _format_value(value, limit: int | None = None) -> str:
    """TOML text of a value (with `limit`, stop once the text is past 4 * limit characters:
    enough for `brief`, cheap for a 10^5-entry list or a 400-digit integer)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        body = value if limit is None else value[: 4 * limit]
        return '"' + "".join(_toml_char(c) for c in body) + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        if limit is not None and value.bit_length() > 13 * limit:
            return f"<integer of about {int(value.bit_length() * 0.30103)} digits>"
        return str(value)
    if isinstance(value, (list, tuple)):
        parts, size = [], 0
        for v in value:
            parts.append(_format_value(v, limit))
            size += len(parts[-1]) + 2
            if limit is not None and size > 4 * limit:
                parts.append("...")
                break
        return "[" + ", ".join(parts) + "]"
    text = str(value)
    return text if limit is None else text[: 4 * limit]


def _toml_char(c: str) -> str:
    if c == "\\":
        return "\\\\"
    if c == '"':
        return '\\"'
    if not c.isprintable():
        return f"\\u{ord(c):04x}" if ord(c) <= 0xFFFF else f"\\U{ord(c):08x}"
    return c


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
