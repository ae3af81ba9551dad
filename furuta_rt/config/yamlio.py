"""Reading a config document: bounded, YAML 1.2 numbers, no duplicate keys.

Everything that reads YAML for a config goes through :func:`load_yaml` (a
file, a ``--set`` value, a ``set`` over the control socket), so that:

* numbers mean what an engineer writes (the YAML 1.2 core schema): ``1e-3``
  is a float, ``0o10`` octal, ``0x1f`` hex; ``true``/``false`` are the only
  booleans (``yes``, ``on`` are strings); a plain ``010`` or ``1:30``, which
  YAML 1.1 reads as octal 8 and base-60 90, is an error saying so, never a
  silent reading;
* a key given twice in one mapping is an error naming both lines;
* a document is bounded before anything looks at it: its size
  (:data:`MAX_BYTES`), its nesting (:data:`MAX_DEPTH`, counted through
  aliases), its aliases (:data:`MAX_ALIASES`) and the number of nodes it
  expands to (:data:`MAX_NODES`, aliases expanded), so an alias bomb or a
  deep nesting is refused in microseconds instead of costing memory;
* values in messages are shown through :func:`brief`, never whole.

This module imports nothing else of furuta_rt but the error type, which
lives here so that :mod:`.schema` can import it.
"""

from __future__ import annotations

import re
import reprlib
from typing import Any, Dict, List, Optional, Tuple

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

__all__ = [
    "MAX_BYTES",
    "MAX_DEPTH",
    "MAX_ALIASES",
    "MAX_NODES",
    "SPEC_MAX_BYTES",
    "SPEC_MAX_NODES",
    "YamlError",
    "load_yaml",
    "decode",
    "brief",
]

#: the largest document read, bytes (a config is about 1 KiB; the schema
#: has about 130 keys)
MAX_BYTES = 256 * 1024
#: the deepest nesting, counted through aliases (the schema's is 4)
MAX_DEPTH = 16
#: aliases (``*name``) in one document
MAX_ALIASES = 64
#: nodes in a document, with every alias expanded
MAX_NODES = 5000
#: the bounds of a sweep spec (furuta_rt/study/sweep.py), a table of points
#: rather than a config: issue 24's map zips 19 keys over 3,024 rigs
#: (about 0.9 MB, 58,000 values); nesting and aliases are bounded as for a config
SPEC_MAX_BYTES = 8 * 1024 * 1024
SPEC_MAX_NODES = 1_000_000
#: the longest a value is shown in a message, characters
BRIEF_CHARS = 80


class YamlError(ValueError):
    """A document that is not read: where (line, column, 1-based) and why."""

    def __init__(
        self, what: str, line: Optional[int] = None, column: Optional[int] = None, path: str = ""
    ) -> None:
        self.what = what
        self.line = line
        self.column = column
        self.path = path  #: the dotted key path it concerns, if any
        where = f"line {line}, column {column}: " if line is not None else ""
        super().__init__(where + what)


_brief = reprlib.Repr()
_brief.maxlevel = 3
_brief.maxlist = _brief.maxtuple = _brief.maxdict = 6
_brief.maxstring = _brief.maxother = 60
_brief.maxlong = 40


def brief(value: Any) -> str:
    """repr(value), bounded: at most :data:`BRIEF_CHARS` characters, nesting
    and lists cut short (reprlib), so no message ever shows a value whole."""
    try:
        s = _brief.repr(value)
    except Exception:  # a repr that fails must not hide the error being reported
        s = f"<{type(value).__name__}>"
    return s if len(s) <= BRIEF_CHARS else s[: BRIEF_CHARS - 3] + "..."


def decode(data: bytes, max_bytes: int = MAX_BYTES) -> str:
    """Config bytes as text: UTF-8 (a BOM allowed), bounded; YamlError otherwise."""
    if len(data) > max_bytes:
        raise YamlError(
            f"the file is larger than {max_bytes // 1024} KiB "
            f"({len(data)} bytes or more); a config is a few KiB"
        )
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise YamlError("the file is UTF-16 text; save it as UTF-8")
    if b"\0" in data:
        at = data.index(b"\0")
        raise YamlError(f"the file is binary (a NUL byte at offset {at}), not YAML text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise YamlError(
            f"the file is not UTF-8 text (byte offset {e.start}); save it as UTF-8"
        ) from None
    return text[1:] if text.startswith("\ufeff") else text


# ---- the YAML 1.2 core schema ---------------------------------------------------

