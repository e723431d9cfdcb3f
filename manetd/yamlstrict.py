"""The project's YAML reader: pyyaml's safe loader made strict and bounded.

What it changes, and why (every configuration file goes through :func:`load_text`):

- Plain scalars are resolved as YAML 1.2's core schema, not YAML 1.1's: numbers are
  decimal, ``0o`` octal or ``0x`` hexadecimal integers and floats such as ``1e9`` or
  ``1.0e12`` (YAML 1.1 reads these as strings); ``1:20`` is a string (YAML 1.1 reads
  it as 80, base 60), so is ``010`` decimal 10 (not octal 8), ``2024-01-01`` a
  string (not a date), and only ``true``/``false`` are booleans (``yes``, ``no``,
  ``on``, ``off`` are strings). Merge keys (``<<: *base``) still work.
- A key given twice in one mapping is refused, naming it (:class:`DuplicateKey`);
  YAML 1.1 silently keeps the last one.
- Bounds, so that a hostile file fails fast instead of hanging or exhausting
  memory (:class:`LimitExceeded`): at most :data:`MAX_DEPTH` levels of nesting (the
  composer recurses; aliases count as the levels they expand to), at most
  :data:`MAX_ALIAS_NODES` nodes added by aliases over the document's own (a 9-level
  "billion laughs" expands to 9^9), no alias inside itself, integers of at most
  :data:`MAX_INT_DIGITS` digits.
- An explicitly tagged scalar that is not what its tag says (``!!int abc``,
  ``!!bool maybe``) is a YAML error, not a ``ValueError`` or ``KeyError``;
  ``!!timestamp`` is refused (no dates in these files).

:func:`quote` renders a value for an error message in bounded length (no whole
``repr`` of a huge string, list or integer).
"""

from __future__ import annotations

import math
import re
import reprlib
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

MAX_DEPTH = 64
"""Deepest nesting of sequences and mappings accepted (levels)."""
MAX_ALIAS_NODES = 10_000
"""Most nodes that aliases may add to a document when expanded."""
MAX_INT_DIGITS = 64
"""Longest integer accepted (digits; a float's range ends at 309)."""

_INT = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT = re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$")
_BOOL = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_NULL = re.compile(r"^(?:~|null|Null|NULL|)$")
_MERGE = re.compile(r"^(?:<<)$")
_TAG = "tag:yaml.org,2002:"
_FLATTER = "nest lists and mappings less deeply"


class LimitExceeded(yaml.MarkedYAMLError):
    """The document goes past one of this module's bounds (nesting, aliases, digits);
    ``fix`` says what to write instead, ``key_path`` where (``""``: not known)."""

    def __init__(self, problem: str, mark: yaml.Mark | None, fix: str, key_path: str = "") -> None:
        super().__init__(problem=problem, problem_mark=mark)
        self.fix = fix
        self.key_path = key_path


class DuplicateKey(yaml.MarkedYAMLError):
    """A mapping gives the same key twice; ``key_path`` names it (``node.id``)."""

    def __init__(self, key_path: str, first: yaml.Mark | None, again: yaml.Mark | None) -> None:
        super().__init__(problem=f"duplicate key {key_path!r}", problem_mark=again,
                         context="first given", context_mark=first)
        self.key_path = key_path


def _join(path: str, sub: str) -> str:
    """``path`` one step down: a key (``a.b``) or a list index (``sub`` ``[3]``: ``a[3]``)."""
    if sub.startswith("[") or not path:
        return path + sub
    return f"{path}.{sub}"


def _key_text(node: Node) -> str:
    text = node.value if isinstance(node, ScalarNode) else "<complex key>"
    return text if len(text) <= 40 else text[:40] + "..."


