"""YAML loading that keeps line numbers, so every schema error can say ``file:line field``.

``load_yaml(path)`` returns plain Python data (dict/list/scalars) plus a :class:`LineMap`
from a dotted field path (``servo_valve.flow_gain.range``) to its 1-based line number.

Hostile input is refused before it costs time or memory (every YAML input of the suite --
requirement documents with their measured-data descriptors, rigs, waivers -- is read here):
a file larger than :data:`MAX_YAML_BYTES` is not read at all, and a document whose aliases
(``*name``) would expand it by more than :data:`MAX_ALIAS_NODES` nodes, or refer to themselves,
is refused after parsing and before anything is built from it ("billion laughs").  The limits
and their checks are :mod:`dlsq.input_limits` (light, so the ``dlsq`` command applies them before
it imports the numerical stack).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from dlsq.input_limits import MAX_ALIAS_NODES, MAX_YAML_BYTES, alias_problem, size_problem

from .errors import InputError

__all__ = ["LineMap", "load_yaml", "loads_yaml", "MAX_YAML_BYTES", "MAX_ALIAS_NODES"]


@dataclass(frozen=True)
class LineMap:
    file: str
    lines: dict

    def line(self, path) -> int | None:
        """Line of the deepest existing prefix of ``path`` (a dotted string or a tuple)."""
        parts = _split(path)
        while parts:
            key = ".".join(str(p) for p in parts)
            if key in self.lines:
                return self.lines[key]
            parts = parts[:-1]
        return self.lines.get("", 1)


def _split(path) -> list:
    if isinstance(path, str):
        return [p for p in path.split(".") if p != ""]
    return list(path)


class _UniqueKeyLoader(yaml.SafeLoader):
    pass


def _construct(node, lines: dict, prefix: str, file: str, loader=None):
    lines.setdefault(prefix, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        out = {}
        for knode, vnode in node.value:
            key = knode.value
            if not isinstance(knode, yaml.ScalarNode):
                raise InputError.single(file, knode.start_mark.line + 1, prefix or "<root>",
                                        "mapping keys must be plain strings")
            if key in out:
                raise InputError.single(file, knode.start_mark.line + 1,
                                        f"{prefix}.{key}" if prefix else key,
                                        "duplicate key", key, "each key once")
            sub = f"{prefix}.{key}" if prefix else str(key)
            lines[sub] = knode.start_mark.line + 1
            out[key] = _construct(vnode, lines, sub, file, loader)
        return out
    if isinstance(node, yaml.SequenceNode):
        out = []
        for i, item in enumerate(node.value):
            sub = f"{prefix}.{i}" if prefix else str(i)
            lines[sub] = item.start_mark.line + 1
            out.append(_construct(item, lines, sub, file, loader))
        return out
    loader = loader or _UniqueKeyLoader("")
    try:
        return loader.construct_object(node, deep=True)
    except (ValueError, OverflowError, yaml.YAMLError) as exc:
        # a scalar YAML resolves but cannot build, e.g. the timestamp 2026-13-01 (month 13)
        raise InputError.single(file, node.start_mark.line + 1, prefix or "<root>",
                                f"invalid value: {exc}", node.value,
                                "a valid YAML scalar (dates as YYYY-MM-DD with a real month and day)") from None


def loads_yaml(text: str, file: str = "<string>"):
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except RecursionError:
        raise InputError.single(file, None, "<yaml>", "YAML nested too deeply", None,
                                "plain data a few levels deep") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise InputError.single(file, line, "<yaml>", f"malformed YAML: {problem}") from None
    lines: dict = {}
    if node is None:
        return None, LineMap(file, {"": 1})
    bad = alias_problem(node)          # dlsq.input_limits: before anything is built from it
    if bad:
        raise InputError.single(file, bad[0], "<yaml>", bad[1], bad[2], bad[3])
    try:
        data = _construct(node, lines, "", file, _UniqueKeyLoader(""))
    except RecursionError:
        raise InputError.single(file, None, "<yaml>", "YAML nested too deeply", None,
                                "plain data a few levels deep") from None
    return data, LineMap(file, lines)


def load_yaml(path) -> tuple[object, LineMap]:
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise InputError.single(path, None, "<file>", "file not found") from None
    except OSError as exc:
        raise InputError.single(path, None, "<file>", f"cannot read file: {exc}") from None
    bad = size_problem(size)
    if bad:
        raise InputError.single(path, None, "<file>", *bad)
    try:
        with path.open("rb") as fh:        # bounded read: the file may grow after stat()
            raw = fh.read(MAX_YAML_BYTES + 1)
        if len(raw) > MAX_YAML_BYTES:
            raise InputError.single(path, None, "<file>", "file too large for a YAML input",
                                    f"> {MAX_YAML_BYTES} bytes", f"at most {MAX_YAML_BYTES} bytes")
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise InputError.single(path, None, "<file>", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError.single(path, None, "<file>", f"cannot read file: {exc}") from None
    return loads_yaml(text, str(path))