_INT10 = re.compile(r"[-+]?[0-9]+\Z")
_INT8 = re.compile(r"0o[0-7]+\Z")
_INT16 = re.compile(r"0x[0-9a-fA-F]+\Z")
_FLOAT = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?\Z")
_INF = re.compile(r"[-+]?\.(inf|Inf|INF)\Z")
_NAN = re.compile(r"\.(nan|NaN|NAN)\Z")
_SEXAGESIMAL = re.compile(r"[-+]?[0-9][0-9_]*(:[0-5]?[0-9])+(\.[0-9_]*)?\Z")
_LEADING_ZERO = re.compile(r"[-+]?0[0-9_]+\Z")
_ONE_ONE = re.compile(r"[-+]?(0b[01_]+|[0-9][0-9_]*_[0-9_]*(\.[0-9_]*)?)\Z")
_BOOL = {"true": True, "True": True, "TRUE": True, "false": False, "False": False, "FALSE": False}
_NULL = {"", "~", "null", "Null", "NULL"}

T_STR = "tag:yaml.org,2002:str"
#: what YAML's reader refuses (yaml.reader.Reader.NON_PRINTABLE)
_NON_PRINTABLE = re.compile(
    "[^\x09\x0a\x0d\x20-\x7e\x85\xa0-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]"
)


class _Loader(yaml.SafeLoader):
    """SafeLoader with the YAML 1.2 core schema's resolvers and constructors,
    duplicate keys refused, and the document bounded while it is composed."""

    yaml_implicit_resolvers: Dict[Any, Any] = {}  # none of YAML 1.1's

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0
        self._aliases = 0
        self.max_nodes = MAX_NODES
        self._sizes: Dict[int, Tuple[int, int]] = {}  # id(node): (expanded nodes, height)

    # resolving: every plain scalar is one of the core schema's, else a string
    def resolve(self, kind: Any, value: Any, implicit: Any) -> str:
        if kind is ScalarNode and implicit[0]:
            return _core_tag(value)
        return super().resolve(kind, value, implicit)

    # bounds, counted while composing (before anything is constructed)
    def compose_node(self, parent: Any, index: Any) -> Node:
        if self.check_event(yaml.AliasEvent):
            ev = self.peek_event()
            target = self.anchors.get(ev.anchor)
            if target is not None:
                self._alias(target, ev.start_mark)
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _limit(f"nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark)
        start = self._nodes
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        self._nodes += 1
        self._check_nodes(node.start_mark)
        height = 1 + max((self._sizes.get(id(c), (0, 0))[1] for c in _children(node)), default=0)
        self._sizes[id(node)] = (self._nodes - start, height)
        return node

    def _alias(self, target: Node, mark: Any) -> None:
        self._aliases += 1
        if self._aliases > MAX_ALIASES:
            raise _limit(f"more than {MAX_ALIASES} aliases", mark)
        size = self._sizes.get(id(target))
        if size is None:
            raise _limit("an alias inside the node it names (a recursive document)", mark)
        if self._depth + size[1] > MAX_DEPTH:
            raise _limit(f"nested deeper than {MAX_DEPTH} levels once the alias is expanded", mark)
        self._nodes += size[0]
        self._check_nodes(mark)

    def _check_nodes(self, mark: Any) -> None:
        if self._nodes > self.max_nodes:
            raise _limit(
                f"more than {self.max_nodes} values once aliases are expanded (an alias bomb?)",
                mark,
            )

    # constructing
    def construct_core_int(self, node: Any) -> int:
        v = self.construct_scalar(node)
        if _INT8.match(v):
            return int(v[2:], 8)
        if _INT16.match(v):
            return int(v[2:], 16)
        return int(v, 10)

    def construct_core_float(self, node: Any) -> float:
        v = self.construct_scalar(node)
        if _INF.match(v):
            return float("-inf") if v.startswith("-") else float("inf")
        if _NAN.match(v):
            return float("nan")
        return float(v)

    def construct_core_bool(self, node: Any) -> bool:
        return _BOOL[self.construct_scalar(node)]

    def construct_ambiguous(self, node: Any) -> Any:
        v = self.construct_scalar(node)
        m = node.start_mark
        if _SEXAGESIMAL.match(v):
            why = (
                f"{v} is not a number in YAML 1.2 (YAML 1.1 reads it as base 60); "
                "write the value in seconds or as a plain number, or quote it"
            )
        elif _LEADING_ZERO.match(v):
            why = (
                f"{v} has a leading zero (YAML 1.1 reads it as octal, YAML 1.2 as decimal); "
                f"write {v.lstrip('+-0').replace('_', '') or '0'} or 0o{v.lstrip('+-0')}"
            )
        else:
            why = f"{v} is not a number in YAML 1.2 (no 0b or _ in numbers); write it plainly"
        raise YamlError(why, m.line + 1, m.column + 1)


def _core_tag(value: str) -> str:
    if value in _NULL:
        return "tag:yaml.org,2002:null"
    if value in _BOOL:
        return "tag:yaml.org,2002:bool"
    if _LEADING_ZERO.match(value) or _SEXAGESIMAL.match(value) or _ONE_ONE.match(value):
        return "tag:furuta-rt,2026:ambiguous"
    if _INT10.match(value) or _INT8.match(value) or _INT16.match(value):
        return "tag:yaml.org,2002:int"
    if _FLOAT.match(value) or _INF.match(value) or _NAN.match(value):
        return "tag:yaml.org,2002:float"
    return T_STR


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_core_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _Loader.construct_core_float)
_Loader.add_constructor("tag:yaml.org,2002:bool", _Loader.construct_core_bool)
_Loader.add_constructor("tag:furuta-rt,2026:ambiguous", _Loader.construct_ambiguous)
# YAML 1.1 types a config never holds: only the core schema's are taken
for _tag in ("timestamp", "binary", "omap", "pairs", "set", "merge"):
    _Loader.yaml_constructors.pop(f"tag:yaml.org,2002:{_tag}", None)


