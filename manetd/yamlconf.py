"""YAML -> frozen dataclasses, with errors that name the file, the key and the fix.

One loader for every configuration file of the project (robot configuration,
scenario, map). A dataclass field may carry range limits in its metadata::

    gain: float = field(default=1.0, metadata={"gt": 0.0, "doc": "1/s"})

Supported field types: ``int``, ``float``, ``bool``, ``str``, ``Enum`` subclasses
(by name, case-insensitive, or by value), ``Literal[...]``, ``X | None``,
``tuple[X, ...]``, fixed ``tuple[X, Y]``, ``dict[str, X]`` and nested dataclasses.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is wrong. ``str()`` names file, key, problem and fix."""

    def __init__(self, source: str, key: str, problem: str, fix: str = "") -> None:
        self.source = source
        self.key = key or "<top>"
        self.problem = problem
        self.fix = fix
        msg = f"{source}: {self.key}: {problem}"
        if fix:
            msg += f" (fix: {fix})"
        super().__init__(msg)


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file; a syntax error or a missing file becomes a :class:`ConfigError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(p), "", f"cannot read file: {exc.strerror}", "check the path") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(str(p), "", f"not valid YAML{where}", "fix the syntax") from exc


def load_file(cls: type[T], path: str | Path) -> T:
    """Read ``path`` and build ``cls`` from it."""
    return build(cls, read_yaml(path), str(path))


def build(cls: type[T], data: Any, source: str, key: str = "") -> T:
    """Build dataclass ``cls`` from plain data (as YAML gives it)."""
    return typing.cast(T, _convert(cls, data, source, key))


def _join(key: str, sub: str | int) -> str:
    if isinstance(sub, int):
        return f"{key}[{sub}]"
    return f"{key}.{sub}" if key else sub


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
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
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(source, key, f"{value!r} is not one of {list(args)}",
                              f"use one of {', '.join(map(str, args))}")
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _convert_dataclass(tp, value, source, key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        names = {m.name.lower(): m for m in tp}
        if isinstance(value, str) and value.lower() in names:
            return names[value.lower()]
        for m in tp:
            if m.value == value:
                return m
        raise ConfigError(source, key, f"{value!r} is not a valid {tp.__name__}",
                          f"use one of {', '.join(m.name.lower() for m in tp)}")
    if origin is tuple or origin is list:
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
    if origin is dict or origin is Mapping:
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"expected a mapping, got {type(value).__name__}",
                              "write 'name: value' pairs")
        kt, vt = args if args else (Any, Any)
        return {_convert(kt, k, source, key): _convert(vt, v, source, _join(key, str(k)))
                for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false, got {value!r}", "write true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer, got {value!r}", "write a whole number")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(source, key, f"expected a number, got {value!r}", "write a number, e.g. 0.5")
        f = float(value)
        if not math.isfinite(f):
            raise ConfigError(source, key, f"expected a finite number, got {value!r}",
                              "write a finite number (not nan or inf)")
        return f
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected a string, got {value!r}", "write quoted text")
        return value
    raise ConfigError(source, key, f"unsupported field type {_type_name(tp)}")


def _check_range(meta: Mapping[str, Any], value: Any, source: str, key: str) -> None:
    if value is None or not isinstance(value, int | float) or isinstance(value, bool):
        return
    unit = f" {meta['unit']}" if "unit" in meta else ""
    if "gt" in meta and not value > meta["gt"]:
        raise ConfigError(source, key, f"must be > {meta['gt']}{unit}, got {value}",
                          f"set a value above {meta['gt']}")
    if "ge" in meta and not value >= meta["ge"]:
        raise ConfigError(source, key, f"must be >= {meta['ge']}{unit}, got {value}",
                          f"set a value of at least {meta['ge']}")
    if "le" in meta and not value <= meta["le"]:
        raise ConfigError(source, key, f"must be <= {meta['le']}{unit}, got {value}",
                          f"set a value of at most {meta['le']}")
    if "lt" in meta and not value < meta["lt"]:
        raise ConfigError(source, key, f"must be < {meta['lt']}{unit}, got {value}",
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
        close = [n for n in fields if n.startswith(str(k)[:3])]
        hint = f"did you mean {close[0]!r}?" if close else f"known keys: {', '.join(fields)}"
        raise ConfigError(source, _join(key, str(k)), "unknown key", hint)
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