class StrictLoader(yaml.SafeLoader):
    """:class:`yaml.SafeLoader` with the core resolver, duplicate keys refused and
    the bounds of the module docstring."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._keys: dict[int, tuple[str, list[Node]]] = {}
        """Each mapping's key path and its keys as written (merging rewrites them)."""

    # -- composing: nesting depth as written ----------------------------------------
    def compose_node(self, parent: Node | None, index: int) -> Node | None:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                event = self.peek_event()  # type: ignore[no-untyped-call]
                raise LimitExceeded(f"nested deeper than {MAX_DEPTH} levels", event.start_mark,
                                    _FLATTER)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_node(self) -> Node | None:
        node = super().get_single_node()
        if node is not None:
            self._check_expansion(node)
        return node

    def _check_expansion(self, root: Node) -> None:
        """Walk the node graph once (aliases are shared nodes): refuse an alias
        inside itself, nesting past :data:`MAX_DEPTH` once aliases are expanded,
        more than :data:`MAX_ALIAS_NODES` nodes added by aliases, and integers of
        more than :data:`MAX_INT_DIGITS` digits. Records each
        mapping's key path and keys for :meth:`construct_mapping`."""
        done: dict[int, tuple[int, int]] = {}  # id -> (expanded nodes, expanded depth)
        active: set[int] = set()  # the nodes on the current path from the root
        stack: list[tuple[Node, str, bool]] = [(root, "", False)]
        while stack:
            node, path, finished = stack.pop()
            kids = _children(node)
            k = id(node)
            if finished:
                active.discard(k)
                size = 1 + sum(done[id(c)][0] for c, _ in kids)
                depth = 1 + max((done[id(c)][1] for c, _ in kids), default=0)
                done[k] = (size, depth)
                if depth > MAX_DEPTH:
                    raise LimitExceeded(f"nested deeper than {MAX_DEPTH} levels once aliases are "
                                        "expanded", node.start_mark, _FLATTER, path)
                if size > len(done) + MAX_ALIAS_NODES:
                    raise LimitExceeded(f"aliases expand to more than {MAX_ALIAS_NODES} extra "
                                        "nodes", node.start_mark, "use fewer aliases", path)
                continue
            if k in done:
                continue
            active.add(k)
            if isinstance(node, ScalarNode) and node.tag == _TAG + "int":
                digits = len(node.value.lstrip("+-"))
                if digits > MAX_INT_DIGITS:
                    raise LimitExceeded(f"an integer of {digits} digits (at most {MAX_INT_DIGITS})",
                                        node.start_mark, "write a number in the key's range", path)
            if isinstance(node, MappingNode):
                self._keys[k] = (path, [key for key, _ in node.value])
            stack.append((node, path, True))
            for child, sub in kids:
                if id(child) in active:
                    raise LimitExceeded("an alias refers to a node that contains it",
                                        child.start_mark, "an alias may only name a finished node",
                                        _join(path, sub) if sub else path)
                if id(child) not in done:
                    stack.append((child, _join(path, sub) if sub else path, False))

    # -- constructing ---------------------------------------------------------------
    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        path, keys = self._keys.get(id(node), ("", []))
        seen: dict[Any, Node] = {}
        for key_node in keys:
            if not isinstance(key_node, ScalarNode) or key_node.tag == _TAG + "merge":
                continue
            key = self.construct_object(key_node, deep=False)
            try:
                first = seen.setdefault(key, key_node)
            except TypeError:
                continue  # unhashable: the safe constructor reports it
            if first is not key_node:
                raise DuplicateKey(_join(path, _key_text(key_node)), first.start_mark,
                                   key_node.start_mark)
        return super().construct_mapping(node, deep)

    def _scalar(self, node: ScalarNode, pattern: re.Pattern[str], what: str) -> str:
        text = str(self.construct_scalar(node))
        if not pattern.match(text):
            raise yaml.constructor.ConstructorError(
                None, None, f"{quote(text)} is not {what}", node.start_mark)
        return text

    def construct_yaml_int(self, node: ScalarNode) -> int:
        text = self._scalar(node, _INT, "an integer")  # digits: checked by _check_expansion
        if text.startswith(("0o", "0x")):
            return int(text[2:], 8 if text[1] == "o" else 16)
        return int(text, 10)

    def construct_yaml_float(self, node: ScalarNode) -> float:
        text = self._scalar(node, _FLOAT, "a number")
        low = text.lower()
        if low.endswith(".inf"):
            return -math.inf if low.startswith("-") else math.inf
        if low == ".nan":
            return math.nan
        return float(text)

    def construct_yaml_bool(self, node: ScalarNode) -> bool:
        return self._scalar(node, _BOOL, "true or false").lower() == "true"

    def construct_yaml_null(self, node: ScalarNode) -> None:
        self._scalar(node, _NULL, "null")

    def construct_unsupported(self, node: Node) -> Any:
        raise yaml.constructor.ConstructorError(None, None, f"tag {node.tag} is not supported here",
                                                node.start_mark)


StrictLoader.yaml_implicit_resolvers = {}  # YAML 1.2 core schema (plus merge keys)
for _tag, _regexp, _first in [
    ("bool", _BOOL, list("tTfF")),
    ("int", _INT, list("-+0123456789")),  # before float: "12" is an int
    ("float", _FLOAT, list("-+.0123456789")),
    ("null", _NULL, ["~", "n", "N", ""]),
    ("merge", _MERGE, ["<"]),
]:
    StrictLoader.add_implicit_resolver(_TAG + _tag, _regexp, _first)
StrictLoader.add_constructor(_TAG + "int", StrictLoader.construct_yaml_int)
StrictLoader.add_constructor(_TAG + "float", StrictLoader.construct_yaml_float)
StrictLoader.add_constructor(_TAG + "bool", StrictLoader.construct_yaml_bool)
StrictLoader.add_constructor(_TAG + "null", StrictLoader.construct_yaml_null)
StrictLoader.add_constructor(_TAG + "timestamp", StrictLoader.construct_unsupported)


def _children(node: Node) -> list[tuple[Node, str]]:
    """A node's children with the key path step to each ("" for a mapping's keys)."""
    if isinstance(node, SequenceNode):
        return [(c, f"[{i}]") for i, c in enumerate(node.value)]
    if isinstance(node, MappingNode):
        out: list[tuple[Node, str]] = []
        for k, v in node.value:
            out += [(k, ""), (v, _key_text(k))]
        return out
    return []


def load_text(text: str) -> Any:
    """Parse one YAML document with :class:`StrictLoader`. Raises
    :class:`yaml.YAMLError` (including :class:`LimitExceeded` and
    :class:`DuplicateKey`) for anything wrong with it."""
    loader = StrictLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


class _ShortRepr(reprlib.Repr):
    """:mod:`reprlib` that also shortens huge integers (whose ``repr`` may raise)."""

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:
            return f"<integer of {int(x.bit_length() * math.log10(2)) + 1} digits>"
        return repr(x)


_SHORT = _ShortRepr()
_SHORT.maxlevel = 2
_SHORT.maxstring = _SHORT.maxother = 60
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = _SHORT.maxset = 6


def quote(value: Any) -> str:
    """``repr(value)`` shortened for an error message (at most ~200 characters,
    whatever the value: a huge string, a deep list, a 5000-digit integer)."""
    text = _SHORT.repr(value)
    return text if len(text) <= 200 else text[:197] + "..."
