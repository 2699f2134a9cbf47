"""Strict YAML → frozen dataclass loading: every error names the file, the line, the key and why.

The schema is the dataclass itself. Field metadata adds range checks:

* ``gt`` / ``ge`` / ``lt`` / ``le``: numeric bounds (applied to every element of a tuple);
* ``choices``: the allowed strings.

A dataclass may define ``validate(self) -> None`` for checks across fields; it raises
:class:`Invalid` with the offending key (relative to the dataclass) and the reason.
Unknown keys, missing keys, duplicate keys, wrong types, booleans where numbers are
expected and NaN or infinite numbers are all errors: a vehicle config has no silent defaults
except those a field declares explicitly.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from autopilot.errors import ConfigError

T = TypeVar("T")


class Invalid(Exception):  # noqa: N818 - a signal caught by the loader, not an error class
    """Raised by a dataclass's ``validate`` to reject a value; ``key`` is relative to it."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(reason)
        self.key = key
        self.reason = reason


def _node_lines(node: yaml.Node, path: tuple[str, ...], lines: dict[tuple[str, ...], int]) -> None:
    """Record the line of every key; reject duplicate keys, which PyYAML would silently merge."""
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            key = str(key_node.value)
            if key in seen:
                raise ConfigError(
                    "", ".".join((*path, key)), "duplicate key", key_node.start_mark.line + 1
                )
            seen.add(key)
            lines[(*path, key)] = key_node.start_mark.line + 1
            _node_lines(value_node, (*path, key), lines)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            _node_lines(item, (*path, str(index)), lines)


_BOUNDS: tuple[tuple[str, Callable[[float, float], bool], str], ...] = (
    ("gt", operator.gt, "greater than"),
    ("ge", operator.ge, "at least"),
    ("lt", operator.lt, "less than"),
    ("le", operator.le, "at most"),
)


class _Builder:
    def __init__(self, file: str, lines: dict[tuple[str, ...], int]) -> None:
        self.file = file
        self.lines = lines

    def fail(self, path: tuple[str, ...], reason: str) -> ConfigError:
        line = None
        for cut in range(len(path), -1, -1):
            if path[:cut] in self.lines:
                line = self.lines[path[:cut]]
                break
        return ConfigError(self.file, ".".join(path), reason, line)

    def build(self, tp: Any, value: Any, path: tuple[str, ...], meta: Mapping[str, Any]) -> Any:
        origin = typing.get_origin(tp)
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            return self.build_dataclass(tp, value, path)
        if origin in (types.UnionType, typing.Union):
            args = typing.get_args(tp)
            if value is None and type(None) in args:
                return None
            inner = [a for a in args if a is not type(None)]
            if len(inner) != 1:
                raise TypeError(f"unsupported union {tp}")
            return self.build(inner[0], value, path, meta)
        if origin is tuple:
            args = typing.get_args(tp)
            if not isinstance(value, list):
                raise self.fail(path, f"expected a list, got {_describe(value)}")
            if len(args) == 2 and args[1] is Ellipsis:
                item_types = [args[0]] * len(value)
                if not value and not meta.get("allow_empty", False):
                    raise self.fail(path, "must not be empty")
            else:
                item_types = list(args)
                if len(value) != len(args):
                    raise self.fail(path, f"expected {len(args)} entries, got {len(value)}")
            return tuple(
                self.build(t, v, (*path, str(i)), meta)
                for i, (t, v) in enumerate(zip(item_types, value, strict=True))
            )
        if origin is dict:
            key_type, value_type = typing.get_args(tp)
            if key_type is not str:
                raise TypeError("only str keys are supported")
            if not isinstance(value, dict):
                raise self.fail(path, f"expected a mapping, got {_describe(value)}")
            if not value and not meta.get("allow_empty", False):
                raise self.fail(path, "must not be empty")
            return {
                str(k): self.build(value_type, v, (*path, str(k)), {}) for k, v in value.items()
            }
        if tp is float:
            return self.check_number(_as_float(value, self, path), path, meta)
        if tp is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.fail(path, f"expected an integer, got {_describe(value)}")
            return self.check_number(value, path, meta)
        if tp is bool:
            if not isinstance(value, bool):
                raise self.fail(path, f"expected true or false, got {_describe(value)}")
            return value
        if tp is str:
            if not isinstance(value, str):
                raise self.fail(path, f"expected a string, got {_describe(value)}")
            choices = meta.get("choices")
            if choices is not None and value not in choices:
                raise self.fail(path, f"{value!r} is not one of {', '.join(sorted(choices))}")
            return value
        raise TypeError(f"unsupported field type {tp!r}")

    def check_number(self, value: float, path: tuple[str, ...], meta: Mapping[str, Any]) -> Any:
        for name, ok, words in _BOUNDS:
            bound = meta.get(name)
            if bound is not None and not ok(value, bound):
                raise self.fail(path, f"must be {words} {bound}, got {value}")
        return value

    def build_dataclass(self, cls: type[T], value: Any, path: tuple[str, ...]) -> T:
        if not isinstance(value, dict):
            raise self.fail(path, f"expected a mapping, got {_describe(value)}")
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
        unknown = sorted(set(map(str, value)) - set(fields))
        if unknown:
            raise self.fail(
                (*path, unknown[0]), f"unknown key (expected one of {', '.join(fields)})"
            )
        kwargs: dict[str, Any] = {}
        for name, f in fields.items():
            if name not in value:
                if (
                    f.default is not dataclasses.MISSING
                    or f.default_factory is not dataclasses.MISSING
                ):
                    continue
                raise self.fail((*path, name), "missing required key")
            kwargs[name] = self.build(hints[name], value[name], (*path, name), f.metadata)
        obj = cls(**kwargs)
        validate = getattr(obj, "validate", None)
        if validate is not None:
            try:
                validate()
            except Invalid as exc:
                raise self.fail(
                    (*path, *exc.key.split(".")) if exc.key else path, exc.reason
                ) from None
        return obj


def _describe(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    return f"{type(value).__name__} {value!r}"


def _as_float(value: Any, builder: _Builder, path: tuple[str, ...]) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise builder.fail(path, f"expected a number, got {_describe(value)}")
    result = float(value)
    if not math.isfinite(result):
        raise builder.fail(path, f"must be a finite number, got {value}")
    return result


def load_yaml_dataclass(cls: type[T], file: str | Path) -> T:
    """Read ``file`` and build ``cls`` from it, or raise :class:`ConfigError`."""
    name = str(file)
    try:
        text = Path(file).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(name, "", f"cannot read file: {exc}") from None
    return parse_yaml_dataclass(cls, text, name)


def parse_yaml_dataclass(cls: type[T], text: str, name: str = "<string>") -> T:
    """Build ``cls`` from YAML text; ``name`` is used in error messages."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise ConfigError(name, "", "file is empty")
        lines: dict[tuple[str, ...], int] = {}
        try:
            _node_lines(node, (), lines)
        except ConfigError as exc:
            raise ConfigError(name, exc.key, exc.reason, exc.line) from None
        data = loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise ConfigError(name, "", f"not valid YAML: {exc}", line) from None
    finally:
        loader.dispose()
    return _Builder(name, lines).build_dataclass(cls, data, ())


def dump_dataclass(obj: Any) -> Any:
    """Plain data (dicts, lists, numbers) for a dataclass tree, as the loader would read it."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: dump_dataclass(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [dump_dataclass(v) for v in obj]
    if isinstance(obj, dict):
        return {k: dump_dataclass(v) for k, v in obj.items()}
    return obj
