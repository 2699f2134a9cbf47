"""A YAML file read within limits (:class:`ParseLimits`) before it is parsed: a regular file, its
size, its nesting and node count after aliases; and the parser's errors as ConfigErrors."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from autopilot.errors import ConfigError
from autopilot.files import FileRefusedError, read_bounded


@dataclass(frozen=True)
class ParseLimits:
    """What a file may be before it is refused; the defaults fit a vehicle config many times."""

    max_bytes: int = 1 << 20
    """File size (1 MiB; the shipped vehicle config is 8 KiB)."""
    max_depth: int = 32
    """Nesting of mappings and lists, counting what aliases expand to (the config has 4)."""
    max_nodes: int = 100_000
    """Scalars, mappings and lists after alias expansion (the config has about 200)."""
    max_aliases: int = 100


DEFAULT_LIMITS = ParseLimits()


def read_text(file: str | Path, max_bytes: int) -> str:
    """The text of a regular file of at most ``max_bytes``, or :class:`ConfigError` saying why.

    A FIFO, a device (``/dev/zero``) or a directory is refused before anything is read from
    it (:func:`autopilot.files.read_bounded`, which the state directory's files share).
    """
    name = str(file)
    try:
        data = read_bounded(file, max_bytes)
    except FileRefusedError as exc:
        raise ConfigError(name, "", exc.reason) from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(name, "", f"not UTF-8 text: {exc.reason} at byte {exc.start}") from None


def longest_scalar(node: yaml.Node) -> tuple[str, int]:
    """The key and line of the longest scalar under ``node``: the one int() gave up on."""
    best: tuple[int, str, int] = (-1, "", node.start_mark.line + 1)
    todo: list[tuple[yaml.Node, tuple[str, ...]]] = [(node, ())]
    seen: set[int] = set()
    while todo:
        current, path = todo.pop()
        if id(current) in seen:
            continue
        seen.add(id(current))
        if isinstance(current, yaml.ScalarNode):
            if len(current.value) > best[0]:
                best = (len(current.value), ".".join(path), current.start_mark.line + 1)
        elif isinstance(current, yaml.MappingNode):
            todo += [(v, (*path, str(k.value))) for k, v in current.value]
        elif isinstance(current, yaml.SequenceNode):
            todo += [(v, (*path, str(i))) for i, v in enumerate(current.value)]
    return best[1], best[2]


def check_structure(text: str, name: str, limits: ParseLimits) -> None:
    """Walk the event stream once, before anything is built: depth, nodes and aliases.

    An alias counts as everything its anchor holds, at the depth where it stands, so nine lines
    of nested aliases that would expand to a billion nodes are refused at the line where the
    count passes the limit, before any node exists.
    """
    loader = yaml_loader(text, name)
    # Per open collection: its anchor, its expanded node count, the height of its tallest child.
    open_: list[tuple[str | None, int, int]] = []
    anchored: dict[str, tuple[int, int]] = {}  # anchor: (nodes, height) it expands to
    total = aliases = 0

    def fail(event: yaml.Event, reason: str) -> ConfigError:
        mark = event.start_mark
        return ConfigError(name, "", reason, mark.line + 1 if mark is not None else None)

    def count(event: yaml.Event, nodes: int, height: int) -> None:
        nonlocal total
        total += nodes
        if total > limits.max_nodes:
            raise fail(
                event, f"more than {limits.max_nodes} nodes, counting what aliases expand to"
            )
        if len(open_) + height > limits.max_depth:
            raise fail(event, f"nested more than {limits.max_depth} levels deep")

    def into_parent(nodes: int, height: int) -> None:
        if open_:
            anchor, held, tallest = open_[-1]
            open_[-1] = (anchor, held + nodes, max(tallest, height))

    try:
        while loader.check_event():
            event = loader.get_event()  # type: ignore[no-untyped-call]
            if isinstance(event, yaml.AliasEvent):
                aliases += 1
                if aliases > limits.max_aliases:
                    raise fail(event, f"more than {limits.max_aliases} aliases")
                nodes, height = anchored.get(str(event.anchor), (1, 0))
                count(event, nodes, height)
                into_parent(nodes, height)
            elif isinstance(event, yaml.ScalarEvent):
                if event.anchor is not None:
                    anchored[event.anchor] = (1, 0)
                count(event, 1, 0)
                into_parent(1, 0)
            elif isinstance(event, yaml.CollectionStartEvent):
                count(event, 1, 1)
                open_.append((event.anchor, 1, 0))
            elif isinstance(event, yaml.CollectionEndEvent):
                anchor, held, tallest = open_.pop()
                if anchor is not None:
                    anchored[anchor] = (held, tallest + 1)
                into_parent(held, tallest + 1)
    except yaml.YAMLError as exc:
        raise not_yaml(name, text, exc) from None
    finally:
        loader.dispose()


def yaml_loader(text: str, name: str) -> yaml.SafeLoader:
    try:
        return yaml.SafeLoader(text)
    except yaml.YAMLError as exc:  # the reader checks every character when it is created
        raise not_yaml(name, text, exc) from None


def not_yaml(name: str, text: str, exc: yaml.YAMLError) -> ConfigError:
    mark = getattr(exc, "problem_mark", None)
    line = mark.line + 1 if mark is not None else None
    if isinstance(exc, yaml.reader.ReaderError):  # it has a position, not a mark
        line = text.count("\n", 0, exc.position) + 1
        code = exc.character
        what = f"character {code:#06x}" if isinstance(code, int) else f"byte {code!r}"
        return ConfigError(name, "", f"not valid YAML: {what} is not allowed", line)
    return ConfigError(name, "", f"not valid YAML: {exc}", line)
