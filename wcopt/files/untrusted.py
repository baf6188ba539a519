"""One boundary for untrusted files: size, encoding, depth and duplicate keys, checked before use.

Campaigns, thresholds and baselines arrive in pull requests; ``run.json``,
``subproblems.json`` and ``validation.json`` sit in folders anyone can
edit. Every one of them is read here:

* the file must exist, be a regular file and hold at most ``max_bytes``;
* it must be UTF-8 text without NUL bytes;
* its nesting (brackets and braces, and the parsed tree) is at most
  :data:`MAX_DEPTH` deep, so a hostile file cannot exhaust the stack;
* a mapping may not repeat a key (YAML and JSON would keep the last one
  silently);
* YAML is read with a :class:`yaml.SafeLoader` subclass only, and holds
  only text, numbers, booleans, null, lists and mappings: a ``!!binary``
  (bytes), a date or time (``!!timestamp``, also an unquoted
  ``2024-01-01``), a ``!!set``, ``!!omap`` or ``!!pairs`` is refused, naming
  the field (a name or a model path must not arrive as bytes).

Each failure is one :class:`~wcopt.errors.SpecError` line that names the
file (and the line, where there is one). Text that came from a file goes
through :func:`printable` before it reaches a terminal or HTML.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import yaml

from wcopt.errors import SpecError

__all__ = ["MAX_BYTES", "MAX_DEPTH", "MAX_NODES", "read_text", "load_yaml", "load_json", "printable"]

#: Largest file read [bytes] (a campaign is a few kB, a thresholds file some 100 kB).
MAX_BYTES = 16 * 2**20
#: Deepest nesting accepted (a campaign or thresholds file needs fewer than 10 levels).
#: Most values a file may hold, its YAML aliases expanded.
MAX_NODES = 1_000_000
MAX_DEPTH = 64

_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def printable(text) -> str:
    """``text`` without control characters (escape, bell, bidi overrides...): tabs and newlines kept."""
    return _CONTROL.sub("?", str(text))


def read_text(path, what: str = "file", max_bytes: int = MAX_BYTES) -> str:
    """The UTF-8 text of a file, or one SpecError line: missing, not a file, too large, not text."""
    path = Path(path)
    try:
        if not path.is_file():
            raise SpecError(f"{path}: no such {what}" if not path.exists() else f"{path}: not a file")
        size = path.stat().st_size
        if size > max_bytes:
            raise SpecError(f"{path}: {size} bytes, more than a {what} may hold ({max_bytes} bytes)")
        data = path.read_bytes()
    except OSError as exc:
        raise SpecError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None
    if b"\x00" in data:
        raise SpecError(f"{path}: not a {what}: binary data (NUL bytes)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise SpecError(f"{path}:{line}: not a {what}: not UTF-8 text (byte {exc.start})") from None


def _nesting(text: str) -> int:
    """Deepest bracket/brace nesting outside quotes and comments (an upper bound's first line of defence)."""
    depth = deepest = 0
    quote = ""
    comment = False
    for ch in text:
        if comment:
            comment = ch != "\n"
        elif quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            comment = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth = max(0, depth - 1)
    return deepest


def _tree_shape(tree, max_nodes: int) -> tuple[int, int]:
    """(nodes, depth) of a parsed tree, counting a shared (aliased) node each time it is reached.

    Stops counting past ``max_nodes``: a YAML alias bomb ("billion laughs")
    is small as text and as objects, but expands exponentially for anything
    that walks it (validation, hashing, JSON).
    """
    nodes, deepest, todo = 0, 0, [(tree, 1)]
    while todo and nodes <= max_nodes:
        node, d = todo.pop()
        nodes += 1
        deepest = max(deepest, d)
        if isinstance(node, dict):
            todo += [(v, d + 1) for v in node.values()]
            nodes += len(node)      # the keys
        elif isinstance(node, (list, tuple)):
            todo += [(v, d + 1) for v in node]
    return nodes, deepest


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses a mapping with a repeated key."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                hash(key)
            except TypeError:
                raise yaml.constructor.ConstructorError(None, None, "a mapping key must be a plain value",
                                                        key_node.start_mark) from None
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first at line {seen[key] + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)


# YAML 1.2 floats: PyYAML follows YAML 1.1, where 1e3 and 1.0e308 (no sign, or no dot, in the
# exponent) are strings; a campaign means them as numbers
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


class _Refused:
    """A YAML value of a type no wcopt file holds, kept with its tag and line to be refused by field."""

    __slots__ = ("tag", "line")

    def __init__(self, tag: str, line: int):
        self.tag, self.line = tag, line


#: YAML types that no wcopt file holds: what each is, for the message.
_REFUSED_TAGS = {"binary": "bytes", "timestamp": "a date or time; quote it to make it text", "set": "a set",
                 "omap": "an ordered map", "pairs": "a list of pairs"}


def _refuse(loader, node) -> _Refused:
    return _Refused(node.tag.rpartition(":")[2], node.start_mark.line + 1)


for _tag in _REFUSED_TAGS:
    _UniqueKeyLoader.add_constructor(f"tag:yaml.org,2002:{_tag}", _refuse)


def _check_plain(path: Path, tree, what: str) -> None:
    """Refuse the first :class:`_Refused` value (or key) of ``tree``, naming its line and field."""
    todo: list[tuple[object, tuple]] = [(tree, ())]
    while todo:
        node, loc = todo.pop()
        if isinstance(node, dict):
            for key, value in node.items():
                if isinstance(key, _Refused):
                    _refused(path, key, loc, what, key=True)
                todo.append((value, loc + (key,)))
        elif isinstance(node, (list, tuple)):
            todo += [(v, loc + (i,)) for i, v in enumerate(node)]
        elif isinstance(node, _Refused):
            _refused(path, node, loc, what)


def _refused(path: Path, node: _Refused, loc: tuple, what: str, key: bool = False):
    field = ".".join(printable(x) for x in loc) or "(top level)"
    raise SpecError(f"{path}:{node.line}: {field}: a !!{node.tag} {'key' if key else 'value'} "
                    f"({_REFUSED_TAGS[node.tag]}): a {what} holds text, numbers, lists and mappings only")


def _check_depth(path: Path, text: str, what: str) -> None:
    if _nesting(text) > MAX_DEPTH:
        raise SpecError(f"{path}: not a {what}: nested more than {MAX_DEPTH} levels deep")


def load_yaml(path, what: str = "YAML file", max_bytes: int = MAX_BYTES):
    """(data, text) of a YAML file read through the checks of this module."""
    path = Path(path)
    text = read_text(path, what, max_bytes)
    _check_depth(path, text, what)
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)    # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        raise SpecError(f"{where}: invalid YAML: {printable(exc.problem or exc.context)}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{path}: invalid YAML: {printable(' '.join(str(exc).split()))}") from None
    except RecursionError:
        raise SpecError(f"{path}: not a {what}: nested too deeply") from None
    nodes, depth = _tree_shape(data, MAX_NODES)
    if depth > MAX_DEPTH:
        raise SpecError(f"{path}: not a {what}: nested more than {MAX_DEPTH} levels deep")
    if nodes > MAX_NODES:
        raise SpecError(f"{path}: not a {what}: more than {MAX_NODES:,} values once its aliases are expanded")
    _check_plain(path, data, what)
    return data, text


def _unique_pairs(pairs):
    out = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"duplicate key {k!r}")
        out[k] = v
    return out


def load_json(path, what: str = "JSON file", max_bytes: int = MAX_BYTES):
    """The data of a JSON file read through the checks of this module."""
    path = Path(path)
    text = read_text(path, what, max_bytes)
    _check_depth(path, text, what)
    try:
        return json.loads(text, object_pairs_hook=_unique_pairs)
    except json.JSONDecodeError as exc:
        raise SpecError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg}") from None
    except (ValueError, RecursionError) as exc:
        raise SpecError(f"{path}: invalid JSON: {printable(exc)}") from None
