"""Limits of every YAML input of the suite, and the screen that applies them first.

Requirement documents (with their measured-data descriptors), rigs, waivers and ``--set`` values
are all read by ``dlsq.models.yamlsrc``, which refuses, before anything is built from the text:

- a file larger than :data:`MAX_YAML_BYTES` (not read at all);
- aliases (``*name``) that would expand the document by more than :data:`MAX_ALIAS_NODES` nodes
  ("billion laughs"), or an alias used inside its own anchor.

This module needs nothing but PyYAML, so the ``dlsq`` command (``dlsq.console``) screens the files
named on its command line with it before it imports the numerical stack: a hostile file is exit
code 2 in well under a second.  One definition: ``yamlsrc`` uses these functions and constants.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["MAX_YAML_BYTES", "MAX_ALIAS_NODES", "size_problem", "alias_problem", "screen", "HOSTILE_MESSAGES",
           "SKIPPED_FOLDERS", "YAML_SUFFIXES", "is_yaml_name"]

#: Largest YAML input file read (bytes): the shipped rig files are about 10 kB, requirement
#: documents about 1 kB; a larger file is refused unread.
MAX_YAML_BYTES = 131_072
#: Most nodes that aliases may add to a document when expanded (anchors and aliases are allowed
#: for small repetitions; an alias that refers to itself is refused whatever its size).
MAX_ALIAS_NODES = 10_000
#: Folders never read as part of an input folder (here and in ``models.validation.yaml_files``):
#: version-control metadata and Python caches; hidden folders are read.
SKIPPED_FOLDERS = (".git", ".hg", ".svn", "__pycache__")
#: What a YAML input file's name ends with, in any letter case (``ACME-GM-001.YAML`` is read).
YAML_SUFFIXES = (".yaml", ".yml")


def is_yaml_name(name) -> bool:
    """Whether a file name (or path) ends with a YAML extension, in any letter case."""
    return str(name).lower().endswith(YAML_SUFFIXES)
#: How the refusals begin (``message`` of the issue).
HOSTILE_MESSAGES = ("file too large", "YAML aliases expand", "recursive YAML alias", "YAML nested too deeply")


def size_problem(size: int):
    """(message, value, expected) when a file of ``size`` bytes is too large, else None."""
    if size > MAX_YAML_BYTES:
        return ("file too large for a YAML input", f"{size} bytes",
                f"at most {MAX_YAML_BYTES} bytes (rig, requirement and waiver files are a few kB)")
    return None


def _children(node) -> list:
    import yaml

    if isinstance(node, yaml.MappingNode):
        return [x for pair in node.value for x in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def alias_problem(root):
    """(line or None, message, value, expected) when the composed document ``root`` refers to
    itself or its aliases would add more than MAX_ALIAS_NODES nodes, else None.  The expanded size
    is counted without expanding (memoised on the shared nodes)."""
    recursive = ("recursive YAML alias (an anchor used inside itself)", None,
                 "plain data without self-referring anchors")
    sizes: dict[int, int] = {}
    active: set[int] = set()
    unique = 0
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            sizes[key] = 1 + sum(sizes[id(c)] for c in _children(node))
            active.discard(key)
            continue
        if key in sizes:
            continue
        active.add(key)
        unique += 1
        stack.append((node, True))
        for c in _children(node):
            if id(c) in active:
                return (c.start_mark.line + 1, *recursive)
            if id(c) not in sizes:
                stack.append((c, False))
    added = sizes[id(root)] - unique
    if added > MAX_ALIAS_NODES:
        return (None, f"YAML aliases expand the document by {added} nodes", None,
                f"at most {MAX_ALIAS_NODES} nodes added by aliases (no 'billion laughs')")
    return None


def _yaml_under(p: Path) -> list[Path]:
    if p.is_file():
        return [p] if is_yaml_name(p.name) else []
    out = []
    for d, dirs, files in os.walk(p):           # links are not followed here (the loaders name loops)
        dirs[:] = sorted(x for x in dirs if x not in SKIPPED_FOLDERS)
        out += [Path(d) / f for f in sorted(files) if is_yaml_name(f)]
    return out


def screen(paths) -> list[tuple]:
    """(file, line, field, message, value, expected) of every hostile YAML file among ``paths``
    (files and folders, recursively).  Nothing else is judged here."""
    import yaml

    found = []
    for raw in paths:
        for f in _yaml_under(Path(raw)):
            try:
                size = f.stat().st_size
            except OSError:
                continue
            bad = size_problem(size)
            if bad:
                found.append((str(f), None, "<file>", *bad))
                continue
            try:
                node = yaml.compose(f.read_text(encoding="utf-8"), Loader=yaml.SafeLoader)
            except RecursionError:
                found.append((str(f), None, "<yaml>", "YAML nested too deeply", None, "plain data a few levels deep"))
                continue
            except (yaml.YAMLError, OSError, UnicodeDecodeError):
                continue                       # malformed: the loaders say where
            if node is not None:
                bad = alias_problem(node)
                if bad:
                    found.append((str(f), bad[0], "<yaml>", *bad[1:]))
    return found