def _children(node: Node) -> List[Node]:
    if isinstance(node, SequenceNode):
        return list(node.value)
    if isinstance(node, MappingNode):
        return [n for kv in node.value for n in kv]
    return []


def _check_keys(node: Node, path: str) -> None:
    """Every mapping's keys are plain values and none is given twice (YAML
    would keep the last one silently); the error names the key path and both
    lines.  Bounded: the composer counted the nodes, aliases expanded."""
    stack = [(node, path)]
    while stack:
        n, p = stack.pop()
        if isinstance(n, MappingNode):
            seen: Dict[str, int] = {}
            for k, v in n.value:
                m = k.start_mark
                if not isinstance(k, ScalarNode):
                    raise YamlError(
                        "a mapping key that is a list or a mapping",
                        m.line + 1,
                        m.column + 1,
                        path=p,
                    )
                sub = f"{p}.{k.value}" if p else str(k.value)
                if k.value in seen:
                    raise YamlError(
                        f"duplicate key {sub}: first on line {seen[k.value]}, again "
                        f"on line {m.line + 1} (YAML would silently keep the last; "
                        "remove one)",
                        m.line + 1,
                        m.column + 1,
                        path=sub,
                    )
                seen[k.value] = m.line + 1
                stack.append((v, sub))
        elif isinstance(n, SequenceNode):
            stack.extend((c, f"{p}[{i}]") for i, c in enumerate(n.value))


def _limit(what: str, mark: Any) -> YamlError:
    return YamlError(
        f"the document is {what}; a config is refused past these bounds",
        mark.line + 1,
        mark.column + 1,
    )


def load_yaml(text: str, max_bytes: int = MAX_BYTES, max_nodes: int = MAX_NODES) -> Any:
    """One YAML document, bounded (see the module's doc; a sweep spec passes
    its own size and node bounds); YamlError with the line, the column and
    the parser's description of the problem."""
    if len(text) > max_bytes:
        raise YamlError(f"the document is larger than {max_bytes // 1024} KiB")
    bad = _NON_PRINTABLE.search(text)
    if bad is not None:  # YAML's reader refuses them too, with a traceback-shaped error
        line = text.count("\n", 0, bad.start()) + 1
        col = bad.start() - (text.rfind("\n", 0, bad.start()) + 1) + 1
        raise YamlError(
            f"a control character (U+{ord(bad.group()):04X}) is not allowed in YAML, "
            "not even in a comment; remove it (a tab or a newline is fine)",
            line,
            col,
        )
    loader = _Loader(text)
    loader.max_nodes = max_nodes
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_keys(node, "")
        return loader.construct_document(node)
    except YamlError:
        raise
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        what = " ".join(x for x in (e.context, e.problem) if x) or type(e).__name__
        if mark is None:
            raise YamlError(what) from None
        raise YamlError(what, mark.line + 1, mark.column + 1) from None
    except yaml.YAMLError as e:
        raise YamlError(str(e).splitlines()[0] if str(e) else type(e).__name__) from None
    except (RecursionError, MemoryError):  # bounded above: a last resort only
        raise YamlError("the document is nested too deeply to read") from None
    finally:
        loader.dispose()
