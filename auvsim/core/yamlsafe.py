"""YAML for untrusted input: the safe loader with bounds on size, nesting and aliases.

``yaml.safe_load`` constructs no Python objects beyond plain data, but an alias
"bomb" (a few anchors referenced many times) stays small as a graph while any
walk over it (validation, printing) is exponential. So every document is also
bounded in bytes, in nesting depth, in alias count and in its size once the
aliases are expanded; a document past a bound is a YAML error like any other.
"""

from __future__ import annotations

import yaml

MAX_BYTES = 1_000_000
MAX_DEPTH = 40
MAX_ALIASES = 200
MAX_EXPANDED_NODES = 100_000


class YAMLLimitError(yaml.YAMLError):
    """A YAML document past one of the loader's bounds."""

    def __init__(self, problem: str, mark=None):
        super().__init__(problem)
        self.problem = problem
        self.problem_mark = mark


class BoundedSafeLoader(yaml.SafeLoader):
    """PyYAML's safe loader with bounds on depth, aliases and expanded size."""

    def __init__(self, stream):
        super().__init__(stream)
        self._aliases = 0
        self._depth = 0
        self._nodes = 0

    def construct_object(self, node, deep=False):
        """A value that cannot be built (``2024-02-30``, ``!!int x``, a huge integer) is a YAML
        error at its line and column, not a crash."""
        try:
            return super().construct_object(node, deep)
        except yaml.YAMLError:
            raise
        except (ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError) as exc:
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read this value ({exc})", node.start_mark
            ) from None

    def construct_mapping(self, node, deep=False):
        """A key given twice in one mapping (``controller:`` twice) is an error at its second line:
        PyYAML would silently keep the last one."""
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    dup = key in seen
                    seen.add(key)
                except TypeError:  # an unhashable key: PyYAML reports it
                    continue
                if dup:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping", node.start_mark, f"duplicate key {key!r}", key_node.start_mark
                    )
        return super().construct_mapping(node, deep)

    def compose_node(self, parent, index):
        """PyYAML's node composition, counting nodes and depth against the bounds."""
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise YAMLLimitError(f"more than {MAX_ALIASES} aliases", self.peek_event().start_mark)
        self._depth += 1
        self._nodes += 1
        try:
            if self._nodes > MAX_EXPANDED_NODES:
                raise YAMLLimitError(
                    f"more than {MAX_EXPANDED_NODES} values once its aliases are expanded", self.peek_event().start_mark
                )
            if self._depth > MAX_DEPTH:
                raise YAMLLimitError(f"nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_document(self):
        """PyYAML's document composition, with alias expansion checked against the bound."""
        node = super().compose_document()
        if node is not None and _expanded_size(node) > MAX_EXPANDED_NODES:
            raise YAMLLimitError(
                f"more than {MAX_EXPANDED_NODES} values once its aliases are expanded", node.start_mark
            )
        return node


def _expanded_size(root) -> int:
    """Number of nodes of the document with every alias expanded (memoised, iterative)."""
    memo: dict[int, int] = {}
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if key in memo and not done:
            continue
        children = []
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [n for kv in node.value for n in kv]
        if done:
            total = 1 + sum(memo[id(c)] for c in children)
            memo[key] = min(total, MAX_EXPANDED_NODES + 1)
        else:
            memo.setdefault(key, 0)  # placeholder; recursion is impossible in YAML trees
            stack.append((node, True))
            stack.extend((c, False) for c in children if id(c) not in memo)
    return memo[id(root)]


def read_bounded(path, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``MAX_BYTES`` (no device, pipe or endless file)."""
    import os
    import stat

    try:
        st = os.stat(path)
    except ValueError as exc:  # a NUL byte in the name
        raise OSError(f"invalid file name ({exc})") from None
    except UnicodeEncodeError:  # a lone surrogate the file system cannot encode
        raise OSError("invalid file name (not encodable)") from None
    if not stat.S_ISREG(st.st_mode):
        raise OSError(f"not a regular {what}")
    with open(path, "rb") as fh:
        data = fh.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise FileTooLarge(f"the file is larger than {MAX_BYTES} bytes")
    return data


class FileTooLarge(OSError):
    """A file past :data:`MAX_BYTES` (refused before it is parsed)."""


def load(text: str):
    """Parse one YAML document from untrusted text (raises ``yaml.YAMLError``)."""
    if len(text.encode("utf-8", "surrogatepass")) > MAX_BYTES:
        raise YAMLLimitError(f"the file is larger than {MAX_BYTES} bytes")
    loader = BoundedSafeLoader(text)
    try:
        return loader.get_single_data()
    except RecursionError:
        raise YAMLLimitError("nested too deeply") from None
    finally:
        loader.dispose()


def error_text(exc, text: str) -> str:
    """``line L, column C: problem`` for any PyYAML error (a reader error has only a position)."""
    mark = getattr(exc, "problem_mark", None)
    if mark is not None:
        where = f"line {mark.line + 1}, column {mark.column + 1}: "
    elif isinstance(exc, yaml.reader.ReaderError):
        pos = exc.position
        where = f"line {text.count(chr(10), 0, pos) + 1}, column {pos - (text.rfind(chr(10), 0, pos) + 1) + 1}: "
    else:
        where = ""
    if isinstance(exc, yaml.reader.ReaderError):
        code = exc.character if isinstance(exc.character, int) else ord(exc.character)
        problem = f"unacceptable character #x{code:04x}: {exc.reason}"
    else:
        problem = getattr(exc, "problem", None) or str(exc)
    return f"{where}{problem}"
