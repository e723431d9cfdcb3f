"""YAML -> frozen dataclasses, with errors that name the file, the key and the fix.

One loader for every configuration file of the project (robot configuration,
scenario, map). A dataclass field may carry range limits in its metadata::

    gain: float = field(default=1.0, metadata={"gt": 0.0, "doc": "1/s"})

A key that was removed stays named in the dataclass's ``REMOVED_KEYS`` (a
``ClassVar`` mapping the old key to what to write instead): a file that still sets it
is refused with that advice rather than "unknown key".

Supported field types: ``int``, ``float``, ``bool``, ``str``, ``Enum`` subclasses
(by name, case-insensitive, or by value), ``Literal[...]``, ``X | None``,
``tuple[X, ...]``, fixed ``tuple[X, Y]``, ``dict[str, X]`` and nested dataclasses.

Files are parsed by :mod:`manetd.yamlstrict` (YAML 1.2 numbers and booleans,
duplicate keys refused, bounded nesting and alias expansion) and are at most
:data:`MAX_FILE_BYTES` long; an error message quotes a value in bounded length.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import os
import stat
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from manetd.yamlstrict import DuplicateKey, LimitExceeded, load_text, quote

T = TypeVar("T")

MAX_FILE_BYTES = 1 << 20
"""Largest configuration, scenario or map file read (bytes; pyyaml parses ~0.1-1 MB/s)."""
MAX_KEY_CHARS = 120
"""Longest key path an error message names (characters)."""
MAX_TEXT_CHARS = 400
"""Longest problem or fix an error message says (characters; the rest is cut)."""


class ConfigError(ValueError):
    """A configuration value is wrong. ``str()`` names file, key, problem and fix."""

    def __init__(self, source: str, key: str, problem: str, fix: str = "") -> None:
        self.source = source
        self.key = _cut(key, MAX_KEY_CHARS) or "<top>"
        self.problem = _cut(problem, MAX_TEXT_CHARS)
        self.fix = _cut(fix, MAX_TEXT_CHARS)
        msg = f"{source}: {self.key}: {self.problem}"
        if fix:
            msg += f" (fix: {self.fix})"
        super().__init__(msg)


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[:limit] + "..."


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file (:func:`manetd.yamlstrict.load_text`); a missing, unreadable,
    oversized or non-UTF-8 file, a syntax error and a document past the parser's
    bounds all become a :class:`ConfigError`."""
    p = Path(path)
    src = str(p)
    try:
        # non-blocking: opening a FIFO must not wait for a writer (refused below)
        with os.fdopen(os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC), "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise ConfigError(src, "", "cannot read file: not a regular file",
                                  "name a YAML file")
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(src, "", f"cannot read file: {exc.strerror}", "check the path") from exc
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(src, "", f"file larger than {MAX_FILE_BYTES} bytes", "check the path")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(src, "", f"not UTF-8 text (byte {exc.start})", "save the file as UTF-8") from exc
    return parse_yaml(text, src)


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML ``text`` (named ``source`` in errors) with
    :func:`manetd.yamlstrict.load_text`; returns the data or raises :class:`ConfigError`."""
    try:
        return load_text(text)
    except DuplicateKey as exc:
        raise ConfigError(source, exc.key_path, f"given twice{_where(exc.problem_mark)}, first"
                          f"{_where(exc.context_mark)}", "give each key once") from exc
    except LimitExceeded as exc:
        raise ConfigError(source, exc.key_path, f"{exc.problem}{_where(exc.problem_mark)}",
                          exc.fix) from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None)
        what = f": {problem[:200]}" if isinstance(problem, str) else ""
        raise ConfigError(source, "", f"not valid YAML{_where(mark)}{what}", "fix the syntax") from exc


def _where(mark: yaml.Mark | None) -> str:
    return f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""


def load_file(cls: type[T], path: str | Path) -> T:
    """Read ``path`` and build ``cls`` from it."""
    return build(cls, read_yaml(path), str(path))


def build(cls: type[T], data: Any, source: str, key: str = "") -> T:
    """Build dataclass ``cls`` from plain data (as YAML gives it)."""
    return typing.cast(T, _convert(cls, data, source, key))


def check_field(cls: type, name: str, value: Any, source: str, key: str) -> Any:
    """``value`` converted and range-checked as field ``name`` of dataclass ``cls``
    is in a file, for an override from elsewhere (a command-line flag); errors name
    ``key`` (the flag)."""
    meta = next(f.metadata for f in dataclasses.fields(cls) if f.name == name)
    v = _convert(typing.get_type_hints(cls)[name], value, source, key)
    _check_range(meta, v, source, key)
    return v


def _join(key: str, sub: str | int) -> str:
    if isinstance(sub, int):
        return f"{key}[{sub}]"
    sub = _cut(sub, MAX_KEY_CHARS)
    return f"{key}.{sub}" if key else sub


def _key_name(k: object) -> str:
    """A mapping key as a key path names it."""
    return k if isinstance(k, str) else quote(k)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        return _convert_union(args, value, source, key)
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(source, key, f"{quote(value)} is not one of {list(args)}",
                              f"use one of {', '.join(map(str, args))}")
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _convert_dataclass(tp, value, source, key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return _convert_enum(tp, value, source, key)
    if origin is tuple or origin is list:
        return _convert_sequence(origin, args, value, source, key)
    if origin is dict or origin is Mapping:
        return _convert_mapping(args, value, source, key)
    return _convert_scalar(tp, value, source, key)


def _convert_union(args: tuple[Any, ...], value: Any, source: str, key: str) -> Any:
    """``X | Y | None``: the first member type ``value`` converts to; None if allowed."""
    if value is None and type(None) in args:
        return None
    rest = [a for a in args if a is not type(None)]
    errors = []
    for a in rest:
        try:
            return _convert(a, value, source, key)
        except ConfigError as exc:
            errors.append(exc.problem)
    raise ConfigError(source, key, "; ".join(errors))


def _convert_enum(tp: type[enum.Enum], value: Any, source: str, key: str) -> Any:
    """An ``Enum`` member by name (any case) or by value."""
    names = {m.name.lower(): m for m in tp}
    if isinstance(value, str) and value.lower() in names:
        return names[value.lower()]
    for m in tp:
        if m.value == value:
            return m
    raise ConfigError(source, key, f"{quote(value)} is not a valid {tp.__name__}",
                      f"use one of {', '.join(m.name.lower() for m in tp)}")


def _convert_sequence(origin: Any, args: tuple[Any, ...], value: Any, source: str, key: str) -> Any:
    """A ``tuple[X, ...]``, ``tuple[X, Y]`` or ``list[X]`` (as a tuple)."""
    if not isinstance(value, list | tuple):
        raise ConfigError(source, key, f"expected a list, got {type(value).__name__}",
                          "write a YAML list: [a, b] or one '- item' per line")
    if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
        if len(value) != len(args):
            raise ConfigError(source, key, f"expected {len(args)} items, got {len(value)}",
                              f"give exactly {len(args)} items")
        return tuple(_convert(a, v, source, _join(key, i)) for i, (a, v) in
                     enumerate(zip(args, value, strict=True)))
    item = args[0] if args else Any
    return tuple(_convert(item, v, source, _join(key, i)) for i, v in enumerate(value))


def _convert_mapping(args: tuple[Any, ...], value: Any, source: str, key: str) -> Any:
    """A ``dict[K, V]`` or ``Mapping[K, V]``."""
    if not isinstance(value, dict):
        raise ConfigError(source, key, f"expected a mapping, got {type(value).__name__}",
                          "write 'name: value' pairs")
    kt, vt = args if args else (Any, Any)
    return {_convert(kt, k, source, key): _convert(vt, v, source, _join(key, _key_name(k)))
            for k, v in value.items()}


def _convert_scalar(tp: Any, value: Any, source: str, key: str) -> Any:
    """A ``bool``, ``int``, finite ``float`` or ``str``; any other type is unsupported."""
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false, got {quote(value)}",
                              "write true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer, got {quote(value)}", "write a whole number")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(source, key, f"expected a number, got {quote(value)}",
                              "write a number, e.g. 0.5")
        try:
            f = float(value)
        except OverflowError:
            f = math.inf
        if not math.isfinite(f):
            raise ConfigError(source, key, f"expected a finite number, got {quote(value)}",
                              "write a finite number (not nan or inf)")
        return f
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected a string, got {quote(value)}", "write quoted text")
        return value
    raise ConfigError(source, key, f"unsupported field type {_type_name(tp)}")


def _check_range(meta: Mapping[str, Any], value: Any, source: str, key: str) -> None:
    if value is None or not isinstance(value, int | float) or isinstance(value, bool):
        return
    unit = f" {meta['unit']}" if "unit" in meta else ""
    got = quote(value)
    if "gt" in meta and not value > meta["gt"]:
        raise ConfigError(source, key, f"must be > {meta['gt']}{unit}, got {got}",
                          f"set a value above {meta['gt']}")
    if "ge" in meta and not value >= meta["ge"]:
        raise ConfigError(source, key, f"must be >= {meta['ge']}{unit}, got {got}",
                          f"set a value of at least {meta['ge']}")
    if "le" in meta and not value <= meta["le"]:
        raise ConfigError(source, key, f"must be <= {meta['le']}{unit}, got {got}",
                          f"set a value of at most {meta['le']}")
    if "lt" in meta and not value < meta["lt"]:
        raise ConfigError(source, key, f"must be < {meta['lt']}{unit}, got {got}",
                          f"set a value below {meta['lt']}")


def _convert_dataclass(cls: type, value: Any, source: str, key: str) -> Any:
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise ConfigError(source, key, f"expected a mapping, got {type(value).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in value if k not in fields]
    if unknown:
        k = unknown[0]
        removed: Mapping[str, str] = getattr(cls, "REMOVED_KEYS", {})
        if isinstance(k, str) and k in removed:
            raise ConfigError(source, _join(key, k), "this key was removed", removed[k])
        close = [n for n in fields if n.startswith(_key_name(k)[:3])]
        hint = f"did you mean {close[0]!r}?" if close else f"known keys: {', '.join(fields)}"
        raise ConfigError(source, _join(key, _key_name(k)), "unknown key", hint)
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        sub = _join(key, name)
        if name not in value:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(source, sub, "missing required key", f"add '{name}:'")
            continue
        v = _convert(hints[name], value[name], source, sub)
        _check_range(f.metadata, v, source, sub)
        kwargs[name] = v
    try:
        obj = cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(source, key, str(exc)) from exc
    check = getattr(obj, "validate", None)
    if callable(check):
        try:
            check()
        except ConfigError as exc:
            raise ConfigError(source, _join(key, exc.key) if exc.key != "<top>" else key,
                              exc.problem, exc.fix) from exc
    return obj
